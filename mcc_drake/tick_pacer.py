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

Phase lock to the robot (`observe_arrival`): a robot sends its state once per period on its
own clock. A controller whose schedule has an arbitrary phase to those states either starts
a tick just before the state arrives and waits for it (the lockstep wait of the hardware
interface), finishing late, or just after and acts on a state that is almost a period old.
With the same period on both sides that phase is fixed for the whole run, set by the moment
each side started, so one run met its deadlines and the next missed 14 % of them with the
same code (issue 15). Told when the state each tick used arrived, the pacer moves its
schedule, a little per tick, until ticks start `lead` after the states arrive: no wait, and
the freshest state. A first-order loop on the error to the nearest arrival phase (errors wrap
at half a period): it follows a robot clock that drifts, averages a jittery link, and never
moves a tick by more than `max_phase_step`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable


class TickPacer:
    """Start times t0 + k * period + slip for the ticks k of a real-time loop."""

    def __init__(self, period: float, *, max_lag: float | None = None,
                 clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep, spin: float = 2e-4,
                 lead: float = 3e-4, phase_gain: float = 0.2, max_phase_step: float = 2e-4):
        """period [s] > 0; max_lag [s]: how late a tick may start and keep the schedule
        (default: one period; a tick later than that slips it); spin [s]: the last part of
        a wait is spent polling the clock (time.sleep overshoots by ~0.1 ms). Phase lock
        (observe_arrival): lead [s] from a state's arrival to the tick that uses it (covers
        the arrival's jitter on a quiet link), phase_gain in (0, 1] of the phase error
        corrected per tick, max_phase_step [s] the largest move per tick."""
        if not period > 0.0:
            raise ValueError(f"TickPacer period = {period!r}: must be > 0")
        if not (0.0 < phase_gain <= 1.0 and max_phase_step >= 0.0 and 0.0 <= lead < period):
            raise ValueError(f"TickPacer phase lock: phase_gain = {phase_gain!r} must be in "
                             f"(0, 1], max_phase_step = {max_phase_step!r} >= 0 and lead = "
                             f"{lead!r} in [0, period)")
        self.period = float(period)
        self.max_lag = self.period if max_lag is None else float(max_lag)
        self._clock, self._sleep, self._spin = clock, sleep, float(spin)
        self.lead, self.phase_gain = float(lead), float(phase_gain)
        self.max_phase_step = float(max_phase_step)
        self._t0: float | None = None
        self.slip_s = 0.0  # total schedule slip [s]
        self.slips = 0  # ticks that moved the schedule
        self.skipped_periods = 0  # whole periods the slips skipped
        self.phase_s = 0.0  # total move of the schedule by the phase lock [s]
        self.phase_error_s = math.nan  # the last observed phase error [s] (wrapped)
        self._last_arrival = math.nan

    def start_time(self, k: int) -> float:
        """The wall-clock start of tick k on the current schedule."""
        return self._t0 + k * self.period + self.slip_s + self.phase_s

    def observe_arrival(self, k: int, arrival: float) -> None:
        """The state tick k used arrived at `arrival` [s, this pacer's clock]: move the
        schedule toward ticks that start `lead` after the robot's states (the module
        docstring). A state seen before (no new one this tick) is not a new observation."""
        if self._t0 is None or not math.isfinite(arrival) or arrival == self._last_arrival:
            return
        self._last_arrival = arrival
        error = arrival + self.lead - self.start_time(k)
        error -= self.period * round(error / self.period)  # to the nearest arrival phase
        self.phase_error_s = error
        step = self.phase_gain * error
        self.phase_s += max(-self.max_phase_step, min(self.max_phase_step, step))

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
                "schedule_slip_s": self.slip_s, "phase_shift_s": self.phase_s,
                "last_phase_error_s": (None if math.isnan(self.phase_error_s)
                                       else self.phase_error_s)}
