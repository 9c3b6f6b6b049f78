from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from mcc_drake.control.estimation import (
    GRAVITY,
    FloatingBaseEstimator,
    ImuEkfConfig,
    ImuOrientationEkf,
    anchor_points,
    ekf_reset_vector,
    ekf_step,
    kinematic_anchor,
    planned_anchor,
    tilt_from_accel,
)
from mcc_drake.control.kinematics import RobotKinematics
from mcc_drake.control.so3 import exp_so3, log_so3, matrix_to_rpy, rpy_to_matrix
from mcc_drake.errors import ConfigError
from mcc_drake.models import jvrc1

# The filter math is tested with an IMU noise model that trusts the accelerometer (a bench
# IMU); the defaults trust it less because a humanoid's pelvis accelerates (see ImuEkfConfig).
LAB_IMU = dict(accel_noise=0.5, initial_bias_std=0.02, gyro_bias_random_walk=1e-4)

DT = 0.005
E_Z = np.array([0.0, 0.0, 1.0])


@dataclass
class Constraint:
    vertices_W: np.ndarray


@dataclass
class Contact:
    limb: str
    constraint: Constraint
    weight: float
    X_WC: np.ndarray | None = None


@pytest.fixture(scope="module")
def kin():
    return RobotKinematics.jvrc1()


def simulate_imu(ekf, R0, omega_fn, bias, steps, rng, gyro_std=0.01, accel_std=0.05):
    """Integrate the true orientation and feed noisy, biased readings; returns the truth."""
    R = R0.copy()
    for k in range(steps):
        omega = omega_fn(k * DT)
        R = R @ exp_so3(omega * DT)
        ekf.predict(omega + bias + rng.normal(scale=gyro_std, size=3), DT)
        ekf.update(R.T @ (GRAVITY * E_Z) + rng.normal(scale=accel_std, size=3))
    return R


def tilt_error(R_true, R_est):
    """Roll/pitch part of the error: angle between the estimated and true world verticals."""
    return float(np.arccos(np.clip((R_true.T @ E_Z) @ (R_est.T @ E_Z), -1.0, 1.0)))


def test_tilt_from_accel_recovers_roll_and_pitch():
    rpy = np.array([0.2, -0.3, 0.7])
    R = rpy_to_matrix(rpy)
    R_est = tilt_from_accel(R.T @ (GRAVITY * E_Z), yaw=0.7)
    np.testing.assert_allclose(R_est, R, atol=1e-12)


def test_ekf_static_with_bias_converges_in_roll_pitch_and_observable_bias():
    rng = np.random.default_rng(0)
    R_true = rpy_to_matrix(np.array([0.1, -0.05, 0.3]))
    bias = np.array([0.01, -0.02, 0.005])
    # Start 0.11 rad off in tilt (yaw right), with an initial uncertainty that says so.
    ekf = ImuOrientationEkf(ImuEkfConfig(initial_orientation_std=0.1, **LAB_IMU))
    ekf.reset(rpy_to_matrix(np.array([0.0, 0.0, 0.3])))
    R = simulate_imu(ekf, R_true, lambda t: np.zeros(3), bias, 4000, rng)
    assert tilt_error(R, ekf.R_WI) < 5e-3
    # Only the bias part orthogonal to the vertical is observable while standing still.
    z_I = R.T @ E_Z
    bias_error = ekf.gyro_bias - bias
    assert np.linalg.norm(bias_error - (bias_error @ z_I) * z_I) < 2e-3


def test_ekf_tracks_a_moving_imu():
    rng = np.random.default_rng(1)
    bias = np.array([-0.015, 0.01, 0.0])

    def omega(t):
        return np.array([0.4 * np.sin(2.0 * t), 0.3 * np.cos(1.3 * t), 0.2])

    ekf = ImuOrientationEkf(ImuEkfConfig(**LAB_IMU))
    R0 = np.eye(3)
    errors = []
    R = R0
    for _ in range(30):
        R_next = simulate_imu(ekf, R, omega, bias, 100, rng)
        errors.append(tilt_error(R_next, ekf.R_WI))
        R = R_next
    assert max(errors[10:]) < 0.02  # after 5 s
    np.testing.assert_allclose(ekf.R_WI @ ekf.R_WI.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(ekf.gyro_bias[:2], bias[:2], atol=5e-3)


def test_yaw_drifts_with_the_vertical_bias_and_its_covariance_grows():
    """Gravity says nothing about yaw: a vertical gyro bias integrates into a yaw error."""
    rng = np.random.default_rng(2)
    bias = np.array([0.0, 0.0, 0.01])
    ekf = ImuOrientationEkf()
    P_yaw0 = ekf.P[2, 2]
    R = simulate_imu(ekf, np.eye(3), lambda t: np.zeros(3), bias, 2000, rng, gyro_std=1e-4)
    yaw_error = log_so3(ekf.R_WI @ R.T)[2]
    assert abs(yaw_error - 0.01 * 10.0) < 0.02
    assert tilt_error(R, ekf.R_WI) < 5e-3
    assert ekf.P[2, 2] > P_yaw0


def test_accel_update_is_skipped_when_far_from_gravity():
    ekf = ImuOrientationEkf()
    before = ekf.R_WI.copy()
    assert not ekf.update(np.array([5.0, 0.0, 15.0]))
    np.testing.assert_array_equal(ekf.R_WI, before)
    assert ekf.update(np.array([0.5, 0.0, 9.8]))


def test_ekf_vector_round_trip():
    ekf = ImuOrientationEkf()
    ekf.reset(exp_so3(np.array([0.1, 0.2, 0.3])), np.array([0.01, 0.02, 0.03]))
    ekf.predict(np.array([0.1, 0.0, 0.0]), DT)
    other = ImuOrientationEkf()
    other.load_vector(ekf.to_vector())
    np.testing.assert_array_equal(other.to_vector(), ekf.to_vector())
    assert ekf.to_vector().size == ImuOrientationEkf.VECTOR_SIZE


def test_ekf_step_is_a_pure_step_equal_to_the_filter():
    """The estimator's step: a new flat state from the old one, which it leaves unchanged,
    equal to the filter object's predict + update on the same readings."""
    cfg = ImuEkfConfig()
    accel = np.array([0.3, -0.2, GRAVITY])
    x0 = ekf_reset_vector(accel, cfg)
    np.testing.assert_allclose(x0[:9].reshape(3, 3), tilt_from_accel(accel))
    ekf = ImuOrientationEkf(cfg)
    ekf.reset(tilt_from_accel(accel))
    x, before = x0, x0.copy()
    for k in range(50):
        gyro = np.array([0.05, -0.02, 0.01 * k])
        x_next = ekf_step(x, gyro, accel, DT, cfg, accel_noise=0.5 if k < 10 else None)
        np.testing.assert_array_equal(x, before)  # the input state is not touched
        ekf.predict(gyro, DT)
        ekf.update(accel, 0.5 if k < 10 else None)
        np.testing.assert_array_equal(x_next, ekf.to_vector())
        x, before = x_next, x_next.copy()


def test_ekf_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="accel_noise"):
        ImuEkfConfig(accel_noise=0.0)


def random_state(kin, rng):
    joints = jvrc1.initial_joint_vector() + rng.uniform(-0.3, 0.3, kin.num_joints)
    joints = np.clip(joints, kin.joint_lower, kin.joint_upper)
    R_WB = exp_so3(rng.normal(scale=0.3, size=3))
    p_WB = rng.uniform(-1.0, 1.0, 3)
    return joints, R_WB, p_WB


def planned_contacts(kin, q, rng, limbs=("left_foot", "right_foot", "right_elbow")):
    """Contacts placed where the limbs are at q: a rectangle around an offset in each frame."""
    kin.update(q)
    contacts = []
    for limb in limbs:
        X_WC = kin.limb_pose(limb).copy()
        centre_C = np.array([*rng.uniform(-0.03, 0.03, 2), 0.0])
        corners_C = centre_C + np.array(
            [[0.1, 0.04, 0], [-0.1, 0.04, 0], [-0.1, -0.04, 0], [0.1, -0.04, 0]]
        )
        vertices_W = corners_C @ X_WC[:3, :3].T + X_WC[:3, 3]
        contacts.append(Contact(limb, Constraint(vertices_W), rng.uniform(0.2, 1.0), X_WC))
    return contacts


def test_anchor_placement_recovers_the_base_position(kin):
    rng = np.random.default_rng(3)
    estimator = FloatingBaseEstimator(kin)
    for _ in range(10):
        joints, R_WB, p_WB = random_state(kin, rng)
        q_true = kin.configuration(p_WB, R_WB, joints)
        contacts = planned_contacts(kin, q_true, rng)
        est = estimator.estimate(
            joints, np.zeros_like(joints), R_WB, np.zeros(3), anchor_points(contacts), np.zeros(3)
        )
        np.testing.assert_allclose(est.q[:3], p_WB, atol=1e-10)
        kin.update(q_true)
        np.testing.assert_allclose(est.x[:3], kin.com(), atol=1e-10)
        np.testing.assert_allclose(est.x[3:6], matrix_to_rpy(R_WB), atol=1e-12)


def test_anchor_velocity_is_zero_and_base_velocity_matches_finite_difference(kin):
    rng = np.random.default_rng(4)
    estimator = FloatingBaseEstimator(kin)
    joints, R_WB, p_WB = random_state(kin, rng)
    qdot = rng.normal(scale=0.5, size=kin.num_joints)
    omega_B = rng.normal(scale=0.3, size=3)
    q_true = kin.configuration(p_WB, R_WB, joints)
    contacts = planned_contacts(kin, q_true, rng)
    points = anchor_points(contacts)
    est = estimator.estimate(joints, qdot, R_WB, omega_B, points, np.zeros(3))
    kin.update(est.q)
    _, J_A = kinematic_anchor(kin, points)
    np.testing.assert_allclose(J_A @ est.v, 0.0, atol=1e-10)
    h = 1e-5

    def place(sign):
        R = R_WB @ exp_so3(sign * h * omega_B)
        return estimator.estimate(joints + sign * h * qdot, qdot, R, omega_B, points, np.zeros(3))

    plus, minus = place(1.0), place(-1.0)
    np.testing.assert_allclose((plus.q[:3] - minus.q[:3]) / (2 * h), R_WB @ est.v[:3], atol=1e-6)
    np.testing.assert_allclose((plus.x[:3] - minus.x[:3]) / (2 * h), est.x[6:9], atol=1e-6)
    np.testing.assert_allclose(est.x[9:12], R_WB @ omega_B, atol=1e-12)


def test_anchor_weights_pair_planned_and_kinematic_points(kin):
    """Per-contact anchor weights (weight x planned force) are used for both averages, and a
    contact of zero weight drops out."""
    rng = np.random.default_rng(5)
    joints, R_WB, p_WB = random_state(kin, rng)
    contacts = planned_contacts(kin, kin.configuration(p_WB, R_WB, joints), rng)
    contacts[0].anchor_weight = 300.0
    contacts[1].anchor_weight = 10.0
    contacts[2].anchor_weight = 0.0
    points = anchor_points(contacts)
    assert [p.limb for p in points] == [contacts[0].limb, contacts[1].limb]
    expected = (300.0 * points[0].p_W + 10.0 * points[1].p_W) / 310.0
    np.testing.assert_allclose(planned_anchor(points), expected)
    est = FloatingBaseEstimator(kin).estimate(
        joints, np.zeros_like(joints), R_WB, np.zeros(3), points, np.zeros(3)
    )
    np.testing.assert_allclose(est.q[:3], p_WB, atol=1e-10)


def test_without_contacts_the_base_keeps_its_last_position(kin):
    joints = jvrc1.initial_joint_vector()
    est = FloatingBaseEstimator(kin).estimate(
        joints, np.zeros_like(joints), np.eye(3), np.zeros(3), [], np.array([1.0, 2.0, 3.0])
    )
    np.testing.assert_allclose(est.q[:3], [1.0, 2.0, 3.0])
    assert np.all(np.isfinite(est.x))


def test_contact_without_planned_pose_uses_the_frame_origin(kin):
    q = jvrc1.initial_configuration()
    kin.update(q)
    contacts = [
        Contact(f, Constraint(kin.limb_pose(f)[:3, 3][None, :]), 1.0)
        for f in ("left_foot", "right_foot")
    ]
    points = anchor_points(contacts)
    np.testing.assert_allclose(points[0].p_C, 0.0)
    p_WA, _ = kinematic_anchor(kin, points)
    np.testing.assert_allclose(p_WA, planned_anchor(points), atol=1e-12)
    _, R_WB = kin.base_pose(q)
    np.testing.assert_allclose(pin.XYZQUATToSE3(q[:7]).rotation, R_WB)


def _numpy_predict(R, b, P, gyro, dt, c):
    """The EKF steps written with numpy and Pinocchio (the compiled kernels must agree)."""
    dR = pin.exp3((gyro - b) * dt)
    F = np.eye(6)
    F[:3, :3], F[:3, 3:] = dR.T, -dt * np.eye(3)
    Q = np.diag([c.gyro_noise_density**2 * dt] * 3 + [c.gyro_bias_random_walk**2 * dt] * 3)
    return R @ dR, b, F @ P @ F.T + Q


def _numpy_update(R, b, P, accel, sigma):
    z_meas, z_pred = accel / np.linalg.norm(accel), R.T @ np.array([0.0, 0.0, 1.0])
    H = np.zeros((3, 6))
    H[:, :3] = [[0, -z_pred[2], z_pred[1]], [z_pred[2], 0, -z_pred[0]],
                [-z_pred[1], z_pred[0], 0]]
    K = np.linalg.solve(H @ P @ H.T + sigma**2 * np.eye(3), H @ P).T
    dx = K @ (z_meas - z_pred)
    R = R @ pin.exp3(dx[:3])
    I_KH = np.eye(6) - K @ H
    P = I_KH @ P @ I_KH.T + sigma**2 * K @ K.T
    return 0.5 * R @ (3.0 * np.eye(3) - R.T @ R), b + dx[3:], P


def test_compiled_ekf_steps_equal_the_numpy_formulation():
    rng = np.random.default_rng(5)
    ekf = ImuOrientationEkf()
    c = ekf.config
    ekf.reset(rpy_to_matrix(np.array([0.1, -0.05, 0.7])), np.array([0.01, -0.02, 0.005]))
    R, b, P = ekf.R_WI.copy(), ekf.gyro_bias.copy(), ekf.P.copy()
    for k in range(300):
        # rates from still (series branch of exp3) to fast turns; a few gated readings
        gyro = rng.normal(0.0, 10.0 ** rng.uniform(-6, 0.5), 3)
        accel = R.T @ [0, 0, GRAVITY] + rng.normal(0.0, 4.0 if k % 7 == 0 else 0.3, 3)
        ekf.predict(gyro, 0.005)
        R, b, P = _numpy_predict(R, b, P, gyro, 0.005, c)
        sigma = c.accel_noise / GRAVITY
        applied = ekf.update(accel)
        assert applied == (abs(np.linalg.norm(accel) - GRAVITY) <= c.accel_magnitude_gate)
        if applied:
            R, b, P = _numpy_update(R, b, P, accel, sigma)
        np.testing.assert_allclose(ekf.R_WI, R, rtol=0, atol=1e-13)
        np.testing.assert_allclose(ekf.gyro_bias, b, rtol=0, atol=1e-13)
        np.testing.assert_allclose(ekf.P, P, rtol=1e-10, atol=1e-18)


def test_compiled_kinematic_anchor_and_anchor_cache_equal_the_numpy_functions(kin):
    """kinematic_anchor_compiled (what the estimator runs) against kinematic_anchor, and
    AnchorPointCache against anchor_points, on random configurations and contact sets; the
    cache recomputes when a contact's constraint or pose object changes."""
    from mcc_drake.control.estimation import AnchorPointCache, kinematic_anchor_compiled

    rng = np.random.default_rng(8)
    cache = AnchorPointCache()
    for _ in range(20):
        joints, R_WB, p_WB = random_state(kin, rng)
        q = kin.configuration(p_WB, R_WB, joints)
        contacts = planned_contacts(kin, q, rng)
        reference = anchor_points(contacts)
        for _ in range(2):  # a miss, then a hit on the same objects
            points, finite = cache(contacts)
            assert finite and [p.limb for p in points] == [p.limb for p in reference]
            for p, r in zip(points, reference, strict=True):
                np.testing.assert_array_equal(p.p_W, r.p_W)
                np.testing.assert_array_equal(p.p_C, r.p_C)
                assert p.weight == r.weight
        kin.update(q)
        p_ref, J_ref = kinematic_anchor(kin, reference)
        p_WA, J_A = kinematic_anchor_compiled(kin, points)
        np.testing.assert_allclose(p_WA, p_ref, rtol=0, atol=1e-14)
        np.testing.assert_allclose(J_A, J_ref, rtol=0, atol=1e-14)


def test_compiled_estimate_is_bitwise_equal_to_the_numpy_estimate(kin):
    """FloatingBaseEstimator.estimate_from_imu (what the StateEstimator runs) against its
    specification, the numpy orientation steps + estimate: equal bit for bit (a rounding
    difference in the estimate can flip a later decision of the controller), with 0-3 anchor
    points, without and with a prediction horizon."""
    from mcc_drake.control.estimation import AnchorPointCache

    rng = np.random.default_rng(11)
    estimator, cache = FloatingBaseEstimator(kin), AnchorPointCache()
    for trial in range(60):
        joints, R_WB, p_WB = random_state(kin, rng)
        contacts = planned_contacts(kin, kin.configuration(p_WB, R_WB, joints), rng)
        anchor = cache.arrays(contacts[: trial % 4])
        R_WI = exp_so3(rng.normal(scale=0.1, size=3)) @ R_WB @ kin.R_BI
        bias, gyro = rng.normal(scale=0.01, size=3), rng.normal(scale=0.5, size=3)
        rates = rng.normal(scale=0.5, size=kin.num_joints)
        horizon = (0.0, 0.03)[trial % 2]
        fallback = rng.normal(size=3)
        new = estimator.estimate_from_imu(joints, rates, R_WI, bias, gyro, horizon, anchor,
                                          fallback)
        omega_I, R, q_joints = gyro - bias, R_WI, joints
        if horizon > 0.0:
            R, q_joints = R_WI @ exp_so3(omega_I * horizon), joints + rates * horizon
        ref = estimator.estimate(q_joints, rates, R @ kin.R_BI.T, kin.R_BI @ omega_I,
                                 anchor.points(), fallback)
        np.testing.assert_array_equal(new.q, ref.q)
        np.testing.assert_array_equal(new.v, ref.v)
        np.testing.assert_array_equal(new.x, ref.x)
        if not anchor.limbs:
            np.testing.assert_array_equal(new.q[:3], fallback)


def test_anchor_arrays_are_the_cached_points_memoized_on_the_contacts(kin):
    from mcc_drake.control.estimation import AnchorPointCache

    rng = np.random.default_rng(12)
    joints, R_WB, p_WB = random_state(kin, rng)
    contacts = planned_contacts(kin, kin.configuration(p_WB, R_WB, joints), rng)
    contacts[2].weight = 0.0  # left out, as by anchor_points
    cache = AnchorPointCache()
    arrays = cache.arrays(contacts)
    reference = anchor_points(contacts)
    assert arrays.finite and arrays.limbs == tuple(p.limb for p in reference)
    np.testing.assert_array_equal(arrays.p_W, [p.p_W for p in reference])
    np.testing.assert_array_equal(arrays.p_C, [p.p_C for p in reference])
    np.testing.assert_array_equal(arrays.weights, [p.weight for p in reference])
    assert cache.arrays(contacts) is arrays  # the same list
    assert cache.arrays(list(contacts)) is arrays  # the same contact objects and weights
    changed = [Contact(c.limb, c.constraint, c.weight * 0.5, c.X_WC) for c in contacts]
    other = cache.arrays(changed)
    assert other is not arrays
    np.testing.assert_array_equal(other.weights, arrays.weights * 0.5)
    moved = [Contact(c.limb, Constraint(c.constraint.vertices_W + 0.1), c.weight, c.X_WC)
             for c in contacts]
    np.testing.assert_allclose(cache.arrays(moved).p_W, arrays.p_W + 0.1, rtol=0, atol=1e-15)
    bad = [Contact(contacts[0].limb, Constraint(np.full((4, 3), np.nan)), 1.0, contacts[0].X_WC)]
    assert not cache.arrays(bad).finite


def test_ekf_step_into_is_ekf_step_in_place():
    from mcc_drake.control.estimation import ekf_step_into

    cfg = ImuEkfConfig()
    accel = np.array([0.3, -0.2, GRAVITY])
    state = np.concatenate((ekf_reset_vector(accel, cfg), [7.0, 8.0]))  # with a tail
    for k in range(20):
        gyro = np.array([0.05, -0.02, 0.01 * k])
        expected = ekf_step(state[:48], gyro, accel, DT, cfg)
        ekf_step_into(state[:48], gyro, accel, DT, cfg)
        np.testing.assert_array_equal(state[:48], expected)
        np.testing.assert_array_equal(state[48:], [7.0, 8.0])


def test_inputs_finite_checks_joints_rates_and_the_imu_readings():
    from mcc_drake.control.anchor_kernels import inputs_finite

    joints, rates, imu = np.zeros(3), np.zeros(3), np.zeros(10)
    assert inputs_finite(joints, rates, imu)
    imu[:4] = np.nan  # the IMU quaternion is not used
    assert inputs_finite(joints, rates, imu)
    for array, i in ((joints, 1), (rates, 2), (imu, 4), (imu, 9)):
        array[i] = np.inf
        assert not inputs_finite(joints, rates, imu)
        array[i] = 0.0
