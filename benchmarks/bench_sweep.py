"""Sweep throughput on dask.distributed: the same tiny sweep (RUNS knee-contact runs of
DURATION s, distinct pushes) on a LocalCluster of 1 and of 2 single-threaded worker processes.

`sweep_runs_per_minute_1_worker` / `_2_workers`: runs / wall time of `sweep.execute` (task
submission, the runs, the atomic record writes) on an already started cluster whose workers
have imported mcc_drake (cluster start-up excluded; the first run's numba cache load is not);
the best of REPEATS interleaved measurements (another process on a core halves the 2-worker
figure).
`sweep_speedup_2_workers`: the ratio (target >= 1.7 on this 2-core machine).
`sweep_overhead_fraction_1_worker`: 1 - (summed simulation wall time of the runs, build
excluded) / sweep wall time with 1 worker: everything that is not stepping the simulation
(scenario load, diagram build, dask, records) per unit of sweep time;
`sweep_per_run_overhead_s`: the same overhead in seconds per run.
`sweep_overhead_fraction_of_knee_run`: that overhead over the wall time of one full knee-contact
run (its simulated duration / the real-time factor these runs achieved): the issue's per-run
overhead criterion (target <= 0.1). The tiny runs here are short, so their own overhead
fraction (above) is larger than a real sweep's.
"""

from __future__ import annotations

import tempfile
import time

from mcc_drake.scenario import load_scenario
from mcc_drake.studies.sweep import dask_client, execute
from mcc_drake.studies.sweep_spec import PUSH_X, Axis, SweepSpec

RUNS = 4
DURATION = 2.0
REPEATS = 2  # interleaved; the best of each: the machine is shared, load comes and goes


def _warm() -> None:
    import mcc_drake.diagrams.simulation  # noqa: F401
    import mcc_drake.run  # noqa: F401


def _sweep(workers: int) -> tuple[float, float, float, float]:
    """(runs per minute, overhead fraction, overhead per run [s], real-time factor of the
    runs) of one tiny sweep."""
    spec = SweepSpec("knee-contact", [Axis(PUSH_X, tuple(10.0 * i for i in range(RUNS)))],
                     base_overrides=(f"duration={DURATION}",))
    with dask_client(None, workers) as client, tempfile.TemporaryDirectory() as tmp:
        client.run(_warm)
        t0 = time.perf_counter()
        out = execute(spec, tmp, client=client, progress=False)
        elapsed = time.perf_counter() - t0
    bad = [r for r in out.records.values() if r["status"] != "ok"]
    if bad:
        raise RuntimeError(f"benchmark runs did not complete: {bad[0]['status']} "
                           f"{bad[0].get('error')}")
    sim_wall = sum(r["summary"]["wall_s"] for r in out.records.values())
    simulated = sum(r["summary"]["simulated_s"] for r in out.records.values())
    busy = elapsed * workers
    return (RUNS / elapsed * 60.0, 1.0 - sim_wall / busy, (busy - sim_wall) / RUNS,
            simulated / sim_wall)


def run() -> dict[str, dict]:
    ones, twos = [], []
    for _ in range(REPEATS):
        ones.append(_sweep(1))
        twos.append(_sweep(2))
    one, overhead, per_run, rtf = max(ones)
    two = max(t[0] for t in twos)
    knee_wall = load_scenario("knee-contact").duration / rtf
    return {
        "sweep_runs_per_minute_1_worker": {"value": one},
        "sweep_runs_per_minute_2_workers": {"value": two},
        "sweep_speedup_2_workers": {"value": two / one},
        "sweep_overhead_fraction_1_worker": {"value": overhead},
        "sweep_per_run_overhead_s": {"value": per_run},
        "sweep_overhead_fraction_of_knee_run": {"value": per_run / knee_wall},
    }


if __name__ == "__main__":
    from benchmarks.harness import print_table

    print_table(run())
