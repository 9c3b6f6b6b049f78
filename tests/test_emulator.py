"""The robot emulator: its low-level command logic (limits, step, timeouts, damping latch,
gains, controller sessions), the emulator process answering promptly between its ticks, and
(slow) the two-process loop: the controller balances the emulated robot over UDP for 3 s real
time, then commands stopping make the robot hold, then damp."""

import json
import math
import time

import numpy as np
import pytest
from conftest import Emulator, free_port

from mcc_drake.analysis.log_format import load_log
from mcc_drake.hardware.emulator import EmulatorConfig, LowLevelController
from mcc_drake.hardware.protocol import JointCommand, Mode
from mcc_drake.models import jvrc1

Q0 = jvrc1.initial_joint_vector()
LIMITS = jvrc1.joint_limits()
LOWER = np.array([LIMITS[n][0] for n in jvrc1.JOINT_NAMES])
UPPER = np.array([LIMITS[n][1] for n in jvrc1.JOINT_NAMES])
KP = np.full(32, 100.0)
KD = np.full(32, 2.0)


def _llc(**kw) -> LowLevelController:
    return LowLevelController(LOWER, UPPER, Q0.copy(), KP, KD, **kw)


def _cmd(seq, q, mode=Mode.RUN, session=1, **kw) -> JointCommand:
    return JointCommand(seq=seq, state_seq=0, t_controller=0.0, mode=mode, q_target=q,
                        session=session, **kw)


def test_run_within_limits_and_step_is_applied():
    c = _llc(max_step=0.1)
    q = Q0 + 0.05
    assert c.on_command(_cmd(1, q), 0.0, Q0)
    assert c.mode == Mode.RUN
    np.testing.assert_array_equal(c.tick(0.001, Q0, np.zeros(32)), q)


@pytest.mark.parametrize("edit, reason", [
    (lambda q: q.__setitem__(3, UPPER[3] + 0.01) or q, "joint limit"),
    (lambda q: q.__setitem__(0, q[0] + 0.2) or q, "step"),
])
def test_unsafe_commands_are_rejected_and_the_robot_holds(edit, reason):
    c = _llc(max_step=0.1)
    assert c.on_command(_cmd(1, Q0 + 0.01), 0.0, Q0)
    assert not c.on_command(_cmd(2, edit(Q0 + 0.01)), 0.005, Q0)
    assert c.mode == Mode.HOLD and c.rejected == 1 and c.reject_reasons == {reason: 1}
    np.testing.assert_array_equal(c.tick(0.006, Q0, np.zeros(32)), Q0 + 0.01)
    assert c.on_command(_cmd(3, Q0 + 0.02), 0.01, Q0)  # a valid command resumes
    assert c.mode == Mode.RUN


def test_the_step_limit_is_a_speed_limit_after_lost_commands():
    j = int(np.argmax(UPPER - Q0))  # the joint with the most room to move

    def moved(delta):
        q = Q0.copy()
        q[j] += delta
        return q

    c = _llc(max_step=0.1, period=0.005, hold_timeout=0.05)
    assert c.on_command(_cmd(1, Q0), 0.0, Q0)
    assert not c.on_command(_cmd(2, moved(0.15)), 0.005, Q0)  # 0.15 rad in one period
    c = _llc(max_step=0.1, period=0.005, hold_timeout=0.05)
    assert c.on_command(_cmd(1, Q0), 0.0, Q0)
    # Three commands lost: 0.25 rad after four periods is within 0.1 rad per period ...
    assert c.on_command(_cmd(5, moved(0.25)), 0.020, Q0)
    # ... 0.45 rad more after four more periods is not; the allowance stops at hold_timeout's.
    assert not c.on_command(_cmd(9, moved(0.7)), 0.040, Q0)
    assert c.reject_reasons == {"step": 1}
    assert c.allowed_step(10.0) == pytest.approx(1.0)


def test_silence_holds_then_damps_and_damping_latches():
    c = _llc(hold_timeout=0.05, damp_timeout=1.0)
    c.tick(10.0, Q0, np.zeros(32))
    assert c.mode == Mode.HOLD  # no controller yet: stand, never damp
    c.on_command(_cmd(1, Q0), 10.0, Q0)
    c.tick(10.04, Q0, np.zeros(32))
    assert c.mode == Mode.RUN
    c.tick(10.06, Q0, np.zeros(32))
    assert c.mode == Mode.HOLD
    q_sag = Q0 - 0.2
    np.testing.assert_array_equal(c.tick(10.5, q_sag, np.zeros(32)), Q0)  # holds the target
    np.testing.assert_array_equal(c.tick(11.01, q_sag, np.ones(32)), q_sag)  # no stiffness
    assert c.mode == Mode.DAMP
    assert [m for _, m, _ in c.events] == ["RUN", "HOLD", "DAMP"]
    assert not c.on_command(_cmd(2, q_sag), 11.02, q_sag)  # RUN refused while damping
    assert c.on_command(_cmd(3, q_sag, Mode.HOLD), 11.03, q_sag)  # HOLD re-arms ...
    np.testing.assert_array_equal(c.tick(11.04, q_sag, np.zeros(32)), q_sag)  # ... in place
    assert c.on_command(_cmd(4, q_sag + 0.05), 11.05, q_sag)
    assert c.mode == Mode.RUN


def test_duplicates_are_ignored_and_gains_are_emulated():
    c = _llc()
    assert c.on_command(_cmd(5, Q0), 0.0, Q0)
    assert not c.on_command(_cmd(5, Q0 + 0.05), 0.001, Q0)
    assert not c.on_command(_cmd(4, Q0 + 0.05), 0.002, Q0)
    assert c.rejected == 0
    kp_c, kd_c = np.full(32, 50.0), np.full(32, 5.0)
    q_c = Q0 + 0.05
    assert c.on_command(_cmd(6, q_c, kp=kp_c, kd=kd_c), 0.003, Q0)
    q, qd = Q0 + 0.01, np.full(32, 0.3)
    q_t = c.tick(0.004, q, qd)
    np.testing.assert_allclose(KP * (q_t - q) - KD * qd, kp_c * (q_c - q) - kd_c * qd)


def test_one_controller_session_at_a_time():
    c = _llc(hold_timeout=0.05)
    assert c.on_command(_cmd(100, Q0, session=7), 0.0, Q0)
    # A second controller while the first one commands: refused, counted.
    assert not c.on_command(_cmd(1, Q0 + 0.01, session=8), 0.01, Q0)
    assert c.reject_reasons == {"foreign session": 1} and c.session == 7
    assert c.on_command(_cmd(101, Q0 + 0.01, session=7), 0.02, Q0)
    # The first one goes silent: a restarted controller takes over with its own numbering.
    c.tick(0.1, Q0, np.zeros(32))
    assert c.mode == Mode.HOLD
    assert c.on_command(_cmd(1, Q0, Mode.HOLD, session=9), 0.2, Q0)
    assert c.on_command(_cmd(2, Q0 + 0.02, session=9), 0.205, Q0)
    assert c.mode == Mode.RUN and c.session == 9 and c.sessions == 2
    assert [s for _, s in c.session_events] == [7, 9]
    assert not c.on_command(_cmd(101, Q0, session=7), 0.21, Q0)  # the old one is foreign now


def test_config_is_validated():
    with pytest.raises(Exception, match="damp_timeout"):
        EmulatorConfig(hold_timeout=1.0, damp_timeout=0.5)


# ---- two processes ---------------------------------------------------------------------
@pytest.mark.slow
def test_controller_balances_the_emulated_robot_then_silence_holds_and_damps(tmp_path):
    from pydrake.systems.analysis import Simulator

    from mcc_drake.hardware.interface import HardwareInterfaceConfig, RobotHardwareInterface
    from mcc_drake.run import run_hardware
    from mcc_drake.scenario import load_scenario

    port = free_port()
    emulator = Emulator(port, "--lockstep")
    try:
        ready = emulator.wait_for("ready", 60)
        assert ready["state_bytes"] == 1464 and ready["command_bytes"] == 812
        # Lockstep keeps the physics in step with a controller slower than real time (a
        # loaded 2-core CI machine); the link, the protocol and the processes are the real ones.
        result = run_hardware(
            load_scenario("knee-contact", ["duration=3.0"]), f"udp://127.0.0.1:{port}",
            tmp_path / "hw", record_html=False,
            interface_config=HardwareInterfaceConfig(sync_timeout=0.05))
        out = result.out_dir
        summary = json.loads((out / "summary.json").read_text())
        assert summary["backend"] == "hardware" and summary["completed"]
        hw = summary["hardware"]
        assert hw["packets_rejected"] == 0 and hw["robot_commands_rejected"] == 0
        assert hw["states_received"] > 300
        log = load_log(out / "log.npz")
        # The emulator's true base pose (debug field): upright at standing height throughout.
        assert np.all(np.isfinite(log["base_position"]))
        assert log["base_position"][:, 2].min() > 0.75
        assert np.abs(log["base_rpy"][:, :2]).max() < math.radians(10)
        assert np.all(np.isnan(log["com_true"]))
        emulator.wait_for("mode", 5, mode="HOLD", reason="HOLD commanded")

        # A controller that stops without a word: the robot holds, then damps.
        since = len(emulator.events)
        interface = RobotHardwareInterface(HardwareInterfaceConfig(
            robot_address=f"udp://127.0.0.1:{port}"), period=0.005)
        context = interface.CreateDefaultContext()
        interface.joint_position_command_port.FixValue(context, Q0)
        simulator = Simulator(interface, context)
        simulator.set_target_realtime_rate(1.0)
        simulator.Initialize()
        simulator.AdvanceTo(0.3)
        interface.close()
        t_stop = time.monotonic()
        emulator.wait_for("mode", 3, since, mode="DAMP")
        modes = [e for e in emulator.events[since:] if e["event"] == "mode"]
        assert [e["mode"] for e in modes[-3:]] == ["RUN", "HOLD", "DAMP"]
        hold, damp = modes[-2], modes[-1]
        assert hold["reason"].startswith("no command for")
        assert 0.9 < damp["t"] - hold["t"] < 1.1
        assert time.monotonic() - t_stop < 2.5
    finally:
        stats = emulator.stop()
    assert stats.get("rejected") == 0, stats


def test_emulator_takes_commands_in_between_its_ticks():
    """A command is taken in when it arrives, not at the next 5 ms tick: answering each state
    after a random hold of 0..4 ms, the round trip (both ends' holds removed) stays far below
    a tick, measured by the robot (its `stopped` event) and by the controller side here."""
    from mcc_drake.hardware import protocol
    from mcc_drake.hardware.protocol import ProtocolLayout
    from mcc_drake.hardware.transport import UdpTransport

    layout = ProtocolLayout.default()
    port = free_port()
    emulator = Emulator(port)
    rng = np.random.default_rng(0)
    sent, client_rtt = {}, []
    try:
        emulator.wait_for("ready", 60)
        with UdpTransport(peer=("127.0.0.1", port), accept_from=("127.0.0.1", port)) as link:
            session, seq = protocol.new_session_id(), 0
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline:
                if not link.wait_readable(0.05):
                    state = None
                else:
                    d = link.receive_timed()[-1]
                    state = protocol.decode_state(layout, d.data)
                    if state.last_command_seq in sent and math.isfinite(state.command_age):
                        client_rtt.append(d.arrival - sent.pop(state.last_command_seq)
                                          - state.command_age)
                    time.sleep(rng.uniform(0.0, 0.004))  # the controller's tick and compute
                seq += 1
                now = time.monotonic()
                link.send(protocol.encode_command(layout, JointCommand(
                    seq=seq, state_seq=0 if state is None else state.seq, t_controller=now,
                    mode=Mode.HOLD, q_target=Q0, session=session,
                    state_age=math.nan if state is None else now - d.arrival)))
                sent[seq] = now
    finally:
        stats = emulator.stop()
    assert stats["sessions"] == 1 and stats["rejected"] == 0
    robot = stats["round_trip"]
    assert robot["n"] > 200 and robot["median_ms"] < 1.0, robot
    # The full loop includes the client's 0..4 ms hold: it is what the round trip subtracts.
    assert stats["state_to_command"]["median_ms"] > robot["median_ms"] + 1.0
    assert len(client_rtt) > 200 and np.median(client_rtt) < 1e-3, np.median(client_rtt)
