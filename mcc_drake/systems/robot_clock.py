"""Update steps from the robot's clock, for controller stages with dynamics in real time.

A controller that runs behind real time (a loaded computer, late ticks) still sees the robot
move in real time. The state estimator's EKF and the damping control of eq. 9
(DampingController) then integrate over the robot time between the measurements they use
rather than over one control period, when the diagram has the robot's clock
(MakeControllerDiagram(robot_clock=True), the interface's `robot_time`), so the EKF fuses
each sample once at its own time and the compliance keeps its real-time constants.
Measured for the damping (knee motion over the fault relay, 10 % loss, 0-20 ms jitter,
controller at 0.45-0.7 x real time): falls in 4 of 4 runs with one period per update, 1 of
4 and then 0 of 7 with robot time steps. The same for the stabilizer's velocity filter made
it worse (2 falls in 7: its longer effective time
constant when late smooths the predicted velocities), so the filter stays on the period.
"""

from __future__ import annotations

import math

#: Longest step from robot timestamps, in control periods: a stall is not integrated whole.
MAX_STEP_PERIODS = 4


def robot_time_step(t: float, t_last: float, period: float,
                    max_step: float | None = None) -> tuple[float, float]:
    """(step [s], robot time to remember) for a measurement at robot time t [s] after the
    last one used at t_last (NaN: none). One period when either is unknown; 0 when the
    measurement is not newer (nothing new to integrate); at most max_step (default
    MAX_STEP_PERIODS periods)."""
    if not math.isfinite(t):
        return period, t_last
    if not math.isfinite(t_last):
        return period, t
    limit = MAX_STEP_PERIODS * period if max_step is None else max_step
    return min(max(t - t_last, 0.0), limit), max(t, t_last)
