"""The controller's link bookkeeping (hardware/link.py) as pure functions: acceptance by
sequence number within a robot session, the robot clock offset and state age, the mode to
command, and the latched safety stops."""

import math

import numpy as np
import pytest

from mcc_drake.hardware import link as links
from mcc_drake.hardware.link import CLOCK_DRIFT_ALLOWANCE, Link
from mcc_drake.hardware.protocol import Mode, RobotState

STALE, DAMP = 0.05, 1.0


def _state(seq, t_robot, session=1, mode=Mode.RUN, last_command_seq=0) -> RobotState:
    return RobotState(seq=seq, t_robot=t_robot, joint_positions=np.zeros(32),
                      joint_velocities=np.zeros(32), imu=np.zeros(10), foot_wrenches=np.zeros(12),
                      tactile={}, robot_mode=mode, last_command_seq=last_command_seq,
                      session=session)


def test_newer_in_wrapping_sequence_arithmetic():
    assert links.newer(5, 4) and not links.newer(4, 5) and not links.newer(4, 4)
    assert links.newer(2, 0xFFFFFFFE)  # across the wrap
    assert not links.newer(0xFFFFFFFE, 2)


def test_duplicates_and_older_packets_are_counted_apart():
    link = Link()
    assert links.accept_state(link, _state(10, 1.0), 100.0)
    assert not links.accept_state(link, _state(10, 1.0), 100.001)
    assert not links.accept_state(link, _state(8, 0.99), 100.002)
    assert links.accept_state(link, _state(11, 1.005), 100.005)
    assert link.rejected == {"duplicate": 1, "out_of_order": 1}
    assert link.counts["states_received"] == 2 and link.state.seq == 11


def test_state_age_follows_the_robot_clock_not_the_arrival():
    link = Link()
    links.accept_state(link, _state(1, 5.000), 100.0005)  # 0.5 ms on the wire
    links.accept_state(link, _state(2, 5.005), 100.0053)  # the least delayed: offset 95.0003
    assert link.clock_offset == pytest.approx(95.0003 + CLOCK_DRIFT_ALLOWANCE * 0.0048)
    # Measured at 5.010 but queued 30 ms: it arrives at 100.040 and is 30 ms old then.
    links.accept_state(link, _state(3, 5.010), 100.040)
    assert links.state_age(link, 100.040) == pytest.approx(0.0297, abs=1e-3)
    assert links.state_delay(link) == pytest.approx(0.0297, abs=1e-3)
    # Without new packets the age grows with the controller's clock.
    assert links.state_age(link, 100.140) == pytest.approx(0.1297, abs=1e-3)


def test_a_constant_extra_delay_is_absorbed_only_slowly():
    link = Link()
    t = 0.0
    for k in range(200):  # 1 s of packets with 1 ms delay
        t = 0.005 * k
        links.accept_state(link, _state(k + 1, t), 50.0 + t + 0.001)
    for k in range(200, 400):  # then a persistent 80 ms queue
        t = 0.005 * k
        links.accept_state(link, _state(k + 1, t), 50.0 + t + 0.081)
    # After 1.08 s (the queue's first 80 ms included), 0.01 s/s has absorbed 10.8 ms of it.
    assert links.state_delay(link) == pytest.approx(0.08 - CLOCK_DRIFT_ALLOWANCE * 1.08,
                                                    abs=1e-4)
    assert links.state_age(link, 50.0 + t + 0.081) > STALE


def test_modes_hold_then_resume_then_latch_damp():
    link = Link(t0=0.0)
    links.accept_state(link, _state(1, 0.0), 10.0)
    link.mode_sent = Mode.RUN
    assert links.decide_mode(link, 10.01, STALE, DAMP) == Mode.RUN
    assert links.decide_mode(link, 10.06, STALE, DAMP) == Mode.HOLD
    assert links.decide_mode(link, 10.07, STALE, DAMP) == Mode.HOLD
    links.accept_state(link, _state(2, 0.075), 10.075)
    assert links.decide_mode(link, 10.076, STALE, DAMP) == Mode.RUN
    assert link.counts["stale_events"] == 1
    assert links.decide_mode(link, 11.2, STALE, DAMP) == Mode.DAMP
    links.accept_state(link, _state(3, 1.2), 11.2)  # fresh again: the stop stays
    assert links.decide_mode(link, 11.201, STALE, DAMP) == Mode.DAMP
    assert [e[1] for e in link.events] == ["stale", "fresh", "stale", "safety_stop"]
    report = links.report(link, wrong_source=2)
    assert report["safety_stop"]["mode"] == "DAMP"
    assert report["rejected_by_reason"] == {"wrong_source": 2}


def test_a_restarted_robot_latches_hold_and_is_not_out_of_order():
    link = Link()
    links.accept_state(link, _state(500, 9.0, session=1), 100.0)
    link.mode_sent, link.first_run_seq = Mode.RUN, 3
    assert links.accept_state(link, _state(1, 0.005, session=2), 100.5)
    assert link.rejected == {} and link.counts["robot_restarts"] == 1
    assert link.clock_offset == pytest.approx(100.495)  # the new robot's clock
    assert links.decide_mode(link, 100.501, STALE, DAMP) == Mode.HOLD
    assert "robot restarted" in link.safety_stop


def test_a_robot_restart_before_any_motion_is_no_stop():
    link = Link()
    links.accept_state(link, _state(500, 9.0, session=1), 100.0)
    links.accept_state(link, _state(1, 0.005, session=2), 100.5)
    assert link.safety_stop == "" and link.counts["robot_restarts"] == 1


def test_a_robot_that_damps_on_its_own_latches_damp():
    link = Link()
    links.accept_state(link, _state(1, 0.0), 10.0)
    link.mode_sent, link.first_run_seq = Mode.RUN, 7
    # It still reports the DAMP of before our first RUN reached it: not yet a stop.
    links.accept_state(link, _state(2, 0.005, mode=Mode.DAMP, last_command_seq=6), 10.005)
    assert link.safety_stop == ""
    links.accept_state(link, _state(3, 0.010, mode=Mode.DAMP, last_command_seq=9), 10.010)
    assert link.safety_stop and link.safety_mode == Mode.DAMP
    assert links.decide_mode(link, 10.011, STALE, DAMP) == Mode.DAMP


def test_round_trip_from_the_acknowledging_state():
    link = Link()
    link.send_wall = {4: 20.000}
    s = _state(1, 0.0, last_command_seq=4)
    s.command_age = 0.003  # the robot held the command 3 ms before this state left
    links.accept_state(link, s, 20.0035)
    assert link.round_trip_s == pytest.approx(0.0005)
    assert link.ack_delay_s == pytest.approx(0.0035)
    assert 4 not in link.send_wall and math.isnan(Link().round_trip_s)


def test_loop_delay_from_the_answered_state_by_the_robot_clock():
    """Sample of state (robot clock 1.000) -> command answering it arrives at the robot at
    1.012 (state at 1.015 held it 3 ms): 12 ms of loop, whatever the clock offset."""
    link = Link()
    link.send_wall, link.send_answers = {7: 50.0}, {7: 1.000}
    s = _state(1, 1.015, last_command_seq=7)
    s.command_age = 0.003
    links.accept_state(link, s, 50.002)
    assert link.loop_delay_s == pytest.approx(0.012)
    assert 7 not in link.send_answers
    # the next sample moves the running mean by LOOP_DELAY_SMOOTHING of the difference
    link.send_wall, link.send_answers = {8: 50.01}, {8: 1.010}
    s = _state(2, 1.040, last_command_seq=8)
    s.command_age = 0.0
    links.accept_state(link, s, 50.03)
    assert link.loop_delay_s == pytest.approx(0.012 + links.LOOP_DELAY_SMOOTHING * 0.018)
    # a command that answered no state, or a state without command_age, leaves it alone
    link.send_wall, link.send_answers = {9: 50.04}, {9: math.nan}
    links.accept_state(link, _state(3, 1.050, last_command_seq=9), 50.05)
    assert link.loop_delay_s == pytest.approx(0.012 + links.LOOP_DELAY_SMOOTHING * 0.018)


def test_schedule_lag_of_late_ticks():
    """Lag behind the real-time schedule set by the first tick; never negative."""
    link = Link()
    links.update_schedule_lag(link, 100.0, 0.0)
    assert link.schedule_lag_s == 0.0
    links.update_schedule_lag(link, 100.004, 0.005)  # early: on schedule
    assert link.schedule_lag_s == 0.0
    links.update_schedule_lag(link, 100.018, 0.010)  # 8 ms late
    assert link.schedule_lag_s == pytest.approx(0.008)
