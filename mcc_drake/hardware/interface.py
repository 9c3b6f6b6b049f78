"""RobotHardwareInterface: a real (or emulated) robot behind the robot-side ports.

The system has the ports of docs/INTERFACES.md "Robot-side ports" (no `true_*` ports), so
`ConnectRobotAndController` wires it like MujocoRobot. Two periodic unrestricted updates per
control period:

- at t_k (offset 0) `receive`: drain the transport, decode every datagram, keep the newest
  valid state (by sequence number), count and drop malformed, duplicate and out-of-order
  packets. The controller's discrete updates at t_k run after it (Drake handles unrestricted
  before discrete updates), so they see the newest state;
- at t_k + send_delay `send`: evaluate `joint_position_command` (now computed from that state)
  and send it. The command is made safe first: a non-finite entry is replaced by the last sent
  target, every target is clipped to the joint limits (minus a margin) and to `max_step` from
  the last sent target. When the newest state is older than `stale_timeout` (wall clock) the
  interface sends HOLD, beyond `damp_timeout` DAMP, and says so (log warning, status port);
  motion resumes from the measured posture when fresh state comes back.

Before the first tick an initialization event waits (sending HOLD so that the robot learns
where to publish) for the first valid state, up to `connect_timeout`, so every stage
initializes from real measurements.

The transport (a socket) lives on self: an I/O resource cannot be in a Context, so one
interface serves one Context. Everything else is in the Context (abstract state `link`).
Wall-clock time comes from time.monotonic(): staleness is a property of the real link.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from mcc_drake.errors import ConfigError, ProtocolError
from mcc_drake.hardware import protocol
from mcc_drake.hardware.protocol import JointCommand, Mode, ProtocolLayout, RobotState
from mcc_drake.hardware.transport import Transport, UdpTransport, parse_udp_address

_log = logging.getLogger(__name__)

#: Entries of the `hardware_status` output port, in order.
STATUS_FIELDS = (
    "state_age_s",  # wall time since the newest valid state [s] (inf: none yet)
    "stale",  # 1 when state_age_s > stale_timeout
    "mode_sent",  # Mode of the last command sent (0 hold, 1 run, 2 damp)
    "robot_mode",  # Mode the robot reports
    "state_seq",  # sequence number of the newest state
    "robot_time_s",  # robot clock of the newest state [s]
    "states_received",  # valid state packets accepted
    "packets_rejected",  # malformed packets (ProtocolError) dropped
    "packets_out_of_order",  # valid but old or duplicate state packets dropped
    "packets_wrong_source",  # datagrams from another address dropped by the transport
    "commands_sent",
    "commands_sanitized",  # commands with a non-finite entry, clipped or rate limited
    "robot_commands_rejected",  # what the robot reports it rejected
    "round_trip_s",  # last command -> acknowledging state, minus the robot's hold time [s]
    "ack_delay_s",  # last command -> first state acknowledging it [s]
    "stale_events",  # times the link went stale
)
STATUS_INDEX = {name: i for i, name in enumerate(STATUS_FIELDS)}


@dataclass
class HardwareInterfaceConfig:
    """The link to the robot and the interface's safety limits."""

    # Robot address, udp://HOST:PORT.
    robot_address: str = "udp://127.0.0.1:15000"
    # Local address the interface binds (loopback by default; port 0: any free port).
    local_host: str = "127.0.0.1"
    local_port: int = 0
    # Control period [s], > 0 (one command per period).
    control_period: float = 0.005
    # Delay of the send after the receive within a period [s], in (0, control_period).
    send_delay: float = 1e-4
    # State older than this (wall clock) stops motion: HOLD is sent [s], > 0.
    stale_timeout: float = 0.05
    # State older than this: DAMP is sent [s], > stale_timeout.
    damp_timeout: float = 1.0
    # Time to wait for the first state before the run starts [s], > 0.
    connect_timeout: float = 10.0
    # At each receive, wait up to this long for the state acknowledging the last command
    # [s], >= 0 (0: never wait). For a robot in lockstep (the emulator's test mode).
    sync_timeout: float = 0.0
    # Largest change of a joint target between two commands [rad], > 0.
    max_step: float = 0.05
    # Targets are clipped to the joint limits shrunk by this margin [rad], >= 0.
    joint_limit_margin: float = 0.01

    def __post_init__(self) -> None:
        parse_udp_address(self.robot_address)
        checks = {
            "control_period": self.control_period > 0,
            "send_delay": 0 < self.send_delay < self.control_period,
            "stale_timeout": self.stale_timeout > 0,
            "damp_timeout": self.damp_timeout > self.stale_timeout,
            "connect_timeout": self.connect_timeout > 0,
            "sync_timeout": self.sync_timeout >= 0,
            "max_step": self.max_step > 0,
            "joint_limit_margin": self.joint_limit_margin >= 0,
        }
        ranges = {"send_delay": "in (0, control_period)", "damp_timeout": "> stale_timeout",
                  "joint_limit_margin": ">= 0", "sync_timeout": ">= 0"}
        for name, ok in checks.items():
            if not ok:
                raise ConfigError(f"HardwareInterfaceConfig.{name} = {getattr(self, name)}: "
                                  f"must be {ranges.get(name, '> 0')}")


@dataclass
class _Link:
    """Everything the interface remembers between ticks (abstract state)."""

    state: RobotState | None = None
    state_wall: float = -math.inf  # monotonic time the newest state arrived
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("states_received", "packets_rejected", "packets_out_of_order", "commands_sent",
         "commands_sanitized", "stale_events"), 0))
    last_error: str = ""
    command_seq: int = 0
    mode_sent: Mode = Mode.HOLD
    q_sent: np.ndarray | None = None  # last RUN target sent
    send_wall: dict[int, float] = field(default_factory=dict)  # command seq -> send time
    round_trip_s: float = math.nan
    ack_delay_s: float = math.nan


def _newer(seq: int, than: int) -> bool:
    """seq is after `than` in wrapping 32-bit sequence arithmetic."""
    return 0 < ((seq - than) & 0xFFFFFFFF) < 0x80000000


class RobotHardwareInterface(LeafSystem):
    """The robot over a network link, behind the robot-side ports.

    Input `joint_position_command` (nj,) [rad]. Outputs `joint_positions`,
    `joint_velocities`, `imu`, `foot_wrenches`, `tactile_<sheet>` (the newest state, held when
    packets are lost), `hardware_status` (STATUS_FIELDS) and `debug_base_pose` (7,) [xyz,
    quat wxyz] (NaN unless the robot reports one; never read by the controller).
    """

    def __init__(self, config: HardwareInterfaceConfig | None = None, *,
                 layout: ProtocolLayout | None = None, transport: Transport | None = None,
                 joint_limits: tuple[np.ndarray, np.ndarray] | None = None):
        """transport: default a UdpTransport bound to config.local_host:local_port that
        accepts datagrams only from config.robot_address. joint_limits: (lower, upper) (nj,)
        [rad], default jvrc1.joint_limits()."""
        super().__init__()
        self.config = config or HardwareInterfaceConfig()
        self.layout = layout or ProtocolLayout.default()
        robot = parse_udp_address(self.config.robot_address)
        self.transport = transport or UdpTransport(
            (self.config.local_host, self.config.local_port), peer=robot, accept_from=robot)
        if joint_limits is None:
            from mcc_drake.models import jvrc1

            limits = jvrc1.joint_limits()
            joint_limits = (np.array([limits[n][0] for n in self.layout.joint_names]),
                            np.array([limits[n][1] for n in self.layout.joint_names]))
        margin = self.config.joint_limit_margin
        self._q_lower = np.asarray(joint_limits[0], float) + margin
        self._q_upper = np.asarray(joint_limits[1], float) - margin
        self._declare_ports()

    def _declare_ports(self) -> None:
        nj, cfg = self.layout.num_joints, self.config
        self._link_index = self.DeclareAbstractState(AbstractValue.Make(_Link()))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._connect)
        self.DeclarePeriodicUnrestrictedUpdateEvent(cfg.control_period, 0.0, self._receive)
        self.DeclarePeriodicUnrestrictedUpdateEvent(cfg.control_period, cfg.send_delay,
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

    # ---- outputs ----------------------------------------------------------------------
    def _link(self, context) -> _Link:
        return context.get_abstract_state(self._link_index).get_value()

    def _mutable_copy(self, context) -> _Link:
        """A copy of the Context's link whose containers may be changed."""
        link = copy.copy(self._link(context))
        link.counts, link.send_wall = dict(link.counts), dict(link.send_wall)
        return link

    def _measurement(self, context, name: str) -> np.ndarray:
        s = self._link(context).state
        port = self.output_ports[name]
        if s is None:
            return np.zeros(port.size())
        if name.startswith("tactile_"):
            return s.tactile[name[len("tactile_"):]]
        return getattr(s, name)

    def _debug_pose(self, context) -> np.ndarray:
        s = self._link(context).state
        return np.full(7, np.nan) if s is None else s.debug_base_pose

    def status(self, link: _Link, now: float | None = None) -> np.ndarray:
        """The STATUS_FIELDS vector of a link state."""
        now = time.monotonic() if now is None else now
        age = now - link.state_wall
        s = link.state
        values = dict(link.counts) | {
            "state_age_s": age,
            "stale": float(age > self.config.stale_timeout),
            "mode_sent": int(link.mode_sent),
            "robot_mode": math.nan if s is None else int(s.robot_mode),
            "state_seq": math.nan if s is None else s.seq,
            "robot_time_s": math.nan if s is None else s.t_robot,
            "packets_wrong_source": self.transport.stats.wrong_source,
            "robot_commands_rejected": math.nan if s is None else s.commands_rejected,
            "round_trip_s": link.round_trip_s,
            "ack_delay_s": link.ack_delay_s,
        }
        return np.array([values[name] for name in STATUS_FIELDS], dtype=float)

    # ---- receive ----------------------------------------------------------------------
    def _accept_packets(self, link: _Link) -> None:
        """Decode every waiting datagram into `link` (newest valid state wins)."""
        for data in self.transport.receive_all():
            now = time.monotonic()
            try:
                s = protocol.decode_state(self.layout, data)
            except ProtocolError as e:
                link.counts["packets_rejected"] += 1
                if str(e) != link.last_error:
                    _log.warning("hardware: dropped a packet: %s", e)
                link.last_error = str(e)
                continue
            fresh = now - link.state_wall <= self.config.stale_timeout
            # An old sequence number on a fresh link is a duplicate or reordered packet; on a
            # stale link it is a restarted robot, whose new numbering is accepted.
            if link.state is not None and fresh and not _newer(s.seq, link.state.seq):
                link.counts["packets_out_of_order"] += 1
                continue
            link.state, link.state_wall = s, now
            link.counts["states_received"] += 1
            sent = link.send_wall.pop(s.last_command_seq, None)
            if sent is not None:
                link.ack_delay_s = now - sent
                age = s.command_age if math.isfinite(s.command_age) else 0.0
                link.round_trip_s = max(now - sent - age, 0.0)

    def _receive(self, context, state) -> None:
        link = self._mutable_copy(context)
        self._accept_packets(link)
        deadline = time.monotonic() + self.config.sync_timeout
        while (link.state is not None and link.state.last_command_seq != link.command_seq
               and time.monotonic() < deadline):
            time.sleep(0.0001)
            self._accept_packets(link)
        state.get_mutable_abstract_state(self._link_index).set_value(link)

    def _connect(self, context, state) -> None:
        link = self._mutable_copy(context)
        deadline = time.monotonic() + self.config.connect_timeout
        while link.state is None and time.monotonic() < deadline:
            self._transmit(link, Mode.HOLD, self._hold_target(link))
            time.sleep(0.01)
            self._accept_packets(link)
        if link.state is None:
            raise ProtocolError(
                f"no valid state from the robot at {self.config.robot_address} within "
                f"{self.config.connect_timeout} s (accepted from {self.transport.stats.received}"
                f" datagrams, {link.counts['packets_rejected']} malformed"
                + (f": {link.last_error}" if link.last_error else "") + ")")
        state.get_mutable_abstract_state(self._link_index).set_value(link)

    # ---- send -------------------------------------------------------------------------
    def _hold_target(self, link: _Link) -> np.ndarray:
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
        link = self._mutable_copy(context)
        age = time.monotonic() - link.state_wall
        if age > self.config.damp_timeout:
            mode = Mode.DAMP
        elif age > self.config.stale_timeout:
            mode = Mode.HOLD
        else:
            mode = Mode.RUN
        if mode != link.mode_sent:
            if mode == Mode.RUN:
                _log.warning("hardware: state fresh again: resuming motion from the measured "
                             "posture")
            else:
                if link.mode_sent == Mode.RUN:
                    link.counts["stale_events"] += 1
                _log.warning("hardware: no state for %.3f s: commanding %s", age, mode.name)
        if mode == Mode.RUN:
            if link.mode_sent != Mode.RUN or link.q_sent is None:
                link.q_sent = np.clip(link.state.joint_positions, self._q_lower, self._q_upper)
            q_cmd = np.asarray(self.joint_position_command_port.Eval(context), float)
            q, changed = self.safe_target(q_cmd, link.q_sent)
            link.counts["commands_sanitized"] += int(changed)
            link.q_sent = q
        else:
            q = self._hold_target(link)
        self._transmit(link, mode, q)
        state.get_mutable_abstract_state(self._link_index).set_value(link)

    def _transmit(self, link: _Link, mode: Mode, q: np.ndarray) -> None:
        link.command_seq = (link.command_seq + 1) & 0xFFFFFFFF or 1
        command = JointCommand(seq=link.command_seq,
                               state_seq=0 if link.state is None else link.state.seq,
                               t_controller=time.monotonic(), mode=mode, q_target=q)
        data = protocol.encode_command(self.layout, command)
        now = time.monotonic()
        if self.transport.send(data):
            link.counts["commands_sent"] += 1
            link.send_wall = {k: v for k, v in link.send_wall.items() if now - v < 1.0}
            link.send_wall[link.command_seq] = now
        link.mode_sent = mode

    def send_final(self, context, mode: Mode = Mode.HOLD) -> None:
        """Send one last HOLD (or DAMP) command at the end of a run (a few copies, against
        loss); the robot's own timeouts take over afterwards."""
        link = self._mutable_copy(context)
        for _ in range(3):
            self._transmit(link, mode, self._hold_target(link))
        context.SetAbstractState(self._link_index, link)

    def close(self) -> None:
        self.transport.close()
