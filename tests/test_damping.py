"""Pure damping control (eq. 9-10): convergence, drift, SO(3) integration, gain presets."""

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from mcc_drake.control import damping as D
from mcc_drake.control.so3 import exp_so3, rpy_to_matrix
from mcc_drake.errors import ConfigError

DT = 0.005


def run(dr, w_err, gains, steps):
    for _ in range(steps):
        dr = D.damping_step(dr, w_err, np.zeros(6), gains, DT)
    return dr


def test_offset_converges_to_kf_error_over_ks_per_axis():
    gains = D.blend_gains(D.default_limb_gains("right_foot"), 0.0)  # all springs > 0
    K_d, K_s, K_f = gains
    K_f = np.ones(6)  # wrench feedback on every axis to see every axis converge
    gains = (K_d, K_s, K_f)
    w_err = np.array([2.0, -3.0, 4.0, 50.0, -20.0, 30.0])
    dr = run(np.zeros(6), w_err, gains, 2000)  # 10 s >> K_d/K_s (<= 0.13 s)
    expected = D.steady_state_offset(w_err, gains)
    np.testing.assert_allclose(expected, K_f * w_err / K_s)
    np.testing.assert_allclose(dr[3:], expected[3:], rtol=1e-6)
    # Rotation: the fixed point of eq. 10 is also K_f e / K_s (small angles here).
    np.testing.assert_allclose(dr[:3], expected[:3], rtol=1e-6)


def test_contact_phase_yaw_spring_and_integrating_axes():
    gains = D.blend_gains(D.default_limb_gains("left_foot"), 1.0)
    w_err = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 5.0])  # yaw moment and normal force
    dr = run(np.zeros(6), w_err, gains, 200)
    assert dr[2] == 0.0  # K_f = 0 on the yaw moment, spring holds it
    # Force z has K_s = 0: pure integration dr' = K_f e / K_d.
    np.testing.assert_allclose(dr[5], 200 * DT * 5.0 / 1e4)


def test_zero_error_means_zero_drift_and_springs_decay():
    gains = D.blend_gains(D.default_limb_gains("right_hand"), 1.0)
    dr = run(np.zeros(6), np.zeros(6), gains, 500)
    np.testing.assert_array_equal(dr, np.zeros(6))
    non_contact = D.blend_gains(D.default_limb_gains("right_hand"), 0.0)
    dr = run(np.array([0.1, -0.2, 0.05, 0.02, 0.01, -0.03]), np.zeros(6), non_contact, 400)
    assert np.max(np.abs(dr)) < 1e-6


def test_rotation_integration_matches_exp_composition():
    rng = np.random.default_rng(0)
    gains = (np.ones(6), np.zeros(6), np.ones(6))
    dr0 = np.r_[rng.normal(size=3) * 0.5, np.zeros(3)]
    w = np.r_[rng.normal(size=3), np.zeros(3)]
    dr1 = D.damping_step(dr0, w, np.zeros(6), gains, 0.01)
    np.testing.assert_allclose(
        exp_so3(dr1[:3]), exp_so3(0.01 * w[:3]) @ exp_so3(dr0[:3]), atol=1e-12
    )
    # A constant rate about a fixed axis adds angles exactly.
    axis = np.array([0.0, 0.6, 0.8])
    dr = np.zeros(6)
    for _ in range(100):
        dr = D.damping_step(dr, np.r_[axis, 0, 0, 0], np.zeros(6), gains, 0.01)
    np.testing.assert_allclose(dr[:3], axis, atol=1e-12)


def test_scalar_rotation_helpers_match_so3():
    rng = np.random.default_rng(5)
    for theta in [0.0, 1e-9, 1e-4, 0.3, 2.0, np.pi - 1e-3, np.pi - 1e-7]:
        for _ in range(5):
            a = rng.normal(size=3)
            a *= theta / np.linalg.norm(a)
            b = rng.normal(size=3) * 0.01
            np.testing.assert_allclose(D._exp_rows(*a), exp_so3(a), atol=1e-14)
            R = exp_so3(b) @ exp_so3(a)
            got = D._compose_rotvec(b, a)
            np.testing.assert_allclose(exp_so3(got), R, atol=1e-9)
            assert np.linalg.norm(got) <= np.pi + 1e-12


def test_compliance_pose_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(10):
        X_WD = np.eye(4)
        X_WD[:3, :3] = rpy_to_matrix(rng.uniform(-3, 3, 3))
        X_WD[:3, 3] = rng.normal(size=3)
        dr = np.r_[rng.normal(size=3) * 0.7, rng.normal(size=3) * 0.1]
        X_WC = D.compliance_pose(X_WD, dr)
        np.testing.assert_allclose(D.compliance_offset(X_WD, X_WC), dr, atol=1e-10)
    np.testing.assert_allclose(D.compliance_pose(X_WD, np.zeros(6)), X_WD, atol=1e-15)


def test_excess_force_moves_away_from_surface():
    """Wall on the robot's right pushes along -z of the elbow frame (z out of the skin)."""
    gains = D.blend_gains(D.default_limb_gains("right_elbow"), 1.0)
    w_des = np.r_[0, 0, 0, 0, 0, -20.0]
    w_meas = np.r_[0, 0, 0, 0, 0, -40.0]  # pushing harder than desired
    dr = D.damping_step(np.zeros(6), w_meas, w_des, gains, DT)
    assert dr[5] < 0.0  # retreat along -z (into the robot side, away from the wall)


def test_flat_sheet_axes_ignore_wrench_error():
    for limb in ("right_elbow", "left_knee", "right_thigh"):
        gains = D.blend_gains(D.default_limb_gains(limb), 1.0)
        w_err = np.array([3.0, -2.0, 7.0, 40.0, -15.0, 9.0])
        dr = run(np.zeros(6), w_err, gains, 400)
        np.testing.assert_array_equal(dr[[3, 4]], 0.0)  # f_x, f_y
        assert abs(dr[2]) < 1e-12  # m_z (only the SO(3) composition couples into it)
        assert dr[0] != 0.0 and dr[1] != 0.0 and dr[5] != 0.0


def test_tactile_ablation_zeroes_wrench_gain_of_tactile_limbs_only():
    cfg = D.DampingConfig()
    assert np.all(D.blend_gains(cfg.limb_gains("left_knee", False), 1.0)[2] == 0.0)
    assert np.any(D.blend_gains(cfg.limb_gains("left_knee", True), 1.0)[2] != 0.0)
    np.testing.assert_array_equal(
        D.blend_gains(cfg.limb_gains("left_foot", False), 1.0)[2], [1, 1, 0, 1, 1, 1]
    )


def test_presets_match_table_ii_and_method():
    K_d, K_s, K_f = D.blend_gains(D.default_limb_gains("left_thigh"), 1.0)
    np.testing.assert_array_equal(K_d, [300, 250, 40, 300, 300, 1e5])
    np.testing.assert_array_equal(K_s, [0, 0, 400, 2250, 2250, 0])
    np.testing.assert_array_equal(K_f, [1, 1, 0, 0, 0, 1])
    assert D.blend_gains(D.default_limb_gains("left_knee"), 1.0)[0][5] == 2e3
    K_d, K_s, K_f = D.blend_gains(D.default_limb_gains("left_foot"), 0.0)
    np.testing.assert_array_equal(K_d, [40, 40, 40, 300, 300, 300])
    np.testing.assert_array_equal(K_f, np.zeros(6))


def test_gain_blend_and_weight_ramp_are_continuous():
    g = D.default_limb_gains("right_knee")
    s, ss = 0.0, []
    for _ in range(40):
        s = D.blend_weight_step(s, 1.0, DT, 0.1)
        ss.append(s)
    assert ss[19] == pytest.approx(1.0) and np.all(np.diff(ss) <= DT / 0.1 + 1e-12)
    mid = D.blend_gains(g, 0.5)
    lo, hi = D.blend_gains(g, 0.0), D.blend_gains(g, 1.0)
    np.testing.assert_allclose(1 / mid[0], 0.5 * (1 / lo[0] + 1 / hi[0]))  # admittance
    rate = mid[1] / mid[0]  # K_s / K_d blends linearly
    np.testing.assert_allclose(rate, 0.5 * (lo[1] / lo[0] + hi[1] / hi[0]))
    np.testing.assert_allclose(D.blend_gains(g, 1.0)[0], g.contact.arrays()[0])


def test_lowpass_step():
    w = np.ones(6)
    wf = np.zeros(6)
    for _ in range(200):
        wf = D.lowpass_step(wf, w, DT, 0.01)
    np.testing.assert_allclose(wf, w, atol=1e-9)
    np.testing.assert_array_equal(D.lowpass_step(wf * 0, w, DT, 0.0), w)


def test_config_validation_and_yaml_round_trip():
    with pytest.raises(ConfigError, match="kd_linear"):
        D.DampingGains(kd_linear=[1.0, 0.0, 1.0])
    with pytest.raises(ConfigError, match="ks_angular"):
        D.DampingGains(ks_angular=[1.0, -1.0, 1.0])
    with pytest.raises(ConfigError, match="gain_ramp_time"):
        D.DampingConfig(gain_ramp_time=0.001).check_period(0.005)
    with pytest.raises(ConfigError, match="limb"):
        D.DampingConfig().limb_gains("tail")
    cfg = D.DampingConfig()
    assert cfg.gains.knee.contact.kd_linear == [300, 300, 2e3]  # METHOD.md §6 preset
    assert cfg.limb_gains("left_knee") is cfg.gains.knee
    cfg.gains.knee.contact.kd_linear = [400.0, 400.0, 3e3]
    text = yaml_dump_typed(cfg)
    back = yaml_load_typed(schema=D.DampingConfig, data=text)
    assert back.gains.knee.contact.kd_linear == [400, 400, 3e3]
    assert back.gains.thigh.contact.kd_linear == [300, 300, 1e5]


def test_compiled_limb_step_equals_limb_update():
    """damping_kernels.limb_step (what DampingController runs) against limb_update on random
    sequences of every branch: weight ramps, missing / non-finite measurements and desired
    wrenches, trust below 1, bounds, saturation directions."""
    from mcc_drake.control import damping_kernels
    from mcc_drake.systems.damping_controller import limb_update

    rng = np.random.default_rng(3)
    config = D.DampingConfig(saturation_lower_bound=True)
    none = np.zeros(6)
    for limb in ("left_foot", "left_knee", "right_elbow"):
        phase = config.limb_gains(limb, True).phase_arrays()
        rows = np.vstack((*phase.contact, *phase.non_contact))
        bounds = config.offset_bounds(limb)
        x = np.r_[np.zeros(7), np.full(6, np.nan)]
        for k in range(400):
            weight = float(np.clip(rng.uniform(-0.3, 1.3), 0.0, 1.0)) if k % 50 < 40 else 0.0
            meas = None if k % 17 == 0 else rng.normal(size=6) * 30.0
            if meas is not None and k % 23 == 0:
                meas[2] = np.nan
            des = None if k % 13 == 0 else rng.normal(size=6) * 30.0
            trust = 1.0 if k % 3 else float(rng.uniform(-0.2, 1.0))
            sat = None if k % 4 else rng.normal(size=6)
            dt = 0.005 * (1.0 + (k % 5 == 0))
            ref = limb_update(x, weight, meas, des, phase, config, dt, trust=trust,
                              bounds=bounds, saturation=sat)
            out = np.empty(13)
            damping_kernels.limb_step(
                np.array(x), weight, none if meas is None else meas, meas is not None,
                none if des is None else des, des is not None, rows,
                config.gain_ramp_time, config.wrench_filter_time_constant,
                config.degraded_offset_decay_time, dt, trust,
                none if bounds is None else bounds, bounds is not None,
                none if sat is None else sat, sat is not None, out)
            np.testing.assert_allclose(out, ref, rtol=1e-13, atol=1e-15, equal_nan=True)
            x = ref
        assert np.isfinite(x[7:]).all() and np.abs(x[:6]).max() > 1e-6
