"""The controller's link bookkeeping (hardware/link.py) as pure functions: acceptance by
controller session, robot session and sequence number, plausibility (every implausible class
rejected and counted, the last good state kept, a HOLD stop after implausible_timeout), the
robot clock offset and state age, the mode to command, and the latched safety stops."""

import math
import re

import numpy as np
import pytest

from mcc_drake.hardware import link as links
from mcc_drake.hardware.link import CLOCK_DRIFT_ALLOWANCE, Link
from mcc_drake.hardware.plausibility import PlausibilityLimits
from mcc_drake.hardware.protocol import Mode, RobotState
from mcc_drake.hardware.transport import TransportStats

STALE, DAMP = 0.05, 1.0
CONTROLLER = 0xC0FFEE  # this controller's session id
LIMITS = PlausibilityLimits(np.full(32, -2.0), np.full(32, 2.0))
NAMES = tuple(f"J{i}" for i in range(32))


def _state(seq, t_robot, session=1, mode=Mode.RUN, last_command_seq=0,
           peer=CONTROLLER) -> RobotState:
    return RobotState(seq=seq, t_robot=t_robot, joint_positions=np.zeros(32),
                      joint_velocities=np.zeros(32), imu=np.r_[1.0, np.zeros(9)],
                      foot_wrenches=np.zeros(12), tactile={}, robot_mode=mode,
                      last_command_seq=last_command_seq, session=session, peer_session=peer)


def _accept(link, s, arrival, **kw) -> bool:
    return links.accept_state(link, s, arrival, session=CONTROLLER, **kw)


def test_duplicates_and_older_packets_are_counted_apart():
    link = Link()
    assert _accept(link, _state(10, 1.0), 100.0)
    assert not _accept(link, _state(10, 1.0), 100.001)
    assert not _accept(link, _state(8, 0.99), 100.002)
    assert _accept(link, _state(11, 1.005), 100.005)
    assert link.rejected == {"duplicate": 1, "out_of_order": 1}
    assert link.counts["states_received"] == 2 and link.state.seq == 11


def test_state_age_follows_the_robot_clock_not_the_arrival():
    link = Link()
    _accept(link, _state(1, 5.000), 100.0005)  # 0.5 ms on the wire
    _accept(link, _state(2, 5.005), 100.0053)  # the least delayed: offset 95.0003
    assert link.clock_offset == pytest.approx(95.0003 + CLOCK_DRIFT_ALLOWANCE * 0.0048)
    # Measured at 5.010 but queued 30 ms: it arrives at 100.040 and is 30 ms old then.
    _accept(link, _state(3, 5.010), 100.040)
    assert links.state_age(link, 100.040) == pytest.approx(0.0297, abs=1e-3)
    assert links.state_delay(link) == pytest.approx(0.0297, abs=1e-3)
    # Without new packets the age grows with the controller's clock.
    assert links.state_age(link, 100.140) == pytest.approx(0.1297, abs=1e-3)


def test_a_lockstep_robot_that_acknowledged_the_newest_command_is_fresh_however_late():
    """A lockstep robot waits for the next command: the controller's own delay (a process
    starved of CPU) does not make its state stale; a state not acknowledging the newest
    command ages from its arrival, so a robot that went silent is stale as ever."""
    link = Link(robot_clock_ages=False)
    link.command_seq = 7
    _accept(link, _state(1, 2.000, last_command_seq=7), 100.0)
    assert links.state_age(link, 100.8) == 0.0
    assert links.decide_mode(link, 100.8, STALE, DAMP) == Mode.RUN
    link.command_seq = 8  # the next command is sent, no acknowledgement comes
    assert links.state_age(link, 100.9) == pytest.approx(0.9)
    assert links.decide_mode(link, 100.9, STALE, DAMP) == Mode.HOLD
    assert links.decide_mode(link, 101.1, STALE, DAMP) == Mode.DAMP  # latched stop


def test_a_constant_extra_delay_is_absorbed_only_slowly():
    link = Link()
    t = 0.0
    for k in range(200):  # 1 s of packets with 1 ms delay
        t = 0.005 * k
        _accept(link, _state(k + 1, t), 50.0 + t + 0.001)
    for k in range(200, 400):  # then a persistent 80 ms queue
        t = 0.005 * k
        _accept(link, _state(k + 1, t), 50.0 + t + 0.081)
    # After 1.08 s (the queue's first 80 ms included), 0.01 s/s has absorbed 10.8 ms of it.
    assert links.state_delay(link) == pytest.approx(0.08 - CLOCK_DRIFT_ALLOWANCE * 1.08,
                                                    abs=1e-4)
    assert links.state_age(link, 50.0 + t + 0.081) > STALE


def test_modes_hold_then_resume_then_latch_damp():
    link = Link(t0=0.0)
    _accept(link, _state(1, 0.0), 10.0)
    link.mode_sent = Mode.RUN
    assert links.decide_mode(link, 10.01, STALE, DAMP) == Mode.RUN
    assert links.decide_mode(link, 10.06, STALE, DAMP) == Mode.HOLD
    assert links.decide_mode(link, 10.07, STALE, DAMP) == Mode.HOLD
    _accept(link, _state(2, 0.075), 10.075)
    assert links.decide_mode(link, 10.076, STALE, DAMP) == Mode.RUN
    assert link.counts["stale_events"] == 1
    assert links.decide_mode(link, 11.2, STALE, DAMP) == Mode.DAMP
    _accept(link, _state(3, 1.2), 11.2)  # fresh again: the stop stays
    assert links.decide_mode(link, 11.201, STALE, DAMP) == Mode.DAMP
    assert [e[1] for e in link.events] == ["stale", "fresh", "stale", "safety_stop"]
    report = links.report(link, TransportStats(wrong_source=2))
    assert report["safety_stop"]["mode"] == "DAMP"
    assert report["rejected_by_reason"] == {"wrong_source": 2}


def test_a_restarted_robot_latches_hold_and_is_not_out_of_order():
    link = Link()
    _accept(link, _state(500, 9.0, session=1), 100.0)
    link.mode_sent, link.first_run_seq = Mode.RUN, 3
    assert _accept(link, _state(1, 0.005, session=2), 100.5)
    assert link.rejected == {} and link.counts["robot_restarts"] == 1
    assert link.clock_offset == pytest.approx(100.495)  # the new robot's clock
    assert links.decide_mode(link, 100.501, STALE, DAMP) == Mode.HOLD
    assert "robot restarted" in link.safety_stop


def test_a_robot_restart_before_any_motion_is_no_stop():
    link = Link()
    _accept(link, _state(500, 9.0, session=1), 100.0)
    _accept(link, _state(1, 0.005, session=2), 100.5)
    assert link.safety_stop == "" and link.counts["robot_restarts"] == 1


def test_a_robot_that_damps_on_its_own_latches_damp():
    link = Link()
    _accept(link, _state(1, 0.0), 10.0)
    link.mode_sent, link.first_run_seq = Mode.RUN, 7
    # It still reports the DAMP of before our first RUN reached it: not yet a stop.
    _accept(link, _state(2, 0.005, mode=Mode.DAMP, last_command_seq=6), 10.005)
    assert link.safety_stop == ""
    _accept(link, _state(3, 0.010, mode=Mode.DAMP, last_command_seq=9), 10.010)
    assert link.safety_stop and link.safety_mode == Mode.DAMP
    assert links.decide_mode(link, 10.011, STALE, DAMP) == Mode.DAMP


def test_round_trip_from_the_acknowledging_state():
    link = Link()
    link.send_wall = {4: 20.000}
    s = _state(1, 0.0, last_command_seq=4)
    s.command_age = 0.003  # the robot held the command 3 ms before this state left
    _accept(link, s, 20.0035)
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
    _accept(link, s, 50.002)
    assert link.loop_delay_s == pytest.approx(0.012)
    assert 7 not in link.send_answers
    # the next sample moves the running mean by LOOP_DELAY_SMOOTHING of the difference
    link.send_wall, link.send_answers = {8: 50.01}, {8: 1.010}
    s = _state(2, 1.040, last_command_seq=8)
    s.command_age = 0.0
    _accept(link, s, 50.03)
    assert link.loop_delay_s == pytest.approx(0.012 + links.LOOP_DELAY_SMOOTHING * 0.018)
    # a command that answered no state, or a state without command_age, leaves it alone
    link.send_wall, link.send_answers = {9: 50.04}, {9: math.nan}
    _accept(link, _state(3, 1.050, last_command_seq=9), 50.05)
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


def test_states_of_another_controller_session_or_an_earlier_robot_are_dropped():
    link = Link()
    assert not _accept(link, _state(1, 1.0, peer=0x1234), 10.0)  # addressed to another
    assert link.state is None
    assert _accept(link, _state(2, 1.0, session=1), 10.0)
    assert _accept(link, _state(1, 1.5, session=2), 10.5)  # the robot restarted
    # A replay of the robot's previous life would flip the session back: dropped.
    assert not _accept(link, _state(3, 1.01, session=1), 10.6)
    assert link.robot_session == 2 and link.counts["robot_restarts"] == 1
    assert link.rejected == {"wrong_session": 2}


def _implausible(kind: str, seq: int, t: float) -> RobotState:
    s = _state(seq, t)
    if kind == "joint_range":
        s.joint_positions = np.full(32, 0.1)
        s.joint_positions[4] = 1e6  # q = 1e6 rad
    elif kind == "joint_range_margin":
        s.joint_positions = np.full(32, 0.1)
        s.joint_positions[4] = 2.0 + LIMITS.joint_margin + 0.01  # just beyond limit + margin
    elif kind == "quaternion_zero":
        s.imu = np.zeros(10)
    elif kind == "quaternion_long":
        s.imu = np.r_[1.0, 0.2, 0.0, 0.0, np.zeros(6)]
    elif kind == "robot_time_back":
        s.t_robot = t - 0.5
    elif kind == "robot_time_still":
        s.t_robot = 1.0  # the previous state's time
    elif kind == "joint_velocity":
        s.joint_velocities = np.full(32, 0.5)
        s.joint_velocities[7] = -400.0
    elif kind == "gyro":
        s.imu = np.r_[1.0, 0, 0, 0, 50.0, 0, 0, 0, 0, 9.81]
    return s


@pytest.mark.parametrize("kind, reason, needle", [
    ("joint_range", "joint_range", r"joint J4 at 1e\+06 rad, outside its limits"),
    ("joint_range_margin", "joint_range", "joint J4 at 2.11 rad"),
    ("quaternion_zero", "quaternion", "norm 0 "),
    ("quaternion_long", "quaternion", "norm 1.02"),
    ("robot_time_back", "robot_time", "not after the previous state's"),
    ("robot_time_still", "robot_time", "robot time 1.000000 s not after"),
    ("joint_velocity", "velocity", "joint J7 velocity -400"),
    ("gyro", "velocity", "IMU rate 50"),
])
def test_every_implausible_state_class_is_rejected_and_the_last_good_one_kept(kind, reason,
                                                                              needle):
    link = Link()
    assert _accept(link, _state(1, 1.0), 10.0, limits=LIMITS, joint_names=NAMES)
    good = link.state
    assert not _accept(link, _implausible(kind, 2, 1.005), 10.005, limits=LIMITS,
                       joint_names=NAMES)
    assert link.state is good and link.rejected == {reason: 1}
    assert re.search(needle, link.last_error), link.last_error
    assert link.counts["states_received"] == 1
    # A plausible state after it is accepted (numbering and time go on).
    assert _accept(link, _state(3, 1.010), 10.010, limits=LIMITS, joint_names=NAMES)
    assert math.isnan(link.implausible_since)


def test_a_state_just_inside_the_margins_is_plausible():
    link = Link()
    s = _state(1, 1.0)
    s.joint_positions = np.full(32, 2.0 + LIMITS.joint_margin - 1e-3)
    s.joint_velocities = np.full(32, LIMITS.max_joint_velocity - 1.0)
    s.imu = np.r_[1.0 + 0.5 * LIMITS.quaternion_tolerance, np.zeros(9)]
    assert _accept(link, s, 10.0, limits=LIMITS, joint_names=NAMES)


def test_implausible_states_hold_then_latch_a_hold_stop():
    """The link is alive but every state is implausible: HOLD once the last good state is
    stale, a latched HOLD stop after implausible_timeout (never DAMP: the robot's servos
    keep the posture), kept when plausible states return."""
    link = Link(t0=0.0)
    kw = {"limits": LIMITS, "joint_names": NAMES}
    _accept(link, _state(1, 0.0), 10.0, **kw)
    link.mode_sent, link.first_run_seq = Mode.RUN, 1
    t = 10.0
    for k in range(2, 80):  # 0.39 s of zero quaternions at 200 Hz
        t = 10.0 + 0.005 * (k - 1)
        _accept(link, _implausible("quaternion_zero", k, t - 10.0), t, **kw)
        mode = links.decide_mode(link, t, STALE, DAMP, implausible_timeout=0.25)
        assert mode == (Mode.RUN if t - 10.0 <= STALE else Mode.HOLD), t
    assert link.rejected == {"quaternion": 78}
    assert link.safety_stop.startswith("implausible states for 0.25 s (last: state seq")
    assert link.safety_mode == Mode.HOLD
    _accept(link, _state(200, 1.0), 11.0, **kw)  # plausible again: the stop stays
    assert links.decide_mode(link, 11.0, STALE, DAMP, implausible_timeout=0.25) == Mode.HOLD
    assert links.decide_mode(link, 13.0, STALE, DAMP, implausible_timeout=0.25) == Mode.HOLD
    assert [e[1] for e in link.events] == ["stale", "safety_stop"]


def test_a_glitch_of_implausible_states_shorter_than_the_timeout_is_no_stop():
    link = Link(t0=0.0)
    kw = {"limits": LIMITS, "joint_names": NAMES}
    _accept(link, _state(1, 0.0), 10.0, **kw)
    for k in range(2, 12):  # 50 ms of garbage, then good again
        _accept(link, _implausible("joint_range", k, 0.005 * (k - 1)), 10 + 0.005 * (k - 1),
                **kw)
    _accept(link, _state(12, 0.06), 10.06, **kw)
    assert links.decide_mode(link, 10.5, STALE, DAMP, 0.25) == Mode.HOLD  # merely stale
    assert link.safety_stop == ""


def test_failed_sends_are_events_and_latch_a_stop_when_they_persist():
    link = Link(t0=0.0)
    _accept(link, _state(1, 0.0), 10.0)
    error = "send from 127.0.0.1:5 to 192.0.2.1:15000 failed: [Errno 22 EINVAL] Invalid argument"
    links.record_send(link, 10.001, False, error)
    links.record_send(link, 10.006, False, error)
    assert [e[1:] for e in link.events] == [("send_error", error)]
    links.record_send(link, 10.011, True, "")  # one went out: no stop
    _accept(link, _state(2, 0.1), 10.1)
    assert links.decide_mode(link, 10.1, STALE, DAMP) == Mode.RUN
    links.record_send(link, 10.1, False, error)
    _accept(link, _state(3, 0.16), 10.16)
    assert links.decide_mode(link, 10.16, STALE, DAMP) == Mode.HOLD
    assert link.safety_stop == f"commands cannot be sent: {error}"
    stats = TransportStats(send_errors=3, errors_by_errno={"EINVAL": 3}, last_error=error)
    report = links.report(link, stats)
    assert report["send_errors_by_errno"] == {"EINVAL": 3}
    assert report["last_send_error"] == error and "EINVAL" in report["safety_stop"]["reason"]
