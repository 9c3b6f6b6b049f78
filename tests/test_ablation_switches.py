"""The three ablation switches (controller.use_tactile, controller.tactile_feedback,
controller.region.mode) from the CLI flags to the controller stages, and the measured contact
wrenches that reach the contact sequence's touch-down detection (METHOD.md §9)."""

import numpy as np
import pytest

from mcc_drake.cli import build_parser, run_overrides
from mcc_drake.diagrams.controller import MakeControllerDiagram
from mcc_drake.models.tactile_layout import TACTILE_SHEETS
from mcc_drake.scenario import load_scenario
from mcc_drake.studies.compare import PAPER_VARIANTS, TACTILE_VARIANTS, paper_variants
from mcc_drake.systems.contact_wrench_collector import ContactWrenchCollector


def _scenario(*flags):
    args = build_parser().parse_args(["run", "knee-contact", *flags])
    overrides, labels = run_overrides(args)
    return load_scenario(args.scenario, overrides, labels=labels)


@pytest.mark.parametrize("flags, use_tactile, feedback, region", [
    ((), True, True, "once"),
    (("--no-tactile",), False, True, "once"),  # the diagram turns the other two off
    (("--no-tactile-feedback",), True, False, "once"),
    (("--no-region-update",), True, True, "off"),
    (("--no-tactile-feedback", "--no-region-update"), True, False, "off"),
])
def test_each_flag_sets_its_own_switch(flags, use_tactile, feedback, region):
    c = _scenario(*flags).controller
    assert (c.use_tactile, c.tactile_feedback, c.region.mode) == (use_tactile, feedback, region)


def _stages(scenario):
    controller = MakeControllerDiagram(scenario)
    p = controller.parts
    collector = controller.GetSubsystemByName("contact_wrench_collector")
    options = scenario.controller.damping
    knee_gains = p.damping._gains["left_knee"]
    feedback = [np.array_equal(a, b) for a, b in
                zip(knee_gains, options.limb_gains("left_knee", True).phase_arrays(),
                    strict=True)]
    no_feedback = [np.array_equal(a, b) for a, b in
                   zip(knee_gains, options.limb_gains("left_knee", False).phase_arrays(),
                       strict=True)]
    assert all(feedback) != all(no_feedback)
    return (p.region_update._config.mode, all(feedback), set(collector.limbs))


def test_switches_reach_the_stages_and_no_tactile_means_no_sheet_anywhere():
    feet = {"left_foot", "right_foot"}
    # knee-contact: the feet and the left knee (tactile) are contact limbs.
    assert _stages(_scenario()) == ("once", True, feet | {"left_knee"})
    assert _stages(_scenario("--no-region-update")) == ("off", True, feet | {"left_knee"})
    assert _stages(_scenario("--no-tactile-feedback")) == ("once", False, feet | {"left_knee"})
    # The paper's "without tactile feedback": no feedback, no region update, and touch-down
    # detection sees only the F/T sensors.
    assert _stages(_scenario("--no-tactile")) == ("off", False, feet)


def test_measured_wrenches_reach_the_contact_sequence():
    """The collector's map is what ContactSequence's touch-down detection reads."""
    scenario = _scenario()
    controller = MakeControllerDiagram(scenario)
    context = controller.CreateDefaultContext()
    for name in ("joint_positions", "joint_velocities", "imu", "foot_wrenches"):
        port = controller.GetInputPort(name)
        port.FixValue(context, np.zeros(port.size()))
    w_feet = np.zeros(12)
    w_feet[5], w_feet[11] = 300.0, 200.0  # F/T force z of the left and right foot
    controller.GetInputPort("foot_wrenches").FixValue(context, w_feet)
    for sheet in TACTILE_SHEETS:
        port = controller.GetInputPort(f"tactile_{sheet}")
        port.FixValue(context, np.zeros(port.size()))
    sequence = controller.parts.sequence
    measured = sequence.measured_contact_wrenches_input.Eval(
        sequence.GetMyContextFromRoot(context))
    assert set(measured) == {"left_foot", "right_foot", "left_knee"}
    # Soles press on the floor: force z < 0 in the contact frame (z out of the sole).
    assert measured["left_foot"][5] < -250.0 and measured["right_foot"][5] < -150.0
    np.testing.assert_allclose(measured["left_knee"], 0.0, atol=1e-9)


def test_collector_copies_each_limb():
    collector = ContactWrenchCollector(("left_foot", "right_elbow"))
    context = collector.CreateDefaultContext()
    collector.measured_wrench_inputs["left_foot"].FixValue(context, np.arange(6.0))
    collector.measured_wrench_inputs["right_elbow"].FixValue(context, -np.arange(6.0))
    out = collector.measured_contact_wrenches_output.Eval(context)
    np.testing.assert_array_equal(out["left_foot"], np.arange(6.0))
    np.testing.assert_array_equal(out["right_elbow"], -np.arange(6.0))
    with pytest.raises(Exception, match="repeat"):
        ContactWrenchCollector(("left_foot", "left_foot"))


def test_compare_runs_the_papers_variants_per_scenario():
    assert paper_variants("sitting") == PAPER_VARIANTS
    assert paper_variants("knee-contact") == TACTILE_VARIANTS
    assert paper_variants("elbow-wall") == TACTILE_VARIANTS
    no_tactile = load_scenario("sitting", PAPER_VARIANTS[0].overrides()).controller
    assert not no_tactile.use_tactile
    full = load_scenario("sitting", PAPER_VARIANTS[1].overrides()).controller
    assert (full.use_tactile, full.tactile_feedback, full.region.mode) == (True, True, "off")


def test_compare_command_runs_the_papers_variants_or_all_four(tmp_path, monkeypatch, capsys):
    from mcc_drake.cli import main
    from mcc_drake.studies import compare as compare_module
    from mcc_drake.studies.compare import ALL_VARIANTS

    seen = []

    def fake_compare(scenario, out_dir, overrides, variants, progress=None):
        seen.append((scenario, tuple(overrides), variants))
        return [{"variant": v.name, "fell": False, "fall_time_s": None, "fall_reason": "",
                 "simulated_s": 1.0, "max_pitch_change_deg": 0.0} for v in variants]

    monkeypatch.setattr(compare_module, "compare", fake_compare)
    assert main(["compare", "sitting", "--out", str(tmp_path / "a"), "--quiet"]) == 0
    assert main(["compare", "knee-contact", "--all", "--set", "duration=2.0",
                 "--out", str(tmp_path / "b"), "--quiet"]) == 0
    assert seen[0][0] == "sitting" and seen[0][2] == PAPER_VARIANTS
    assert seen[1] == ("knee-contact", ("duration=2.0",), ALL_VARIANTS)
    assert "tactile-region-update" in capsys.readouterr().out
