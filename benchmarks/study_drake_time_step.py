"""SAP time step of the Drake backend: the knee scenario at several steps against the 1 ms run.

`python -m benchmarks.study_drake_time_step [STEP_S ...] [--duration S]`: one knee-contact run
on Drake per step (one after the other, each in this interpreter), and per run: fell or not,
the real-time factor, and over the knee balance (from the knee touch-down + 0.5 s to the end)
the mean knee and right-foot normal forces [N] and the knee CoP error [m] (measured CoP from
the knee's measured wrench minus the desired CoP from the distributor's knee wrench, both in
the knee's contact frame, RMS). Each figure is compared with the first step's run (the
reference, 1 ms): `rel` is |x - x_ref| / |x_ref| for the forces and, for the CoP error,
|e - e_ref| / (knee half-width 0.03 m) (an error of a few mm has no meaningful ratio to
itself). The time step must divide the 5 ms control period (2 ms does not: 2.5 ms is used).
Results are printed and written to benchmarks/drake_time_step.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mcc_drake.analysis.metrics import cop_from_wrench
from mcc_drake.run import run_scenario
from mcc_drake.scenario import load_scenario

OUT = Path(__file__).resolve().parent / "drake_time_step.json"
KNEE_HALF_WIDTH = 0.03  # [m] half-width of the knee's contact polygon (knee_contact.yaml)


def one_run(time_step: float, duration: float) -> dict:
    scenario = load_scenario("knee-contact", ["sim.backend=drake", f"sim.timestep={time_step}",
                                              f"duration={duration}"])
    result = run_scenario(scenario, None, record_html=False, plots=False)
    log, s = result.log, result.summary
    active = np.asarray(log["active_left_knee"], dtype=bool)
    t = log["t"]
    touch = t[active][0] if active.any() else np.inf
    window = active & (t >= touch + 0.5)
    knee_f = -log["wrench_measured_left_knee"][window, 5]
    foot_f = -log["wrench_measured_right_foot"][window, 5]
    errors = []
    for k in np.flatnonzero(window):
        measured = cop_from_wrench(np.asarray(log["wrench_measured_left_knee"][k]))
        desired = cop_from_wrench(np.asarray(log["wrench_desired_left_knee"][k]))
        if measured is not None and desired is not None:
            errors.append(np.linalg.norm(measured - desired))
    return {
        "time_step_s": time_step, "fell": bool(s["fell"]), "fall_reason": s["fall_reason"],
        "real_time_factor": float(s["real_time_factor"]), "knee_touch_s": float(touch),
        "window_ticks": int(window.sum()),
        "knee_normal_force_N": float(np.mean(knee_f)) if knee_f.size else None,
        "foot_normal_force_N": float(np.mean(foot_f)) if foot_f.size else None,
        "knee_cop_error_rms_m": float(np.sqrt(np.mean(np.square(errors)))) if errors else None,
    }


def compare(runs: list[dict]) -> list[dict]:
    ref = runs[0]
    for run in runs:
        rel = {}
        for key in ("knee_normal_force_N", "foot_normal_force_N"):
            if run[key] is not None and ref[key]:
                rel[key] = abs(run[key] - ref[key]) / abs(ref[key])
        if run["knee_cop_error_rms_m"] is not None and ref["knee_cop_error_rms_m"] is not None:
            rel["knee_cop_error_rms_m"] = (abs(run["knee_cop_error_rms_m"]
                                               - ref["knee_cop_error_rms_m"]) / KNEE_HALF_WIDTH)
        run["rel_to_first"] = rel
        run["within_5_percent"] = (not run["fell"] and len(rel) == 3
                                   and max(rel.values()) <= 0.05)
    return runs


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("steps", nargs="*", type=float, default=[0.001, 0.0025, 0.005])
    parser.add_argument("--duration", type=float, default=9.0)
    args = parser.parse_args()
    runs = []
    if OUT.exists():
        runs = [r for r in json.loads(OUT.read_text()) if r["time_step_s"] not in args.steps]
    for step in args.steps:
        runs.append(one_run(step, args.duration))
        print(json.dumps(runs[-1]), flush=True)
        runs.sort(key=lambda r: r["time_step_s"])
        OUT.write_text(json.dumps(compare(runs), indent=2))
    for run in compare(runs):
        print(f"{run['time_step_s'] * 1e3:4.1f} ms  fell={run['fell']}"
              f"  rtf={run['real_time_factor']:.2f}"
              f"  knee {run['knee_normal_force_N']}  foot {run['foot_normal_force_N']}"
              f"  cop_err {run['knee_cop_error_rms_m']}  rel {run['rel_to_first']}"
              f"  ok={run['within_5_percent']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
