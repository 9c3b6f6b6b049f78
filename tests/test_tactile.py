"""Pure tactile math (eq. 11): calibration, fault masking, wrench, rectangle, region rule."""

import numpy as np
import pytest

from mcc_drake.control import tactile as T
from mcc_drake.errors import ConfigError

PITCH = 0.02


def flat_grid(rows=6, cols=4, pitch=PITCH):
    """Cell positions (n,3) centred on the origin of a z = 0 sheet, outward normals +z."""
    x = (np.arange(rows) - (rows - 1) / 2) * pitch
    y = (np.arange(cols) - (cols - 1) / 2) * pitch
    X, Y = np.meshgrid(x, y, indexing="ij")
    p = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    return p, np.tile([0.0, 0.0, 1.0], (len(p), 1))


def pose(R, p):
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, p
    return X


def test_calibration_round_trip_and_clipping():
    cal = T.TactileCalibration(gain=0.1, offset=50.0, saturation_force=20.0)
    f = np.array([0.0, 1.0, 12.5, 20.0])
    np.testing.assert_allclose(T.calibrate(T.inverse_calibrate(f, cal), cal), f)
    np.testing.assert_allclose(T.calibrate(np.array([10.0, 1e6]), cal), [0.0, 20.0])
    assert np.isnan(T.calibrate(np.array([np.nan]), cal)[0])


@pytest.mark.parametrize("kwargs", [{"gain": 0.0}, {"saturation_force": -1.0}, {"offset": np.inf}])
def test_calibration_rejects_bad_values(kwargs):
    with pytest.raises(ConfigError, match="TactileCalibration"):
        T.TactileCalibration(**kwargs)


def test_simulated_raw_is_seeded_and_faulty_cells_applied():
    cal = T.TactileCalibration()
    model = T.TactileSensorModel(noise_std=2.0, dead_cells=[0], nan_cells=[1], stuck_cells=[2])
    f = np.full(6, 10.0)
    a = T.simulate_raw_intensities(f, cal, model, np.random.default_rng(3))
    b = T.simulate_raw_intensities(f, cal, model, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert a[0] == cal.offset and np.isnan(a[1]) and a[2] == model.stuck_value
    np.testing.assert_array_equal(a[3:], np.round(a[3:]))  # quantized to 1 unit
    np.testing.assert_allclose(T.calibrate(a[3:], cal), 10.0, atol=0.5)


def test_uniform_pressure_gives_total_force_and_zero_moment():
    p, n = flat_grid()
    f = np.full(len(p), 2.0)
    w = T.tactile_wrench(f, p, n)
    np.testing.assert_allclose(w, [0, 0, 0, 0, 0, -2.0 * len(p)], atol=1e-12)


def test_linear_ramp_gives_analytic_moment_and_cop():
    p, n = flat_grid()
    f = 5.0 + 100.0 * p[:, 0]  # ramp along x
    w = T.tactile_wrench(f, p, n)
    F = f.sum()
    x_cop = (f @ p[:, 0]) / F
    # Force on the robot is -f z at (x, y, 0): m = p x (-f z) = (-y f, x f, 0).
    np.testing.assert_allclose(w[3:], [0.0, 0.0, -F])
    np.testing.assert_allclose(w[0], (f * p[:, 1]).sum() * -1.0, atol=1e-12)
    np.testing.assert_allclose(w[1], (f * p[:, 0]).sum(), atol=1e-12)
    np.testing.assert_allclose(w[2], 0.0, atol=1e-12)
    # CoP of a plane z = 0 from the wrench: x = -m_y / f_z, y = m_x / f_z.
    np.testing.assert_allclose(-w[1] / w[5], x_cop)
    region = T.contact_rectangle(f, p, np.eye(4), 3.0, PITCH / 2)
    np.testing.assert_allclose(region.cop_C[0], x_cop)
    assert region.num_cells == int((f > 3.0).sum())


def test_wrench_moves_with_contact_frame_origin():
    p, n = flat_grid()
    rng = np.random.default_rng(0)
    f = rng.uniform(0, 5, len(p))
    X_LC = pose(T.R_FLIP_NORMAL, np.array([0.01, -0.02, 0.005]))
    p_C, n_C = T.cells_in_frame(X_LC, p, n)
    w_C = T.tactile_wrench(f, p_C, n_C)
    w_L = T.tactile_wrench(f, p, n)
    np.testing.assert_allclose(T.wrench_matrix(p_C, n_C) @ f, w_C, atol=1e-12)
    R, o = X_LC[:3, :3], X_LC[:3, 3]
    F_L = w_L[3:]
    np.testing.assert_allclose(R @ w_C[3:], F_L, atol=1e-12)
    np.testing.assert_allclose(R @ w_C[:3], w_L[:3] - np.cross(o, F_L), atol=1e-12)
    # In a z-in frame a pressing contact has positive normal force.
    assert w_C[5] > 0.0


def test_single_patch_rectangle_is_extended_by_half_pitch():
    p, n = flat_grid()
    f = np.zeros(len(p))
    i = 9
    f[i] = 8.0
    region = T.contact_rectangle(f, p, np.eye(4), 3.0, PITCH / 2)
    assert region.num_cells == 1
    np.testing.assert_allclose(region.area(), PITCH**2)
    np.testing.assert_allclose(region.corners_C.mean(axis=0), p[i])
    np.testing.assert_allclose(region.cop_C, p[i])
    # A 2x2 patch.
    f[:] = 0.0
    patch = (np.abs(p[:, 0]) < 0.011) & (p[:, 1] > -0.011) & (p[:, 1] < 0.021)
    f[patch] = 4.0
    region = T.contact_rectangle(f, p, np.eye(4), 3.0, PITCH / 2)
    assert region.num_cells == patch.sum() == 4
    lo, hi = p[patch, :2].min(0) - PITCH / 2, p[patch, :2].max(0) + PITCH / 2
    np.testing.assert_allclose(region.corners_C[0, :2], lo)
    np.testing.assert_allclose(region.corners_C[2, :2], hi)
    assert T.polygon_area_xy(region.corners_C) == pytest.approx(region.area())


def test_empty_region_below_threshold():
    p, _ = flat_grid()
    region = T.contact_rectangle(np.full(len(p), 1.0), p, np.eye(4), 3.0, 0.01)
    assert region.num_cells == 0 and region.area() == 0.0
    assert region.to_vector().shape == (17,)


def _monitor_run(raw_seq, cfg, neighbours, cal, dt=0.005):
    state = T.initial_monitor_state(raw_seq.shape[1])
    for raw in raw_seq:
        forces = T.calibrate(raw, cal)
        out, health = T.masked_cell_forces(raw, state, cal, cfg)
        state = T.update_fault_monitor(state, raw, forces, neighbours, cfg, dt)
    return out, health


def test_nan_and_configured_dead_cells_are_masked_and_counted():
    cal = T.TactileCalibration()
    cfg = T.TactileFaultConfig(dead_cells=[3])
    raw = T.inverse_calibrate(np.full(8, 5.0), cal)
    raw[1], raw[2] = np.nan, np.inf
    forces, health = T.masked_cell_forces(raw, T.initial_monitor_state(8), cal, cfg)
    assert np.all(np.isfinite(forces))
    np.testing.assert_array_equal(forces[[1, 2, 3]], 0.0)
    np.testing.assert_allclose(forces[[0, 4, 5, 6, 7]], 5.0)
    np.testing.assert_array_equal(health, [2, 1, 0, 0, 5])


def test_stuck_cell_detected_while_others_vary_and_recovers():
    cal = T.TactileCalibration()
    p, _ = flat_grid()
    nb = T.neighbour_table(p, 1.5 * PITCH)
    cfg = T.TactileFaultConfig(stuck_time=0.2)
    rng = np.random.default_rng(1)
    seq = T.inverse_calibrate(rng.uniform(4, 6, (60, len(p))), cal)
    seq[:, 5] = T.inverse_calibrate(7.0, cal)  # frozen but loaded
    out, health = _monitor_run(seq, cfg, nb, cal)
    assert out[5] == 0.0 and health[2] == 1 and health[4] == len(p) - 1
    # A static load everywhere (noiseless sim) is not a fault.
    static = np.tile(seq[0], (60, 1))
    out, health = _monitor_run(static, cfg, nb, cal)
    assert health[2] == 0 and out[5] > 0.0


def test_dead_cell_detected_when_surrounded_by_load():
    cal = T.TactileCalibration()
    p, _ = flat_grid()
    nb = T.neighbour_table(p, 1.5 * PITCH)
    cfg = T.TactileFaultConfig(dead_time=0.1)
    f = np.full(len(p), 10.0)
    f[9] = 0.0  # interior cell reads zero under a uniform load
    seq = np.tile(T.inverse_calibrate(f, cal), (40, 1))
    out, health = _monitor_run(seq, cfg, nb, cal)
    assert health[1] == 1 and out[9] == 0.0 and np.all(out[np.arange(len(p)) != 9] == 10.0)


def test_neighbour_table_of_a_grid():
    p, _ = flat_grid(3, 3)
    nb = T.neighbour_table(p, 1.5 * PITCH)
    assert (nb[4] >= 0).sum() == 8 and (nb[0] >= 0).sum() == 3


def _square(half, centre=(0.0, 0.0)):
    cx, cy = centre
    return np.array(
        [
            [cx - half, cy - half, 0],
            [cx + half, cy - half, 0],
            [cx + half, cy + half, 0],
            [cx - half, cy + half, 0],
        ],
        dtype=float,
    )


def _region(corners, n=4):
    return T.ContactRegion(corners, n, corners.mean(0), 50.0)


def test_region_rule_once_replaces_only_at_start_when_different():
    cfg = T.RegionUpdateConfig(mode="once", start_time=2.0, settle_time=0.0)
    planned = _square(0.05)
    small = _region(_square(0.02, (0.02, 0.0)))
    state = T.RegionUpdateState()
    state, poly = T.region_update(state, small, planned, 1.0, cfg)
    assert poly is planned and not state.decided
    state, poly = T.region_update(state, small, planned, 2.0, cfg)
    np.testing.assert_allclose(poly, small.corners_C)
    # Latched: later estimates do not change it.
    state, poly = T.region_update(state, _region(_square(0.05)), planned, 3.0, cfg)
    np.testing.assert_allclose(poly, small.corners_C)
    # Similar polygon: keep the plan, decided for good.
    s, poly = T.region_update(T.RegionUpdateState(), _region(_square(0.049)), planned, 2.0, cfg)
    assert poly is planned and s.decided
    # Too few cells at the (settled) decision: no confidence, the plan is kept for good.
    s, poly = T.region_update(T.RegionUpdateState(), _region(_square(0.02), n=1), planned, 2.0,
                              cfg)
    assert poly is planned and s.decided and s.confidence == 0.0
    s, poly = T.region_update(s, small, planned, 2.1, cfg)
    assert poly is planned


def test_region_rule_continuous_has_hysteresis_and_off_never_replaces():
    cfg = T.RegionUpdateConfig(mode="continuous", vertex_tolerance=0.02, area_tolerance=10.0,
                               max_corner_speed=1e3)
    planned = _square(0.05)
    state = T.RegionUpdateState()
    state, _ = T.region_update(state, _region(_square(0.05, (0.025, 0))), planned, 0.0, cfg)
    assert state.replacing
    # 0.015 m off: below the on-threshold but above hysteresis * tol = 0.01: stays replaced.
    state, poly = T.region_update(state, _region(_square(0.05, (0.015, 0))), planned, 0.1, cfg)
    assert state.replacing
    state, poly = T.region_update(state, _region(_square(0.05, (0.005, 0))), planned, 0.2, cfg)
    assert not state.replacing and poly is planned
    off = T.RegionUpdateConfig(mode="off")
    _, poly = T.region_update(T.RegionUpdateState(), _region(_square(0.01)), planned, 5.0, off)
    assert poly is planned
    with pytest.raises(ConfigError, match="mode"):
        T.RegionUpdateConfig(mode="sometimes")


def test_frame_helpers_flip_normal():
    R = T.limb_to_constraint_rotation(np.eye(3))
    np.testing.assert_allclose(R[:, 2], [0, 0, -1])
    w = np.arange(6.0)
    np.testing.assert_allclose(T.flip_contact_normal(T.flip_contact_normal(w)), w)
    X_WC = pose(T.R_FLIP_NORMAL, np.array([1.0, 2.0, 3.0]))
    v = np.array([[1.1, 2.0, 3.0]])
    np.testing.assert_allclose(T.vertices_to_frame(v, X_WC), [[0.1, 0, 0]], atol=1e-12)
