from dataclasses import dataclass, field

import numpy as np
import pytest
from conftest import StandInPlan, feet_contacts
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from mcc_drake.control.ik import IK_INFO, ik_step
from mcc_drake.errors import ConfigError
from mcc_drake.models import jvrc1
from mcc_drake.systems.whole_body_ik import WholeBodyIK


@dataclass
class LimbTarget:
    X_WL: np.ndarray
    V_WL: np.ndarray = field(default_factory=lambda: np.zeros(6))
    A_WL: np.ndarray = field(default_factory=lambda: np.zeros(6))
    in_contact: bool = True


@dataclass
class Plan:
    limb_targets: dict = field(default_factory=dict)


@pytest.fixture(scope="module")
def ik():
    return WholeBodyIK(period=0.005)


def setup(ik, com_offset=(0.0, 0.0, 0.0), swing=None):
    kin = ik.kinematics()
    q = jvrc1.initial_configuration()
    kin.update(q)
    feet = {f: kin.limb_pose(f).copy() for f in ("left_foot", "right_foot")}
    x_d = np.zeros(12)
    x_d[:3] = kin.com() + np.asarray(com_offset)
    context = ik.CreateDefaultContext()
    ik.desired_centroidal_state_input.FixValue(context, x_d)
    compliance = {f: X for f, X in feet.items() if f != swing}
    ik.compliance_poses_input.FixValue(context, AbstractValue.Make(compliance))
    targets = {f: LimbTarget(X, in_contact=f != swing) for f, X in feet.items()}
    ik.contact_plan_input.FixValue(context, AbstractValue.Make(Plan(targets)))
    ik.estimated_configuration_input.FixValue(context, q)
    return context, x_d, feet, q


def test_ports(ik):
    assert ik.joint_position_command_output.get_name() == "joint_position_command"
    assert ik.joint_position_command_output.size() == jvrc1.NUM_JOINTS
    assert ik.ik_info_output.size() == IK_INFO.size
    names = [ik.get_input_port(i).get_name() for i in range(ik.num_input_ports())]
    assert names == [
        "desired_centroidal_state",
        "compliance_poses",
        "contact_plan",
        "estimated_configuration",
    ]


def test_com_moves_to_its_target_with_the_feet_held(ik):
    context, _, _, _ = setup(ik, com_offset=np.array([0.02, 0.03, -0.03]))
    Simulator(ik, context).AdvanceTo(0.5)
    info = ik.ik_info_output.Eval(context)
    assert np.linalg.norm(IK_INFO.get(info, "com_error")) < 2e-3
    assert IK_INFO.get(info, "limb_position_error") < 1e-4
    assert IK_INFO.get(info, "limb_rotation_error") < 1e-3
    command = ik.joint_position_command_output.Eval(context)
    kin = ik.kinematics()
    assert np.all(command >= kin.joint_lower) and np.all(command <= kin.joint_upper)


def test_swing_foot_follows_its_plan_target(ik):
    context, x_d, feet, _ = setup(ik, com_offset=np.array([0.0, 0.08, 0.0]), swing="right_foot")
    X = feet["right_foot"].copy()
    X[:3, 3] += [0.05, 0.0, 0.05]
    plan = Plan(
        {"left_foot": LimbTarget(feet["left_foot"]), "right_foot": LimbTarget(X, in_contact=False)}
    )
    ik.contact_plan_input.FixValue(context, AbstractValue.Make(plan))
    Simulator(ik, context).AdvanceTo(0.5)
    assert IK_INFO.get(ik.ik_info_output.Eval(context), "limb_position_error") < 2e-3


def test_nan_input_holds_the_last_command(ik):
    context, x_d, _, _ = setup(ik, com_offset=np.array([0.02, 0.0, 0.0]))
    simulator = Simulator(ik, context)
    simulator.AdvanceTo(0.1)
    held = ik.joint_position_command_output.Eval(context).copy()
    bad = x_d.copy()
    bad[1] = np.nan
    ik.desired_centroidal_state_input.FixValue(context, bad)
    simulator.AdvanceTo(0.2)
    np.testing.assert_array_equal(ik.joint_position_command_output.Eval(context), held)
    info = ik.ik_info_output.Eval(context)
    assert IK_INFO.get(info, "held") == 1.0 and IK_INFO.get(info, "rejected") >= 19
    ik.desired_centroidal_state_input.FixValue(context, x_d)
    bad_pose = np.full((4, 4), np.nan)
    ik.compliance_poses_input.FixValue(context, AbstractValue.Make({"left_foot": bad_pose}))
    simulator.AdvanceTo(0.25)
    np.testing.assert_array_equal(ik.joint_position_command_output.Eval(context), held)


def test_system_ticks_are_the_pure_step(ik):
    """The system's update is `ik_step` on the state in its Context (first tick from the
    estimate, then floating; a held tick on a NaN target)."""
    from mcc_drake.systems.whole_body_ik import limb_tasks

    context, x_d, feet, q = setup(ik, com_offset=np.array([0.01, 0.0, 0.0]))
    targets = {f: LimbTarget(X) for f, X in feet.items()}
    state = ik.state(context)
    for k in range(3):
        x_tick = x_d.copy()
        if k == 2:
            x_tick[0] = np.nan
        ik.desired_centroidal_state_input.FixValue(context, x_tick)
        before = ik.state(context)
        state = ik_step(ik._ik, before, x_d=x_tick, q_est=q,
                        limbs=limb_tasks(feet, Plan(targets), ik.kinematics().limb_frame_id))
        context.SetDiscreteState(ik.EvalUniquePeriodicDiscreteUpdate(context))
        after = ik.state(context)
        np.testing.assert_array_equal(after.q_c, state.q_c)
        np.testing.assert_array_equal(after.info, state.info)
        np.testing.assert_array_equal(after.base_omega_W, state.base_omega_W)
        assert after.initialized
    assert IK_INFO.get(state.info, "held") == 1.0 and IK_INFO.get(state.info, "rejected") == 1


def test_commanded_base_state_is_the_base_of_q_c_and_its_rate(ik):
    """`commanded_base_state`: rpy of q^c's base and the angular velocity that carried it
    over the last tick (world axes: exp(omega dt) R_before = R_after); zero on a held tick."""
    from mcc_drake.control.so3 import log_so3, matrix_to_rpy

    context, x_d, _, _ = setup(ik, com_offset=np.array([0.0, 0.03, -0.02]))
    x_d = x_d.copy()
    x_d[3:6] = [0.03, -0.02, 0.05]  # a base turn for the base-orientation task
    ik.desired_centroidal_state_input.FixValue(context, x_d)
    kin = ik.kinematics()
    for _ in range(3):
        R_before = kin.base_pose(ik.state(context).q_c)[1]
        context.SetDiscreteState(ik.EvalUniquePeriodicDiscreteUpdate(context))
        R_after = kin.base_pose(ik.state(context).q_c)[1]
        base = ik.commanded_base_state_output.Eval(context)
        np.testing.assert_allclose(base[:3], matrix_to_rpy(R_after), atol=1e-12)
        np.testing.assert_allclose(base[3:], log_so3(R_after @ R_before.T) / 0.005, atol=1e-9)
    assert np.linalg.norm(base[3:]) > 0.1  # the base turns toward its target
    bad = x_d.copy()
    bad[0] = np.nan
    ik.desired_centroidal_state_input.FixValue(context, bad)
    context.SetDiscreteState(ik.EvalUniquePeriodicDiscreteUpdate(context))
    np.testing.assert_array_equal(ik.commanded_base_state_output.Eval(context)[3:], 0.0)


def test_unknown_limb_is_rejected(ik):
    context, _, feet, _ = setup(ik)
    ik.compliance_poses_input.FixValue(context, AbstractValue.Make({"tail": np.eye(4)}))
    with pytest.raises(ConfigError, match="tail"):
        Simulator(ik, context).AdvanceTo(0.01)


def test_moves_the_mujoco_robot_com_with_the_feet_held():
    """Closed loop with the estimator on MuJoCo: a 4 cm CoM shift over 1 s is carried out by
    the robot (true CoM), which stays upright."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantValueSource, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from mcc_drake.sim.mujoco_robot import MujocoRobot
    from mcc_drake.systems.state_estimator import StateEstimator

    builder = DiagramBuilder()
    robot = builder.AddSystem(MujocoRobot("flat"))
    estimator = builder.AddSystem(StateEstimator(period=0.005))
    ik = builder.AddSystem(WholeBodyIK(period=0.005))
    kin = ik.kinematics()
    kin.update(jvrc1.initial_configuration())
    feet = {f: kin.limb_pose(f).copy() for f in ("left_foot", "right_foot")}
    x0 = np.zeros(12)
    x0[:3] = kin.com()
    x1 = x0.copy()
    x1[:3] += [0.0, 0.04, 0.0]
    x_d = PiecewisePolynomial.FirstOrderHold([0.5, 1.5], np.column_stack([x0, x1]))
    source = builder.AddSystem(TrajectorySource(x_d))
    builder.Connect(source.get_output_port(), ik.desired_centroidal_state_input)
    targets = {f: LimbTarget(X) for f, X in feet.items()}
    plan = StandInPlan(feet_contacts(feet), limb_targets=targets)
    plan_source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(plan)))
    poses_source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(feet)))
    builder.Connect(plan_source.get_output_port(), ik.contact_plan_input)
    builder.Connect(plan_source.get_output_port(), estimator.contact_plan_input)
    builder.Connect(poses_source.get_output_port(), ik.compliance_poses_input)
    builder.Connect(estimator.estimated_configuration_output, ik.estimated_configuration_input)
    builder.Connect(ik.joint_position_command_output, robot.GetInputPort("joint_position_command"))
    for name in ("joint_positions", "joint_velocities", "imu"):
        builder.Connect(robot.GetOutputPort(name), estimator.GetInputPort(name))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(2.5)
    robot_context = robot.GetMyContextFromRoot(simulator.get_context())
    true_com = robot.GetOutputPort("true_com").Eval(robot_context)
    np.testing.assert_allclose(true_com[:2], x1[:2], atol=0.01)
    true_pose = robot.GetOutputPort("true_base_pose").Eval(robot_context)
    assert true_pose[3] > np.cos(0.05 / 2)  # base tilt under 0.05 rad
