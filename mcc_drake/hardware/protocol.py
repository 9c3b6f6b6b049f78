"""The wire protocol between the controller and the robot's low-level computer (version 3).

Two fixed-size datagrams, every field little-endian, documented in docs/hardware_protocol.md:

- `RobotState`, robot -> controller, at the robot's rate (default 200 Hz);
- `JointCommand`, controller -> robot, once per control tick.

Sizes follow from the robot description (`ProtocolLayout`: jvrc1.JOINT_NAMES and the cells of
every sheet of tactile_layout.TACTILE_SHEETS). The header carries a 32-bit layout id (CRC32 of
the joint names and the sheet names and sizes), so two programs built from different robot
descriptions reject each other's packets instead of misreading them; the sender's session id
(random per process start) and the peer session id the packet is addressed to (the receiver's
session; 0 when not known yet), so either end tells a restarted peer, and packets of another
session, from its own; and a 64-bit sequence number that starts at 1 and never wraps.

Version 3 (after 2): every packet ends with an HMAC-SHA256 tag (RFC 2104, truncated to 128
bits as HMAC-SHA-256-128 of RFC 4868, so that a state still fits one Ethernet frame) over
everything before it, under a key shared by both ends (`Key`); the peer session field; 64-bit
sequence numbers; the command's session-start flag; the debug base pose as float32. Without a
key (simulation on loopback, security.py) the tag is computed with the empty key and the
KEYED flag is clear: an integrity check, not authentication.

`encode_*` / `decode_*` are pure functions. A malformed packet (length, magic, version, layout,
tag, a non-finite value where one is not allowed, an unknown mode) raises PacketError (a
ProtocolError) with a message naming what is wrong and a short `reason` code (REJECT_REASONS)
by which receivers count the packets they drop. Sequence numbers, sessions and the
plausibility of the values are the receivers' business (link.py, low_level.py,
plausibility.py).
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import secrets
import struct
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from mcc_drake.errors import ProtocolError

VERSION = 3
STATE_MAGIC = b"MCST"
COMMAND_MAGIC = b"MCCM"

# magic, version, flags, layout id, session, peer session, sequence number.
_HEADER = struct.Struct("<4sHHIIIQ")
#: Byte offset of the u16 version field (a relay rewrites it to test the version check).
VERSION_OFFSET = 4
#: Bytes of the HMAC-SHA256 tag at the end of every packet (HMAC-SHA-256-128, RFC 4868).
TAG_SIZE = 16

# Flags of both packets: the tag is keyed (clear: computed with the empty key).
FLAG_KEYED = 0x8000
# State flags.
STATE_HAS_DEBUG_POSE = 0x1
# Command flags.
COMMAND_HAS_GAINS = 0x1
# The command asks the robot to start a controller session (low_level.py).
COMMAND_SESSION_START = 0x2


#: Reason codes of PacketError, the keys under which receivers count rejected packets.
REJECT_REASONS = ("truncated", "length", "magic", "version", "layout", "bad_tag",
                  "non_finite", "mode", "gains")


class PacketError(ProtocolError):
    """A received packet is malformed; `reason` is one of REJECT_REASONS (or, for the
    receivers' own checks, a reason of link.py / plausibility.py / low_level.py)."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def new_session_id() -> int:
    """A random non-zero 32-bit session id (one per process start of either end)."""
    return secrets.randbits(32) or 1


class Key:
    """The shared secret of a link (security.load_key reads it from a key file), or none.

    `Key(None)`: no key (simulation on loopback): tags use the empty key and the KEYED flag
    is clear, so a keyed receiver refuses them and says why."""

    def __init__(self, secret: bytes | None):
        self._secret = secret or b""
        self.keyed = secret is not None

    def __repr__(self) -> str:  # never print the secret
        return f"Key({'keyed' if self.keyed else 'none'})"

    def tag(self, data: bytes) -> bytes:
        return hmac.new(self._secret, data, hashlib.sha256).digest()[:TAG_SIZE]

    def verify(self, data: bytes, kind: str, flags: int, seq: int) -> None:
        """PacketError("bad_tag") unless the packet's trailing tag is right for this key."""
        if bool(flags & FLAG_KEYED) != self.keyed:
            why = ("unauthenticated packet: the sender has no key (give both ends the same "
                   "--key-file)" if self.keyed else
                   "authenticated packet, but this end has no key (--key-file)")
            raise PacketError("bad_tag", f"{kind} packet seq {seq}: {why}")
        body, tag = data[:-TAG_SIZE], data[-TAG_SIZE:]
        if not hmac.compare_digest(self.tag(body), tag):
            raise PacketError("bad_tag", f"{kind} packet seq {seq}: bad authentication tag "
                              "(corrupted, forged, or another key)")


#: No key: the tag is an integrity check only (loopback simulation).
NO_KEY = Key(None)


class Mode(enum.IntEnum):
    """What the robot's low-level controller does with a command (and reports it does)."""

    # Servo to the last applied position target, ignoring this command's targets.
    HOLD = 0
    # Servo to this command's targets.
    RUN = 1
    # Zero stiffness, joint damping only (the robot sinks slowly instead of falling stiffly).
    DAMP = 2


@dataclass
class RobotState:
    """One robot -> controller packet. Arrays in the robot-side port conventions of
    docs/INTERFACES.md (SI units, JOINT_NAMES order)."""

    # Packet sequence number: 1, 2, ... within the robot's session (never wraps).
    seq: int
    # Robot clock [s] at the measurement (monotonic while the robot runs).
    t_robot: float
    joint_positions: np.ndarray  # (nj,) [rad]
    joint_velocities: np.ndarray  # (nj,) [rad/s]
    imu: np.ndarray  # (10,) [quat wxyz, gyro [rad/s], specific force [m/s^2]] in the IMU frame
    foot_wrenches: np.ndarray  # (12,) [left (moment, force), right] in the sensor frames [N m, N]
    tactile: dict[str, np.ndarray]  # sheet -> (n_cells,) raw intensities
    # Mode the robot is in now.
    robot_mode: Mode = Mode.HOLD
    # Sequence number of the last command the robot applied (0: none yet).
    last_command_seq: int = 0
    # Commands the robot rejected since it started (limits, step, malformed, replays).
    commands_rejected: int = 0
    # Time from the robot's receipt of command `last_command_seq` to this packet [s] (NaN:
    # unknown): subtracted from the controller's send -> acknowledge time, it gives the
    # network round trip.
    command_age: float = float("nan")
    # Optional debug field: base pose [xyz, quat wxyz] from a simulator or motion capture;
    # NaN (flag clear) when the robot does not know it. Never read by the controller.
    debug_base_pose: np.ndarray = field(default_factory=lambda: np.full(7, np.nan))
    # The robot process's session id (new at each start of the robot's software).
    session: int = 0
    # The controller session this state is addressed to (0: none).
    peer_session: int = 0


@dataclass
class JointCommand:
    """One controller -> robot packet."""

    # Packet sequence number: 1, 2, ... within the controller's session (never wraps).
    seq: int
    # Sequence number of the state packet this command was computed from (0: none).
    state_seq: int
    # Controller clock [s] when sent.
    t_controller: float
    mode: Mode
    # (nj,) joint position targets [rad], finite (also in HOLD / DAMP: the last sent ones).
    q_target: np.ndarray
    # Optional servo gains (nj,) [N m/rad], [N m s/rad]; None: the robot's own gains.
    kp: np.ndarray | None = None
    kd: np.ndarray | None = None
    # Time from the controller's receipt of state `state_seq` to this packet [s] (NaN:
    # unknown): the controller's hold, subtracted by the robot when it measures the round trip.
    state_age: float = float("nan")
    # The controller process's session id (new at each start of the controller).
    session: int = 0
    # The robot session this command is addressed to (0: not known yet, a session request).
    peer_session: int = 0
    # Asks the robot to make this the controller session in command (low_level.py).
    session_start: bool = False


def _layout_id(joint_names, sheet_cells) -> int:
    text = ",".join(joint_names) + ";" + ",".join(f"{n}:{c}" for n, c in sheet_cells.items())
    return zlib.crc32(text.encode())


class ProtocolLayout:
    """Field offsets of both packets for one robot description."""

    def __init__(self, joint_names: tuple[str, ...], sheet_cells: Mapping[str, int]):
        self.joint_names = tuple(joint_names)
        self.sheet_cells = dict(sheet_cells)
        self.num_joints = len(self.joint_names)
        self.layout_id = _layout_id(self.joint_names, self.sheet_cells)
        nj, nt = self.num_joints, sum(self.sheet_cells.values())
        # After the header: t_robot, mode (u8), 3 pad bytes, commands rejected (u32),
        # last_command_seq (u64), command_age (float32).
        self._state_meta = struct.Struct("<dB3xIQf")
        self.num_state_floats = 2 * nj + 10 + 12  # q, v, imu, F/T (float64)
        self.num_tactile = nt  # float32
        # debug base pose: 7 float32
        self.state_size = (_HEADER.size + self._state_meta.size + 8 * self.num_state_floats
                           + 4 * 7 + 4 * nt + TAG_SIZE)
        # After the header: state_seq (u64), t_controller, mode (u8), 3 pad bytes, state_age.
        self._command_meta = struct.Struct("<QdB3xf")
        self.command_size = _HEADER.size + self._command_meta.size + 8 * 3 * nj + TAG_SIZE

    @classmethod
    def default(cls) -> ProtocolLayout:
        """The layout of JVRC1 with the project's tactile sheets."""
        from mcc_drake.models import jvrc1
        from mcc_drake.models.tactile_layout import TACTILE_SHEETS

        return cls(jvrc1.JOINT_NAMES, {n: s.rows * s.cols for n, s in TACTILE_SHEETS.items()})

    @cached_property
    def state_slices(self) -> dict[str, slice]:
        """Name -> slice of the float64 block of a state packet."""
        nj, out, start = self.num_joints, {}, 0
        for name, size in (("joint_positions", nj), ("joint_velocities", nj), ("imu", 10),
                           ("foot_wrenches", 12)):
            out[name] = slice(start, start + size)
            start += size
        return out

    @cached_property
    def tactile_slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, n in self.sheet_cells.items():
            out[name] = slice(start, start + n)
            start += n
        return out


# ---- helpers ----------------------------------------------------------------------------
def _vector(name: str, value, size: int, *, finite: bool = True) -> np.ndarray:
    a = np.asarray(value, dtype=float).ravel()
    if a.shape != (size,):
        raise ProtocolError(f"{name}: expected {size} values, got {a.size}")
    if finite and not np.isfinite(a).all():
        bad = np.flatnonzero(~np.isfinite(a))
        raise ProtocolError(f"{name}: non-finite value at index {bad[:5].tolist()}")
    return a


def _check_frame(data: bytes, kind: str, magic: bytes, size: int, layout: ProtocolLayout,
                 key: Key | None) -> tuple[int, int, int, int]:
    """Length, magic, version, layout id and tag of a packet -> (flags, session, peer, seq).
    key None: the tag is not checked (a passive observer such as the fault relay)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise PacketError("length", f"{kind} packet: expected bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) < _HEADER.size:
        raise PacketError("truncated", f"{kind} packet: truncated header ({len(data)} bytes)")
    got_magic, version, flags, layout_id, session, peer, seq = _HEADER.unpack_from(data)
    if got_magic != magic:
        raise PacketError("magic", f"{kind} packet: bad magic {got_magic!r} (expected "
                          f"{magic!r})")
    if version != VERSION:
        raise PacketError("version", f"{kind} packet: unsupported protocol version {version} "
                          f"(this build speaks version {VERSION})")
    if len(data) != size:
        raise PacketError("length", f"{kind} packet: wrong length {len(data)} bytes (expected "
                          f"{size})")
    if layout_id != layout.layout_id:
        raise PacketError("layout", f"{kind} packet: robot description mismatch (layout id "
                          f"{layout_id:#010x}, expected {layout.layout_id:#010x})")
    if key is not None:
        key.verify(data, kind, flags, seq)
    return flags, session, peer, seq


def _mode(value: int, kind: str) -> Mode:
    try:
        return Mode(value)
    except ValueError:
        raise PacketError("mode", f"{kind} packet: unknown mode {value} (known: "
                          f"{', '.join(f'{m.value}={m.name}' for m in Mode)})") from None


def _header(magic: bytes, flags: int, layout: ProtocolLayout, key: Key, session: int,
            peer: int, seq: int) -> bytearray:
    if not 0 < seq < 2**64:
        raise ProtocolError(f"sequence number {seq}: must be in 1 .. 2^64 - 1")
    return bytearray(_HEADER.pack(magic, VERSION, flags | (FLAG_KEYED if key.keyed else 0),
                                  layout.layout_id, session & 0xFFFFFFFF, peer & 0xFFFFFFFF,
                                  seq))


def seal(data: bytes, key: Key) -> bytes:
    """The packet with its trailing tag recomputed under `key` (for tools and tests that edit
    a field on purpose: only the edited field is then wrong)."""
    return _seal(bytearray(data[: len(data) - TAG_SIZE]), key)


def _seal(header_and_body: bytearray, key: Key) -> bytes:
    header_and_body += key.tag(bytes(header_and_body))
    return bytes(header_and_body)


# ---- state ------------------------------------------------------------------------------
def encode_state(layout: ProtocolLayout, state: RobotState, key: Key) -> bytes:
    """RobotState -> bytes (layout.state_size). Raises ProtocolError on wrong sizes or NaN."""
    S = layout.state_slices
    floats = np.empty(layout.num_state_floats)
    for name in ("joint_positions", "joint_velocities", "imu", "foot_wrenches"):
        floats[S[name]] = _vector(name, getattr(state, name), S[name].stop - S[name].start)
    pose = _vector("debug_base_pose", state.debug_base_pose, 7, finite=False)
    has_pose = bool(np.isfinite(pose).all())
    if set(state.tactile) != set(layout.sheet_cells):
        raise ProtocolError(f"tactile: sheets {sorted(state.tactile)} do not match the layout's "
                            f"{sorted(layout.sheet_cells)}")
    cells = np.empty(layout.num_tactile, dtype="<f4")
    for name, rows in layout.tactile_slices.items():
        cells[rows] = _vector(f"tactile_{name}", state.tactile[name], rows.stop - rows.start)
    out = _header(STATE_MAGIC, STATE_HAS_DEBUG_POSE if has_pose else 0, layout, key,
                  state.session, state.peer_session, state.seq)
    out += layout._state_meta.pack(float(state.t_robot), int(state.robot_mode),
                                   state.commands_rejected & 0xFFFFFFFF,
                                   int(state.last_command_seq), float(state.command_age))
    out += floats.astype("<f8").tobytes()
    out += (pose if has_pose else np.full(7, np.nan)).astype("<f4").tobytes()
    out += cells.tobytes()
    return _seal(out, key)


def decode_state(layout: ProtocolLayout, data: bytes, key: Key | None) -> RobotState:
    """bytes -> RobotState; PacketError naming what is wrong with a malformed packet (key None:
    the tag is not checked, for a passive observer only)."""
    flags, session, peer, seq = _check_frame(data, "state", STATE_MAGIC, layout.state_size,
                                             layout, key)
    offset = _HEADER.size
    t_robot, mode, rejected, last_cmd, command_age = layout._state_meta.unpack_from(data,
                                                                                    offset)
    offset += layout._state_meta.size
    floats = np.frombuffer(data, "<f8", layout.num_state_floats, offset).astype(float)
    offset += 8 * layout.num_state_floats
    pose = np.frombuffer(data, "<f4", 7, offset).astype(float)
    offset += 4 * 7
    cells = np.frombuffer(data, "<f4", layout.num_tactile, offset).astype(float)
    if not np.isfinite(t_robot):
        raise PacketError("non_finite", f"state packet seq {seq}: non-finite robot timestamp")
    S = layout.state_slices
    arrays = {}
    for name in ("joint_positions", "joint_velocities", "imu", "foot_wrenches"):
        arrays[name] = floats[S[name]]
        if not np.isfinite(arrays[name]).all():
            bad = np.flatnonzero(~np.isfinite(arrays[name]))
            raise PacketError("non_finite", f"state packet seq {seq}: non-finite {name} at "
                              f"index {bad[:5].tolist()}")
    if not np.isfinite(cells).all():
        bad = np.flatnonzero(~np.isfinite(cells))
        sheet = next(n for n, r in layout.tactile_slices.items() if r.start <= bad[0] < r.stop)
        raise PacketError("non_finite", f"state packet seq {seq}: non-finite tactile cell in "
                          f"sheet {sheet}")
    if not flags & STATE_HAS_DEBUG_POSE:
        pose = np.full(7, np.nan)
    return RobotState(
        seq=seq, t_robot=t_robot, robot_mode=_mode(mode, "state"), last_command_seq=last_cmd,
        commands_rejected=rejected, command_age=command_age, debug_base_pose=pose,
        session=session, peer_session=peer,
        tactile={n: cells[r] for n, r in layout.tactile_slices.items()}, **arrays)


# ---- command ----------------------------------------------------------------------------
def encode_command(layout: ProtocolLayout, command: JointCommand, key: Key) -> bytes:
    """JointCommand -> bytes (layout.command_size). Raises ProtocolError on NaN targets,
    wrong sizes, or gains given for only one of kp / kd."""
    nj = layout.num_joints
    q = _vector("q_target", command.q_target, nj)
    if (command.kp is None) != (command.kd is None):
        raise ProtocolError("gains: give both kp and kd, or neither")
    has_gains = command.kp is not None
    if has_gains:
        kp, kd = _vector("kp", command.kp, nj), _vector("kd", command.kd, nj)
        if (kp < 0).any() or (kd < 0).any():
            raise ProtocolError("gains: kp and kd must be >= 0")
    else:
        kp = kd = np.zeros(nj)
    flags = ((COMMAND_HAS_GAINS if has_gains else 0)
             | (COMMAND_SESSION_START if command.session_start else 0))
    out = _header(COMMAND_MAGIC, flags, layout, key, command.session, command.peer_session,
                  command.seq)
    out += layout._command_meta.pack(int(command.state_seq), float(command.t_controller),
                                     int(Mode(command.mode)), float(command.state_age))
    out += np.concatenate([q, kp, kd]).astype("<f8").tobytes()
    return _seal(out, key)


def decode_command(layout: ProtocolLayout, data: bytes, key: Key | None) -> JointCommand:
    """bytes -> JointCommand; PacketError naming what is wrong with a malformed packet (key
    None: the tag is not checked, for a passive observer only)."""
    flags, session, peer, seq = _check_frame(data, "command", COMMAND_MAGIC,
                                             layout.command_size, layout, key)
    offset = _HEADER.size
    state_seq, t_controller, mode, state_age = layout._command_meta.unpack_from(data, offset)
    offset += layout._command_meta.size
    nj = layout.num_joints
    values = np.frombuffer(data, "<f8", 3 * nj, offset).astype(float)
    q, kp, kd = values[:nj], values[nj: 2 * nj], values[2 * nj:]
    if not np.isfinite(q).all():
        bad = np.flatnonzero(~np.isfinite(q))
        raise PacketError("non_finite", f"command packet seq {seq}: non-finite q_target at "
                          f"joint {layout.joint_names[bad[0]]}")
    has_gains = bool(flags & COMMAND_HAS_GAINS)
    if has_gains and not (np.isfinite(values[nj:]).all() and (values[nj:] >= 0).all()):
        raise PacketError("gains", f"command packet seq {seq}: gains must be finite and >= 0")
    return JointCommand(seq=seq, state_seq=state_seq, t_controller=t_controller,
                        mode=_mode(mode, "command"), q_target=q,
                        kp=kp if has_gains else None, kd=kd if has_gains else None,
                        state_age=state_age, session=session, peer_session=peer,
                        session_start=bool(flags & COMMAND_SESSION_START))
