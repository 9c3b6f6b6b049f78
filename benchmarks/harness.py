"""Shared benchmark helpers: time a callable and merge figures into benchmarks/results.json."""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

RESULTS_PATH = Path(__file__).resolve().parent / "results.json"

# MCC_BENCH_CLOCK=cpu times the benchmark thread's CPU time (time.thread_time) instead of
# wall time: on a machine shared with other jobs (load average far above the core count) the
# wall time mostly measures the waits for a core. Default "wall" (what a robot's tick sees).
CLOCK = os.environ.get("MCC_BENCH_CLOCK", "wall")
if CLOCK not in ("wall", "cpu"):
    raise SystemExit(f"MCC_BENCH_CLOCK must be 'wall' or 'cpu', got {CLOCK!r}")
clock = time.thread_time if CLOCK == "cpu" else time.perf_counter


def time_call(fn: Callable[[], object], *, runs: int = 200, warmup: int = 10) -> dict:
    """Median and p99 time of fn() (wall, or CPU with MCC_BENCH_CLOCK=cpu) in milliseconds
    over `runs` calls."""
    for _ in range(warmup):
        fn()
    samples = np.empty(runs)
    for i in range(runs):
        t0 = clock()
        fn()
        samples[i] = clock() - t0
    samples *= 1e3
    return {
        "median_ms": float(np.median(samples)),
        "p99_ms": float(np.percentile(samples, 99)),
        "n": int(runs),
    }


def record(figures: dict[str, dict]) -> None:
    """Merge figures into results.json atomically (other benchmarks' entries are kept)."""
    current = {}
    if RESULTS_PATH.exists():
        try:
            current = json.loads(RESULTS_PATH.read_text())
        except json.JSONDecodeError:
            current = {}
    current.update(figures)
    fd, tmp = tempfile.mkstemp(dir=RESULTS_PATH.parent, suffix=".json")
    with os.fdopen(fd, "w") as f:
        json.dump(current, f, indent=2, sort_keys=True)
    os.replace(tmp, RESULTS_PATH)


def print_table(figures: dict[str, dict]) -> None:
    for name, fig in figures.items():
        if "median_ms" in fig:
            print(f"  {name:34s} median {fig['median_ms']:8.3f} ms   p99 {fig['p99_ms']:8.3f} ms"
                  f"   (n={fig['n']})")
        else:
            print(f"  {name:34s} {fig['value']:.3f}")
