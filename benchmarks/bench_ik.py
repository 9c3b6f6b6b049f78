"""Whole-body IK and state-estimator timings (`python -m benchmarks bench_ik`).

- `ik_tick`: one WholeBodyIk.solve (pure): CoM + base orientation + 3 contact limbs (both feet,
  right elbow) + 1 swing limb (left hand) + posture, 38 variables, targets off the current pose.
- `stage_whole_body_ik`: the WholeBodyIK LeafSystem's periodic update plus its output.
- `stage_estimator`: the StateEstimator LeafSystem's periodic update (EKF predict + update,
  anchor placement) plus the evaluation of its outputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue

from benchmarks.harness import time_call
from mcc_drake.control.estimation import GRAVITY, anchor_points, planned_anchor
from mcc_drake.control.ik import IkTargets, LimbTask, WholeBodyIk
from mcc_drake.control.kinematics import RobotKinematics
from mcc_drake.models import jvrc1
from mcc_drake.systems.state_estimator import StateEstimator
from mcc_drake.systems.whole_body_ik import WholeBodyIK

CONTACT_LIMBS = ("left_foot", "right_foot", "right_elbow")


@dataclass
class _Constraint:
    vertices_W: np.ndarray


@dataclass
class _Contact:
    limb: str
    constraint: _Constraint
    weight: float
    X_WC: np.ndarray


@dataclass
class _LimbTarget:
    X_WL: np.ndarray
    V_WL: np.ndarray
    A_WL: np.ndarray
    in_contact: bool


@dataclass
class _Plan:
    contacts: list = field(default_factory=list)
    anchor_W: np.ndarray | None = None
    limb_targets: dict = field(default_factory=dict)


def _scene(kin: RobotKinematics):
    rng = np.random.default_rng(0)
    q = jvrc1.initial_configuration()
    kin.update(q)
    poses = {limb: kin.limb_pose(limb).copy() for limb in CONTACT_LIMBS + ("left_hand",)}
    for X in poses.values():
        X[:3, 3] += rng.uniform(-0.01, 0.01, 3)
    contacts = []
    corners = np.array([[0.05, 0.03, 0], [-0.05, 0.03, 0], [-0.05, -0.03, 0], [0.05, -0.03, 0]])
    for limb in CONTACT_LIMBS:
        X = poses[limb]
        contacts.append(_Contact(limb, _Constraint(corners @ X[:3, :3].T + X[:3, 3]), 1.0, X))
    targets = {
        limb: _LimbTarget(X, np.zeros(6), np.zeros(6), limb != "left_hand")
        for limb, X in poses.items()
    }
    plan = _Plan(contacts, planned_anchor(anchor_points(contacts)), targets)
    x_d = np.zeros(12)
    x_d[:3] = kin.com() + np.array([0.01, -0.02, -0.01])
    x_d[6:9] = [0.05, 0.0, 0.0]
    return q, poses, plan, x_d


def _bench_pure_ik() -> dict:
    kin = RobotKinematics.jvrc1()
    q, poses, _, x_d = _scene(kin)
    ik = WholeBodyIk(kin, kin.joints(q), period=0.005)
    limbs = {limb: LimbTask(poses[limb]) for limb in CONTACT_LIMBS}
    limbs["left_hand"] = LimbTask(poses["left_hand"], np.zeros(6), in_contact=False)
    targets = IkTargets(com_W=x_d[:3], R_WB=np.eye(3), com_velocity_W=x_d[6:9], limbs=limbs)
    state = {"q": q}

    def tick():
        state["q"] = ik.solve(state["q"], targets).q_next

    return time_call(tick, runs=2000, warmup=50)


def _bench_system(system, context) -> dict:
    output_ports = [system.get_output_port(i) for i in range(system.num_output_ports())]

    def tick():
        context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
        for port in output_ports:
            port.Eval(context)

    return time_call(tick, runs=1000, warmup=20)


def _bench_ik_system() -> dict:
    system = WholeBodyIK(period=0.005)
    q, poses, plan, x_d = _scene(system.kinematics())
    context = system.CreateDefaultContext()
    system.desired_centroidal_state_input.FixValue(context, x_d)
    compliance = {limb: poses[limb] for limb in CONTACT_LIMBS}
    system.compliance_poses_input.FixValue(context, AbstractValue.Make(compliance))
    system.contact_plan_input.FixValue(context, AbstractValue.Make(plan))
    system.estimated_configuration_input.FixValue(context, q)
    return _bench_system(system, context)


def _bench_estimator() -> dict:
    system = StateEstimator(period=0.005)
    q, _, plan, _ = _scene(system.kinematics())
    rng = np.random.default_rng(1)
    context = system.CreateDefaultContext()
    joints = system.kinematics().joints(q)
    system.joint_positions_input.FixValue(context, joints)
    system.joint_velocities_input.FixValue(context, rng.normal(scale=0.1, size=joints.size))
    imu = np.concatenate(([1.0, 0, 0, 0], [0.01, -0.02, 0.005], [0.1, -0.1, GRAVITY]))
    system.imu_input.FixValue(context, imu)
    system.contact_plan_input.FixValue(context, AbstractValue.Make(plan))
    return _bench_system(system, context)


def run() -> dict:
    return {
        "ik_tick": _bench_pure_ik(),
        "stage_whole_body_ik": _bench_ik_system(),
        "stage_estimator": _bench_estimator(),
    }
