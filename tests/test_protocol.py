"""Wire protocol v3: round trips, the HMAC-SHA256 tag over the whole packet (every field,
the session ids and the sequence number among them), and every kind of malformed packet is
rejected with a PacketError naming what is wrong and carrying the reason code receivers count
it under."""

import struct

import numpy as np
import pytest

from mcc_drake.errors import ProtocolError
from mcc_drake.hardware import protocol
from mcc_drake.hardware.protocol import (
    NO_KEY,
    REJECT_REASONS,
    TAG_SIZE,
    JointCommand,
    Key,
    Mode,
    PacketError,
    ProtocolLayout,
    RobotState,
)

LAYOUT = ProtocolLayout.default()
NJ = LAYOUT.num_joints
KEY = Key(bytes(range(32)))
OTHER_KEY = Key(bytes(range(1, 33)))
# Byte offsets of the state's fields (docs/hardware_protocol.md).
HEADER, STATE_MODE, STATE_Q = 28, 36, 56


def _state(seed: int = 0, pose: bool = True) -> RobotState:
    rng = np.random.default_rng(seed)
    return RobotState(
        seq=7, t_robot=1.25, joint_positions=rng.normal(size=NJ),
        joint_velocities=rng.normal(size=NJ), imu=rng.normal(size=10),
        foot_wrenches=rng.normal(size=12),
        tactile={n: rng.uniform(0, 5, c) for n, c in LAYOUT.sheet_cells.items()},
        robot_mode=Mode.RUN, last_command_seq=6, commands_rejected=2, command_age=0.002,
        debug_base_pose=rng.normal(size=7) if pose else np.full(7, np.nan),
        session=0xDEADBEEF, peer_session=0x1234)


def _command(gains: bool = False) -> JointCommand:
    rng = np.random.default_rng(1)
    return JointCommand(seq=11, state_seq=7, t_controller=3.5, mode=Mode.RUN,
                        q_target=rng.normal(size=NJ),
                        kp=np.full(NJ, 100.0) if gains else None,
                        kd=np.full(NJ, 2.0) if gains else None, state_age=0.0015,
                        session=42, peer_session=0xDEADBEEF, session_start=gains)


def _reseal(data: bytes) -> bytes:
    """Recompute the tag so that only the edited field is wrong."""
    return protocol.seal(data, KEY)


def test_sizes_follow_the_robot_description():
    cells = sum(LAYOUT.sheet_cells.values())
    assert LAYOUT.state_size == HEADER + 28 + 8 * (2 * NJ + 22) + 4 * 7 + 4 * cells + 16 == 1460
    assert LAYOUT.command_size == HEADER + 24 + 8 * 3 * NJ + 16 == 836
    assert LAYOUT.state_size <= 1472  # one Ethernet frame, no IP fragmentation
    other = ProtocolLayout(LAYOUT.joint_names, dict(LAYOUT.sheet_cells, extra=4))
    assert other.layout_id != LAYOUT.layout_id


@pytest.mark.parametrize("pose", [True, False])
def test_state_round_trip(pose):
    s = _state(pose=pose)
    data = protocol.encode_state(LAYOUT, s, KEY)
    assert len(data) == LAYOUT.state_size
    back = protocol.decode_state(LAYOUT, data, KEY)
    for name in ("joint_positions", "joint_velocities", "imu", "foot_wrenches"):
        np.testing.assert_array_equal(getattr(back, name), getattr(s, name))
    for n in LAYOUT.sheet_cells:  # float32 on the wire
        np.testing.assert_allclose(back.tactile[n], s.tactile[n], rtol=1e-7)
    np.testing.assert_allclose(back.debug_base_pose, s.debug_base_pose, rtol=1e-6)  # float32
    assert np.isnan(back.debug_base_pose).all() == (not pose)
    assert (back.seq, back.t_robot, back.robot_mode, back.last_command_seq,
            back.commands_rejected, back.session, back.peer_session) == (
        7, 1.25, Mode.RUN, 6, 2, 0xDEADBEEF, 0x1234)
    assert back.command_age == pytest.approx(0.002)


@pytest.mark.parametrize("gains", [True, False])
def test_command_round_trip(gains):
    c = _command(gains)
    back = protocol.decode_command(LAYOUT, protocol.encode_command(LAYOUT, c, KEY), KEY)
    np.testing.assert_array_equal(back.q_target, c.q_target)
    assert (back.seq, back.state_seq, back.t_controller, back.mode, back.session,
            back.peer_session, back.session_start) == (
        11, 7, 3.5, Mode.RUN, 42, 0xDEADBEEF, gains)
    assert back.state_age == pytest.approx(0.0015)
    if gains:
        np.testing.assert_array_equal(back.kp, c.kp)
        np.testing.assert_array_equal(back.kd, c.kd)
    else:
        assert back.kp is None and back.kd is None


def test_sequence_numbers_are_64_bit_and_never_wrap():
    s = _state()
    s.seq = 2**40 + 5
    s.last_command_seq = 2**33
    back = protocol.decode_state(LAYOUT, protocol.encode_state(LAYOUT, s, KEY), KEY)
    assert (back.seq, back.last_command_seq) == (2**40 + 5, 2**33)
    for bad in (0, 2**64):
        s.seq = bad
        with pytest.raises(ProtocolError, match="sequence number"):
            protocol.encode_state(LAYOUT, s, KEY)


def _corruptions():
    good = protocol.encode_state(LAYOUT, _state(), KEY)
    nan_q = bytearray(good)
    nan_q[STATE_Q:STATE_Q + 8] = struct.pack("<d", float("nan"))
    nan_cell = bytearray(good)
    off = LAYOUT.state_size - TAG_SIZE - 4 * LAYOUT.num_tactile
    nan_cell[off:off + 4] = struct.pack("<f", float("inf"))
    bad_mode = bytearray(good)
    bad_mode[STATE_MODE] = 9
    return {
        "empty": (b"", "truncated header", "truncated"),
        "truncated": (good[:100], "wrong length 100", "length"),
        "too long": (good + b"\0", "wrong length", "length"),
        "magic": (b"XXXX" + good[4:], "bad magic", "magic"),
        "version 2": (_reseal(good[:4] + struct.pack("<H", 2) + good[6:]), "version 2",
                      "version"),
        "version 4": (_reseal(good[:4] + struct.pack("<H", 4) + good[6:]), "version 4",
                      "version"),
        "layout": (_reseal(good[:8] + struct.pack("<I", 1234) + good[12:]),
                   "robot description mismatch", "layout"),
        "tag": (good[:-5] + bytes([good[-5] ^ 0x10]) + good[-4:], "bad authentication tag",
                "bad_tag"),
        "bit flip": (good[:300] + bytes([good[300] ^ 1]) + good[301:], "bad authentication tag",
                     "bad_tag"),
        "nan joint": (_reseal(bytes(nan_q)), "non-finite joint_positions", "non_finite"),
        "inf tactile": (_reseal(bytes(nan_cell)), "non-finite tactile cell in sheet",
                        "non_finite"),
        "mode": (_reseal(bytes(bad_mode)), "unknown mode 9", "mode"),
        "a command": (protocol.encode_command(LAYOUT, _command(), KEY), "bad magic", "magic"),
    }


@pytest.mark.parametrize("kind", list(_corruptions()))
def test_malformed_state_is_rejected_with_a_clear_message(kind):
    data, needle, reason = _corruptions()[kind]
    with pytest.raises(PacketError, match=needle) as info:
        protocol.decode_state(LAYOUT, data, KEY)
    assert info.value.reason == reason and reason in REJECT_REASONS
    assert isinstance(info.value, ProtocolError)


def test_malformed_command_is_rejected():
    good = protocol.encode_command(LAYOUT, _command(), KEY)
    nan = bytearray(good)
    nan[HEADER + 24 + 8 * 3: HEADER + 24 + 8 * 4] = struct.pack("<d", float("nan"))
    joint = LAYOUT.joint_names[3]
    with pytest.raises(ProtocolError, match=f"non-finite q_target at joint {joint}"):
        protocol.decode_command(LAYOUT, _reseal(bytes(nan)), KEY)
    with pytest.raises(PacketError, match="bad authentication tag"):
        protocol.decode_command(LAYOUT, good[:-1] + bytes([good[-1] ^ 0xFF]), KEY)
    with pytest.raises(ProtocolError, match="bad magic"):
        protocol.decode_command(LAYOUT, protocol.encode_state(LAYOUT, _state(), KEY), KEY)
    gains = protocol.encode_command(LAYOUT, _command(gains=True), KEY)
    negative = bytearray(gains)
    negative[HEADER + 24 + 8 * NJ: HEADER + 24 + 8 * NJ + 8] = struct.pack("<d", -1.0)
    with pytest.raises(PacketError, match="gains must be finite and >= 0") as info:
        protocol.decode_command(LAYOUT, _reseal(bytes(negative)), KEY)
    assert info.value.reason == "gains"


@pytest.mark.parametrize("field, offset, size", [
    ("session id", 12, 4), ("peer session id", 16, 4), ("sequence number", 20, 8),
    ("flags", 6, 2), ("state_seq", HEADER, 8), ("a target", HEADER + 24, 8)])
def test_the_tag_covers_every_field_of_the_command(field, offset, size):
    """An attacker who rewrites the session, the sequence number (to replay as new) or a
    target of a captured command, keeping its tag, is refused."""
    good = bytearray(protocol.encode_command(LAYOUT, _command(), KEY))
    good[offset + size - 1] ^= 0x01
    with pytest.raises(PacketError, match="bad authentication tag") as info:
        protocol.decode_command(LAYOUT, bytes(good), KEY)
    assert info.value.reason == "bad_tag", field


def test_a_packet_under_another_key_or_no_key_is_refused():
    data = protocol.encode_command(LAYOUT, _command(), OTHER_KEY)
    with pytest.raises(PacketError, match="bad authentication tag") as info:
        protocol.decode_command(LAYOUT, data, KEY)
    assert info.value.reason == "bad_tag"
    # Correctly framed but unauthenticated (no key): refused by a keyed end, with the reason.
    data = protocol.encode_command(LAYOUT, _command(), NO_KEY)
    with pytest.raises(PacketError, match="the sender has no key") as info:
        protocol.decode_command(LAYOUT, data, KEY)
    assert info.value.reason == "bad_tag"
    # ... also with the KEYED flag forged: the empty key's tag is not this key's.
    forged = bytearray(data)
    forged[6:8] = struct.pack("<H", protocol.FLAG_KEYED)
    with pytest.raises(PacketError, match="bad authentication tag"):
        protocol.decode_command(LAYOUT, protocol.seal(bytes(forged), NO_KEY), KEY)
    # A keyless end refuses keyed packets and says why.
    keyed = protocol.encode_state(LAYOUT, _state(), KEY)
    with pytest.raises(PacketError, match="this end has no key"):
        protocol.decode_state(LAYOUT, keyed, NO_KEY)
    # Without keys on both ends (loopback simulation) the tag still catches corruption.
    plain = bytearray(protocol.encode_state(LAYOUT, _state(), NO_KEY))
    assert protocol.decode_state(LAYOUT, bytes(plain), NO_KEY).seq == 7
    plain[400] ^= 4
    with pytest.raises(PacketError, match="bad authentication tag"):
        protocol.decode_state(LAYOUT, bytes(plain), NO_KEY)
    # A passive observer (the fault relay) may read without the key.
    assert protocol.decode_command(LAYOUT, data, None).seq == 11
    assert "keyed" in repr(KEY) and "0001" not in repr(KEY)  # the secret is never printed


def test_encoder_refuses_what_the_decoder_would_reject():
    c = _command()
    c.q_target = c.q_target.copy()
    c.q_target[0] = np.nan
    with pytest.raises(ProtocolError, match="q_target: non-finite"):
        protocol.encode_command(LAYOUT, c, KEY)
    with pytest.raises(ProtocolError, match="both kp and kd"):
        protocol.encode_command(LAYOUT, JointCommand(1, 0, 0.0, Mode.RUN, np.zeros(NJ),
                                                     kp=np.ones(NJ)), KEY)
    s = _state()
    s.imu = np.zeros(9)
    with pytest.raises(ProtocolError, match="imu: expected 10 values"):
        protocol.encode_state(LAYOUT, s, KEY)


def test_random_garbage_never_decodes():
    rng = np.random.default_rng(3)
    good = protocol.encode_state(LAYOUT, _state(), KEY)
    for _ in range(200):
        data = bytearray(good)
        for i in rng.integers(0, len(data), rng.integers(1, 4)):
            data[i] ^= int(rng.integers(1, 256))
        with pytest.raises(ProtocolError):
            protocol.decode_state(LAYOUT, bytes(data), KEY)


def test_session_ids_are_random_and_non_zero():
    ids = {protocol.new_session_id() for _ in range(50)}
    assert len(ids) == 50 and 0 not in ids and all(0 < i < 2**32 for i in ids)
