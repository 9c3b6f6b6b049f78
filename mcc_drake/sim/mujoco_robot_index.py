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
        self.base_q0, self.base_v0 = int(self.base_qpos[0]), int(self.base_dof[0])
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
        # Both are 3 consecutive sensordata entries: slices (views) instead of index arrays.
        self._gyro_adr = slice(int(self._gyro_adr[0]), int(self._gyro_adr[0]) + 3)
        self._accel_adr = slice(int(self._accel_adr[0]), int(self._accel_adr[0]) + 3)
        self._imu_site = gyro_site  # the IMU frame I is the gyro's site
        # The same addresses for the compiled read-out (readout_kernels.robot_readout).
        self.imu_site = int(gyro_site)
        self.gyro_start, self.accel_start = self._gyro_adr.start, self._accel_adr.start
        self._foot_frames = [
            _frame_ref(model, jvrc1.LEFT_FT_FRAME),
            _frame_ref(model, jvrc1.RIGHT_FT_FRAME),
        ]

    def imu(self, data) -> np.ndarray:
        """(10,) [quat_WI wxyz, gyro (3) [rad/s] in I, specific force (3) [m/s^2] in I]."""
        out = np.empty(10)
        mujoco.mju_mat2Quat(out[:4], data.site_xmat[self._imu_site])
        if out[0] < 0.0:  # the convention of conventions.matrix_to_quat_wxyz: w >= 0
            out[:4] = -out[:4]
        out[4:7] = data.sensordata[self._gyro_adr]
        out[7:10] = data.sensordata[self._accel_adr]
        return out

    def add_imu_rates(self, data, acc: np.ndarray) -> None:
        """acc (6,) += [gyro [rad/s], specific force [m/s^2]] in I (imu(data)[4:10]), in place:
        the per-step samples of a period (once per physics step)."""
        acc[:3] += data.sensordata[self._gyro_adr]
        acc[3:] += data.sensordata[self._accel_adr]

    # ---- ground truth ---------------------------------------------------------------------
    def base_pose(self, data) -> np.ndarray:
        """(7,) [p_WB, quat_WB wxyz]."""
        q_pin = conventions.mujoco_to_pin_q(data.qpos[self.base_qpos])
        return conventions.base_pose_wxyz(q_pin)

    def base_velocity(self, data) -> np.ndarray:
        """(6,) [w_WB_W, v_WB_W] of the base origin, world frame (after mj_forward / mj_step:
        MuJoCo's free joint has v_W, then w_B; R_WB is the base's xmat)."""
        qvel = data.qvel[self.base_dof]
        R_WB = data.xmat[self.base_body].reshape(3, 3)
        return np.concatenate([R_WB @ qvel[3:], qvel[:3]])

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
        self.foot_links = np.array([link_ids["left_foot"][0], link_ids["right_foot"][0]],
                                   dtype=np.int64)
        self.contact_offset_L = np.zeros((model.nbody, 3))
        for i, offset in link_ids.values():
            self.contact_offset_L[i] = offset
        # Compile (or load from numba's cache) the contact read-out now, not at the first
        # step of a real-time run (the robot emulator): the argument types of a tick.
        data = mujoco.MjData(model)
        link_wrenches(np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros((1, 6)),
                      np.zeros((1, 3)), self.robot_bodies, self.rigid_link, data.xpos,
                      data.xmat, self.contact_offset_L, self.foot_links, *self.foot_frames(data))

    def foot_frames(self, data) -> tuple[np.ndarray, np.ndarray]:
        """(p_WF (2,3), R_WF (2,9) row-major) of the left and right F/T frames."""
        p, R = np.empty((2, 3)), np.empty((2, 9))
        for side, (obj, i) in enumerate(self._foot_frames):
            xpos, xmat = (data.site_xpos, data.site_xmat) if obj == _OBJ_SITE else (
                data.xpos, data.xmat)
            p[side], R[side] = xpos[i], xmat[i]
        return p, R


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
def link_wrenches(body1, body2, F_2_W, p_W, robot, rigid_link, xpos, xmat, offset_L,
                  foot_links, p_WF, R_WF):
    """The contact read-out of one instant in one compiled pass over the contacts.

    body1/body2 (k,) int64, F_2_W (k,6) [M about p_W; f] on body2, p_W (k,3): the contact
    snapshot; robot (nbody,) bool; rigid_link (nbody,) int64: the link each body is welded
    to; xpos (nbody,3), xmat (nbody,9): MjData's body poses; offset_L (nbody,3): each link's
    contact-frame origin in the link frame (0 for links without a limb frame); foot_links
    (2,) int64, p_WF (2,3), R_WF (2,9) row-major: the F/T frames of the feet.

    Returns W (nbody,6) [M about the link's reference point; f] world frame, summed over the
    contacts between that link and anything that is not the robot (contacts in order, the
    wrench ON the robot); count (nbody,) int64 contacts per link; foot (12,) [left M, f,
    right M, f] in the F/T frames, about them.
    """
    nb = robot.shape[0]
    ref = np.empty((nb, 3))
    for b in range(nb):
        for r in range(3):
            ref[b, r] = xpos[b, r] + (xmat[b, 3 * r] * offset_L[b, 0]
                                      + xmat[b, 3 * r + 1] * offset_L[b, 1]
                                      + xmat[b, 3 * r + 2] * offset_L[b, 2])
    W = np.zeros((nb, 6))
    count = np.zeros(nb, np.int64)
    foot_W = np.zeros((2, 6))
    for i in range(body1.shape[0]):
        on1, on2 = robot[body1[i]], robot[body2[i]]
        if on2 and not on1:
            sign, link = 1.0, rigid_link[body2[i]]
        elif on1 and not on2:
            sign, link = -1.0, rigid_link[body1[i]]
        else:
            continue
        m0, m1, m2 = sign * F_2_W[i, 0], sign * F_2_W[i, 1], sign * F_2_W[i, 2]
        f0, f1, f2 = sign * F_2_W[i, 3], sign * F_2_W[i, 4], sign * F_2_W[i, 5]
        count[link] += 1
        _add_shifted(W, link, m0, m1, m2, f0, f1, f2, p_W[i], ref[link])
        for side in range(2):
            if link == foot_links[side]:
                _add_shifted(foot_W, side, m0, m1, m2, f0, f1, f2, p_W[i], p_WF[side])
    foot = np.zeros(12)
    for side in range(2):
        for part in range(2):  # R_WF^T [M; f]
            for r in range(3):
                acc = 0.0
                for c in range(3):
                    acc += R_WF[side, 3 * c + r] * foot_W[side, 3 * part + c]
                foot[6 * side + 3 * part + r] = acc
    return W, count, foot


@njit(cache=True, error_model="numpy", inline="always")
def _add_shifted(W, row, m0, m1, m2, f0, f1, f2, p_P, p_Q):
    """W[row] += the wrench [M about P; f] re-expressed about Q: M + (p_P - p_Q) x f."""
    r0, r1, r2 = p_P[0] - p_Q[0], p_P[1] - p_Q[1], p_P[2] - p_Q[2]
    W[row, 0] += m0 + (r1 * f2 - r2 * f1)
    W[row, 1] += m1 + (r2 * f0 - r0 * f2)
    W[row, 2] += m2 + (r0 * f1 - r1 * f0)
    W[row, 3] += f0
    W[row, 4] += f1
    W[row, 5] += f2


def measure_contacts(index: RobotIndex, data, contacts: ContactSnapshot) -> ContactTruth:
    """Wrenches applied BY the environment ON the robot, per limb link / body and per foot.
    data: the MjData, or an object with its xpos, xmat, site_xpos, site_xmat as attributes."""
    p_WF, R_WF = index.foot_frames(data)
    W, count, foot = link_wrenches(contacts.body1, contacts.body2, contacts.F_2_W,
                                   contacts.p_W, index.robot_bodies, index.rigid_link,
                                   data.xpos, data.xmat, index.contact_offset_L,
                                   index.foot_links, p_WF, R_WF)
    return ContactTruth(foot, *contact_dicts(index, W, np.flatnonzero(count)))


def contact_dicts(index: RobotIndex, W: np.ndarray, links: np.ndarray) -> tuple[dict, tuple]:
    """(limb or body name -> W[link], sorted names of the links) of link_wrenches' W
    (nbody,6) at the links with a nonzero count."""
    wrenches, bodies = {}, []
    for link in links.tolist():
        limb = index.limb_of_link.get(link)
        wrenches[limb or index.body_names[link]] = W[link]
        bodies.append(index.body_names[link])
    return wrenches, tuple(sorted(bodies))
