"""RobotHardwareInterface against a fake robot thread on loopback: the session handshake,
the newest state on the ports, commands sent and made safe, malformed / old / foreign /
unauthenticated packets counted by reason and dropped, implausible states held over and a
HOLD stop, stale state -> HOLD (resuming when fresh) then a latched DAMP, late state judged by
the robot's timestamps, a restarted robot stops the run, gains within bounds, and clear
errors when no robot answers, a key differs or a send fails."""

import threading
import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mcc_drake.errors import ConfigError, ProtocolError
from mcc_drake.hardware import protocol
from mcc_drake.hardware.interface import (
    STATUS_INDEX,
    HardwareInterfaceConfig,
    RobotHardwareInterface,
)
from mcc_drake.hardware.protocol import NO_KEY, Key, Mode, ProtocolLayout, RobotState
from mcc_drake.hardware.transport import UdpTransport
from mcc_drake.models import jvrc1

LAYOUT = ProtocolLayout.default()
Q0 = jvrc1.initial_joint_vector()


class FakeRobot(threading.Thread):
    """Publishes a state every 5 ms to whoever commands it, addressed to its session, and
    acknowledges the commands addressed to its own session; records the commands."""

    def __init__(self, key: Key = NO_KEY):
        super().__init__(daemon=True)
        self.key = key
        self.edit = None  # callable(RobotState) -> None applied to each published state
        self.accepts = True  # False: it answers, but takes no command (another in command)
        self.transport = UdpTransport()
        self.commands: list[protocol.JointCommand] = []
        self.publishing = threading.Event()
        self.publishing.set()
        self.stop = threading.Event()
        self.extra: list[bytes] = []  # raw datagrams to send once (garbage, duplicates)
        self.seq = 0
        self.q = Q0 + 0.01
        self.session = protocol.new_session_id()
        self.t0 = time.monotonic()
        self.clock_lag = 0.0  # [s] subtracted from the robot clock (a late measurement)

    @property
    def address(self) -> str:
        return f"udp://127.0.0.1:{self.transport.local_address[1]}"

    def state(self) -> bytes:
        self.seq += 1
        c = self.commands[-1] if self.commands else None
        last = c.seq if c is not None and c.peer_session == self.session and self.accepts else 0
        s = RobotState(seq=self.seq, t_robot=time.monotonic() - self.t0 - self.clock_lag,
                       joint_positions=self.q.copy(), session=self.session,
                       peer_session=0 if c is None else c.session,
                       joint_velocities=np.zeros(32), imu=np.r_[1, 0, 0, 0, 0, 0, 0, 0, 0, 9.81],
                       foot_wrenches=np.r_[0, 0, 0, 0, 0, 300.0, 0, 0, 0, 0, 0, 300.0],
                       tactile={n: np.full(c, 0.5) for n, c in LAYOUT.sheet_cells.items()},
                       robot_mode=Mode.RUN, last_command_seq=last, command_age=0.001)
        if self.edit is not None:
            self.edit(s)
        return protocol.encode_state(LAYOUT, s, self.key)

    def run(self):
        while not self.stop.is_set():
            for data, source in self.transport.receive_from():
                try:
                    self.commands.append(protocol.decode_command(LAYOUT, data, self.key))
                except protocol.PacketError:
                    continue
                self.transport.set_peer(source)
            while self.extra:
                self.transport.send(self.extra.pop(0))
            if self.publishing.is_set():
                self.transport.send(self.state())
            time.sleep(0.005)
        self.transport.close()


@pytest.fixture
def robot():
    r = FakeRobot()
    r.start()
    yield r
    r.stop.set()
    r.join(1.0)


def _loop(address, key=None, gains=None, **config):
    interface = RobotHardwareInterface(HardwareInterfaceConfig(robot_address=address,
                                                               **config), period=0.005,
                                       key=key, gains=gains)
    context = interface.CreateDefaultContext()
    command = interface.joint_position_command_port.FixValue(context, Q0)
    simulator = Simulator(interface, context)
    simulator.set_target_realtime_rate(1.0)
    return interface, context, command, simulator


def _status(interface, context):
    s = interface.GetOutputPort("hardware_status").Eval(context)
    return {name: s[i] for name, i in STATUS_INDEX.items()}


def test_newest_state_on_the_ports_and_commands_sent(robot):
    interface, context, _, simulator = _loop(robot.address)
    try:
        simulator.Initialize()
        simulator.AdvanceTo(0.3)
        np.testing.assert_allclose(interface.GetOutputPort("joint_positions").Eval(context),
                                   robot.q)
        assert interface.GetOutputPort("foot_wrenches").Eval(context)[5] == 300.0
        assert interface.GetOutputPort("tactile_left_knee").Eval(context).shape == (36,)
        assert np.all(np.isnan(interface.GetOutputPort("debug_base_pose").Eval(context)))
        st = _status(interface, context)
        # the sample's robot clock, for the controller's state estimator
        assert interface.GetOutputPort("robot_time").Eval(context)[0] == st["robot_time_s"]
        assert np.isfinite(st["robot_time_s"])
        assert st["stale"] == 0 and st["mode_sent"] == Mode.RUN
        assert st["states_received"] >= 30 and st["packets_rejected"] == 0
        assert 0.0 <= st["round_trip_s"] < 0.02
        # the mean loop delay, over which the estimator predicts its estimate
        loop_delay = interface.GetOutputPort("loop_delay").Eval(context)[0]
        assert loop_delay == st["loop_delay_s"] and 0.0 <= loop_delay < 0.02
        run = [c for c in robot.commands if c.mode == Mode.RUN]
        assert len(run) >= 40
        np.testing.assert_allclose(run[-1].q_target, Q0)
        assert run[-1].state_seq > 0
        seqs = [c.seq for c in robot.commands]
        assert seqs == list(range(1, len(seqs) + 1))
        # The handshake: session starts (HOLD) first to robot session 0, then to the robot's
        # session once a state named it, until one was acknowledged; no start after that.
        starts = [c for c in robot.commands if c.session_start]
        assert starts[0].peer_session == 0 and starts[-1].peer_session == robot.session
        assert all(c.mode == Mode.HOLD for c in starts)
        assert all(c.peer_session == robot.session for c in robot.commands[len(starts):])
        assert not any(c.session_start for c in robot.commands[len(starts):])
        assert {c.session for c in robot.commands} == {interface.session}
    finally:
        interface.close()


def test_bad_packets_are_counted_and_dropped(robot):
    interface, context, _, simulator = _loop(robot.address)
    try:
        simulator.Initialize()
        simulator.AdvanceTo(0.1)
        robot.publishing.clear()  # no publication races the numbering of these packets
        time.sleep(0.01)
        older, good = robot.state(), robot.state()
        with UdpTransport(peer=interface.transport.local_address) as intruder:
            intruder.send(robot.state())
        # Two malformed, then a newer packet, its duplicate and an older (reordered) one.
        robot.extra += [b"garbage", good[:-1] + bytes([good[-1] ^ 1]), good, good, older]
        time.sleep(0.02)
        robot.publishing.set()
        simulator.AdvanceTo(0.3)
        st = _status(interface, context)
        assert st["packets_rejected"] == 2
        assert st["packets_out_of_order"] == 2
        assert st["packets_wrong_source"] == 1
        assert st["stale"] == 0
        report = interface.link_report(context)
        assert report["rejected_by_reason"] == {"bad_tag": 1, "duplicate": 1,
                                                "out_of_order": 1, "truncated": 1,
                                                "wrong_source": 1}
        assert report["rejected_total"] == 5
    finally:
        interface.close()


def test_unsafe_commands_are_made_safe(robot):
    interface, context, command, simulator = _loop(robot.address, max_step=0.05)
    try:
        simulator.Initialize()
        simulator.AdvanceTo(0.05)
        bad = Q0.copy()
        bad[0], bad[3], bad[4] = np.nan, 10.0, Q0[4] + 0.3  # NaN, beyond limit, big step
        command.GetMutableData().set_value(bad)
        simulator.AdvanceTo(0.4)
        sent = [c.q_target for c in robot.commands if c.mode == Mode.RUN]
        lower, upper = interface._q_lower, interface._q_upper
        for q, q_next in zip(sent, sent[1:], strict=False):
            assert np.all(np.isfinite(q_next))
            assert np.all((q_next >= lower) & (q_next <= upper))
            assert np.max(np.abs(q_next - q)) <= 0.05 + 1e-12
        assert sent[-1][4] == pytest.approx(Q0[4] + 0.3)  # reached, rate limited
        assert sent[-1][3] == pytest.approx(upper[3])
        assert _status(interface, context)["commands_sanitized"] > 0
    finally:
        interface.close()


def test_short_silence_holds_then_resumes_from_the_last_target(robot):
    interface, context, _, simulator = _loop(robot.address, stale_timeout=0.03,
                                             damp_timeout=0.5)
    try:
        simulator.Initialize()
        simulator.AdvanceTo(0.1)
        robot.publishing.clear()
        t_stop = time.monotonic()
        simulator.AdvanceTo(0.25)
        hold = next(c.t_controller - t_stop for c in robot.commands
                    if c.t_controller > t_stop and c.mode == Mode.HOLD)
        assert 0.02 < hold < 0.06
        assert _status(interface, context)["stale"] == 1
        robot.publishing.set()
        t_back = time.monotonic()
        simulator.AdvanceTo(0.45)
        after = [c for c in robot.commands if c.t_controller > t_back + 0.02]
        assert after and all(c.mode == Mode.RUN for c in after)
        assert not any(c.mode == Mode.DAMP for c in robot.commands)
        # Motion resumes from the last target (where the robot held), rate limited.
        first_run = next(c for c in robot.commands if c.mode == Mode.RUN
                         and c.t_controller > t_back)
        assert np.max(np.abs(first_run.q_target - robot.q)) <= 0.05 + 1e-9
        st = _status(interface, context)
        assert st["stale"] == 0 and st["stale_events"] == 1 and st["safety_stop"] == 0
        kinds = [e[1] for e in interface.link_report(context)["events"]]
        assert kinds == ["stale", "fresh"]
    finally:
        interface.close()


def test_long_silence_damps_and_the_stop_is_latched(robot):
    interface, context, _, simulator = _loop(robot.address, stale_timeout=0.03,
                                             damp_timeout=0.2)
    try:
        simulator.Initialize()
        simulator.AdvanceTo(0.1)
        robot.publishing.clear()
        t_stop = time.monotonic()
        simulator.AdvanceTo(0.4)
        damp = next(c.t_controller - t_stop for c in robot.commands
                    if c.t_controller > t_stop and c.mode == Mode.DAMP)
        assert 0.18 < damp < 0.25
        robot.publishing.set()  # state comes back: the stop stays latched
        t_back = time.monotonic()
        simulator.AdvanceTo(0.7)
        after = [c for c in robot.commands if c.t_controller > t_back]
        assert len(after) > 30 and all(c.mode == Mode.DAMP for c in after)
        st = _status(interface, context)
        assert st["stale"] == 0 and st["safety_stop"] == 1 and st["mode_sent"] == Mode.DAMP
        stop = interface.link_report(context)["safety_stop"]
        assert stop["mode"] == "DAMP" and "damp_timeout" in stop["reason"]
    finally:
        interface.close()


def test_late_state_is_stale_by_the_robot_clock(robot):
    """Packets keep arriving, but they were measured 80 ms ago (a queue in the network):
    the arrival times alone would call the link fresh."""
    interface, context, _, simulator = _loop(robot.address, stale_timeout=0.05,
                                             damp_timeout=1.0)
    try:
        simulator.Initialize()
        simulator.AdvanceTo(0.15)
        assert _status(interface, context)["state_age_s"] < 0.02
        robot.clock_lag = 0.08
        simulator.AdvanceTo(0.3)
        st = _status(interface, context)
        assert 0.07 < st["state_age_s"] < 0.1 and st["stale"] == 1
        assert 0.07 < st["state_delay_s"] < 0.1
        assert robot.commands[-1].mode == Mode.HOLD
        robot.clock_lag = 0.0
        simulator.AdvanceTo(0.4)
        assert robot.commands[-1].mode == Mode.RUN
    finally:
        interface.close()


def test_restarted_robot_latches_a_safety_stop(robot):
    interface, context, _, simulator = _loop(robot.address)
    try:
        simulator.Initialize()
        simulator.AdvanceTo(0.1)
        robot.session, robot.seq, robot.t0 = protocol.new_session_id(), 0, time.monotonic()
        t_restart = time.monotonic()
        simulator.AdvanceTo(0.3)
        after = [c for c in robot.commands if c.t_controller > t_restart + 0.02]
        assert after and all(c.mode == Mode.HOLD for c in after)
        report = interface.link_report(context)
        assert report["robot_restarts"] == 1
        assert "robot restarted" in report["safety_stop"]["reason"]
        assert report["rejected_by_reason"] == {}  # the new numbering is not "out of order"
    finally:
        interface.close()


def test_no_robot_is_a_clear_error():
    with UdpTransport() as silent:
        address = f"udp://127.0.0.1:{silent.local_address[1]}"
        interface, _, _, simulator = _loop(address, connect_timeout=0.2)
        try:
            with pytest.raises(ProtocolError, match="no valid state from the robot at"):
                simulator.Initialize()
        finally:
            interface.close()


def test_hardware_diagram_feeds_the_robot_clock_to_the_estimator():
    from mcc_drake.diagrams.hardware import MakeHardwareDiagram
    from mcc_drake.scenario import load_scenario

    diagram = MakeHardwareDiagram(load_scenario("knee-contact"), address="udp://127.0.0.1:9")
    try:
        estimator = diagram.controller.parts.estimator
        assert estimator.measurement_time_input is not None
        assert diagram.controller.HasInputPort("robot_time")
        assert estimator.prediction_horizon_input is not None
        assert diagram.controller.HasInputPort("loop_delay")
        assert diagram.controller.parts.damping.loop_delay_input is not None
        assert diagram.controller.parts.mpc.prefetch_counts is not None  # auto: on
        assert not diagram.HasInputPort("loop_delay")
        assert not diagram.HasInputPort("robot_time")  # connected inside, to the interface
    finally:
        diagram.robot.close()


def test_an_authenticated_link_works_and_a_wrong_key_is_a_clear_error():
    key = Key(bytes(range(32)))
    robot = FakeRobot(key)
    robot.start()
    try:
        interface, context, _, simulator = _loop(robot.address, key=key)
        try:
            simulator.Initialize()
            simulator.AdvanceTo(0.3)
            assert _status(interface, context)["states_received"] > 5
            assert interface.link_report(context)["rejected_total"] == 0
            assert robot.commands[-1].mode == Mode.RUN
        finally:
            interface.close()
        # A controller with another key: the robot ignores its commands, so it hears nothing
        # and says what to check.
        interface, _, _, simulator = _loop(robot.address, key=Key(bytes(32)),
                                           connect_timeout=0.3)
        try:
            with pytest.raises(ProtocolError, match="no valid state .* 0 datagrams.*same "
                               "--key-file"):
                simulator.Initialize()
        finally:
            interface.close()
        # States that do reach it under another key, or keyed ones at a keyless controller,
        # are refused as bad_tag, named in the error.
        for other, needle in (
                (Key(bytes(32)), "state packet seq [0-9]+: bad authentication tag"),
                (None, "state packet seq [0-9]+: authenticated packet, but this end has no key")):
            interface, _, _, simulator = _loop(robot.address, key=other, connect_timeout=0.3)
            robot.transport.set_peer(interface.transport.local_address)
            try:
                with pytest.raises(ProtocolError, match=f"no valid state .* rejected: {needle}"):
                    simulator.Initialize()
            finally:
                interface.close()
    finally:
        robot.stop.set()
        robot.join(1.0)


def test_implausible_states_are_dropped_the_last_good_one_held_then_a_hold_stop(robot):
    """q = 1e6 rad, then a zero quaternion: authentic packets with absurd values. The ports
    keep the last good state, the controller holds (its last target, never DAMP), and after
    implausible_timeout the HOLD stop is latched: the run ends with the robot's servos
    keeping the last commanded posture."""
    interface, context, command, simulator = _loop(robot.address, implausible_timeout=0.15)
    try:
        simulator.Initialize()
        command.GetMutableData().set_value(Q0 + 0.02)
        simulator.AdvanceTo(0.2)
        good = interface.GetOutputPort("joint_positions").Eval(context).copy()
        last_run = [c for c in robot.commands if c.mode == Mode.RUN][-1].q_target
        t_bad = time.monotonic()

        def absurd(s):
            s.joint_positions[2] = 1e6 if s.seq % 2 else s.joint_positions[2]
            if not s.seq % 2:
                s.imu = np.zeros(10)

        robot.edit = absurd
        simulator.AdvanceTo(0.6)
        np.testing.assert_array_equal(
            interface.GetOutputPort("joint_positions").Eval(context), good)
        after = [c for c in robot.commands if c.t_controller > t_bad + 0.08]
        assert after and all(c.mode == Mode.HOLD for c in after)
        assert all(np.array_equal(c.q_target, last_run) for c in after)  # held in place
        assert not any(c.mode == Mode.DAMP for c in robot.commands)
        report = interface.link_report(context)
        assert set(report["rejected_by_reason"]) == {"joint_range", "quaternion"}
        assert report["safety_stop"]["mode"] == "HOLD"
        assert report["safety_stop"]["reason"].startswith("implausible states for 0.15 s")
        st = _status(interface, context)
        # At least a few dozen (80 at full rate; fewer arrive on a loaded machine: the count, not
        # the rate, is what is checked).
        assert st["packets_implausible"] == report["rejected_total"] > 10
        assert st["packets_rejected"] == 0 and st["safety_stop"] == 1
        robot.edit = None  # plausible again: the stop stays latched
        simulator.AdvanceTo(0.8)
        assert robot.commands[-1].mode == Mode.HOLD
    finally:
        interface.close()


def test_commanded_gains_are_bounded(robot):
    kp = np.array([jvrc1.SERVO_GAINS[n][0] for n in jvrc1.JOINT_NAMES])
    kd = np.array([jvrc1.SERVO_GAINS[n][1] for n in jvrc1.JOINT_NAMES])
    for bad, needle in ((kp * 2.5, "gains kp of R_HIP_P = 12500: must be in \\[0, 10000\\]"),
                        (np.where(np.arange(32) == 3, 1e9, kp), "= 1e\\+09"),
                        (np.where(np.arange(32) == 0, -1.0, kp), "= -1")):
        with pytest.raises(ConfigError, match=needle):
            _loop(robot.address, gains=(bad, kd))
    interface, context, _, simulator = _loop(robot.address, gains=(1.5 * kp, kd))
    try:
        simulator.Initialize()
        simulator.AdvanceTo(0.05)
        np.testing.assert_array_equal(robot.commands[-1].kp, 1.5 * kp)
        np.testing.assert_array_equal(robot.commands[-1].kd, kd)
    finally:
        interface.close()


def test_a_failed_send_is_an_error_with_errno_and_addresses():
    """The issue's case: bound to loopback, the robot on the LAN: EINVAL at once, not a
    10 s wait for state."""
    interface, _, _, simulator = _loop("udp://192.0.2.1:15000", local_host="127.0.0.1",
                                       insecure=True)
    try:
        start = time.monotonic()
        with pytest.raises(ProtocolError, match=r"cannot reach the robot at udp://192.0.2.1:"
                           r"15000: send from 127.0.0.1:\d+ to 192.0.2.1:15000 failed: "
                           r"\[Errno 22 EINVAL\] Invalid argument \(.*--bind\)"):
            simulator.Initialize()
        assert time.monotonic() - start < 1.0
    finally:
        interface.close()


def test_the_default_bind_is_the_address_that_routes_to_the_robot(robot):
    interface, _, _, _ = _loop(robot.address)
    try:
        assert interface.transport.local_address[0] == "127.0.0.1"
    finally:
        interface.close()


def test_a_robot_that_answers_but_refuses_the_session_start_is_a_clear_error(robot):
    robot.accepts = False
    interface, _, _, simulator = _loop(robot.address, connect_timeout=0.3)
    try:
        with pytest.raises(ProtocolError, match="answers but did not accept this controller's "
                           "session start within 0.3 s \\(another controller in command"):
            simulator.Initialize()
        assert robot.commands and all(c.session_start and c.mode == Mode.HOLD
                                      for c in robot.commands)
        assert robot.commands[-1].peer_session == robot.session
    finally:
        interface.close()
