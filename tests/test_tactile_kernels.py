"""The compiled tactile kernels (control/tactile_kernels.py) against the numpy references
(masked_cell_forces, calibrate, update_fault_monitor) on fault-laden sequences of every sheet."""

import numpy as np
import pytest

from mcc_drake.control import tactile as T
from mcc_drake.control.tactile_kernels import (
    SheetKernel,
    clipped_wrench_into,
    low_pass_into,
    tared_into,
)
from mcc_drake.errors import SensorError
from mcc_drake.models.tactile_layout import TACTILE_SHEETS

CAL = T.TactileCalibration()
DT = 0.005


def _loads(sheet, ticks: int, rng) -> np.ndarray:
    """(ticks, n) true cell forces [N]: unloaded, then a patch that grows, moves across the
    sheet and presses hard enough to saturate some cells, then lets go (rocking on one cell)."""
    p = sheet.cell_positions_L()
    centre, span = p.mean(axis=0), p.max(axis=0) - p.min(axis=0)
    out = np.zeros((ticks, len(p)))
    for k in range(ticks):
        s = k / ticks
        if s < 0.15:
            continue
        c = centre + 0.3 * span * np.array([np.sin(6 * s), np.cos(4 * s), 0.0])
        d = np.linalg.norm(p - c, axis=1)
        level = 40.0 + 200.0 * np.sin(np.pi * s) ** 2
        out[k] = np.where(d < 2.5 * sheet.pitch, level * (1.0 - 0.3 * d / (2.5 * sheet.pitch)),
                          0.0)
        if s > 0.85:  # a single loaded cell rocking
            out[k] = 0.0
            out[k, int(np.argmin(d))] = 150.0 * (k % 2)
    return out + rng.uniform(0.0, 0.5, out.shape)


def _raw_sequence(sheet, ticks: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = sheet.cell_positions_L()
    inner = np.argsort(np.linalg.norm(p - p.mean(axis=0), axis=1))
    model = T.TactileSensorModel(noise_std=4.0, quantization=1.0, dead_cells=list(inner[:3]),
                                 nan_cells=[int(inner[-1])], stuck_cells=[int(inner[5])])
    raw = np.stack([T.simulate_raw_intensities(f, CAL, model, rng)
                    for f in _loads(sheet, ticks, rng)])
    raw[:, int(inner[-2])] += rng.normal(0.0, 120.0, ticks)  # a loose, noisy channel
    raw[ticks // 3 : ticks // 3 + 5, int(inner[-3])] = np.inf  # a transient non-finite burst
    return raw


def _check_in_place(kernel, raw, state, out, health, new_state, learn_noise=True):
    """The in-place calls of the TactileArray system (read-only state view, output buffers
    with stale contents) give exactly what masked / update give."""
    n = len(raw)
    view = np.array(state)
    view.setflags(write=False)
    buf = np.full(n + 5, -7.0)
    kernel.masked_into(np.array(raw), view, buf)
    np.testing.assert_array_equal(buf[:n], out)
    np.testing.assert_array_equal(buf[n:], health)
    nxt = np.full(len(state), -7.0)
    kernel.update_into(view, np.array(raw), DT, learn_noise, nxt)
    np.testing.assert_array_equal(nxt, new_state)


def _run_both(sheet, faults, raw_seq, use_positions=True):
    p = sheet.cell_positions_L()
    nb = T.neighbour_table(p, 1.5 * sheet.pitch)
    kernel = SheetKernel(CAL, faults, nb, p if use_positions else None)
    state = T.initial_monitor_state(sheet.num_cells)
    health_seen = np.zeros(5)
    worst = 0.0
    for raw in raw_seq:
        ref_out, ref_health = T.masked_cell_forces(raw, state, CAL, faults, nb)
        out, health, calibrated = kernel.masked(raw, state)
        np.testing.assert_array_equal(health, ref_health)
        np.testing.assert_allclose(out, ref_out, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(calibrated, T.calibrate(raw, CAL))
        ref_state = T.update_fault_monitor(state, raw, T.calibrate(raw, CAL), nb, faults, DT,
                                           p if use_positions else None)
        new_state = kernel.update(state, raw, DT)
        np.testing.assert_allclose(new_state, ref_state, rtol=1e-12, atol=1e-12)
        _check_in_place(kernel, raw, state, out, health, new_state)
        worst = max(worst, float(np.nanmax(np.abs(new_state - ref_state))))
        health_seen = np.maximum(health_seen, ref_health)
        state = ref_state
    return health_seen, worst


@pytest.mark.parametrize("name", sorted(TACTILE_SHEETS))
def test_kernel_equals_numpy_on_a_faulty_sheet(name):
    sheet = TACTILE_SHEETS[name]
    health_seen, worst = _run_both(sheet, T.TactileFaultConfig(), _raw_sequence(sheet, 600, 1))
    # The sequence exercises every class: non-finite, dead (detected under the load), stuck,
    # noisy, valid.
    assert (health_seen > 0).all(), health_seen
    assert worst < 1e-9


def test_kernel_equals_numpy_with_configured_dead_cells_no_interpolation_no_positions():
    sheet = TACTILE_SHEETS["right_elbow"]
    faults = T.TactileFaultConfig(dead_cells=[0, 7], interpolate_masked=False, stuck_time=0.3,
                                  noisy_factor=2.0, noisy_min_rms=0.5)
    health_seen, _ = _run_both(sheet, faults, _raw_sequence(sheet, 300, 2), use_positions=False)
    assert health_seen[1] >= 2


def test_kernel_equals_numpy_on_random_states():
    """Arbitrary monitor states (timers around their thresholds, NaN history) and raw values."""
    sheet = TACTILE_SHEETS["left_knee"]
    n, p = sheet.num_cells, sheet.cell_positions_L()
    nb = T.neighbour_table(p, 1.5 * sheet.pitch)
    faults = T.TactileFaultConfig()
    kernel = SheetKernel(CAL, faults, nb, p)
    rng = np.random.default_rng(3)
    for _ in range(300):
        raw = rng.choice([100.0, 90.0, 400.0, 2000.0, 5000.0, np.nan], size=n) \
            + rng.normal(0.0, 30.0, n) * rng.integers(0, 2, n)
        state = np.concatenate([
            np.where(rng.random(n) < 0.2, np.nan, raw + rng.integers(0, 2, n) * 1e-10),
            rng.uniform(0.0, 4.0, n), rng.uniform(0.0, 1.0, n),
            np.where(rng.random(n) < 0.2, np.nan, rng.uniform(0.0, 200.0, n)),
            rng.uniform(0.0, 30.0, n) * (rng.random(n) < 0.3),
            np.full(n, rng.choice([0.0, 0.5, 0.998, 1.0, 3.0, 1e9]))])  # around noisy_load_hold
        ref_out, ref_health = T.masked_cell_forces(raw, state, CAL, faults, nb)
        out, health, _ = kernel.masked(raw, state)
        np.testing.assert_array_equal(health, ref_health)
        np.testing.assert_allclose(out, ref_out, rtol=1e-12, atol=1e-12)
        ref = T.update_fault_monitor(state, raw, T.calibrate(raw, CAL), nb, faults, DT, p)
        np.testing.assert_allclose(kernel.update(state, raw, DT), ref, rtol=1e-12, atol=1e-12)
        ref = T.update_fault_monitor(state, raw, T.calibrate(raw, CAL), nb, faults, DT, p,
                                     learn_noise=False)
        frozen = kernel.update(state, raw, DT, learn_noise=False)
        np.testing.assert_allclose(frozen, ref, rtol=1e-12, atol=1e-12)
        _check_in_place(kernel, raw, state, out, health, frozen, learn_noise=False)
        np.testing.assert_array_equal(frozen[4 * n : 5 * n], state[4 * n : 5 * n])


def test_kernel_rejects_a_state_of_the_wrong_size():
    sheet = TACTILE_SHEETS["left_knee"]
    p = sheet.cell_positions_L()
    kernel = SheetKernel(CAL, T.TactileFaultConfig(), T.neighbour_table(p, 0.024), p)
    with pytest.raises(SensorError, match="monitor state"):
        kernel.masked(np.zeros(sheet.num_cells), np.zeros(3))


def test_clipped_wrench_equals_numpy_on_nan_inf_and_negative_forces():
    """ContactEstimator's clip (non-finite and negative forces read 0) and eq. 11 as A @ f:
    bit-identical to numpy (the kernel's BLAS product, on the estimator's F-ordered A)."""
    sheet = TACTILE_SHEETS["left_knee"]
    p_C, n_C = T.cells_in_frame(np.eye(4), sheet.cell_positions_L(), sheet.cell_normals_L())
    A = T.wrench_matrix(p_C, n_C)
    rng = np.random.default_rng(5)
    n = sheet.num_cells
    for _ in range(500):
        f = rng.uniform(-20.0, 200.0, n) * (rng.random(n) < 0.6)
        f[rng.random(n) < 0.1] = rng.choice([np.nan, np.inf, -np.inf])
        clipped = np.where(np.isfinite(f), np.maximum(f, 0.0), 0.0)
        out = np.full(n + 6, np.nan)
        clipped_wrench_into(f, A, out)
        np.testing.assert_array_equal(out[:n], clipped)
        np.testing.assert_array_equal(out[n:], A @ clipped)
        np.testing.assert_allclose(out[n:], T.tactile_wrench(clipped, p_C, n_C), atol=1e-9)


def test_tared_equals_numpy_with_saturation_and_nan():
    rng = np.random.default_rng(6)
    n, saturated_at = 36, 0.995 * CAL.saturation_force
    for _ in range(500):
        f = rng.choice([0.0, 2.0, 50.0, CAL.saturation_force, 189.0, np.nan], n) \
            + rng.uniform(0.0, 1.0, n) * (rng.random(n) < 0.5)
        bias = rng.uniform(0.0, 10.0, n)
        out = np.full(3 * n, -1.0)
        tared_into(f, bias, saturated_at, out)
        np.testing.assert_array_equal(out[:n], np.maximum(f - bias, 0.0))  # NaN stays NaN
        np.testing.assert_array_equal(out[n : 2 * n], (f >= saturated_at).astype(float))
        np.testing.assert_array_equal(out[2 * n :], f)


def test_low_pass_equals_numpy_and_restarts_on_nan():
    rng = np.random.default_rng(7)
    dt, tau = 0.005, 0.2
    n = 24
    for _ in range(500):
        f, f_now = rng.uniform(0.0, 80.0, n), rng.uniform(0.0, 80.0, n)
        if rng.random() < 0.2:
            f[rng.integers(n)] = np.nan  # the state's NaN start: the filter restarts
        ref = f_now if not np.isfinite(f).all() else f + dt / (tau + dt) * (f_now - f)
        out = np.full(n, -1.0)
        low_pass_into(f, f_now, dt / (tau + dt), out)
        np.testing.assert_array_equal(out, ref)
        low_pass_into(f, f_now, -1.0, out)  # region_filter_time 0: no filter
        np.testing.assert_array_equal(out, f_now)
