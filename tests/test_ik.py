import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import minimize

from mcc_drake.control.ik import (
    IkTargets,
    LimbTask,
    WholeBodyIk,
    WholeBodyIkConfig,
    pose_error,
    reanchor_base,
)
from mcc_drake.control.ik_reference import solve_box_qp
from mcc_drake.control.kinematics import RobotKinematics
from mcc_drake.control.so3 import exp_so3, rpy_to_matrix
from mcc_drake.errors import ConfigError
from mcc_drake.models import jvrc1


@pytest.fixture(scope="module")
def kin():
    return RobotKinematics.jvrc1()


@pytest.fixture
def q0():
    return jvrc1.initial_configuration()


def feet_tasks(kin, q):
    kin.update(q)
    return {f: LimbTask(kin.limb_pose(f).copy()) for f in ("left_foot", "right_foot")}


def run(ik, q, targets, ticks):
    for _ in range(ticks):
        result = ik.solve(q, targets)
        q = result.q_next
    return q, ik.solve(q, targets)


def test_box_qp_matches_kkt_and_a_reference_solver():
    rng = np.random.default_rng(0)
    for _ in range(20):
        n = 12
        M = rng.normal(size=(n + 4, n))
        H = M.T @ M + 1e-3 * np.eye(n)
        g = rng.normal(size=n) * 5.0
        lower = -rng.uniform(0.1, 1.0, n)
        upper = rng.uniform(0.1, 1.0, n)
        lower[:2], upper[:2] = -np.inf, np.inf
        x, _ = solve_box_qp(H, g, lower, upper)
        assert np.all(x >= lower) and np.all(x <= upper)
        grad = H @ x - g
        interior = (x > lower + 1e-9) & (x < upper - 1e-9)
        np.testing.assert_allclose(grad[interior], 0.0, atol=1e-8)
        assert np.all(grad[np.isclose(x, lower)] >= -1e-8)
        assert np.all(grad[np.isclose(x, upper)] <= 1e-8)
        ref = minimize(
            lambda y, H=H, g=g: 0.5 * y @ H @ y - g @ y,
            np.zeros(n),
            jac=lambda y, H=H, g=g: H @ y - g,
            bounds=list(zip(lower, upper, strict=True)),
            method="L-BFGS-B",
            options={"ftol": 1e-15, "gtol": 1e-12},
        )
        np.testing.assert_allclose(x, ref.x, atol=1e-4)


def test_limb_jacobian_matches_finite_difference(kin, q0):
    rng = np.random.default_rng(1)
    v = rng.normal(size=kin.model.nv)
    h = 1e-4  # central differences
    for limb in ("right_foot", "left_elbow", "right_hand"):
        kin.update(q0)
        J = kin.limb_jacobian(limb)
        kin.update(pin.integrate(kin.model, q0, h * v))
        X_plus = kin.limb_pose(limb).copy()
        kin.update(pin.integrate(kin.model, q0, -h * v))
        X_minus = kin.limb_pose(limb)
        np.testing.assert_allclose(pose_error(X_plus, X_minus) / (2 * h), J @ v, atol=1e-6)
    kin.update(q0)
    Jc = kin.com_jacobian().copy()
    kin.update(pin.integrate(kin.model, q0, h * v))
    c_plus = kin.com()
    kin.update(pin.integrate(kin.model, q0, -h * v))
    np.testing.assert_allclose((c_plus - kin.com()) / (2 * h), Jc @ v, atol=1e-6)


def test_com_task_alone_converges(kin, q0):
    ik = WholeBodyIk(kin, kin.joints(q0), period=0.005)
    kin.update(q0)
    target = kin.com() + np.array([0.03, -0.02, -0.04])
    _, result = run(ik, q0, IkTargets(com_W=target, R_WB=None), 150)
    assert np.linalg.norm(result.com_error) < 1e-3


def test_base_orientation_task_alone_converges(kin, q0):
    ik = WholeBodyIk(kin, kin.joints(q0), period=0.005)
    R_target = rpy_to_matrix(np.array([0.1, -0.15, 0.3]))
    _, result = run(ik, q0, IkTargets(com_W=None, R_WB=R_target), 150)
    assert np.linalg.norm(result.base_rotation_error) < 1e-4


def test_foot_pose_task_converges_with_com_and_other_foot(kin, q0):
    ik = WholeBodyIk(kin, kin.joints(q0), period=0.005)
    tasks = feet_tasks(kin, q0)
    com = kin.com() + np.array([0.0, 0.06, 0.0])  # over the left foot
    X = tasks["right_foot"].X_WC.copy()
    X[:3, 3] += [0.05, -0.02, 0.06]
    X[:3, :3] = exp_so3(np.array([0.0, 0.15, 0.1])) @ X[:3, :3]
    tasks["right_foot"] = LimbTask(X, np.zeros(6), in_contact=False)
    _, result = run(ik, q0, IkTargets(com_W=com, R_WB=np.eye(3), limbs=tasks), 200)
    for limb, error in result.limb_errors.items():
        assert np.abs(error).max() < 1e-3, limb
    assert np.linalg.norm(result.com_error) < 2e-3


def test_velocity_feedforward_tracks_a_moving_target_without_lag(kin, q0):
    ik = WholeBodyIk(kin, kin.joints(q0), period=0.005)
    dt = ik.period
    kin.update(q0)
    c0 = kin.com()
    speed = np.array([0.1, 0.0, 0.0])
    q = q0
    for k in range(60):
        targets = IkTargets(com_W=c0 + speed * k * dt, R_WB=np.eye(3), com_velocity_W=speed)
        q = ik.solve(q, targets).q_next
    kin.update(q)
    np.testing.assert_allclose(kin.com(), c0 + speed * 60 * dt, atol=5e-4)


def test_conflicting_tasks_respect_weights(kin, q0):
    """An unreachable CoM target against fixed feet: the heavier task keeps the smaller error."""
    tasks = feet_tasks(kin, q0)
    far = kin.com() + np.array([0.0, 0.0, -0.6])
    errors = {}
    for name, w_com, w_feet in (("feet_win", 1e2, 1e4), ("com_wins", 1e4, 1e2)):
        config = WholeBodyIkConfig(
            com_weight=w_com, contact_position_weight=w_feet, contact_rotation_weight=w_feet
        )
        ik = WholeBodyIk(kin, kin.joints(q0), config, period=0.005)
        _, result = run(ik, q0, IkTargets(com_W=far, R_WB=None, limbs=tasks), 150)
        feet = max(np.linalg.norm(e[3:]) for e in result.limb_errors.values())
        errors[name] = (np.linalg.norm(result.com_error), feet)
    assert errors["feet_win"][1] < errors["com_wins"][1]
    assert errors["com_wins"][0] < errors["feet_win"][0]


def test_limits_never_violated_with_far_targets(kin, q0):
    rng = np.random.default_rng(2)
    ik = WholeBodyIk(kin, kin.joints(q0), period=0.005)
    vmax = kin.joint_velocity_limit
    dt = ik.period
    for trial in range(3):
        kin.update(q0)
        tasks = {}
        for limb in ("right_foot", "left_hand", "right_elbow"):
            X = np.eye(4)
            X[:3, :3] = exp_so3(rng.normal(size=3))
            X[:3, 3] = kin.limb_pose(limb)[:3, 3] + rng.uniform(-1.5, 1.5, 3)
            tasks[limb] = LimbTask(X, rng.normal(size=6), in_contact=bool(trial % 2))
        targets = IkTargets(
            com_W=rng.uniform(-2.0, 2.0, 3), R_WB=exp_so3(rng.normal(size=3) * 2.0), limbs=tasks
        )
        q = q0
        for _ in range(80):
            q_next = ik.solve(q, targets).q_next
            joints, joints_next = kin.joints(q), kin.joints(q_next)
            assert np.all(joints_next >= kin.joint_lower) and np.all(joints_next <= kin.joint_upper)
            assert np.all(np.abs(joints_next - joints) <= vmax * dt * (1 + 1e-9))
            q = q_next
        assert np.isfinite(q).all()


def test_joints_start_outside_limits_are_brought_back(kin, q0):
    ik = WholeBodyIk(kin, kin.joints(q0), period=0.005)
    q = q0.copy()
    i = kin.joint_q_index[3]  # R_KNEE
    q[i] = kin.joint_upper[3] + 0.2
    q_next = ik.solve(q, IkTargets(com_W=None, R_WB=None)).q_next
    assert q_next[i] <= kin.joint_upper[3]


def test_posture_task_returns_to_the_initial_posture(kin, q0):
    ik = WholeBodyIk(kin, kin.joints(q0), period=0.005)
    q = q0.copy()
    q[kin.joint_q_index[20]] += 0.3  # right shoulder yaw
    # 7.5 s: the posture task is a soft regularizer (1/s).
    q, _ = run(ik, q, IkTargets(com_W=None, R_WB=None), 1500)
    assert abs(kin.joints(q)[20] - kin.joints(q0)[20]) < 1e-2


def test_reanchor_base_moves_toward_the_estimate(kin, q0):
    q_est = q0.copy()
    q_est[:7] = pin.SE3ToXYZQUAT(pin.SE3(exp_so3(np.array([0.0, 0.2, 0.0])), np.array([0.1, 0, 0])))
    half = reanchor_base(kin, q0, q_est, 0.5)
    full = reanchor_base(kin, q0, q_est, 1.0)
    np.testing.assert_allclose(full[:3], q_est[:3], atol=1e-12)
    assert 0.0 < half[0] < q_est[0]
    np.testing.assert_array_equal(reanchor_base(kin, q0, q_est, 0.0), q0)


def test_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="com_gain"):
        WholeBodyIkConfig(com_gain=1.5)
    with pytest.raises(ConfigError, match="period"):
        WholeBodyIk(RobotKinematics.jvrc1(), np.zeros(44), period=-1.0)


def test_compiled_log3_and_limb_rows_equal_pinocchio_and_numpy():
    from mcc_drake.control import ik_kernels

    rng = np.random.default_rng(11)
    for k in range(300):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        # near identity (series branch), generic, and near pi (the axis branch)
        angle = [1e-8, 1e-3, rng.uniform(0.0, np.pi), np.pi - 1e-6][k % 4]
        R = exp_so3(angle * axis)
        np.testing.assert_allclose(ik_kernels.log3(R), pin.log3(R), rtol=0, atol=1e-9)
    X_t, X = np.eye(4), np.eye(4)
    X_t[:3, :3], X_t[:3, 3] = exp_so3(rng.normal(size=3)), rng.normal(size=3)
    X[:3, :3], X[:3, 3] = exp_so3(rng.normal(size=3)), rng.normal(size=3)
    J, V = np.asfortranarray(rng.normal(size=(6, 38))), rng.normal(size=6)
    A, b = np.zeros((6, 38)), np.zeros(6)
    e = ik_kernels.limb_task_rows(X_t, X, J, 100.0, V, 4.0, 9.0, A, b)
    e_ref = np.concatenate([pin.log3(X_t[:3, :3] @ X[:3, :3].T), X_t[:3, 3] - X[:3, 3]])
    np.testing.assert_allclose(e, e_ref, rtol=0, atol=1e-12)
    target = 100.0 * e_ref + V
    np.testing.assert_allclose(b, np.r_[3.0 * target[3:], 2.0 * target[:3]], atol=1e-10)
    np.testing.assert_array_equal(A, J * np.r_[3.0, 3.0, 3.0, 2.0, 2.0, 2.0][:, None])


def test_compiled_velocity_qp_and_bounds_equal_the_numpy_formulation(kin, q0):
    """ik_kernels.velocity_bounds / velocity_qp (what WholeBodyIk.solve runs) against
    WholeBodyIk._bounds and solve_box_qp on the assembled H, g: random task rows and joint
    angles near and outside the limits, so that many bounds are active."""
    from mcc_drake.control import ik_kernels

    rng = np.random.default_rng(5)
    ik = WholeBodyIk(kin, kin.joints(q0), period=0.005)
    nv, iv = kin.model.nv, ik._iv
    active_seen = 0
    for k in range(60):
        joints = rng.uniform(ik._q_min - 0.02, ik._q_max + 0.02)
        lower, upper = np.empty(nv), np.empty(nv)
        ik_kernels.velocity_bounds(joints, ik._q_min, ik._q_max, ik._qdot_max, ik.period, iv,
                                   lower, upper)
        ref_lower, ref_upper = ik._bounds(joints)
        np.testing.assert_array_equal(lower, ref_lower)
        np.testing.assert_array_equal(upper, ref_upper)
        A = rng.normal(size=(30, nv))
        b = rng.normal(size=30) * (1.0 + 50.0 * (k % 3))
        posture_g = rng.normal(size=len(iv))
        v = np.empty(nv)
        active = ik_kernels.velocity_qp(A, b, 1e-6, iv, ik._posture_w, posture_g, lower, upper,
                                        60, v)
        H = A.T @ A + 1e-6 * np.eye(nv)
        H[iv, iv] += ik._posture_w
        g = A.T @ b
        g[iv] += posture_g
        x, ref_active = solve_box_qp(H, g, lower, upper, 60)
        assert active == ref_active
        np.testing.assert_allclose(v, x, rtol=0, atol=1e-9 * max(1.0, np.abs(x).max()))
        active_seen += active
    assert active_seen > 60  # the active-set path ran, not only the unconstrained solve


def test_contact_being_made_blends_from_the_swing_weights(kin, q0):
    """A limb whose swing ended short of its target against the CoM task (a conflict): its
    contact task switched on at once moves the body in a jump, blended with its plan weight
    over the ramp (LimbTask.contact_blend) it moves as smoothly as before, to the same end."""
    ik = WholeBodyIk(kin, kin.joints(q0), WholeBodyIkConfig(blend_contacts_being_made=True),
                     period=0.005)
    tasks = feet_tasks(kin, q0)
    X = tasks["right_foot"].X_WC.copy()
    X[:3, 3] += [0.0, -0.3, 0.05]  # a wide step
    far = kin.com() + np.array([0.0, 0.1, 0.0])  # over the left foot: not reachable with it
    tasks["right_foot"] = LimbTask(X, np.zeros(6), in_contact=False)
    q_swing, swing = run(ik, q0, IkTargets(com_W=far, R_WB=np.eye(3), limbs=tasks), 300)
    swing_error = np.linalg.norm(swing.limb_errors["right_foot"][3:])
    assert swing_error > 5e-3  # the conflict the swing leaves
    # Blend 0 is the swing task, blend 1 the contact task.
    for blend, in_contact in ((0.0, False), (1.0, True)):
        tasks["right_foot"] = LimbTask(X, np.zeros(6), in_contact, contact_blend=blend)
        a = ik.solve(q_swing, IkTargets(com_W=far, R_WB=np.eye(3), limbs=tasks)).v
        tasks["right_foot"] = LimbTask(X, np.zeros(6), in_contact)
        b = ik.solve(q_swing, IkTargets(com_W=far, R_WB=np.eye(3), limbs=tasks)).v
        np.testing.assert_allclose(a, b, atol=1e-9)
    ramp_ticks = 60
    steps, ends = {}, {}
    for name in ("switched", "blended"):
        q, largest = q_swing, 0.0
        for k in range(ramp_ticks + 200):
            blend = min(k / ramp_ticks, 1.0) if name == "blended" else 1.0
            tasks["right_foot"] = LimbTask(X, None, True, contact_blend=blend)
            q_next = ik.solve(q, IkTargets(com_W=far, R_WB=np.eye(3), limbs=tasks)).q_next
            largest = max(largest, np.abs(kin.joints(q_next) - kin.joints(q)).max())
            q = q_next
        steps[name], ends[name] = largest, q
    assert steps["blended"] < 0.25 * steps["switched"], steps
    np.testing.assert_allclose(kin.joints(ends["blended"]), kin.joints(ends["switched"]),
                               atol=3e-3)  # null-space drift of the posture task


def test_contact_blend_is_ignored_unless_enabled(kin, q0):
    """Default config: a contact task is a contact task whatever its contact_blend."""
    ik = WholeBodyIk(kin, kin.joints(q0), period=0.005)
    tasks = feet_tasks(kin, q0)
    X = tasks["right_foot"].X_WC.copy()
    X[:3, 3] += [0.0, -0.05, 0.02]
    v = []
    for blend in (0.0, 1.0):
        tasks["right_foot"] = LimbTask(X, None, True, contact_blend=blend)
        v.append(ik.solve(q0, IkTargets(com_W=None, R_WB=None, limbs=tasks)).v)
    np.testing.assert_array_equal(v[0], v[1])


def test_compiled_task_rows_equal_the_reference_assembly(kin, q0):
    """WholeBodyIk._tasks (one ik_kernels.task_rows call on the stacked limb data) against
    _tasks_reference (numpy, one kernel call per limb): contact, swing and orientation-only
    limbs, a contact being made with the blend on, CoM and base tasks on and off."""
    rng = np.random.default_rng(8)
    for config in (WholeBodyIkConfig(), WholeBodyIkConfig(blend_contacts_being_made=True)):
        ik = WholeBodyIk(kin, kin.joints(q0), config, period=0.005)
        for k in range(12):
            q = np.array(q0)
            q[7:] += rng.normal(scale=0.2, size=q.size - 7)
            q[:3] += rng.normal(scale=0.05, size=3)
            q[3:7] = pin.SE3ToXYZQUAT(pin.SE3(exp_so3(rng.normal(scale=0.2, size=3)),
                                              np.zeros(3)))[3:]
            kin.update(q)
            limbs = {}
            for i, limb in enumerate(sorted(kin.limb_frame_id)[: 1 + k % 4]):
                X = kin.limb_pose(limb).copy()
                X[:3, :3] = exp_so3(rng.normal(scale=0.1, size=3)) @ X[:3, :3]
                X[:3, 3] += rng.normal(scale=0.02, size=3)
                in_contact = (i + k) % 3 != 0
                limbs[limb] = LimbTask(X, None if in_contact else rng.normal(size=6),
                                       in_contact, track_position=(i + k) % 4 != 1,
                                       contact_blend=[1.0, 0.3, 0.0][(i + k) % 3])
            targets = IkTargets(
                com_W=None if k % 5 == 4 else kin.com() + rng.normal(scale=0.02, size=3),
                R_WB=None if k % 6 == 5 else exp_so3(rng.normal(scale=0.1, size=3)),
                com_velocity_W=rng.normal(size=3), omega_W=rng.normal(size=3), limbs=limbs)
            A, b, com_error, base_error, errors = ik._tasks(q, targets)
            A_ref, b_ref, com_ref, base_ref, errors_ref = ik._tasks_reference(q, targets)
            np.testing.assert_allclose(A, A_ref, rtol=0, atol=1e-12)
            np.testing.assert_allclose(b, b_ref, rtol=1e-13, atol=1e-10)
            np.testing.assert_allclose(com_error, com_ref, rtol=0, atol=1e-15)
            np.testing.assert_allclose(base_error, base_ref, rtol=0, atol=1e-13)
            assert errors.shape == (len(limbs), 6)
            for row, limb in zip(errors, limbs, strict=True):
                np.testing.assert_allclose(row, errors_ref[limb], rtol=0, atol=1e-13)


def test_compiled_base_state_equals_commanded_base_state(kin, q0):
    from mcc_drake.control import ik_kernels
    from mcc_drake.control.ik import IK_INFO, IkState, commanded_base_state

    rng = np.random.default_rng(4)
    for _ in range(200):
        q = np.array(q0)
        q[3:7] = pin.SE3ToXYZQUAT(pin.SE3(exp_so3(rng.normal(scale=1.0, size=3)),
                                          np.zeros(3)))[3:]
        omega = rng.normal(size=3)
        out = np.empty(6)
        ik_kernels.base_state(np.ascontiguousarray(kin.base_pose(q)[1]), omega, out)
        ref = commanded_base_state(kin, IkState(q, True, np.zeros(IK_INFO.size), omega))
        np.testing.assert_array_equal(out, ref)


def test_compiled_rpy_matrix_equals_rpy_to_matrix():
    from mcc_drake.control import ik_kernels

    rng = np.random.default_rng(9)
    R = np.empty((3, 3))
    for _ in range(500):
        rpy = rng.uniform(-np.pi, np.pi, 3)
        ik_kernels.rpy_matrix(rpy, R)
        np.testing.assert_array_equal(R, rpy_to_matrix(rpy))
