"""Pinocchio model built from a UrdfTree, joints in depth-first order with siblings in file order.

(Pinocchio's own URDF parser visits sibling links alphabetically, which would put the left leg
before the right leg and break the JOINT_NAMES order promised in docs/INTERFACES.md.)
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from mcc_drake.errors import ModelError
from mcc_drake.models.urdf_tree import UrdfTree


def _se3(X: np.ndarray) -> pin.SE3:
    return pin.SE3(np.array(X[:3, :3]), np.array(X[:3, 3]))


def _revolute_model(axis: np.ndarray) -> pin.JointModel:
    for i, jm in enumerate((pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)):
        e = np.zeros(3)
        e[i] = 1.0
        if np.allclose(axis, e):
            return jm()
    return pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis))


def _link_inertia(tree: UrdfTree, link: str) -> pin.Inertia | None:
    inertial = tree.links[link].inertial
    if inertial is None or inertial.mass <= 0.0:
        return None
    return pin.Inertia(
        inertial.mass, inertial.X_LI[:3, 3].copy(), inertial.inertia_about_com_in_link()
    )


def _add_link(
    model: pin.Model, tree: UrdfTree, link: str, jid: int, X_JL: pin.SE3, prev: int
) -> int:
    inertia = _link_inertia(tree, link)
    if inertia is not None:
        model.appendBodyToJoint(jid, inertia, X_JL)
    return model.addBodyFrame(link, jid, X_JL, prev)


def build_pinocchio_model(
    tree: UrdfTree, limb_frames: dict[str, tuple[str, np.ndarray]]
) -> pin.Model:
    """A pin.Model with a JointModelFreeFlyer on tree.root; limb frames added as OP_FRAMEs.

    Args:
      tree: the kinematic tree (revolute and fixed joints only).
      limb_frames: limb name -> (link name, X_LC (4,4)).
    """
    model = pin.Model()
    model.name = tree.name
    root_jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    root_frame = model.addJointFrame(root_jid, 0)
    # link -> (joint id, X_JL placement of the link frame in that joint, body frame id)
    where = {tree.root: (root_jid, pin.SE3.Identity(), 0)}
    where[tree.root] = (
        root_jid,
        pin.SE3.Identity(),
        _add_link(model, tree, tree.root, root_jid, pin.SE3.Identity(), root_frame),
    )
    for joint in tree.depth_first_joints():
        jid_p, X_JpLp, frame_p = where[joint.parent]
        X_JpJ = X_JpLp * _se3(joint.X_PJ)
        if joint.type == "fixed":
            fid = model.addFrame(
                pin.Frame(joint.name, jid_p, frame_p, X_JpJ, pin.FrameType.FIXED_JOINT)
            )
            where[joint.child] = (
                jid_p,
                X_JpJ,
                _add_link(model, tree, joint.child, jid_p, X_JpJ, fid),
            )
        elif joint.type in ("revolute", "continuous"):
            jid = model.addJoint(jid_p, _revolute_model(joint.axis), X_JpJ, joint.name)
            iq = model.joints[jid].idx_q
            model.lowerPositionLimit[iq] = joint.lower
            model.upperPositionLimit[iq] = joint.upper
            model.effortLimit[model.joints[jid].idx_v] = joint.effort
            model.velocityLimit[model.joints[jid].idx_v] = joint.velocity
            fid = model.addJointFrame(jid, frame_p)
            where[joint.child] = (
                jid,
                pin.SE3.Identity(),
                _add_link(model, tree, joint.child, jid, pin.SE3.Identity(), fid),
            )
        else:
            raise ModelError(f"unsupported joint type {joint.type!r} for {joint.name}")
    for limb, (link, X_LC) in limb_frames.items():
        jid, X_JL, fid = where[link]
        model.addFrame(pin.Frame(limb, jid, fid, X_JL * _se3(X_LC), pin.FrameType.OP_FRAME))
    return model
