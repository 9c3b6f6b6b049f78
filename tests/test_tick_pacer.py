"""The real-time pacer: ticks one period apart, and after a stall one late tick and a moved
schedule instead of a burst of the missed ticks (fake clock: no wall-time assertion)."""

import pytest

from mcc_drake.tick_pacer import TickPacer


class FakeClock:
    def __init__(self):
        self.now = 100.0
        self.sleeps = []

    def __call__(self):
        return self.now

    def sleep(self, dt):
        self.sleeps.append(dt)
        self.now += dt + 1e-5  # a sleep overshoots a little

    def work(self, dt):
        self.now += dt


def _run(work_per_tick, ticks=12, period=0.005):
    clock = FakeClock()
    pacer = TickPacer(period, clock=clock, sleep=clock.sleep, spin=0.0)
    starts = []
    for k in range(ticks):
        pacer.wait(k)
        starts.append(clock.now)
        clock.work(work_per_tick(k))
    return pacer, starts


def test_ticks_start_one_period_apart_when_each_fits():
    pacer, starts = _run(lambda k: 0.002)
    gaps = [b - a for a, b in zip(starts, starts[1:], strict=False)]
    assert all(abs(g - 0.005) < 5e-5 for g in gaps), gaps
    assert pacer.slips == 0 and pacer.skipped_periods == 0


def test_a_stall_moves_the_schedule_instead_of_bursting_the_missed_ticks():
    # Tick 3 stalls for 31 ms (6 periods): Drake's catch-up would start the next ~6 ticks
    # at once; the pacer starts tick 4 at once and the rest one period apart again.
    pacer, starts = _run(lambda k: 0.031 if k == 3 else 0.001)
    gaps = [b - a for a, b in zip(starts, starts[1:], strict=False)]
    assert gaps[3] == pytest.approx(0.031)  # tick 4 starts when tick 3 ends
    assert all(abs(g - 0.005) < 5e-5 for g in gaps[4:]), gaps  # no burst afterwards
    assert pacer.slips == 1 and pacer.skipped_periods == 5
    assert pacer.report()["schedule_slip_s"] == pytest.approx(0.031 - 0.005, abs=1e-4)


def test_a_tick_late_by_less_than_max_lag_keeps_the_schedule():
    pacer, starts = _run(lambda k: 0.0075 if k == 2 else 0.001)
    assert pacer.slips == 0
    assert starts[3] == pytest.approx(starts[2] + 0.0075)  # late, at once
    assert starts[4] == pytest.approx(starts[0] + 4 * 0.005, abs=5e-5)  # back on schedule


def test_a_period_must_be_positive():
    with pytest.raises(ValueError, match="period"):
        TickPacer(0.0)


def _locked_run(phase, ticks=80, robot_period=0.005, jitter=None, lead=3e-4):
    """A robot sending states every robot_period from 100 + phase (optional arrival jitter
    per state); each tick uses the newest state arrived at its start and reports it."""
    import numpy as np

    rng = np.random.default_rng(3)
    clock = FakeClock()
    pacer = TickPacer(0.005, clock=clock, sleep=clock.sleep, spin=0.0, lead=lead)
    ages, starts = [], []
    for k in range(ticks):
        pacer.wait(k)
        starts.append(clock.now)
        i = np.floor((clock.now - 100.0 - phase) / robot_period)
        arrivals = 100.0 + phase + robot_period * np.arange(i - 3, i + 1)
        if jitter is not None:
            arrivals = arrivals + jitter * rng.uniform(-1, 1, size=4)
        arrival = max(a for a in arrivals if a <= clock.now)
        ages.append(clock.now - arrival)
        pacer.observe_arrival(k, arrival)
        clock.work(0.002)
    return pacer, np.array(ages), np.array(starts)


@pytest.mark.parametrize("phase", [0.0002, 0.0012, 0.0026, 0.0041, 0.0049])
def test_ticks_lock_onto_the_robots_state_arrivals(phase):
    # Whatever the phase the two loops started with, the ticks end up starting `lead`
    # (0.3 ms) after the state they use arrives, instead of up to a period after it.
    pacer, ages, starts = _locked_run(phase)
    assert ages[-20:] == pytest.approx(3e-4, abs=2e-5)
    gaps = starts[1:] - starts[:-1]
    assert abs(gaps - 0.005).max() <= pacer.max_phase_step + 2e-5  # moved a little per tick
    assert pacer.slips == 0


def test_the_phase_lock_follows_a_drifting_robot_clock_and_a_jittery_link():
    _, ages, _ = _locked_run(0.003, ticks=400, robot_period=0.005 * (1 + 2e-4))
    assert ages[-100:] == pytest.approx(3e-4, abs=6e-5)
    _, ages, _ = _locked_run(0.003, ticks=300, jitter=1e-4, lead=5e-4)
    assert (ages[-100:] >= -1e-9).all() and ages[-100:].mean() == pytest.approx(5e-4, abs=1.5e-4)


def test_the_phase_lock_ignores_a_state_seen_before_and_rejects_bad_settings():
    clock = FakeClock()
    pacer = TickPacer(0.005, clock=clock, sleep=clock.sleep, spin=0.0)
    pacer.wait(0)
    pacer.observe_arrival(0, clock.now - 0.004)
    moved = pacer.phase_s
    assert moved > 0.0
    pacer.observe_arrival(1, clock.now - 0.004)  # the same state again: no new information
    pacer.observe_arrival(1, float("nan"))
    assert pacer.phase_s == moved
    with pytest.raises(ValueError, match="phase_gain"):
        TickPacer(0.005, phase_gain=0.0)
    with pytest.raises(ValueError, match="lead"):
        TickPacer(0.005, lead=0.005)
