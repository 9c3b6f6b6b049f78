"""Cross-check of the physics backends: one scenario on MuJoCo and on Drake, side by side.

`compare_backends("knee-contact")` runs the scenario once per backend (same controller, same
overrides) and returns one row of metrics per backend; `format_table(rows)` prints them:

- fell / fall time [s] / completed, simulated time and real-time factor;
- knee CoP error [mm]: |measured CoP - desired CoP| of the knee in its contact frame (mean
  and max over the knee's loaded phase, from 1 s after it is first loaded; measured = the
  tactile estimate, desired = the wrench distribution's);
- knee CoP margin [mm]: smallest distance of the measured CoP inside the contact region used
  by the controller (negative: outside), over the same phase;
- knee normal force [N]: mean measured normal force over the last second;
- feet-only ZMP margin [mm]: smallest margin of the feet-only ZMP in the feet's support
  region (negative: outside; with the knee loaded the feet-only ZMP leaves the foot).

From the command line: `mcc-drake compare-backends [SCENARIO] [--set k=v ...] [--out DIR]`
(cli.py calls `compare_backends` and prints `format_table`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mcc_drake.analysis.metrics import cop_from_wrench, polygon_margin

BACKENDS = ("mujoco", "drake")


def _knee_metrics(log: dict, limb: str = "left_knee") -> dict:
    t = log["t"]
    active = log[f"active_{limb}"]
    f_n = -log[f"wrench_measured_{limb}"][:, 5]
    loaded = np.flatnonzero(active & (f_n > 20.0))
    out = {"knee_cop_error_mean_mm": None, "knee_cop_error_max_mm": None,
           "knee_cop_margin_min_mm": None, "knee_normal_force_N": None}
    if loaded.size == 0:
        return out
    phase = np.flatnonzero(active & (t >= t[loaded[0]] + 1.0))
    errors, margins = [], []
    for k in phase:
        cop = log[f"cop_{limb}"][k]
        cop_d = cop_from_wrench(log[f"wrench_desired_{limb}"][k])
        if cop_d is not None and np.all(np.isfinite(cop)):
            errors.append(np.linalg.norm(cop - cop_d))
            region = log[f"region_{limb}"][k]
            if np.all(np.isfinite(region)):
                margins.append(polygon_margin(cop, region))
    last = t >= t[-1] - 1.0
    if errors:
        out["knee_cop_error_mean_mm"] = 1e3 * float(np.mean(errors))
        out["knee_cop_error_max_mm"] = 1e3 * float(np.max(errors))
    if margins:
        out["knee_cop_margin_min_mm"] = 1e3 * float(np.min(margins))
    out["knee_normal_force_N"] = float(np.mean(f_n[last & active])) if (last & active).any() \
        else None
    return out


def backend_row(result) -> dict:
    """One table row from a RunResult."""
    s = result.summary
    feet = s["margins"].get("feet_zmp_min_margin_m")
    row = {
        "backend": s["backend"],
        "fell": s["fell"],
        "fall_time_s": s["fall_time_s"],
        "completed": s["completed"],
        "simulated_s": s["simulated_s"],
        "real_time_factor": s["real_time_factor"],
        "feet_zmp_margin_min_mm": None if feet is None else 1e3 * feet,
    }
    row |= _knee_metrics(result.log)
    return row


def compare_backends(scenario: str = "knee-contact", overrides: list[str] | tuple = (),
                     *, backends=BACKENDS, out_dir: str | Path | None = None) -> list[dict]:
    """Run `scenario` on each backend; rows of metrics (and, with out_dir, each run's
    output folder in out_dir/<backend>/ plus compare_backends.{json,md})."""
    from mcc_drake.run import run_scenario
    from mcc_drake.scenario import load_scenario

    rows = []
    for backend in backends:
        s = load_scenario(scenario, [*overrides, f"sim.backend={backend}"])
        sub = None if out_dir is None else Path(out_dir) / backend
        rows.append(backend_row(run_scenario(s, sub, record_html=sub is not None,
                                             plots=sub is not None)))
    if out_dir is not None:
        Path(out_dir, "compare_backends.json").write_text(json.dumps(rows, indent=2))
        Path(out_dir, "compare_backends.md").write_text(format_table(rows) + "\n")
    return rows


_COLUMNS = (
    ("fell", "fell", "{}"),
    ("fall_time_s", "fall time [s]", "{:.2f}"),
    ("completed", "completed", "{}"),
    ("real_time_factor", "real-time factor", "{:.2f}"),
    ("knee_cop_error_mean_mm", "knee CoP error mean [mm]", "{:.1f}"),
    ("knee_cop_error_max_mm", "knee CoP error max [mm]", "{:.1f}"),
    ("knee_cop_margin_min_mm", "knee CoP margin min [mm]", "{:.1f}"),
    ("knee_normal_force_N", "knee normal force [N]", "{:.0f}"),
    ("feet_zmp_margin_min_mm", "feet-only ZMP margin min [mm]", "{:.1f}"),
)


def format_table(rows: list[dict]) -> str:
    """A Markdown table: one line per metric, one column per backend."""
    head = "| metric | " + " | ".join(r["backend"] for r in rows) + " |"
    lines = [head, "|---|" + "---|" * len(rows)]
    for key, label, fmt in _COLUMNS:
        cells = ["-" if r.get(key) is None else fmt.format(r[key]) for r in rows]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
