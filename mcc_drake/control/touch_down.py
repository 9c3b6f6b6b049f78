"""Early and late touch-down decisions of a motion's add-swings (METHOD.md §9).

`detect_touch_down` is the pure step of ContactSequence's touch-down state (a SequenceState):
from the limbs' measured normal forces it records the swings that touched down early, on
time or late; control/motion.py then plans under that state.
"""

import typing
from collections.abc import Mapping

import numpy as np

from mcc_drake.control.contact_plan import SequenceState, TouchDown
from mcc_drake.control.motion_file import TouchDownSpec
from mcc_drake.control.swing import make_approach

if typing.TYPE_CHECKING:
    from mcc_drake.control.motion import Motion

def contact_normal_force(wrench_W: np.ndarray, X_WL: np.ndarray) -> float:
    """[N] normal force on the robot of a contact wrench [moment; force] in W at limb pose X_WL."""
    return float(-np.asarray(wrench_W)[3:] @ X_WL[:3, 2])


def approach_trajectory(cfg: TouchDownSpec, t_end: float, X_target: np.ndarray):
    """Waiting for a late touch-down: from the planned contact pose along its normal (z, into
    the surface) at cfg.approach_speed, up to cfg.max_approach, then held."""
    return make_approach(t_end, np.asarray(X_target, dtype=float), cfg.approach_speed,
                         cfg.max_approach)


_T_EPS = 1e-6  # [s] time tolerance of the touch-down decisions (well below a control period)


def _late_applies(cfg: TouchDownSpec, swing) -> bool:
    return cfg.late == "all" or (cfg.late == "tactile" and swing.tactile)


def detect_touch_down(
    motion: "Motion", state: SequenceState, t: float, normal_forces: Mapping[str, float]
) -> SequenceState:
    """The state with any new touch-down decision at time t (METHOD.md §9).

    Early: a swinging limb touches down early when at most `remaining_time` of its swing
    remains, its swing pose is within `position_error` of the target and its measured normal
    force normal_forces[limb] [N] is at least `normal_force`.
    Late (TouchDownSpec.late): at the first call at or after the end of a swing whose limb has
    a measurement (a key of normal_forces), a limb reading at least `late_normal_force` is
    recorded as touched down on time; otherwise its contact waits (`pending`) and touches
    down at the first call where it reads that force, at its approach pose then, as long as
    the limb's next command has not started.
    """
    cfg = motion.spec.touch_down
    if not cfg.enabled:
        return state
    done = {(d.limb, d.command) for d in state.touchdowns}
    pending = set(state.pending)
    new = []
    window = cfg.max_approach / cfg.approach_speed + 0.2
    for swing in motion.nominal.swings:
        key = (swing.limb, swing.command)
        if key in done:
            continue
        force = normal_forces.get(swing.limb)
        # A tick within _T_EPS of the swing end is at the end: the control clock's sums of
        # periods and the controller_start offset are not exact, and a tick decided as
        # "swinging" here while the plan already starts the contact there would show the
        # nominal contact for one tick before the late touch-down makes it wait.
        if swing.start <= t < swing.end - _T_EPS:
            if swing.end - t > cfg.remaining_time:
                continue
            X = swing.trajectory.pose(t)
            error = float(np.linalg.norm(X[:3, 3] - swing.X_target[:3, 3]))
            if error <= cfg.position_error and (force or 0.0) >= cfg.normal_force:
                new.append(TouchDown(swing.limb, swing.command, t, tuple(map(tuple, X))))
            continue
        if not (_late_applies(cfg, swing) and t >= swing.end - _T_EPS and force is not None):
            continue
        commands = motion.spec.limbs[swing.limb].commands
        next_start = (commands[swing.command + 1].start
                      if swing.command + 1 < len(commands) else np.inf)
        if t >= next_start:
            continue
        if key not in pending:
            if t >= swing.end + window:
                continue  # never seen at its end (e.g. the sequence started later)
            if force >= cfg.late_normal_force:  # on time: the nominal contact
                new.append(TouchDown(swing.limb, swing.command, swing.end,
                                     tuple(map(tuple, swing.X_target))))
            else:
                pending.add(key)
        elif force >= cfg.late_normal_force:
            X = approach_trajectory(cfg, swing.end, swing.X_target).pose(t)
            new.append(TouchDown(swing.limb, swing.command, t, tuple(map(tuple, X))))
            pending.discard(key)
    if not new and pending == set(state.pending):
        return state
    ordered = tuple(k for k in ((s.limb, s.command) for s in motion.nominal.swings)
                    if k in pending)
    return SequenceState(state.touchdowns + tuple(new), ordered)
