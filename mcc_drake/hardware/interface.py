"""RobotHardwareInterface: a real (or emulated) robot behind the robot-side ports.

The system has the ports of docs/INTERFACES.md "Robot-side ports" (no `true_*` ports), so
`ConnectRobotAndController` wires it like MujocoRobot. Two periodic unrestricted updates per
control period:

- at t_k (offset 0) `receive`: drain the transport, decode every datagram, keep the newest
  valid state (by sequence number within the robot's session), count every dropped packet by
  reason (link.py). The controller's discrete updates at t_k run after it (Drake handles
  unrestricted before discrete updates), so they see the newest state;
- at t_k + send_delay `send`: evaluate `joint_position_command` (now computed from that state)
  and send it. The command is made safe first: a non-finite entry is replaced by the last sent
  target, every target is clipped to the joint limits (minus a margin) and to `max_step` from
  the last sent target. The mode is decided at the receive (link.decide_mode), from the age
  of the newest state then, so the controller's own compute time between receive and send
  does not count as a stale link: state older than `stale_timeout` (by the robot's
  timestamps) -> HOLD, and RUN again from the last target (where the robot's servos held)
  when fresh state returns; older than `damp_timeout`, a restarted robot, or a robot damping
  on its own -> a latched safety stop (DAMP / HOLD until the run ends), logged and on
  `hardware_status`.

Before the first tick an initialization event starts the session (protocol v3, low_level.py):
it sends HOLD with the session-start flag, addressed to robot session 0 (unknown) until the
robot answers with a state naming its session, then to that session, until the robot
acknowledges one of them (its state's last_command_seq), up to `connect_timeout`, so every
stage initializes from real measurements of a robot that takes this controller's commands.

Addresses and keys (security.py): the interface binds the local address that routes to the
robot (config.local_host None) or the given one; packets are authenticated under the key of
config.key_file; without one only a loopback robot address is allowed (with a warning) unless
config.insecure. A send that fails (errno) is an error at connect and a `send_error` event,
counted by errno in summary.json, during a run (link.py latches a stop if it persists).

The transport (a socket) lives on self: an I/O resource cannot be in a Context, so one
interface serves one Context. Everything else is in the Context (abstract state `link`).
Wall-clock time comes from time.monotonic(): staleness is a property of the real link.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from mcc_drake.errors import ConfigError, ProtocolError
from mcc_drake.hardware import link as links
from mcc_drake.hardware import protocol, security
from mcc_drake.hardware.link import Link
from mcc_drake.hardware.plausibility import IMPLAUSIBLE_REASONS, PlausibilityLimits
from mcc_drake.hardware.protocol import JointCommand, Key, Mode, PacketError, ProtocolLayout
from mcc_drake.hardware.transport import Transport, UdpTransport, parse_udp_address

#: Entries of the `hardware_status` output port, in order.
STATUS_FIELDS = (
    "state_age_s",  # age of the newest valid state by the robot's clock [s] (inf: none yet)
    "stale",  # 1 when state_age_s > stale_timeout
    "mode_sent",  # Mode of the last command sent (0 hold, 1 run, 2 damp)
    "robot_mode",  # Mode the robot reports
    "state_seq",  # sequence number of the newest state
    "robot_time_s",  # robot clock of the newest state [s]
    "states_received",  # valid state packets accepted
    "packets_rejected",  # malformed, unauthenticated or wrong-session packets dropped
    "packets_out_of_order",  # valid but old or duplicate state packets dropped
    "packets_wrong_source",  # datagrams from another address dropped by the transport
    "commands_sent",
    "commands_sanitized",  # commands with a non-finite entry, clipped or rate limited
    "robot_commands_rejected",  # what the robot reports it rejected
    "round_trip_s",  # last command -> acknowledging state, minus the robot's hold time [s]
    "ack_delay_s",  # last command -> first state acknowledging it [s]
    "stale_events",  # times the link went stale
    "safety_stop",  # 1 once a safety stop is latched (link.py)
    "state_delay_s",  # newest state's arrival after the least delayed packet's [s]
    "loop_delay_s",  # running mean of state sample -> its command at the robot (link.py) [s]
    "schedule_lag_s",  # this tick's start behind the real-time schedule [s]
    "packets_implausible",  # authentic states with implausible values dropped
)
STATUS_INDEX = {name: i for i, name in enumerate(STATUS_FIELDS)}
_DUPLICATE_REASONS = ("duplicate", "out_of_order")
_NOT_MALFORMED = _DUPLICATE_REASONS + IMPLAUSIBLE_REASONS


@dataclass
class HardwareInterfaceConfig:
    """The link to the robot and the interface's safety limits."""

    # Robot address, udp://HOST:PORT.
    robot_address: str = "udp://127.0.0.1:15000"
    # Local address the interface binds (None: the address of the interface that routes to
    # the robot, security.route_source; port 0: any free port).
    local_host: str | None = None
    local_port: int = 0
    # Shared key file of the link (security.load_key); None: no authentication, allowed only
    # for a loopback robot address unless `insecure`.
    key_file: str | None = None
    insecure: bool = False
    # Delay of the send after the receive within a control period [s], in (0, period) (the
    # period is the controller's, given to RobotHardwareInterface).
    send_delay: float = 1e-4
    # State older than this (robot timestamps, link.py) stops motion: HOLD is sent [s], > 0.
    stale_timeout: float = 0.05
    # State older than this: DAMP is sent and latched until the run ends [s], > stale_timeout.
    damp_timeout: float = 1.0
    # Time to wait for the first state before the run starts [s], > 0.
    connect_timeout: float = 10.0
    # At each receive, wait up to this long for the state acknowledging the last command
    # [s], >= 0 (0: never wait). For a robot in lockstep (the emulator's test mode), whose
    # clock is its physics time: with sync_timeout > 0 state age is judged by arrival, and a
    # state acknowledging the newest command is current (link.state_age).
    sync_timeout: float = 0.0
    # Largest change of a joint target between two commands [rad], > 0.
    max_step: float = 0.05
    # Targets are clipped to the joint limits shrunk by this margin [rad], >= 0.
    joint_limit_margin: float = 0.01
    # Plausibility of received states (plausibility.py): joint positions up to this far
    # outside the limits [rad], >= 0; |quaternion norm - 1| up to this, > 0; joint speeds
    # [rad/s] and body rates [rad/s] up to these, > 0.
    plausible_joint_margin: float = 0.1
    quaternion_tolerance: float = 0.01
    max_joint_velocity: float = 50.0
    max_gyro: float = 35.0
    # Only implausible states for this long: a latched safety stop in HOLD [s], > 0.
    implausible_timeout: float = 0.25
    # Servo gains a command may carry: at most this times the robot's nominal gains
    # (jvrc1.SERVO_GAINS), > 0; the emulator has the same bound (EmulatorConfig).
    max_gain_ratio: float = 2.0

    def __post_init__(self) -> None:
        parse_udp_address(self.robot_address)
        checks = {
            "send_delay": self.send_delay > 0,
            "stale_timeout": self.stale_timeout > 0,
            "damp_timeout": self.damp_timeout > self.stale_timeout,
            "connect_timeout": self.connect_timeout > 0,
            "sync_timeout": self.sync_timeout >= 0,
            "max_step": self.max_step > 0,
            "joint_limit_margin": self.joint_limit_margin >= 0,
            "plausible_joint_margin": self.plausible_joint_margin >= 0,
            "quaternion_tolerance": self.quaternion_tolerance > 0,
            "max_joint_velocity": self.max_joint_velocity > 0,
            "max_gyro": self.max_gyro > 0,
            "implausible_timeout": self.implausible_timeout > 0,
            "max_gain_ratio": self.max_gain_ratio > 0,
        }
        ranges = {"damp_timeout": "> stale_timeout",
                  "joint_limit_margin": ">= 0", "sync_timeout": ">= 0",
                  "plausible_joint_margin": ">= 0"}
        for name, ok in checks.items():
            if not ok:
                raise ConfigError(f"HardwareInterfaceConfig.{name} = {getattr(self, name)}: "
                                  f"must be {ranges.get(name, '> 0')}")


class RobotHardwareInterface(LeafSystem):
    """The robot over a network link, behind the robot-side ports.

    Input `joint_position_command` (nj,) [rad]. Outputs `joint_positions`,
    `joint_velocities`, `imu`, `foot_wrenches`, `tactile_<sheet>` (the newest state, held when
    packets are lost), `hardware_status` (STATUS_FIELDS) and `debug_base_pose` (7,) [xyz,
    quat wxyz] (NaN unless the robot reports one; never read by the controller).
    """

    def __init__(self, config: HardwareInterfaceConfig | None = None, *, period: float,
                 layout: ProtocolLayout | None = None, transport: Transport | None = None,
                 joint_limits: tuple[np.ndarray, np.ndarray] | None = None,
                 key: Key | None = None,
                 gains: tuple[np.ndarray, np.ndarray] | None = None):
        """period [s]: the control period (one receive and one command per period).
        transport: default a UdpTransport bound to config.local_host:local_port that
        accepts datagrams only from config.robot_address. joint_limits: (lower, upper) (nj,)
        [rad], default jvrc1.joint_limits(). key: the link's key (default from
        config.key_file, security.link_key). gains: (kp, kd) (nj,) every command carries
        (None: the robot's own), within config.max_gain_ratio of the nominal gains."""
        from mcc_drake.models import jvrc1

        super().__init__()
        self.config = cfg = config or HardwareInterfaceConfig()
        if not (np.isfinite(period) and period > 0.0):
            raise ConfigError(f"RobotHardwareInterface period = {period!r}: must be > 0 s")
        if not cfg.send_delay < period:
            raise ConfigError(f"HardwareInterfaceConfig.send_delay = {cfg.send_delay}: "
                              f"must be below the control period ({period} s)")
        self.period = float(period)
        self.layout = layout or ProtocolLayout.default()
        self.session = protocol.new_session_id()
        robot = parse_udp_address(cfg.robot_address)
        self.key = key or security.link_key("controller", [robot[0]], cfg.key_file,
                                            cfg.insecure)
        if transport is None:
            host = cfg.local_host or security.route_source(*robot)
            transport = UdpTransport((host, cfg.local_port), peer=robot, accept_from=robot)
        self.transport = transport
        if joint_limits is None:
            limits = jvrc1.joint_limits()
            joint_limits = (np.array([limits[n][0] for n in self.layout.joint_names]),
                            np.array([limits[n][1] for n in self.layout.joint_names]))
        lower, upper = (np.asarray(a, float) for a in joint_limits)
        margin = cfg.joint_limit_margin
        self._q_lower, self._q_upper = lower + margin, upper - margin
        self.plausibility = PlausibilityLimits(
            lower, upper, joint_margin=cfg.plausible_joint_margin,
            quaternion_tolerance=cfg.quaternion_tolerance,
            max_joint_velocity=cfg.max_joint_velocity, max_gyro=cfg.max_gyro)
        self.gains = None if gains is None else check_gains(
            gains, cfg.max_gain_ratio, self.layout.joint_names)
        self._declare_ports()

    def _declare_ports(self) -> None:
        nj, cfg = self.layout.num_joints, self.config
        self._link_index = self.DeclareAbstractState(AbstractValue.Make(
            Link(robot_clock_ages=cfg.sync_timeout == 0)))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._connect)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self._receive)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, cfg.send_delay,
                                                    self._send)
        self.joint_position_command_port = self.DeclareVectorInputPort(
            "joint_position_command", nj)
        ticket = {self.abstract_state_ticket(self._link_index)}
        sizes = {"joint_positions": nj, "joint_velocities": nj, "imu": 10, "foot_wrenches": 12}
        sizes |= {f"tactile_{n}": c for n, c in self.layout.sheet_cells.items()}
        self.output_ports = {}
        for name, size in sizes.items():
            self.output_ports[name] = self.DeclareVectorOutputPort(
                name, size, lambda context, out, name=name: out.SetFromVector(
                    self._measurement(context, name)), prerequisites_of_calc=ticket)
        self.output_ports["hardware_status"] = self.DeclareVectorOutputPort(
            "hardware_status", len(STATUS_FIELDS),
            lambda context, out: out.SetFromVector(self.status(self._link(context))),
            prerequisites_of_calc=ticket)
        self.output_ports["debug_base_pose"] = self.DeclareVectorOutputPort(
            "debug_base_pose", 7, lambda context, out: out.SetFromVector(
                self._debug_pose(context)), prerequisites_of_calc=ticket)
        # The robot clock of the newest state's sensor sample [s] (NaN before the first):
        # the controller's state estimator integrates over robot time (StateEstimator).
        self.output_ports["robot_time"] = self.DeclareVectorOutputPort(
            "robot_time", 1, lambda context, out: out.SetFromVector(
                [self._robot_time(context)]), prerequisites_of_calc=ticket)
        # The mean delay from a sensor sample on the robot to the command computed from it
        # taking effect there [s] (NaN before the first acknowledged command): the
        # estimator predicts its estimate over it (StateEstimator `prediction_horizon`).
        self.output_ports["loop_delay"] = self.DeclareVectorOutputPort(
            "loop_delay", 1, lambda context, out: out.SetFromVector(
                [self._link(context).loop_delay_s]), prerequisites_of_calc=ticket)
        # How far the current control tick started behind the real-time schedule [s]: the
        # MPC skips its DDP iteration on every other tick while it is late (MPC
        # `schedule_lag`), so a controller that cannot keep pace sheds load.
        self.output_ports["schedule_lag"] = self.DeclareVectorOutputPort(
            "schedule_lag", 1, lambda context, out: out.SetFromVector(
                [self._link(context).schedule_lag_s]), prerequisites_of_calc=ticket)

    # ---- outputs ----------------------------------------------------------------------
    def _link(self, context) -> Link:
        return context.get_abstract_state(self._link_index).get_value()

    def _measurement(self, context, name: str) -> np.ndarray:
        s = self._link(context).state
        port = self.output_ports[name]
        if s is None:
            return np.zeros(port.size())
        if name.startswith("tactile_"):
            return s.tactile[name[len("tactile_"):]]
        return getattr(s, name)

    def state_arrival(self, context) -> float:
        """time.monotonic() [s] at which the newest state arrived (its kernel timestamp; NaN
        before the first): what a real-time loop phase-locks its ticks to
        (TickPacer.observe_arrival)."""
        link = self._link(context)
        return math.nan if link.state is None else float(link.arrival)

    def _robot_time(self, context) -> float:
        s = self._link(context).state
        return math.nan if s is None else float(s.t_robot)

    def _debug_pose(self, context) -> np.ndarray:
        s = self._link(context).state
        return np.full(7, np.nan) if s is None else s.debug_base_pose

    def status(self, link: Link, now: float | None = None) -> np.ndarray:
        """The STATUS_FIELDS vector of a link state."""
        now = time.monotonic() if now is None else now
        age = links.state_age(link, now)
        s = link.state
        values = dict(link.counts) | {
            "state_age_s": age,
            "stale": float(age > self.config.stale_timeout),
            "mode_sent": int(link.mode_sent),
            "robot_mode": math.nan if s is None else int(s.robot_mode),
            "state_seq": math.nan if s is None else s.seq,
            "robot_time_s": math.nan if s is None else s.t_robot,
            "packets_rejected": sum(n for r, n in link.rejected.items()
                                    if r not in _NOT_MALFORMED),
            "packets_out_of_order": sum(link.rejected.get(r, 0) for r in _DUPLICATE_REASONS),
            "packets_wrong_source": self.transport.stats.wrong_source,
            "robot_commands_rejected": math.nan if s is None else s.commands_rejected,
            "round_trip_s": link.round_trip_s,
            "ack_delay_s": link.ack_delay_s,
            "safety_stop": float(bool(link.safety_stop)),
            "state_delay_s": links.state_delay(link),
            "loop_delay_s": link.loop_delay_s,
            "schedule_lag_s": link.schedule_lag_s,
            "packets_implausible": sum(link.rejected.get(r, 0) for r in IMPLAUSIBLE_REASONS),
        }
        return np.array([values[name] for name in STATUS_FIELDS], dtype=float)

    def link_report(self, context) -> dict:
        """Counters (rejections by reason), the latched safety stop and the link's events,
        for summary.json (link.report)."""
        return links.report(self._link(context), self.transport.stats)

    # ---- receive ----------------------------------------------------------------------
    def _accept_packets(self, link: Link) -> None:
        """Decode every waiting datagram into `link` (newest valid state wins)."""
        for datagram in self.transport.receive_timed():
            try:
                s = protocol.decode_state(self.layout, datagram.data, self.key)
            except PacketError as e:
                links.count_rejected(link, e.reason, str(e))
                continue
            links.accept_state(link, s, datagram.arrival, session=self.session,
                               limits=self.plausibility, joint_names=self.layout.joint_names)

    def _receive(self, context, state) -> None:
        link = self._link(context).copy()
        self._accept_packets(link)
        deadline = time.monotonic() + self.config.sync_timeout
        while (link.state is not None and link.state.last_command_seq != link.command_seq
               and time.monotonic() < deadline):
            time.sleep(0.0001)
            self._accept_packets(link)
        cfg = self.config
        now = time.monotonic()
        links.update_schedule_lag(link, now, context.get_time())
        link.mode = links.decide_mode(link, now, cfg.stale_timeout, cfg.damp_timeout,
                                      cfg.implausible_timeout)
        state.get_mutable_abstract_state(self._link_index).set_value(link)

    def _connect(self, context, state) -> None:
        """Start this controller's session on the robot (the module docstring)."""
        link = self._link(context).copy()
        link.t0 = time.monotonic()
        deadline = link.t0 + self.config.connect_timeout
        while not link.established and time.monotonic() < deadline:
            if not self._transmit(link, Mode.HOLD, self._hold_target(link)):
                raise ProtocolError(f"cannot reach the robot at {self.config.robot_address}: "
                                    f"{self.transport.stats.last_error} (check the address, "
                                    "or bind the interface that routes to it with --bind)")
            self.transport.wait_readable(0.01)
            self._accept_packets(link)
        if not link.established:
            stats = self.transport.stats
            if link.state is None:
                what = (f"no valid state from the robot at {self.config.robot_address} within "
                        f"{self.config.connect_timeout} s (accepted from {stats.received} "
                        f"datagrams, {sum(link.rejected.values())} rejected")
            else:
                what = (f"the robot at {self.config.robot_address} answers but did not accept "
                        f"this controller's session start within {self.config.connect_timeout}"
                        f" s (another controller in command? it reports "
                        f"{link.state.commands_rejected} commands rejected")
            detail = link.last_error or stats.last_error
            if not stats.received and not detail:
                detail = ("no answer: the robot answers authenticated commands only; check the "
                          "address, that it runs, and that both ends use the same --key-file")
            raise ProtocolError(what + (f": {detail}" if detail else "") + ")")
        state.get_mutable_abstract_state(self._link_index).set_value(link)

    # ---- send -------------------------------------------------------------------------
    def _hold_target(self, link: Link) -> np.ndarray:
        """Targets carried by HOLD / DAMP (ignored by the robot, finite by the protocol)."""
        if link.q_sent is not None:
            return link.q_sent
        if link.state is not None:
            return np.clip(link.state.joint_positions, self._q_lower, self._q_upper)
        return np.clip(np.zeros(self.layout.num_joints), self._q_lower, self._q_upper)

    def safe_target(self, q_cmd: np.ndarray, q_base: np.ndarray) -> tuple[np.ndarray, bool]:
        """q_cmd made safe relative to the last target q_base: non-finite -> q_base, clipped
        to the limits and to max_step from q_base. Returns (target, changed)."""
        q = np.where(np.isfinite(q_cmd), q_cmd, q_base)
        step = self.config.max_step
        q = np.clip(q, q_base - step, q_base + step)
        q = np.clip(q, self._q_lower, self._q_upper)
        return q, not np.array_equal(q, q_cmd)

    def _send(self, context, state) -> None:
        link = self._link(context).copy()
        mode = link.mode
        if mode == Mode.RUN:
            if link.q_sent is None:  # the first RUN starts from the measured posture
                link.q_sent = np.clip(link.state.joint_positions, self._q_lower, self._q_upper)
            q_cmd = np.asarray(self.joint_position_command_port.Eval(context), float)
            q, changed = self.safe_target(q_cmd, link.q_sent)
            link.counts["commands_sanitized"] += int(changed)
            link.q_sent = q
        else:
            q = self._hold_target(link)
        self._transmit(link, mode, q)
        state.get_mutable_abstract_state(self._link_index).set_value(link)

    def _transmit(self, link: Link, mode: Mode, q: np.ndarray) -> bool:
        """Send one command; False when the send failed (link.record_send)."""
        link.command_seq += 1
        now = time.monotonic()
        s = link.state
        kp, kd = self.gains if self.gains is not None else (None, None)
        command = JointCommand(seq=link.command_seq, state_seq=0 if s is None else s.seq,
                               t_controller=now, mode=mode, q_target=q, kp=kp, kd=kd,
                               state_age=math.nan if s is None else now - link.arrival,
                               session=self.session, peer_session=link.robot_session or 0,
                               session_start=not link.established)
        data = protocol.encode_command(self.layout, command, self.key)
        sent = self.transport.send(data)
        links.record_send(link, now, sent, self.transport.stats.last_error)
        if sent:
            link.counts["commands_sent"] += 1
            # Kept 0.25 s (50 commands): an acknowledgement comes within a few periods.
            link.send_wall = {k: v for k, v in link.send_wall.items() if now - v < 0.25}
            link.send_answers = {k: v for k, v in link.send_answers.items()
                                 if k in link.send_wall}
            link.send_wall[link.command_seq] = now
            link.send_answers[link.command_seq] = math.nan if s is None else s.t_robot
        if mode == Mode.RUN and not link.first_run_seq:
            link.first_run_seq = link.command_seq
        link.mode_sent = mode
        return sent

    def send_final(self, context, mode: Mode = Mode.HOLD) -> None:
        """Send one last HOLD (or DAMP) command at the end of a run (a few copies, against
        loss); the robot's own timeouts take over afterwards."""
        link = self._link(context).copy()
        for _ in range(3):
            self._transmit(link, mode, self._hold_target(link))
        context.SetAbstractState(self._link_index, link)

    def close(self) -> None:
        self.transport.close()


def check_gains(gains, max_ratio: float, joint_names: tuple[str, ...]
                ) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kd) as arrays, each within [0, max_ratio x jvrc1.SERVO_GAINS]; ConfigError naming
    the first joint outside."""
    from mcc_drake.models import jvrc1

    nominal = np.array([jvrc1.SERVO_GAINS[n] for n in joint_names])
    out = []
    for k, (name, value) in enumerate(zip(("kp", "kd"), gains, strict=True)):
        a = np.asarray(value, float)
        if a.shape != (len(joint_names),):
            raise ConfigError(f"gains {name}: expected {len(joint_names)} values")
        bound = max_ratio * nominal[:, k]
        bad = np.flatnonzero(~np.isfinite(a) | (a < 0) | (a > bound))
        if bad.size:
            i = int(bad[0])
            raise ConfigError(f"gains {name} of {joint_names[i]} = {a[i]:g}: must be in [0, "
                              f"{bound[i]:g}] (max_gain_ratio {max_ratio} x nominal)")
        out.append(a)
    return out[0], out[1]
