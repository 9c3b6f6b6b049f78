"""The printed summary of a run: a small table with units, margins in millimetres with the time,
phase and limb of each minimum and what a negative one means, and for a fallen run when, why
and where it fell."""

from __future__ import annotations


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
                            f"used by {-m['min_cop_margin_m'] * 1e3:.1f} mm at its worst (the "
                            "contact rolls on its edge there)")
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
