"""WrenchDistributorSystem: desired contact wrenches w_i^d from w^d (eq. 7-8)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from mcc_drake.control import bvls, distribution_kernels
from mcc_drake.control.distribution import WrenchDistributor, WrenchDistributorConfig
from mcc_drake.control.distribution_state import (
    DISTRIBUTION_INFO,
    DistributorState,
    decode,
    distribution_info,
    distributor_state_layout,
    encode,
    remember,
)
from mcc_drake.errors import ConfigError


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
    - `distribution_info` (11,) named slices DISTRIBUTION_INFO (control/distribution_state.py):
      achieved resultant G lambda (6) about c^d in W, success (0/1), no_contact (0/1), solver
      iterations, solve time [s], failures so far (count).
    All outputs are direct feed-through (the solve is one cache entry shared by them).
    State: a DistributorState (the last good solution, used as warm start and as the fallback
    on a solver failure; failures) in the named slices of `distributor_state_layout`, updated
    by `remember` every `period` [s].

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
        bvls.warm_up()  # no compile at the first tick of a real-time run
        distribution_kernels.warm_up()
        self._max_variables = int(self._distributor.config.max_variables)
        self.contact_plan_input = self.DeclareAbstractInputPort(
            "contact_plan", AbstractValue.Make(object())
        )
        self.desired_wrench_input = self.DeclareVectorInputPort("desired_wrench", 6)
        self.desired_state_input = self.DeclareVectorInputPort("desired_centroidal_state", 12)
        self._layout = distributor_state_layout(self._max_variables)
        self._state = self.DeclareDiscreteState(self._layout.size)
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
            "distribution_info", DISTRIBUTION_INFO.size, self._calc_info,
            prerequisites_of_calc=solution_ticket
        )

    def state(self, context) -> DistributorState:
        """The distributor state held in context (views: do not modify)."""
        return decode(self._layout, context.get_discrete_state(self._state).get_value())

    def _calc_solution(self, context, value) -> None:
        """(plan, c^d, DistributionResult, contact-frame wrenches, world wrenches) of the
        tick: WrenchDistributor.solve_compiled and distribution_kernels.contact_wrenches (the
        compiled solve, wrench_in_contact_frame and wrench_about)."""
        plan = self.contact_plan_input.Eval(context)
        c_d = np.array(self.desired_state_input.Eval(context)[:3], dtype=float)
        w_des = self.desired_wrench_input.Eval(context)
        contacts = plan.contacts
        result, wrenches = self._distributor.solve_compiled(
            [p.constraint for p in contacts], w_des, c_d,
            weights=[p.weight for p in contacts],
            warm_start=self.state(context).warm_start,
        )
        k = len(contacts)
        X_WC = np.empty((k, 4, 4))
        for i, p in enumerate(contacts):
            X_WC[i] = p.X_WC
        frame, world = np.empty((k, 6)), np.empty((k, 6))
        distribution_kernels.contact_wrenches(wrenches, c_d, X_WC, frame, world)
        limbs = [p.limb for p in contacts]
        value.set_value((plan, c_d, result, dict(zip(limbs, frame, strict=True)),
                         dict(zip(limbs, world, strict=True))))

    def _eval(self, context) -> tuple:
        return self._solution.Eval(context)

    def _store_solution(self, context, discrete_state) -> None:
        result = self._eval(context)[2]
        new = remember(self.state(context), result, self._max_variables)
        discrete_state.get_mutable_vector(self._state).SetFromVector(encode(self._layout, new))

    def _calc_contact_frame_wrenches(self, context, output) -> None:
        output.set_value(dict(self._eval(context)[3]))

    def _calc_world_wrenches(self, context, output) -> None:
        output.set_value(dict(self._eval(context)[4]))

    def _calc_info(self, context, output) -> None:
        output.SetFromVector(distribution_info(self._eval(context)[2], self.state(context)))
