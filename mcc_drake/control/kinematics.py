"""Pinocchio kinematics shared by the state estimator and the whole-body IK.

`RobotKinematics` owns one Pinocchio model/data pair of the floating-base robot with one extra
operational frame per limb contact frame (`contact_<limb>`, placed at X_LC in the limb's link),
the index maps between the JOINT_NAMES order of the robot ports and Pinocchio's q / v, and the
IMU mounting rotation R_BI. Configurations are Pinocchio's (q = [p_WB, quat_WB xyzw, joints],
v = [v_B, omega_B (base frame), qdot]); the base part of q is only ever built or read through
Pinocchio's own SE3 <-> XYZQUAT functions, so no quaternion is reordered here.

One instance per System (or per test): `data` is scratch space, so a Context never shares
results with another.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin

from mcc_drake.errors import ModelError

IMU_FRAME = "gyrometer"


class RobotKinematics:
    """Floating-base kinematics with limb contact frames (Pinocchio)."""

    def __init__(
        self,
        model: pin.Model,
        joint_names: Sequence[str],
        limb_frames: Mapping[str, tuple[str, np.ndarray]],
        imu_frame: str = IMU_FRAME,
    ) -> None:
        """model: free-flyer Pinocchio model; joint_names: the port order (n,);
        limb_frames: limb -> (link name, X_LC (4,4) contact frame in the link)."""
        self.model = pin.Model(model)
        if self.model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ModelError("RobotKinematics needs a JointModelFreeFlyer root joint")
        self.joint_names = tuple(joint_names)
        self.num_joints = len(self.joint_names)
        if self.model.nv != 6 + self.num_joints:
            raise ModelError(f"model has nv={self.model.nv}, expected 6 + {self.num_joints}")
        # JOINT_NAMES order -> Pinocchio q / v indices (identity when the URDF order is kept).
        idx_q, idx_v = [], []
        for name in self.joint_names:
            if not self.model.existJointName(name):
                raise ModelError(f"joint {name!r} is not in the Pinocchio model")
            joint = self.model.joints[self.model.getJointId(name)]
            idx_q.append(joint.idx_q)
            idx_v.append(joint.idx_v)
        self.joint_q_index = np.array(idx_q)
        self.joint_v_index = np.array(idx_v)
        self.limb_frame_id: dict[str, int] = {}
        for limb, (link, X_LC) in limb_frames.items():
            self.limb_frame_id[limb] = self._add_frame(f"contact_{limb}", link, X_LC)
        if not self.model.existFrame(imu_frame):
            raise ModelError(f"IMU frame {imu_frame!r} is not in the Pinocchio model")
        self.imu_frame_id = self.model.getFrameId(imu_frame)
        self.data = self.model.createData()
        lower = self.model.lowerPositionLimit[self.joint_q_index]
        upper = self.model.upperPositionLimit[self.joint_q_index]
        # Joint position limits [rad] and velocity limits [rad/s], port order.
        self.joint_lower = np.array(lower, dtype=float)
        self.joint_upper = np.array(upper, dtype=float)
        self.joint_velocity_limit = np.array(
            self.model.velocityLimit[self.joint_v_index], dtype=float
        )
        self.R_BI = self._imu_rotation()

    @classmethod
    def jvrc1(cls) -> RobotKinematics:
        """The JVRC1 model of mcc_drake.models.jvrc1 (fingers locked)."""
        from mcc_drake.models import jvrc1

        model, _ = jvrc1.load_pinocchio()
        imu = getattr(jvrc1, "IMU_FRAME", IMU_FRAME)
        return cls(model, jvrc1.JOINT_NAMES, jvrc1.LIMB_FRAMES, imu)

    def _add_frame(self, name: str, link: str, X_LC: np.ndarray) -> int:
        if not self.model.existFrame(link):
            raise ModelError(f"limb link {link!r} is not a frame of the Pinocchio model")
        parent_id = self.model.getFrameId(link)
        parent = self.model.frames[parent_id]
        X_LC = np.asarray(X_LC, dtype=float)
        placement = parent.placement * pin.SE3(X_LC[:3, :3], X_LC[:3, 3])
        frame = pin.Frame(name, parent.parentJoint, parent_id, placement, pin.FrameType.OP_FRAME)
        return self.model.addFrame(frame, False)

    def _imu_rotation(self) -> np.ndarray:
        frame = self.model.frames[self.imu_frame_id]
        if frame.parentJoint != 1:
            raise ModelError("the IMU frame must be fixed to the floating base link")
        return np.array(frame.placement.rotation)

    # -- configuration helpers -------------------------------------------------------------
    def configuration(self, p_WB: np.ndarray, R_WB: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """Pinocchio q (nq,) from the base pose and port-ordered joint angles [rad]."""
        q = np.empty(self.model.nq)
        q[:7] = pin.SE3ToXYZQUAT(pin.SE3(np.asarray(R_WB, float), np.asarray(p_WB, float)))
        q[self.joint_q_index] = joints
        return q

    def velocity(self, v_B: np.ndarray, omega_B: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Pinocchio v (nv,) from base-frame twist parts and port-ordered joint rates."""
        v = np.empty(self.model.nv)
        v[:3] = v_B
        v[3:6] = omega_B
        v[self.joint_v_index] = qdot
        return v

    def base_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(p_WB (3,), R_WB (3,3)) of a Pinocchio configuration."""
        X_WB = pin.XYZQUATToSE3(q[:7])
        return np.array(X_WB.translation), np.array(X_WB.rotation)

    def joints(self, q: np.ndarray) -> np.ndarray:
        """Port-ordered joint angles (n,) of a Pinocchio configuration."""
        return q[self.joint_q_index]

    # -- kinematics (call update() first) --------------------------------------------------
    def update(self, q: np.ndarray) -> None:
        """One pass: placements, joint Jacobians, frame placements, CoM and its Jacobian."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        pin.jacobianCenterOfMass(self.model, self.data, False)

    def com(self) -> np.ndarray:
        """CoM position p_WCcm (3,) [m]."""
        return np.array(self.data.com[0])

    def com_jacobian(self) -> np.ndarray:
        """(3, nv) Jacobian of the CoM position."""
        return self.data.Jcom

    def limb_pose(self, limb: str) -> np.ndarray:
        """X_WC (4,4) of the limb's contact frame."""
        return self.data.oMf[self.limb_frame_id[limb]].homogeneous

    def limb_jacobian(self, limb: str) -> np.ndarray:
        """(6, nv) Jacobian of the contact frame's [omega_W; v_W] (Drake order, world axes)."""
        J = pin.getFrameJacobian(
            self.model, self.data, self.limb_frame_id[limb], pin.LOCAL_WORLD_ALIGNED
        )
        return np.vstack((J[3:], J[:3]))

    def frame_jacobian_pinocchio_order(self, limb: str) -> np.ndarray:
        """(6, nv) Jacobian of the contact frame's [v_W; omega_W] (Pinocchio order, world axes)."""
        return pin.getFrameJacobian(
            self.model, self.data, self.limb_frame_id[limb], pin.LOCAL_WORLD_ALIGNED
        )

    def base_rotation_jacobian(self, R_WB: np.ndarray) -> np.ndarray:
        """(3, nv) Jacobian of the base angular velocity in world axes: omega_W = R_WB omega_B."""
        J = np.zeros((3, self.model.nv))
        J[:, 3:6] = R_WB
        return J
