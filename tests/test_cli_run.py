"""`mcc-drake run` end to end: bad input fails with exit code 2 and a clear message before
any simulation; a finished run writes every promised file."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mcc_drake.analysis.log_format import load_log
from mcc_drake.cli import main

PROMISED = {"summary.json", "log.npz", "recording.html", "feet_zmp.png", "force_tracking.png",
            "base_pitch.png", "cop_left_knee.png"}


@pytest.mark.parametrize("argv, needle", [
    (["run", "no-such-scenario"], "unknown scenario 'no-such-scenario'"),
    (["run", "knee-contact", "--set", "controller.nope=1"], "unknown key 'nope'"),
    (["run", "knee-contact", "--set", "duration=abc"], "duration"),
    (["run", "knee-contact", "--set", "controller.mpc.planner=foo"], "planner"),
    (["run", "knee-contact", "--push", "50,0"], "3 force components"),
    (["run", "knee-contact", "--out", "/proc/no/such/dir"], "not writable"),
])
def test_bad_input_exits_2_with_a_message(argv, needle, capsys):
    assert main(argv) == 2
    assert needle in capsys.readouterr().err


def test_unwritable_output_folder_fails_before_simulating(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):  # root ignores permissions: use a file as parent
            target = tmp_path / "a_file"
            target.write_text("x")
            out = target / "run"
        else:
            out = locked / "run"
        assert main(["run", "knee-contact", "--out", str(out)]) == 2
        assert "not writable" in capsys.readouterr().err
    finally:
        locked.chmod(0o700)


def test_list_names_the_knee_scenario(capsys):
    assert main(["list"]) == 0
    assert "knee-contact" in capsys.readouterr().out


def test_finished_run_writes_every_promised_file(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "mcc_drake.cli", "run", "knee-contact", "--quiet", "--set",
         "duration=1.5", "--push", "20,0,0@0.5:0.3", "--out", str(out)],
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert PROMISED <= {p.name for p in out.iterdir()}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and not summary["fell"]
    assert set(summary["files"]) >= PROMISED
    assert summary["pushes"] == [{"force_N": [20.0, 0.0, 0.0], "start_s": 0.5, "end_s": 0.8,
                                  "body": "PELVIS_S"}]
    log = load_log(out / "log.npz")
    assert len(log["t"]) == 301 and np.isclose(log["t"][-1], 1.5)
    assert np.count_nonzero(log["push_force_W"][:, 0]) == 60
    assert "completed" in proc.stdout and str(out) in proc.stdout
    html = (out / "recording.html").read_text()
    assert len(html) > 1_000_000 and "<html" in html.lower()
    for png in PROMISED - {"summary.json", "log.npz", "recording.html"}:
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
