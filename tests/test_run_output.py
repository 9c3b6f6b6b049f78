"""A run's output folder is written whole (staging folder renamed into place), its progress is
exact and plain off a terminal, and its printed summary is a readable table."""

import io

import pytest

from mcc_drake.analysis.phases import motion_phases, phase_at
from mcc_drake.control.motion import load_motion
from mcc_drake.errors import ConfigError
from mcc_drake.run import RunResult, run_scenario
from mcc_drake.run_output import Progress, StagedOutput, check_out_dir, focus_of, staged_output
from mcc_drake.run_summary import summary_text
from mcc_drake.scenario import load_scenario


@staged_output
def _fake_run(out_dir=None, *, fail: BaseException | None = None):
    (out_dir / "log.npz").write_text("new log")
    if fail is not None:
        raise fail
    (out_dir / "summary.json").write_text('{"completed": true, "new": true}')
    return RunResult({}, {}, out_dir)


def _old_run(folder):
    folder.mkdir()
    (folder / "summary.json").write_text('{"completed": true, "old": true}')
    (folder / "base_pitch.png").write_text("old plot")
    return folder


def _leftovers(folder):
    return [p.name for p in folder.parent.iterdir() if p.name.startswith(".")]


def test_a_finished_run_replaces_the_old_folder_whole(tmp_path):
    out = _old_run(tmp_path / "run")
    result = _fake_run(out)
    assert result.out_dir == out
    assert sorted(p.name for p in out.iterdir()) == ["log.npz", "summary.json"]
    assert '"new"' in (out / "summary.json").read_text()
    assert _leftovers(out) == []


@pytest.mark.parametrize("fail", [RuntimeError("solver blew up"), KeyboardInterrupt()])
def test_a_failed_or_interrupted_run_leaves_the_old_folder_as_it_was(tmp_path, fail):
    out = _old_run(tmp_path / "run")
    with pytest.raises(type(fail)):
        _fake_run(out, fail=fail)
    assert sorted(p.name for p in out.iterdir()) == ["base_pitch.png", "summary.json"]
    assert '"old"' in (out / "summary.json").read_text()
    assert _leftovers(out) == []  # the staging folder is gone


def test_a_failed_first_run_leaves_no_folder(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(RuntimeError):
        _fake_run(out, fail=RuntimeError("x"))
    assert list(tmp_path.iterdir()) == []


def test_run_scenario_failing_after_start_writes_nothing(tmp_path, monkeypatch):
    out = _old_run(tmp_path / "run")

    def broken(scenario):
        raise RuntimeError("diagram failed")

    import mcc_drake.diagrams.simulation as simulation

    monkeypatch.setattr(simulation, "MakeMujocoSimDiagram", broken)
    with pytest.raises(RuntimeError, match="diagram failed"):
        run_scenario(load_scenario("knee-contact", ["duration=1"]), out)
    assert '"old"' in (out / "summary.json").read_text() and _leftovers(out) == []


def test_staging_lives_beside_the_output_and_is_hidden(tmp_path):
    staged = StagedOutput(tmp_path / "a" / "run")
    assert staged.tmp.parent == tmp_path / "a" and staged.tmp.name.startswith(".run.partial-")
    assert not (tmp_path / "a" / "run").exists()  # nothing that looks like a run yet
    staged.discard()
    assert list((tmp_path / "a").iterdir()) == []


def test_output_folder_checks(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="is a file"):
        check_out_dir(tmp_path / "file")
    (tmp_path / "sub" / "deeper").mkdir(parents=True)
    with pytest.raises(ConfigError, match="deeper"):
        check_out_dir(tmp_path / "sub")
    assert check_out_dir(tmp_path / "new" / "run") == tmp_path / "new" / "run"
    assert not (tmp_path / "new").exists()


def test_progress_off_a_terminal_is_plain_lines_with_an_exact_total():
    stream = io.StringIO()
    bar = Progress(2201, 11.0, stream=stream)
    for k in range(0, 2201, 20):
        bar.tick(k + 1, k * 0.005, 0.5)
    bar.tick(2201, 11.0, 0.5)
    bar.close()
    text = stream.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert 9 <= len(lines) <= 11, lines
    assert lines[-1].startswith("  t = 11.00 s of 11.00 s (100 %)"), lines
    assert bar.done == bar.total == 2201


def _summary(**extra):
    base = {"scenario": "knee-contact", "backend": "mujoco", "fell": False, "completed": True,
            "fall_time_s": None, "fall_reason": None, "simulated_s": 11.0, "wall_s": 22.0,
            "real_time_factor": 0.5, "pushes": [],
            "margins": {"left_knee": {"min_cop_margin_m": -0.01866653002670917,
                                      "mean_normal_force_N": 171.234, "contact_s": 5.8,
                                      "min_cop_margin_t_s": 6.21,
                                      "min_cop_margin_phase": "final balancing"},
                        "feet_zmp_min_margin_m": -0.0421},
            "feet_zmp_min_margin_at": {"t_s": 4.7, "phase": "left_knee swing"}}
    return base | extra


def test_summary_is_a_table_with_units_and_millimetres():
    text = summary_text(_summary())
    assert "0.01866653" not in text and "-18.7 mm" in text and "-42.1 mm" in text
    assert "171.2 N" in text and "6.21 s" in text and "final balancing" in text
    assert "left_knee swing" in text and "5.80 s" in text
    assert "left_knee: the measured CoP left the contact region" in text
    assert "expected while another limb" in text  # a negative feet-only ZMP explained
    header = next(line for line in text.splitlines() if "min margin" in line)
    row = next(line for line in text.splitlines() if "left_knee CoP" in line)
    assert header.index("min margin") + len("min margin") == row.index("mm") + 2


def test_a_fallen_summary_says_when_why_and_where():
    text = summary_text(_summary(
        fell=True, completed=False, fall_time_s=4.6, fall_reason="base tilt 31.0 deg > 30.0 deg",
        simulated_s=4.6, fall_phase="left_knee swing", fall_base_position_m=[0.1, -0.2, 0.61],
        fall_contacts=["R_ANKLE_P_S", "WAIST_R_S"],
        margins={"left_knee": {"min_cop_margin_m": None, "mean_normal_force_N": None,
                               "contact_s": 0.0}, "feet_zmp_min_margin_m": None},
        feet_zmp_min_margin_at=None))
    assert "FELL at t = 4.60 s" in text and "why: base tilt 31.0 deg" in text
    assert "during: left_knee swing" in text and "base at x +0.100 y -0.200 z 0.610 m" in text
    assert "WAIST_R_S" in text and "margins until the fall" in text
    assert "None" not in text and "never in contact" in text


def test_a_push_after_the_end_of_a_shortened_run_is_flagged():
    text = summary_text(_summary(simulated_s=3.0, pushes=[
        {"force_N": [50.0, 0.0, 0.0], "start_s": 8.0, "end_s": 9.0, "body": "PELVIS_S"}]))
    assert "push 1: (50, 0, 0) N on PELVIS_S, 8.00-9.00 s (after the end" in text


def test_knee_motion_phases():
    s = load_scenario("knee-contact")
    phases = motion_phases(load_motion(s.motion_path()).spec, duration=s.duration,
                           controller_start=s.controller_start,
                           balance_phase_start=s.balance_phase_start, push_times=[(8.0, 9.0)])
    kinds = {(p["kind"], p["label"]) for p in phases}
    assert ("swing", "left_knee swing") in kinds
    assert ("touch-down", "left_knee touch-down") in kinds
    assert ("balancing", "final balancing") in kinds and ("push", "push") in kinds
    assert phase_at(phases, 0.5).startswith("settling")
    assert phase_at(phases, 4.0) == "left_foot lift-off, left_knee swing"  # both move
    assert phase_at(phases, 5.2).startswith("left_knee touch-down (+0.20 s)")
    assert phase_at(phases, 9.5) == "final balancing"
    assert phase_at(phases, 6.59) == "after the left_knee touch-down (+1.59 s)"
    assert focus_of(s)[2] == pytest.approx(0.35)
