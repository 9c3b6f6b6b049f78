"""Wire protocol v2: round trips, and every kind of malformed packet is rejected with a
PacketError naming what is wrong and carrying the reason code receivers count it under."""

import struct
import zlib

import numpy as np
import pytest

from mcc_drake.errors import ProtocolError
from mcc_drake.hardware import protocol
from mcc_drake.hardware.protocol import (
    REJECT_REASONS,
    JointCommand,
    Mode,
    PacketError,
    ProtocolLayout,
    RobotState,
)

LAYOUT = ProtocolLayout.default()
NJ = LAYOUT.num_joints


def _state(seed: int = 0, pose: bool = True) -> RobotState:
    rng = np.random.default_rng(seed)
    return RobotState(
        seq=7, t_robot=1.25, joint_positions=rng.normal(size=NJ),
        joint_velocities=rng.normal(size=NJ), imu=rng.normal(size=10),
        foot_wrenches=rng.normal(size=12),
        tactile={n: rng.uniform(0, 5, c) for n, c in LAYOUT.sheet_cells.items()},
        robot_mode=Mode.RUN, last_command_seq=6, commands_rejected=2, command_age=0.002,
        debug_base_pose=rng.normal(size=7) if pose else np.full(7, np.nan),
        session=0xDEADBEEF)


def _command(gains: bool = False) -> JointCommand:
    rng = np.random.default_rng(1)
    return JointCommand(seq=11, state_seq=7, t_controller=3.5, mode=Mode.RUN,
                        q_target=rng.normal(size=NJ),
                        kp=np.full(NJ, 100.0) if gains else None,
                        kd=np.full(NJ, 2.0) if gains else None, state_age=0.0015,
                        session=42)


def _reseal(data: bytes) -> bytes:
    """Recompute the CRC so that only the edited field is wrong."""
    out = data[:-4] + struct.pack("<I", zlib.crc32(data[:-4]))
    assert protocol.reseal(data) == out
    return out


def test_sizes_follow_the_robot_description():
    cells = sum(LAYOUT.sheet_cells.values())
    assert LAYOUT.state_size == 20 + 24 + 8 * (2 * NJ + 29) + 4 * cells + 4 == 1464
    assert LAYOUT.command_size == 20 + 20 + 8 * 3 * NJ + 4 == 812
    assert LAYOUT.state_size <= 1472  # one Ethernet frame, no IP fragmentation
    other = ProtocolLayout(LAYOUT.joint_names, dict(LAYOUT.sheet_cells, extra=4))
    assert other.layout_id != LAYOUT.layout_id


@pytest.mark.parametrize("pose", [True, False])
def test_state_round_trip(pose):
    s = _state(pose=pose)
    data = protocol.encode_state(LAYOUT, s)
    assert len(data) == LAYOUT.state_size
    back = protocol.decode_state(LAYOUT, data)
    for name in ("joint_positions", "joint_velocities", "imu", "foot_wrenches"):
        np.testing.assert_array_equal(getattr(back, name), getattr(s, name))
    for n in LAYOUT.sheet_cells:  # float32 on the wire
        np.testing.assert_allclose(back.tactile[n], s.tactile[n], rtol=1e-7)
    np.testing.assert_array_equal(back.debug_base_pose, s.debug_base_pose)
    assert (back.seq, back.t_robot, back.robot_mode, back.last_command_seq,
            back.commands_rejected, back.session) == (7, 1.25, Mode.RUN, 6, 2, 0xDEADBEEF)
    assert back.command_age == pytest.approx(0.002)


@pytest.mark.parametrize("gains", [True, False])
def test_command_round_trip(gains):
    c = _command(gains)
    back = protocol.decode_command(LAYOUT, protocol.encode_command(LAYOUT, c))
    np.testing.assert_array_equal(back.q_target, c.q_target)
    assert (back.seq, back.state_seq, back.t_controller, back.mode, back.session) == (
        11, 7, 3.5, Mode.RUN, 42)
    assert back.state_age == pytest.approx(0.0015)
    if gains:
        np.testing.assert_array_equal(back.kp, c.kp)
        np.testing.assert_array_equal(back.kd, c.kd)
    else:
        assert back.kp is None and back.kd is None


def test_sequence_numbers_wrap():
    s = _state()
    s.seq = 2**32 + 5
    assert protocol.decode_state(LAYOUT, protocol.encode_state(LAYOUT, s)).seq == 5


def _corruptions():
    good = protocol.encode_state(LAYOUT, _state())
    nan_q = bytearray(good)
    nan_q[44:52] = struct.pack("<d", float("nan"))
    nan_cell = bytearray(good)
    off = LAYOUT.state_size - 4 - 4 * LAYOUT.num_tactile
    nan_cell[off:off + 4] = struct.pack("<f", float("inf"))
    bad_mode = bytearray(good)
    bad_mode[28] = 9
    return {
        "empty": (b"", "truncated header", "truncated"),
        "truncated": (good[:100], "wrong length 100", "length"),
        "too long": (good + b"\0", "wrong length", "length"),
        "magic": (b"XXXX" + good[4:], "bad magic", "magic"),
        "version 1": (_reseal(good[:4] + struct.pack("<H", 1) + good[6:]), "version 1",
                      "version"),
        "version 3": (_reseal(good[:4] + struct.pack("<H", 3) + good[6:]), "version 3",
                      "version"),
        "layout": (_reseal(good[:8] + struct.pack("<I", 1234) + good[12:]),
                   "robot description mismatch", "layout"),
        "crc": (good[:-5] + bytes([good[-5] ^ 0x10]) + good[-4:], "CRC mismatch", "crc"),
        "bit flip": (good[:300] + bytes([good[300] ^ 1]) + good[301:], "CRC mismatch", "crc"),
        "nan joint": (_reseal(bytes(nan_q)), "non-finite joint_positions", "non_finite"),
        "inf tactile": (_reseal(bytes(nan_cell)), "non-finite tactile cell in sheet",
                        "non_finite"),
        "mode": (_reseal(bytes(bad_mode)), "unknown mode 9", "mode"),
        "a command": (protocol.encode_command(LAYOUT, _command()), "bad magic", "magic"),
    }


@pytest.mark.parametrize("kind", list(_corruptions()))
def test_malformed_state_is_rejected_with_a_clear_message(kind):
    data, needle, reason = _corruptions()[kind]
    with pytest.raises(PacketError, match=needle) as info:
        protocol.decode_state(LAYOUT, data)
    assert info.value.reason == reason and reason in REJECT_REASONS
    assert isinstance(info.value, ProtocolError)


def test_malformed_command_is_rejected():
    good = protocol.encode_command(LAYOUT, _command())
    nan = bytearray(good)
    nan[40 + 8 * 3: 40 + 8 * 4] = struct.pack("<d", float("nan"))
    joint = LAYOUT.joint_names[3]
    with pytest.raises(ProtocolError, match=f"non-finite q_target at joint {joint}"):
        protocol.decode_command(LAYOUT, _reseal(bytes(nan)))
    with pytest.raises(ProtocolError, match="CRC"):
        protocol.decode_command(LAYOUT, good[:-1] + bytes([good[-1] ^ 0xFF]))
    with pytest.raises(ProtocolError, match="bad magic"):
        protocol.decode_command(LAYOUT, protocol.encode_state(LAYOUT, _state()))


def test_encoder_refuses_what_the_decoder_would_reject():
    c = _command()
    c.q_target = c.q_target.copy()
    c.q_target[0] = np.nan
    with pytest.raises(ProtocolError, match="q_target: non-finite"):
        protocol.encode_command(LAYOUT, c)
    with pytest.raises(ProtocolError, match="both kp and kd"):
        protocol.encode_command(LAYOUT, JointCommand(1, 0, 0.0, Mode.RUN, np.zeros(NJ),
                                                     kp=np.ones(NJ)))
    s = _state()
    s.imu = np.zeros(9)
    with pytest.raises(ProtocolError, match="imu: expected 10 values"):
        protocol.encode_state(LAYOUT, s)


def test_random_garbage_never_decodes():
    rng = np.random.default_rng(3)
    good = protocol.encode_state(LAYOUT, _state())
    for _ in range(200):
        data = bytearray(good)
        for i in rng.integers(0, len(data), rng.integers(1, 4)):
            data[i] ^= int(rng.integers(1, 256))
        with pytest.raises(ProtocolError):
            protocol.decode_state(LAYOUT, bytes(data))


def test_session_ids_are_random_and_non_zero():
    ids = {protocol.new_session_id() for _ in range(50)}
    assert len(ids) == 50 and 0 not in ids and all(0 < i < 2**32 for i in ids)
