import pytest

from mcc_drake.errors import ConfigError
from mcc_drake.scenario import apply_override, load_scenario, scenario_from_dict


def test_defaults_and_nested_values_load():
    s = scenario_from_dict({"name": "x", "duration": 3.0,
                            "controller": {"tactile_feedback": False},
                            "scene_params": {"block_height_error": 0.01}})
    assert s.controller.tactile_feedback is False
    assert s.controller.mpc.horizon_steps == 40
    assert s.scene_params["block_height_error"] == 0.01


@pytest.mark.parametrize("bad, needle", [
    ({"durationx": 1.0}, "durationx"),
    ({"duration": "abc"}, "duration"),
    ({"duration": -1.0}, "duration"),
    ({"controller": {"mpc": {"planner": "foo"}}}, "planner"),
    ({"controller": {"mpc": {"horizon_steps": "x"}}}, "controller.mpc.horizon_steps"),
    ({"controller": {"tactile_feedback": 3}}, "controller.tactile_feedback"),
    ({"pushes": [{"force": [1.0, 2.0]}]}, "pushes[0].force"),
    ({"sim": {"backend": "bullet"}}, "sim.backend"),
    ({"motion": "no_such_motion.yaml"}, "motion"),
    ({"controller": {"control_period": 0.0055}}, "control_period"),
    ({"controller": {"mpc": {"horizon_steps": 2.5}}}, "controller.mpc.horizon_steps=2.5: not an "
     "integer"),
    ({"sim": {"gyro_bias": [float("nan"), 0.0, 0.0]}}, "sim.gyro_bias[0]=nan: not a finite"),
    ({"controller": {"mpc": []}}, "controller.mpc=[]: not a mapping"),
])
def test_bad_values_name_their_key(bad, needle):
    with pytest.raises(ConfigError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        scenario_from_dict(bad)


def test_overrides_check_the_schema():
    d = {}
    apply_override(d, "controller.tactile_feedback", "false")
    apply_override(d, "scene_params.wall_height_error", "0.03")
    assert d == {"controller": {"tactile_feedback": False},
                 "scene_params": {"wall_height_error": 0.03}}
    with pytest.raises(ConfigError, match="unknown key 'foo'"):
        apply_override(d, "controller.foo", "1")
    with pytest.raises(ConfigError, match="no sub-keys"):
        apply_override(d, "duration.x", "1")


def test_unknown_scenario_name_lists_known_ones():
    with pytest.raises(ConfigError, match="unknown scenario 'nope'"):
        load_scenario("nope")


def test_push_default_start_is_balance_phase():
    s = scenario_from_dict({"balance_phase_start": 7.0,
                            "pushes": [{"force": [50.0, 0.0, 0.0]},
                                       {"start": 2.0, "duration": 0.5,
                                        "force": [0.0, 1.0, 0.0]}]})
    assert s.push_times() == [(7.0, 8.0), (2.0, 2.5)]


def test_the_paper_name_of_the_elbow_walk_loads_the_elbow_wall_scenario():
    s = load_scenario("elbow-wall-walk", ["scene.wall_height_error=0.03"])
    assert s.name == "elbow-wall" and s.scene_params["wall_height_error"] == 0.03
    s = load_scenario("sitting", ["scene.hinge_xy=[0.01, 0]"])
    assert s.scene_vectors["hinge_xy"] == [0.01, 0]


def test_exponent_numbers_are_floats_in_files_and_overrides(tmp_path):
    """YAML 1.1 (PyYAML) reads 1e4 and 1e-6 as strings; scenario text reads them as numbers."""
    s = load_scenario("knee-contact", ["controller.ik.com_weight=1e4", "duration=2e0"])
    assert s.controller.ik.com_weight == 1e4 and s.duration == 2.0
    path = tmp_path / "exp.yaml"
    path.write_text("motion: knee_contact.yaml\ncontroller:\n  mpc:\n    w_lambda: 5e-6\n")
    assert load_scenario(str(path)).controller.mpc.w_lambda == 5e-6
    with pytest.raises(ConfigError, match="controller.ik.com_weight"):
        load_scenario("knee-contact", ["controller.ik.com_weight=1e4x"])


def test_scenario_and_motion_files_share_one_reader(tmp_path):
    """The same typed reader (typed_yaml.read_typed) reads both kinds of file: the same kind
    of mistake gives the same kind of one-line message, with the file and the key."""
    from mcc_drake.control.motion import load_motion

    scenario = tmp_path / "s.yaml"
    scenario.write_text("motion: knee_contact.yaml\nduration: [1.0]\n")
    motion = tmp_path / "m.yaml"
    motion.write_text("duration: [1.0]\ncom: {targets: [{time: 0, position: [0, 0, 1]}]}\n"
                      "limbs: {}\n")
    with pytest.raises(ConfigError) as s_info:
        load_scenario(str(scenario))
    with pytest.raises(ConfigError) as m_info:
        load_motion(motion)
    assert str(s_info.value) == f"{scenario}: duration=[1.0]: not a number"
    assert str(m_info.value) == f"{motion}: duration=[1.0]: not a number"
    motion.write_text("duraton: 1.0\n")
    with pytest.raises(ConfigError, match=r"m.yaml: unknown key 'duraton' \(known: name, "):
        load_motion(motion)
