"""The controller's side of the hardware link as pure bookkeeping (no I/O, no Drake): which
state packets to accept, the robot's clock, the age of the newest state, the mode to command,
the latched safety stop, and every counter that summary.json reports.

RobotHardwareInterface (interface.py) keeps one `Link` in its Context and calls these
functions; they are tested on their own (tests/test_hardware_link.py).

State age comes from the robot's timestamps. The robot's clock and the controller's differ by
an unknown offset; `clock_offset` tracks min(arrival - t_robot) over accepted states, i.e. the
offset seen by the least delayed packet, and may rise by at most CLOCK_DRIFT_ALLOWANCE per
second (two crystal clocks drift apart by ~1e-4 s/s; the allowance is 100 times that, so a
persistent extra delay is absorbed only slowly: 80 ms in 8 s). The age of the newest state
is then now - (t_robot + clock_offset): a packet that sat 20 ms in a switch queue is 20 ms
old when it arrives, which the arrival time alone would not show. The robot's timestamp must
therefore be its real clock (the emulator stamps its wall clock, not its physics time).

Safety behaviour (what a field engineer expects; docs/hardware_protocol.md):
- state older than stale_timeout -> HOLD (a hiccup); fresh state before damp_timeout -> RUN
  again, from the last target (the robot's servos held it: no jump);
- state older than damp_timeout -> DAMP, latched: the run is over, motion never resumes by
  itself;
- a robot whose session id changed (its software restarted) or that damps on its own while
  commanded -> safety stop latched too (HOLD to a restarted robot, DAMP to a damping one):
  the controller's picture of the robot is no longer valid.

Acceptance of a state (accept_state), after its tag was verified (protocol.py): addressed to
this controller session (else `wrong_session`), not from a robot session seen before the
current one (`wrong_session`: a replay from the robot's previous life), newer than the newest
accepted one (`duplicate` / `out_of_order`: also every replay), and plausible
(plausibility.py). An implausible state is dropped, the last good one stays (so the state
ages), and implausible states only for `implausible_timeout` latch a safety stop in HOLD:
the robot's own joint servos keep the last commanded posture, which needs no state from the
controller, whereas damping a standing position-controlled humanoid would drop it. Commands
that cannot be sent (a local send error) for stale_timeout latch a stop too (its message,
with the errno and the addresses, is the stop's reason in summary.json).
"""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass, field

from mcc_drake.hardware.plausibility import PlausibilityLimits, check_state
from mcc_drake.hardware.protocol import Mode, RobotState

_log = logging.getLogger("mcc_drake.hardware.interface")

#: How fast the estimated robot clock offset may grow [s/s] (see the module docstring).
CLOCK_DRIFT_ALLOWANCE = 0.01
#: At most this many link events are kept for the summary.
MAX_EVENTS = 200
#: Counter names of `Link.counts`.
COUNTS = ("states_received", "commands_sent", "commands_sanitized", "stale_events",
          "robot_restarts")


@dataclass
class Link:
    """Everything the interface remembers between ticks (one abstract state value)."""

    # Newest accepted state and time.monotonic() of its arrival.
    state: RobotState | None = None
    arrival: float = -math.inf
    # Estimated (controller clock - robot clock) [s]; NaN before the first state.
    clock_offset: float = math.nan
    offset_time: float = -math.inf
    robot_session: int | None = None
    # Robot sessions before the current one (their packets are replays or strays).
    old_robot_sessions: frozenset = frozenset()
    # When the states became implausible (NaN: the newest packet was plausible) and why.
    implausible_since: float = math.nan
    implausible_error: str = ""
    # The robot applied a command of this session (its session start was accepted).
    established: bool = False
    # When sends started failing (NaN: the last send went out) and the newest failure.
    send_failing_since: float = math.nan
    send_error: str = ""
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(COUNTS, 0))
    # Rejected packets by reason: PacketError reasons, "duplicate", "out_of_order",
    # "wrong_session", plausibility.IMPLAUSIBLE_REASONS.
    rejected: dict[str, int] = field(default_factory=dict)
    last_error: str = ""
    command_seq: int = 0
    mode: Mode = Mode.HOLD  # the mode decided at the last receive (decide_mode)
    mode_sent: Mode = Mode.HOLD
    q_sent: object = None  # last RUN target sent, (nj,) [rad]
    first_run_seq: int = 0  # sequence number of the first RUN command (0: none yet)
    send_wall: dict[int, float] = field(default_factory=dict)  # command seq -> send time
    # command seq -> robot timestamp of the state it answers (for loop_delay_s)
    send_answers: dict[int, float] = field(default_factory=dict)
    round_trip_s: float = math.nan
    ack_delay_s: float = math.nan
    # Running mean (LOOP_DELAY_SMOOTHING per sample) of the whole loop by the robot's clock:
    # from the sample of a state to the arrival of the command computed from it (both network
    # legs, the wait for the controller's tick and its compute time) [s].
    loop_delay_s: float = math.nan
    stale_since: float = math.nan  # when the state went stale (NaN: fresh)
    # Latched safety stop: its reason ("" none), the mode it commands and when [monotonic s].
    safety_stop: str = ""
    safety_mode: Mode = Mode.HOLD
    safety_time: float = math.nan
    t0: float = 0.0  # monotonic time of the link's start (event times are relative to it)
    # Judge the state's age by the robot's clock (False: for a robot in lockstep, whose clock
    # is its physics time, not real time: see state_age).
    robot_clock_ages: bool = True
    # Real-time schedule of the control ticks: (monotonic time, controller time) of the first
    # periodic receive, and how far the latest tick started behind that schedule [s].
    schedule: tuple[float, float] | None = None
    schedule_lag_s: float = 0.0
    events: tuple = ()  # ((t [s], kind, detail), ...)

    def copy(self) -> Link:
        """A copy whose containers may be changed (the Context's value stays as it was)."""
        link = copy.copy(self)
        link.counts, link.rejected = dict(self.counts), dict(self.rejected)
        link.send_wall, link.send_answers = dict(self.send_wall), dict(self.send_answers)
        return link

    def __deepcopy__(self, memo) -> Link:
        # Drake clones abstract state on every unrestricted update: the decoded state, the
        # last target and the event tuple are never changed in place, so copying the
        # containers is a full copy at a fraction of deepcopy's cost.
        return self.copy()


def record_event(link: Link, now: float, kind: str, detail: str) -> None:
    """Log and keep (for the summary) one link event."""
    _log.warning("hardware: %s: %s", kind, detail)
    if len(link.events) < MAX_EVENTS:
        link.events += ((round(now - link.t0, 4), kind, detail),)


def count_rejected(link: Link, reason: str, message: str = "") -> None:
    """Count one dropped packet; the 1st, 10th, 100th, ... of each reason is logged."""
    n = link.rejected[reason] = link.rejected.get(reason, 0) + 1
    if message:
        link.last_error = message
        if math.log10(n).is_integer():
            _log.warning("hardware: dropped a packet (%s, %d so far): %s", reason, n, message)


#: Weight of each new loop sample in Link.loop_delay_s (about the last 20 commands, 0.1 s).
LOOP_DELAY_SMOOTHING = 0.05


def state_age(link: Link, now: float) -> float:
    """Age of the newest state [s] by the robot's clock (inf: none yet).

    A robot in lockstep (robot_clock_ages False) waits for this controller's next command
    before its physics moves on (EmulatorConfig.lockstep): a state acknowledging the newest
    command sent is its current state however long this controller took (a process starved
    of CPU for a moment is no stale link); any other state ages from its arrival."""
    if link.state is None:
        return math.inf
    if not link.robot_clock_ages:
        if link.command_seq and link.state.last_command_seq == link.command_seq:
            return 0.0
        return now - link.arrival
    return max(now - (link.state.t_robot + link.clock_offset), now - link.arrival)


def state_delay(link: Link) -> float:
    """How much later than the least delayed packet the newest state arrived [s]."""
    if link.state is None:
        return math.nan
    return link.arrival - (link.state.t_robot + link.clock_offset)


def _latch(link: Link, now: float, mode: Mode, reason: str) -> None:
    if not link.safety_stop:
        link.safety_stop, link.safety_mode, link.safety_time = reason, mode, now
        record_event(link, now, "safety_stop", f"{reason}: commanding {mode.name} until the "
                     "run ends (motion does not resume by itself)")


def accept_state(link: Link, s: RobotState, arrival: float, *, session: int,
                 limits: PlausibilityLimits | None = None, joint_names: tuple = ()) -> bool:
    """Take one authenticated state into `link` (see the module docstring); False, and
    counted by reason, when it is dropped. session: this controller's session id. A new
    robot session is accepted and latches a safety stop once motion was commanded."""
    if s.peer_session != session:
        count_rejected(link, "wrong_session", f"state seq {s.seq}: addressed to controller "
                       f"session {s.peer_session:#x}, this is {session:#x}")
        return False
    if s.session in link.old_robot_sessions:
        count_rejected(link, "wrong_session", f"state seq {s.seq}: from an earlier robot "
                       f"session {s.session:#x}")
        return False
    restarted = link.robot_session is not None and s.session != link.robot_session
    newest = None if restarted else link.state
    if newest is not None and s.seq <= newest.seq:
        reason = "duplicate" if s.seq == newest.seq else "out_of_order"
        count_rejected(link, reason)
        return False
    if limits is not None:
        error = check_state(limits, s, newest, joint_names)
        if error is not None:
            count_rejected(link, error.reason, str(error))
            if math.isnan(link.implausible_since):
                link.implausible_since = arrival
            link.implausible_error = str(error)
            return False
    link.implausible_since = math.nan
    if restarted:
        link.counts["robot_restarts"] += 1
        link.old_robot_sessions |= {link.robot_session}
        if link.mode_sent == Mode.RUN or link.first_run_seq:
            _latch(link, arrival, Mode.HOLD, f"robot restarted (session {link.robot_session:#x}"
                   f" -> {s.session:#x})")
        link.state = None  # its numbering and clock start again
    if link.state is None or math.isnan(link.clock_offset):
        offset = arrival - s.t_robot
    else:
        drift = CLOCK_DRIFT_ALLOWANCE * max(arrival - link.offset_time, 0.0)
        offset = min(link.clock_offset + drift, arrival - s.t_robot)
    link.clock_offset, link.offset_time = offset, arrival
    link.state, link.arrival, link.robot_session = s, arrival, s.session
    link.counts["states_received"] += 1
    sent = link.send_wall.pop(s.last_command_seq, None)
    answered = link.send_answers.pop(s.last_command_seq, math.nan)
    if sent is not None:
        link.ack_delay_s = arrival - sent
        hold = s.command_age if math.isfinite(s.command_age) else 0.0
        link.round_trip_s = max(arrival - sent - hold, 0.0)
        # The command reached the robot at t_robot - command_age (robot clock), answering
        # the state sampled at `answered`: one sample of the whole loop, no clock offset.
        loop = s.t_robot - s.command_age - answered
        if math.isfinite(loop) and loop >= 0.0:
            link.loop_delay_s = (loop if math.isnan(link.loop_delay_s) else
                                 link.loop_delay_s + LOOP_DELAY_SMOOTHING
                                 * (loop - link.loop_delay_s))
    if s.last_command_seq and not restarted:
        link.established = True
    if (s.robot_mode == Mode.DAMP and link.first_run_seq and link.mode_sent == Mode.RUN
            and s.last_command_seq >= link.first_run_seq):
        _latch(link, arrival, Mode.DAMP, "the robot damps on its own while commanded")
    return True


def update_schedule_lag(link: Link, now: float, t_controller: float) -> None:
    """How far behind real time the tick at controller time t_controller [s] starts (>= 0,
    measured from the first tick; a controller that keeps pace sleeps to stay on it)."""
    if link.schedule is None:
        link.schedule = (now, t_controller)
    link.schedule_lag_s = max((now - link.schedule[0]) - (t_controller - link.schedule[1]), 0.0)


def record_send(link: Link, now: float, ok: bool, error: str) -> None:
    """Note one send's outcome; a failure is logged as a `send_error` event (the first of a
    run of failures)."""
    if ok:
        link.send_failing_since = math.nan
        return
    if math.isnan(link.send_failing_since):
        link.send_failing_since = now
        record_event(link, now, "send_error", error)
    link.send_error = error


def decide_mode(link: Link, now: float, stale_timeout: float, damp_timeout: float,
                implausible_timeout: float = math.inf) -> Mode:
    """The mode to command now (HOLD / DAMP when stale or stopped), recording transitions."""
    if now - link.implausible_since > implausible_timeout:
        _latch(link, now, Mode.HOLD, f"implausible states for {implausible_timeout} s "
               f"(last: {link.implausible_error})")
    if now - link.send_failing_since > stale_timeout:
        _latch(link, now, Mode.HOLD, f"commands cannot be sent: {link.send_error}")
    age = state_age(link, now)
    if age > stale_timeout and math.isnan(link.stale_since):
        link.stale_since = now
        link.counts["stale_events"] += 1
        record_event(link, now, "stale", f"state {age:.3f} s old (> stale_timeout "
                     f"{stale_timeout} s): commanding HOLD")
    if age > damp_timeout:
        _latch(link, now, Mode.DAMP, f"no fresh state for {age:.3f} s (> damp_timeout "
               f"{damp_timeout} s)")
    if link.safety_stop:
        return link.safety_mode
    if age > stale_timeout:
        return Mode.HOLD
    if not math.isnan(link.stale_since):
        record_event(link, now, "fresh", f"state fresh again after {now - link.stale_since:.3f}"
                     " s: resuming motion from the last target")
        link.stale_since = math.nan
    return Mode.RUN


def report(link: Link, stats) -> dict:
    """The link's counters and events for summary.json (stats: the transport's
    TransportStats)."""
    rejected = dict(sorted(link.rejected.items()))
    if stats.wrong_source:
        rejected["wrong_source"] = stats.wrong_source
    return {
        "rejected_by_reason": rejected,
        "rejected_total": sum(rejected.values()),
        "safety_stop": ({"reason": link.safety_stop, "mode": link.safety_mode.name,
                         "t_s": round(link.safety_time - link.t0, 4)}
                        if link.safety_stop else None),
        "events": [list(e) for e in link.events],
        "send_errors": stats.send_errors,
        "icmp_errors": stats.icmp_errors,
        "send_errors_by_errno": dict(stats.errors_by_errno),
        "last_send_error": stats.last_error or None,
        **{k: v for k, v in link.counts.items()},
    }
