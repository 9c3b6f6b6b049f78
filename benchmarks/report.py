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
    "mujoco_step_standing": ("one MuJoCo step, standing robot", "~0.05 ms"),
    "mujoco_robot_tick": ("MujocoRobot: 5 x 1 ms steps + sensors + tactile", ""),
    "closed_loop_rtf_mujoco": ("closed loop knee scenario (diagram, no visualization), "
                               "real-time factor", ">= 1.5"),
    "closed_loop_rtf_mujoco_with_log": ("the same through `mcc-drake run` (per-tick logging)",
                                        ""),
    "closed_loop_peak_rss_mb": ("peak memory of a knee run [MB]", "<= 1500"),
    "drake_robot_tick": ("DrakeRobot: 5 x 1 ms plant steps + read-outs", ""),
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
