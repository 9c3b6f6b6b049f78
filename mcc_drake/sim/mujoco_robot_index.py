"""Where the JVRC1 lives inside a MuJoCo model (index maps, servo kind, sensor frames), and the
ground-truth contact measurements built on it. Used by MujocoRobot; no Drake types here.

Everything is found by name (jvrc1.JOINT_NAMES, BASE_LINK, FOOT_LINKS, LIMB_FRAMES, the F/T
and IMU frame names), so a scene may add its own bodies and joints anywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from mcc_drake import conventions
from mcc_drake.control.so3 import cross
from mcc_drake.errors import ModelError
from mcc_drake.models import jvrc1
from mcc_drake.sim.mujoco_tactile import ContactSnapshot, robot_body_mask

_OBJ_BODY, _OBJ_SITE = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_SITE


def _id(model, obj, name: str) -> int:
    return mujoco.mj_name2id(model, obj, name)


def _frame_ref(model, name: str) -> tuple[int, int]:
    """(mjtObj, id) of a frame given as a site or, failing that, as a body."""
    for obj in (_OBJ_SITE, _OBJ_BODY):
        i = _id(model, obj, name)
        if i >= 0:
            return obj, i
    raise ModelError(f"frame '{name}' is neither a site nor a body of the MuJoCo model")


def _frame_pose(data, ref: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    obj, i = ref
    if obj == _OBJ_SITE:
        return data.site_xmat[i].reshape(3, 3), data.site_xpos[i]
    return data.xmat[i].reshape(3, 3), data.xpos[i]


class RobotIndex:
    """Index maps of the robot in an MjModel and the per-period read-outs built on them."""

    def __init__(self, model: mujoco.MjModel):
        self.base_body = _id(model, _OBJ_BODY, jvrc1.BASE_LINK)
        if self.base_body < 0:
            raise ModelError(f"base link '{jvrc1.BASE_LINK}' is not a body of the MuJoCo model")
        base_jnt = model.body_jntadr[self.base_body]
        if base_jnt < 0 or model.jnt_type[base_jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ModelError(f"'{jvrc1.BASE_LINK}' has no free joint in the MuJoCo model")
        self.base_qpos = model.jnt_qposadr[base_jnt] + np.arange(7)
        self.base_dof = model.jnt_dofadr[base_jnt] + np.arange(6)
        joint_ids = [_id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in jvrc1.JOINT_NAMES]
        missing = [n for n, j in zip(jvrc1.JOINT_NAMES, joint_ids, strict=True) if j < 0]
        if missing:
            raise ModelError(f"joints missing from the MuJoCo model: {missing}")
        self.qpos_adr = model.jnt_qposadr[joint_ids].copy()
        self.dof_adr = model.jnt_dofadr[joint_ids].copy()
        self.robot_bodies = robot_body_mask(model, jvrc1.BASE_LINK)
        self._init_servos(model, joint_ids)
        self._init_sensors(model)
        self._init_limbs(model)

    # ---- servos ---------------------------------------------------------------------------
    def _init_servos(self, model, joint_ids) -> None:
        """Position actuators (gain kp, bias -kp q - kd qdot) take q_cmd as ctrl; motors take
        the torque computed here from SERVO_GAINS."""
        by_joint = {
            int(model.actuator_trnid[a, 0]): a
            for a in range(model.nu)
            if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        }
        names = zip(jvrc1.JOINT_NAMES, joint_ids, strict=True)
        missing = [n for n, j in names if j not in by_joint]
        if missing:
            raise ModelError(f"joints without an actuator in the MuJoCo model: {missing}")
        self.actuator = np.array([by_joint[j] for j in joint_ids])
        position = model.actuator_biastype[self.actuator] == mujoco.mjtBias.mjBIAS_AFFINE
        if position.all():
            self.servo_in_model = True
        elif not position.any():
            self.servo_in_model = False
        else:
            raise ModelError("the robot's actuators mix position servos and motors")
        gains = np.array([jvrc1.SERVO_GAINS[n] for n in jvrc1.JOINT_NAMES])
        self.kp, self.kd = gains[:, 0], gains[:, 1]
        self._q_cmd = np.zeros(len(joint_ids))

    def set_servo_targets(self, data, q_cmd: np.ndarray) -> None:
        """Hold q_cmd (32,) [rad] for the coming steps."""
        self._q_cmd = q_cmd
        if self.servo_in_model:
            data.ctrl[self.actuator] = q_cmd

    def apply_servo_torques(self, data) -> None:
        """tau = kp (q_cmd - q) - kd qdot for motor actuators (no-op for position servos)."""
        if not self.servo_in_model:
            q, qd = data.qpos[self.qpos_adr], data.qvel[self.dof_adr]
            data.ctrl[self.actuator] = self.kp * (self._q_cmd - q) - self.kd * qd

    # ---- sensors --------------------------------------------------------------------------
    def _init_sensors(self, model) -> None:
        """IMU: MuJoCo gyro/accelerometer/framequat sensors on a site of the base link."""
        found = {}
        for s in range(model.nsensor):
            if model.sensor_objtype[s] != _OBJ_SITE:
                continue
            if model.site_bodyid[model.sensor_objid[s]] != self.base_body:
                continue
            adr = model.sensor_adr[s] + np.arange(model.sensor_dim[s])
            found.setdefault(int(model.sensor_type[s]), (adr, int(model.sensor_objid[s])))
        S = mujoco.mjtSensor
        need = {"gyro": S.mjSENS_GYRO, "accelerometer": S.mjSENS_ACCELEROMETER}
        missing = [k for k, t in need.items() if int(t) not in found]
        if missing:
            raise ModelError(f"no {' / '.join(missing)} sensor on a site of {jvrc1.BASE_LINK}")
        self._gyro_adr, gyro_site = found[int(S.mjSENS_GYRO)]
        self._accel_adr, _ = found[int(S.mjSENS_ACCELEROMETER)]
        self._imu_site = gyro_site  # the IMU frame I is the gyro's site
        self._foot_frames = [
            _frame_ref(model, jvrc1.LEFT_FT_FRAME),
            _frame_ref(model, jvrc1.RIGHT_FT_FRAME),
        ]

    def imu(self, data) -> np.ndarray:
        """(10,) [quat_WI wxyz, gyro (3) [rad/s] in I, specific force (3) [m/s^2] in I]."""
        quat_WI = conventions.matrix_to_quat_wxyz(data.site_xmat[self._imu_site].reshape(3, 3))
        return np.concatenate(
            [quat_WI, data.sensordata[self._gyro_adr], data.sensordata[self._accel_adr]]
        )

    def imu_rates(self, data) -> np.ndarray:
        """(6,) [gyro [rad/s], specific force [m/s^2]] in I: imu(data)[4:10] without the
        orientation (the per-step samples of a period need only these)."""
        return np.concatenate([data.sensordata[self._gyro_adr], data.sensordata[self._accel_adr]])

    # ---- ground truth ---------------------------------------------------------------------
    def base_pose(self, data) -> np.ndarray:
        """(7,) [p_WB, quat_WB wxyz]."""
        q_pin = conventions.mujoco_to_pin_q(data.qpos[self.base_qpos])
        return conventions.base_pose_wxyz(q_pin)

    def base_velocity(self, data) -> np.ndarray:
        """(6,) [w_WB_W, v_WB_W] of the base origin, world frame."""
        qpos = data.qpos[self.base_qpos]
        return conventions.mujoco_to_drake_v(qpos, data.qvel[self.base_dof])

    def initial_qpos(self, model, q_pin: np.ndarray | None = None) -> np.ndarray:
        """MuJoCo qpos (nq,): model defaults (scene joints included) with the robot at the
        Pinocchio configuration q_pin (default jvrc1.initial_configuration())."""
        qpos = model.qpos0.copy()
        q_pin = jvrc1.initial_configuration() if q_pin is None else q_pin
        q_mj = conventions.pin_to_mujoco_q(q_pin)
        qpos[self.base_qpos] = q_mj[:7]
        qpos[self.qpos_adr] = q_mj[7:]
        return qpos

    def _init_limbs(self, model) -> None:
        """Each robot body -> the rigid link it is welded to (up the tree through bodies
        without joints), and the limbs' links and contact-frame offsets."""
        rigid = np.arange(model.nbody)
        link_ids = {}
        for limb, (link, X_LC) in jvrc1.LIMB_FRAMES.items():
            i = _id(model, _OBJ_BODY, link)
            if i < 0:
                raise ModelError(f"limb '{limb}': link '{link}' is not a body of the MuJoCo model")
            link_ids[limb] = (i, np.asarray(X_LC)[:3, 3].copy())
        keep = {i for i, _ in link_ids.values()} | {self.base_body}
        for b in range(model.nbody):
            while rigid[b] not in keep and rigid[b] != 0 and model.body_jntnum[rigid[b]] == 0:
                rigid[b] = model.body_parentid[rigid[b]]
        self.rigid_link = rigid
        self.limbs = link_ids
        self.limb_of_link = {i: limb for limb, (i, _) in link_ids.items()}
        self.body_names = [model.body(b).name for b in range(model.nbody)]
        self.foot_links = [link_ids["left_foot"][0], link_ids["right_foot"][0]]
        # Compile (or load from numba's cache) the contact read-out now, not at the first
        # step of a real-time run (the robot emulator).
        shifted_sum(np.zeros((1, 6)), np.zeros((1, 3)), np.zeros(1, dtype=np.int64), 0,
                    np.zeros(3))

    def foot_frame_pose(self, data, side: int) -> tuple[np.ndarray, np.ndarray]:
        return _frame_pose(data, self._foot_frames[side])


@dataclass
class ContactTruth:
    """Ground-truth contact read-outs of one instant."""

    foot_wrenches: np.ndarray  # (12,) [left M, f, right M, f] in the F/T frames, about them
    wrenches: dict  # limb or body name -> (6,) [M; f] world frame about the contact frame
    bodies: tuple  # names of the robot links touching anything that is not the robot


def _shift(F_P_W: np.ndarray, p_P: np.ndarray, p_Q: np.ndarray) -> np.ndarray:
    """Wrenches (k,6) [M about P; f] re-expressed about Q (3,): M_Q = M_P + (p_P - p_Q) x f."""
    return np.hstack([F_P_W[:, :3] + cross(p_P - p_Q, F_P_W[:, 3:]), F_P_W[:, 3:]])


@njit(cache=True, error_model="numpy")
def shifted_sum(F_P_W, p_P, links, link, p_Q):
    """_shift(F_P_W[rows], p_P[rows], p_Q).sum(axis=0) with rows = links == link, in one
    compiled pass (the same arithmetic, rows summed in order): the wrench (6,) [M about Q; f]
    of the contacts of one link."""
    out = np.zeros(6)
    for i in range(links.shape[0]):
        if links[i] != link:
            continue
        f0, f1, f2 = F_P_W[i, 3], F_P_W[i, 4], F_P_W[i, 5]
        r0, r1, r2 = p_P[i, 0] - p_Q[0], p_P[i, 1] - p_Q[1], p_P[i, 2] - p_Q[2]
        out[0] += F_P_W[i, 0] + (r1 * f2 - r2 * f1)
        out[1] += F_P_W[i, 1] + (r2 * f0 - r0 * f2)
        out[2] += F_P_W[i, 2] + (r0 * f1 - r1 * f0)
        out[3] += f0
        out[4] += f1
        out[5] += f2
    return out


def measure_contacts(index: RobotIndex, data, contacts: ContactSnapshot) -> ContactTruth:
    """Wrenches applied BY the environment ON the robot, per limb link / body and per foot."""
    robot = index.robot_bodies
    link1, link2 = index.rigid_link[contacts.body1], index.rigid_link[contacts.body2]
    on2 = robot[contacts.body2] & ~robot[contacts.body1]
    on1 = robot[contacts.body1] & ~robot[contacts.body2]
    idx = np.flatnonzero(on1 | on2)
    F_W = np.ascontiguousarray(contacts.F_2_W[idx] * np.where(on2[idx], 1.0, -1.0)[:, None])
    links = np.ascontiguousarray(np.where(on2[idx], link2[idx], link1[idx]), dtype=np.int64)
    p_c = np.ascontiguousarray(contacts.p_W[idx], dtype=float)
    wrenches, bodies = {}, []
    touching = np.unique(links)
    for link in touching:
        R_WL, p_WL = data.xmat[link].reshape(3, 3), data.xpos[link]
        limb = index.limb_of_link.get(int(link))
        p_ref = p_WL + R_WL @ index.limbs[limb][1] if limb else p_WL
        F_ref = shifted_sum(F_W, p_c, links, int(link), np.asarray(p_ref, dtype=float))
        wrenches[limb or index.body_names[link]] = F_ref
        bodies.append(index.body_names[link])
    foot = np.zeros(12)
    for side, link in enumerate(index.foot_links):
        if link in touching:
            R_WF, p_WF = index.foot_frame_pose(data, side)
            F_Fo_W = shifted_sum(F_W, p_c, links, int(link), np.asarray(p_WF, dtype=float))
            foot[6 * side : 6 * side + 3] = R_WF.T @ F_Fo_W[:3]
            foot[6 * side + 3 : 6 * side + 6] = R_WF.T @ F_Fo_W[3:]
    return ContactTruth(foot, wrenches, tuple(sorted(bodies)))
