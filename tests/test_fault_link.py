"""End-to-end faults on loopback, fast: the robot emulator as a process, the fault relay as a
thread between it and a RobotHardwareInterface commanding the standing posture (the link,
not the balance controller: tests/test_fault_closed_loop.py runs that).

Every packet the relay damages, duplicates, reorders or sends from a wrong address is found
again, exactly, in the receiver's counters by reason (the interface's for states, the
emulator's for commands); every command the controller sent is finite and inside the joint
limits (checked at the relay), the emulator never rejected one for a limit or a step, and the
robot still stands. A blackout makes the controller hold and resume; a long one damps it and
the stop stays latched. Commands from another host never reach the robot.

No count depends on how fast the machine is: a run lasts until the relay has seen
MIN_PACKETS packets each way (its own counters), and the faults' seeded decisions are a
function of the packets' order (relay.FaultInjector), so the faults among the first
MIN_PACKETS packets (`seeded`) are a lower bound known before the run."""

import dataclasses
import socket
import time

import numpy as np
import pytest
from conftest import Emulator, free_port
from pydrake.systems.analysis import Simulator

from mcc_drake.hardware.interface import (
    STATUS_INDEX,
    HardwareInterfaceConfig,
    RobotHardwareInterface,
)
from mcc_drake.hardware.protocol import Mode
from mcc_drake.hardware.relay import FaultConfig, FaultInjector, FaultRelay
from mcc_drake.models import jvrc1

Q0 = jvrc1.initial_joint_vector()
SEED = 1
MIN_PACKETS = 150  # each way, before a run ends (at least `seconds` of it)
_STREAM = {"to_robot": 0, "to_controller": 1}
UNSAFE_REASONS = {"joint limit", "step", "damping", "gains", "foreign session", "wrong_session",
                  "replay", "session start"}


@dataclasses.dataclass
class LinkRun:
    report: dict  # interface.link_report (what summary.json gets)
    status: dict  # hardware_status at the end
    relay: dict  # relay.stats()
    robot: dict  # the emulator's `stopped` event
    events: list  # the emulator's events
    commands: list  # every command the controller sent, decoded at the relay


def seeded(config: FaultConfig, direction: str, kind: str, packets: int = MIN_PACKETS) -> int:
    """How many of the first `packets` packets of a direction get fault `kind` (the relay's
    seeded decisions, as run_link's relay makes them)."""
    injector = FaultInjector(config, seed=SEED, stream=_STREAM[direction])
    for _ in range(packets):
        injector.process(bytes(64), 0.0)
    return injector.counts[kind]


def _enough(stats: dict, intruder: bool, packets: int) -> bool:
    if intruder:
        return stats["intruder_sent"] >= packets
    return min(stats[d]["received"] for d in _STREAM) >= packets


def run_link(seconds: float, *, to_robot=None, to_controller=None, intruder_rate=0.0,
             intruder_host="127.0.0.1", script=(), min_packets=0, **config) -> LinkRun:
    """The interface commands Q0 through the relay for `seconds` (controller time, kept to
    real time where the machine can), and on until the relay has seen `min_packets` packets
    each way (or sent as many intruding ones). script: (time [s], callable(relay,
    command_port_value)) run at those times. The end is ordered so that every packet in
    flight is counted: the controller pauses, the relay stops (its last commands have
    reached the robot), the interface drains its socket, the emulator stops."""
    port = free_port()
    emulator = Emulator(port)
    relay = interface = None
    try:
        emulator.wait_for("ready", 30)
        relay = FaultRelay(("127.0.0.1", port), to_robot=to_robot, to_controller=to_controller,
                           seed=SEED, intruder_rate=intruder_rate, intruder_host=intruder_host,
                           record_commands=True).start()
        interface = RobotHardwareInterface(HardwareInterfaceConfig(
            robot_address=f"udp://127.0.0.1:{relay.address[1]}", **config), period=0.005)
        context = interface.CreateDefaultContext()
        command = interface.joint_position_command_port.FixValue(context, Q0)
        simulator = Simulator(interface, context)
        simulator.set_target_realtime_rate(1.0)
        simulator.Initialize()
        for t, action in sorted(script, key=lambda item: item[0]):
            simulator.AdvanceTo(t)
            action(relay, command)
        simulator.AdvanceTo(seconds)
        while not _enough(relay.stats(), intruder_rate > 0, min_packets) and simulator.get_context(
                ).get_time() < seconds + 60.0:  # (a guard against a hang only)
            simulator.AdvanceTo(simulator.get_context().get_time() + 0.05)
        time.sleep(0.03)  # commands in flight reach the robot
        relay_stats = relay.stop()
        simulator.AdvanceTo(simulator.get_context().get_time() + 0.02)  # the next receives
        # drain every state
        st = interface.GetOutputPort("hardware_status").Eval(context)
        report = interface.link_report(context)
        time.sleep(0.02)
        robot = emulator.stop()
        return LinkRun(report, {n: st[i] for n, i in STATUS_INDEX.items()}, relay_stats, robot,
                       list(emulator.events), relay.checker.commands)
    finally:
        if interface is not None:
            interface.close()
        if relay is not None:
            relay.stop()
        emulator.stop()


def assert_safe(run: LinkRun, *, standing: bool = True) -> None:
    """Nothing unsafe was commanded, and the robot stands (its true base height)."""
    assert run.relay["commands"]["undecodable"] == 0  # a NaN target would not decode
    assert run.relay["commands"]["outside_limits"] == 0
    assert run.relay["commands"]["checked"] > 100
    assert all(np.all(np.isfinite(c.q_target)) for c in run.commands)
    assert not UNSAFE_REASONS & set(run.robot["reject_reasons"]), run.robot["reject_reasons"]
    if standing:
        assert run.robot["base_pose"][2] > 0.8, run.robot


def _malformed(robot: dict) -> dict:
    return {k[len("malformed_"):]: v for k, v in robot["reject_reasons"].items()
            if k.startswith("malformed_")}


def test_duplicates_are_dropped_and_counted():
    faults = FaultConfig(duplicate=0.3)
    run = run_link(1.0, to_robot=faults, to_controller=faults, min_packets=MIN_PACKETS)
    assert run.report["rejected_by_reason"] == {
        "duplicate": run.relay["to_controller"]["duplicate"]}
    assert run.relay["to_controller"]["duplicate"] >= seeded(faults, "to_controller",
                                                             "duplicate") > 30
    # The robot drops the copies of commands by sequence number too (as it drops replays).
    assert run.robot["reject_reasons"] == {"duplicate": run.relay["to_robot"]["duplicate"]}
    assert run.report["safety_stop"] is None
    assert_safe(run)


def test_reordered_packets_are_dropped_and_counted():
    faults = FaultConfig(reorder=0.2)
    run = run_link(1.0, to_robot=faults, to_controller=faults, min_packets=MIN_PACKETS)
    # A held packet released after a newer one arrives out of order (reorder_late); one that
    # went out alone after REORDER_HOLD without a next packet, or was still held at the end,
    # does not.
    late = run.relay["to_controller"]["reorder_late"]
    assert run.report["rejected_by_reason"] == {"out_of_order": late}
    assert run.relay["to_controller"]["reorder"] >= seeded(faults, "to_controller",
                                                           "reorder") > 20
    assert late >= run.relay["to_controller"]["reorder"] // 2  # most had a next packet
    assert run.robot["reject_reasons"] == {"out_of_order": run.relay["to_robot"]["reorder_late"]}
    assert_safe(run)


@pytest.mark.parametrize("kind, reasons", [
    ("corrupt", {"bad_tag", "version", "magic", "layout"}),
    ("truncate", {"truncated", "length"}),
    ("wrong_version", {"version"}),
])
def test_damaged_packets_are_rejected_and_counted_by_reason(kind, reasons):
    faults = FaultConfig(**{kind: 0.1})
    run = run_link(1.0, to_robot=faults, to_controller=faults, min_packets=MIN_PACKETS)
    by_reason = run.report["rejected_by_reason"]
    assert set(by_reason) <= reasons
    assert sum(by_reason.values()) == run.relay["to_controller"][kind]
    assert run.relay["to_controller"][kind] >= seeded(faults, "to_controller", kind) > 5
    robot = _malformed(run.robot)
    assert set(robot) <= reasons
    assert sum(robot.values()) == run.robot["rejected"] == run.relay["to_robot"][kind]
    assert run.relay["to_robot"][kind] >= seeded(faults, "to_robot", kind) > 5
    assert run.status["packets_rejected"] == run.report["rejected_total"]
    assert_safe(run)


def test_packets_from_another_address_are_rejected_and_counted():
    run = run_link(1.0, intruder_rate=300.0, min_packets=MIN_PACKETS)
    assert run.relay["intruder_sent"] >= MIN_PACKETS
    assert run.report["rejected_by_reason"] == {"wrong_source": run.relay["intruder_sent"]}
    assert_safe(run)


def test_packets_from_another_host_are_rejected_and_counted():
    try:
        FaultRelay(("127.0.0.1", 9), intruder_rate=1.0, intruder_host="127.0.0.2").stop()
    except Exception as e:  # noqa: BLE001 - the loopback /8 is not routed on every system
        pytest.skip(f"127.0.0.2 is not a local address here: {e}")
    run = run_link(0.6, intruder_rate=300.0, intruder_host="127.0.0.2",
                   min_packets=MIN_PACKETS)
    assert run.report["rejected_by_reason"] == {"wrong_source": run.relay["intruder_sent"]}
    assert run.relay["intruder_sent"] >= MIN_PACKETS


def test_unsafe_controller_output_never_reaches_the_robot():
    def unsafe(relay, command):
        bad = Q0.copy()
        bad[0], bad[3], bad[5] = np.nan, 10.0, -10.0  # NaN, far beyond both limits
        command.GetMutableData().set_value(bad)

    run = run_link(1.0, script=[(0.3, unsafe)])
    assert run.status["commands_sanitized"] > 50
    # The sanitized targets are legal (the right knee at its upper limit, the ankle at its
    # lower one): whether the robot stays up on them depends on how long the physics runs
    # them in wall time, i.e. the machine's speed, so its standing is not asserted here.
    assert_safe(run, standing=False)
    q_last = run.commands[-1].q_target
    assert q_last[3] == pytest.approx(jvrc1.joint_limits()[jvrc1.JOINT_NAMES[3]][1] - 0.01)


def test_a_blackout_holds_then_resumes_and_a_long_one_damps_and_latches():
    cut, restore = FaultConfig(loss=1.0), FaultConfig()

    def blackout(relay, _):
        relay.set_faults("to_robot", cut)
        relay.set_faults("to_controller", cut)

    def back(relay, _):
        relay.set_faults("to_robot", restore)
        relay.set_faults("to_controller", restore)

    run = run_link(3.0, script=[(0.5, blackout), (0.8, back), (1.3, blackout), (2.6, back)])
    kinds = [e[1] for e in run.report["events"]]
    # The short blackout: stale, then fresh again; the long one: stale, then the latched
    # stop. Staleness is judged on the wall clock (no state for stale_timeout = 50 ms), so a
    # controller starved of CPU on a loaded machine also goes stale and fresh between the
    # blackouts, correctly: such extra stale/fresh pairs are allowed, nothing else is.
    assert kinds[-2:] == ["stale", "safety_stop"], run.report["events"]
    recoveries = kinds[:-2]
    assert recoveries and recoveries == ["stale", "fresh"] * (len(recoveries) // 2), (
        run.report["events"])
    stop = run.report["safety_stop"]
    assert stop["mode"] == "DAMP" and "damp_timeout" in stop["reason"]
    assert run.status["mode_sent"] == Mode.DAMP and run.status["stale"] == 0  # latched
    # Commands after the second blackout ended are DAMP only.
    modes = [c.mode for c in run.commands]
    assert Mode.RUN not in modes[modes.index(Mode.DAMP):]
    # The robot: its own watchdog held in both blackouts and damped in the long one.
    robot_modes = [(e["mode"], e["reason"]) for e in run.events if e["event"] == "mode"]
    assert [m for m, _ in robot_modes][-5:] == ["RUN", "HOLD", "RUN", "HOLD", "DAMP"]
    assert robot_modes[-2][1].startswith("no command for")
    assert_safe(run, standing=False)


def test_commands_from_another_host_never_reach_the_robot():
    """The robot accepts commands only from its allowed host: a valid command from
    127.0.0.2 is dropped and counted, and never opens a controller session."""
    from mcc_drake.hardware import protocol
    from mcc_drake.hardware.protocol import JointCommand, ProtocolLayout

    try:
        intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        intruder.bind(("127.0.0.2", 0))
    except OSError as e:
        pytest.skip(f"127.0.0.2 is not a local address here: {e}")
    port = free_port()
    emulator = Emulator(port)
    try:
        emulator.wait_for("ready", 30)
        layout = ProtocolLayout.default()
        for seq in range(1, 21):
            intruder.sendto(protocol.encode_command(layout, JointCommand(
                seq=seq, state_seq=0, t_controller=0.0, mode=Mode.DAMP, q_target=Q0,
                session=77, session_start=True), protocol.NO_KEY), ("127.0.0.1", port))
            time.sleep(0.005)
        time.sleep(0.05)
    finally:
        intruder.close()
        robot = emulator.stop()
    assert robot["wrong_source"] == 20
    assert robot["sessions"] == 0 and robot["commands"] == 0 and robot["mode"] == "HOLD"
    assert robot["states_sent"] == 0  # it never learned where to publish
