"""The compiled tactile kernels (control/tactile_kernels.py) against the numpy references
(masked_cell_forces, calibrate, update_fault_monitor) on fault-laden sequences of every sheet."""

import numpy as np
import pytest

from mcc_drake.control import tactile as T
from mcc_drake.control.tactile_kernels import SheetKernel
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
        np.testing.assert_array_equal(frozen[4 * n : 5 * n], state[4 * n : 5 * n])


def test_kernel_rejects_a_state_of_the_wrong_size():
    sheet = TACTILE_SHEETS["left_knee"]
    p = sheet.cell_positions_L()
    kernel = SheetKernel(CAL, T.TactileFaultConfig(), T.neighbour_table(p, 0.024), p)
    with pytest.raises(SensorError, match="monitor state"):
        kernel.masked(np.zeros(sheet.num_cells), np.zeros(3))
