"""Round trips of the floating-base conversions, and each engine's own convention checked on a
single free body (so the table in mcc_drake/conventions.py is verified, not assumed)."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from mcc_drake import conventions as cv


def random_state(rng: np.random.Generator, n_joints: int = 3):
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    q = np.concatenate([rng.normal(size=3), quat, rng.normal(size=n_joints)])
    v = rng.normal(size=6 + n_joints)
    return q, v


def test_quaternion_matrix_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        q, _ = random_state(rng)
        R = cv.quat_xyzw_to_matrix(q[3:7])
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
        back = cv.matrix_to_quat_xyzw(R)
        assert min(np.linalg.norm(back - q[3:7]), np.linalg.norm(back + q[3:7])) < 1e-12
        np.testing.assert_allclose(R, pin.Quaternion(q[3:7]).toRotationMatrix(), atol=1e-12)
        np.testing.assert_allclose(cv.quat_wxyz_to_matrix(cv.xyzw_to_wxyz(q[3:7])), R, atol=1e-12)


def test_matrix_to_quat_near_pi_rotations():
    for axis in np.eye(3):
        R = pin.exp3(np.pi * axis)
        np.testing.assert_allclose(cv.quat_wxyz_to_matrix(cv.matrix_to_quat_wxyz(R)), R, atol=1e-12)


@pytest.mark.parametrize(
    "fwd_q, back_q, fwd_v, back_v",
    [
        (cv.pin_to_drake_q, cv.drake_to_pin_q, cv.pin_to_drake_v, cv.drake_to_pin_v),
        (cv.pin_to_mujoco_q, cv.mujoco_to_pin_q, cv.pin_to_mujoco_v, cv.mujoco_to_pin_v),
    ],
)
def test_round_trips(fwd_q, back_q, fwd_v, back_v):
    rng = np.random.default_rng(1)
    for _ in range(20):
        q, v = random_state(rng)
        np.testing.assert_allclose(back_q(fwd_q(q)), q, atol=1e-15)
        np.testing.assert_allclose(back_v(q, fwd_v(q, v)), v, atol=1e-12)


def test_drake_mujoco_direct_round_trip():
    rng = np.random.default_rng(2)
    q, v = random_state(rng)
    qd, vd = cv.pin_to_drake_q(q), cv.pin_to_drake_v(q, v)
    qm, vm = cv.drake_to_mujoco_q(qd), cv.drake_to_mujoco_v(qd, vd)
    np.testing.assert_allclose(qm, cv.pin_to_mujoco_q(q), atol=1e-15)
    np.testing.assert_allclose(vm, cv.pin_to_mujoco_v(q, v), atol=1e-12)
    np.testing.assert_allclose(cv.mujoco_to_drake_q(qm), qd, atol=1e-15)
    np.testing.assert_allclose(cv.mujoco_to_drake_v(qm, vm), vd, atol=1e-12)


def _pin_free_body_velocity_world(q, v):
    """(w_W, v_W) of the origin of a Pinocchio free-flyer body."""
    model = pin.Model()
    model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    data = model.createData()
    pin.forwardKinematics(model, data, q, v)
    V = pin.getVelocity(model, data, 1, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return V.angular, V.linear


def test_engines_agree_with_the_table():
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import SpatialInertia

    rng = np.random.default_rng(3)
    q, v = random_state(rng, n_joints=0)
    w_W, v_W = _pin_free_body_velocity_world(q, v)

    plant = MultibodyPlant(0.0)
    body = plant.AddRigidBody("b", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, cv.pin_to_drake_q(q))
    plant.SetVelocities(ctx, cv.pin_to_drake_v(q, v))
    X_WB = plant.EvalBodyPoseInWorld(ctx, body)
    assert isinstance(X_WB, RigidTransform)
    np.testing.assert_allclose(X_WB.translation(), q[:3], atol=1e-12)
    np.testing.assert_allclose(X_WB.rotation().matrix(), cv.quat_xyzw_to_matrix(q[3:7]), atol=1e-12)
    V = plant.EvalBodySpatialVelocityInWorld(ctx, body)
    np.testing.assert_allclose(V.rotational(), w_W, atol=1e-12)
    np.testing.assert_allclose(V.translational(), v_W, atol=1e-12)

    m = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body name='b'><freejoint/><geom size='0.1'/></body>"
        "</worldbody></mujoco>"
    )
    d = mujoco.MjData(m)
    d.qpos[:] = cv.pin_to_mujoco_q(q)
    d.qvel[:] = cv.pin_to_mujoco_v(q, v)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.xpos[1], q[:3], atol=1e-12)
    np.testing.assert_allclose(d.xmat[1].reshape(3, 3), cv.quat_xyzw_to_matrix(q[3:7]), atol=1e-12)
    res = np.zeros(6)  # [w; v] at the body origin, world frame (flg_local = 0)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, 1, res, 0)
    np.testing.assert_allclose(res[:3], w_W, atol=1e-12)
    np.testing.assert_allclose(res[3:], v_W, atol=1e-12)
