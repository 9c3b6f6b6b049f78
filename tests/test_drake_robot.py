"""DrakeRobot (sim/drake_robot.py): the robot-side ports of MujocoRobot, and what they read.

Claims: the same port names, sizes, kinds and order as MujocoRobot; after settling both
engines agree on the standing robot (pose, CoM, joint angles, IMU, foot forces = weight);
servos hold the posture with the command unconnected; a push moves the base; noise is
reproducible per control tick.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import PortDataType

from mcc_drake.errors import ConfigError
from mcc_drake.models import jvrc1
from mcc_drake.sim.disturbance import ExternalForce
from mcc_drake.sim.drake_robot import DrakeRobot, DrakeRobotConfig
from mcc_drake.sim.mujoco_robot import MujocoRobot
from mcc_drake.sim.robot_config import SensorNoiseConfig

WEIGHT = jvrc1.TOTAL_MASS * 9.81


@pytest.fixture(scope="module")
def drake_robot():
    return DrakeRobot("flat")


@pytest.fixture(scope="module")
def mujoco_robot():
    return MujocoRobot("flat")


def _ports(system, kind):
    n = system.num_input_ports() if kind == "input" else system.num_output_ports()
    get = system.get_input_port if kind == "input" else system.get_output_port
    return [(get(i).get_name(), get(i).get_data_type(),
             get(i).size() if get(i).get_data_type() == PortDataType.kVectorValued else None)
            for i in range(n)]


def test_ports_have_the_names_sizes_kinds_and_order_of_mujoco_robot(drake_robot, mujoco_robot):
    assert _ports(drake_robot, "input") == _ports(mujoco_robot, "input")
    assert _ports(drake_robot, "output") == _ports(mujoco_robot, "output")


def test_standing_robot_reads_the_same_on_both_engines(drake_robot, mujoco_robot):
    cd, cm = drake_robot.CreateDefaultContext(), mujoco_robot.CreateDefaultContext()

    def both(name):
        return drake_robot.GetOutputPort(name).Eval(cd), mujoco_robot.GetOutputPort(name).Eval(cm)

    for name, tol in (("joint_positions", 0.01), ("true_base_pose", 0.005), ("true_com", 0.005)):
        d, m = both(name)
        np.testing.assert_allclose(d, m, atol=tol, err_msg=name)
    d, m = both("imu")
    np.testing.assert_allclose(d[:4], m[:4], atol=0.005)
    np.testing.assert_allclose(d[4:], [0, 0, 0, 0, 0, 9.81], atol=0.05)
    d, _ = both("foot_wrenches")
    assert abs(d[5] + d[11] - WEIGHT) < 0.02 * WEIGHT  # env on the feet, sensor frame z up
    assert abs(d[5] - d[11]) < 0.05 * WEIGHT
    assert drake_robot.GetOutputPort("true_contact_bodies").Eval(cd) == (
        "L_ANKLE_P_S", "R_ANKLE_P_S")
    wrenches = drake_robot.GetOutputPort("true_contact_wrenches").Eval(cd)
    assert set(wrenches) == {"left_foot", "right_foot"}
    # about the sole centre: the moment of a flat foot's pressure is small
    for w in wrenches.values():
        assert np.abs(w[:2]).max() < 10.0 and w[5] > 0.4 * WEIGHT
    forces = drake_robot.GetOutputPort("true_tactile_forces").Eval(cd)
    assert all(np.all(f == 0.0) for f in forces.values())


def test_servos_hold_the_posture_with_the_command_unconnected(drake_robot):
    simulator = Simulator(drake_robot)
    simulator.AdvanceTo(0.5)
    context = simulator.get_context()
    q = drake_robot.GetOutputPort("joint_positions").Eval(context)
    np.testing.assert_allclose(q, jvrc1.initial_joint_vector(), atol=0.01)
    pose = drake_robot.GetOutputPort("true_base_pose").Eval(context)
    assert abs(pose[2] - drake_robot.GetOutputPort("true_base_pose").Eval(
        drake_robot.CreateDefaultContext())[2]) < 0.002


def test_a_push_moves_the_base_forward():
    push = ExternalForce(body="PELVIS_S", start=0.0, duration=0.2, force_W=[150.0, 0.0, 0.0])
    robot = DrakeRobot("flat", config=DrakeRobotConfig(disturbances=[push], settle_time=0.3))
    simulator = Simulator(robot)
    x0 = robot.GetOutputPort("true_com").Eval(simulator.get_context())[0]
    simulator.AdvanceTo(0.2)
    context = simulator.get_context()
    assert robot.GetOutputPort("true_base_velocity").Eval(context)[3] > 0.02
    assert robot.GetOutputPort("true_com").Eval(context)[0] > x0 + 0.002


def test_noise_is_reproducible_per_tick_and_the_gyro_bias_is_applied():
    noise = SensorNoiseConfig(gyro_noise_std=0.01, gyro_bias=[0.1, 0.0, 0.0],
                              joint_position_noise_std=0.001)
    cfg = DrakeRobotConfig(sensors=noise, settle_time=0.0)
    robot = DrakeRobot("flat", config=cfg)
    a, b = robot.CreateDefaultContext(), robot.CreateDefaultContext()
    for name in ("imu", "joint_positions"):
        np.testing.assert_array_equal(robot.GetOutputPort(name).Eval(a),
                                      robot.GetOutputPort(name).Eval(b))
    assert abs(robot.GetOutputPort("imu").Eval(a)[4] - 0.1) < 0.05


def test_bad_config_is_rejected():
    with pytest.raises(ConfigError, match="control_period"):
        DrakeRobotConfig(control_period=0.0025)
    with pytest.raises(ConfigError, match="DrakeRobotConfig.settle_time"):
        DrakeRobotConfig(settle_time=-1.0)
    with pytest.raises(ConfigError, match="SensorNoiseConfig.gyro_noise_std"):
        DrakeRobotConfig(sensors=SensorNoiseConfig(gyro_noise_std=-1.0))
    with pytest.raises(ConfigError, match="SensorNoiseConfig.gyro_bias"):
        SensorNoiseConfig(gyro_bias=[0.1, 0.0])


def test_meshcat_gets_drakes_visualizer_and_contact_visualizer():
    from pydrake.geometry import Meshcat

    robot = DrakeRobot("flat", meshcat=Meshcat(), config=DrakeRobotConfig(settle_time=0.0))
    names = {s.get_name() for s in robot.GetSystems()}
    assert any("meshcat_visualizer" in n for n in names)
    assert any("contact_visualizer" in n for n in names)
    Simulator(robot).AdvanceTo(0.01)


def test_skin_modulus_and_friction_override_reach_the_geometries():
    from mcc_drake.scenario import DrakeContactOptions

    options = DrakeContactOptions(skin_modulus=2.0e6, skin_thickness=0.005, friction=0.8)
    robot = DrakeRobot("flat", config=DrakeRobotConfig(contact=options, settle_time=0.0))
    plant, inspector = robot.plant, robot.scene_graph.model_inspector()

    def props(body_name, geometry_name):
        for g in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(body_name)):
            if geometry_name in inspector.GetName(g):
                return inspector.GetProximityProperties(g)
        raise AssertionError(geometry_name)

    knee_pad = props("L_KNEE_S", "knee_pad")  # half thickness 15 mm -> modulus E_s * 3
    assert knee_pad.GetProperty("hydroelastic", "hydroelastic_modulus") == pytest.approx(6.0e6)
    assert knee_pad.GetProperty("material", "coulomb_friction").static_friction() == 0.8
    head = props("NECK_P_S", "head")  # not a skin link: the URDF's modulus
    assert head.GetProperty("hydroelastic", "hydroelastic_modulus") == jvrc1.HYDROELASTIC_MODULUS
    floor = next(g for g in plant.GetCollisionGeometriesForBody(plant.world_body())
                 if inspector.GetName(g).endswith("floor"))
    friction = inspector.GetProximityProperties(floor).GetProperty("material", "coulomb_friction")
    assert friction.dynamic_friction() == 0.8


def test_the_contact_approximation_is_a_scenario_option():
    from pydrake.multibody.plant import DiscreteContactApproximation

    from mcc_drake.scenario import DrakeContactOptions, load_scenario

    with pytest.raises(ConfigError, match="approximation = 'tamsi'"):
        DrakeContactOptions(approximation="tamsi")
    scenario = load_scenario("knee-contact", ["sim.drake.approximation=lagged"])
    robot = DrakeRobot("flat", config=DrakeRobotConfig(contact=scenario.sim.drake,
                                                       settle_time=0.0))
    assert (robot.plant.get_discrete_contact_approximation()
            == DiscreteContactApproximation.kLagged)
    assert (DrakeRobot("flat", config=DrakeRobotConfig(settle_time=0.0)).plant
            .get_discrete_contact_approximation() == DiscreteContactApproximation.kSap)


def test_the_com_follows_the_plant_state_of_each_context(drake_robot):
    """The read-outs' robot kinematics (a plant context kept by RobotReadout) follow the state
    of the context they are evaluated in: two contexts with different postures, evaluated in
    turn, each give the CoM of the plant's own body poses (mass-weighted body CoMs)."""
    plant = drake_robot.plant
    contexts = [drake_robot.CreateDefaultContext() for _ in range(2)]
    pc = plant.GetMyMutableContextFromRoot(contexts[1])
    q = plant.GetPositions(pc).copy()
    q[4:7] += [0.1, -0.05, 0.02]  # base moved
    q[7 + jvrc1.JOINT_NAMES.index("L_HIP_P")] -= 0.4  # a leg swung
    plant.SetPositions(pc, q)
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(drake_robot.robot)]
    mass = np.array([b.default_mass() for b in bodies])
    for _ in range(2):
        for context in contexts:
            drake_robot.GetOutputPort("true_com").Eval(context)  # interleaved evaluations
        for context in contexts:
            poses = plant.get_body_poses_output_port().Eval(
                plant.GetMyContextFromRoot(context))
            com = mass @ np.array([poses[b.index()].multiply(b.default_com()) for b in bodies])
            np.testing.assert_allclose(drake_robot.GetOutputPort("true_com").Eval(context),
                                       com / mass.sum(), atol=1e-12)
    com0, com1 = (drake_robot.GetOutputPort("true_com").Eval(c) for c in contexts)
    assert np.linalg.norm(com1 - com0) > 0.05
