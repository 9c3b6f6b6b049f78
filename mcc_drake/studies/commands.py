"""The study commands of `mcc-drake` (the floor above one run): compare, compare-backends,
sweep, report, reproduce."""

from __future__ import annotations

import argparse
import sys

from mcc_drake.scenario import BACKENDS, load_scenario


def _cmd_compare(args: argparse.Namespace) -> int:
    from mcc_drake.studies.compare import ALL_VARIANTS, compare, paper_variants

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
    from mcc_drake.studies.report import command_line, write_report
    from mcc_drake.studies.sweep import execute
    from mcc_drake.studies.sweep_spec import SweepSpec, Variant, parse_compare, parse_grid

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
    from mcc_drake.studies.report import write_report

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
    from mcc_drake.studies.report import command_line
    from mcc_drake.studies.reproduce import reproduce

    out_dir = args.out or ("runs/reproduce-quick" if args.quick else "runs/reproduce")
    if args.dry_run:
        from mcc_drake.studies.reproduce import reproduce_sweeps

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


def _cmd_compare_backends(args: argparse.Namespace) -> int:
    from mcc_drake.studies import cross_check

    if args.dry_run:
        for backend in BACKENDS:
            load_scenario(args.scenario, list(args.set) + [f"sim.backend={backend}"])
        print(f"compare-backends {args.scenario}: valid; would run it on "
              f"{' and '.join(BACKENDS)} (nothing written)")
        return 0
    rows = cross_check.compare_backends(args.scenario, list(args.set), out_dir=args.out)
    print(cross_check.format_table(rows))
    return 1 if any(r["fell"] for r in rows) else 0


def add_parsers(sub) -> None:
    """The compare, compare-backends, sweep, report and reproduce subcommands."""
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
