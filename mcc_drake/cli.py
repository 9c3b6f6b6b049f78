"""`mcc-drake`: the command-line entry point.

Exit codes: 0 success, 1 a run that completed but failed its check (the robot fell, engines
disagree) or a report without enough data (missing runs), 2 bad usage or bad input (unknown
scenario, bad --set value, unwritable output folder, an existing run folder without
--overwrite), 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys

from mcc_drake import cli_hardware
from mcc_drake.cli_args import (
    Formatter,
    check_writable_file,
    examples,
    join_negative_values,
    live_meshcat,
    parse_push,
)
from mcc_drake.errors import ConfigError, MccError
from mcc_drake.scenario import BACKENDS, available_scenarios, load_scenario
from mcc_drake.studies import commands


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
    interface_config = cli_hardware.hardware_config(args) if args.hardware else None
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



def _cmd_list(args: argparse.Namespace) -> int:
    names = list(available_scenarios())
    width = max(len(n) for n in names) + 2
    for name in names:
        print(f"{name:{width}s}{load_scenario(name).description}")
    return 0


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
    cli_hardware.add_link_options(run, "with --hardware: local address to bind (default: the "
                                  "address of the interface that routes to the robot, any "
                                  "port)")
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

    cli_hardware.add_parsers(sub)

    commands.add_parsers(sub)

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
