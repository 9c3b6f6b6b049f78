"""The robot emulator: MuJoCo in real time behind the wire protocol, with the safety behaviour
of a real low-level controller (low_level.LowLevelController).

`RobotEmulator` steps a MujocoRobot (1 ms physics, the reference model of the simulated runs)
in wall-clock real time, one robot tick per state period (default 5 ms = 200 Hz, 5 physics
steps computed in one burst of ~1 ms CPU). Each tick: timeouts, the newest servo target, the
physics; then, until the tick's deadline, the emulator waits on its socket and takes in every
command the moment it arrives (checked, acknowledged in the next state, its target in force
from the next tick); at the deadline it publishes the state to the address the current
controller session's newest applied command came from. A command arriving during the physics
burst waits at most that burst.

Commands are authenticated under the link's key (`key_file`; without one only loopback
addresses, unless `insecure`: security.py). A controller that is not in command (a session
request, a command addressed to the robot's previous life) is answered with one state
addressed to it, from which it learns this robot's session; so a controller whose robot
restarted finds out at once. The answer goes out with the tick's publication, after its
physics, and not at all to the session in command (whose state it would repeat): a tick
sends each controller session at most one state, so the robot times a session receives
strictly increase (in lockstep the stamp is the tick's physics time, which an answer sent at
intake would share with the tick's state: docs/hardware_protocol.md "Session start"). A
send that fails is printed as a `send_error` event (errno, addresses) and counted in the
`stopped` event.

State timestamps are the emulator's wall clock (time.monotonic() since start, as a real
robot's clock), so the controller's staleness check sees real ages; the physics time is
reported in the `stopped` event. When the loop falls behind (CPU stolen) it catches up by
skipping the waits, and restarts its schedule only beyond RESYNC_PERIODS periods.

Round trip, measured by the robot: state k leaves at t1; the command answering it
(state_seq k) is taken in at t4; the command carries state_age, the controller's hold from
the arrival of state k to its send. round trip = t4 - t1 - state_age (both network legs and
both ends' servicing delays, not the controller's tick wait and compute); the full loop
t4 - t1 is reported as state_to_command. Both are in the `stopped` event.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from mcc_drake.errors import ConfigError
from mcc_drake.hardware import protocol, security
from mcc_drake.hardware.low_level import LowLevelController
from mcc_drake.hardware.protocol import Key, PacketError, ProtocolLayout, RobotState
from mcc_drake.hardware.transport import UdpTransport

__all__ = ["EmulatorConfig", "LowLevelController", "RobotEmulator"]

#: Behind schedule by more than this many periods: restart the schedule instead of catching up.
RESYNC_PERIODS = 20
# State send times kept for the round trip (seq -> time), and samples kept at most.
_SENT_KEPT = 400
_MAX_SAMPLES = 200_000


@dataclass
class EmulatorConfig:
    """Network, timing and safety limits of the emulated robot."""

    # Address the robot listens on for commands (loopback by default).
    host: str = "127.0.0.1"
    port: int = 15000
    # Only commands from this host are accepted.
    allow_from: str = "127.0.0.1"
    # Shared key file of the link (security.load_key); None: no authentication, allowed only
    # on loopback addresses unless `insecure`.
    key_file: str | None = None
    insecure: bool = False
    # Commanded servo gains beyond this times the robot's own (jvrc1.SERVO_GAINS) are
    # refused [-], > 0: a joint controller has a stability-limited gain range, and the
    # emulation (low_level.py) shifts the target once per tick over 5 physics steps.
    max_gain_ratio: float = 2.0
    # State publication rate = robot tick rate [Hz], > 0; 1 / state_rate must be a multiple
    # of the 1 ms physics step.
    state_rate: float = 200.0
    # No command for this long -> HOLD [s], > 0.
    hold_timeout: float = 0.05
    # No command for this long -> DAMP [s], > hold_timeout.
    damp_timeout: float = 1.0
    # Largest accepted change of a joint target per state period since the last applied
    # command [rad], > 0 (a joint speed limit, see low_level.py).
    max_step: float = 0.1
    # Stop after this wall time [s] (inf: until interrupted).
    duration: float = math.inf
    # Send the simulator's base pose in the state's debug field.
    publish_debug_pose: bool = True
    # Test mode, not real time: while commands arrive, advance one tick per command and
    # publish at once (the robot keeps pace with a controller slower than real time, e.g. on
    # a loaded CI machine); the physics waits for the next command however late it is, up to
    # damp_timeout (a controller process starved of CPU for a moment is no stop of the
    # commands: stepping in real time after hold_timeout moved the robot without its
    # controller); when commands stop for damp_timeout, step in real time again (the robot's
    # watchdog then damps it, as when a real controller stops).
    # The states are then stamped with the physics time (the robot's time runs with its
    # physics, 5 ms per tick, however slow the controller), so that what the controller
    # integrates over robot time (estimator, damping) matches the motion; the controller
    # judges staleness by arrival then (HardwareInterfaceConfig.sync_timeout > 0).
    lockstep: bool = False

    def __post_init__(self) -> None:
        for name in ("state_rate", "hold_timeout", "max_step", "duration", "max_gain_ratio"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"EmulatorConfig.{name} = {getattr(self, name)}: must be > 0")
        if not self.damp_timeout > self.hold_timeout:
            raise ConfigError(f"EmulatorConfig.damp_timeout = {self.damp_timeout}: must be > "
                              f"hold_timeout = {self.hold_timeout}")


def _percentiles_ms(samples: list[float]) -> dict:
    if not samples:
        return {"median_ms": None, "p99_ms": None, "n": 0}
    a = np.asarray(samples) * 1e3
    return {"median_ms": round(float(np.median(a)), 4),
            "p99_ms": round(float(np.percentile(a, 99)), 4), "n": int(a.size)}


class RobotEmulator:
    """A MujocoRobot stepped in real time behind a UDP endpoint (see the module docstring)."""

    def __init__(self, robot, config: EmulatorConfig | None = None, *,
                 layout: ProtocolLayout | None = None, out=sys.stdout,
                 key: Key | None = None):
        """robot: a MujocoRobot whose control_period is 1 / config.state_rate. key: the
        link's key (default from config.key_file, security.link_key)."""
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
        cfg = self.config
        self.key = key or security.link_key("robot-emulator", [cfg.host, cfg.allow_from],
                                            cfg.key_file, cfg.insecure)
        self.session = protocol.new_session_id()
        self.controller = LowLevelController(
            q_lower=np.array([limits[n][0] for n in self.layout.joint_names]),
            q_upper=np.array([limits[n][1] for n in self.layout.joint_names]),
            q_target=jvrc1.initial_joint_vector(), kp=gains[:, 0], kd=gains[:, 1],
            hold_timeout=cfg.hold_timeout, damp_timeout=cfg.damp_timeout,
            max_step=cfg.max_step, period=self.period, robot_session=self.session,
            kp_max=cfg.max_gain_ratio * gains[:, 0], kd_max=cfg.max_gain_ratio * gains[:, 1])
        self.transport = UdpTransport((cfg.host, cfg.port),
                                      accept_from=(security.resolve_host(cfg.allow_from), 0))
        # (address, controller session) of the first controller not in command heard from
        # since the last publication, answered with the next one (_publish).
        self._answer: tuple[tuple[str, int], int] | None = None
        self._out = out
        self._stop_requested = False
        self._seq = 0
        self._t0 = time.monotonic()
        self._command_time = math.nan  # stamp() when the newest command was taken in
        self._sent: dict[int, float] = {}  # state seq -> robot clock when sent
        self._round_trip: list[float] = []
        self._state_to_command: list[float] = []
        self.stats = {"ticks": 0, "overruns": 0, "resyncs": 0, "commands": 0,
                      "malformed": 0, "answers": 0, "send_errors": 0, "tick_compute_max_s": 0.0}

    def clock(self) -> float:
        """The robot's clock [s]: wall time since the emulator started."""
        return time.monotonic() - self._t0

    def stamp(self) -> float:
        """The time stamped on states [s]: clock(), or the physics time in lockstep mode
        (EmulatorConfig.lockstep; physics time follows the wall clock until lockstep ticks)."""
        return self._context.get_time() if self.config.lockstep else self.clock()

    def _measured(self, name: str) -> np.ndarray:
        return self.robot.output_ports[name].Eval(self._context).copy()

    def _event(self, **fields) -> None:
        self._out.write(json.dumps(fields) + "\n")  # one write: a line is never split
        self._out.flush()

    def request_stop(self) -> None:
        """End run() after the current tick (safe from a signal handler)."""
        self._stop_requested = True

    def _handle_commands(self) -> None:
        """Take in every waiting command now (robot clock at intake)."""
        datagrams = self.transport.receive_timed()
        if not datagrams:
            return
        q = self._measured("joint_positions")
        for d in datagrams:
            now = self.clock()
            try:
                command = protocol.decode_command(self.layout, d.data, self.key)
            except PacketError as e:
                self.stats["malformed"] += 1
                self.controller.on_malformed(now, e)
                continue
            self.stats["commands"] += 1
            if self.controller.on_command(command, now, q):
                self._command_time = self.stamp()
                self._measure_round_trip(command, now)
                # Publish to the controller in command, where its newest applied command came
                # from (a replayed packet from elsewhere never redirects the state).
                self.transport.set_peer(d.source)
            elif self.controller.needs_answer and self._answer is None:
                self._answer = (d.source, command.session)

    def _measure_round_trip(self, command, now: float) -> None:
        sent = self._sent.get(command.state_seq)
        if sent is None or len(self._round_trip) >= _MAX_SAMPLES:
            return
        self._state_to_command.append(now - sent)
        if math.isfinite(command.state_age):
            self._round_trip.append(max(now - sent - command.state_age, 0.0))

    def _publish(self) -> None:
        """The tick's states (called once per tick, after its physics): to the controller
        in command, and the answer to a controller not in command, unless that one is in
        command now (the tick's state tells it all: one state per session and tick)."""
        in_command = self.controller.session if self.transport.peer is not None else None
        if in_command is not None:
            self._send_state(self.transport.peer, in_command)
        if self._answer is not None:
            destination, requester = self._answer
            self._answer = None
            if requester != in_command:
                self.stats["answers"] += 1
                self._send_state(destination, requester, answer=True)

    def _send_state(self, destination, peer_session: int, answer: bool = False) -> None:
        """The state now, addressed to controller session `peer_session` at `destination`
        (answer: to a controller not in command; it acknowledges none of its commands)."""
        self._seq += 1
        now = self.stamp()
        pose = (self._measured("true_base_pose") if self.config.publish_debug_pose
                else np.full(7, np.nan))
        state = RobotState(
            seq=self._seq, t_robot=now, joint_positions=self._measured("joint_positions"),
            joint_velocities=self._measured("joint_velocities"), imu=self._measured("imu"),
            foot_wrenches=self._measured("foot_wrenches"),
            tactile={n: self._measured(f"tactile_{n}") for n in self.layout.sheet_cells},
            robot_mode=self.controller.mode,
            last_command_seq=0 if answer else self.controller.last_seq,
            commands_rejected=self.controller.rejected,
            command_age=math.nan if answer else self.stamp() - self._command_time,
            debug_base_pose=pose, session=self.session, peer_session=peer_session)
        data = protocol.encode_state(self.layout, state, self.key)
        self._sent[self._seq] = self.clock()
        peer = self.transport.peer
        self.transport.set_peer(destination)
        if not self.transport.send(data):
            self.stats["send_errors"] += 1
            if math.log10(self.stats["send_errors"]).is_integer():  # 1st, 10th, 100th, ...
                self._event(event="send_error", count=self.stats["send_errors"],
                            error=self.transport.stats.last_error)
        self.transport.set_peer(peer)
        if len(self._sent) > _SENT_KEPT:
            for seq in list(self._sent)[: len(self._sent) - _SENT_KEPT]:
                del self._sent[seq]

    def step(self) -> None:
        """One robot tick now: commands, timeouts, physics."""
        self._handle_commands()
        self._advance()

    def _advance(self) -> None:
        target = self.controller.tick(self.clock(), self._measured("joint_positions"),
                                      self._measured("joint_velocities"))
        self._command_input.GetMutableData().set_value(target)
        self._sim.AdvanceTo(self._context.get_time() + self.period)
        self.stats["ticks"] += 1

    def _serve_until(self, deadline: float) -> None:
        """Take in commands as they arrive until the robot clock reaches `deadline`."""
        while (remaining := deadline - self.clock()) > 0:
            if self.transport.wait_readable(remaining):
                self._handle_commands()

    def _report(self, reported: tuple[int, int]) -> tuple[int, int]:
        """Print the mode and session changes after the first `reported` ones."""
        c = self.controller
        for t, mode, reason in c.events[reported[0]:]:
            base = self._measured("true_base_pose")
            self._event(event="mode", t=round(t, 4), mode=mode, reason=reason,
                        base_height=round(float(base[2]), 4))
        for t, session in c.session_events[reported[1]:]:
            self._event(event="session", t=round(t, 4), session=session)
        return len(c.events), len(c.session_events)

    def _lockstep_tick(self) -> str:
        """Lockstep mode: "tick" (a new command: one tick, published at once), "wait"
        (commanded, nothing new yet) or "realtime" (no controller, or no command for
        damp_timeout: EmulatorConfig.lockstep)."""
        seq, session = self.controller.last_seq, self.controller.session
        self._handle_commands()
        if (self.controller.last_seq, self.controller.session) != (seq, session):
            self._advance()
            self._publish()
            return "tick"
        if self.clock() - self.controller.last_command_time <= self.config.damp_timeout:
            self.transport.wait_readable(0.001)
            return "wait"
        return "realtime"

    def run(self) -> dict:
        """The real-time loop until config.duration, request_stop() or KeyboardInterrupt;
        prints the `stopped` event and returns its stats."""
        cfg, period = self.config, self.period
        self._event(event="ready", host=cfg.host, port=self.transport.local_address[1],
                    state_rate=cfg.state_rate, state_bytes=self.layout.state_size,
                    command_bytes=self.layout.command_size, session=self.session,
                    authenticated=self.key.keyed, allow_from=cfg.allow_from)
        deadline = self.clock()
        reported = (0, 0)
        try:
            while self.clock() < cfg.duration and not self._stop_requested:
                start = self.clock()
                if cfg.lockstep:
                    kind = self._lockstep_tick()
                    if kind != "realtime":
                        # Real-time ticks resume one period from now, not with a burst
                        # catching up the lockstep ticks and the wait for commands.
                        deadline = self.clock()
                        if kind == "tick":
                            reported = self._report(reported)
                        continue
                self.step()
                reported = self._report(reported)
                self.stats["tick_compute_max_s"] = max(self.stats["tick_compute_max_s"],
                                                       self.clock() - start)
                deadline += period
                lag = self.clock() - deadline
                if lag > 0:  # behind: publish now and catch up by skipping the wait
                    self.stats["overruns"] += 1
                    if lag > RESYNC_PERIODS * period:  # far behind: restart the schedule
                        self.stats["resyncs"] += 1
                        deadline = self.clock()
                else:
                    self._serve_until(deadline)
                self._publish()
        except KeyboardInterrupt:
            pass
        finally:
            try:  # what arrived before the stop is taken in and counted (a loaded machine
                self._handle_commands()  # may have left it in the socket)
            finally:
                self.transport.close()
        return self._stopped()

    def _stopped(self) -> dict:
        c = self.controller
        base = self._measured("true_base_pose")
        result = dict(self.stats, rejected=c.rejected, reject_reasons=c.reject_reasons,
                      mode=c.mode.name, sessions=c.sessions,
                      robot_time_s=round(self.clock(), 4),
                      physics_time_s=round(self._context.get_time(), 4),
                      base_pose=base.round(4).tolist(), states_sent=self.transport.stats.sent,
                      wrong_source=self.transport.stats.wrong_source,
                      send_errors_by_errno=dict(self.transport.stats.errors_by_errno),
                      last_send_error=self.transport.stats.last_error or None,
                      authenticated=self.key.keyed,
                      round_trip=_percentiles_ms(self._round_trip),
                      state_to_command=_percentiles_ms(self._state_to_command))
        self._event(event="stopped", **result)
        return result
