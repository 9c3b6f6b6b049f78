"""LowLevelController: the command logic of the robot's low-level computer (pure, no I/O), as
the robot emulator runs it and as a real robot's joint-level controller behaves:

- it starts in HOLD (servoing the initial posture) and waits for a controller;
- one controller session at a time: a command carrying another session id is accepted only
  when the current controller has been silent for `hold_timeout` (a restarted controller takes
  over cleanly; a second one cannot fight the first); its numbering starts afresh;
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
    mode: Mode = Mode.HOLD
    # Session id of the controller in command (None: none yet) and its newest sequence number.
    session: int | None = None
    sessions: int = 0  # controller sessions accepted so far
    last_seq: int = 0
    last_command_time: float = -math.inf  # when the newest valid command arrived
    last_applied_time: float = -math.inf  # when the last RUN target was applied
    rejected: int = 0
    # Rejections by reason: "joint limit", "step", "damping", "foreign session",
    # "malformed_<PacketError reason>".
    reject_reasons: dict[str, int] = field(default_factory=dict)
    events: list[tuple[float, str, str]] = field(default_factory=list)  # (t, mode, reason)
    session_events: list[tuple[float, int]] = field(default_factory=list)  # (t, session id)
    _gains: tuple[np.ndarray, np.ndarray] | None = None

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

    def on_malformed(self, now: float, error: PacketError) -> None:
        """A packet that failed to decode (counted as a rejection; the mode is unchanged)."""
        self._count(f"malformed_{getattr(error, 'reason', 'unknown')}")

    def _take_session(self, command: JointCommand, now: float) -> bool:
        """False when the command belongs to another controller than the one in command."""
        if command.session == self.session:
            return True
        if now - self.last_command_time <= self.hold_timeout:
            self._count("foreign session")
            return False
        self.session, self.last_seq = command.session, 0
        self.sessions += 1
        self.session_events.append((now, command.session))
        return True

    def on_command(self, command: JointCommand, now: float, q_measured: np.ndarray) -> bool:
        """Apply one decoded command; False when it was rejected or is old."""
        if not self._take_session(command, now):
            return False
        if self.last_seq and not 0 < ((command.seq - self.last_seq) & 0xFFFFFFFF) < 0x80000000:
            return False  # duplicate or reordered: not an error, just old news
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
