"""SampleClock: calls a Python hook at every control instant, inside the controller's update.

A run logger that evaluates the closed loop's ports after `Simulator.AdvanceTo(t_k)` sees the
Context *before* the robot's update at t_k (MujocoRobot's update, or the MultibodyPlant's step,
which with sampled output ports is an unrestricted update): everything it evaluates is
invalidated by that update and computed a second time by the controller's own discrete
updates. The hook of this system runs in the discrete-update pass at t_k instead, when the
robot has updated and every controller stage is computing from the same cached values, so a
logger reading ports there costs only what the controller does not already compute, and logs
exactly what the controller saw and decided at t_k.

The hook must only read (Eval ports of the Context it was given); it runs once per period and
its event does nothing to the state.
"""

from collections.abc import Callable

from pydrake.systems.framework import EventStatus, LeafSystem

from mcc_drake.errors import ConfigError


class SampleClock(LeafSystem):
    """No ports, no state: a periodic discrete-update event (period [s], offset 0) that calls
    `hook(time)` when one is set (set_hook), and nothing otherwise."""

    def __init__(self, period: float) -> None:
        super().__init__()
        if not period > 0.0:
            raise ConfigError(f"SampleClock period must be > 0 [s], got {period}")
        self._hook: Callable[[float], None] | None = None
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._tick)

    def set_hook(self, hook: Callable[[float], None] | None) -> None:
        self._hook = hook

    def _tick(self, context, discrete_state) -> EventStatus:
        if self._hook is not None:
            self._hook(context.get_time())
        return EventStatus.DidNothing()
