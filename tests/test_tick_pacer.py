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
