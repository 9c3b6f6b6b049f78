"""The table of scripts/sitting_push_sweep.sh: one row per run of the sitting push sweep.

Usage: python scripts/sitting_push_table.py OUT_DIR
(OUT_DIR/<scenario>/F<force>@<start>/, or F<force>@<start>_T<duration>/ for a longer run)

Per run, from summary.json and log.npz: fell and when; over 3 s < t < end of the run (the fall
time for a fallen run) the measured thigh CoP x (both thighs, contact frame, along the thigh)
and the desired one (-M_y / F_z of the distribution QP's wrench); the base pitch extremes; the
x extent of the contact region the controller used (right, left thigh, at the push); and the first
time a thigh sheet was judged degraded by the sheet health check.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

from mcc_drake.models.jvrc1 import load_pinocchio

THIGHS = ("right_thigh", "left_thigh")


def _thigh_pitch(q: np.ndarray) -> np.ndarray:
    """Pitch [deg] in W of the right thigh's contact frame (x along the thigh) per sample of q:
    the seat board's tilt while the thigh lies flat on it (the board's state is not logged)."""
    model, data = load_pinocchio()
    frame = model.getFrameId("right_thigh")
    pitch = np.empty(len(q))
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        R = data.oMf[frame].rotation
        pitch[k] = np.degrees(np.arctan2(-R[2, 0], R[0, 0]))
    return pitch


def _row(run: Path) -> dict:
    summary = json.loads((run / "summary.json").read_text())
    log = np.load(run / "log.npz")
    t = log["t"]
    end = summary["fall_time_s"] if summary["fell"] else t[-1]
    window = (t > 3.0) & (t <= end)
    push = summary["pushes"][0]
    cop = np.concatenate([log[f"cop_{limb}"][window, 0] for limb in THIGHS])
    desired = []
    for limb in THIGHS:
        w = log[f"wrench_desired_{limb}"][window]
        fz = w[:, 5]
        loaded = np.abs(fz) > 20.0
        desired.append(-w[loaded, 1] / fz[loaded])
    desired = np.concatenate(desired)
    pitch = np.degrees(log["base_rpy"][window, 1])
    thigh_pitch = _thigh_pitch(log["q"][window][::20])  # every 0.1 s
    at_push = np.searchsorted(t, push["start_s"])
    regions = [log[f"region_{limb}"][at_push, :, 0] for limb in THIGHS]
    degraded = []
    for limb in THIGHS:
        key = f"sheet_health_{limb}"
        if key in log.files:
            bad = np.flatnonzero(log[key][:, 1] > 0.5)
            if bad.size:
                degraded.append(t[bad[0]])
    return {
        "scenario": run.parent.name,
        "force": push["force_N"][0],
        "start": push["start_s"],
        "window": float(run.name.split("_T")[1]) if "_T" in run.name else None,
        "fell": summary["fall_time_s"] if summary["fell"] else None,
        "cop": (np.nanmin(cop), np.nanmax(cop)),
        "cop_desired": (np.min(desired), np.max(desired)) if desired.size else (np.nan, np.nan),
        "pitch": (pitch.min(), pitch.max()),
        "thigh_pitch": (thigh_pitch.min(), thigh_pitch.max()),
        # a completed run whose board still creeps is a slow fall, not a rest
        "drift": None if summary["fell"] else thigh_pitch[-1] - thigh_pitch[-101],
        "region": [(x.min(), x.max()) for x in regions],
        "degraded": min(degraded) if degraded else None,
        "use_tactile": summary["options"].get("use_tactile", True),
    }


def main(out: str) -> None:
    runs = sorted(p.parent for p in Path(out).glob("*/F*@*/summary.json"))
    rows = [_row(r) for r in runs]
    rows.sort(key=lambda r: (r["scenario"], r["window"] or 0.0, r["start"], -r["force"]))
    print("| variant | push [N] @ start [s] | result | thigh CoP x [m] | desired CoP x [m] "
          "| base pitch [deg] | thigh pitch [deg] | its last 10 s [deg] | region x R, L [m] "
          "| sheet degraded at [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        result = f"fell {r['fell']:.1f} s" if r["fell"] is not None else "seated"
        if r["window"] is not None:
            result += f" ({r['window']:.0f} s run)"
        degraded = f"{r['degraded']:.2f}" if r["degraded"] is not None else "-"
        if not r["use_tactile"]:
            degraded = "(sheets unused)"
        drift = f"{r['drift']:+.2f}" if r["drift"] is not None else "-"
        region = ", ".join(f"{lo:+.3f}..{hi:+.3f}" for lo, hi in r["region"])
        print(f"| {r['scenario']} | {r['force']:.0f} @ {r['start']:.1f} | {result} "
              f"| {r['cop'][0]:+.3f}..{r['cop'][1]:+.3f} "
              f"| {r['cop_desired'][0]:+.3f}..{r['cop_desired'][1]:+.3f} "
              f"| {r['pitch'][0]:+.1f}..{r['pitch'][1]:+.1f} "
              f"| {r['thigh_pitch'][0]:+.1f}..{r['thigh_pitch'][1]:+.1f} | {drift} "
              f"| {region} | {degraded} |")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python scripts/sitting_push_table.py OUT_DIR")
    main(sys.argv[1])
