"""WrenchDistributorSystem: desired contact wrenches w_i^d from w^d (eq. 7-8)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from mcc_drake.control.contact import wrench_about
from mcc_drake.control.distribution import (
    DistributionResult,
    WrenchDistributor,
    WrenchDistributorConfig,
    wrench_in_contact_frame,
)
from mcc_drake.errors import ConfigError

# distribution_info: [wrench_W (6), success, no_contact, iterations, solve_time_s, failures].
INFO_SIZE = 11


class WrenchDistributorSystem(LeafSystem):
    """Distributes the desired resultant wrench over the planned contacts (eq. 7-8).

    Inputs:
    - `contact_plan` (abstract ContactPlan, docs/INTERFACES.md; duck-typed): .contacts, each
      with .limb, .constraint (ContactConstraint, world polygon), .weight in [0, 1] (scales the
      ridge-force bounds), .X_WC (4, 4) planned pose of the limb's contact frame.
    - `desired_wrench` (6,) w^d [moment about c^d [N m]; force [N]] in W (stabilizer output).
    - `desired_centroidal_state` (12,) x^d; only c^d = x^d[:3] [m] is used.
    Outputs:
    - `desired_contact_wrenches` (abstract dict limb -> (6,)) w_i^d on the robot, [moment about
      the origin of the limb's planned contact frame X_WC [N m]; force [N]], expressed in that
      frame (what the DampingController compares with the measured wrench).
    - `desired_contact_wrenches_world` (abstract dict limb -> (6,)) the same wrenches in W,
      about the contact-frame origin (the convention of the robots' `true_contact_wrenches`).
    - `distribution_info` (11,): [achieved resultant G lambda (6) about c^d in W, success (0/1),
      no_contact (0/1), solver iterations, solve time [s], failures so far (count)].
    All outputs are direct feed-through (the solve is one cache entry shared by them).
    State: [n, failures, lambda (max_variables)]: the last good solution, used as warm start
    and as the fallback on a solver failure; stored every `period` [s].

    The WrenchDistributor (and its OSQP program) lives on self: it is a solver workspace whose
    coefficients, bounds and initial guess are all re-set by every solve, and the warm start
    comes from the Context, so no data of one Context leaks into another.
    """

    def __init__(
        self, config: WrenchDistributorConfig | None = None, *, period: float
    ) -> None:
        super().__init__()
        if not (np.isfinite(period) and period > 0.0):
            raise ConfigError(f"WrenchDistributorSystem period must be > 0 [s], got {period}")
        self._distributor = WrenchDistributor(config)
        self._max_variables = int(self._distributor.config.max_variables)
        self.contact_plan_input = self.DeclareAbstractInputPort(
            "contact_plan", AbstractValue.Make(object())
        )
        self.desired_wrench_input = self.DeclareVectorInputPort("desired_wrench", 6)
        self.desired_state_input = self.DeclareVectorInputPort("desired_centroidal_state", 12)
        self._state = self.DeclareDiscreteState(2 + self._max_variables)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._store_solution)
        prerequisites = {
            self.input_port_ticket(port.get_index())
            for port in (self.contact_plan_input, self.desired_wrench_input,
                         self.desired_state_input)
        }
        prerequisites.add(self.discrete_state_ticket(self._state))
        self._solution = self.DeclareCacheEntry(
            "distribution",
            ValueProducer(allocate=lambda: AbstractValue.Make(object()), calc=self._calc_solution),
            prerequisites,
        )
        solution_ticket = {self._solution.ticket()}
        self.desired_contact_wrenches_output = self.DeclareAbstractOutputPort(
            "desired_contact_wrenches", lambda: AbstractValue.Make({}),
            self._calc_contact_frame_wrenches, prerequisites_of_calc=solution_ticket,
        )
        self.desired_contact_wrenches_world_output = self.DeclareAbstractOutputPort(
            "desired_contact_wrenches_world", lambda: AbstractValue.Make({}),
            self._calc_world_wrenches, prerequisites_of_calc=solution_ticket,
        )
        self.distribution_info_output = self.DeclareVectorOutputPort(
            "distribution_info", INFO_SIZE, self._calc_info, prerequisites_of_calc=solution_ticket
        )

    def _calc_solution(self, context, value) -> None:
        plan = self.contact_plan_input.Eval(context)
        c_d = self.desired_state_input.Eval(context)[:3]
        w_des = self.desired_wrench_input.Eval(context)
        state = context.get_discrete_state(self._state).get_value()
        n_prev = int(state[0])
        warm_start = state[2 : 2 + n_prev] if n_prev > 0 else None
        result = self._distributor.solve(
            [p.constraint for p in plan.contacts], w_des, c_d,
            weights=[p.weight for p in plan.contacts], warm_start=warm_start,
        )
        value.set_value((plan, np.array(c_d), result))

    def _eval(self, context) -> tuple[object, np.ndarray, DistributionResult]:
        return self._solution.Eval(context)

    def _store_solution(self, context, discrete_state) -> None:
        _, _, result = self._eval(context)
        old = context.get_discrete_state(self._state).get_value()
        new = old.copy()
        new[1] += 0.0 if result.success else 1.0
        n = result.lambda_.size
        if result.success and n <= self._max_variables:
            new[0] = n
            new[2 : 2 + n] = result.lambda_
        discrete_state.get_mutable_vector(self._state).SetFromVector(new)

    def _calc_contact_frame_wrenches(self, context, output) -> None:
        plan, c_d, result = self._eval(context)
        output.set_value({
            p.limb: wrench_in_contact_frame(w, c_d, p.X_WC)
            for p, w in zip(plan.contacts, result.wrenches_W, strict=True)
        })

    def _calc_world_wrenches(self, context, output) -> None:
        plan, c_d, result = self._eval(context)
        output.set_value({
            p.limb: wrench_about(w, c_d, np.asarray(p.X_WC)[:3, 3])
            for p, w in zip(plan.contacts, result.wrenches_W, strict=True)
        })

    def _calc_info(self, context, output) -> None:
        _, _, result = self._eval(context)
        failures = context.get_discrete_state(self._state).get_value()[1]
        failures += 0.0 if result.success else 1.0
        output.SetFromVector(np.concatenate([
            result.wrench_W,
            [float(result.success), float(result.no_contact), result.iterations,
             result.solve_time_s, failures],
        ]))
