"""MujocoRobot: ports, standing physics (F/T and IMU signs), servo tracking, Context isolation."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mcc_drake.control.tactile import calibrate
from mcc_drake.models import jvrc1
from mcc_drake.models.tactile_layout import TACTILE_SHEETS
from mcc_drake.sim.disturbance import ExternalForce
from mcc_drake.sim.mujoco_robot import MujocoRobot, MujocoRobotConfig, _build_model
from mcc_drake.sim.robot_config import SensorNoiseConfig

G = 9.81


@pytest.fixture(scope="module")
def flat_model():
    pytest.importorskip("mcc_drake.models.mujoco_model")
    return _build_model("flat", None, None)


def _robot(model, **config):
    return MujocoRobot(model=model, config=MujocoRobotConfig(**config))


def _run(robot, t_end, context=None):
    simulator = Simulator(robot, context or robot.CreateDefaultContext())
    simulator.AdvanceTo(t_end)
    return simulator.get_context()


@pytest.fixture(scope="module")
def standing(flat_model):
    robot = _robot(flat_model)
    return robot, _run(robot, 0.5)


def test_ports_are_the_robot_side_contract(standing):
    robot, _ = standing
    assert robot.GetInputPort("joint_position_command").size() == jvrc1.NUM_JOINTS
    sizes = {"joint_positions": 32, "joint_velocities": 32, "imu": 10, "foot_wrenches": 12,
             "true_base_pose": 7, "true_base_velocity": 6, "true_com": 3}  # fmt: skip
    sizes |= {f"tactile_{name}": sheet.num_cells for name, sheet in TACTILE_SHEETS.items()}
    for name, size in sizes.items():
        assert robot.GetOutputPort(name).size() == size, name
    for name in ("true_contact_wrenches", "true_contact_bodies"):
        robot.GetOutputPort(name)


def test_standing_feet_carry_the_weight_upward(standing, flat_model):
    robot, context = standing
    mg = flat_model.body_subtreemass[robot._index.base_body] * G
    w = robot.GetOutputPort("foot_wrenches").Eval(context)
    # The F/T frames stay near world-aligned when standing: the vertical forces are +z.
    assert w[5] > 0.3 * mg and w[11] > 0.3 * mg
    assert w[5] + w[11] == pytest.approx(mg, rel=0.02)
    truth = robot.GetOutputPort("true_contact_wrenches").Eval(context)
    assert set(truth) == {"left_foot", "right_foot"}
    f_W = truth["left_foot"][3:] + truth["right_foot"][3:]
    np.testing.assert_allclose(f_W, [0.0, 0.0, mg], atol=0.02 * mg)
    bodies = robot.GetOutputPort("true_contact_bodies").Eval(context)
    assert set(bodies) == set(jvrc1.FOOT_LINKS.values())


def test_foot_moment_locates_the_cop_under_the_sole(standing):
    robot, context = standing
    w = robot.GetOutputPort("foot_wrenches").Eval(context)
    for side in (0, 1):
        M, f = w[6 * side : 6 * side + 3], w[6 * side + 3 : 6 * side + 6]
        # CoP in the sensor frame on the sole plane z = SOLE_Z: M = p x f.
        x = (-M[1] + jvrc1.SOLE_Z * f[0]) / f[2]
        y = (M[0] + jvrc1.SOLE_Z * f[1]) / f[2]
        assert -0.095 < x < 0.157 and abs(y) < 0.05


def test_imu_reads_gravity_up_and_the_configured_bias(flat_model):
    robot = _robot(flat_model, sensors=SensorNoiseConfig(gyro_bias=[0.01, -0.02, 0.03]))
    context = _run(robot, 0.3)
    imu = robot.GetOutputPort("imu").Eval(context)
    assert np.linalg.norm(imu[:4]) == pytest.approx(1.0)
    assert abs(imu[0]) > 0.99  # upright pelvis
    np.testing.assert_allclose(imu[4:7], [0.01, -0.02, 0.03], atol=5e-3)
    np.testing.assert_allclose(imu[7:10], [0.0, 0.0, G], atol=0.3)


def test_servo_tracks_a_joint_command(flat_model):
    robot = _robot(flat_model)
    context = robot.CreateDefaultContext()
    q_cmd = jvrc1.initial_joint_vector()
    neck = jvrc1.JOINT_NAMES.index("NECK_Y")
    q_cmd[neck] = 0.3
    robot.GetInputPort("joint_position_command").FixValue(context, q_cmd)
    _run(robot, 0.5, context)
    q = robot.GetOutputPort("joint_positions").Eval(context)
    assert q[neck] == pytest.approx(0.3, abs=0.02)


def test_two_contexts_do_not_interfere_and_runs_replay(flat_model):
    robot = _robot(flat_model, sensors=SensorNoiseConfig(gyro_noise_std=0.01))
    a, b = robot.CreateDefaultContext(), robot.CreateDefaultContext()
    before = robot.GetOutputPort("imu").Eval(b).copy()
    _run(robot, 0.1, a)
    np.testing.assert_array_equal(robot.GetOutputPort("imu").Eval(b), before)
    _run(robot, 0.1, b)
    for name in ("imu", "joint_positions", "foot_wrenches"):
        np.testing.assert_array_equal(
            robot.GetOutputPort(name).Eval(a), robot.GetOutputPort(name).Eval(b)
        )


def test_standing_tactile_sheets_read_about_zero(standing):
    robot, context = standing
    cal = robot.config.tactile.calibration
    for name in TACTILE_SHEETS:
        raw = robot.GetOutputPort(f"tactile_{name}").Eval(context)
        assert np.all(calibrate(raw, cal) < 0.5), name


def test_push_on_the_pelvis_moves_the_base(flat_model):
    push = ExternalForce(body=jvrc1.BASE_LINK, start=0.05, duration=0.1, force_W=[150.0, 0, 0])
    robot = _robot(flat_model, disturbances=[push])
    context = _run(robot, 0.15)
    v_W = robot.GetOutputPort("true_base_velocity").Eval(context)[3:]
    assert v_W[0] > 0.05
