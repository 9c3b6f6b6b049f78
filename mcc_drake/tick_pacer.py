"""Real-time pacing of a control loop that skips missed periods instead of bursting them.

Drake's `Simulator.set_target_realtime_rate(1)` sleeps until the wall clock reaches the
simulated time and, when it is behind, runs as fast as it can until it has caught up. For a
controller of a real robot that catch-up is wrong: after a stall of n periods (a page fault,
a descheduled process, a slow tick) it would run n ticks back to back within a millisecond,
each on the same newest robot state (no new state arrives in between), integrating the
damping offsets, the stabilizer's and the estimator's filters n times on one measurement and
sending n commands at once. A real-time controller instead starts the next tick at once and
keeps its period from there: the schedule slips by the stall.

`TickPacer.wait(k)` is called before tick k: it sleeps until tick k's start time, the loop's
start plus k periods plus the slips so far; a tick that would start more than `max_lag` late
moves the schedule (a slip) instead. Clock and sleep are injectable for tests.
"""

from __future__ import annotations

import time
from collections.abc import Callable


class TickPacer:
    """Start times t0 + k * period + slip for the ticks k of a real-time loop."""

    def __init__(self, period: float, *, max_lag: float | None = None,
                 clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep, spin: float = 2e-4):
        """period [s] > 0; max_lag [s]: how late a tick may start and keep the schedule
        (default: one period; a tick later than that slips it); spin [s]: the last part of
        a wait is spent polling the clock (time.sleep overshoots by ~0.1 ms)."""
        if not period > 0.0:
            raise ValueError(f"TickPacer period = {period!r}: must be > 0")
        self.period = float(period)
        self.max_lag = self.period if max_lag is None else float(max_lag)
        self._clock, self._sleep, self._spin = clock, sleep, float(spin)
        self._t0: float | None = None
        self.slip_s = 0.0  # total schedule slip [s]
        self.slips = 0  # ticks that moved the schedule
        self.skipped_periods = 0  # whole periods the slips skipped

    def start_time(self, k: int) -> float:
        """The wall-clock start of tick k on the current schedule."""
        return self._t0 + k * self.period + self.slip_s

    def wait(self, k: int) -> float:
        """Sleep until tick k may start; return how late it starts [s] (>= 0)."""
        now = self._clock()
        if self._t0 is None:
            self._t0 = now - k * self.period
            return 0.0
        lag = now - self.start_time(k)
        if lag > self.max_lag:  # a stall: restart the schedule here, no catch-up burst
            self.slips += 1
            self.skipped_periods += int(lag // self.period)
            self.slip_s += lag
            return lag
        while lag < -self._spin:
            self._sleep(-lag - self._spin)
            lag = self._clock() - self.start_time(k)
        while lag < 0.0:
            lag = self._clock() - self.start_time(k)
        return lag

    def report(self) -> dict:
        return {"schedule_slips": self.slips, "skipped_periods": self.skipped_periods,
                "schedule_slip_s": self.slip_s}
