"""The robot emulator: its low-level command logic (limits, step, timeouts, damping latch,
gains and their bounds, controller sessions taken over only by a session start, replays and
commands for another robot session refused), and the emulator process answering promptly
between its ticks. The closed loop through the emulator (lockstep) runs between two network
namespaces in tests/test_hardware_netns.py; in real time, tests/test_fault_closed_loop.py."""

import math
import time

import numpy as np
import pytest
from conftest import Emulator, free_port

from mcc_drake.hardware.emulator import EmulatorConfig, LowLevelController
from mcc_drake.hardware.protocol import JointCommand, Mode
from mcc_drake.models import jvrc1

Q0 = jvrc1.initial_joint_vector()
LIMITS = jvrc1.joint_limits()
LOWER = np.array([LIMITS[n][0] for n in jvrc1.JOINT_NAMES])
UPPER = np.array([LIMITS[n][1] for n in jvrc1.JOINT_NAMES])
KP = np.full(32, 100.0)
KD = np.full(32, 2.0)


ROBOT = 0xB0B  # the robot's session id


def _llc(session: int | None = 1, t: float = 0.0, **kw) -> LowLevelController:
    """A low-level controller; with `session`, that controller session started at time t."""
    c = LowLevelController(LOWER, UPPER, Q0.copy(), KP, KD, robot_session=ROBOT, **kw)
    if session is not None:
        assert c.on_command(_cmd(1, Q0, Mode.HOLD, session=session, session_start=True), t, Q0)
    return c


def _cmd(seq, q, mode=Mode.RUN, session=1, peer=ROBOT, **kw) -> JointCommand:
    return JointCommand(seq=seq, state_seq=0, t_controller=0.0, mode=mode, q_target=q,
                        session=session, peer_session=peer, **kw)


def test_run_within_limits_and_step_is_applied():
    c = _llc(max_step=0.1)
    q = Q0 + 0.05
    assert c.on_command(_cmd(2, q), 0.0, Q0)
    assert c.mode == Mode.RUN
    np.testing.assert_array_equal(c.tick(0.001, Q0, np.zeros(32)), q)


@pytest.mark.parametrize("edit, reason", [
    (lambda q: q.__setitem__(3, UPPER[3] + 0.01) or q, "joint limit"),
    (lambda q: q.__setitem__(0, q[0] + 0.2) or q, "step"),
])
def test_unsafe_commands_are_rejected_and_the_robot_holds(edit, reason):
    c = _llc(max_step=0.1)
    assert c.on_command(_cmd(2, Q0 + 0.01), 0.0, Q0)
    assert not c.on_command(_cmd(3, edit(Q0 + 0.01)), 0.005, Q0)
    assert c.mode == Mode.HOLD and c.rejected == 1 and c.reject_reasons == {reason: 1}
    np.testing.assert_array_equal(c.tick(0.006, Q0, np.zeros(32)), Q0 + 0.01)
    assert c.on_command(_cmd(4, Q0 + 0.02), 0.01, Q0)  # a valid command resumes
    assert c.mode == Mode.RUN


def test_the_step_limit_is_a_speed_limit_after_lost_commands():
    j = int(np.argmax(UPPER - Q0))  # the joint with the most room to move

    def moved(delta):
        q = Q0.copy()
        q[j] += delta
        return q

    c = _llc(max_step=0.1, period=0.005, hold_timeout=0.05)
    assert c.on_command(_cmd(2, Q0), 0.0, Q0)
    assert not c.on_command(_cmd(3, moved(0.15)), 0.005, Q0)  # 0.15 rad in one period
    c = _llc(max_step=0.1, period=0.005, hold_timeout=0.05)
    assert c.on_command(_cmd(2, Q0), 0.0, Q0)
    # Three commands lost: 0.25 rad after four periods is within 0.1 rad per period ...
    assert c.on_command(_cmd(6, moved(0.25)), 0.020, Q0)
    # ... 0.45 rad more after four more periods is not; the allowance stops at hold_timeout's.
    assert not c.on_command(_cmd(10, moved(0.7)), 0.040, Q0)
    assert c.reject_reasons == {"step": 1}
    assert c.allowed_step(10.0) == pytest.approx(1.0)


def test_silence_holds_then_damps_and_damping_latches():
    c = _llc(session=None, hold_timeout=0.05, damp_timeout=1.0)
    c.tick(10.0, Q0, np.zeros(32))
    assert c.mode == Mode.HOLD  # no controller yet: stand, never damp
    c.on_command(_cmd(1, Q0, Mode.HOLD, session_start=True), 10.0, Q0)
    c.on_command(_cmd(2, Q0), 10.0, Q0)
    c.tick(10.04, Q0, np.zeros(32))
    assert c.mode == Mode.RUN
    c.tick(10.06, Q0, np.zeros(32))
    assert c.mode == Mode.HOLD
    q_sag = Q0 - 0.2
    np.testing.assert_array_equal(c.tick(10.5, q_sag, np.zeros(32)), Q0)  # holds the target
    np.testing.assert_array_equal(c.tick(11.01, q_sag, np.ones(32)), q_sag)  # no stiffness
    assert c.mode == Mode.DAMP
    assert [m for _, m, _ in c.events] == ["RUN", "HOLD", "DAMP"]
    assert not c.on_command(_cmd(3, q_sag), 11.02, q_sag)  # RUN refused while damping
    assert c.on_command(_cmd(4, q_sag, Mode.HOLD), 11.03, q_sag)  # HOLD re-arms ...
    np.testing.assert_array_equal(c.tick(11.04, q_sag, np.zeros(32)), q_sag)  # ... in place
    assert c.on_command(_cmd(5, q_sag + 0.05), 11.05, q_sag)
    assert c.mode == Mode.RUN


def test_duplicates_and_replays_are_counted_and_gains_are_emulated():
    c = _llc()
    assert c.on_command(_cmd(5, Q0), 0.0, Q0)
    assert not c.on_command(_cmd(5, Q0 + 0.05), 0.001, Q0)  # same number: a copy or replay
    assert not c.on_command(_cmd(4, Q0 + 0.05), 0.002, Q0)  # older
    assert c.reject_reasons == {"duplicate": 1, "out_of_order": 1}
    np.testing.assert_array_equal(c.q_target, Q0)  # the robot did not move
    kp_c, kd_c = np.full(32, 50.0), np.full(32, 5.0)
    q_c = Q0 + 0.05
    assert c.on_command(_cmd(6, q_c, kp=kp_c, kd=kd_c), 0.003, Q0)
    q, qd = Q0 + 0.01, np.full(32, 0.3)
    q_t = c.tick(0.004, q, qd)
    np.testing.assert_allclose(KP * (q_t - q) - KD * qd, kp_c * (q_c - q) - kd_c * qd)


def test_gains_beyond_the_bounds_are_refused_and_the_robot_holds():
    c = _llc(kp_max=2 * KP, kd_max=2 * KD)
    assert c.on_command(_cmd(2, Q0 + 0.01, kp=2 * KP, kd=KD), 0.0, Q0)  # at the bound
    kp = KP.copy()
    kp[5] = 1e9  # the kp = 1e9
    assert not c.on_command(_cmd(3, Q0 + 0.02, kp=kp, kd=KD), 0.005, Q0)
    assert not c.on_command(_cmd(4, Q0 + 0.02, kp=KP, kd=2.5 * KD), 0.01, Q0)
    assert c.reject_reasons == {"gains": 2} and c.mode == Mode.HOLD
    np.testing.assert_array_equal(c.q_target, Q0 + 0.01)


def test_one_controller_session_at_a_time_taken_over_only_by_a_session_start():
    c = _llc(session=7, hold_timeout=0.05)
    assert c.on_command(_cmd(100, Q0, session=7), 0.0, Q0)
    # A second controller's session start while the first one commands: refused, counted.
    assert not c.on_command(_cmd(1, Q0, Mode.HOLD, session=8, session_start=True), 0.01, Q0)
    assert c.reject_reasons == {"foreign session": 1} and c.session == 7 and c.needs_answer
    assert c.on_command(_cmd(101, Q0 + 0.01, session=7), 0.02, Q0)
    # The first one goes silent: a command of another session without a start is refused ...
    c.tick(0.1, Q0, np.zeros(32))
    assert c.mode == Mode.HOLD
    assert not c.on_command(_cmd(1, Q0 + 0.02, session=9), 0.2, Q0)
    assert c.reject_reasons["wrong_session"] == 1
    # ... a session start in RUN too; a HOLD start takes over with its own numbering.
    assert not c.on_command(_cmd(1, Q0, session=9, session_start=True), 0.2, Q0)
    assert c.reject_reasons["session start"] == 1
    assert c.on_command(_cmd(2, Q0, Mode.HOLD, session=9, session_start=True), 0.2, Q0)
    assert c.on_command(_cmd(3, Q0 + 0.02, session=9), 0.205, Q0)
    assert c.mode == Mode.RUN and c.session == 9 and c.sessions == 2
    assert [s for _, s in c.session_events] == [7, 9]
    assert not c.on_command(_cmd(102, Q0, session=7), 0.21, Q0)  # the old one is foreign now
    assert c.reject_reasons["foreign session"] == 2


def test_a_replayed_session_start_never_takes_over():
    """An intruder who captured the first controller's (authentic) session start replays it
    once that controller has gone silent: refused, the robot stays put."""
    c = _llc(session=7)
    assert c.on_command(_cmd(2, Q0 + 0.01, session=7), 0.0, Q0)
    c.tick(2.0, Q0, np.zeros(32))  # silent: the robot holds, then damps
    assert not c.on_command(_cmd(1, Q0, Mode.HOLD, session=7, session_start=True), 2.1, Q0)
    assert c.reject_reasons == {"out_of_order": 1}  # still session 7: old news
    c.on_command(_cmd(1, Q0, Mode.HOLD, session=8, session_start=True), 2.2, Q0)  # a new one
    assert c.session == 8
    c.tick(5.0, Q0, np.zeros(32))
    assert not c.on_command(_cmd(1, Q0, Mode.HOLD, session=7, session_start=True), 5.1, Q0)
    assert c.reject_reasons["replay"] == 1 and c.session == 8


def test_commands_for_another_robot_session_are_refused_and_answered():
    """A command addressed to the robot's previous life (before a restart) is refused; a
    session request (robot session 0) is not a rejection; both want an answering state."""
    c = _llc(session=None)
    assert not c.on_command(_cmd(1, Q0, Mode.HOLD, peer=0, session_start=True), 0.0, Q0)
    assert c.rejected == 0 and c.needs_answer
    assert not c.on_command(_cmd(2, Q0, Mode.HOLD, peer=0xDEAD, session_start=True), 0.0, Q0)
    assert not c.on_command(_cmd(3, Q0, peer=0xDEAD), 0.0, Q0)
    assert c.reject_reasons == {"wrong_session": 2} and c.needs_answer and c.session is None
    assert c.on_command(_cmd(4, Q0, Mode.HOLD, session_start=True), 0.0, Q0)
    assert not c.needs_answer and c.session == 1
    # A late copy of the request, from the controller now in command: old news, no answer.
    assert not c.on_command(_cmd(1, Q0, Mode.HOLD, peer=0, session_start=True), 0.0, Q0)
    assert c.reject_reasons == {"wrong_session": 2, "out_of_order": 1} and not c.needs_answer


def test_copies_of_a_session_request_are_old_news():
    """Before its session starts a controller's request copied or overtaken on the network
    is counted as a copy is within a session (the fault relay's counts are then exact)."""
    c = _llc(session=None)
    assert not c.on_command(_cmd(2, Q0, Mode.HOLD, peer=0, session_start=True), 0.0, Q0)
    assert c.needs_answer and c.rejected == 0
    assert not c.on_command(_cmd(2, Q0, Mode.HOLD, peer=0, session_start=True), 0.0, Q0)
    assert not c.on_command(_cmd(1, Q0, Mode.HOLD, peer=0, session_start=True), 0.0, Q0)
    assert c.reject_reasons == {"duplicate": 1, "out_of_order": 1} and not c.needs_answer
    assert not c.on_command(_cmd(1, Q0, Mode.HOLD, session=5, peer=0, session_start=True),
                            0.0, Q0)
    assert c.needs_answer  # another controller's request is news


def test_config_is_validated():
    with pytest.raises(Exception, match="damp_timeout"):
        EmulatorConfig(hold_timeout=1.0, damp_timeout=0.5)
    with pytest.raises(Exception, match="max_gain_ratio"):
        EmulatorConfig(max_gain_ratio=0.0)


# ---- the emulator's loop, driven tick by tick -------------------------------------------
def _emulator(**config):
    """An emulator on a free loopback port, not running: the tests call the pieces of its
    loop (RobotEmulator.run) in order: step() (commands, physics), _handle_commands() (the
    wait on the socket until the tick's deadline), _publish() (the tick's states)."""
    import dataclasses
    import io

    from mcc_drake.diagrams.simulation import mujoco_robot_config
    from mcc_drake.hardware.emulator import RobotEmulator
    from mcc_drake.scenario import load_scenario
    from mcc_drake.sim.mujoco_robot import MujocoRobot

    scenario = load_scenario("knee-contact")
    robot = MujocoRobot(scenario.scene, scene_params=dict(scenario.scene_params),
                        config=dataclasses.replace(mujoco_robot_config(scenario),
                                                   control_period=0.005))
    return RobotEmulator(robot, EmulatorConfig(port=0, **config), out=io.StringIO())


class _Controller:
    """One controller session on loopback: sends HOLD commands, takes the states addressed
    to it through the controller's own acceptance (link.accept_state with plausibility)."""

    def __init__(self, emulator):
        from mcc_drake.hardware import protocol
        from mcc_drake.hardware.link import Link
        from mcc_drake.hardware.plausibility import PlausibilityLimits
        from mcc_drake.hardware.protocol import ProtocolLayout
        from mcc_drake.hardware.transport import UdpTransport

        self.protocol, self.layout = protocol, ProtocolLayout.default()
        robot = ("127.0.0.1", emulator.transport.local_address[1])
        self.transport = UdpTransport(peer=robot, accept_from=robot)
        self.session, self.seq, self.link = protocol.new_session_id(), 0, Link()
        self.limits = PlausibilityLimits(LOWER, UPPER)
        self.states = []  # every state received: (seq, t_robot, last_command_seq)

    def send(self, start=True, robot_session=None, mode=Mode.HOLD, q=Q0, state_age=math.nan):
        self.seq += 1
        peer = robot_session if robot_session is not None else (self.link.robot_session or 0)
        s = self.link.state
        self.transport.send(self.protocol.encode_command(self.layout, JointCommand(
            seq=self.seq, state_seq=0 if s is None else s.seq, t_controller=0.0, mode=mode,
            q_target=q, session=self.session, peer_session=peer, session_start=start,
            state_age=state_age), self.protocol.NO_KEY))

    def receive(self):
        from mcc_drake.hardware import link as links

        for d in self.transport.receive_timed():
            s = self.protocol.decode_state(self.layout, d.data, self.protocol.NO_KEY)
            self.states.append((s.seq, s.t_robot, s.last_command_seq))
            links.accept_state(self.link, s, d.arrival, session=self.session,
                               limits=self.limits, joint_names=tuple(jvrc1.JOINT_NAMES))


def _serve(emulator, wait=0.002):
    time.sleep(wait)  # the datagram is in the socket
    emulator._handle_commands()


@pytest.mark.parametrize("lockstep", [True, False])
def test_each_controller_session_gets_one_state_per_tick_with_a_new_robot_time(lockstep):
    """The session handshake (low_level.py) when requests and the start meet in one tick.
    A controller that heard nothing within its 10 ms re-sends its session request; on a
    loaded machine both copies reach the robot within one tick (its loop stalled), and an
    answer sent at each intake carried that tick's stamp twice: in lockstep, the physics
    time, so the controller rejected the second genuine state as `robot_time` (what the
    two-host knee run saw). Answers now go out with the tick's states, at most one per
    controller session, and none to the session in command, whose state says it all."""
    emulator = _emulator(lockstep=lockstep)
    first, second = _Controller(emulator), _Controller(emulator)
    try:
        emulator.step()
        first.send()
        _serve(emulator)
        _serve(emulator, wait=emulator.period)  # a period of wall time, the same tick
        first.send()  # the controller's re-sent request
        _serve(emulator)
        emulator._publish()
        _serve(emulator)
        first.receive()
        assert len(first.states) == 1 and first.states[0][2] == 0  # one answer, no ack
        robot_session = first.link.robot_session
        assert robot_session == emulator.session
        # The next tick: a late request and the start meet in the serve window; the tick's
        # state acknowledges the start, and no answer repeats it.
        emulator.step()
        first.send(robot_session=0)
        first.send(robot_session=robot_session)
        _serve(emulator)
        emulator._publish()
        # A second controller asks while the first commands: its answer is its own.
        emulator.step()
        second.send()
        first.send(start=False)
        _serve(emulator)
        emulator._publish()
        _serve(emulator)
        first.receive()
        second.receive()
    finally:
        first.transport.close()
        second.transport.close()
        emulator.transport.close()
    assert [ack for _, _, ack in first.states] == [0, 4, 5]
    assert len(second.states) == 1 and second.states[0][2] == 0
    times = [t for _, t, _ in first.states]
    assert np.all(np.diff(times) > 0), first.states
    assert first.link.rejected == {} and second.link.rejected == {}, first.link.rejected
    assert first.link.established and emulator.stats["answers"] == 2
    assert emulator.controller.session == first.session


def test_a_command_between_ticks_is_taken_in_at_once_and_in_force_from_the_next_tick():
    """The robot's tick (step: commands, physics), its wait on the socket until the deadline,
    its publication: a command arriving in the wait is taken in there (the state published
    at the deadline acknowledges it), its target drives the next tick's physics, not the
    finished one's, and the robot's round-trip sample is its whole loop minus the
    controller's hold that the command reports (state_age)."""
    emulator = _emulator()
    controller = _Controller(emulator)
    command_port = emulator.robot.joint_position_command_port
    try:
        emulator.step()
        controller.send()  # the session request
        _serve(emulator)
        emulator._publish()
        controller.receive()
        emulator.step()
        controller.send(robot_session=controller.link.robot_session)  # the session start
        _serve(emulator)
        emulator._publish()
        controller.receive()
        assert controller.link.established
        emulator.step()  # the tick's physics is done; the robot waits for its deadline
        target = Q0.copy()
        target[0] += 0.02
        controller.send(start=False, mode=Mode.RUN, q=target, state_age=0.003)
        _serve(emulator)
        np.testing.assert_array_equal(emulator.controller.q_target, target)  # taken in
        np.testing.assert_array_equal(command_port.Eval(emulator._context), Q0)
        emulator._publish()
        controller.receive()
        emulator.step()
        np.testing.assert_array_equal(command_port.Eval(emulator._context), target)
    finally:
        controller.transport.close()
        emulator.transport.close()
    seq, _, ack = controller.states[-1]
    assert ack == controller.seq and controller.link.state.robot_mode == Mode.RUN
    assert controller.link.state.command_age >= 0.0
    # The command's state_age travels as float32 (protocol.py): 0.003 arrives as 0.0030000000261,
    # which a relative tolerance on a ~25 us round trip does not absorb (it failed on a quiet
    # machine, where the round trip is shortest); the robot subtracts exactly that value.
    sent_age = float(np.float32(0.003))
    assert emulator._round_trip[-1] == pytest.approx(
        emulator._state_to_command[-1] - sent_age, rel=0.0, abs=1e-15)
    assert controller.link.rejected == {} and emulator.controller.rejected == 0


# ---- two processes ---------------------------------------------------------------------


def test_the_emulator_process_acknowledges_commands_between_its_ticks():
    """The emulator process with a controller answering each state after a random hold of
    0..4 ms: the handshake, every acknowledged command answering a state published before
    it, the round trip measured at both ends, a replay from another port dropped, gains
    beyond the bound refused. How short the round trip is, is a benchmark
    (benchmarks/bench_hardware.py `hardware_round_trip`), not asserted: the machine's speed
    swings. The mechanism is tested tick by tick above."""
    from mcc_drake.hardware import protocol
    from mcc_drake.hardware.protocol import ProtocolLayout
    from mcc_drake.hardware.transport import UdpTransport

    layout = ProtocolLayout.default()
    port = free_port()
    emulator = Emulator(port)
    rng = np.random.default_rng(0)
    sent, client_rtt, answered = {}, [], {}  # command seq -> the state seq it answered
    acks = []  # (state seq, command seq it acknowledges)
    try:
        emulator.wait_for("ready", 60)
        with UdpTransport(peer=("127.0.0.1", port), accept_from=("127.0.0.1", port)) as link:
            session, seq = protocol.new_session_id(), 0
            robot_session, established = 0, False  # the session handshake (low_level.py)
            deadline = time.monotonic() + 60.0  # a guard against a hang only
            while seq < 400 and time.monotonic() < deadline:
                if not link.wait_readable(0.05):
                    state = None
                else:
                    d = link.receive_timed()[-1]
                    state = protocol.decode_state(layout, d.data, protocol.NO_KEY)
                    robot_session = state.session
                    established = established or state.last_command_seq > 0
                    acks.append((state.seq, state.last_command_seq))
                    if state.last_command_seq in sent and math.isfinite(state.command_age):
                        client_rtt.append(d.arrival - sent.pop(state.last_command_seq)
                                          - state.command_age)
                    time.sleep(rng.uniform(0.0, 0.004))  # the controller's tick and compute
                seq += 1
                now = time.monotonic()
                data = protocol.encode_command(layout, JointCommand(
                    seq=seq, state_seq=0 if state is None else state.seq, t_controller=now,
                    mode=Mode.HOLD, q_target=Q0, session=session, peer_session=robot_session,
                    session_start=not established,
                    state_age=math.nan if state is None else now - d.arrival), protocol.NO_KEY)
                link.send(data)
                sent[seq] = now
                answered[seq] = 0 if state is None else state.seq
            # The newest command replayed from another port of the allowed host: old news,
            # counted, and the robot keeps publishing to its controller, not to the sender.
            with UdpTransport(peer=("127.0.0.1", port)) as stranger:
                stranger.send(data)
                time.sleep(0.1)
                assert stranger.receive_all() == []
                assert link.receive_all()
            # Gains beyond --max-gain-ratio (2) times the servos' own: refused.
            kp = np.array([jvrc1.SERVO_GAINS[n][0] for n in jvrc1.JOINT_NAMES])
            kp[0] = 1e9
            link.send(protocol.encode_command(layout, JointCommand(
                seq=seq + 1, state_seq=0, t_controller=0.0, mode=Mode.RUN, q_target=Q0,
                kp=kp, kd=np.ones(32), session=session, peer_session=robot_session),
                protocol.NO_KEY))
            time.sleep(0.05)
    finally:
        stats = emulator.stop()
    assert stats["sessions"] == 1
    assert stats["reject_reasons"] == {"duplicate": 1, "gains": 1}, stats["reject_reasons"]
    assert seq == 400
    # Every acknowledgement names a command that answered an earlier state, and the
    # acknowledged command never goes back.
    acked = [(s, c) for s, c in acks if c]
    assert all(answered[c] < s for s, c in acked)
    assert all(b >= a for (_, a), (_, b) in zip(acked, acked[1:], strict=False))
    # Most commands are acknowledged (one is not when the next one reaches the robot in the
    # same tick) and give a round-trip sample at both ends; the whole loop includes the
    # controller's hold, which the round trip subtracts.
    robot = stats["round_trip"]
    assert len(client_rtt) > 200 and robot["n"] >= len(client_rtt), (robot, len(client_rtt))
    assert stats["state_to_command"]["n"] == robot["n"]
    assert stats["state_to_command"]["median_ms"] >= robot["median_ms"]
