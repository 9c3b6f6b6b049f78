"""Every command line of the README (and docs/hardware_protocol.md) and every example in
`mcc-drake <command> --help` runs, so a documented example cannot break again.

Fast: each command as written, in the cheapest form that still runs its whole input path:
`--dry-run` (scenario, overrides, scene, output folder, addresses checked; nothing run) for
the simulations and sweeps, short `--duration` for the emulator and the relay (free ports in
place of the example ports, which another program may hold), `models show` until it serves,
`models check`, `list` and `report` for real. Slow: the README's simulations themselves with
`--set duration=1.2` (knee-contact's motion is still settling then: the run checks the
command, not the motion).
Bracketed options (`[--html FILE]`, `[--workers N | --scheduler URL]`) are run without and with
each alternative; DIR, FILE and N are replaced by a sweep folder, a file and 1.
"""

from __future__ import annotations

import json
import re
import shlex
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from mcc_drake.analysis.jsonio import write_json_atomic
from mcc_drake.cli import build_parser, main
from mcc_drake.studies.sweep_spec import RUNS_DIR, SWEEP_FILE, Axis, SweepSpec, Variant

ROOT = Path(__file__).resolve().parents[1]
DOCS = (ROOT / "README.md", ROOT / "docs" / "hardware_protocol.md")
SHORT = "1.2"  # [s] simulated in the slow runs


def _code_lines(text: str) -> list[str]:
    """`mcc-drake ...` lines of the indented code blocks, continuations joined, comments cut."""
    out, pending = [], None
    for raw in text.splitlines():
        if not raw.startswith("    "):
            pending = None
            continue
        line = raw.strip()
        if pending is not None:
            line = pending + " " + line
            pending = None
        elif not line.startswith("mcc-drake "):
            continue
        if line.endswith("\\"):
            pending = line[:-1].strip()
            continue
        out.append(line.split(" # ")[0].split("  #")[0].strip())
    return out


def _expand(line: str) -> list[str]:
    """One command per bracket alternative (and one without the brackets)."""
    m = re.search(r"\[(--[^\]]*)\]", line)
    if not m:
        return [line]
    variants = [line[:m.start()] + line[m.end():]]
    for alt in m.group(1).split("|"):
        variants.append(line[:m.start()] + alt.strip() + line[m.end():])
    return [v for line2 in variants for v in _expand(" ".join(line2.split()))]


def documented_commands() -> list[str]:
    lines = [c for doc in DOCS for c in _code_lines(doc.read_text())]
    return sorted({v for line in lines for v in _expand(line)})


def help_examples() -> list[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    out = []
    for sub_parser in sub.choices.values():
        out += [line.strip() for line in sub_parser.format_help().splitlines()
                if line.strip().startswith("mcc-drake ")]
    return out


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory) -> Path:
    """A finished two-run sweep folder (records as `sweep` writes them) for `report DIR`."""
    out = tmp_path_factory.mktemp("sweep")
    spec = SweepSpec("knee-contact", [Axis("push_x", (0, 30))], [Variant("default")])
    runs = spec.runs()
    write_json_atomic(out / SWEEP_FILE, {**spec.to_dict(), "run_ids": [r.run_id for r in runs]})
    (out / RUNS_DIR).mkdir()
    for r in runs:
        summary = {"fell": False, "fall_time_s": None, "fall_reason": None, "simulated_s": 11.0,
                   "wall_s": 20.0, "completed": True}
        write_json_atomic(out / RUNS_DIR / f"{r.run_id}.json",
                          {"status": "ok", "summary": summary})
    return out


def _argv(command: str, tmp_path: Path, sweep_dir: Path) -> list[str]:
    """The command's argv with placeholders and example ports replaced (module docstring)."""
    ports = {"15000": str(_free_port()), "15001": str(_free_port())}
    for old, new in ports.items():
        command = command.replace(f":{old}", f":{new}")
        command = command.replace(f"--port {old}", f"--port {new}")
    # The robot-at-another-address example: this machine owns neither example address, so
    # both ends run on loopback; the key file is made as the README makes it (mode 600).
    if "~/.config/mcc_drake/robot.key" in command:
        key = tmp_path / "robot.key"
        key.write_text("ab" * 32 + "\n")
        key.chmod(0o600)
        command = command.replace("~/.config/mcc_drake/robot.key", str(key))
    for example_host in ("192.168.1.20", "192.168.1.10"):
        command = command.replace(example_host, "127.0.0.1")
    command = command.replace(" FILE", f" {tmp_path / 'view.html'}")
    command = command.replace(" DIR", f" {sweep_dir}")
    command = re.sub(r"--workers N\b", "--workers 1", command)
    argv = shlex.split(command)[1:]
    sub = argv[0]
    if sub in ("run", "sweep", "compare", "compare-backends", "reproduce"):
        argv += ["--dry-run"]
        if sub == "reproduce":
            argv += ["--doc", str(tmp_path / "results.md"), "--out", str(tmp_path / "rep")]
        elif sub != "compare-backends":
            argv += ["--out", str(tmp_path / "out")]
    elif sub in ("robot-emulator", "fault-relay"):
        argv += ["--duration", "0.3"]
    return argv


def test_the_docs_have_the_commands_we_expect():
    commands = documented_commands()
    for needle in ("mcc-drake list", "mcc-drake run knee-contact --push -40,0,0@8.5:0.5",
                   "mcc-drake models show --scene knee-contact --html FILE",
                   "mcc-drake sweep knee-contact --grid push_x=-150:150:10 --compare "
                   "controller.tactile_feedback=true,false --workers N",
                   "mcc-drake fault-relay --robot udp://127.0.0.1:15000"):
        assert any(c.startswith(needle) for c in commands), (needle, commands)
    assert len(help_examples()) >= 4


@pytest.mark.parametrize("command", documented_commands() + help_examples())
def test_documented_command_runs(command, tmp_path, sweep_dir, capsys):
    argv = _argv(command, tmp_path, sweep_dir)
    if argv[:2] == ["models", "show"] and "--html" not in argv:
        _serves_until_interrupted(argv)
        return
    if argv[0] in ("robot-emulator", "fault-relay"):  # they keep sys.stdout: own process
        proc = subprocess.run([sys.executable, "-m", "mcc_drake.cli", *argv], text=True,
                              capture_output=True, timeout=120)
        assert proc.returncode == 0, f"{command}\n{argv}\n{proc.stdout}\n{proc.stderr}"
        assert '"event": "ready"' in proc.stdout, proc.stdout
        return
    code = main(argv)
    captured = capsys.readouterr()
    assert code == 0, f"{command}\n{argv}\n{captured.out}\n{captured.err}"
    if "--dry-run" in argv:
        assert "valid" in captured.out and "nothing written" in captured.out
        assert not (tmp_path / "out").exists() and not (tmp_path / "results.md").exists()
    if argv[:2] == ["models", "show"]:
        assert (tmp_path / "view.html").stat().st_size > 100_000


def _serves_until_interrupted(argv: list[str]) -> None:
    """`models show` without --html serves the model until Ctrl-C: wait for its URL."""
    proc = subprocess.Popen([sys.executable, "-m", "mcc_drake.cli", *argv], text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        lines = []
        while not any("Ctrl-C" in line for line in lines) and len(lines) < 10:
            lines.append(proc.stdout.readline())
        assert any(line.startswith("Meshcat: http://") for line in lines), lines
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@pytest.mark.slow
def test_documented_simulations_run(tmp_path):
    """`run` and `compare` as documented, shortened: `run knee-contact` (every output file),
    `--no-region-update`, `compare knee-contact` (its three variants); the other `run` lines
    differ in values the fast dry runs check."""
    commands = [c for c in documented_commands()  # --help examples: the dry runs above
                if c.split()[1] in ("run", "compare") and "--hardware" not in c
                and "@" not in c and "--meshcat" not in c and "--dry-run" not in c
                and "--sim drake" not in c  # Drake: tests/test_browser_live.py runs it
                # --push and --no-tactile-feedback only change values the dry run checks
                and "--push" not in c and "--no-tactile-feedback" not in c]
    assert len(commands) >= 3, commands
    for i, command in enumerate(commands):
        argv = shlex.split(command)[1:] + ["--set", f"duration={SHORT}", "--out",
                                           str(tmp_path / f"r{i}")]
        argv += ["--quiet"] + (["--no-html"] if i and argv[0] == "run" else [])
        assert main(argv) == 0, command
        folder = tmp_path / f"r{i}"
        if argv[0] == "run":
            summary = json.loads((folder / "summary.json").read_text())
            assert summary["completed"] and summary["simulated_s"] == pytest.approx(1.2)
        else:
            assert (folder / "compare.csv").is_file()
