"""The phases of a scenario's motion, for summaries and plots: settling, each limb's swing and
touch-down or lift-off, support, the final balancing phase and the pushes.

Pure: from the motion file's commands (control/motion_file.py) and the scenario's times. A
phase is a dict {"start_s", "end_s", "kind", "label"}; kind is one of PHASE_KINDS. A
touch-down is an instant (start_s == end_s) at the end of an `add` command.
"""

from __future__ import annotations

PHASE_KINDS = ("settling", "swing", "touch-down", "lift-off", "balancing", "push")


def motion_phases(motion_spec, *, duration: float, controller_start: float,
                  balance_phase_start: float, push_times=()) -> list[dict]:
    """Every phase within [0, duration], in start order."""
    out = []

    def add(start: float, end: float, kind: str, label: str) -> None:
        if start < duration:
            out.append({"start_s": float(start), "end_s": float(min(end, duration)),
                        "kind": kind, "label": label})

    if controller_start > 0:
        add(0.0, controller_start, "settling", "settling (servos hold the start posture)")
    for limb, spec in motion_spec.limbs.items():
        for cmd in spec.commands:
            if cmd.action == "add":
                add(cmd.start, cmd.end, "swing", f"{limb} swing")
                add(cmd.end, cmd.end, "touch-down", f"{limb} touch-down")
            else:
                add(cmd.start, cmd.end, "lift-off", f"{limb} lift-off")
    if balance_phase_start > 0:
        add(balance_phase_start, duration, "balancing", "final balancing")
    for i, (t0, t1) in enumerate(push_times):
        add(t0, t1, "push", f"push {i + 1}" if len(push_times) > 1 else "push")
    return sorted(out, key=lambda p: (p["start_s"], p["end_s"]))


def phase_at(phases: list[dict], t: float) -> str:
    """A label of what the motion does at t [s]: the moving limbs (swing / lift-off), else a
    touch-down of the last 0.5 s, else the final balancing phase, else settling, else the time
    since the last touch-down, else "support" (no limb moving)."""
    moving = [p["label"] for p in phases
              if p["kind"] in ("swing", "lift-off") and p["start_s"] <= t <= p["end_s"]]
    if moving:
        return ", ".join(moving)
    near = [p for p in phases if p["kind"] == "touch-down" and 0.0 <= t - p["start_s"] <= 0.5]
    if near:
        return f"{near[-1]['label']} (+{t - near[-1]['start_s']:.2f} s)"
    for kind in ("balancing", "settling"):
        for p in phases:
            if p["kind"] == kind and p["start_s"] <= t <= p["end_s"]:
                return p["label"]
    before = [p for p in phases if p["kind"] == "touch-down" and p["start_s"] <= t]
    if before:
        return f"after the {before[-1]['label']} (+{t - before[-1]['start_s']:.2f} s)"
    return "support"
