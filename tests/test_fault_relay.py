"""The fault-injecting relay on its own: config validation, each fault's effect on the packets
(and the reason the receiver rejects them under), reproducibility from the seed, and the relay
forwarding both ways over loopback with an intruder sending from another port."""

import socket
import time

import numpy as np
import pytest

from mcc_drake.errors import ConfigError
from mcc_drake.hardware import protocol
from mcc_drake.hardware.protocol import JointCommand, Mode, PacketError, ProtocolLayout, RobotState
from mcc_drake.hardware.relay import REORDER_HOLD, FaultConfig, FaultInjector, FaultRelay
from mcc_drake.models import jvrc1

LAYOUT = ProtocolLayout.default()


def _state(seq: int) -> bytes:
    return protocol.encode_state(LAYOUT, RobotState(
        seq=seq, t_robot=0.005 * seq, joint_positions=jvrc1.initial_joint_vector(),
        joint_velocities=np.zeros(32), imu=np.r_[1, 0, 0, 0, 0, 0, 0, 0, 0, 9.81],
        foot_wrenches=np.zeros(12), tactile={n: np.zeros(c) for n, c in LAYOUT.sheet_cells.items()},
        session=5), protocol.NO_KEY)


def _run(config: FaultConfig, n: int = 400, seed: int = 0):
    """n packets 5 ms apart through an injector -> [(release, seq or PacketError reason)]."""
    injector = FaultInjector(config, seed=seed)
    out = []
    for k in range(1, n + 1):
        for release, data in injector.process(_state(k), 0.005 * k):
            try:
                out.append((release, protocol.decode_state(LAYOUT, data, protocol.NO_KEY).seq))
            except PacketError as e:
                out.append((release, e.reason))
    return out, injector.counts


@pytest.mark.parametrize("kw, match", [
    ({"loss": 1.5}, "FaultConfig.loss = 1.5: must be in"),
    ({"jitter": -0.01}, "FaultConfig.jitter"),
    ({"corrupt": 0.6, "truncate": 0.6}, "one kind of damage per packet"),
    ({"delay": "x"}, "FaultConfig.delay"),
])
def test_bad_fault_config_is_a_clear_error(kw, match):
    with pytest.raises(ConfigError, match=match):
        FaultConfig(**kw)


def test_loss_fraction_and_jitter_bounds():
    out, counts = _run(FaultConfig(loss=0.1, delay=0.002, jitter=0.02), n=2000)
    assert 0.08 < counts["dropped"] / 2000 < 0.12
    assert counts["delivered"] == len(out) == 2000 - counts["dropped"]
    lag = np.array([release - 0.005 * seq for release, seq in out])
    assert lag.min() >= 0.002 and lag.max() <= 0.022 and lag.std() > 0.004
    order = [seq for _, seq in sorted(out)]
    assert order != sorted(order)  # 20 ms of jitter on a 5 ms stream reorders by itself


@pytest.mark.parametrize("kind, reasons", [
    ("corrupt", {"bad_tag", "version", "magic", "layout"}),
    ("truncate", {"truncated", "length"}),
    ("wrong_version", {"version"}),
])
def test_damaged_packets_are_rejected_by_the_receiver(kind, reasons):
    out, counts = _run(FaultConfig(**{kind: 0.3}))
    rejected = [r for _, r in out if isinstance(r, str)]
    assert counts[kind] == len(rejected) and 80 < len(rejected) < 160
    assert set(rejected) <= reasons
    assert all(isinstance(r, int) for _, r in out if not isinstance(r, str))


def test_duplicates_and_explicit_reordering():
    out, counts = _run(FaultConfig(duplicate=1.0), n=10)
    assert [seq for _, seq in sorted(out)] == [k for k in range(1, 11) for _ in (0, 1)]
    assert counts["duplicate"] == 10
    out, counts = _run(FaultConfig(reorder=0.3), n=200)
    order = [seq for _, seq in sorted(out)]
    assert sorted(order) == list(range(1, 201))  # nothing lost, nothing added ...
    swapped = sum(a > b for a, b in zip(order, order[1:], strict=False))
    assert swapped == counts["reorder"] > 30  # ... but each held packet comes after the next


def test_a_held_packet_is_released_when_no_next_packet_comes():
    injector = FaultInjector(FaultConfig(reorder=1.0))
    assert injector.process(b"only", 0.0) == []
    assert injector.flush(REORDER_HOLD / 2) == []
    assert injector.flush(REORDER_HOLD) == [(REORDER_HOLD, b"only")]


def test_the_same_seed_gives_the_same_faults():
    config = FaultConfig(loss=0.1, jitter=0.02, duplicate=0.05, reorder=0.05, corrupt=0.05,
                         truncate=0.05, wrong_version=0.05)
    assert _run(config, seed=3) == _run(config, seed=3)
    assert _run(config, seed=3)[0] != _run(config, seed=4)[0]


def _wait_receive(sock, n, timeout=1.0):
    got, deadline = [], time.monotonic() + timeout
    sock.settimeout(0.02)
    while len(got) < n and time.monotonic() < deadline:
        try:
            got.append(sock.recvfrom(65536))
        except TimeoutError:
            pass
    return got


def test_relay_forwards_both_ways_and_its_intruder_sends_from_another_port():
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", 0))
    controller = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    controller.bind(("127.0.0.1", 0))
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        with FaultRelay(robot.getsockname(), intruder_rate=200.0, record_commands=True) as relay:
            q = jvrc1.initial_joint_vector()
            command = protocol.encode_command(LAYOUT, JointCommand(
                seq=1, state_seq=0, t_controller=0.0, mode=Mode.HOLD, q_target=q),
                protocol.NO_KEY)
            controller.sendto(command, relay.address)
            ((data, back),) = _wait_receive(robot, 1)
            assert data == command and back != relay.address
            robot.sendto(_state(1), back)
            stranger.sendto(_state(2), back)  # not the robot: the relay drops it
            got = _wait_receive(controller, 5, timeout=0.5)
            sources = {source for _, source in got}
            assert (_state(1), relay.address) in got
            assert relay.intruder_address in sources and len(sources) == 2
        stats = relay.stats()
        assert stats["wrong_source"] == 1 and stats["intruder_sent"] >= 3
        assert stats["commands"] == {"checked": 1, "undecodable": 0, "outside_limits": 0}
        assert relay.checker.commands[0].mode == Mode.HOLD
        assert stats["to_robot"]["delivered"] == stats["to_controller"]["delivered"] == 1
    finally:
        for s in (robot, controller, stranger):
            s.close()


def test_bind_failure_is_a_config_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        with pytest.raises(ConfigError, match="fault relay: cannot bind"):
            FaultRelay(("127.0.0.1", 9), listen=taken.getsockname())
