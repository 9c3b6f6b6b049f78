"""Bad input as a new user types it (issue 18's table): every row gets a one-line refusal that
names the key and where its value came from, exit code 2, and nothing written; or the
documented behaviour (a report with missing runs exits 1 and concludes nothing)."""

import json

import pytest

from mcc_drake.analysis.jsonio import write_json_atomic
from mcc_drake.cli import build_parser, main
from mcc_drake.cli_args import join_negative_values
from mcc_drake.errors import ConfigError
from mcc_drake.scenario import load_scenario
from mcc_drake.studies.sweep_spec import SWEEP_FILE, Axis, SweepSpec, Variant


def _refused(argv, capsys, *needles, out=None) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mcc-drake: error: "), err
    for needle in needles:
        assert needle in lines[0], lines[0]
    if out is not None:
        assert not out.exists() and not list(out.parent.glob(f".{out.name}*")), "wrote output"
    return lines[0]


@pytest.mark.parametrize("value, needles", [
    ("duration=.inf", ["--set duration=inf", "not a finite number"]),
    ("controller.region.start_time=.nan", ["--set controller.region.start_time=nan"]),
    ("sim.gyro_noise=.inf", ["--set sim.gyro_noise=inf", "not a finite number"]),
    ("sim.gyro_noise=5", ["--set sim.gyro_noise=5.0", "allowed [0, 1] rad/s"]),
    ("sim.dead_cells=['left_knee:99999']", ["sim.dead_cells[0]='left_knee:99999'",
                                           "has cells 0..35"]),
    ("sim.dead_cells=['left_kne:3']", ["unknown sheet 'left_kne'"]),
    ("sim.dead_cells=['left_knee']", ["expected 'sheet:index'"]),
    ("controller.mpc.weight_c=[100,.nan,100]", ["controller.mpc.weight_c[1]=nan"]),
    ("controller.stabilizer.position_gain=[1,2,.inf]", ["position_gain[2]=inf"]),
    ("scene.block_height=.nan", ["scene_params.block_height=nan"]),
    ("duration=abc", ["--set duration='abc': not a number"]),
    ("pushes=[{force: [1e12, 0, 0]}]", ["pushes[0].force", "at most 2000 N"]),
    ("pushes=[{force: [10, 0, 0], start: 1e9}]", ["pushes[0].start", "before the end"]),
    ("pushes=[{force: [10, 0, 0], body: NOSE}]", ["pushes[0].body='NOSE'"]),
])
def test_bad_set_values_are_refused_before_anything_is_written(value, needles, tmp_path,
                                                               capsys):
    out = tmp_path / "run"
    _refused(["run", "knee-contact", "--set", value, "--out", str(out)], capsys, *needles,
             out=out)


def test_bad_values_in_a_file_name_the_file(tmp_path):
    cases = {
        "sim:\n  gyro_bias: [.nan, 0, 0]\n": "sim.gyro_bias[0]=nan",
        "sim:\n  tactile_noise: .inf\n": "sim.tactile_noise=inf",
        "balance_phase_start: .nan\n": "balance_phase_start=nan",
        "controller_start: -3\n": "controller_start=-3",
        "pushes: [{force: [1.0e12, 0, 0]}]\n": "pushes[0].force",
        "pushes: [{force: [10, 0, 0], start: 1.0e9}]\n": "pushes[0].start=1000000000.0",
        "duration: abc\n": "duration='abc': not a number",
    }
    for text, needle in cases.items():
        path = tmp_path / "s.yaml"
        path.write_text("motion: knee_contact.yaml\nscene: knee-contact\n" + text)
        with pytest.raises(ConfigError) as info:
            load_scenario(str(path))
        message = str(info.value)
        assert message.startswith(f"{path}: ") and needle in message, message
        assert "\n" not in message


def test_a_set_error_blames_the_set_argument_not_the_file():
    with pytest.raises(ConfigError) as info:
        load_scenario("knee-contact", ["duration=abc"])
    assert str(info.value).startswith("--set duration='abc'"), info.value
    assert "knee-contact.yaml" not in str(info.value)
    with pytest.raises(ConfigError, match=r"^--push pushes\[0\]\.force"):
        load_scenario("knee-contact", ['pushes=[{"force": [5000, 0, 0]}]'],
                      labels={"pushes": "--push"})


def test_an_empty_or_motionless_scenario_file_is_refused(tmp_path, capsys):
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    _refused(["run", str(empty)], capsys, str(empty), "empty")
    still = tmp_path / "still.yaml"
    still.write_text("scene: flat\nduration: 3.0\n")
    _refused(["run", str(still)], capsys, "no motion")


def test_an_empty_out_is_refused(capsys):
    _refused(["run", "knee-contact", "--out", ""], capsys, "--out ''")


def test_a_folder_with_foreign_files_is_never_replaced(tmp_path, capsys):
    out = tmp_path / "docs"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    _refused(["run", "knee-contact", "--set", "duration=1", "--out", str(out)], capsys,
             "notes.txt", "not replacing it")
    assert (out / "notes.txt").read_text() == "mine"


def test_the_readme_push_with_a_negative_force_parses(capsys):
    argv = ["run", "knee-contact", "--push", "-40,0,0@8.5:0.5", "--dry-run"]
    assert join_negative_values(argv)[2] == "--push=-40,0,0@8.5:0.5"
    assert main(argv) == 0
    assert "valid" in capsys.readouterr().out
    assert main(["run", "knee-contact", "--push", "-5000,0,0", "--dry-run"]) == 2
    assert "--push pushes[0].force" in capsys.readouterr().err


def test_no_region_update_is_accepted(capsys):
    assert main(["run", "knee-contact", "--no-region-update", "--dry-run"]) == 0, \
        capsys.readouterr().err


def test_the_help_example_key_exists(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = capsys.readouterr().out
    assert "controller.mpc.planner=preview" in text and "controller.planner" not in text
    assert main(["run", "knee-contact", "--set", "controller.mpc.planner=preview",
                 "--dry-run"]) == 0


@pytest.mark.parametrize("port", ["70000", "0", "-1", "http"])
def test_emulator_port_out_of_range_is_an_argparse_error(port, capsys):
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(["robot-emulator", "--port", port])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--port" in err and ("outside 1..65535" in err or "not an integer" in err), err


@pytest.mark.parametrize("grid", ["push_x=0:.nan:1", "push_x=0:.inf:1", "push_x=.nan,1",
                                  "push_x=-.inf:0:10"])
def test_non_finite_sweep_grids_are_refused(grid, tmp_path, capsys):
    out = tmp_path / "sweep"
    _refused(["sweep", "knee-contact", "--grid", grid, "--out", str(out)], capsys,
             "--grid", "not a finite number", out=out)


def test_report_with_missing_runs_concludes_nothing(tmp_path, capsys):
    spec = SweepSpec("knee-contact", [Axis("push_x", (0, 30))], [Variant("default")])
    write_json_atomic(tmp_path / SWEEP_FILE,
                      {**spec.to_dict(), "run_ids": [r.run_id for r in spec.runs()]})
    assert main(["report", str(tmp_path)]) == 1
    captured = capsys.readouterr()
    assert "2 of 2 runs missing" in captured.err and "no robust interval" in captured.err
    assert "robust" not in captured.out and "fails at the nominal" not in captured.out
    summary = (tmp_path / "summary.md").read_text()
    assert "incomplete: 2 of 2 runs missing" in summary and "fails" not in summary


def test_models_show_to_an_unwritable_html_path(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    _refused(["models", "show", "--html", str(a_file / "view.html")], capsys, "--html",
             "does not exist")
    _refused(["models", "show", "--html", str(tmp_path)], capsys, "is a folder")
    _refused(["models", "show", "--scene", "moon", "--html", str(tmp_path / "v.html")],
             capsys, "moon")


def test_list_columns_line_up(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    starts = {len(line) - len(line.split(maxsplit=1)[1]) for line in lines}
    assert len(lines) >= 4 and len(starts) == 1, lines


def test_dry_run_writes_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "knee-contact", "--dry-run", "--out", str(out)]) == 0
    assert not out.exists() and list(tmp_path.iterdir()) == []
    assert json.dumps(capsys.readouterr().out)  # printed something
