"""What the wrench distributor keeps between ticks, and its info vector, as named slices.

The distributor itself (control/distribution.py) is feed-through: it solves eq. 7 from the
inputs of the tick, warm-started from the last good solution. `remember` is the tick's
state update (the last good lambda, failures counted), `distribution_info` the info port.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcc_drake.control.distribution import DistributionResult
from mcc_drake.control.vector_layout import VectorLayout

# The `distribution_info` port: achieved resultant G lambda (6,) [moment about c^d N m;
# force N] in W, success (0/1), no_contact (0/1), solver iterations, solve time [s],
# failures so far (count, this tick included).
DISTRIBUTION_INFO = VectorLayout([
    ("wrench_W", 6), ("success", 1), ("no_contact", 1), ("iterations", 1),
    ("solve_time_s", 1), ("failures", 1),
])


@dataclass
class DistributorState:
    """lambda_ (n,) [N] the last good solution (the warm start and the fallback; empty before
    the first); failures: failed solves so far."""

    lambda_: np.ndarray
    failures: int = 0

    @property
    def warm_start(self) -> np.ndarray | None:
        return self.lambda_ if self.lambda_.size > 0 else None


def distributor_state_layout(max_variables: int) -> VectorLayout:
    """The flat layout of a DistributorState with room for max_variables ridge forces."""
    return VectorLayout([("n", 1), ("failures", 1), ("lambda", max_variables)])


def encode(layout: VectorLayout, s: DistributorState) -> np.ndarray:
    lam = np.zeros(layout.slice("lambda").stop - layout.slice("lambda").start)
    lam[: s.lambda_.size] = s.lambda_
    return layout.pack(n=s.lambda_.size, failures=s.failures, **{"lambda": lam})


def decode(layout: VectorLayout, x: np.ndarray) -> DistributorState:
    n = int(layout.get(x, "n"))
    return DistributorState(layout.get(x, "lambda")[:n], int(layout.get(x, "failures")))


def remember(s: DistributorState, result: DistributionResult,
             max_variables: int) -> DistributorState:
    """The state after a tick whose solve gave `result`: a successful solution that fits is
    kept, a failure is counted (and the previous solution kept)."""
    keep = result.success and result.lambda_.size <= max_variables
    return DistributorState(np.array(result.lambda_ if keep else s.lambda_, dtype=float),
                            s.failures + (0 if result.success else 1))


def distribution_info(result: DistributionResult, s: DistributorState) -> np.ndarray:
    """The `distribution_info` vector of a tick (failures include this tick's)."""
    return DISTRIBUTION_INFO.pack(
        wrench_W=result.wrench_W, success=float(result.success),
        no_contact=float(result.no_contact), iterations=result.iterations,
        solve_time_s=result.solve_time_s,
        failures=s.failures + (0 if result.success else 1))
