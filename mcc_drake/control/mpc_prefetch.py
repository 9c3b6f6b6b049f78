"""The MPC's next tick computed ahead of time in a worker thread (issue 15, item 3).

A warm MPC tick (`mpc_step`) reads its own planner state (it starts from its planned x^d,
not from the estimate: the paper's MPC), the contact plan and the time; nothing the robot
measured at the tick. In the controller diagram the contact plan is an output of the
contact sequence and the region update computed from their discrete states and the time,
so right after the updates of tick k (Simulator.AdvanceTo returned at t_{k+1}) every input
of tick k+1's MPC update is already fixed. `MpcPrefetch` runs that update's DDP then, in a
worker thread, while the control loop waits for the robot's next state (on hardware the
period's idle time) or runs the robot's and the other stages' work (the DDP kernel releases
the GIL: control/ddp.py `solve_kernel`).

At tick k+1 the system takes the prefetched result only if the inputs of its update are the
ones the prefetch used: the same contact-plan object (Drake hands out the same cached value
while nothing it depends on changed, a new object otherwise), the same time, the same
planner state bit for bit, and not a late tick (a late tick keeps the previous plan instead,
`mpc_step`). Otherwise it solves in line, exactly as without a prefetch. The plan is
therefore the one the in-line solve gives, bit for bit (tests/test_mpc_prefetch.py); only
where and when the DDP runs changes. The worker is always joined before the update goes on,
so at most one solve runs at a time and no result outlives the tick it was made for.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PrefetchKey:
    """What a prefetched tick was computed from: time [s], the contact-plan object (held, so
    its id cannot be reused while the key lives) and a copy of the planner's flat state."""

    t: float
    plan: object
    state: np.ndarray

    def matches(self, t: float, plan: object, state: np.ndarray) -> bool:
        return (self.t == t and self.plan is plan
                and np.array_equal(self.state, state, equal_nan=True))


class MpcPrefetch:
    """One speculative MPC tick at a time, on one worker thread.

    `submit(key, solve)` starts `solve()` (joining any earlier one first); `take(t, plan,
    state)` waits for it and returns its result if its key matches, else None (the caller
    solves in line). `hits` / `misses` count the takes that found a pending result."""

    def __init__(self) -> None:
        self._executor: ThreadPoolExecutor | None = None
        self._pending: tuple[PrefetchKey, Future] | None = None
        self.hits = 0
        self.misses = 0

    def submit(self, key: PrefetchKey, solve: Callable[[], object]) -> None:
        self.discard()
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1,
                                                thread_name_prefix="mcc-mpc-prefetch")
        self._pending = (key, self._executor.submit(solve))

    def take(self, t: float, plan: object, state: np.ndarray):
        """The prefetched result for these inputs, or None. Always joins the worker; an
        exception of the prefetched solve is raised here (as the in-line solve would)."""
        pending, self._pending = self._pending, None
        if pending is None:
            return None
        key, future = pending
        result = future.result()
        if key.matches(t, plan, state):
            self.hits += 1
            return result
        self.misses += 1
        return None

    def discard(self) -> None:
        """Join and drop a pending result (an exception of it is dropped too: its inputs
        were never used)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending[1].exception()

    def close(self) -> None:
        self.discard()
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None
