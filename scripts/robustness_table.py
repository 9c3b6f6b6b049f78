"""The issue-14 robustness table from the sweeps of scripts/robustness_sweep.sh.

Usage: python scripts/robustness_table.py DIR   (DIR holds one sweep folder per fault class)
Prints a markdown table: fault class x tactile feedback on/off x seed -> fell (when) or not,
with the knee's region (confidence, replaced), sheet degraded or not, and the knee normal
force tracking error over the balancing phase.
"""

import json
import sys
from pathlib import Path


def _cell(summary: dict) -> str:
    if summary.get("fell"):
        return f"FELL {summary['fall_time_s']:.2f} s"
    return "ok"


def _knee(summary: dict) -> str:
    k = (summary.get("tactile") or {}).get("left_knee")
    if not k:
        return ""
    err = k.get("normal_force_tracking_error")
    deg = f"degraded {k['degraded_at_s']:.2f} s" if k.get("degraded") else "healthy"
    region = "measured" if k.get("region_replaced") else "planned"
    e = f"{100 * err:.0f} %" if err is not None else "-"
    return f"{region} (conf {k['region_confidence']:.2f}), {deg}, err {e}"


def _err(summary: dict) -> str:
    k = (summary.get("tactile") or {}).get("left_knee") or {}
    err = k.get("normal_force_tracking_error")
    return f"{100 * err:.0f} %" if err is not None else "-"


def main(root: str) -> None:
    rows = []
    for sweep_dir in sorted(p for p in Path(root).iterdir() if (p / "sweep.json").is_file()):
        by = {}
        for rec_path in sorted((sweep_dir / "runs").glob("*.json")):
            rec = json.loads(rec_path.read_text())
            ov = " ".join(rec.get("overrides", []))
            tactile = "tactile_feedback=false" not in ov
            seed = next((o.split("=")[1] for o in rec.get("overrides", [])
                         if o.startswith("sim.seed=")), "0")
            s = rec.get("summary") or {}
            by[(tactile, seed)] = (rec.get("status"), s)
        rows.append((sweep_dir.name, by))
    print("| fault class | seed | tactile on | tactile off | knee with tactile on: region, "
          "sheet, normal-force error | err, tactile off |")
    print("|---|---|---|---|---|---|")
    for name, by in rows:
        for seed in sorted({k[1] for k in by}):
            on, off = by.get((True, seed)), by.get((False, seed))
            on_s = _cell(on[1]) if on and on[0] != "error" else (on[0] if on else "-")
            off_s = _cell(off[1]) if off and off[0] != "error" else (off[0] if off else "-")
            print(f"| {name} | {seed} | {on_s} | {off_s} | {_knee(on[1]) if on else ''} | "
                  f"{_err(off[1]) if off else ''} |")


if __name__ == "__main__":
    main(sys.argv[1])
