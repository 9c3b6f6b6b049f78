"""The paper's comparisons as one reproducible report (`mcc-drake reproduce`, docs/results.md):
the three experiments' sweeps (quick: coarse grids, one seed per value; full: fine grids walked
outward from the nominal value, 3 seeds), run by studies/sweep.py, each reported by
studies/report.py, and written as one document with the paper's ranges beside the measured
ones and, where tactile data does worse than none, what the logs show (studies/regressions.py).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from mcc_drake.studies.regressions import tactile_regressions
from mcc_drake.studies.report import _num, outcome_text, write_report
from mcc_drake.studies.sweep import execute, versions
from mcc_drake.studies.sweep_spec import PUSH_X, Axis, SweepSpec, Variant

#: The knee and elbow-wall comparison of the paper: with tactile data (tactile feedback and
#: the scenario's region update) and without any (controller.use_tactile=false, CLI
#: --no-tactile: no tactile feedback, no region update, no sheet touch-down detection).
TACTILE = (Variant("with tactile feedback", ("controller.use_tactile=true",
                                             "controller.tactile_feedback=true")),
           Variant("without tactile feedback", ("controller.use_tactile=false",)))
SITTING = (Variant("no tactile feedback", ("controller.use_tactile=false",)),
           Variant("tactile, full sheet as region", ("controller.tactile_feedback=true",
                                                     "controller.region.mode=off")),
           Variant("tactile, region updated", ("controller.tactile_feedback=true",
                                               "controller.region.mode=once")))

LABELS = {"knee-push": "(B) knee on a block, push [N]", "sitting": "(C) sitting",
          "elbow-wall-height": "(A) elbow on a wall, height error [m]"}

#: METHOD.md §10: what the paper reports, per sweep and variant.
PAPER = {
    "knee-push": {"with tactile feedback": "-100..70 N",
                  "without tactile feedback": "-90..40 N"},
    "elbow-wall-height": {"with tactile feedback": "-0.03..0.04 m",
                          "without tactile feedback": "-0.02..0.04 m"},
    "sitting": {"no tactile feedback": "falls backward",
                "tactile, full sheet as region": "falls",
                "tactile, region updated": "keeps its balance"},
}


#: The full grids stop walking a direction after this many consecutive values at which no
#: seed succeeded (a failure 2 steps beyond the robust limit is final in every sweep run so far).
FULL_STOP_AFTER = 2
#: While an experiment is swept, its progress is written into the document after a wave of
#: runs at most this often [s] (a wave of the full grids takes minutes).
PROGRESS_DOC_PERIOD = 60.0


def reproduce_sweeps(quick: bool) -> dict[str, tuple[str, SweepSpec]]:
    """name -> (what it reproduces, the sweep). Full: push every 10 N, wall height error every
    0.01 m, 3 noise seeds (sim.seed) per value and variant, each grid walked outward from 0
    per variant and direction until FULL_STOP_AFTER consecutive values with 0/3 successes
    (studies/sweep_spec.py; the grid ends are caps). Quick: coarse grids, one seed, every value."""
    if quick:
        push = tuple(range(-160, 161, 20))
        height = (-0.12, -0.09, -0.06, -0.03, 0.0, 0.03, 0.06, 0.09)
        seeds, stop = 1, 0
    else:
        push = tuple(range(-150, 151, 10))
        height = tuple(round(-0.14 + 0.01 * i, 10) for i in range(24))  # -0.14..0.09
        seeds, stop = 3, FULL_STOP_AFTER
    return {
        "knee-push": ("(B) knee on a block: 1 s front/back push on the base at the balancing "
                      "phase, with and without tactile feedback",
                      SweepSpec("knee-contact", [Axis(PUSH_X, push)], list(TACTILE),
                                seeds=seeds, stop_after_failures=stop)),
        "sitting": ("(C) sitting on the hinged seat board: the three variants",
                    SweepSpec("sitting", [], list(SITTING), seeds=seeds)),
        "elbow-wall-height": ("(A) elbow on the 45-degree wall, wall height error, with and "
                              "without tactile feedback",
                              SweepSpec("elbow-wall",
                                        [Axis("scene_params.wall_height_error", height)],
                                        list(TACTILE), seeds=seeds,
                                        stop_after_failures=stop)),
    }


def reproduce(out_dir: str | Path, *, quick: bool, doc_path: str | Path, scheduler=None,
              workers=None, progress=True, command: str | None = None, client=None,
              runner=None) -> Path:
    """Run the paper's three comparisons (resumable, like any sweep) and write doc_path (the
    results document) with its plots in <doc folder>/results/. `client` / `runner`: an
    existing dask client and a replacement for the simulation (tests)."""
    import contextlib
    import time

    from mcc_drake.studies.sweep import dask_client, simulate

    out_dir = Path(out_dir)
    sweeps = reproduce_sweeps(quick)
    for _, spec in sweeps.values():
        spec.validate()
    t0 = time.perf_counter()
    ran = 0
    with contextlib.ExitStack() as stack:
        if client is None:
            client = stack.enter_context(dask_client(scheduler, workers))
        n_workers = len(client.scheduler_info().get("workers", {}))
        doc_path = Path(doc_path)
        fig_dir = doc_path.parent / "results"
        fig_dir.mkdir(parents=True, exist_ok=True)
        reports = {}
        # The document is rewritten after each experiment (the ones not run yet say so), so
        # a long full reproduce leaves a valid partial document at every stage.
        last_write = [time.perf_counter()]

        def write_doc(name, in_progress):
            if in_progress and time.perf_counter() - last_write[0] < PROGRESS_DOC_PERIOD:
                return
            last_write[0] = time.perf_counter()
            reports[name] = write_report(out_dir / name)
            shutil.copyfile(out_dir / name / "success.png", fig_dir / f"{name}.png")
            doc_path.write_text(results_markdown(
                sweeps, reports, quick=quick, command=command,
                elapsed_s=time.perf_counter() - t0, n_workers=n_workers,
                ran=None if in_progress else ran,
                out_dir=out_dir, fig_rel=f"{fig_dir.name}", in_progress=in_progress))

        for name, (_, spec) in sweeps.items():
            out = execute(spec, out_dir / name, client=client, progress=progress,
                          command=command, validate=False, runner=runner or simulate,
                          on_wave=lambda name=name: write_doc(name, name))
            ran += out.ran
            if out.interrupted:
                raise KeyboardInterrupt
            write_doc(name, None)
    return doc_path


def _measured(name: str, rep: dict, variant: str) -> str:
    if rep["intervals"]:
        unit = " N" if name == "knee-push" else " m"
        return rep["intervals"][variant].text(unit)
    return outcome_text(rep["spec"], rep["rows"], variant)


def _falls(spec: SweepSpec, rows: list[dict]) -> list[str]:
    """Markdown table of the runs that fell: variant, grid values, seed (if several), when
    and why."""
    fell = [r for r in rows if r["status"] == "fell"]
    if not fell:
        return []
    cols = [a.key for a in spec.axes] + (["seed"] if spec.seeds > 1 else [])
    lines = ["| fell: variant | " + "".join(f"`{c}` | " for c in cols) + "t [s] | reason |",
             "|---" * (len(cols) + 3) + "|"]
    for r in fell:
        t = r.get("fall_time_s")
        lines.append(f"| {r['variant']} | " + "".join(f"{_num(r[c])} | " for c in cols)
                     + f"{'' if t is None else _num(round(t, 2))} | "
                     f"{r.get('fall_reason') or ''} |")
    return lines + [""]


def results_markdown(sweeps, reports, *, quick, command, elapsed_s, n_workers, out_dir,
                     fig_rel, ran=None, in_progress: str | None = None) -> str:
    """The results document; `in_progress`: the experiment still being swept (its numbers
    are those of the runs done so far), the ones after it not run yet."""
    v = versions()
    total = sum(sum(r["status"] not in ("pruned", "missing") for r in rep["rows"])
                for rep in reports.values())
    busy = sum(r["wall_s"] or 0.0 for rep in reports.values() for r in rep["rows"])
    pending = [LABELS[name] for name in sweeps if name not in reports]
    if in_progress:
        pending.insert(0, f"{LABELS[in_progress]} (in progress: the values shown are the "
                          "runs done so far; the walk outward has not reached its stops)")
    adaptive = {spec.stop_after_failures for _, spec in sweeps.values() if spec.axes}
    stop = max(adaptive) if adaptive else 0
    lines = [
        "# Results: the paper's comparisons, reproduced",
        "",
        "Generated by `mcc-drake reproduce` (mcc_drake/studies/report.py); do not edit by "
        "hand. Success = the run completed without falling (fall criteria of "
        "mcc_drake/analysis/metrics.py: base tilt, base height, an unplanned contact). "
        "A robust interval is the contiguous range of tested values around 0 at which every "
        "run succeeded; 'fails at' are the nearest tested values outside it, so the true limit "
        "lies between. The paper's values are from METHOD.md §10 (MuJoCo, JVRC1).",
        "",
        f"Code: commit {v.get('git_commit', '?')}.",
        "",
        f"Grid: {'quick (coarse, 1 seed, every value)' if quick else 'full'}; "
        + (f"adaptive: per variant the grid is walked outward from 0 in each direction and a "
           f"direction stops after {stop} consecutive values at which no seed succeeded "
           "(the values beyond are not run: 'pruned'; an isolated success farther out would "
           "be missed, the robust interval and its nearest failures are not affected); "
           if stop else "")
        + f"{total} runs, whose "
        f"simulations take {busy / 60:.1f} min of one core in total; "
        + (f"this invocation ran {total if ran is None else ran} of them on {n_workers} dask "
           f"worker(s) in {elapsed_s / 60:.1f} min (runs already on disk are not re-run)."
           if ran != 0 else "all were already on disk (this invocation redrew the report)."),
        "",
        "| experiment | variant | measured here | paper |",
        "|---|---|---|---|",
    ]
    for name, (_what, spec) in sweeps.items():
        rep = reports.get(name)
        for var in spec.variants:
            if rep is None:
                lines.append(f"| {LABELS[name]} | {var.name} | not run yet | "
                             f"{PAPER[name].get(var.name, '')} |")
                continue
            lines.append(f"| {LABELS[name]} | {var.name} | {_measured(name, rep, var.name)}"
                         f" | {PAPER[name].get(var.name, '')} |")
    lines.append("")
    if pending:
        lines += [f"**Partial document**: not finished: {'; '.join(pending)} (the reproduce "
                  "command was still running or was interrupted; run it again to finish).", ""]
    for name, (what, spec) in sweeps.items():
        if name not in reports:
            continue
        rep = reports[name]
        c = rep["counts"]
        axes = ", ".join(f"`{a.key}` in {{{', '.join(_num(x) for x in a.values)}}}"
                         for a in spec.axes) or "no grid"
        lines += [f"## {what}", "",
                  f"Scenario `{spec.scenario}`; {axes}; variants: "
                  + "; ".join(f"{x.name} (`{' '.join(x.overrides)}`)" for x in spec.variants)
                  + f"; seeds: {spec.seeds}; code at commit "
                  f"{(rep['manifest'].get('versions') or {}).get('git_commit', '?')} when "
                  "this sweep (re)started.",
                  "",
                  "Runs: " + ", ".join(f"{k} {n}" for k, n in c.items() if n) + ".", ""]
        lines += _falls(spec, rep["rows"])
        lines += tactile_regressions(spec, rep["rows"], rep.get("out_dir"))
        lines += [f"![{name}]({fig_rel}/{name}.png)", ""]
    lines += ["## How to reproduce", "",
              "    " + (command or "mcc-drake reproduce" + (" --quick" if quick else "")), "",
              f"Run folders: `{out_dir}/<experiment>/` (sweep.json, runs/*.json, results.csv, "
              "success.png, summary.md); `mcc-drake report DIR` redraws one.", "",
              "Versions: " + ", ".join(f"{k} {val}" for k, val in v.items()), ""]
    return "\n".join(lines)
