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
    model, data = mujoco_model.load_mujoco("sitting")
    j = model.joint("seat_board_hinge")
    assert j.stiffness[0] == 100.0 and model.dof_damping[j.dofadr[0]] == 200.0
    np.testing.assert_allclose(j.range, [-0.5, 0.5])
    top = data.geom_xpos[model.geom("seat_board").id][2] + model.geom("seat_board").size[2]
    assert top == pytest.approx(0.40)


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
