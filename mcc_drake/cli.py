"""`mcc-drake`: the command-line entry point.

Exit codes: 0 success, 1 a run that completed but failed its check (e.g. engines disagree),
2 bad usage or bad input (unknown scenario, bad --set value, unwritable output folder).
"""

from __future__ import annotations

import argparse
import sys

from mcc_drake.errors import MccError


def _cmd_models(args: argparse.Namespace) -> int:
    from mcc_drake.models import check

    if args.models_command == "check":
        return check.run_check()
    return check.run_show(args.scene, args.html)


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
