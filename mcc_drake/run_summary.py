"""A run's summary quantities and its printed form: the feet-only ZMP and the support corners
from the log, the margins with the time and motion phase of each minimum, and the small table
`mcc-drake run` prints (units, millimetres, what a negative margin means, for a fallen run
when, why and where it fell)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from mcc_drake.analysis.metrics import feet_only_zmp, polygon_margin
from mcc_drake.models import jvrc1
from mcc_drake.systems.foot_wrench_converter import FOOT_SENSORS


def feet_quantities(log: dict) -> None:
    """Feet-only ZMP and the soles' support corners in W, from the logged configuration and
    F/T readings (computed after the run with Pinocchio, off the control loop)."""
    model, data = jvrc1.load_pinocchio()
    sensor_ids = [model.getFrameId(s) for _, s in FOOT_SENSORS]
    sole = {limb: (model.getFrameId(jvrc1.LIMB_FRAMES[limb][0]),
                   pin.SE3(np.asarray(jvrc1.LIMB_FRAMES[limb][1]))) for limb in jvrc1.FEET}
    half = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]]) * jvrc1.SOLE_HALF_SIZE
    T = len(log["t"])
    zmp = np.full((T, 2), np.nan)
    support = np.zeros((T, 2, 4, 2))
    for k in range(T):
        pin.framesForwardKinematics(model, data, log["q"][k])
        feet = []
        for i, (limb, _) in enumerate(FOOT_SENSORS):
            X_WS = data.oMf[sensor_ids[i]]
            w_S = log["foot_wrenches"][k, 6 * i: 6 * i + 6]
            w_W = np.concatenate([X_WS.rotation @ w_S[:3], X_WS.rotation @ w_S[3:]])
            feet.append((X_WS.translation, w_W))
            fid, X_LC = sole[limb]
            X_WC = data.oMf[fid] * X_LC
            corners = np.column_stack([half, np.zeros(4)]) @ X_WC.rotation.T
            support[k, i] = (corners + X_WC.translation)[:, :2]
        z = feet_only_zmp(feet)
        if z is not None:
            zmp[k] = z
    log["feet_zmp"] = zmp
    log["foot_support_W"] = support
    # A foot that is no contact limb of the motion (sitting: the feet hang) is never active.
    log["foot_active"] = np.column_stack([log.get(f"active_{f}", np.zeros(T, dtype=bool))
                                          for f in jvrc1.FEET])


#: Feet-only ZMP margins count only while the feet carry this much of the robot's weight
#: together: the ZMP of feet that carry little (a foot lifting, the robot falling) is the
#: ratio of two small numbers and says nothing about balance.
FEET_ZMP_MIN_LOAD = 0.2


def run_margins(log: dict, tactile_limbs, phases=(), zmp_at: dict | None = None) -> dict:
    """Key margins of a run for the summary: CoP margins in the contact regions (with the time
    and phase of the minimum), feet ZMP (its time and phase into `zmp_at`)."""
    from mcc_drake.analysis.phases import phase_at

    out = {}
    t = log["t"]
    for limb in tactile_limbs:
        active = log[f"active_{limb}"]
        cop, region = log[f"cop_{limb}"], log[f"region_{limb}"]
        m = [(polygon_margin(cop[k], region[k]), k) for k in np.flatnonzero(active)
             if np.all(np.isfinite(cop[k])) and np.all(np.isfinite(region[k]))]
        f = -log[f"wrench_measured_{limb}"][active, 5]
        worst = min(m) if m else None
        out[limb] = {
            "min_cop_margin_m": float(worst[0]) if m else None,
            "mean_normal_force_N": float(np.nanmean(f)) if f.size else None,
            "min_cop_margin_t_s": float(t[worst[1]]) if m else None,
            "min_cop_margin_phase": phase_at(list(phases), float(t[worst[1]])) if m else None,
            "contact_s": float(np.count_nonzero(active) * (t[1] - t[0])) if len(t) > 1 else 0.0,
        }
    margins = []
    weight = jvrc1.TOTAL_MASS * 9.81
    feet_load = np.linalg.norm(log["foot_wrenches"][:, 3:6], axis=1) + np.linalg.norm(
        log["foot_wrenches"][:, 9:12], axis=1)
    for k in range(len(t)):
        corners = [log["foot_support_W"][k, i] for i in range(2) if log["foot_active"][k, i]]
        if (corners and np.all(np.isfinite(log["feet_zmp"][k]))
                and feet_load[k] >= FEET_ZMP_MIN_LOAD * weight):
            margins.append((polygon_margin(log["feet_zmp"][k], np.vstack(corners)), k))
    out["feet_zmp_min_margin_m"] = float(min(margins)[0]) if margins else None
    if zmp_at is not None and margins:
        k = min(margins)[1]
        zmp_at.update(t_s=float(t[k]), phase=phase_at(list(phases), float(t[k])))
    return out


def scenario_phases(scenario) -> list[dict]:
    """The motion's phases (analysis/phases.py) of `scenario`."""
    from mcc_drake.analysis.phases import motion_phases
    from mcc_drake.control.motion import load_motion

    return motion_phases(load_motion(scenario.motion_path()).spec, duration=scenario.duration,
                         controller_start=scenario.controller_start,
                         balance_phase_start=scenario.balance_phase_start,
                         push_times=scenario.push_times())


def _mm(value_m) -> str:
    return "-" if value_m is None else f"{value_m * 1e3:+.1f} mm"


def _table(rows: list[list[str]], header: list[str]) -> list[str]:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    fmt = "  ".join(f"{{:{'<' if i in (0, len(header) - 1) else '>'}{w}}}"
                    for i, w in enumerate(widths))
    return ["  " + fmt.format(*header).rstrip()] + ["  " + fmt.format(*r).rstrip() for r in rows]


def summary_text(summary: dict) -> str:
    """The summary.json of a run (run.py) as the lines `mcc-drake run` prints."""
    s = summary
    lines = []
    timing = (f"{s['simulated_s']:.2f} s simulated in {s['wall_s']:.1f} s, real-time factor "
              f"{s['real_time_factor']:.2f}")
    if s["fell"]:
        lines.append(f"{s['scenario']} on {s['backend']}: FELL at t = {s['fall_time_s']:.2f} s "
                     f"({timing})")
        where = s.get("fall_phase")
        lines.append(f"  why: {s['fall_reason']}" + (f", during: {where}" if where else ""))
        if s.get("fall_base_position_m"):
            x, y, z = s["fall_base_position_m"]
            touching = ", ".join(s.get("fall_contacts") or []) or "nothing"
            lines.append(f"  where: base at x {x:+.3f} y {y:+.3f} z {z:.3f} m; touching {touching}")
    else:
        status = "completed" if s["completed"] else "stopped"
        lines.append(f"{s['scenario']} on {s['backend']}: {status} ({timing})")
    if s.get("stopped_reason"):
        lines.append(f"  {s['stopped_reason']}")
    for i, p in enumerate(s["pushes"]):
        f = ", ".join(f"{v:g}" for v in p["force_N"])
        late = p["start_s"] >= s["simulated_s"]
        lines.append(f"  push {i + 1}: ({f}) N on {p['body']}, {p['start_s']:.2f}-"
                     f"{p['end_s']:.2f} s" + (" (after the end of the run: not applied)"
                                              if late else ""))
    rows, negative = [], []
    margins = s["margins"]
    for limb, m in margins.items():
        if not isinstance(m, dict):
            continue
        force = "-" if m.get("mean_normal_force_N") is None else f"{m['mean_normal_force_N']:.1f} N"
        contact = f"{m['contact_s']:.2f} s" if m.get("contact_s") is not None else "-"
        at = "-" if m.get("min_cop_margin_t_s") is None else f"{m['min_cop_margin_t_s']:.2f} s"
        phase = m.get("min_cop_margin_phase") or ("never in contact"
                                                  if m.get("min_cop_margin_m") is None else "")
        rows.append([f"{limb} CoP", contact, force, _mm(m.get("min_cop_margin_m")), at, phase])
        if (m.get("min_cop_margin_m") or 0.0) < 0:
            negative.append(f"{limb}: the measured CoP left the contact region the controller "
                            f"used by {-m['min_cop_margin_m'] * 1e3:.1f} mm at its worst: the "
                            f"contact is not held as planned there (cop_{limb}.png)")
    zmp = margins.get("feet_zmp_min_margin_m")
    zmp_at = s.get("feet_zmp_min_margin_at") or {}
    rows.append(["feet-only ZMP", "-", "-", _mm(zmp),
                 f"{zmp_at['t_s']:.2f} s" if zmp_at.get("t_s") is not None else "-",
                 zmp_at.get("phase") or ("feet never loaded" if zmp is None else "")])
    if zmp is not None and zmp < 0:
        negative.append("feet-only ZMP: outside the feet's support polygon by "
                        f"{-zmp * 1e3:.1f} mm: expected while another limb (knee, elbow, "
                        "thigh) carries load, since the feet alone do not hold the robot then")
    title = "margins" + (" until the fall" if s["fell"] else "")
    lines.append(f"  {title} (distance inside the contact region; negative: outside):")
    lines += ["  " + line for line in _table(
        rows, ["where", "in contact", "mean force", "min margin", "at", "phase"])]
    lines += [f"  note, {text}" for text in negative]
    return "\n".join(lines)
