"""Sweep results: the table, the plots and the robust intervals (`mcc-drake report DIR`); the
paper's comparisons built on them are studies/reproduce.py (`mcc-drake reproduce`).

From a sweep folder (studies/sweep.py) `write_report` writes:
- `results.csv`: one row per run of the sweep (status ok / fell / stopped / error / missing /
  pruned: left out by an adaptive sweep's stop rule, studies/sweep_spec.py,
  variant, axis values, seed, fall time and reason, simulated and wall time, error message).
- `success.png`: 1-D grid: success rate (over seeds) vs the parameter, one line per variant,
  the robust interval of each variant as a bar under the curves; 2-D grid: a success map per
  variant; no grid: success rate per variant.
- `summary.md`: the robust interval (or outcome) per variant.

Robust interval of a 1-D sweep: the contiguous range of grid values, around the value nearest
0 (the nominal push or error), at which every seed of the variant succeeded (completed without
falling); `fails_below` / `fails_above` are the nearest tested values outside it.
"""

from __future__ import annotations

import csv
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mcc_drake.errors import ConfigError
from mcc_drake.studies.sweep import load_record
from mcc_drake.studies.sweep_spec import PUSH_X, SWEEP_FILE, SweepSpec, adaptive_plan

CSV_COLUMNS = ("run_id", "variant", "seed", "status", "success", "fell", "fall_time_s",
               "fall_reason", "simulated_s", "wall_s", "error")

AXIS_LABELS = {PUSH_X: "push force on the base, x [N] (+ front)",
               "scene_params.wall_height_error": "wall height error [m]",
               "scene_params.block_height_error": "block height error [m]"}


def load_sweep(out_dir: str | Path) -> tuple[SweepSpec, dict, list[dict]]:
    """(spec, manifest, one row per run of the spec, records merged in)."""
    import json

    out_dir = Path(out_dir)
    try:
        manifest = json.loads((out_dir / SWEEP_FILE).read_text())
    except (OSError, ValueError) as e:
        raise ConfigError(f"{out_dir}: not a sweep folder (no readable {SWEEP_FILE}: {e})") \
            from None
    spec = SweepSpec.from_dict(manifest)
    records = {r.run_id: rec for r in spec.runs()
               if (rec := load_record(out_dir, r.run_id)) is not None}
    _, pruned = adaptive_plan(spec, records)
    rows = []
    for r in spec.runs():
        rec = records.get(r.run_id)
        s = (rec or {}).get("summary") or {}
        status = rec["status"] if rec else ("pruned" if r.run_id in pruned else "missing")
        row = {"run_id": r.run_id, "variant": r.variant, "seed": r.seed, "status": status,
               "success": status == "ok", "fell": s.get("fell"),
               "fall_time_s": s.get("fall_time_s"), "fall_reason": s.get("fall_reason"),
               "simulated_s": s.get("simulated_s"), "wall_s": s.get("wall_s"),
               "error": (rec or {}).get("error")}
        for axis, value in zip(spec.axes, r.point, strict=True):
            row[axis.key] = value
        rows.append(row)
    return spec, manifest, rows


@dataclass
class Interval:
    """The robust interval of one variant along a 1-D grid (None: the nominal point fails)."""

    lo: float | None
    hi: float | None
    fails_below: float | None
    fails_above: float | None
    missing: int  # runs without a record (the interval may grow when they are run)
    errors: int

    def text(self, unit: str = "") -> str:
        if self.lo is None:
            return "fails at the nominal value"
        out = f"{_num(self.lo)}..{_num(self.hi)}{unit}"
        ends = [f"fails at {_num(v)}" for v in (self.fails_below, self.fails_above)
                if v is not None]
        if self.fails_below is None:
            ends.insert(0, "no failure below")
        if self.fails_above is None:
            ends.append("no failure above")
        return f"{out} ({', '.join(ends)})"


def _num(v) -> str:
    return f"{v:g}" if isinstance(v, (int, float)) else str(v)


def success_rates(spec: SweepSpec, rows: list[dict]) -> dict[str, dict[tuple, float]]:
    """variant -> grid point -> fraction of seeds that succeeded (nan: none recorded)."""
    keys = [a.key for a in spec.axes]
    out: dict[str, dict[tuple, list]] = {v.name: {} for v in spec.variants}
    for row in rows:
        point = tuple(row[k] for k in keys)
        out[row["variant"]].setdefault(point, [])
        if row["status"] not in ("missing", "pruned"):
            out[row["variant"]][point].append(1.0 if row["success"] else 0.0)
    return {v: {p: (float(np.mean(s)) if s else float("nan")) for p, s in pts.items()}
            for v, pts in out.items()}


def robust_interval(values: list[float], rates: list[float], *, nominal: float = 0.0,
                    missing: int = 0, errors: int = 0) -> Interval:
    """The contiguous range around the value nearest `nominal` with success rate 1."""
    order = np.argsort(values)
    vals = [values[i] for i in order]
    ok = [rates[i] == 1.0 for i in order]
    i0 = int(np.argmin([abs(v - nominal) for v in vals]))
    if not ok[i0]:
        return Interval(None, None, None, None, missing, errors)
    lo = hi = i0
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(vals) - 1 and ok[hi + 1]:
        hi += 1
    return Interval(vals[lo], vals[hi], vals[lo - 1] if lo > 0 else None,
                    vals[hi + 1] if hi < len(vals) - 1 else None, missing, errors)


def intervals(spec: SweepSpec, rows: list[dict]) -> dict[str, Interval]:
    if len(spec.axes) != 1:
        return {}
    rates = success_rates(spec, rows)
    out = {}
    for v in spec.variants:
        vr = [r for r in rows if r["variant"] == v.name]
        pts = {p: x for p, x in rates[v.name].items() if not np.isnan(x)}  # not pruned
        if not pts:
            out[v.name] = Interval(None, None, None, None,
                                   sum(r["status"] == "missing" for r in vr), 0)
            continue
        out[v.name] = robust_interval(
            [p[0] for p in pts], list(pts.values()),
            missing=sum(r["status"] == "missing" for r in vr),
            errors=sum(r["status"] == "error" for r in vr))
    return out


def write_csv(path: Path, spec: SweepSpec, rows: list[dict]) -> None:
    cols = list(CSV_COLUMNS[:2]) + [a.key for a in spec.axes] + list(CSV_COLUMNS[2:])
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in cols})
    tmp.replace(path)


def plot(path: Path, spec: SweepSpec, rows: list[dict], title: str | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rates = success_rates(spec, rows)
    names = [v.name for v in spec.variants]
    title = title or f"{spec.scenario}: success (completed without falling)"
    if len(spec.axes) == 1:
        key = spec.axes[0].key
        ivs = intervals(spec, rows)
        fig, ax = plt.subplots(figsize=(7.5, 4.2))
        for i, name in enumerate(names):
            pts = sorted((p, r) for p, r in rates[name].items() if not np.isnan(r))
            x = [p[0] for p, _ in pts]
            y = [r for _, r in pts]
            line, = ax.plot(x, y, "o-", label=name, alpha=0.85)
            err_x = [row[key] for row in rows if row["variant"] == name
                     and row["status"] == "error"]
            if err_x:
                ax.plot(err_x, [0.5] * len(err_x), "x", color=line.get_color(), ms=9,
                        label=f"{name}: error")
            iv = ivs[name]
            yb = -0.12 - 0.08 * i
            if iv.lo is not None:
                ax.plot([iv.lo, iv.hi], [yb, yb], "-", color=line.get_color(), lw=6,
                        solid_capstyle="butt")
                ax.annotate(f"robust {_num(iv.lo)}..{_num(iv.hi)}", (iv.hi, yb),
                            xytext=(6, -3), textcoords="offset points", fontsize=8,
                            color=line.get_color())
        ax.set_ylim(-0.15 - 0.08 * len(names), 1.1)
        ax.set_yticks([0, 0.5, 1])
        ax.set_xlabel(AXIS_LABELS.get(key, key))
        ax.set_ylabel("success rate over seeds")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="center")
    elif len(spec.axes) == 2:
        a0, a1 = spec.axes
        fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.8), squeeze=False)
        for ax, name in zip(axes[0], names, strict=True):
            m = np.array([[rates[name].get((u, v), np.nan) for u in a0.values]
                          for v in a1.values])
            im = ax.imshow(m, origin="lower", vmin=0, vmax=1, cmap="RdYlGn", aspect="auto",
                           extent=_extent(a0.values, a1.values))
            ax.set_title(name, fontsize=9)
            ax.set_xlabel(AXIS_LABELS.get(a0.key, a0.key))
            ax.set_ylabel(AXIS_LABELS.get(a1.key, a1.key))
        fig.colorbar(im, ax=axes[0].tolist(), label="success rate")
    else:
        fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(names), 3.6))
        y = [rates[name].get((), np.nan) for name in names]
        ax.bar(range(len(names)), np.nan_to_num(y), color=[
            "tab:green" if v == 1 else ("tab:red" if v == 0 else "tab:orange") for v in y])
        ax.set_xticks(range(len(names)), names, rotation=15, fontsize=8)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("success rate over seeds")
    fig.suptitle(title, fontsize=10)
    if len(spec.axes) != 2:
        fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def _extent(xs, ys):
    def edges(v):
        v = list(v)
        d = (v[-1] - v[0]) / max(len(v) - 1, 1) or 1.0
        return v[0] - d / 2, v[-1] + d / 2

    return (*edges(xs), *edges(ys))


def outcome_text(spec: SweepSpec, rows: list[dict], variant: str) -> str:
    """No-grid sweeps: 'balanced' / 'fell at T s (reason)' per seed, summarized."""
    vr = [r for r in rows if r["variant"] == variant]
    parts = []
    for r in vr:
        if r["status"] == "ok":
            parts.append("balanced")
        elif r["status"] == "fell":
            parts.append(f"fell at {r['fall_time_s']:.2f} s ({r['fall_reason']})")
        else:
            parts.append(r["status"] + (f": {r['error']}" if r["error"] else ""))
    uniq = sorted(set(parts), key=parts.index)
    return "; ".join(f"{p}" + (f" (x{parts.count(p)})" if parts.count(p) > 1 else "")
                     for p in uniq)


def write_report(out_dir: str | Path) -> dict:
    """results.csv, success.png, summary.md of a sweep folder; returns the intervals and
    counts (for reproduce)."""
    out_dir = Path(out_dir)
    spec, manifest, rows = load_sweep(out_dir)
    write_csv(out_dir / "results.csv", spec, rows)
    plot(out_dir / "success.png", spec, rows)
    ivs = intervals(spec, rows)
    counts = {s: sum(r["status"] == s for r in rows)
              for s in ("ok", "fell", "stopped", "error", "missing", "pruned")}
    lines = [f"# Sweep of {spec.scenario}", "",
             f"Runs: {len(rows)} ({', '.join(f'{k} {v}' for k, v in counts.items() if v)})", ""]
    if manifest.get("command"):
        lines += ["Command: `" + manifest["command"] + "`", ""]
    lines += ["| variant | result |", "|---|---|"]
    for v in spec.variants:
        missing = sum(r["variant"] == v.name and r["status"] == "missing" for r in rows)
        if missing:  # no conclusion from missing data
            total = sum(r["variant"] == v.name for r in rows)
            text = (f"incomplete: {missing} of {total} runs missing (run the sweep command "
                    "again to finish them)")
        else:
            text = ivs[v.name].text() if v.name in ivs else outcome_text(spec, rows, v.name)
        lines.append(f"| {v.name} | {text} |")
    (out_dir / "summary.md").write_text("\n".join(lines) + "\n")
    return {"spec": spec, "rows": rows, "intervals": ivs, "counts": counts,
            "manifest": manifest, "out_dir": out_dir}


def command_line() -> str:
    """The command that is running, as a user would type it (for the reports' provenance)."""
    return "mcc-drake " + " ".join(shlex.quote(a) for a in sys.argv[1:])
