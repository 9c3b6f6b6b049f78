"""The robot emulator: MuJoCo in real time behind the wire protocol, with the safety behaviour
of a real low-level controller.

`RobotEmulator` steps a MujocoRobot (1 ms physics, the reference model of the simulated runs)
in wall-clock real time, one robot tick per state period (default 5 ms = 200 Hz, 5 physics
steps): at each tick it applies the newest command, advances the physics, waits for the tick's
deadline and publishes the state, to the address the last valid command came from.
Commands take effect at the next robot tick (the servo target is constant over a tick).

`LowLevelController` is the robot's command logic (pure, no I/O, tested on its own):
- it starts in HOLD (servoing the initial posture) and waits for a controller;
- RUN commands are applied only inside the joint limits and within `max_step` of the current
  target; otherwise the command is rejected (counted, the robot holds its current target);
- commands stopping for `hold_timeout` -> HOLD at the last target; for `damp_timeout` ->
  DAMP (zero stiffness, servo damping only). DAMP latches: only a HOLD command (re-arming at
  the measured posture) leaves it; RUN is rejected while damping;
- optional gains in a command are emulated exactly at the tick instant by shifting the servo
  target (the model's servos have fixed gains): kp'(q_c - q) - kd' qd = kp (q_t - q) - kd qd.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from mcc_drake.errors import ConfigError, ProtocolError
from mcc_drake.hardware import protocol
from mcc_drake.hardware.protocol import JointCommand, Mode, ProtocolLayout, RobotState
from mcc_drake.hardware.transport import UdpTransport


@dataclass
class EmulatorConfig:
    """Network, timing and safety limits of the emulated robot."""

    # Address the robot listens on for commands (loopback by default).
    host: str = "127.0.0.1"
    port: int = 15000
    # Only commands from this host are accepted.
    allow_from: str = "127.0.0.1"
    # State publication rate = robot tick rate [Hz], > 0; 1 / state_rate must be a multiple
    # of the 1 ms physics step.
    state_rate: float = 200.0
    # No command for this long -> HOLD [s], > 0.
    hold_timeout: float = 0.05
    # No command for this long -> DAMP [s], > hold_timeout.
    damp_timeout: float = 1.0
    # Largest accepted change of a joint target between two commands [rad], > 0.
    max_step: float = 0.1
    # Stop after this wall time [s] (inf: until interrupted).
    duration: float = math.inf
    # Send the simulator's base pose in the state's debug field.
    publish_debug_pose: bool = True
    # Test mode, not real time: while commands arrive, advance one tick per command and
    # publish at once (the robot keeps pace with a controller slower than real time, e.g. on
    # a loaded CI machine); when commands stop for hold_timeout, step in real time again.
    lockstep: bool = False

    def __post_init__(self) -> None:
        for name in ("state_rate", "hold_timeout", "max_step", "duration"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"EmulatorConfig.{name} = {getattr(self, name)}: must be > 0")
        if not self.damp_timeout > self.hold_timeout:
            raise ConfigError(f"EmulatorConfig.damp_timeout = {self.damp_timeout}: must be > "
                              f"hold_timeout = {self.hold_timeout}")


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
    mode: Mode = Mode.HOLD
    last_seq: int = 0
    last_command_time: float = -math.inf  # when the newest valid command arrived
    rejected: int = 0
    reject_reasons: dict[str, int] = field(default_factory=dict)
    events: list[tuple[float, str, str]] = field(default_factory=list)  # (t, mode, reason)
    _gains: tuple[np.ndarray, np.ndarray] | None = None

    def _set_mode(self, mode: Mode, now: float, reason: str) -> None:
        if mode != self.mode:
            self.mode = mode
            self.events.append((now, mode.name, reason))

    def _reject(self, now: float, reason: str) -> None:
        self.rejected += 1
        key = reason.split(":")[0]
        self.reject_reasons[key] = self.reject_reasons.get(key, 0) + 1
        if self.mode == Mode.RUN:
            self._set_mode(Mode.HOLD, now, f"rejected command: {reason}")

    def on_malformed(self, now: float, error: ProtocolError) -> None:
        """A packet that failed to decode (counted as a rejection; the mode is unchanged)."""
        self.rejected += 1
        self.reject_reasons["malformed"] = self.reject_reasons.get("malformed", 0) + 1

    def on_command(self, command: JointCommand, now: float, q_measured: np.ndarray) -> bool:
        """Apply one decoded command; False when it was rejected or is old."""
        fresh = now - self.last_command_time <= self.hold_timeout
        if fresh and not 0 < ((command.seq - self.last_seq) & 0xFFFFFFFF) < 0x80000000:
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
        if np.max(step) > self.max_step:
            i = int(np.argmax(step))
            self._reject(now, f"step: joint index {i} moves {step[i]:.3f} rad > {self.max_step}")
            return False
        self.q_target = q.copy()
        self._gains = None if command.kp is None else (command.kp, command.kd)
        self._set_mode(Mode.RUN, now, "RUN")
        return True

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


class RobotEmulator:
    """A MujocoRobot stepped in real time behind a UDP endpoint (see the module docstring)."""

    def __init__(self, robot, config: EmulatorConfig | None = None, *,
                 layout: ProtocolLayout | None = None, out=sys.stdout):
        """robot: a MujocoRobot whose control_period is 1 / config.state_rate."""
        from pydrake.systems.analysis import Simulator

        from mcc_drake.models import jvrc1

        self.config = config or EmulatorConfig()
        self.layout = layout or ProtocolLayout.default()
        self.period = 1.0 / self.config.state_rate
        if abs(robot.config.control_period - self.period) > 1e-9:
            raise ConfigError(f"robot control_period {robot.config.control_period} != 1 / "
                              f"state_rate = {self.period}")
        self.robot = robot
        self._sim = Simulator(robot)
        self._context = self._sim.get_mutable_context()
        self._command_input = robot.joint_position_command_port.FixValue(
            self._context, jvrc1.initial_joint_vector())
        self._sim.Initialize()
        limits = jvrc1.joint_limits()
        gains = np.array([jvrc1.SERVO_GAINS[n] for n in self.layout.joint_names])
        self.controller = LowLevelController(
            q_lower=np.array([limits[n][0] for n in self.layout.joint_names]),
            q_upper=np.array([limits[n][1] for n in self.layout.joint_names]),
            q_target=jvrc1.initial_joint_vector(), kp=gains[:, 0], kd=gains[:, 1],
            hold_timeout=self.config.hold_timeout, damp_timeout=self.config.damp_timeout,
            max_step=self.config.max_step)
        self.transport = UdpTransport((self.config.host, self.config.port),
                                      accept_from=(self.config.allow_from, 0))
        self._out = out
        self._seq = 0
        self._command_wall = math.nan
        self.stats = {"ticks": 0, "overruns": 0, "resyncs": 0, "commands": 0,
                      "malformed": 0, "tick_compute_max_s": 0.0}

    def _measured(self, name: str) -> np.ndarray:
        return self.robot.output_ports[name].Eval(self._context).copy()

    def _event(self, **fields) -> None:
        print(json.dumps(fields), file=self._out, flush=True)

    def _handle_commands(self, now: float) -> None:
        q = self._measured("joint_positions")
        for data, source in self.transport.receive_from():
            try:
                command = protocol.decode_command(self.layout, data)
            except ProtocolError as e:
                self.stats["malformed"] += 1
                self.controller.on_malformed(now, e)
                continue
            self.stats["commands"] += 1
            if self.controller.on_command(command, now, q):
                self._command_wall = now
            self.transport.set_peer(source)  # publish to whoever commands the robot

    def _state(self, now: float) -> RobotState:
        self._seq = (self._seq + 1) & 0xFFFFFFFF or 1
        pose = (self._measured("true_base_pose") if self.config.publish_debug_pose
                else np.full(7, np.nan))
        return RobotState(
            seq=self._seq, t_robot=self._context.get_time(),
            joint_positions=self._measured("joint_positions"),
            joint_velocities=self._measured("joint_velocities"), imu=self._measured("imu"),
            foot_wrenches=self._measured("foot_wrenches"),
            tactile={n: self._measured(f"tactile_{n}") for n in self.layout.sheet_cells},
            robot_mode=self.controller.mode, last_command_seq=self.controller.last_seq,
            commands_rejected=self.controller.rejected,
            command_age=now - self._command_wall, debug_base_pose=pose)

    def step(self, now: float) -> None:
        """One robot tick at wall time `now`: commands, timeouts, physics."""
        self._handle_commands(now)
        self._advance(now)

    def _advance(self, now: float) -> None:
        target = self.controller.tick(now, self._measured("joint_positions"),
                                      self._measured("joint_velocities"))
        self._command_input.GetMutableData().set_value(target)
        self._sim.AdvanceTo(self._context.get_time() + self.period)
        self.stats["ticks"] += 1

    def _report(self, reported: int) -> int:
        """Print the mode changes after the first `reported` ones; returns the new count."""
        for t, mode, reason in self.controller.events[reported:]:
            base = self._measured("true_base_pose")
            self._event(event="mode", t=round(t, 4), mode=mode, reason=reason,
                        base_height=round(float(base[2]), 4))
        return len(self.controller.events)

    def _lockstep_tick(self, now: float) -> str:
        """Lockstep mode: "tick" (a new command: one tick, published at once), "wait"
        (commanded, nothing new yet) or "realtime" (no controller, or commands stopped)."""
        seq = self.controller.last_seq
        self._handle_commands(now)
        if self.controller.last_seq != seq:
            self._advance(now)
            self.transport.send(protocol.encode_state(self.layout, self._state(now)))
            return "tick"
        if now - self.controller.last_command_time <= self.config.hold_timeout:
            time.sleep(0.0002)
            return "wait"
        return "realtime"

    def run(self) -> dict:
        """The real-time loop until config.duration or KeyboardInterrupt; returns stats."""
        cfg, period = self.config, self.period
        self._event(event="ready", host=cfg.host, port=self.transport.local_address[1],
                    state_rate=cfg.state_rate, state_bytes=self.layout.state_size,
                    command_bytes=self.layout.command_size)
        t0 = time.monotonic()
        deadline = t0
        reported = 0
        try:
            while time.monotonic() - t0 < cfg.duration:
                start = time.monotonic()
                if cfg.lockstep:
                    kind = self._lockstep_tick(start - t0)
                    if kind == "tick":
                        deadline = time.monotonic()
                        reported = self._report(reported)
                    if kind != "realtime":
                        continue
                self.step(start - t0)
                reported = self._report(reported)
                self.stats["tick_compute_max_s"] = max(self.stats["tick_compute_max_s"],
                                                       time.monotonic() - start)
                deadline += period
                lag = time.monotonic() - deadline
                if lag > 0:
                    self.stats["overruns"] += 1
                    if lag > 5 * period:  # far behind (CPU stolen): restart the clock
                        self.stats["resyncs"] += 1
                        deadline = time.monotonic()
                else:
                    time.sleep(-lag)
                self.transport.send(protocol.encode_state(self.layout,
                                                          self._state(time.monotonic() - t0)))
        except KeyboardInterrupt:
            pass
        finally:
            self.transport.close()
        base = self._measured("true_base_pose")
        result = dict(self.stats, rejected=self.controller.rejected,
                      reject_reasons=self.controller.reject_reasons,
                      mode=self.controller.mode.name, robot_time_s=self._context.get_time(),
                      wall_s=time.monotonic() - t0, base_pose=base.round(4).tolist(),
                      states_sent=self.transport.stats.sent,
                      wrong_source=self.transport.stats.wrong_source)
        self._event(event="stopped", **result)
        return result
