
import numpy as np
import pytest
from conftest import StandInPlan, feet_contacts
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from mcc_drake.control.estimation import GRAVITY, ImuEkfConfig
from mcc_drake.control.so3 import rpy_to_matrix
from mcc_drake.models import jvrc1
from mcc_drake.systems.state_estimator import StateEstimator, StateEstimatorConfig


@pytest.fixture(scope="module")
def estimator():
    return StateEstimator(period=0.005)


def truth(estimator, p_WB, rpy):
    kin = estimator.kinematics()
    joints = jvrc1.initial_joint_vector()
    q = kin.configuration(p_WB, rpy_to_matrix(rpy), joints)
    kin.update(q)
    contacts = feet_contacts({f: kin.limb_pose(f).copy() for f in jvrc1.FEET})
    plan = StandInPlan(contacts, np.array([9.0, 9.0, 9.0]))  # unused: see control/estimation.py
    R_WI = rpy_to_matrix(rpy) @ kin.R_BI
    imu = np.concatenate(([1.0, 0.0, 0.0, 0.0], np.zeros(3), R_WI.T @ [0.0, 0.0, GRAVITY]))
    return q, joints, imu, plan, kin.com()


def fix(estimator, context, joints, imu, plan):
    estimator.joint_positions_input.FixValue(context, joints)
    estimator.joint_velocities_input.FixValue(context, np.zeros_like(joints))
    estimator.imu_input.FixValue(context, imu)
    estimator.contact_plan_input.FixValue(context, AbstractValue.Make(plan))


def test_ports_and_sizes(estimator):
    assert estimator.get_input_port(0).get_name() == "joint_positions"
    assert estimator.estimated_centroidal_state_output.size() == 12
    assert estimator.estimated_configuration_output.size() == 39
    assert estimator.estimated_velocity_output.size() == 38
    assert estimator.estimator_status_output.get_name() == "estimator_status"


def test_standing_still_recovers_base_and_com(estimator):
    rpy = np.array([0.05, -0.08, 0.0])
    q, joints, imu, plan, com = truth(estimator, np.array([0.1, -0.2, 0.85]), rpy)
    context = estimator.CreateDefaultContext()
    fix(estimator, context, joints, imu, plan)
    simulator = Simulator(estimator, context)
    simulator.AdvanceTo(0.5)
    x = estimator.estimated_centroidal_state_output.Eval(context)
    q_est = estimator.estimated_configuration_output.Eval(context)
    np.testing.assert_allclose(q_est[:3], q[:3], atol=1e-6)
    np.testing.assert_allclose(x[:3], com, atol=1e-6)
    np.testing.assert_allclose(x[3:6], rpy, atol=1e-6)
    np.testing.assert_allclose(x[6:], 0.0, atol=1e-9)
    np.testing.assert_allclose(estimator.estimator_status_output.Eval(context), [0, 0, 1])


def test_before_the_first_update_the_tilt_comes_from_the_accelerometer(estimator):
    rpy = np.array([0.1, 0.05, 0.0])
    _, joints, imu, plan, com = truth(estimator, np.array([0.0, 0.0, 0.8]), rpy)
    context = estimator.CreateDefaultContext()
    fix(estimator, context, joints, imu, plan)
    x = estimator.estimated_centroidal_state_output.Eval(context)
    np.testing.assert_allclose(x[3:6], rpy, atol=1e-9)
    np.testing.assert_allclose(x[:3], com, atol=1e-9)


def test_nan_sensor_data_holds_the_last_estimate_and_is_flagged(estimator):
    _, joints, imu, plan, _ = truth(estimator, np.array([0.0, 0.0, 0.8]), np.zeros(3))
    context = estimator.CreateDefaultContext()
    fix(estimator, context, joints, imu, plan)
    simulator = Simulator(estimator, context)
    simulator.AdvanceTo(0.1)
    x_good = estimator.estimated_centroidal_state_output.Eval(context).copy()
    bad_imu = imu.copy()
    bad_imu[5] = np.nan
    estimator.imu_input.FixValue(context, bad_imu)
    bad_joints = joints.copy()
    bad_joints[3] = np.nan
    estimator.joint_positions_input.FixValue(context, bad_joints)
    simulator.AdvanceTo(0.2)
    x = estimator.estimated_centroidal_state_output.Eval(context)
    np.testing.assert_array_equal(x, x_good)
    assert np.isfinite(estimator.estimated_configuration_output.Eval(context)).all()
    status = estimator.estimator_status_output.Eval(context)
    assert status[0] == 1.0 and status[1] >= 19
    fix(estimator, context, joints, imu, plan)
    simulator.AdvanceTo(0.25)
    assert estimator.estimator_status_output.Eval(context)[0] == 0.0


def test_rejects_a_bad_period():
    with pytest.raises(ValueError, match="period"):
        StateEstimator(period=0.0)


def test_matches_mujoco_ground_truth_standing():
    """IMU and kinematic conventions end to end: the robot holds its initial posture in MuJoCo
    (gyro bias 0.01 rad/s); the estimate matches the simulator's true base and CoM."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

    from mcc_drake.conventions import quat_wxyz_to_matrix
    from mcc_drake.sim.mujoco_robot import MujocoRobot, MujocoRobotConfig
    from mcc_drake.sim.robot_config import SensorNoiseConfig

    builder = DiagramBuilder()
    config = MujocoRobotConfig(sensors=SensorNoiseConfig(gyro_bias=[0.01, -0.01, 0.005]))
    robot = builder.AddSystem(MujocoRobot("flat", config=config))
    # The robot stands still with no controller: a 1 s standing calibration learns the bias.
    estimator = builder.AddSystem(StateEstimator(
        StateEstimatorConfig(ekf=ImuEkfConfig(static_time=1.0)), period=0.005))
    p_WB0 = jvrc1.initial_configuration()[:3]  # the feet planned where MuJoCo starts them
    _, joints, _, plan, _ = truth(estimator, p_WB0, np.zeros(3))
    command = builder.AddSystem(ConstantVectorSource(joints))
    builder.Connect(command.get_output_port(), robot.GetInputPort("joint_position_command"))
    for name in ("joint_positions", "joint_velocities", "imu"):
        builder.Connect(robot.GetOutputPort(name), estimator.GetInputPort(name))
    plan_source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(plan)))
    builder.Connect(plan_source.get_output_port(), estimator.contact_plan_input)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(3.0)
    root = simulator.get_context()
    robot_context = robot.GetMyContextFromRoot(root)
    context = estimator.GetMyContextFromRoot(root)
    x = estimator.estimated_centroidal_state_output.Eval(context)
    true_com = robot.GetOutputPort("true_com").Eval(robot_context)
    true_pose = robot.GetOutputPort("true_base_pose").Eval(robot_context)
    R_true = quat_wxyz_to_matrix(true_pose[3:])
    R_est = rpy_to_matrix(x[3:6])
    tilt = np.arccos(np.clip((R_true.T @ [0, 0, 1]) @ (R_est.T @ [0, 0, 1]), -1.0, 1.0))
    assert tilt < 5e-3
    np.testing.assert_allclose(x[:3], true_com, atol=5e-3)
    np.testing.assert_allclose(x[6:9], 0.0, atol=0.02)


def _yaw_after(robot_dt: float | None, ticks: int = 40) -> float:
    """Estimated yaw after `ticks` 5 ms updates with a 0.5 rad/s yaw rate, the robot's sample
    clock advancing robot_dt per tick (None: no measurement_time input)."""
    est = StateEstimator(period=0.005, measurement_time_input=robot_dt is not None)
    _, joints, imu, plan, _ = truth(est, np.array([0.0, 0.0, 0.8]), np.zeros(3))
    imu = imu.copy()
    imu[4:7] = est.kinematics().R_BI.T @ [0.0, 0.0, 0.5]  # yaw rate, IMU frame
    context = est.CreateDefaultContext()
    fix(est, context, joints, imu, plan)
    simulator = Simulator(est, context)
    for k in range(ticks + 1):
        if robot_dt is not None:
            est.measurement_time_input.FixValue(context, [100.0 + robot_dt * k])
        simulator.AdvanceTo(0.005 * k + 1e-4)  # the update at 0.005 k
    return float(est.estimated_centroidal_state_output.Eval(context)[5])


def test_robot_timestamps_set_the_prediction_step():
    nominal = _yaw_after(None)
    assert nominal == pytest.approx(0.5 * 0.005 * 40, rel=0.05)
    # the robot's samples 5 ms apart: as without timestamps
    assert _yaw_after(0.005) == pytest.approx(nominal, rel=1e-6)
    # a controller running at half the robot's speed: 10 ms of robot time per tick
    assert _yaw_after(0.010) == pytest.approx(2.0 * nominal, rel=0.05)
    # the same sample again and again (state packets lost): nothing new is integrated
    assert abs(_yaw_after(0.0)) < 1e-9
    default = StateEstimator(period=0.005)  # no such input unless asked for
    assert default.measurement_time_input is None and not default.HasInputPort("measurement_time")


def _predicted(horizon: float | None):
    """(estimated configuration, yaw) with a 0.5 rad/s yaw rate and one joint moving at
    2 rad/s, the prediction horizon input at `horizon` (None: no such input)."""
    est = StateEstimator(period=0.005, prediction_input=horizon is not None)
    _, joints, imu, plan, _ = truth(est, np.array([0.0, 0.0, 0.8]), np.zeros(3))
    imu = imu.copy()
    imu[4:7] = est.kinematics().R_BI.T @ [0.0, 0.0, 0.5]
    rates = np.zeros_like(joints)
    rates[0] = 2.0
    context = est.CreateDefaultContext()
    fix(est, context, joints, imu, plan)
    est.joint_velocities_input.FixValue(context, rates)
    if horizon is not None:
        est.prediction_horizon_input.FixValue(context, [horizon])
    Simulator(est, context).AdvanceTo(0.0)  # the EKF initialized, no rotation integrated
    q = est.estimated_configuration_output.Eval(context).copy()
    return q, float(est.estimated_centroidal_state_output.Eval(context)[5]), joints


def test_prediction_over_the_loop_delay():
    q0, yaw0, joints = _predicted(None)
    assert yaw0 == pytest.approx(0.0, abs=1e-9)
    for horizon, used in ((0.0, 0.0), (0.02, 0.02), (1.0, 0.05), (np.nan, 0.0), (-1.0, 0.0)):
        q, yaw, _ = _predicted(horizon)
        assert yaw == pytest.approx(0.5 * used, abs=1e-9), horizon
        # the moving joint advanced by its velocity over the horizon, the others not
        np.testing.assert_allclose(q[7:], q0[7:] + np.eye(len(joints))[0] * 2.0 * used,
                                   atol=1e-12)
    with pytest.raises(ValueError, match="max_prediction"):
        StateEstimatorConfig(max_prediction=-0.01)
