"""`python -m benchmarks.report`: the README's performance table from benchmarks/results.json."""

import json
import sys

from benchmarks.harness import RESULTS_PATH

# figure -> (what it measures, target or reference)
ROWS = {
    "ddp_warm_iter_n40_nu48": ("one warm DDP iteration, N=40 x 0.05 s, 48 inputs",
                               "<= 1.3 ms (reference nmpc_ddp C++: 1.33 ms)"),
    "ddp_warm_iter_n100_nu48": ("one warm DDP iteration, N=100 x 0.01 s, 48 inputs",
                                "<= 3.3 ms (reference C++: 3.37 ms)"),
    "ddp_cold_solve_n40_nu48": ("DDP solve to convergence from scratch, N=40", ""),
    "preview_control_tick": ("preview control, one tick", "<= 0.1 ms"),
    "distribution_qp_n48": ("wrench distribution, 48 ridge forces (exact active set)",
                            "<= 0.3 ms"),
    "distribution_qp_n64": ("wrench distribution, 64 ridge forces", ""),
    "distribution_qp_n48_osqp": ("wrench distribution, 48, OSQP via MathematicalProgram", ""),
    "ik_tick": ("whole-body IK solve, 38 velocities", "<= 0.3 ms"),
    "controller_tick": ("full controller tick, all stages, one DDP iteration",
                        "median <= 2.5 ms, p99 <= 5 ms"),
    "controller_tick_prefetched_paced": ("the tick's critical path with the MPC prefetched in a "
                                         "worker thread (controller.mpc_prefetch, the hardware "
                                         "default), paced at 5 ms, wall clock", ""),
    "mujoco_step_standing": ("one MuJoCo step, standing robot", "~0.05 ms"),
    "mujoco_robot_tick": ("MujocoRobot: 5 x 1 ms steps + sensors + tactile", ""),
    "closed_loop_rtf_mujoco": ("closed loop knee scenario (diagram, no visualization), "
                               "real-time factor", ">= 1.5"),
    "closed_loop_rtf_mujoco_with_log": ("the same through `mcc-drake run` (per-tick logging)",
                                        ""),
    "closed_loop_peak_rss_mb": ("peak memory of a knee run [MB]", "<= 1500"),
    "drake_robot_tick": ("DrakeRobot: 5 x 1 ms plant steps + read-outs", ""),
    "drake_robot_advance": ("DrakeRobot: the 5 x 1 ms plant steps alone (no read-outs)", ""),
    "closed_loop_rtf_drake": ("closed loop knee scenario on Drake, real-time factor", ">= 0.5"),
    "hardware_round_trip": ("controller <-> robot emulator round trip at 200 Hz, UDP loopback, "
                            "measured by the robot (state sent -> its answer taken in, minus "
                            "the controller's hold)", "median <= 1 ms, p99 <= 3 ms"),
    "hardware_round_trip_controller_side": ("the same measured by the controller (command -> "
                                            "acknowledging state, minus the robot's hold)", ""),
    "hardware_state_to_command": ("whole loop: state sent -> its answer at the robot "
                                  "(controller tick wait + compute included)", ""),
    "hardware_missed_deadline_fraction": ("control ticks that missed real time (emulator run)",
                                          ""),
    "sweep_runs_per_minute_1_worker": ("sweep throughput, 1 dask worker [runs/min]", ""),
    "sweep_runs_per_minute_2_workers": ("sweep throughput, 2 dask workers [runs/min]", ""),
    "sweep_speedup_2_workers": ("sweep speedup, 2 workers vs 1", ">= 1.7 on 2 cores"),
    "sweep_per_run_overhead_s": ("sweep overhead per run [s] (scenario, build, dask, record)",
                                 ""),
    "sweep_overhead_fraction_of_knee_run": ("that overhead / wall time of a full knee run",
                                            "<= 0.10"),
}


YARDSTICK = "ddp_warm_iter_n40_nu48"
# figure -> (statistic, bound, "<=" or ">=") of the issue-15 targets, in warm DDP iterations
# (N=40) of the same run; closed_loop_rtf_* are turned into wall time per 5 ms control period.
RATIO_TARGETS = {
    "controller_tick": [("median_ms", 2.0), ("p99_ms", 3.0)],
    "controller_tick_prefetched_paced": [("median_ms", 2.0), ("p99_ms", 3.0)],
    "stage_tactile": [("median_ms", 0.05)],
    "mujoco_robot_tick": [("median_ms", 0.5)],
    "closed_loop_rtf_mujoco": [("value", 2.5)],
}
STAGE_BOUND = 0.25  # every stage_* other than the MPC
CONTROL_PERIOD_MS = 5.0


def _ratios(name: str, fig: dict, ddp_ms: float) -> tuple[list[str], str]:
    """The figure's values in DDP iterations and whether its targets are met."""
    if "median_ms" in fig:
        values = {"median_ms": fig["median_ms"] / ddp_ms, "p99_ms": fig["p99_ms"] / ddp_ms}
    elif name.startswith("closed_loop_rtf_") and fig["value"] > 0:
        values = {"value": CONTROL_PERIOD_MS / fig["value"] / ddp_ms}
    else:
        return [], ""
    targets = RATIO_TARGETS.get(name)
    if targets is None and name.startswith("stage_") and name != "stage_mpc":
        targets = [("median_ms", STAGE_BOUND)]
    verdict = ", ".join(
        f"{'ok' if values[k] <= b else 'MISSED'} ({'wall/period' if k == 'value' else k[:-3]}"
        f" <= {b})" for k, b in targets or [])
    return [f"{v:6.2f}" for v in values.values()], verdict


def ratio_table(results: dict) -> str:
    """Every timed figure / the warm DDP iteration of the same results (issue-15 targets)."""
    ddp = results.get(YARDSTICK)
    if ddp is None:
        return f"(no {YARDSTICK} in these results: no ratio table)"
    ddp_ms = ddp["median_ms"]
    lines = [f"ratios to {YARDSTICK} = {ddp_ms:.3f} ms (median) of the same run",
             f"  {'figure':36s} {'median':>6s} {'p99':>6s}  target"]
    for name in sorted(results):
        values, verdict = _ratios(name, results[name], ddp_ms)
        if values:
            cells = " ".join(values) if len(values) == 2 else f"{values[0]} {'':6s}"
            lines.append(f"  {name:36s} {cells}  {verdict}")
    if "closed_loop_rtf_drake" in results:
        rtf = results["closed_loop_rtf_drake"]["value"]
        lines.append(f"  closed_loop_rtf_drake = {rtf:.2f}  ({'ok' if rtf >= 1.0 else 'MISSED'}"
                     " (>= 1.0 real time))")
    return "\n".join(lines)


def table(results: dict) -> str:
    lines = ["| figure | what | median | p99 | target / reference |", "|---|---|---|---|---|"]
    names = [n for n in ROWS if n in results]
    names += sorted(n for n in results if n.startswith("stage_") and n not in ROWS)
    for name in names:
        fig = results[name]
        what, target = ROWS.get(name, (f"stage {name[6:]}", ""))
        if "median_ms" in fig:
            med, p99 = f"{fig['median_ms']:.3f} ms", f"{fig['p99_ms']:.3f} ms"
        else:
            med, p99 = f"{fig['value']:.2f}", ""
        lines.append(f"| `{name}` | {what} | {med} | {p99} | {target} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(table(json.loads(RESULTS_PATH.read_text())))
    sys.exit(0)
