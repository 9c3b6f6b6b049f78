"""The controller's configuration tree (Scenario.controller): every leaf settable with --set,
values arriving in the built systems, one control period for every system, --print-config."""

import dataclasses
import typing

import numpy as np
import pytest
import yaml

from mcc_drake import cli, typed_yaml
from mcc_drake.diagrams.controller import MakeControllerDiagram
from mcc_drake.errors import ConfigError
from mcc_drake.scenario import ControllerOptions, load_scenario, scenario_from_dict

# Leaves whose value must be one of a few names, or whose valid range a generic change leaves:
# the value to set instead.
_SPECIAL = {
    "control_period": 0.004,
    "region.mode": "continuous",
    "mpc.planner": "preview",
    "distribution.solver": "osqp",
    "stabilizer.orientation_reference": "planned",
    "mpc_prefetch": "on",
    "tactile.array.faults.dead_cells": [1],
}


def _leaves(cls: type, prefix: str = ""):
    """(dotted key, type) of every leaf of a dataclass tree."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp, key = hints[f.name], f"{prefix}{f.name}"
        if dataclasses.is_dataclass(tp):
            yield from _leaves(tp, key + ".")
        else:
            yield key, tp


def _get(obj, key: str):
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def _changed(key: str, value):
    """A valid value of the leaf different from its default."""
    if key in _SPECIAL:
        return _SPECIAL[key]
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return 0.9 * value if value != 0.0 else 0.1
    if isinstance(value, list) and all(isinstance(v, float | int) for v in value):
        return [0.9 * v if v != 0.0 else 0.1 for v in value]
    raise AssertionError(f"no test value for controller.{key} = {value!r}")


LEAVES = list(_leaves(ControllerOptions))


def test_the_tree_has_every_stage_and_the_paper_parameters():
    keys = {key for key, _ in LEAVES}
    for stage in ("tactile", "region", "estimator", "mpc", "stabilizer", "distribution",
                  "damping", "ik"):
        assert any(k.startswith(stage + ".") for k in keys), stage
    assert "tactile.contact.contact_threshold" in keys
    assert "damping.gains.knee.contact.kd_linear" in keys
    # Period-like fields live only at the top: no stage has its own period.
    assert [k for k in keys if k.endswith("period")] == ["control_period"]
    defaults = ControllerOptions()
    assert defaults.tactile.contact.contact_threshold == 3.0  # the paper's 3 N
    assert defaults.damping.gains.foot.non_contact.kd_linear == [300, 300, 300]  # Table II
    assert defaults.damping.gains.thigh.contact.kd_linear == [300, 300, 1e5]


@pytest.mark.parametrize("key", [k for k, _ in LEAVES])
def test_every_leaf_is_settable_with_set(key):
    default = _get(load_scenario("knee-contact").controller, key)
    value = _changed(key, default)
    assert value != default
    text = yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()
    s = load_scenario("knee-contact", [f"controller.{key}={text}"])
    np.testing.assert_equal(_get(s.controller, key), value)


def test_set_values_arrive_in_the_built_systems():
    s = load_scenario("knee-contact", [
        "controller.control_period=0.004",
        "controller.tactile.contact.contact_threshold=4.5",
        "controller.tactile.array.calibration.gain=0.04",
        "controller.damping.gains.knee.contact.kd_linear=[310, 320, 2500]",
        "controller.damping.gains.foot.non_contact.ks_angular=[410, 420, 430]",
        "controller.estimator.max_prediction=0.03",
        "controller.estimator.ekf.accel_noise=25.0",
        "controller.region.mode=continuous",
        "controller.region.start_time=1.5",
        "controller.region.vertex_tolerance=0.03",
        "controller.ik.com_gain=0.4",
    ])
    d = MakeControllerDiagram(s)
    parts = d.parts
    knee = d.GetSubsystemByName("contact_estimator_left_knee")
    assert knee.config.contact_threshold == 4.5
    array = d.GetSubsystemByName("tactile_array_left_knee")
    assert array.config.calibration.gain == 0.04 and array.period == 0.004
    contact, _ = parts.damping.phase_gains("left_knee")
    np.testing.assert_array_equal(contact[0][3:], [310, 320, 2500])  # K_d [angular; linear]
    _, non_contact = parts.damping.phase_gains("left_foot")
    np.testing.assert_array_equal(non_contact[1][:3], [410, 420, 430])  # K_s angular
    assert parts.damping.period == 0.004
    assert parts.estimator.config.max_prediction == 0.03
    assert parts.estimator.config.ekf.accel_noise == 25.0
    assert parts.estimator.period == 0.004
    region = parts.region_update.config
    assert (region.mode, region.start_time, region.vertex_tolerance) == ("continuous", 1.5, 0.03)
    assert parts.ik._ik.config.com_gain == 0.4 and parts.ik._ik.period == 0.004


@pytest.mark.parametrize("period", [0.004, 0.005, 0.01])
def test_one_control_period_for_every_system(period):
    """Every periodic discrete update of the controller and of the closed loop (the log's
    SampleClock included) runs at controller.control_period: none keeps its own 5 ms."""
    from mcc_drake.diagrams.simulation import MakeMujocoSimDiagram

    s = load_scenario("knee-contact", [f"controller.control_period={period}"])
    for diagram in (MakeControllerDiagram(s), MakeMujocoSimDiagram(s)):
        attribute = diagram.GetUniquePeriodicDiscreteUpdateAttribute()
        assert attribute is not None, "systems with different periods"
        assert (attribute.period_sec(), attribute.offset_sec()) == (period, 0.0)
    assert MakeMujocoSimDiagram(s).robot.config.control_period == period


def test_the_hardware_diagram_runs_at_the_control_period():
    from mcc_drake.diagrams.hardware import MakeHardwareDiagram

    s = load_scenario("knee-contact", ["controller.control_period=0.004"])
    diagram = MakeHardwareDiagram(s, address="udp://127.0.0.1:9")
    try:
        attribute = diagram.GetUniquePeriodicDiscreteUpdateAttribute()
        assert attribute is not None and attribute.period_sec() == 0.004
        assert diagram.robot.period == 0.004
    finally:
        diagram.robot.close()
    from mcc_drake.hardware.interface import HardwareInterfaceConfig, RobotHardwareInterface

    with pytest.raises(ConfigError, match="send_delay"):  # the send must come within a period
        RobotHardwareInterface(HardwareInterfaceConfig(send_delay=0.004), period=0.004)


def test_yaml_off_is_a_mode_not_a_boolean():
    assert typed_yaml.load("mode: off") == {"mode": "off"}
    assert typed_yaml.load("a: true\nb: False") == {"a": True, "b": False}
    s = load_scenario("knee-contact", ["controller.region.mode=off"])
    assert s.controller.region.mode == "off"
    with pytest.raises(ConfigError, match="mode"):
        load_scenario("knee-contact", ["controller.region.mode=sometimes"])
    with pytest.raises(ConfigError, match="region.mode"):
        load_scenario("knee-contact", ["controller.region.mode=false"])


def test_a_bad_leaf_value_names_its_key():
    with pytest.raises(ConfigError, match="contact_threshold"):
        load_scenario("knee-contact", ["controller.tactile.contact.contact_threshold=-1"])
    with pytest.raises(ConfigError, match="gain_ramp_time"):
        load_scenario("knee-contact", ["controller.damping.gain_ramp_time=0.001"])
    with pytest.raises(ConfigError, match="unknown key 'period'"):
        load_scenario("knee-contact", ["controller.estimator.period=0.004"])


def test_print_config_prints_the_resolved_tree_and_does_not_simulate(tmp_path, capsys):
    out = tmp_path / "never"
    code = cli.main(["run", "knee-contact", "--print-config", "--out", str(out),
                     "--set", "controller.tactile.contact.contact_threshold=4.5",
                     "--no-region-update"])
    assert code == 0
    assert not out.exists()
    data = typed_yaml.load(capsys.readouterr().out)
    assert data["controller"]["tactile"]["contact"]["contact_threshold"] == 4.5
    assert data["controller"]["region"]["mode"] == "off"
    assert data["controller"]["damping"]["gains"]["knee"]["contact"]["kd_linear"] == \
        [300.0, 300.0, 2000.0]
    # The printed tree loads back to the same scenario.
    expected = load_scenario("knee-contact", ["controller.tactile.contact.contact_threshold=4.5",
                                              "controller.region.mode=off"])
    assert scenario_from_dict(data) == expected


def test_sweep_accepts_a_nested_controller_key():
    from mcc_drake.studies.sweep_spec import parse_compare, parse_grid, validate_overrides

    variants = parse_compare("controller.region.mode=off,once")
    axis = parse_grid("controller.tactile.contact.contact_threshold=2:4:1")
    seen = set()
    for variant in variants:
        for value in axis.values:
            s = validate_overrides("knee-contact", [*variant.overrides, *axis.overrides(value)])
            seen.add((s.controller.region.mode, s.controller.tactile.contact.contact_threshold))
    assert seen == {(m, t) for m in ("off", "once") for t in (2, 3, 4)}
