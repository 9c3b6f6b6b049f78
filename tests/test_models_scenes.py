"""Scenes load in MuJoCo and Drake from one description; bad parameters fail clearly."""

import mujoco
import numpy as np
import pytest

from mcc_drake.errors import ConfigError, ModelError
from mcc_drake.models import drake_model, mujoco_model, scenes


@pytest.mark.parametrize("name", sorted(scenes.SCENES))
def test_scene_loads_in_both_engines(name):
    scene = scenes.make_scene(name)
    model = mujoco_model.build_model(name)
    m = drake_model.build_plant(name)
    for box in scene.boxes():
        g = model.geom(box.name)
        np.testing.assert_allclose(g.size, box.half_size)
        assert m.plant.num_collision_geometries() > 0
    n_boards = len(scene.hinged_boards())
    assert model.nq == 39 + n_boards
    assert m.plant.num_positions() == 39 + n_boards


def test_elbow_wall_geometry_and_height_error():
    scene = scenes.make_scene("elbow-wall", {"wall_height_error": 0.03})
    (wall,) = scene.boxes()
    n = wall.X_WG[:3, 2]
    np.testing.assert_allclose(n, [0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-12)  # towards robot, up
    p_top = wall.X_WG[:3, 3] + n * wall.half_size[2]
    np.testing.assert_allclose(p_top[1:], [-0.65, 1.03], atol=1e-12)


def test_sitting_hinge_in_mujoco():
    """The reference's seat (METHOD.md §10 C): 100 N m/rad, 200 N m s/rad, armature 100,
    +-0.5 rad, 10 kg board 0.10 m deep centred at x = 0.2, hinged at its centre, top 0.735."""
    model, data = mujoco_model.load_mujoco("sitting")
    j = model.joint("seat_board_hinge")
    assert j.stiffness[0] == 100.0 and model.dof_damping[j.dofadr[0]] == 200.0
    assert model.dof_armature[j.dofadr[0]] == 100.0
    np.testing.assert_allclose(j.range, [-0.5, 0.5])
    board = model.geom("seat_board")
    np.testing.assert_allclose(data.geom_xpos[board.id], [0.2, 0.0, 0.725], atol=1e-12)
    np.testing.assert_allclose(2 * board.size, [0.10, 0.50, 0.02])
    np.testing.assert_allclose(data.xanchor[j.id], [0.2, 0.0, 0.725], atol=1e-12)
    assert model.body_mass[model.body("seat_board").id] == pytest.approx(10.0)


def test_sitting_set_up_tips_without_cop_control_and_the_feet_hang_free():
    """The seated robot of motions/sitting.yaml on the default seat: its weight's tipping
    stiffness m g h exceeds the hinge spring, only part of each thigh sheet is over the board,
    and no point of the feet reaches the floor at either hinge limit."""
    import pinocchio as pin

    from mcc_drake.control.motion import load_motion
    from mcc_drake.models import jvrc1
    from mcc_drake.scenario import MOTION_DIR

    motion = load_motion(MOTION_DIR / "sitting.yaml")
    assert set(motion.limbs) == {"left_thigh", "right_thigh"}  # the feet are no contacts
    q = motion.initial_configuration()
    model, data = jvrc1.load_pinocchio()
    pin.framesForwardKinematics(model, data, q)
    com = pin.centerOfMass(model, data, q)
    scene = scenes.make_scene("sitting")
    (board,) = scene.hinged_boards()
    p_hinge = board.X_WH[:3, 3]
    h = com[2] - p_hinge[2]
    m_g_h = pin.computeTotalMass(model) * 9.81 * h
    assert abs(com[0] - p_hinge[0]) < 0.002  # seated over the hinge
    assert m_g_h > 1.2 * board.stiffness
    lo, hi = p_hinge[0] - board.half_size[0], p_hinge[0] + board.half_size[0]
    for limb in ("left_thigh", "right_thigh"):
        X_WC = data.oMf[model.getFrameId(limb)]
        assert X_WC.translation[2] == pytest.approx(0.735, abs=1e-3)  # on the board's top
        sheet_x = X_WC.translation[0] + np.array([-0.09, 0.09])
        covered = (min(hi, sheet_x[1]) - max(lo, sheet_x[0])) / np.ptp(sheet_x)
        assert 0.3 < covered < 0.7  # partial support, both board edges under the sheet
        assert sheet_x[0] < lo and hi < sheet_x[1]
    for side in ("R", "L"):
        p = next(p for p in jvrc1.COLLISION_PRIMITIVES if p.name == f"{side}_foot")
        X = data.oMf[model.getFrameId(p.link)].homogeneous @ p.X_LG()
        corners = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
        W = (X[:3, :3] @ (corners * np.asarray(p.size)).T).T + X[:3, 3]
        for angle in (board.lower, board.upper):  # the robot turned rigidly about the hinge
            c, s = np.cos(angle), np.sin(angle)
            d = W - p_hinge
            z = p_hinge[2] - s * d[:, 0] + c * d[:, 2]
            assert z.min() > 0.1


def test_knee_block_height():
    scene = scenes.make_scene("knee-contact", {"block_height_error": -0.02})
    block = scene.boxes()[0]
    assert block.X_WG[2, 3] + block.half_size[2] == pytest.approx(0.33)


@pytest.mark.parametrize(
    "name, params, field",
    [
        ("knee-contact", {"block_size": [-0.1, 0.1]}, "block_size"),
        ("elbow-wall", {"wall_friction": 3.0}, "wall_friction"),
        ("sitting", {"hinge_range": -0.5}, "hinge_range"),
        ("sitting", {"board_size": [0.3, 0.4]}, "board_size"),
        ("flat", {"no_such_field": 1.0}, "no_such_field"),
    ],
)
def test_bad_parameter_names_field_and_range(name, params, field):
    with pytest.raises(ConfigError, match=field):
        scenes.make_scene(name, params)


def test_unknown_scene_lists_allowed_names():
    with pytest.raises(ConfigError, match="knee-contact"):
        mujoco_model.build_model("moon")
    with pytest.raises(ConfigError, match="allowed"):
        drake_model.build_plant("moon")


def test_bad_options_and_missing_model_file(tmp_path):
    with pytest.raises(ConfigError, match="timestep"):
        mujoco_model.MujocoOptions(timestep=-1.0)
    with pytest.raises(ConfigError, match="contact_model"):
        drake_model.DrakeOptions(contact_model="magic")
    from mcc_drake.models.urdf_tree import parse_urdf

    with pytest.raises(ModelError, match="cannot read URDF"):
        parse_urdf(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><link name='b'/></robot>")
    with pytest.raises(ModelError, match="single tree"):
        parse_urdf(bad)


def test_mujoco_sensors_exist():
    model = mujoco_model.build_model("flat")
    for name in (
        "lfsensor_force",
        "lfsensor_torque",
        "rfsensor_force",
        "rfsensor_torque",
        "imu_quat",
        "imu_gyro",
        "imu_accel",
    ):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name) >= 0


def test_knee_scenario_has_no_hand_bar():
    """The knee motion makes no grasp: the scenario leaves the reference's bar out (an
    obstacle the torso met on front pushes); bar_length 0 means no bar."""
    from mcc_drake.scenario import load_scenario

    s = load_scenario("knee-contact")
    names = [b.name for b in scenes.make_scene(s.scene, s.scene_parameters()).boxes()]
    assert names == ["knee_block"]
    assert "hand_bar" in [b.name for b in scenes.make_scene("knee-contact").boxes()]
    with pytest.raises(ConfigError, match="bar_length"):
        scenes.make_scene("knee-contact", {"bar_length": -0.1})
