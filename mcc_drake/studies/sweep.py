"""Robustness sweeps run: many independent closed-loop runs of one scenario on dask.distributed
(what a sweep is, its grids and their adaptive walk: studies/sweep_spec.py).

A sweep is a scenario, grid axes (`key=start:stop:step`, stop included, or `key=v1,v2,...`),
compared variants (each a list of scenario overrides) and a number of noise seeds. Every
combination is one run, named by a stable hash of its scenario name and override strings
(`run_id`). A run is one task on a dask cluster (a LocalCluster of one single-threaded worker
process per core by default, or an existing scheduler): the task rebuilds the diagram from the
scenario name and overrides (Drake objects do not pickle), simulates without visualization and
returns its summary.

Output folder (DIR):
- `sweep.json`: the sweep's definition (scenario, axes, variants, seeds, run ids), the command
  and the versions, written before anything runs.
- `runs/<run_id>.json`: one record per finished run, written atomically (tempfile +
  os.replace) as soon as the run finishes: `status` "ok" (completed without falling), "fell",
  or "error" (the task raised or its worker died: `error` and `traceback` say why), the
  parameters and the run's summary. A folder with a record is never run again, so a sweep
  that is interrupted and started again with the same arguments runs only what is missing
  (`retry_errors=True` also re-runs the errors).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import platform
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mcc_drake.analysis.jsonio import write_json_atomic
from mcc_drake.errors import ConfigError
from mcc_drake.studies.sweep_spec import (
    RUNS_DIR,
    SWEEP_FILE,
    RunSpec,
    SweepSpec,
    adaptive_plan,
)

# --------------------------------------------------------------------------- running


def simulate(scenario: str, overrides: list[str]) -> dict:
    """The default runner: one closed-loop run without visualization -> its summary."""
    from mcc_drake.run import run_scenario
    from mcc_drake.scenario import load_scenario

    return run_scenario(load_scenario(scenario, overrides), None, record_html=False,
                        plots=False).summary


def execute_run(runner: Callable[[str, list[str]], dict], scenario: str,
                overrides: list[str]) -> dict:
    """The task: run and classify; an exception becomes an error record (never raises)."""
    t0 = time.perf_counter()
    try:
        summary = runner(scenario, list(overrides))
    except Exception as e:  # noqa: BLE001 - every failure is recorded, not lost
        return {"status": "error", "error_kind": "exception",
                "error": f"{type(e).__name__}: {e}",
                "traceback": traceback.format_exc(), "summary": None,
                "task_s": time.perf_counter() - t0, "host": platform.node(), "pid": os.getpid()}
    status = "fell" if summary.get("fell") else ("ok" if summary.get("completed") else "stopped")
    return {"status": status, "error": None, "traceback": None, "summary": summary,
            "task_s": time.perf_counter() - t0, "host": platform.node(), "pid": os.getpid()}


def load_record(out_dir: Path, rid: str) -> dict | None:
    """A run's record, or None when missing or unreadable (then it runs again)."""
    path = Path(out_dir) / RUNS_DIR / f"{rid}.json"
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def versions() -> dict:
    import sys

    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in ("mcc_drake", "drake", "mujoco", "pin", "numpy", "dask", "distributed"):
        try:
            from importlib.metadata import version

            out[name] = version(name)
        except Exception:  # noqa: BLE001
            out[name] = "?"
    try:
        import subprocess

        root = Path(__file__).resolve().parents[2]
        out["git_commit"] = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
            text=True, timeout=5).stdout.strip() or "?"
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--",
             "mcc_drake", "pyproject.toml"],  # the code only (not docs/results.md itself)
            capture_output=True, text=True, timeout=5).stdout.strip()
        if dirty and out["git_commit"] != "?":
            out["git_commit"] += " (with uncommitted changes)"
    except Exception:  # noqa: BLE001
        out["git_commit"] = "?"
    return out


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A dask.distributed Client: to `scheduler` if given, else to a new LocalCluster of
    `workers` (default: one per core) single-threaded worker processes (no dashboard, no
    memory limit: a run's peak is known and a nanny restart would lose it)."""
    from distributed import Client, LocalCluster

    if scheduler:
        if workers:
            raise ConfigError("--workers applies to the local cluster only, not with --scheduler")
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise ConfigError(f"--scheduler {scheduler}: cannot connect: {e}") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    if n < 1:
        raise ConfigError(f"--workers {workers}: must be >= 1")
    with warnings.catch_warnings():  # the HTTP server moves off a busy 8787: harmless
        warnings.filterwarnings("ignore", message="Port .* is already in use")
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, memory_limit=0,
                               silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


@dataclass
class SweepOutcome:
    """What execute() did: every run's record (missing ones absent) and counts."""

    records: dict[str, dict]
    ran: int
    skipped: int
    interrupted: bool = False


def execute(spec: SweepSpec, out_dir: str | Path, *, client=None,
            runner: Callable[[str, list[str]], dict] = simulate, scheduler: str | None = None,
            workers: int | None = None, progress: bool = True, retry_errors: bool = False,
            command: str | None = None, validate: bool = True,
            on_wave: Callable[[], None] | None = None) -> SweepOutcome:
    """Run every run of `spec` that has no record in out_dir yet, each as a dask task, writing
    its record as it completes. `client`: an existing dask Client (else one is made from
    scheduler/workers). Ctrl-C stops submitting and returns (interrupted=True) with every
    finished run written. `on_wave`: called after each wave of an adaptive sweep that leaves
    runs to do (progress reports)."""
    out_dir = Path(out_dir)
    if validate:
        spec.validate()
    runs = spec.runs()
    ids = [r.run_id for r in runs]
    if len(set(ids)) != len(ids):
        raise ConfigError("two runs of the sweep have the same overrides (repeated values?)")
    try:
        (out_dir / RUNS_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"output folder {out_dir} is not writable: {e}") from None
    write_json_atomic(out_dir / SWEEP_FILE, {**spec.to_dict(), "run_ids": ids,
                                             "command": command, "versions": versions()})
    records: dict[str, dict] = {}
    for r in runs:
        rec = load_record(out_dir, r.run_id)
        if rec is not None and not (retry_errors and rec.get("status") == "error"):
            records[r.run_id] = rec
    todo, pruned = adaptive_plan(spec, records)
    outcome = SweepOutcome(records, ran=0, skipped=len(records))
    if not todo:
        return outcome
    with contextlib.ExitStack() as stack:
        if client is None:
            client = stack.enter_context(dask_client(scheduler, workers))
        # Adaptive: one wave per step of the outward walk (the next value of every variant
        # and direction), until the walk has stopped everywhere; else a single wave.
        while todo and not outcome.interrupted:
            _run_tasks(client, spec, todo, out_dir, runner, outcome, progress,
                       len(runs) - len(pruned))
            todo, pruned = adaptive_plan(spec, outcome.records)
            if todo and on_wave is not None and not outcome.interrupted:
                on_wave()
    return outcome


def _record(r: RunSpec, spec: SweepSpec, result: dict) -> dict:
    return {"run_id": r.run_id, "scenario": r.scenario, "overrides": list(r.overrides),
            "variant": r.variant, "params": dict(zip([a.key for a in spec.axes], r.point,
                                                     strict=True)),
            "seed": r.seed, **result, "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S")}


def _run_tasks(client, spec, todo, out_dir, runner, outcome, progress, total) -> None:
    from distributed import as_completed
    from tqdm import tqdm

    by_key = {}
    futures = []
    for r in todo:
        fut = client.submit(execute_run, runner, r.scenario, list(r.overrides), pure=False,
                            key=f"mcc-run-{r.run_id}-{time.time_ns()}")
        by_key[fut.key] = r
        futures.append(fut)
    bar = tqdm(total=total, initial=len(outcome.records), unit="run", disable=not progress,
               desc=spec.scenario, dynamic_ncols=True)
    try:
        for fut in as_completed(futures):
            r = by_key[fut.key]
            try:
                result = fut.result()
            except Exception as e:  # noqa: BLE001 - a killed worker, an unpicklable result
                result = {"status": "error", "error_kind": "lost",  # e.g. KilledWorker
                          "error": f"{type(e).__name__}: {e}",
                          "traceback": "".join(traceback.format_exception(e)),
                          "summary": None}
            rec = _record(r, spec, result)
            write_json_atomic(out_dir / RUNS_DIR / f"{r.run_id}.json", rec)
            outcome.records[r.run_id] = rec
            outcome.ran += 1
            bar.update(1)
            if result["status"] == "error":
                bar.write(f"run {r.run_id} ({r.variant}, {rec['params']}): "
                          f"{result['error']}")
    except KeyboardInterrupt:
        outcome.interrupted = True
        client.cancel(futures)
    finally:
        bar.close()
