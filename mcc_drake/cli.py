"""`mcc-drake`: the command-line entry point.

Exit codes: 0 success, 1 a run that completed but failed its check (e.g. engines disagree),
2 bad usage or bad input (unknown scenario, bad --set value, unwritable output folder).
"""

from __future__ import annotations

import argparse
import json
import sys

from mcc_drake.errors import ConfigError, MccError
from mcc_drake.scenario import BACKENDS, available_scenarios, load_scenario


def _cmd_models(args: argparse.Namespace) -> int:
    from mcc_drake.models import check

    if args.models_command == "check":
        return check.run_check()
    return check.run_show(args.scene, args.html)


def _parse_push(text: str) -> list[str]:
    """--push FX,FY,FZ[@T:DURATION] -> scenario overrides for one push on the base."""
    force_text, _, when = text.partition("@")
    try:
        force = [float(v) for v in force_text.split(",")]
    except ValueError:
        raise ConfigError(
            f"--push {text!r}: forces must be numbers (FX,FY,FZ[@T:DURATION])") from None
    if len(force) != 3:
        raise ConfigError(f"--push {text!r}: expected 3 force components FX,FY,FZ [N]")
    push = {"body": "PELVIS_S", "force": force}
    if when:
        try:
            start, duration = (float(v) for v in when.split(":"))
        except ValueError:
            raise ConfigError(f"--push {text!r}: expected @T:DURATION with numbers [s]") from None
        push.update(start=start, duration=duration)
    return [f"pushes=[{json.dumps(push)}]"]


def _print_summary(summary: dict, out_dir) -> None:
    status = "FELL" if summary["fell"] else ("completed" if summary["completed"] else "stopped")
    print(f"{summary['scenario']} on {summary['backend']}: {status}")
    if summary["fell"]:
        print(f"  fell at t = {summary['fall_time_s']:.3f} s: {summary['fall_reason']}")
    if summary.get("stopped_reason"):
        print(f"  {summary['stopped_reason']}")
    print(f"  simulated {summary['simulated_s']:.2f} s in {summary['wall_s']:.1f} s "
          f"(real-time factor {summary['real_time_factor']:.2f})")
    for p in summary["pushes"]:
        print(f"  push {p['force_N']} N on {p['body']} from {p['start_s']:.2f} s "
              f"to {p['end_s']:.2f} s")
    for key, value in summary["margins"].items():
        print(f"  {key}: {value}")
    if "hardware" in summary:
        hw = summary["hardware"]
        print(f"  hardware link: {hw['states_received']:.0f} states, "
              f"{hw['commands_sent']:.0f} commands, round trip median "
              f"{hw['round_trip_median_ms']} ms, {hw['stale_events']:.0f} stale events, "
              f"rejected {hw['rejected_by_reason'] or 'none'}")
    if out_dir is not None:
        print(f"  output: {out_dir}")


def _cmd_run(args: argparse.Namespace) -> int:
    from mcc_drake.run import prepare_out_dir, run_scenario

    overrides = list(args.set or [])
    if args.sim:
        overrides.append(f"sim.backend={args.sim}")
    if args.no_tactile_feedback:
        overrides.append("controller.tactile_feedback=false")
    if args.no_region_update:
        overrides.append("controller.region.mode=off")
    for push in args.push or []:
        overrides += _parse_push(push)
    scenario = load_scenario(args.scenario, overrides)
    if args.print_config:
        from mcc_drake.scenario import scenario_to_yaml

        print(scenario_to_yaml(scenario), end="")
        return 0
    out_dir = prepare_out_dir(args.out or f"runs/{scenario.name}")
    if args.hardware:
        from mcc_drake.hardware.transport import parse_udp_address
        from mcc_drake.run import run_hardware

        parse_udp_address(args.hardware)  # a bad address fails before anything starts
        result = run_hardware(scenario, args.hardware, out_dir, progress=not args.quiet,
                              record_html=not args.no_html)
    else:
        result = run_scenario(scenario, out_dir, progress=not args.quiet,
                              record_html=not args.no_html)
    _print_summary(result.summary, out_dir)
    return 1 if result.summary["fell"] or result.summary.get("stopped_reason") else 0


def _cmd_robot_emulator(args: argparse.Namespace) -> int:
    import dataclasses
    import signal

    from mcc_drake.diagrams.simulation import mujoco_robot_config
    from mcc_drake.hardware.emulator import EmulatorConfig, RobotEmulator
    from mcc_drake.sim.mujoco_robot import MujocoRobot

    scenario = load_scenario(args.scenario, list(args.set or []))
    config = EmulatorConfig(host=args.host, port=args.port, allow_from=args.allow_from,
                            state_rate=args.state_rate, hold_timeout=args.hold_timeout,
                            damp_timeout=args.damp_timeout, max_step=args.max_step,
                            duration=args.duration if args.duration else float("inf"),
                            lockstep=args.lockstep)
    robot_config = dataclasses.replace(mujoco_robot_config(scenario),
                                       control_period=1.0 / config.state_rate)
    robot = MujocoRobot(scenario.scene, scene_params=dict(scenario.scene_params),
                        config=robot_config)
    emulator = RobotEmulator(robot, config)
    for sig in (signal.SIGINT, signal.SIGTERM):  # stop after the tick, print the stats
        signal.signal(sig, lambda *_: emulator.request_stop())
    emulator.run()
    return 0


def _cmd_fault_relay(args: argparse.Namespace) -> int:
    import signal

    from mcc_drake.hardware.relay import FaultConfig, FaultRelay
    from mcc_drake.hardware.transport import parse_udp_address

    faults = FaultConfig(loss=args.loss, delay=args.delay, jitter=args.jitter,
                         duplicate=args.duplicate, reorder=args.reorder, corrupt=args.corrupt,
                         truncate=args.truncate, wrong_version=args.wrong_version)
    none = FaultConfig()
    relay = FaultRelay(
        parse_udp_address(args.robot), listen=parse_udp_address(args.listen),
        to_robot=faults if args.direction in ("both", "to-robot") else none,
        to_controller=faults if args.direction in ("both", "to-controller") else none,
        seed=args.seed, intruder_rate=args.intruder_rate, intruder_host=args.intruder_host)
    for sig in (signal.SIGINT, signal.SIGTERM):  # stop, then print the counters
        signal.signal(sig, lambda *_: relay.stop())
    print(json.dumps({"event": "ready", "listen": list(relay.address), "robot": args.robot,
                      "intruder": relay.intruder_address}), flush=True)
    stats = relay.run(args.duration if args.duration else float("inf"))
    print(json.dumps({"event": "stopped", **stats}), flush=True)
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from mcc_drake.analysis.compare import PAPER_VARIANTS, REGION_ONLY, compare

    load_scenario(args.scenario, list(args.set or []))  # bad names and values fail first
    variants = PAPER_VARIANTS + ((REGION_ONLY,) if args.all else ())
    out_dir = args.out or f"runs/compare-{args.scenario}"
    rows = compare(args.scenario, out_dir, list(args.set or []), variants,
                   progress=None if args.quiet else print)
    for row in rows:
        status = (f"FELL at {row['fall_time_s']:.2f} s ({row['fall_reason']})" if row["fell"]
                  else f"balanced {row['simulated_s']:.1f} s")
        print(f"{row['variant']:26s} {status}; max pitch change "
              f"{row['max_pitch_change_deg']:.1f} deg")
    print(f"  output: {out_dir} (compare.csv, compare.md, compare_overlay.png)")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from mcc_drake.analysis.report import command_line, write_report
    from mcc_drake.analysis.sweep import SweepSpec, Variant, execute, parse_compare, parse_grid

    spec = SweepSpec(args.scenario, [parse_grid(g) for g in args.grid or []],
                     parse_compare(args.compare) if args.compare else [Variant("default")],
                     seeds=args.seeds, base_overrides=tuple(args.set or []))
    out_dir = args.out or f"runs/sweep-{args.scenario}"
    n = len(spec.runs())
    spec.validate()  # every run's scenario loads: bad keys and values fail before anything runs
    print(f"sweep {args.scenario}: {n} runs -> {out_dir}")
    outcome = execute(spec, out_dir, scheduler=args.scheduler, workers=args.workers,
                      progress=not args.quiet, retry_errors=args.retry_errors,
                      command=command_line(), validate=False)
    rep = write_report(out_dir)
    print(f"  ran {outcome.ran}, already done {outcome.skipped}; "
          + ", ".join(f"{k} {v}" for k, v in rep["counts"].items() if v))
    for name, iv in rep["intervals"].items():
        print(f"  {name}: robust {iv.text()}")
    print(f"  output: {out_dir} (results.csv, success.png, summary.md, runs/)")
    if outcome.interrupted:
        print("  interrupted: run the same command again to finish the missing runs")
        return 130
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from mcc_drake.analysis.report import write_report

    rep = write_report(args.dir)
    print(", ".join(f"{k} {v}" for k, v in rep["counts"].items() if v))
    for name, iv in rep["intervals"].items():
        print(f"  {name}: robust {iv.text()}")
    print(f"  output: {args.dir} (results.csv, success.png, summary.md)")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from mcc_drake.analysis.report import command_line, reproduce

    out_dir = args.out or ("runs/reproduce-quick" if args.quick else "runs/reproduce")
    try:
        doc = reproduce(out_dir, quick=args.quick, doc_path=args.doc,
                        scheduler=args.scheduler, workers=args.workers,
                        progress=not args.quiet, command=command_line())
    except KeyboardInterrupt:
        print(f"  interrupted: finished runs are in {out_dir}; run the same command again")
        return 130
    print(f"  wrote {doc} (plots in {doc.parent / 'results'}); runs in {out_dir}")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    for name in available_scenarios():
        print(f"{name:16s} {load_scenario(name).description}")
    return 0


def _cmd_compare_backends(args: argparse.Namespace) -> int:
    from mcc_drake.analysis import cross_check

    argv = [args.scenario] + [f"--set={kv}" for kv in args.set]
    return cross_check.main(argv + (["--out", args.out] if args.out else []))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mcc-drake",
        description="Whole-body multi-contact control with distributed tactile sensors.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    models = sub.add_parser("models", help="check or show the JVRC1 model and scenes")
    models_sub = models.add_subparsers(dest="models_command", required=True)
    models_sub.add_parser("check", help="cross-check MuJoCo, Drake and Pinocchio models")
    show = models_sub.add_parser("show", help="show the robot in a scene in Meshcat")
    show.add_argument("--scene", default="flat", help="scene name (default: flat)")
    show.add_argument("--html", default=None, help="write a static HTML snapshot to FILE")
    models.set_defaults(func=_cmd_models)

    run = sub.add_parser("run", help="run a scenario in closed loop")
    run.add_argument("scenario", help="scenario name (see `mcc-drake list`) or YAML file")
    run.add_argument("--sim", choices=BACKENDS, default=None, help="physics backend")
    run.add_argument("--no-tactile-feedback", action="store_true",
                     help="damping control ignores the tactile sheets (paper's ablation)")
    run.add_argument("--no-region-update", action="store_true",
                     help="keep the planned contact polygons (no tactile region update)")
    run.add_argument("--push", action="append", metavar="FX,FY,FZ[@T:DURATION]",
                     help="push the base [N] (default: at the final balancing phase, 1 s)")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario value, e.g. controller.planner=preview")
    run.add_argument("--hardware", default=None, metavar="udp://HOST:PORT",
                     help="run in real time against a robot (or `mcc-drake robot-emulator`)")
    run.add_argument("--out", default=None, help="output folder (default runs/SCENARIO)")
    run.add_argument("--no-html", action="store_true", help="skip the Meshcat recording")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--print-config", action="store_true",
                     help="print the resolved scenario (every key, YAML) and exit")
    run.set_defaults(func=_cmd_run)

    emu = sub.add_parser("robot-emulator",
                         help="emulate the robot (MuJoCo in real time) on a UDP port")
    emu.add_argument("--scenario", default="knee-contact", help="scene and sensor options")
    emu.add_argument("--host", default="127.0.0.1", help="address to listen on")
    emu.add_argument("--port", type=int, default=15000, help="UDP port (default 15000)")
    emu.add_argument("--allow-from", default="127.0.0.1",
                     help="accept commands only from this host")
    emu.add_argument("--state-rate", type=float, default=200.0, help="state rate [Hz]")
    emu.add_argument("--hold-timeout", type=float, default=0.05,
                     help="no command for this long: hold [s]")
    emu.add_argument("--damp-timeout", type=float, default=1.0,
                     help="no command for this long: damp [s]")
    emu.add_argument("--max-step", type=float, default=0.1,
                     help="largest accepted target change per state period [rad]")
    emu.add_argument("--duration", type=float, default=None, help="stop after [s] wall time")
    emu.add_argument("--lockstep", action="store_true",
                     help="test mode: one tick per command while commanded (not real time)")
    emu.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario value (sim.* noise, scene_params, pushes)")
    emu.set_defaults(func=_cmd_robot_emulator)

    rly = sub.add_parser("fault-relay", help="a UDP relay between controller and robot that "
                         "injects loss, delay, duplicates, reordering and damaged packets")
    rly.add_argument("--robot", required=True, metavar="udp://HOST:PORT",
                     help="the robot (or robot-emulator) address")
    rly.add_argument("--listen", default="udp://127.0.0.1:15001", metavar="udp://HOST:PORT",
                     help="where the controller sends (its --hardware address)")
    for name, what in (("loss", "fraction of packets dropped"),
                       ("delay", "fixed delay of every packet [s]"),
                       ("jitter", "extra uniform delay in [0, JITTER] [s]"),
                       ("duplicate", "fraction of packets sent twice"),
                       ("reorder", "fraction held back and sent after the next packet"),
                       ("corrupt", "fraction with one bit flipped"),
                       ("truncate", "fraction cut short"),
                       ("wrong-version", "fraction with a rewritten protocol version")):
        rly.add_argument(f"--{name}", type=float, default=0.0, help=what)
    rly.add_argument("--direction", choices=("both", "to-robot", "to-controller"),
                     default="both", help="which direction the faults apply to")
    rly.add_argument("--seed", type=int, default=0, help="seed of every fault decision")
    rly.add_argument("--intruder-rate", type=float, default=0.0,
                     help="also send copies of the robot's state to the controller from "
                     "another port at this rate [Hz] (it must reject them)")
    rly.add_argument("--intruder-host", default="127.0.0.1",
                     help="address the intruder sends from (e.g. 127.0.0.2)")
    rly.add_argument("--duration", type=float, default=None, help="stop after [s]")
    rly.set_defaults(func=_cmd_fault_relay)

    cmp_ = sub.add_parser("compare", help="run the tactile / region-update ablation of a "
                          "scenario and write a table and an overlay plot")
    cmp_.add_argument("scenario", help="scenario name (see `mcc-drake list`) or YAML file")
    cmp_.add_argument("--set", action="append", metavar="KEY=VALUE",
                      help="override a scenario value in every variant")
    cmp_.add_argument("--all", action="store_true",
                      help="add the fourth combination (region update without tactile feedback)")
    cmp_.add_argument("--out", default=None, help="output folder (default runs/compare-SCENARIO)")
    cmp_.add_argument("--quiet", action="store_true", help="no progress lines")
    cmp_.set_defaults(func=_cmd_compare)

    xb = sub.add_parser("compare-backends",
                        help="run a scenario on MuJoCo and on Drake, print a side-by-side table")
    xb.add_argument("scenario", nargs="?", default="knee-contact")
    xb.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    xb.add_argument("--out", default=None, help="write both runs and the table here")
    xb.set_defaults(func=_cmd_compare_backends)

    swp = sub.add_parser("sweep", help="run a grid of a scenario's runs on dask (resumable)")
    swp.add_argument("scenario", help="scenario name (see `mcc-drake list`) or YAML file")
    swp.add_argument("--grid", action="append", metavar="KEY=START:STOP:STEP",
                     help="grid axis (stop included; or KEY=V1,V2,...); KEY is a dotted "
                     "scenario key or push_x (front/back push on the base [N])")
    swp.add_argument("--compare", default=None, metavar="KEY=V1,V2",
                     help="one variant per value, e.g. controller.tactile_feedback=true,false")
    swp.add_argument("--seeds", type=int, default=1, help="noise seeds per point (sim.seed)")
    swp.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario value in every run")
    swp.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                     help="an existing dask scheduler (default: a local cluster)")
    swp.add_argument("--workers", type=int, default=None,
                     help="local cluster worker processes (default: one per core)")
    swp.add_argument("--retry-errors", action="store_true",
                     help="also re-run runs recorded as errors")
    swp.add_argument("--out", default=None, help="output folder (default runs/sweep-SCENARIO)")
    swp.add_argument("--quiet", action="store_true", help="no progress bar")
    swp.set_defaults(func=_cmd_sweep)

    rep = sub.add_parser("report", help="redraw a sweep folder's results.csv and plots")
    rep.add_argument("dir", help="sweep output folder")
    rep.set_defaults(func=_cmd_report)

    rpr = sub.add_parser("reproduce", help="run the paper's comparisons, write docs/results.md")
    rpr.add_argument("--quick", action="store_true", help="coarse grids (minutes on 2 cores)")
    rpr.add_argument("--out", default=None,
                     help="runs folder (default runs/reproduce[-quick]; resumable)")
    rpr.add_argument("--doc", default="docs/results.md", help="results document to write")
    rpr.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                     help="an existing dask scheduler (default: a local cluster)")
    rpr.add_argument("--workers", type=int, default=None,
                     help="local cluster worker processes (default: one per core)")
    rpr.add_argument("--quiet", action="store_true", help="no progress bar")
    rpr.set_defaults(func=_cmd_reproduce)

    lst = sub.add_parser("list", help="list the scenarios")
    lst.set_defaults(func=_cmd_list)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except MccError as e:
        print(f"mcc-drake: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
