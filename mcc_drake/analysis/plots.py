"""Figures of a run from its log (log_format.py), as PNG files (matplotlib, Agg backend).

Each function takes the log dict, writes one PNG and returns its path. None of them raises on
NaN samples (non-contact phases) or on a missing limb: the panel shows a note instead.
The figures follow the paper: Fig. 6 (feet-only ZMP vs the feet support region), Fig. 7 (CoP
at the knee vs the contact region), Fig. 8 top (base pitch). With `phases` (the motion's
phases, analysis/phases.py) every time axis marks them: settling grey, swings cyan, lift-offs
violet, the final balancing green, touch-downs as dashed red lines named by limb, pushes gold.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mcc_drake.analysis.log_format import limb_key, limbs_of  # noqa: E402

#: Distance [m] from the support-region edge below which the feet ZMP is marked as "near".
NEAR_EDGE_MARGIN = 0.01
_PUSH_COLOR = "gold"


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _note(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")


def _shade_pushes(ax, push_times) -> None:
    """Shade each (start, end) [s] push interval yellow."""
    for i, (t0, t1) in enumerate(push_times or []):
        ax.axvspan(t0, t1, color=_PUSH_COLOR, alpha=0.3, lw=0, label="push" if i == 0 else None)


_PHASE_STYLE = {"settling": ("0.5", 0.12), "swing": ("tab:cyan", 0.15),
                "lift-off": ("tab:purple", 0.10), "balancing": ("tab:green", 0.10)}


def _shade_phases(ax, phases, names: bool = True) -> None:
    """Mark the motion's phases on a time axis (module docstring); pushes are left to
    _shade_pushes. names: write each touch-down's limb at the top of the axis."""
    seen = set()
    for p in phases or []:
        kind = p["kind"]
        label = None if kind in seen else kind
        seen.add(kind)
        if kind in _PHASE_STYLE:
            color, alpha = _PHASE_STYLE[kind]
            ax.axvspan(p["start_s"], p["end_s"], color=color, alpha=alpha, lw=0, label=label)
        elif kind == "touch-down":
            ax.axvline(p["start_s"], color="tab:red", ls="--", lw=0.9, label=label)
            if names:
                ax.text(p["start_s"], 0.98, " " + p["label"].replace(" touch-down", ""),
                        transform=ax.get_xaxis_transform(), fontsize=6, va="top",
                        color="tab:red")


def push_intervals(log) -> list[tuple[float, float]]:
    """(start, end) [s] of every interval with a non-zero push force in the log."""
    if "push_force_W" not in log:
        return []
    t = np.asarray(log["t"])
    on = np.linalg.norm(np.nan_to_num(log["push_force_W"]), axis=1) > 1e-9
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
    return [
        (float(t[a]), float(t[min(b, len(t) - 1)]))
        for a, b in zip(edges[::2], edges[1::2], strict=True)
    ]


def _nan_bounds(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise min and max ignoring NaN (all-NaN rows give NaN, silently)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmin(values, axis=1), np.nanmax(values, axis=1)


def _masked(values: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    out = np.array(values, dtype=float)
    if mask is not None:
        out[~np.asarray(mask, dtype=bool)] = np.nan
    return out


def plot_cop_vs_region(log, limb: str, path: str | Path, push_times=None,
                       phases=None) -> Path:
    """Paper Fig. 7: CoP x and y of `limb` in its contact frame vs the bounds of the contact
    region the controller uses (and the planned one, dashed), push periods shaded yellow.
    `push_times`: list of (start, end) [s]; None = taken from the log's push force."""
    if push_times is None:
        push_times = push_intervals(log)
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    t = np.asarray(log["t"])
    if limb not in limbs_of(log) or limb_key("cop_", limb) not in log:
        for ax in axes:
            _note(ax, f"no contact data for {limb}")
        axes[0].set_title(f"CoP vs contact region: {limb}")
        return _save(fig, path)
    active = log.get(limb_key("active_", limb))
    cop = _masked(log[limb_key("cop_", limb)], active)
    region = _masked(log[limb_key("region_", limb)].reshape(len(t), -1), active).reshape(-1, 4, 2)
    planned = log.get(limb_key("region_planned_", limb))
    for i, (ax, axis) in enumerate(zip(axes, "xy", strict=True)):
        _shade_pushes(ax, push_times)
        _shade_phases(ax, phases, names=i == 0)
        ax.plot(t, cop[:, i] * 1e3, "k", lw=1.2, label="CoP (measured)")
        lo, hi = _nan_bounds(region[:, :, i])
        ax.plot(t, lo * 1e3, "b", lw=1.0, label="region (used)")
        ax.plot(t, hi * 1e3, "b", lw=1.0)
        if planned is not None:
            p = _masked(planned.reshape(len(t), -1), active).reshape(-1, 4, 2)
            p_lo, p_hi = _nan_bounds(p[:, :, i])
            ax.plot(t, p_lo * 1e3, "b--", lw=0.8, label="region (planned)")
            ax.plot(t, p_hi * 1e3, "b--", lw=0.8)
        ax.set_ylabel(f"CoP {axis} [mm]")
        ax.grid(alpha=0.3)
        if np.all(np.isnan(cop[:, i])):
            _note(ax, f"{limb} never in contact")
    axes[0].set_title(f"CoP vs contact region: {limb} (contact frame)")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("t [s]")
    return _save(fig, path)


def plot_force_tracking(log, path: str | Path, phases=None) -> Path:
    """Measured vs desired normal force of every contact limb (pressing force = -f_z in the
    contact frame, positive), and its measured CoP (x, y)."""
    limbs = [lb for lb in limbs_of(log) if limb_key("wrench_measured_", lb) in log]
    t = np.asarray(log["t"])
    fig, axes = plt.subplots(
        max(len(limbs), 1), 2, figsize=(10, 2.4 * max(len(limbs), 1)), squeeze=False
    )
    if not limbs:
        for ax in axes[0]:
            _note(ax, "no contact limbs in the log")
        return _save(fig, path)
    for row, limb in zip(axes, limbs, strict=True):
        for ax in row:
            _shade_phases(ax, phases, names=limb == limbs[0])
        f_meas = -np.asarray(log[limb_key("wrench_measured_", limb)], dtype=float)[:, 5]
        row[0].plot(t, f_meas, "k", lw=1.0, label="measured")
        if limb_key("wrench_desired_", limb) in log:
            f_des = -np.asarray(log[limb_key("wrench_desired_", limb)], dtype=float)[:, 5]
            row[0].plot(t, f_des, "r--", lw=1.0, label="desired")
        row[0].set_ylabel(f"{limb}\nnormal force [N]", fontsize=8)
        row[0].grid(alpha=0.3)
        row[0].legend(loc="upper right", fontsize=7)
        cop = log.get(limb_key("cop_", limb))
        if cop is None or np.all(np.isnan(cop)):
            _note(row[1], f"no CoP for {limb}")
        else:
            row[1].plot(t, cop[:, 0] * 1e3, lw=1.0, label="x")
            row[1].plot(t, cop[:, 1] * 1e3, lw=1.0, label="y")
            row[1].legend(loc="upper right", fontsize=7)
        row[1].set_ylabel("CoP [mm]", fontsize=8)
        row[1].grid(alpha=0.3)
    axes[0, 0].set_title("contact force tracking")
    axes[0, 1].set_title("measured CoP (contact frame)")
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    return _save(fig, path)


def _support_bounds(log) -> tuple[np.ndarray, np.ndarray]:
    """(T, 2) lower and upper (x, y) bounds of the active feet's sole corners [m] (the
    bounding box of the support polygon; NaN when no foot is active)."""
    corners = np.array(log["foot_support_W"], dtype=float)  # (T, 2, 4, 2)
    active = np.asarray(log["foot_active"], dtype=bool)
    corners[~active] = np.nan
    flat = corners.reshape(len(corners), -1, 2)
    return _nan_bounds(flat)


def plot_feet_zmp(log, path: str | Path, push_times=None, phases=None) -> Path:
    """Paper Fig. 6: feet-only ZMP x and y vs the feet support region (bounds of the active
    soles) over time; samples within NEAR_EDGE_MARGIN of an edge are marked."""
    if push_times is None:
        push_times = push_intervals(log)
    t = np.asarray(log["t"])
    zmp = np.asarray(log["feet_zmp"], dtype=float)
    lo, hi = _support_bounds(log)
    with np.errstate(invalid="ignore"):
        near = np.any((zmp - lo < NEAR_EDGE_MARGIN) | (hi - zmp < NEAR_EDGE_MARGIN), axis=1)
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    for i, (ax, axis) in enumerate(zip(axes, "xy", strict=True)):
        _shade_pushes(ax, push_times)
        _shade_phases(ax, phases, names=i == 0)
        ax.fill_between(
            t, lo[:, i], hi[:, i], color="tab:blue", alpha=0.15, lw=0, label="support region"
        )
        ax.plot(t, zmp[:, i], "k", lw=1.0, label="feet-only ZMP")
        ax.plot(
            t[near], zmp[near, i], "r.", ms=3, label=f"< {NEAR_EDGE_MARGIN * 1e3:.0f} mm to edge"
        )
        ax.set_ylabel(f"{axis} [m]")
        ax.grid(alpha=0.3)
        if np.all(np.isnan(zmp[:, i])):
            _note(ax, "feet-only ZMP undefined")
    axes[0].set_title("feet-only ZMP vs feet support region (world)")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("t [s]")
    return _save(fig, path)


def plot_base_pitch(log, path: str | Path, push_times=None, phases=None) -> Path:
    """Paper Fig. 8 top: base pitch [deg] over time (ground truth), push periods shaded."""
    if push_times is None:
        push_times = push_intervals(log)
    t = np.asarray(log["t"])
    fig, ax = plt.subplots(figsize=(8, 3))
    _shade_pushes(ax, push_times)
    _shade_phases(ax, phases)
    ax.plot(
        t, np.rad2deg(np.asarray(log["base_rpy"], dtype=float)[:, 1]), "k", lw=1.0, label="pitch"
    )
    ax.set_xlabel("t [s]")
    ax.set_ylabel("base pitch [deg]")
    ax.set_title("base pitch (ground truth)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def plot_all(log, out_dir: str | Path, push_times=None, phases=None) -> list[Path]:
    """Every figure of a run into `out_dir`: feet_zmp.png, force_tracking.png, base_pitch.png
    and cop_<limb>.png for each non-foot contact limb, the motion's phases marked. Returns
    the paths."""
    out = Path(out_dir)
    paths = [
        plot_feet_zmp(log, out / "feet_zmp.png", push_times, phases),
        plot_force_tracking(log, out / "force_tracking.png", phases),
        plot_base_pitch(log, out / "base_pitch.png", push_times, phases),
    ]
    for limb in limbs_of(log):
        if not limb.endswith("_foot"):
            paths.append(plot_cop_vs_region(log, limb, out / f"cop_{limb}.png", push_times,
                                            phases))
    return paths
