"""LowLevelController: the command logic of the robot's low-level computer (pure, no I/O), as
the robot emulator runs it and as a real robot's joint-level controller behaves:

- it starts in HOLD (servoing the initial posture) and waits for a controller;
- every command it is given has been authenticated (protocol.py, under the link's key) and
  must be addressed to this robot session (else `wrong_session`: meant for the robot's
  previous life, or a session request that does not know the session yet, `needs_answer`);
- one controller session at a time, taken over only by a session start: a HOLD command with
  the session-start flag, addressed to this robot session, from a controller session never
  seen before (a replayed start of an ended session is `replay`), accepted when no controller
  is in command or the current one has been silent for `hold_timeout` (a restarted controller
  takes over cleanly; a second one cannot fight the first: `foreign session`). A command of
  another session without the flag is `foreign session` while a controller is in command,
  else `wrong_session`;
- within the session, a command whose sequence number is not newer than the newest one is
  dropped and counted (`duplicate`, `out_of_order`: network copies and replays alike; also a
  late session request of the controller in command, and a session request not newer than
  the newest request of its controller session);
- gains in a command beyond `kp_max` / `kd_max` are refused (`gains`), the robot holds;
- RUN commands are applied only inside the joint limits and within `max_step` per command
  `period` of the current target (a joint speed limit: after lost or late commands the
  allowed step grows with the time since the last applied one, up to hold_timeout's worth);
  otherwise the command is rejected (counted by reason, the robot holds its target);
- commands stopping for `hold_timeout` -> HOLD at the last target; for `damp_timeout` ->
  DAMP (zero stiffness, servo damping only). DAMP latches: only a HOLD command (re-arming at
  the measured posture) leaves it; RUN is rejected while damping;
- optional gains in a command are emulated exactly at the tick instant by shifting the servo
  target (the model's servos have fixed gains): kp'(q_c - q) - kd' qd = kp (q_t - q) - kd qd.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mcc_drake.hardware.protocol import JointCommand, Mode, PacketError


@dataclass
class LowLevelController:
    """The robot's command logic (see the module docstring). Arrays (nj,) [rad]."""

    q_lower: np.ndarray
    q_upper: np.ndarray
    q_target: np.ndarray  # current servo target (the initial posture at start)
    kp: np.ndarray  # the servos' own gains
    kd: np.ndarray
    hold_timeout: float = 0.05
    damp_timeout: float = 1.0
    max_step: float = 0.1
    # Nominal command period [s]: max_step is allowed per period since the last applied RUN.
    period: float = 0.005
    # Largest gains a command may carry (nj,) (None: any); EmulatorConfig.max_gain_ratio.
    kp_max: np.ndarray | None = None
    kd_max: np.ndarray | None = None
    # This robot's session id (commands must be addressed to it).
    robot_session: int = 0
    mode: Mode = Mode.HOLD
    # Session id of the controller in command (None: none yet) and its newest sequence number.
    session: int | None = None
    # Every controller session taken over so far (their starts are not accepted again).
    used_sessions: set = field(default_factory=set)
    # Set by on_command: the sender should be told this robot's session (a state addressed
    # to it), because it does not know it or is not in command.
    needs_answer: bool = False
    sessions: int = 0  # controller sessions accepted so far
    last_seq: int = 0
    last_command_time: float = -math.inf  # when the newest valid command arrived
    last_applied_time: float = -math.inf  # when the last RUN target was applied
    rejected: int = 0
    # Rejections by reason: "joint limit", "step", "damping", "gains", "foreign session",
    # "wrong_session", "replay", "session start", "duplicate", "out_of_order",
    # "malformed_<PacketError reason>" (e.g. malformed_bad_tag).
    reject_reasons: dict[str, int] = field(default_factory=dict)
    events: list[tuple[float, str, str]] = field(default_factory=list)  # (t, mode, reason)
    session_events: list[tuple[float, int]] = field(default_factory=list)  # (t, session id)
    _gains: tuple[np.ndarray, np.ndarray] | None = None
    # (controller session, sequence number) of the newest session request taken in.
    _request: tuple[int, int] = (0, 0)

    def _set_mode(self, mode: Mode, now: float, reason: str) -> None:
        if mode != self.mode:
            self.mode = mode
            self.events.append((now, mode.name, reason))

    def _count(self, key: str) -> None:
        self.rejected += 1
        self.reject_reasons[key] = self.reject_reasons.get(key, 0) + 1

    def _reject(self, now: float, reason: str) -> None:
        self._count(reason.split(":")[0])
        if self.mode == Mode.RUN:
            self._set_mode(Mode.HOLD, now, f"rejected command: {reason}")

    def _count_old(self, seq: int) -> None:
        self._count("duplicate" if seq == self.last_seq else "out_of_order")

    def on_malformed(self, now: float, error: PacketError) -> None:
        """A packet that failed to decode (counted as a rejection; the mode is unchanged)."""
        self._count(f"malformed_{getattr(error, 'reason', 'unknown')}")

    def _take_session(self, command: JointCommand, now: float) -> bool:
        """False (counted) when the command does not belong to the session in command and
        does not start one (see the module docstring)."""
        self.needs_answer = False
        if command.peer_session != self.robot_session:
            if command.peer_session == 0 and command.session_start:  # a session request
                if command.session == self.session and command.seq <= self.last_seq:
                    self._count_old(command.seq)  # the one in command asked before: old news
                elif (command.session == self._request[0]
                      and command.seq <= self._request[1]):  # a copy or an older request
                    self._count("duplicate" if command.seq == self._request[1]
                                else "out_of_order")
                else:
                    self._request = (command.session, command.seq)
                    self.needs_answer = True
                return False
            self.needs_answer = True
            self._count("wrong_session")
            return False
        if command.session == self.session:
            return True
        self.needs_answer = True
        active = now - self.last_command_time <= self.hold_timeout
        if not command.session_start:
            self._count("foreign session" if active else "wrong_session")
            return False
        if command.session in self.used_sessions:
            self._count("replay")
            return False
        if active:
            self._count("foreign session")
            return False
        if command.mode != Mode.HOLD:
            self._count("session start")  # a session starts holding, then moves
            return False
        self.needs_answer = False
        self.session, self.last_seq = command.session, 0
        self.used_sessions.add(command.session)
        self.sessions += 1
        self.session_events.append((now, command.session))
        return True

    def on_command(self, command: JointCommand, now: float, q_measured: np.ndarray) -> bool:
        """Apply one authenticated, decoded command; False when it was rejected or is old."""
        if not self._take_session(command, now):
            return False
        if command.seq <= self.last_seq:  # a network copy, reordered, or replayed
            self._count_old(command.seq)
            return False
        self.last_seq, self.last_command_time = command.seq, now
        if command.mode == Mode.DAMP:
            self._set_mode(Mode.DAMP, now, "DAMP commanded")
            return True
        if command.mode == Mode.HOLD:
            if self.mode == Mode.DAMP:
                self.q_target = np.clip(q_measured, self.q_lower, self.q_upper)
            self._set_mode(Mode.HOLD, now, "HOLD commanded")
            return True
        if self.mode == Mode.DAMP:
            self._reject(now, "damping: send HOLD before RUN")
            return False
        q = command.q_target
        outside = np.flatnonzero((q < self.q_lower) | (q > self.q_upper))
        if outside.size:
            self._reject(now, f"joint limit: joint index {int(outside[0])} at {q[outside[0]]:.3f}")
            return False
        if command.kp is not None and self.kp_max is not None and (
                np.any(command.kp > self.kp_max) or np.any(command.kd > self.kd_max)):
            over = np.flatnonzero((command.kp > self.kp_max) | (command.kd > self.kd_max))
            i = int(over[0])
            self._reject(now, f"gains: joint index {i} kp {command.kp[i]:g} / kd "
                         f"{command.kd[i]:g} beyond {self.kp_max[i]:g} / {self.kd_max[i]:g}")
            return False
        step = np.abs(q - self.q_target)
        allowed = self.allowed_step(now)
        if np.max(step) > allowed:
            i = int(np.argmax(step))
            self._reject(now, f"step: joint index {i} moves {step[i]:.3f} rad > {allowed:.3f}")
            return False
        self.q_target, self.last_applied_time = q.copy(), now
        self._gains = None if command.kp is None else (command.kp, command.kd)
        self._set_mode(Mode.RUN, now, "RUN")
        return True

    def allowed_step(self, now: float) -> float:
        """Largest accepted target change now [rad]: max_step per period since the last
        applied RUN target, at least one period's, at most hold_timeout's worth."""
        periods = (now - self.last_applied_time) / self.period
        return self.max_step * min(max(periods, 1.0), max(self.hold_timeout / self.period, 1.0))

    def tick(self, now: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Timeouts, then the servo target for the coming tick (nj,) [rad]."""
        silent = now - self.last_command_time
        if not math.isfinite(silent):  # no controller yet: stand and wait
            pass
        elif self.mode != Mode.DAMP and silent > self.damp_timeout:
            self._set_mode(Mode.DAMP, now, f"no command for {silent:.3f} s")
        elif self.mode == Mode.RUN and silent > self.hold_timeout:
            self._set_mode(Mode.HOLD, now, f"no command for {silent:.3f} s")
        if self.mode == Mode.DAMP:
            return q.copy()  # tau = -kd qd over the tick: no stiffness
        if self.mode == Mode.RUN and self._gains is not None:
            kp_c, kd_c = self._gains
            return q + (kp_c * (self.q_target - q) - (kd_c - self.kd) * qd) / self.kp
        return self.q_target.copy()
