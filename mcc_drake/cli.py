"""`mcc-drake`: the command-line entry point.

Exit codes: 0 success, 1 a run that completed but failed its check (the robot fell, engines
disagree) or a report without enough data (missing runs), 2 bad usage or bad input (unknown
scenario, bad --set value, unwritable output folder, an existing run folder without
--overwrite), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import sys

from mcc_drake.cli_args import (
    Formatter,
    check_writable_file,
    examples,
    join_negative_values,
    live_meshcat,
    parse_push,
    port,
)
from mcc_drake.errors import ConfigError, MccError
from mcc_drake.scenario import BACKENDS, available_scenarios, load_scenario


def _cmd_models(args: argparse.Namespace) -> int:
    from mcc_drake.models import check

    if args.models_command == "check":
        return check.run_check()
    if args.html is not None:
        check_writable_file(args.html, "--html")
    return check.run_show(args.scene, args.html)


def _print_summary(summary: dict, out_dir) -> None:
    from mcc_drake.run_summary import summary_text

    print(summary_text(summary))
    if "hardware" in summary:
        hw = summary["hardware"]
        print(f"  hardware link: {hw['states_received']:.0f} states, "
              f"{hw['commands_sent']:.0f} commands, round trip median "
              f"{hw['round_trip_median_ms']} ms, {hw['stale_events']:.0f} stale events, "
              f"rejected {hw['rejected_by_reason'] or 'none'}")
    if out_dir is not None:
        print(f"  output: {out_dir}")


def run_overrides(args: argparse.Namespace) -> tuple[list[str], dict[str, str]]:
    """The scenario overrides of `mcc-drake run`'s options (--set first, then the flags) and,
    per key a flag sets, the flag's name (for error messages)."""
    overrides = list(args.set or [])
    labels = {}
    if args.sim:
        overrides.append(f"sim.backend={args.sim}")
        labels["sim.backend"] = "--sim"
    if args.no_tactile:
        overrides.append("controller.use_tactile=false")
        labels["controller.use_tactile"] = "--no-tactile"
    if args.no_tactile_feedback:
        overrides.append("controller.tactile_feedback=false")
        labels["controller.tactile_feedback"] = "--no-tactile-feedback"
    if args.no_region_update:
        overrides.append("controller.region.mode=off")
        labels["controller.region.mode"] = "--no-region-update"
    for push in args.push or []:
        overrides += parse_push(push)
        labels["pushes"] = "--push"
    return overrides, labels


def _cmd_run(args: argparse.Namespace) -> int:
    from mcc_drake.run import run_scenario
    from mcc_drake.run_output import check_out_dir

    overrides, labels = run_overrides(args)
    scenario = load_scenario(args.scenario, overrides, labels=labels)
    if args.print_config:
        from mcc_drake.scenario import scenario_to_yaml

        print(scenario_to_yaml(scenario), end="")
        return 0
    if args.out is not None and not args.out.strip():
        raise ConfigError("--out '': an empty folder name (leave --out out for "
                          f"runs/{scenario.name})")
    # Bad hardware addresses and keys fail before anything is written.
    interface_config = _hardware_config(args) if args.hardware else None
    out = args.out or f"runs/{scenario.name}"
    out_dir = check_out_dir(out)
    if args.dry_run:
        from mcc_drake.models.scenes import make_scene

        make_scene(scenario.scene, scenario.scene_parameters())  # unknown scene parameters
        print(f"{scenario.name}: valid; would run {scenario.duration:g} s on "
              f"{'hardware ' + args.hardware if args.hardware else scenario.sim.backend} "
              f"into {out} (nothing written)")
        return 0
    meshcat = live_meshcat() if args.meshcat else None
    if args.hardware:
        from mcc_drake.run import run_hardware

        result = run_hardware(scenario, args.hardware, out_dir, progress=not args.quiet,
                              record_html=not args.no_html, interface_config=interface_config)
    else:
        result = run_scenario(scenario, out_dir, progress=not args.quiet,
                              record_html=not args.no_html, live_meshcat=meshcat)
    _print_summary(result.summary, result.out_dir)
    return 1 if result.summary["fell"] or result.summary.get("stopped_reason") else 0


def _hardware_config(args: argparse.Namespace):
    """HardwareInterfaceConfig of `run --hardware` (address, --bind, --key-file, --insecure)."""
    from mcc_drake.hardware import security
    from mcc_drake.hardware.interface import HardwareInterfaceConfig
    from mcc_drake.hardware.transport import parse_udp_address

    host, port = parse_udp_address(args.hardware)
    local = security.parse_bind(args.bind) if args.bind else (None, 0)
    security.link_key("controller", [host], args.key_file, args.insecure)
    return HardwareInterfaceConfig(robot_address=args.hardware, local_host=local[0],
                                   local_port=local[1], key_file=args.key_file,
                                   insecure=args.insecure)


def _add_link_options(parser: argparse.ArgumentParser, bind_help: str) -> None:
    parser.add_argument("--bind", default=None, metavar="HOST[:PORT]", help=bind_help)
    parser.add_argument("--key-file", default=None, metavar="FILE",
                        help="shared key of the link (one line of hex, mode 600); packets "
                        "are authenticated with HMAC-SHA256 under it")


def _cmd_robot_emulator(args: argparse.Namespace) -> int:
    import dataclasses
    import signal

    from mcc_drake.diagrams.simulation import mujoco_robot_config
    from mcc_drake.hardware import security
    from mcc_drake.hardware.emulator import EmulatorConfig, RobotEmulator
    from mcc_drake.sim.mujoco_robot import MujocoRobot

    scenario = load_scenario(args.scenario, list(args.set or []))
    host, port = security.parse_bind(args.bind, args.port) if args.bind else (args.host,
                                                                            args.port)
    config = EmulatorConfig(host=host, port=port, allow_from=args.allow_from,
                            state_rate=args.state_rate, hold_timeout=args.hold_timeout,
                            damp_timeout=args.damp_timeout, max_step=args.max_step,
                            duration=args.duration if args.duration else float("inf"),
                            lockstep=args.lockstep, key_file=args.key_file,
                            insecure=args.insecure, max_gain_ratio=args.max_gain_ratio)
    security.link_key("robot-emulator", [host, args.allow_from], args.key_file,
                      args.insecure)  # a bad key fails before the model loads
    robot_config = dataclasses.replace(mujoco_robot_config(scenario),
                                       control_period=1.0 / config.state_rate)
    robot = MujocoRobot(scenario.scene, scene_params=dict(scenario.scene_params),
                        config=robot_config)
    emulator = RobotEmulator(robot, config)
    # Stop after the tick and print the stats; the caller's handlers come back afterwards
    # (main() is also called in-process, by scripts and tests).
    previous = {sig: signal.signal(sig, lambda *_: emulator.request_stop())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        emulator.run()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


def _cmd_fault_relay(args: argparse.Namespace) -> int:
    import signal

    from mcc_drake.hardware import security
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
        seed=args.seed, intruder_rate=args.intruder_rate, intruder_host=args.intruder_host,
        bind=security.parse_bind(args.bind) if args.bind else None,
        key=security.load_key(args.key_file) if args.key_file else None)
    previous = {sig: signal.signal(sig, lambda *_: relay.stop())  # stop, print the counters
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        print(json.dumps({"event": "ready", "listen": list(relay.address), "robot": args.robot,
                          "intruder": relay.intruder_address}), flush=True)
        stats = relay.run(args.duration if args.duration else float("inf"))
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print(json.dumps({"event": "stopped", **stats}), flush=True)
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from mcc_drake.analysis.compare import ALL_VARIANTS, compare, paper_variants

    load_scenario(args.scenario, list(args.set or []))  # bad names and values fail first
    variants = ALL_VARIANTS if args.all else paper_variants(args.scenario)
    out_dir = args.out or f"runs/compare-{args.scenario}"
    if args.dry_run:
        for variant in variants:
            load_scenario(args.scenario, list(args.set or []) + variant.overrides())
        print(f"compare {args.scenario}: valid; would run {len(variants)} variants into "
              f"{out_dir} (nothing written)")
        return 0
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
    if args.dry_run:
        print(f"sweep {args.scenario}: valid; would run {n} runs into {out_dir} "
              "(nothing written)")
        return 0
    print(f"sweep {args.scenario}: {n} runs -> {out_dir}")
    outcome = execute(spec, out_dir, scheduler=args.scheduler, workers=args.workers,
                      progress=not args.quiet, retry_errors=args.retry_errors,
                      command=command_line(), validate=False)
    rep = write_report(out_dir)
    print(f"  ran {outcome.ran}, already done {outcome.skipped}; "
          + ", ".join(f"{k} {v}" for k, v in rep["counts"].items() if v))
    for name, iv in rep["intervals"].items():
        if not rep["counts"]["missing"]:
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
        if not rep["counts"]["missing"]:
            print(f"  {name}: robust {iv.text()}")
    print(f"  output: {args.dir} (results.csv, success.png, summary.md)")
    missing, total = rep["counts"]["missing"], len(rep["rows"])
    if missing:
        print(f"mcc-drake: {args.dir}: {missing} of {total} runs missing: no robust interval "
              "is concluded; run the sweep command again to finish them", file=sys.stderr)
        return 1
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from mcc_drake.analysis.report import command_line, reproduce

    out_dir = args.out or ("runs/reproduce-quick" if args.quick else "runs/reproduce")
    if args.dry_run:
        from mcc_drake.analysis.report import reproduce_sweeps

        sweeps = reproduce_sweeps(args.quick)
        for _, spec in sweeps.values():
            spec.validate()
        n = sum(len(spec.runs()) for _, spec in sweeps.values())
        print(f"reproduce{' --quick' if args.quick else ''}: valid; would run {n} runs "
              f"({'at most: the full grids stop walking early' if not args.quick else 'all'}) in "
              f"{len(sweeps)} sweeps into {out_dir} and write {args.doc} (nothing written)")
        return 0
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
    names = list(available_scenarios())
    width = max(len(n) for n in names) + 2
    for name in names:
        print(f"{name:{width}s}{load_scenario(name).description}")
    return 0


def _cmd_compare_backends(args: argparse.Namespace) -> int:
    from mcc_drake.analysis import cross_check

    if args.dry_run:
        for backend in BACKENDS:
            load_scenario(args.scenario, list(args.set) + [f"sim.backend={backend}"])
        print(f"compare-backends {args.scenario}: valid; would run it on "
              f"{' and '.join(BACKENDS)} (nothing written)")
        return 0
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
    show.add_argument("--html", default=None, metavar="FILE",
                      help="write a static HTML snapshot to FILE (and do not wait)")
    models.set_defaults(func=_cmd_models)

    run = sub.add_parser(
        "run", help="run a scenario in closed loop", formatter_class=Formatter,
        epilog=examples(
            "mcc-drake run knee-contact --set duration=3",
            "mcc-drake run knee-contact --push -40,0,0@8.5:0.5",
            "mcc-drake run knee-contact --set controller.mpc.planner=preview",
            "mcc-drake run knee-contact --meshcat",
            "mcc-drake run knee-contact --dry-run --set sim.gyro_noise=0.01",
        ) + "\n\nThe output folder is written whole when the run ends (completed or fell): an "
        "existing run\nfolder is replaced whole then, a failed or interrupted run leaves it "
        "as it was.\nExit codes: 0 completed, 1 fell or stopped, 2 bad input, 130 "
        "interrupted.")
    run.add_argument("scenario", help="scenario name (see `mcc-drake list`) or YAML file")
    run.add_argument("--sim", choices=BACKENDS, default=None, help="physics backend")
    run.add_argument("--no-tactile", action="store_true",
                     help="the controller uses no tactile data at all: neither tactile force "
                     "feedback nor region update nor sheet touch-down detection (the paper's "
                     "'without tactile feedback'; controller.use_tactile=false)")
    run.add_argument("--no-tactile-feedback", action="store_true",
                     help="damping control ignores the sheets' measured wrenches "
                     "(controller.tactile_feedback=false); the region update stays")
    run.add_argument("--no-region-update", action="store_true",
                     help="keep the planned contact polygons, no region update from the "
                     "sheets (controller.region.mode=off); tactile feedback stays")
    run.add_argument("--push", action="append", metavar="FX,FY,FZ[@T:DURATION]",
                     help="push the base [N] (default: at the final balancing phase, 1 s; "
                     "at most 2000 N)")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario value, e.g. controller.mpc.planner=preview")
    run.add_argument("--hardware", default=None, metavar="udp://HOST:PORT",
                     help="run in real time against a robot (or `mcc-drake robot-emulator`)")
    _add_link_options(run, "with --hardware: local address to bind (default: the address of "
                      "the interface that routes to the robot, any port)")
    run.add_argument("--insecure", action="store_true", help="with --hardware: allow a "
                     "non-loopback robot address without --key-file (unauthenticated)")
    run.add_argument("--out", default=None, help="output folder (default runs/SCENARIO)")
    run.add_argument("--no-html", action="store_true", help="skip the Meshcat recording")
    run.add_argument("--meshcat", action="store_true",
                     help="live view: robot, scene, contact forces and tactile cells in "
                     "Drake's Meshcat while the run goes (prints the URL)")
    run.add_argument("--dry-run", action="store_true",
                     help="check the scenario, options and output folder; run nothing")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--print-config", action="store_true",
                     help="print the resolved scenario (every key, YAML) and exit")
    run.set_defaults(func=_cmd_run)

    emu = sub.add_parser("robot-emulator",
                         help="emulate the robot (MuJoCo in real time) on a UDP port")
    emu.add_argument("--scenario", default="knee-contact", help="scene and sensor options")
    emu.add_argument("--host", default="127.0.0.1", help="address to listen on")
    emu.add_argument("--port", type=port, default=15000,
                     help="UDP port, 1-65535 (default 15000)")
    emu.add_argument("--allow-from", default="127.0.0.1",
                     help="accept commands only from this host")
    _add_link_options(emu, "address to listen on (overrides --host and --port)")
    emu.add_argument("--insecure", action="store_true", help="allow a non-loopback "
                     "address without --key-file (unauthenticated)")
    emu.add_argument("--max-gain-ratio", type=float, default=2.0,
                     help="refuse commanded servo gains beyond this times the robot's own")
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
    _add_link_options(rly, "local address toward the robot (default: the address of the "
                      "interface that routes to it); --key-file lets the relay verify the "
                      "commands it checks")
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

    cmp_ = sub.add_parser("compare", help="run the paper's variants of a scenario (sitting: "
                          "no tactile / tactile with the full sheet / tactile with the region "
                          "update; others: without / with tactile data) and write a table and "
                          "an overlay plot")
    cmp_.add_argument("scenario", help="scenario name (see `mcc-drake list`) or YAML file")
    cmp_.add_argument("--set", action="append", metavar="KEY=VALUE",
                      help="override a scenario value in every variant")
    cmp_.add_argument("--all", action="store_true",
                      help="run every combination of the two switches (four variants)")
    cmp_.add_argument("--out", default=None, help="output folder (default runs/compare-SCENARIO)")
    cmp_.add_argument("--dry-run", action="store_true",
                      help="check every variant's scenario; run nothing")
    cmp_.add_argument("--quiet", action="store_true", help="no progress lines")
    cmp_.set_defaults(func=_cmd_compare)

    xb = sub.add_parser("compare-backends",
                        help="run a scenario on MuJoCo and on Drake, print a side-by-side table",
                        description="Run a scenario on MuJoCo and on Drake with the same "
                        "controller and print a side-by-side table (knee CoP error, forces, "
                        "falls); exit 1 when the engines disagree.")
    xb.add_argument("scenario", nargs="?", default="knee-contact",
                    help="scenario name or YAML file (default knee-contact)")
    xb.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario value in both runs, e.g. duration=3")
    xb.add_argument("--out", default=None, help="write both runs and the table here")
    xb.add_argument("--dry-run", action="store_true",
                    help="check the scenario on both backends; run nothing")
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
    swp.add_argument("--dry-run", action="store_true",
                     help="check every run's scenario and print the number of runs; run nothing")
    swp.add_argument("--quiet", action="store_true", help="no progress bar")
    swp.set_defaults(func=_cmd_sweep)

    rep = sub.add_parser("report", help="redraw a sweep folder's results.csv and plots",
                         description="Redraw a sweep folder's results.csv, success.png and "
                         "summary.md. With runs missing no robust interval is concluded and "
                         "the exit code is 1.")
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
    rpr.add_argument("--dry-run", action="store_true",
                     help="check every sweep and print the number of runs; run nothing")
    rpr.add_argument("--quiet", action="store_true", help="no progress bar")
    rpr.set_defaults(func=_cmd_reproduce)

    lst = sub.add_parser("list", help="list the scenarios")
    lst.set_defaults(func=_cmd_list)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(join_negative_values(argv))
    try:
        return int(args.func(args))
    except MccError as e:
        print(f"mcc-drake: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mcc-drake: interrupted (an unfinished run writes nothing)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
