"""Sweeps (studies/sweep.py) and their reports (studies/report.py): grid syntax and
validation, stable run ids, atomic records, resuming, crashed and killed runs recorded as
errors, report regeneration, and one real 2-run sweep on a 1-worker process cluster equal to
the same runs done serially."""

from __future__ import annotations

import json
import os
import sys
import threading
from pathlib import Path

import cloudpickle
import numpy as np
import pytest

from mcc_drake.analysis.jsonio import json_default
from mcc_drake.cli import main
from mcc_drake.errors import ConfigError
from mcc_drake.studies import report, reproduce, sweep, sweep_spec
from mcc_drake.studies.sweep import execute
from mcc_drake.studies.sweep_spec import PUSH_X, Axis, SweepSpec, Variant, parse_grid

# Runners defined here travel to worker processes by value.
cloudpickle.register_pickle_by_value(sys.modules[__name__])

CALLS: list[tuple[str, tuple[str, ...]]] = []
_LOCK = threading.Lock()


def _push(overrides) -> float:
    for o in overrides:
        if o.startswith("pushes="):
            return json.loads(o.split("=", 1)[1])[0]["force"][0]
    return 0.0


def fake_runner(scenario: str, overrides: list[str]) -> dict:
    """Falls for |push| > 100 N (> 60 N without tactile feedback); no simulation."""
    with _LOCK:
        CALLS.append((scenario, tuple(overrides)))
    without = ("controller.tactile_feedback=false" in overrides
               or "controller.use_tactile=false" in overrides)
    limit = 60.0 if without else 100.0
    fell = abs(_push(overrides)) > limit
    return {"scenario": scenario, "fell": fell, "fall_time_s": 8.5 if fell else None,
            "fall_reason": "base tilt" if fell else None, "completed": not fell,
            "simulated_s": 8.5 if fell else 11.0, "wall_s": 0.0}


def crashing_runner(scenario: str, overrides: list[str]) -> dict:
    if _push(overrides) == 40.0:
        raise RuntimeError("solver blew up at 40 N")
    return fake_runner(scenario, overrides)


def dying_runner(scenario: str, overrides: list[str]) -> dict:
    os._exit(3)  # the worker process dies without a word


@pytest.fixture(scope="module")
def thread_client():
    import gc

    from distributed import Client, LocalCluster

    # The in-process cluster runs Python on its own threads, where the garbage collector may
    # finalize Drake/MuJoCo objects left by earlier tests in this process; finalized off the
    # main thread they can abort the interpreter. Collect them here, on the main thread.
    gc.collect()
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        yield client


def _spec(grid="push_x=-120:120:40", variants=None) -> SweepSpec:
    return SweepSpec("knee-contact", [parse_grid(grid)],
                     variants or [Variant("with", ("controller.tactile_feedback=true",)),
                                  Variant("without", ("controller.tactile_feedback=false",))])


# --------------------------------------------------------------------------- grid


def test_grid_expansion():
    assert parse_grid("push_x=-20:20:10").values == (-20, -10, 0, 10, 20)
    assert parse_grid("scene_params.wall_height_error=-0.02:0.04:0.02").values == (
        -0.02, 0.0, 0.02, 0.04)
    assert parse_grid("a=0:0.3:0.1").values == (0.0, 0.1, 0.2, 0.3)
    assert parse_grid("push_x=-50,0,70").values == (-50, 0, 70)
    spec = SweepSpec("knee-contact", [parse_grid("push_x=0:10:10"),
                                      parse_grid("scene_params.block_height_error=0,0.01")],
                     sweep_spec.parse_compare("controller.tactile_feedback=true,false"), seeds=2)
    runs = spec.runs()
    assert len(runs) == 2 * 2 * 2 * 2
    assert runs[0].overrides == ("controller.tactile_feedback=true",
                                 'pushes=[{"force": [0.0, 0.0, 0.0]}]',
                                 "scene_params.block_height_error=0")
    assert runs[1].overrides[-1] == "sim.seed=1"
    spec.validate()  # every combination loads


@pytest.mark.parametrize("grid, message", [
    ("push_x=1:0:1", "below start"),
    ("push_x=0:1:0", "step must be > 0"),
    ("push_x=a:1:1", "not a number"),
    ("push_x=0:1", "start:stop:step"),
    ("push_x", "expected key="),
    ("push_x=1,1", "repeated"),
])
def test_malformed_grid_is_a_config_error(grid, message):
    with pytest.raises(ConfigError, match=message):
        parse_grid(grid)


def test_unknown_key_or_bad_value_fails_before_anything_runs(tmp_path, capsys):
    CALLS.clear()
    for grid, key in [("controller.nope=0:1:1", "nope"),
                      ("scene_params.nope=0:1:1", "nope"),
                      ("duration=-1:0:1", "duration")]:
        with pytest.raises(ConfigError, match=key):
            execute(SweepSpec("knee-contact", [parse_grid(grid)]), tmp_path / "x",
                    runner=fake_runner)
    assert CALLS == [] and not (tmp_path / "x").exists()
    assert main(["sweep", "knee-contact", "--grid", "push_x=1:0:1", "--out",
                 str(tmp_path / "y")]) == 2
    assert "below start" in capsys.readouterr().err
    assert main(["sweep", "knee-contact", "--grid", "bogus=0:1:1", "--out",
                 str(tmp_path / "y")]) == 2
    assert "bogus" in capsys.readouterr().err
    assert not (tmp_path / "y").exists()


def test_run_ids_are_stable_and_distinct():
    ov = ("controller.tactile_feedback=false", 'pushes=[{"force": [50.0, 0.0, 0.0]}]')
    assert sweep_spec.run_id("knee-contact", ov) == sweep_spec.run_id("knee-contact", list(ov))
    rid = sweep_spec.run_id("knee-contact", ov)
    assert len(rid) == 16 and int(rid, 16) >= 0
    assert sweep_spec.run_id("knee-contact", ov[::-1]) != rid
    assert sweep_spec.run_id("sitting", ov) != rid
    # the same value written two ways is the same run
    assert Axis(PUSH_X, (50,)).overrides(50) == Axis(PUSH_X, (50.0,)).overrides(50.0)
    ids = {r.run_id for r in _spec().runs()}
    assert len(ids) == 14


def test_run_id_is_the_same_in_another_interpreter():
    import subprocess

    code = ("from mcc_drake.studies.sweep_spec import run_id; "
            "print(run_id('knee-contact', ['a=1', 'b=2']))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONHASHSEED": "123"})
    assert out.stdout.strip() == sweep_spec.run_id("knee-contact", ["a=1", "b=2"])


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    path = tmp_path / "runs" / "r.json"
    sweep.write_json_atomic(path, {"a": 1})
    assert json.loads(path.read_text()) == {"a": 1}
    with pytest.raises(TypeError):
        sweep.write_json_atomic(path, {"a": object()})
    assert json.loads(path.read_text()) == {"a": 1}
    assert [p.name for p in path.parent.iterdir()] == ["r.json"]  # no temporary left


# --------------------------------------------------------------------------- running


def test_resume_runs_only_the_missing(tmp_path, thread_client):
    CALLS.clear()
    spec = _spec()
    out = execute(spec, tmp_path, client=thread_client, runner=fake_runner, progress=False)
    assert out.ran == 14 and out.skipped == 0 and len(CALLS) == 14
    files = sorted((tmp_path / "runs").glob("*.json"))
    assert len(files) == 14
    removed = {files[0].stem, files[5].stem}
    for f in (files[0], files[5]):
        f.unlink()
    (tmp_path / "runs" / files[7].name).write_text("{truncated")  # a torn file runs again
    removed.add(files[7].stem)
    CALLS.clear()
    out = execute(spec, tmp_path, client=thread_client, runner=fake_runner, progress=False)
    assert out.ran == 3 and out.skipped == 11
    assert {sweep_spec.run_id(s, o) for s, o in CALLS} == removed
    CALLS.clear()
    out = execute(spec, tmp_path, client=thread_client, runner=fake_runner, progress=False)
    assert out.ran == 0 and CALLS == []


def test_a_crashing_run_is_recorded_as_an_error(tmp_path, thread_client):
    spec = _spec("push_x=0,40,80", [Variant("with")])
    out = execute(spec, tmp_path, client=thread_client, runner=crashing_runner,
                  progress=False)
    by_push = {rec["params"][PUSH_X]: rec for rec in out.records.values()}
    assert by_push[40]["status"] == "error"
    assert "solver blew up at 40 N" in by_push[40]["error"]
    assert "RuntimeError" in by_push[40]["traceback"]
    assert by_push[0]["status"] == "ok" and by_push[80]["status"] == "ok"
    saved = json.loads((tmp_path / "runs" / f"{by_push[40]['run_id']}.json").read_text())
    assert saved["status"] == "error"
    # not re-run by default; re-run with retry_errors
    assert execute(spec, tmp_path, client=thread_client, runner=fake_runner,
                   progress=False).ran == 0
    out = execute(spec, tmp_path, client=thread_client, runner=fake_runner, progress=False,
                  retry_errors=True)
    assert out.ran == 1
    rep = report.write_report(tmp_path)
    assert rep["counts"]["ok"] == 3


def test_report_regenerates_csv_plots_and_intervals(tmp_path, thread_client):
    execute(_spec(), tmp_path, client=thread_client, runner=fake_runner, progress=False)
    for name in ("results.csv", "success.png", "summary.md"):
        (tmp_path / name).unlink(missing_ok=True)
    assert main(["report", str(tmp_path)]) == 0
    rows = (tmp_path / "results.csv").read_text().splitlines()
    assert len(rows) == 15 and rows[0].startswith("run_id,variant,push_x,seed,status")
    assert (tmp_path / "success.png").stat().st_size > 1000
    ivs = report.write_report(tmp_path)["intervals"]
    assert (ivs["with"].lo, ivs["with"].hi) == (-80, 80)
    assert (ivs["with"].fails_below, ivs["with"].fails_above) == (-120, 120)
    assert (ivs["without"].lo, ivs["without"].hi) == (-40, 40)
    assert "-80..80" in (tmp_path / "summary.md").read_text()
    # a missing run file is reported as missing, not as a failure
    next((tmp_path / "runs").glob("*.json")).unlink()
    assert report.write_report(tmp_path)["counts"]["missing"] == 1


def test_report_of_2d_and_no_grid(tmp_path, thread_client):
    spec2 = SweepSpec("knee-contact", [parse_grid("push_x=-100:100:100"),
                                       parse_grid("scene_params.block_height_error=0,0.01")])
    execute(spec2, tmp_path / "2d", client=thread_client, runner=fake_runner, progress=False)
    assert report.write_report(tmp_path / "2d")["counts"]["ok"] == 6
    spec0 = SweepSpec("knee-contact", [], [Variant("a"), Variant("b", ("duration=5.0",))])
    execute(spec0, tmp_path / "0d", client=thread_client, runner=fake_runner, progress=False)
    assert report.write_report(tmp_path / "0d")["counts"]["ok"] == 2
    assert "balanced" in (tmp_path / "0d" / "summary.md").read_text()
    assert (tmp_path / "2d" / "success.png").exists()
    assert (tmp_path / "0d" / "success.png").exists()


def test_robust_interval():
    iv = report.robust_interval([-2, -1, 0, 1, 2], [0, 1, 1, 1, 0])
    assert (iv.lo, iv.hi, iv.fails_below, iv.fails_above) == (-1, 1, -2, 2)
    iv = report.robust_interval([0, 1, 2], [1, 1, 1])
    assert (iv.lo, iv.hi, iv.fails_below, iv.fails_above) == (0, 2, None, None)
    assert report.robust_interval([-1, 0, 1], [1, 0, 1]).lo is None
    # an isolated success beyond a failure is outside the interval
    iv = report.robust_interval([0, 1, 2, 3], [1, 1, 0, 1])
    assert (iv.hi, iv.fails_above) == (1, 2)


def flaky_runner(scenario: str, overrides: list[str]) -> dict:
    """fake_runner, plus: seed 1 falls at +40 N (a value with 2/3 successes) and every seed
    succeeds again at +160 N (beyond two failed values: never run by the outward walk)."""
    summary = fake_runner(scenario, overrides)
    push = _push(overrides)
    if push == 40.0 and "sim.seed=1" in overrides:
        summary.update(fell=True, completed=False, fall_time_s=8.6)
    if push == 160.0:
        summary.update(fell=False, completed=True, fall_time_s=None)
    return summary


def test_adaptive_grid_walks_outward_and_stops_after_two_failed_values(tmp_path,
                                                                       thread_client):
    spec = SweepSpec("knee-contact", [parse_grid("push_x=-160:160:20")],
                     [Variant("with", ("controller.use_tactile=true",)),
                      Variant("without", ("controller.use_tactile=false",))],
                     seeds=3, stop_after_failures=2)
    CALLS.clear()
    out = execute(spec, tmp_path, client=thread_client, runner=flaky_runner, progress=False)
    ran = {(("controller.use_tactile=false" in ov), _push(ov)) for _, ov in CALLS}
    # with (limit 100 N): every value up to +-100 N (+40 N at 2/3 does not count as failed),
    # then +-120 and +-140 fail 0/3 and the walk stops: +160 N, which would succeed, and
    # -160 N are not run.
    assert {p for w, p in ran if not w} == set(range(-140, 141, 20))
    # without (limit 60 N): up to +-60, then +-80 and +-100 fail; nothing beyond them runs.
    assert {p for w, p in ran if w} == set(range(-100, 101, 20))
    assert out.ran == len(CALLS) == 3 * (15 + 11)
    rep = report.write_report(tmp_path)
    assert rep["counts"]["pruned"] == 3 * (2 + 6)
    assert rep["counts"]["missing"] == 0
    ivs = rep["intervals"]
    # every seed must succeed inside the robust interval: +40 N (2/3) ends it
    assert (ivs["with"].lo, ivs["with"].hi, ivs["with"].fails_above) == (-100, 20, 40)
    assert (ivs["without"].lo, ivs["without"].fails_below) == (-60, -80)
    # success rate per value at the grid's resolution, seeds included: 2/3 at +40 N
    rates = report.success_rates(spec, rep["rows"])
    assert rates["with"][(40,)] == pytest.approx(2 / 3)
    assert np.isnan(rates["with"][(160,)])  # pruned: not a measured failure
    # resuming runs nothing; the manifest keeps the rule
    CALLS.clear()
    assert execute(spec, tmp_path, client=thread_client, runner=flaky_runner,
                   progress=False).ran == 0 and not CALLS
    assert report.load_sweep(tmp_path)[0].stop_after_failures == 2


def test_adaptive_grid_is_one_dimensional():
    spec = SweepSpec("knee-contact", [parse_grid("push_x=0:10:10"),
                                      parse_grid("scene_params.block_height_error=0,0.01")],
                     stop_after_failures=2)
    with pytest.raises(ConfigError, match="1-D grids only"):
        spec.validate()


def test_reproduce_writes_the_results_document(tmp_path, thread_client):
    doc = reproduce.reproduce(tmp_path / "runs", quick=True, doc_path=tmp_path / "docs" /
                           "results.md", client=thread_client, runner=fake_runner,
                           progress=False, command="mcc-drake reproduce --quick")
    text = doc.read_text()
    assert "-100..70 N" in text and "-90..40 N" in text  # the paper's
    assert "-100..100 N" in text and "-60..60 N" in text  # the fake runner's
    assert "mcc-drake reproduce --quick" in text
    # each run that fell is listed with its variant, grid value, time and reason
    assert "| without tactile feedback | -80 | 8.5 | base tilt |" in text
    assert "| with tactile feedback | 0 |" not in text
    for name in ("knee-push", "sitting", "elbow-wall-height"):
        assert (tmp_path / "docs" / "results" / f"{name}.png").exists()
        assert f"results/{name}.png" in text


SEEN_DOC: list[str] = []


def doc_reading_runner(scenario: str, overrides: list[str]) -> dict:
    """fake_runner that keeps the results document as it is at the first elbow-wall run."""
    if scenario == "elbow-wall" and not SEEN_DOC:
        SEEN_DOC.append((Path(os.environ["MCC_TEST_DOC"])).read_text())
    return fake_runner(scenario, overrides)


def test_full_reproduce_is_adaptive_and_writes_the_document_as_it_goes(tmp_path, thread_client,
                                                                      monkeypatch):
    doc_path = tmp_path / "docs" / "results.md"
    monkeypatch.setenv("MCC_TEST_DOC", str(doc_path))
    full = reproduce.reproduce_sweeps

    def smaller(quick):  # the full grids' rule and seeds; fewer elbow-wall values (CI time)
        sweeps = full(quick)
        what, spec = sweeps["elbow-wall-height"]
        spec.axes = [Axis(spec.axes[0].key, (-0.02, -0.01, 0.0, 0.01, 0.02))]
        return sweeps

    monkeypatch.setattr(reproduce, "reproduce_sweeps", smaller)
    monkeypatch.setattr(SweepSpec, "validate", lambda self: None)  # tested above
    SEEN_DOC.clear()
    CALLS.clear()
    reproduce.reproduce(tmp_path / "runs", quick=False, doc_path=doc_path, client=thread_client,
                     runner=doc_reading_runner, progress=False)
    # knee: with (limit 100 N) -120..120 N, without (60 N) -80..80 N, 3 seeds each
    knee = [ov for sc, ov in CALLS if sc == "knee-contact"]
    assert len(knee) == 3 * (25 + 17)
    text = doc_path.read_text()
    assert "walked outward from 0" in text and "pruned" in text
    assert "| (B) knee on a block, push [N] | with tactile feedback | -100..100 N" in text
    assert "Partial document" not in text
    # while the elbow-wall sweep ran, the document already held the two finished experiments
    (partial,) = SEEN_DOC
    assert "Partial document" in partial and "-100..100 N" in partial
    assert "| (A) elbow on a wall, height error [m] | with tactile feedback | not run yet |" \
        in partial


def regressing_runner(scenario: str, overrides: list[str]) -> dict:
    """With tactile data it falls at +40 N (where without it holds), the knee touching late."""
    summary = fake_runner(scenario, overrides)
    with_tactile = "controller.use_tactile=true" in overrides
    if with_tactile and _push(overrides) == 40.0:
        summary.update(fell=True, completed=False, fall_time_s=8.7, fall_reason="base tilt 31 deg")
    summary["touch_downs"] = [
        {"limb": "left_knee", "command": 0, "planned_s": 6.0,
         "detected_s": 6.25 if with_tactile else 6.0, "kind": "late" if with_tactile else
         "on time"}]
    summary["margins"] = {"left_knee": {"min_cop_margin_m": 0.004 if with_tactile else 0.02,
                                        "mean_normal_force_N": 150.0}}
    return summary


def test_reproduce_explains_where_tactile_data_does_worse(tmp_path, thread_client):
    """The full grids are 10 N / 0.01 m with 3 seeds; the tiny quick grid here holds one
    regression (+40 N) whose cause comes from the run records."""
    full = reproduce.reproduce_sweeps(quick=False)
    push = full["knee-push"][1]
    assert push.seeds == 3 and full["elbow-wall-height"][1].seeds == 3
    assert list(push.axes[0].values)[:3] == [-150, -140, -130]
    heights = full["elbow-wall-height"][1].axes[0].values
    assert heights[1] - heights[0] == pytest.approx(0.01)
    without = dict((v.name, v) for v in push.variants)["without tactile feedback"]
    assert "controller.use_tactile=false" in without.overrides
    doc = reproduce.reproduce(tmp_path / "runs", quick=True, doc_path=tmp_path / "results.md",
                           client=thread_client, runner=regressing_runner, progress=False)
    text = doc.read_text()
    assert "Where tactile data does worse (1 value(s) of `push_x`)" in text
    row = next(line for line in text.splitlines() if line.startswith("| 40 | 0 |"))
    assert "0.00 / 1.00" in row and "base tilt 31 deg" in row
    assert "left_knee#0 late +0.25 s" in row
    assert "CoP margin 0.004 m" in row and "CoP margin 0.02 m" in row


@pytest.mark.filterwarnings("ignore:Port .* is already in use")
def test_a_killed_worker_is_recorded_as_an_error(tmp_path):
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                         dashboard_address=None) as cluster, Client(cluster) as client:
        out = execute(SweepSpec("knee-contact", []), tmp_path, client=client,
                      runner=dying_runner, progress=False)
    (rec,) = out.records.values()
    assert rec["status"] == "error" and "KilledWorker" in rec["error"]


def test_real_sweep_on_a_process_cluster_equals_serial_runs(tmp_path):
    """Two 0.5 s knee-contact runs on a 1-worker LocalCluster of processes."""
    spec = SweepSpec("knee-contact", [parse_grid("push_x=0,60")],
                     base_overrides=("duration=0.5",))
    out = execute(spec, tmp_path, workers=1, progress=False)
    assert out.ran == 2
    for r in spec.runs():
        rec = json.loads((tmp_path / "runs" / f"{r.run_id}.json").read_text())
        assert rec["status"] == "ok", rec.get("error")
        serial = sweep.simulate(r.scenario, list(r.overrides))
        for key in sweep_spec.TIMING_FIELDS:
            rec["summary"].pop(key), serial.pop(key)
        assert rec["summary"] == json.loads(json.dumps(serial, default=json_default))


def interrupting_runner(scenario: str, overrides: list[str]) -> dict:
    """The third call presses Ctrl-C after 0.5 s: SIGINT to the main thread, as a terminal's
    Ctrl-C reaches the process (signal.raise_signal from this worker thread would deliver it
    to the worker itself, and the main thread, blocked waiting for results, would see it only
    at the next completion: on a loaded machine after the last one)."""
    import signal
    import threading
    import time

    with _LOCK:
        CALLS.append((scenario, tuple(overrides)))
        n = len(CALLS)
    if n >= 3:
        time.sleep(0.5)  # the first two results reach the client
        if n == 3:
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
        time.sleep(1.5)
    return fake_runner(scenario, overrides)


def test_ctrl_c_keeps_the_finished_runs_and_the_rerun_does_the_rest(tmp_path, thread_client):
    import signal

    # Python's own Ctrl-C handler (KeyboardInterrupt), whatever an earlier in-process command
    # of the suite installed.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _ctrl_c_and_rerun(tmp_path, thread_client)
    finally:
        signal.signal(signal.SIGINT, previous)


def _ctrl_c_and_rerun(tmp_path, thread_client):
    spec = SweepSpec("knee-contact", [parse_grid("push_x=0:50:10")])
    CALLS.clear()
    out = execute(spec, tmp_path, client=thread_client, runner=interrupting_runner,
                  progress=False)
    assert out.interrupted and 0 < out.ran < 6
    assert len(list((tmp_path / "runs").glob("*.json"))) == out.ran
    again = execute(spec, tmp_path, client=thread_client, runner=fake_runner, progress=False)
    assert again.skipped == out.ran and again.ran == 6 - out.ran
    assert len(list((tmp_path / "runs").glob("*.json"))) == 6


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sweep_on_a_separately_started_scheduler(tmp_path, capsys):
    """`mcc-drake sweep --scheduler tcp://...` against a scheduler and a worker started as
    their own processes (as on a cluster), two real 0.3 s runs."""
    import subprocess
    import time

    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    python_m = [sys.executable, "-m"]
    procs = [subprocess.Popen([*python_m, "distributed.cli.dask_scheduler", "--host",
                               "127.0.0.1", "--port", str(port), "--dashboard-address", ":0"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen(
            [*python_m, "distributed.cli.dask_worker", address, "--nworkers", "1",
             "--nthreads", "1", "--no-dashboard"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 60.0
        while True:  # the worker has registered with the scheduler
            try:
                with Client(address, timeout="2s") as client:
                    if client.scheduler_info()["workers"]:
                        break
            except OSError:
                pass
            assert time.monotonic() < deadline, "dask scheduler/worker did not come up"
            time.sleep(0.5)
        out = tmp_path / "sweep"
        code = main(["sweep", "knee-contact", "--grid", "push_x=0,30", "--set", "duration=0.3",
                     "--scheduler", address, "--out", str(out), "--quiet"])
        assert code == 0
        records = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
        assert len(records) == 2 and all(r["status"] == "ok" for r in records)
        assert all(r["summary"]["simulated_s"] >= 0.3 - 1e-9 for r in records)
        assert "ran 2" in capsys.readouterr().out
        # --workers applies to a local cluster only
        with pytest.raises(ConfigError, match="--workers"):
            with sweep.dask_client(address, 2):
                pass
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
