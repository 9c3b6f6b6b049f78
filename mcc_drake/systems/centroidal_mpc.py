"""CentroidalMpcSystem: the centroidal planner (eq. 2-4 by DDP, or preview control) at 200 Hz."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from mcc_drake.control.centroidal_mpc import CentroidalMpc, CentroidalMpcConfig, HorizonLayoutCache
from mcc_drake.control.mpc_prefetch import MpcPrefetch, PrefetchKey
from mcc_drake.control.mpc_step import (
    MPC_INFO,
    MpcState,
    decode,
    encode,
    encode_into,
    initial_state,
    mpc_state_layout,
    mpc_step,
)
from mcc_drake.control.preview_control import PreviewPlanner
from mcc_drake.errors import ConfigError


class CentroidalMpcSystem(LeafSystem):
    """Plans the centroidal motion every `period` [s] (periodic discrete update).

    Inputs:
    - `contact_plan` (abstract ContactPlan, docs/INTERFACES.md; duck-typed): uses
      .horizon_contacts (N lists of ContactConstraint, world frame, knot l at t + l dt) and
      .x_ref (N+1, 12) [c [m], rpy [rad], v [m/s], omega_W [rad/s]].
    - `estimated_centroidal_state` (12,) same layout, in W: the initial state of the first
      plan (afterwards the MPC starts from its own planned state, as in the paper).
    Outputs (read from the Context's discrete state, i.e. the plan of the latest tick):
    - `desired_centroidal_state` (12,) x^d: the planned state one `period` after the tick
      (= x[1] of the plan when period equals the knot period): the target of IK at the next
      tick and the reference of the stabilizer.
    - `mpc_wrench` (6,) resultant wrench of lambda[0] on the robot, [moment about c^d =
      x^d[:3] [N m]; force [N]] in W (eq. 1).
    - `mpc_lambda` (abstract np.ndarray (n_0,)) lambda[0] [N], in the stacked-input order of
      contact_plan.horizon_contacts[0] at the tick.
    - `mpc_info` (6,) named slices MPC_INFO (control/mpc_step.py): cost of eq. 4, iterations,
      solve time [s], converged (0/1), failures so far (count), solver status.
    - Optional `schedule_lag` (1,) [s] (schedule_input=True): how far the tick started behind
      the real-time schedule (RobotHardwareInterface `schedule_lag`). While it exceeds one
      period the DDP runs on every other tick only; the ticks in between keep the previous
      plan, shifted in time and rolled out from the planned state (no iteration, mpc_info
      iterations = 0), so a controller that cannot keep real time sheds the MPC's cost
      (20-25 % of a tick) instead of falling further behind.
    State: one numeric discrete vector holding an MpcState (control/mpc_step.py) in the
    named slices of `mpc_state_layout`; each tick is `mpc_step` (warm start, the skip of a
    late tick, failures), the function the tests call too. A failed tick keeps the last good
    plan and counts the failure.
    (self holds only a memo of packed horizons, a pure function of the plan's contacts.)

    prefetch=True: `prefetch(context)`, called right after a tick's updates (the run loop
    does, after each Simulator.AdvanceTo), starts the next tick's DDP in a worker thread;
    the next update takes that result when its inputs are the ones it was computed from and
    solves in line otherwise (control/mpc_prefetch.py), so the plan is the same bit for bit
    and the DDP leaves the tick's critical path. (self then also holds the one pending
    speculative result, keyed by time, plan object and the planner state it started from.)
    """

    def __init__(
        self,
        config: CentroidalMpcConfig | None = None,
        *,
        period: float,
        schedule_input: bool = False,
        prefetch: bool = False,
    ) -> None:
        super().__init__()
        if not (np.isfinite(period) and period > 0.0):
            raise ConfigError(f"CentroidalMpcSystem period must be > 0 [s], got {period}")
        self.config = config or CentroidalMpcConfig()
        self._period = float(period)
        self._mpc = CentroidalMpc(self.config)
        # Packed horizons per contact-plan identity (a pure function of the plan's contacts).
        self._layouts = HorizonLayoutCache()
        self._prefetch = MpcPrefetch() if prefetch and self.config.planner == "ddp" else None
        self._preview = None
        if self.config.planner == "preview":
            self._preview = PreviewPlanner(
                self.config.preview,
                dt=self._period,
                mass=self.config.mass,
                inertia=np.diag(self.config.inertia_diag),
                knot_dt=self.config.dt,
                num_knots=self._mpc.N + 1,
            )
        self._layout = mpc_state_layout(self._mpc.N, self._mpc.n_max)
        self.contact_plan_input = self.DeclareAbstractInputPort(
            "contact_plan", AbstractValue.Make(object())
        )
        self.estimated_state_input = self.DeclareVectorInputPort("estimated_centroidal_state", 12)
        self.schedule_lag_input = (
            self.DeclareVectorInputPort("schedule_lag", 1) if schedule_input else None)
        self._state = self.DeclareDiscreteState(
            encode(self._layout, initial_state(self._mpc.N, self._mpc.n_max)))
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        ticket = {self.discrete_state_ticket(self._state)}
        self.desired_state_output = self.DeclareVectorOutputPort(
            "desired_centroidal_state", 12, self._calc_desired_state,
            prerequisites_of_calc=ticket)
        self.mpc_wrench_output = self.DeclareVectorOutputPort(
            "mpc_wrench", 6, self._calc_wrench, prerequisites_of_calc=ticket)
        self.mpc_lambda_output = self.DeclareAbstractOutputPort(
            "mpc_lambda", lambda: AbstractValue.Make(np.zeros(0)), self._calc_lambda,
            prerequisites_of_calc=ticket)
        self.mpc_info_output = self.DeclareVectorOutputPort(
            "mpc_info", MPC_INFO.size, self._calc_info, prerequisites_of_calc=ticket)

    def state(self, context) -> MpcState:
        """The planner state held in context (views: do not modify)."""
        return decode(self._layout, context.get_discrete_state(self._state).get_value())

    def _update(self, context, discrete_state) -> EventStatus:
        plan = self.contact_plan_input.Eval(context)
        late = self._late(context)
        new = None
        if self._prefetch is not None:
            if late and not float(self._field(context, "skipped")) > 0.0:
                # This tick keeps the previous plan (mpc_step: a late tick skips its DDP,
                # never two in a row): there is no DDP to take.
                self._prefetch.discard()
            else:
                new = self._prefetch.take(
                    context.get_time(), plan,
                    context.get_discrete_state(self._state).get_value())
        if new is None:
            new = mpc_step(
                self._mpc, self.state(context),
                x_est=self.estimated_state_input.Eval(context),
                horizon_contacts=plan.horizon_contacts, x_ref=plan.x_ref,
                t=context.get_time(), period=self._period, late=late, layouts=self._layouts,
                preview=self._preview)
        encode_into(self._layout, new,
                    discrete_state.get_mutable_vector(self._state).get_mutable_value())
        return EventStatus.Succeeded()

    @property
    def prefetch_counts(self) -> dict[str, int] | None:
        """Updates that took a prefetched plan (hits) and that solved in line after one
        (misses); None without prefetch."""
        if self._prefetch is None:
            return None
        return {"hits": self._prefetch.hits, "misses": self._prefetch.misses}

    def prefetch(self, context) -> None:
        """Start the DDP of the update at context's time in the worker thread (a no-op
        without prefetch, and before the first plan, which starts from the estimate). Call
        it when the updates of the previous tick are done and the next have not begun."""
        if self._prefetch is None:
            return
        state = np.array(context.get_discrete_state(self._state).get_value())
        s = decode(self._layout, state)
        if not s.initialized or (self._late(context) and not s.skipped):
            return  # the first plan starts from the estimate; a late next tick would skip
        plan = self.contact_plan_input.Eval(context)
        layout = self._layouts.get(self._mpc, plan.horizon_contacts)  # this thread only
        t = context.get_time()

        def solve():
            # x_est is not read by a warm tick (it starts from the planned x_des).
            return mpc_step(self._mpc, s, x_est=s.x_des,
                            horizon_contacts=plan.horizon_contacts, x_ref=plan.x_ref, t=t,
                            period=self._period, late=False, layouts=_Packed(layout))

        self._prefetch.submit(PrefetchKey(t, plan, state), solve)

    def close_prefetch(self) -> None:
        """Join the worker thread and stop it (a later prefetch starts a new one)."""
        if self._prefetch is not None:
            self._prefetch.close()

    def _late(self, context) -> bool:
        if self.schedule_lag_input is None:
            return False
        return float(self.schedule_lag_input.Eval(context)[0]) > self._period  # NaN: False

    # ----- outputs -----
    def _field(self, context, name: str):
        return self._layout.get(context.get_discrete_state(self._state).get_value(), name)

    def _calc_desired_state(self, context, output) -> None:
        output.SetFromVector(self._field(context, "x_des"))

    def _calc_wrench(self, context, output) -> None:
        output.SetFromVector(self._field(context, "wrench"))

    def _calc_lambda(self, context, output) -> None:
        n = int(self._field(context, "n_lambda"))
        output.set_value(np.array(self._field(context, "lambda0")[:n]))

    def _calc_info(self, context, output) -> None:
        output.SetFromVector(self.state(context).info())


class _Packed:
    """A HorizonLayoutCache stand-in holding the one layout packed for a prefetch (packed in
    the control thread: the cache is not shared with the worker)."""

    def __init__(self, layout) -> None:
        self._layout = layout

    def get(self, mpc, contacts_per_knot):
        return self._layout
