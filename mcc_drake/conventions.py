"""The one module that converts floating-base states between Pinocchio, Drake and MuJoCo.

B is the floating-base body (PELVIS_S), W the world. Joint blocks are the robot's 32 joints in
JOINT_NAMES order in all three engines (the model builders guarantee it and export index maps
for the engines' full vectors, e.g. when a scene adds its own joints).

    engine     q                                  v
    Pinocchio  [p_WB, quat_WB xyzw, joints]        [v_WB_B (base frame), w_WB_B (base frame), qd]
    Drake      [quat_WB wxyz, p_WB, joints]        [w_WB_W (world), v_WB_W (world), qd]
    MuJoCo     [p_WB, quat_WB wxyz, joints]        [v_WB_W (world), w_WB_B (base frame), qd]

v_WB is the velocity of the origin of B; w_WB the angular velocity of B. (MuJoCo's free joint:
linear velocity in the world frame, angular velocity in the body's local frame.)
Nowhere else in the project reorders a quaternion: call these functions.
"""

from __future__ import annotations

import numpy as np


def xyzw_to_wxyz(quat_xyzw: np.ndarray) -> np.ndarray:
    """[x, y, z, w] -> [w, x, y, z]."""
    q = np.asarray(quat_xyzw, dtype=float)
    return np.concatenate([q[3:4], q[:3]])


def wxyz_to_xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    """[w, x, y, z] -> [x, y, z, w]."""
    q = np.asarray(quat_wxyz, dtype=float)
    return np.concatenate([q[1:4], q[0:1]])


def quat_wxyz_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] (normalized here) -> rotation matrix (3,3)."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=float) / np.linalg.norm(quat_wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_xyzw_to_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    """Unit quaternion [x, y, z, w] -> rotation matrix (3,3)."""
    return quat_wxyz_to_matrix(xyzw_to_wxyz(quat_xyzw))


def matrix_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3,3) -> unit quaternion [w, x, y, z] with w >= 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    diag = np.array([tr, R[0, 0], R[1, 1], R[2, 2]])
    k = int(np.argmax(diag))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0.0 else -q


def matrix_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3,3) -> unit quaternion [x, y, z, w] with w >= 0."""
    return wxyz_to_xyzw(matrix_to_quat_wxyz(R))


def _R_WB_from_pin(q_pin: np.ndarray) -> np.ndarray:
    return quat_xyzw_to_matrix(q_pin[3:7])


# ---- positions -------------------------------------------------------------------------------


def pin_to_drake_q(q_pin: np.ndarray) -> np.ndarray:
    """Pinocchio q [p, xyzw, joints] -> Drake q [wxyz, p, joints]."""
    q = np.asarray(q_pin, dtype=float)
    return np.concatenate([xyzw_to_wxyz(q[3:7]), q[:3], q[7:]])


def drake_to_pin_q(q_drake: np.ndarray) -> np.ndarray:
    """Drake q [wxyz, p, joints] -> Pinocchio q [p, xyzw, joints]."""
    q = np.asarray(q_drake, dtype=float)
    return np.concatenate([q[4:7], wxyz_to_xyzw(q[:4]), q[7:]])


def pin_to_mujoco_q(q_pin: np.ndarray) -> np.ndarray:
    """Pinocchio q [p, xyzw, joints] -> MuJoCo qpos [p, wxyz, joints]."""
    q = np.asarray(q_pin, dtype=float)
    return np.concatenate([q[:3], xyzw_to_wxyz(q[3:7]), q[7:]])


def mujoco_to_pin_q(qpos: np.ndarray) -> np.ndarray:
    """MuJoCo qpos [p, wxyz, joints] -> Pinocchio q [p, xyzw, joints]."""
    q = np.asarray(qpos, dtype=float)
    return np.concatenate([q[:3], wxyz_to_xyzw(q[3:7]), q[7:]])


# ---- velocities (need the base orientation) --------------------------------------------------


def pin_to_drake_v(q_pin: np.ndarray, v_pin: np.ndarray) -> np.ndarray:
    """Pinocchio v [v_B, w_B, qd] (base frame) -> Drake v [w_W, v_W, qd] (world frame)."""
    R_WB = _R_WB_from_pin(q_pin)
    v = np.asarray(v_pin, dtype=float)
    return np.concatenate([R_WB @ v[3:6], R_WB @ v[:3], v[6:]])


def drake_to_pin_v(q_pin: np.ndarray, v_drake: np.ndarray) -> np.ndarray:
    """Drake v [w_W, v_W, qd] -> Pinocchio v [v_B, w_B, qd]; q_pin gives the base orientation."""
    R_BW = _R_WB_from_pin(q_pin).T
    v = np.asarray(v_drake, dtype=float)
    return np.concatenate([R_BW @ v[3:6], R_BW @ v[:3], v[6:]])


def pin_to_mujoco_v(q_pin: np.ndarray, v_pin: np.ndarray) -> np.ndarray:
    """Pinocchio v [v_B, w_B, qd] -> MuJoCo qvel [v_W (world), w_B (body), qd]."""
    R_WB = _R_WB_from_pin(q_pin)
    v = np.asarray(v_pin, dtype=float)
    return np.concatenate([R_WB @ v[:3], v[3:6], v[6:]])


def mujoco_to_pin_v(q_pin: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """MuJoCo qvel [v_W, w_B, qd] -> Pinocchio v [v_B, w_B, qd]."""
    R_BW = _R_WB_from_pin(q_pin).T
    v = np.asarray(qvel, dtype=float)
    return np.concatenate([R_BW @ v[:3], v[3:6], v[6:]])


def drake_to_mujoco_q(q_drake: np.ndarray) -> np.ndarray:
    """Drake q [wxyz, p, joints] -> MuJoCo qpos [p, wxyz, joints]."""
    return pin_to_mujoco_q(drake_to_pin_q(q_drake))


def mujoco_to_drake_q(qpos: np.ndarray) -> np.ndarray:
    """MuJoCo qpos [p, wxyz, joints] -> Drake q [wxyz, p, joints]."""
    return pin_to_drake_q(mujoco_to_pin_q(qpos))


def drake_to_mujoco_v(q_drake: np.ndarray, v_drake: np.ndarray) -> np.ndarray:
    """Drake v [w_W, v_W, qd] -> MuJoCo qvel [v_W, w_B, qd]; q_drake gives the orientation."""
    q_pin = drake_to_pin_q(q_drake)
    return pin_to_mujoco_v(q_pin, drake_to_pin_v(q_pin, v_drake))


def mujoco_to_drake_v(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """MuJoCo qvel [v_W, w_B, qd] -> Drake v [w_W, v_W, qd]; qpos gives the orientation."""
    q_pin = mujoco_to_pin_q(qpos)
    return pin_to_drake_v(q_pin, mujoco_to_pin_v(q_pin, qvel))


def base_pose_wxyz(q_pin: np.ndarray) -> np.ndarray:
    """The `true_base_pose` layout (7,) [p_WB, quat_WB wxyz] from a Pinocchio q."""
    q = np.asarray(q_pin, dtype=float)
    return np.concatenate([q[:3], xyzw_to_wxyz(q[3:7])])

