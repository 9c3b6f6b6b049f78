"""The wire protocol between the controller and the robot's low-level computer (version 1).

Two fixed-size datagrams, every field little-endian, documented in docs/hardware_protocol.md:

- `RobotState`, robot -> controller, at the robot's rate (default 200 Hz);
- `JointCommand`, controller -> robot, once per control tick.

Sizes follow from the robot description (`ProtocolLayout`: jvrc1.JOINT_NAMES and the cells of
every sheet of tactile_layout.TACTILE_SHEETS). The header carries a 32-bit layout id (CRC32 of
the joint names and the sheet names and sizes), so two programs built from different robot
descriptions reject each other's packets instead of misreading them. Every packet ends with
the CRC32 (zlib) of all preceding bytes.

`encode_*` / `decode_*` are pure functions. A malformed packet (length, magic, version, layout,
CRC, a non-finite value where one is not allowed, an unknown mode) raises ProtocolError with a
message naming what is wrong; receivers count and drop such packets.
"""

from __future__ import annotations

import enum
import struct
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from mcc_drake.errors import ProtocolError

VERSION = 1
STATE_MAGIC = b"MCST"
COMMAND_MAGIC = b"MCCM"

# magic, version, flags, layout id, sequence.
_HEADER = struct.Struct("<4sHHII")
_CRC = struct.Struct("<I")

# State flags.
STATE_HAS_DEBUG_POSE = 0x1
# Command flags.
COMMAND_HAS_GAINS = 0x1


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

    # Packet sequence number, +1 per packet (wraps at 2^32).
    seq: int
    # Robot clock [s] at the measurement.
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
    # Commands the robot rejected since it started (limits, step, malformed).
    commands_rejected: int = 0
    # Time from the robot's receipt of command `last_command_seq` to this packet [s] (NaN:
    # unknown): subtracted from the controller's send -> acknowledge time, it gives the
    # network round trip.
    command_age: float = float("nan")
    # Optional debug field: base pose [xyz, quat wxyz] from a simulator or motion capture;
    # NaN (flag clear) when the robot does not know it. Never read by the controller.
    debug_base_pose: np.ndarray = field(default_factory=lambda: np.full(7, np.nan))


@dataclass
class JointCommand:
    """One controller -> robot packet."""

    # Packet sequence number, +1 per packet (wraps at 2^32).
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
        # After the header: t_robot, mode (u8), 3 pad bytes, last_command_seq, rejected,
        # command_age (float32).
        self._state_meta = struct.Struct("<dB3xIIf")
        self.num_state_floats = 2 * nj + 10 + 12 + 7  # q, v, imu, F/T, debug pose (float64)
        self.num_tactile = nt  # float32
        self.state_size = (_HEADER.size + self._state_meta.size + 8 * self.num_state_floats
                           + 4 * nt + _CRC.size)
        # After the header: state_seq, t_controller, mode (u8), 3 pad bytes.
        self._command_meta = struct.Struct("<IdB3x")
        self.command_size = _HEADER.size + self._command_meta.size + 8 * 3 * nj + _CRC.size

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
                           ("foot_wrenches", 12), ("debug_base_pose", 7)):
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
    if finite and not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.isfinite(a))
        raise ProtocolError(f"{name}: non-finite value at index {bad[:5].tolist()}")
    return a


def _check_frame(data: bytes, kind: str, magic: bytes, size: int, layout: ProtocolLayout
                 ) -> tuple[int, int]:
    """Length, magic, version, layout id and CRC of a packet -> (flags, seq)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ProtocolError(f"{kind} packet: expected bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) < _HEADER.size:
        raise ProtocolError(f"{kind} packet: truncated header ({len(data)} bytes)")
    got_magic, version, flags, layout_id, seq = _HEADER.unpack_from(data)
    if got_magic != magic:
        raise ProtocolError(f"{kind} packet: bad magic {got_magic!r} (expected {magic!r})")
    if version != VERSION:
        raise ProtocolError(f"{kind} packet: unsupported protocol version {version} "
                            f"(this build speaks version {VERSION})")
    if len(data) != size:
        raise ProtocolError(f"{kind} packet: wrong length {len(data)} bytes (expected {size})")
    if layout_id != layout.layout_id:
        raise ProtocolError(f"{kind} packet: robot description mismatch (layout id "
                            f"{layout_id:#010x}, expected {layout.layout_id:#010x})")
    (crc,) = _CRC.unpack_from(data, size - _CRC.size)
    if crc != zlib.crc32(data[: size - _CRC.size]):
        raise ProtocolError(f"{kind} packet seq {seq}: CRC mismatch (corrupted)")
    return flags, seq


def _mode(value: int, kind: str) -> Mode:
    try:
        return Mode(value)
    except ValueError:
        raise ProtocolError(f"{kind} packet: unknown mode {value} "
                            f"(known: {', '.join(f'{m.value}={m.name}' for m in Mode)})") from None


def _seal(header_and_body: bytearray) -> bytes:
    header_and_body += _CRC.pack(zlib.crc32(header_and_body))
    return bytes(header_and_body)


# ---- state ------------------------------------------------------------------------------
def encode_state(layout: ProtocolLayout, state: RobotState) -> bytes:
    """RobotState -> bytes (layout.state_size). Raises ProtocolError on wrong sizes or NaN."""
    S = layout.state_slices
    floats = np.empty(layout.num_state_floats)
    for name in ("joint_positions", "joint_velocities", "imu", "foot_wrenches"):
        floats[S[name]] = _vector(name, getattr(state, name), S[name].stop - S[name].start)
    pose = _vector("debug_base_pose", state.debug_base_pose, 7, finite=False)
    has_pose = bool(np.all(np.isfinite(pose)))
    floats[S["debug_base_pose"]] = pose if has_pose else np.nan
    if set(state.tactile) != set(layout.sheet_cells):
        raise ProtocolError(f"tactile: sheets {sorted(state.tactile)} do not match the layout's "
                            f"{sorted(layout.sheet_cells)}")
    cells = np.empty(layout.num_tactile, dtype="<f4")
    for name, rows in layout.tactile_slices.items():
        cells[rows] = _vector(f"tactile_{name}", state.tactile[name], rows.stop - rows.start)
    out = bytearray(_HEADER.pack(STATE_MAGIC, VERSION, STATE_HAS_DEBUG_POSE if has_pose else 0,
                                 layout.layout_id, state.seq & 0xFFFFFFFF))
    out += layout._state_meta.pack(float(state.t_robot), int(state.robot_mode),
                                   state.last_command_seq & 0xFFFFFFFF,
                                   state.commands_rejected & 0xFFFFFFFF,
                                   float(state.command_age))
    out += floats.astype("<f8").tobytes()
    out += cells.tobytes()
    return _seal(out)


def decode_state(layout: ProtocolLayout, data: bytes) -> RobotState:
    """bytes -> RobotState; ProtocolError naming what is wrong with a malformed packet."""
    flags, seq = _check_frame(data, "state", STATE_MAGIC, layout.state_size, layout)
    offset = _HEADER.size
    t_robot, mode, last_cmd, rejected, command_age = layout._state_meta.unpack_from(data, offset)
    offset += layout._state_meta.size
    floats = np.frombuffer(data, "<f8", layout.num_state_floats, offset).astype(float)
    offset += 8 * layout.num_state_floats
    cells = np.frombuffer(data, "<f4", layout.num_tactile, offset).astype(float)
    if not np.isfinite(t_robot):
        raise ProtocolError(f"state packet seq {seq}: non-finite robot timestamp")
    S = layout.state_slices
    arrays = {}
    for name in ("joint_positions", "joint_velocities", "imu", "foot_wrenches"):
        arrays[name] = floats[S[name]]
        if not np.all(np.isfinite(arrays[name])):
            bad = np.flatnonzero(~np.isfinite(arrays[name]))
            raise ProtocolError(f"state packet seq {seq}: non-finite {name} at index "
                                f"{bad[:5].tolist()}")
    if not np.all(np.isfinite(cells)):
        bad = np.flatnonzero(~np.isfinite(cells))
        sheet = next(n for n, r in layout.tactile_slices.items() if r.start <= bad[0] < r.stop)
        raise ProtocolError(f"state packet seq {seq}: non-finite tactile cell in sheet {sheet}")
    pose = floats[S["debug_base_pose"]] if flags & STATE_HAS_DEBUG_POSE else np.full(7, np.nan)
    return RobotState(
        seq=seq, t_robot=t_robot, robot_mode=_mode(mode, "state"), last_command_seq=last_cmd,
        commands_rejected=rejected, command_age=command_age, debug_base_pose=pose,
        tactile={n: cells[r] for n, r in layout.tactile_slices.items()}, **arrays)


# ---- command ----------------------------------------------------------------------------
def encode_command(layout: ProtocolLayout, command: JointCommand) -> bytes:
    """JointCommand -> bytes (layout.command_size). Raises ProtocolError on NaN targets,
    wrong sizes, or gains given for only one of kp / kd."""
    nj = layout.num_joints
    q = _vector("q_target", command.q_target, nj)
    if (command.kp is None) != (command.kd is None):
        raise ProtocolError("gains: give both kp and kd, or neither")
    has_gains = command.kp is not None
    if has_gains:
        kp, kd = _vector("kp", command.kp, nj), _vector("kd", command.kd, nj)
        if np.any(kp < 0) or np.any(kd < 0):
            raise ProtocolError("gains: kp and kd must be >= 0")
    else:
        kp = kd = np.zeros(nj)
    out = bytearray(_HEADER.pack(COMMAND_MAGIC, VERSION, COMMAND_HAS_GAINS if has_gains else 0,
                                 layout.layout_id, command.seq & 0xFFFFFFFF))
    out += layout._command_meta.pack(command.state_seq & 0xFFFFFFFF,
                                     float(command.t_controller), int(Mode(command.mode)))
    out += np.concatenate([q, kp, kd]).astype("<f8").tobytes()
    return _seal(out)


def decode_command(layout: ProtocolLayout, data: bytes) -> JointCommand:
    """bytes -> JointCommand; ProtocolError naming what is wrong with a malformed packet."""
    flags, seq = _check_frame(data, "command", COMMAND_MAGIC, layout.command_size, layout)
    offset = _HEADER.size
    state_seq, t_controller, mode = layout._command_meta.unpack_from(data, offset)
    offset += layout._command_meta.size
    nj = layout.num_joints
    values = np.frombuffer(data, "<f8", 3 * nj, offset).astype(float)
    q, kp, kd = values[:nj], values[nj: 2 * nj], values[2 * nj:]
    if not np.all(np.isfinite(q)):
        bad = np.flatnonzero(~np.isfinite(q))
        raise ProtocolError(f"command packet seq {seq}: non-finite q_target at joint "
                            f"{layout.joint_names[bad[0]]}")
    has_gains = bool(flags & COMMAND_HAS_GAINS)
    if has_gains and not (np.all(np.isfinite(values[nj:])) and np.all(values[nj:] >= 0)):
        raise ProtocolError(f"command packet seq {seq}: gains must be finite and >= 0")
    return JointCommand(seq=seq, state_seq=state_seq, t_controller=t_controller,
                        mode=_mode(mode, "command"), q_target=q,
                        kp=kp if has_gains else None, kd=kd if has_gains else None)
