"""The paper's ablation of one scenario: the same run with and without tactile feedback and with
and without the contact-region update, side by side (`mcc-drake compare SCENARIO`).

Writes into the output folder: `compare.csv` and `compare.md` (one row per variant: fell or
not, when, base pitch change, tactile CoP margin, feet-only ZMP margin, mean tactile normal
force) and `compare_overlay.png` (base pitch and the CoP of the first tactile contact limb of
every variant over time), plus each variant's summary.json / log.npz in a sub-folder.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mcc_drake.scenario import Scenario, load_scenario


@dataclass(frozen=True)
class Variant:
    """One ablation variant: a name and the three switches that make it (scenario keys
    controller.use_tactile, controller.tactile_feedback, controller.region.mode)."""

    name: str
    tactile_feedback: bool
    region_update: str  # controller.region.mode: "off" | "once" | "continuous"
    use_tactile: bool = True

    def overrides(self) -> list[str]:
        return [f"controller.use_tactile={'true' if self.use_tactile else 'false'}",
                f"controller.tactile_feedback={'true' if self.tactile_feedback else 'false'}",
                f"controller.region.mode={self.region_update}"]


#: No tactile data at all (the paper's "without tactile feedback", all three experiments).
NO_TACTILE = Variant("no-tactile", False, "off", use_tactile=False)
#: The paper's sitting variants (section V-B, Fig. 8): no tactile data; tactile feedback with
#: the planned (full-sheet) region; tactile feedback with the region updated from the sheets.
PAPER_VARIANTS: tuple[Variant, ...] = (
    NO_TACTILE,
    Variant("tactile-full-region", True, "off"),
    Variant("tactile-region-update", True, "once"),
)
#: The paper's knee and elbow-wall comparison: without and with tactile data (the latter with
#: the region decided once per contact phase).
TACTILE_VARIANTS: tuple[Variant, ...] = (NO_TACTILE, Variant("tactile", True, "once"))
#: The fourth combination of the two switches (the region update without tactile feedback).
REGION_ONLY = Variant("region-update-no-tactile", False, "once")
ALL_VARIANTS: tuple[Variant, ...] = PAPER_VARIANTS + (REGION_ONLY,)


def paper_variants(scenario_name: str) -> tuple[Variant, ...]:
    """The variants the paper compares for a scenario: the three sitting variants for the
    sitting scene, without / with tactile data for every other scenario."""
    scene = load_scenario(scenario_name).scene
    return PAPER_VARIANTS if scene == "sitting" else TACTILE_VARIANTS


COLUMNS = ("variant", "use_tactile", "tactile_feedback", "region_mode", "fell", "fall_time_s",
           "fall_reason", "simulated_s", "max_pitch_change_deg", "final_pitch_deg",
           "min_tactile_cop_margin_m", "mean_tactile_normal_force_N",
           "final_tactile_normal_force_N", "cop_x_range_m", "final_region_x_m",
           "feet_zmp_min_margin_m")


def _tactile_traces(log, tactile_limbs: tuple[str, ...]) -> dict:
    """Sum of the tactile contacts' measured normal forces over the last second [N]; the
    measured CoP x range [m] and the region used (x range at the end) [m] of the first tactile
    limb, in its contact frame."""
    if not tactile_limbs:
        return {"final_tactile_normal_force_N": None, "cop_x_range_m": None,
                "final_region_x_m": None}
    t = np.asarray(log["t"])
    last = t >= t[-1] - 1.0
    f = -sum(np.asarray(log[f"wrench_measured_{limb}"])[:, 5] for limb in tactile_limbs)
    limb = tactile_limbs[0]
    cop = np.asarray(log[f"cop_{limb}"])[:, 0]
    cop = cop[np.isfinite(cop)]
    region = np.asarray(log[f"region_{limb}"])[-1, :, 0]
    with np.errstate(all="ignore"):
        return {"final_tactile_normal_force_N": float(np.nanmean(f[last])),
                "cop_x_range_m": (f"{cop.min():.3f}..{cop.max():.3f}" if cop.size else None),
                "final_region_x_m": f"{np.nanmin(region):.3f}..{np.nanmax(region):.3f}"}


def _row(variant: Variant, result, tactile_limbs: tuple[str, ...]) -> dict:
    s, log = result.summary, result.log
    pitch = np.rad2deg(np.asarray(log["base_rpy"])[:, 1])
    margins = [s["margins"][limb]["min_cop_margin_m"] for limb in tactile_limbs
               if s["margins"].get(limb, {}).get("min_cop_margin_m") is not None]
    forces = [s["margins"][limb]["mean_normal_force_N"] for limb in tactile_limbs
              if s["margins"].get(limb, {}).get("mean_normal_force_N") is not None]
    return {
        "variant": variant.name,
        "use_tactile": variant.use_tactile,
        "tactile_feedback": variant.tactile_feedback,
        "region_mode": variant.region_update,
        "fell": s["fell"],
        "fall_time_s": s["fall_time_s"],
        "fall_reason": s["fall_reason"] or "",
        "simulated_s": s["simulated_s"],
        "max_pitch_change_deg": float(np.max(np.abs(pitch - pitch[0]))),
        "final_pitch_deg": float(pitch[-1]),
        "min_tactile_cop_margin_m": min(margins) if margins else None,
        "mean_tactile_normal_force_N": float(np.mean(forces)) if forces else None,
        **_tactile_traces(log, tactile_limbs),
        "feet_zmp_min_margin_m": s["margins"]["feet_zmp_min_margin_m"],
    }


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def write_table(rows: list[dict], out_dir: Path, title: str) -> tuple[Path, Path]:
    """compare.csv and compare.md of the rows (COLUMNS order)."""
    csv_path, md_path = out_dir / "compare.csv", out_dir / "compare.md"
    with csv_path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row[k] is None else row[k]) for k in COLUMNS})
    lines = [f"# {title}", "", "| " + " | ".join(COLUMNS) + " |",
             "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_fmt(row[k]) for k in COLUMNS) + " |" for row in rows]
    md_path.write_text("\n".join(lines) + "\n")
    return csv_path, md_path


def plot_overlay(results: list[tuple[Variant, object]], limb: str | None, path: Path) -> Path:
    """Base pitch [deg] and, if `limb`, its measured CoP x in its contact frame with the region
    used (dashed) for every variant over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = 2 if limb else 1
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(8, 2.8 * n), squeeze=False)
    axes = axes[:, 0]
    for i, (variant, result) in enumerate(results):
        log = result.log
        color = f"C{i}"
        t = np.asarray(log["t"])
        axes[0].plot(t, np.rad2deg(np.asarray(log["base_rpy"])[:, 1]), color=color, lw=1.0,
                     label=variant.name + (" (fell)" if result.summary["fell"] else ""))
        if limb:
            cop = np.asarray(log[f"cop_{limb}"])[:, 0]
            region = np.asarray(log[f"region_{limb}"])[:, :, 0]
            axes[1].plot(t, cop, color=color, lw=1.0)
            with np.errstate(all="ignore"):
                axes[1].plot(t, np.nanmin(region, axis=1), color=color, lw=0.8, ls="--")
                axes[1].plot(t, np.nanmax(region, axis=1), color=color, lw=0.8, ls="--")
    axes[0].set_ylabel("base pitch [deg]")
    axes[0].legend(fontsize=8, loc="best")
    axes[0].grid(alpha=0.3)
    if limb:
        axes[1].set_ylabel(f"CoP x {limb} [m]")
        axes[1].set_title("measured CoP (solid) and contact region used (dashed), contact frame",
                          fontsize=9)
        axes[1].grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def compare(
    scenario_name: str,
    out_dir: str | Path,
    overrides: list[str] | tuple[str, ...] = (),
    variants: tuple[Variant, ...] | None = None,
    *,
    progress=None,
) -> list[dict]:
    """Run every variant of `scenario_name` (with `overrides` applied to each), write the
    table and the overlay plot into out_dir; return the table rows. variants: default the
    paper's for the scenario (paper_variants)."""
    from mcc_drake.run import prepare_out_dir, run_scenario

    out = prepare_out_dir(out_dir)
    variants = paper_variants(scenario_name) if variants is None else variants
    results, rows = [], []
    tactile_limbs: tuple[str, ...] = ()
    for variant in variants:
        scenario: Scenario = load_scenario(scenario_name, list(overrides) + variant.overrides())
        if progress is not None:
            progress(f"running {scenario.name} [{variant.name}] ...")
        result = run_scenario(scenario, prepare_out_dir(out / variant.name), record_html=False,
                              plots=False)
        tactile_limbs = tuple(limb for limb in result.summary["margins"]
                              if limb != "feet_zmp_min_margin_m")
        results.append((variant, result))
        rows.append(_row(variant, result, tactile_limbs))
    write_table(rows, out, f"{scenario_name}: ablation of tactile feedback and region update")
    plot_overlay(results, tactile_limbs[0] if tactile_limbs else None,
                 out / "compare_overlay.png")
    return rows
