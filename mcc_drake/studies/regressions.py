"""Where tactile data makes a sweep worse, and what the logs of those runs say.

For a 1-D sweep comparing "with tactile feedback" and "without tactile feedback"
(studies/report.py TACTILE), `tactile_regressions` lists every grid value at which the variant
with tactile data succeeds in fewer seeds than the one without, and for each failed run with
tactile data the evidence its record holds (runs/<run_id>.json summary): when and why it fell,
the touch-downs that were not on time (early, late, still waiting), and the smallest CoP margin
and mean normal force of each tactile contact, beside the same numbers of the run without
tactile data at the same value and seed. This is the "cause from the logs" of docs/results.md:
measured facts, no interpretation.
"""

from __future__ import annotations

from pathlib import Path

from mcc_drake.studies.sweep import load_record
from mcc_drake.studies.sweep_spec import SweepSpec

WITH, WITHOUT = "with tactile feedback", "without tactile feedback"


def _rate(rows: list[dict]) -> float | None:
    done = [r for r in rows if r["status"] not in ("missing", "pruned")]  # pruned: not run
    return sum(r["success"] for r in done) / len(done) if done else None


def _fmt(value, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def _tactile(summary: dict) -> str:
    margins = summary.get("margins") or {}
    parts = []
    for limb, m in margins.items():
        if isinstance(m, dict):
            parts.append(f"{limb} CoP margin {_fmt(m.get('min_cop_margin_m'))} m, "
                         f"mean {_fmt(m.get('mean_normal_force_N'))} N")
    return "; ".join(parts) or "-"


def _touch_downs(summary: dict) -> str:
    odd = [d for d in summary.get("touch_downs") or [] if d["kind"] not in ("on time", "nominal")]
    if not odd:
        return "all on time"
    return "; ".join(
        f"{d['limb']}#{d['command']} {d['kind']}"
        + (f" {d['detected_s'] - d['planned_s']:+.2f} s" if d["detected_s"] is not None else "")
        for d in odd)


def regression_points(spec: SweepSpec, rows: list[dict]) -> list[tuple]:
    """Grid points (1-D) where WITH succeeds in fewer seeds than WITHOUT."""
    names = {v.name for v in spec.variants}
    if len(spec.axes) != 1 or not {WITH, WITHOUT} <= names:
        return []
    key = spec.axes[0].key
    out = []
    for value in spec.axes[0].values:
        at = [r for r in rows if r[key] == value]
        r_with = _rate([r for r in at if r["variant"] == WITH])
        r_without = _rate([r for r in at if r["variant"] == WITHOUT])
        if r_with is not None and r_without is not None and r_with < r_without:
            out.append((value, r_with, r_without))
    return out


def tactile_regressions(spec: SweepSpec, rows: list[dict], out_dir: str | Path | None
                        ) -> list[str]:
    """Markdown lines (empty when tactile data never does worse): one table row per failed
    run with tactile data at a regression point, with the evidence from the run records."""
    points = regression_points(spec, rows)
    if not points:
        return []
    key = spec.axes[0].key
    lines = [f"Where tactile data does worse ({len(points)} value(s) of `{key}`), from the "
             "run records:", "",
             "| value | seed | success with / without | with tactile: fell at, why | "
             "touch-downs not on time | tactile contacts, with | tactile contacts, without |",
             "|---|---|---|---|---|---|---|"]
    for value, r_with, r_without in points:
        at = [r for r in rows if r[key] == value]
        for r in (r for r in at if r["variant"] == WITH and r["status"] == "fell"):
            twin = next((x for x in at if x["variant"] == WITHOUT and x["seed"] == r["seed"]),
                        None)
            s = ((load_record(Path(out_dir), r["run_id"]) or {}).get("summary") or {}) \
                if out_dir is not None else {}
            s0 = ((load_record(Path(out_dir), twin["run_id"]) or {}).get("summary") or {}) \
                if (out_dir is not None and twin) else {}
            lines.append(
                f"| {value:g} | {r['seed']} | {r_with:.2f} / {r_without:.2f} | "
                f"{_fmt(r.get('fall_time_s'), 4)} s, {r.get('fall_reason') or ''} | "
                f"{_touch_downs(s)} | {_tactile(s)} | {_tactile(s0)} |")
    return lines + [""]
