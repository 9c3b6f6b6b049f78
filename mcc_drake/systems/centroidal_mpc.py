"""CentroidalMpcSystem: the centroidal planner (eq. 2-4 by DDP, or preview control) at 200 Hz."""

from __future__ import annotations

import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from mcc_drake.control.centroidal_model import GRAVITY_W
from mcc_drake.control.centroidal_mpc import CentroidalMpc, CentroidalMpcConfig
from mcc_drake.control.preview_control import PreviewPlanner
from mcc_drake.errors import ConfigError, MccError

# mpc_info: [cost, iterations, solve_time_s, converged, failures, status].
INFO_SIZE = 6
# Meta state: [t_last, initialized, mu, delta, cost, iterations, solve_time_s, converged,
# failures, status, skipped (1: the last update skipped its DDP iteration)].
_META = 11
_T, _INIT, _MU, _DELTA, _COST, _ITER, _TIME, _CONV, _FAIL, _STATUS, _SKIP = range(_META)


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
    - `mpc_info` (6,): [cost of eq. 4, iterations, solve time [s], converged (0/1), failures
      so far (count), solver status (mcc_drake.control.ddp.STATUS_*)].
    - Optional `schedule_lag` (1,) [s] (schedule_input=True): how far the tick started behind
      the real-time schedule (RobotHardwareInterface `schedule_lag`). While it exceeds one
      period the DDP runs on every other tick only; the ticks in between keep the previous
      plan, shifted in time and rolled out from the planned state (no iteration, mpc_info
      iterations = 0), so a controller that cannot keep real time sheds the MPC's cost
      (20-25 % of a tick) instead of falling further behind.
    State (numeric discrete, padded; no state on self): the previous plan's inputs (N, n_max),
    states (N+1, 12), layout counts and signatures (N,) x 2, the preview state (6, 3), the
    outputs, and meta data. A failed tick keeps the last good plan and counts the failure.
    """

    def __init__(
        self,
        config: CentroidalMpcConfig | None = None,
        *,
        period: float,
        schedule_input: bool = False,
    ) -> None:
        super().__init__()
        if not (np.isfinite(period) and period > 0.0):
            raise ConfigError(f"CentroidalMpcSystem period must be > 0 [s], got {period}")
        self.config = config or CentroidalMpcConfig()
        self._period = float(period)
        self._mpc = CentroidalMpc(self.config)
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
        N, n_max = self._mpc.N, self._mpc.n_max
        self.contact_plan_input = self.DeclareAbstractInputPort(
            "contact_plan", AbstractValue.Make(object())
        )
        self.estimated_state_input = self.DeclareVectorInputPort("estimated_centroidal_state", 12)
        self.schedule_lag_input = (
            self.DeclareVectorInputPort("schedule_lag", 1) if schedule_input else None)
        self._us = self.DeclareDiscreteState(N * n_max)
        self._xs = self.DeclareDiscreteState((N + 1) * 12)
        self._layout = self.DeclareDiscreteState(2 * N)
        self._s_preview = self.DeclareDiscreteState(18)
        # Outputs: x^d (12), wrench (6), n_0 (1), lambda_0 (n_max).
        self._out = self.DeclareDiscreteState(19 + n_max)
        self._meta = self.DeclareDiscreteState(_META)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        out_ticket = {self.discrete_state_ticket(self._out)}
        self.desired_state_output = self.DeclareVectorOutputPort(
            "desired_centroidal_state",
            12,
            self._calc_desired_state,
            prerequisites_of_calc=out_ticket,
        )
        self.mpc_wrench_output = self.DeclareVectorOutputPort(
            "mpc_wrench", 6, self._calc_wrench, prerequisites_of_calc=out_ticket
        )
        self.mpc_lambda_output = self.DeclareAbstractOutputPort(
            "mpc_lambda",
            lambda: AbstractValue.Make(np.zeros(0)),
            self._calc_lambda,
            prerequisites_of_calc=out_ticket,
        )
        self.mpc_info_output = self.DeclareVectorOutputPort(
            "mpc_info",
            INFO_SIZE,
            self._calc_info,
            prerequisites_of_calc={self.discrete_state_ticket(self._meta)},
        )

    # ----- update -----
    def _update(self, context, discrete_state) -> EventStatus:
        plan = self.contact_plan_input.Eval(context)
        meta = context.get_discrete_state(self._meta).get_value().copy()
        t = context.get_time()
        t0 = time.perf_counter()
        try:
            if self._preview is None:
                ok = self._update_ddp(context, discrete_state, plan, meta, t)
            else:
                ok = self._update_preview(context, discrete_state, plan, meta)
        except MccError:
            if len(plan.horizon_contacts) != self._mpc.N:
                raise
            ok = False
        if not ok:
            meta[_FAIL] += 1.0
            if meta[_INIT] == 0.0:
                self._write_hold(context, discrete_state)
        else:
            meta[_T] = t  # the time of the stored plan (its warm-start shift reference)
        meta[_TIME] = time.perf_counter() - t0
        discrete_state.get_mutable_vector(self._meta).SetFromVector(meta)
        return EventStatus.Succeeded()

    def _initial_state(self, context) -> np.ndarray:
        return np.array(self.estimated_state_input.Eval(context), dtype=float)

    def _update_ddp(self, context, discrete_state, plan, meta, t) -> bool:
        mpc, n_max = self._mpc, self._mpc.n_max
        layout = mpc.pack(plan.horizon_contacts)
        warm = meta[_INIT] > 0.0
        x0 = (
            self._initial_state(context)
            if not warm
            else context.get_discrete_state(self._out).get_value()[:12].copy()
        )
        x0, x_ref = mpc.validate(x0, plan.x_ref)
        prev = self._previous_plan(context) if warm else None
        reg = (
            meta[_MU : _DELTA + 1].copy()
            if warm
            else np.array([self.config.regularization_init, 1.0])
        )
        iterations = self.config.iterations_per_call if warm else self.config.max_iterations
        skip = warm and meta[_SKIP] == 0.0 and self._late(context)
        if skip:
            iterations = 0
        xs, us, info = mpc.plan(
            x0, layout, x_ref, prev, reg, t - meta[_T] if warm else 0.0, iterations
        )
        if not (np.isfinite(info).all() and np.isfinite(xs).all() and np.isfinite(us).all()):
            return False
        x_next = mpc.next_state(x0, layout, us[0], self._period)
        wrench = mpc.first_knot_wrench(layout, us[0], x_next[:3])
        discrete_state.get_mutable_vector(self._us).SetFromVector(us.reshape(-1))
        discrete_state.get_mutable_vector(self._xs).SetFromVector(xs.reshape(-1))
        discrete_state.get_mutable_vector(self._layout).SetFromVector(
            np.concatenate([layout.nu, layout.sig])
        )
        self._write_out(discrete_state, x_next, wrench, us[0, : layout.nu[0]], n_max)
        meta[_INIT], meta[_MU : _DELTA + 1], meta[_SKIP] = 1.0, reg, float(skip)
        meta[_COST], meta[_ITER], meta[_CONV], meta[_STATUS] = info[0], info[1], info[2], info[3]
        return True

    def _late(self, context) -> bool:
        if self.schedule_lag_input is None:
            return False
        return float(self.schedule_lag_input.Eval(context)[0]) > self._period  # NaN: False

    def _previous_plan(self, context):
        N, n_max = self._mpc.N, self._mpc.n_max
        us = context.get_discrete_state(self._us).get_value().reshape(N, n_max)
        xs = context.get_discrete_state(self._xs).get_value().reshape(N + 1, 12)
        layout = context.get_discrete_state(self._layout).get_value()
        return us, layout[:N].astype(np.int64), layout[N:], xs

    def _update_preview(self, context, discrete_state, plan, meta) -> bool:
        x_ref = np.asarray(plan.x_ref, dtype=float)
        if meta[_INIT] > 0.0:
            s = context.get_discrete_state(self._s_preview).get_value().reshape(6, 3)
        else:
            x0, x_ref = self._mpc.validate(self._initial_state(context), x_ref)
            s = self._preview.initial_state(x0)
        s_next, out = self._preview.step(s, x_ref, plan.horizon_contacts[0])
        if not (np.isfinite(s_next).all() and np.isfinite(out.w_projected).all()):
            return False
        discrete_state.get_mutable_vector(self._s_preview).SetFromVector(s_next.reshape(-1))
        self._write_out(discrete_state, out.x_next, out.w_projected, out.lambda_, self._mpc.n_max)
        meta[_INIT], meta[_COST], meta[_ITER], meta[_CONV], meta[_STATUS] = 1.0, 0, 0, 1, 0
        return True

    def _write_out(self, discrete_state, x_next, wrench, lambda0, n_max) -> None:
        out = np.zeros(19 + n_max)
        n = min(len(lambda0), n_max)
        out[:12], out[12:18], out[18], out[19 : 19 + n] = x_next, wrench, n, lambda0[:n]
        discrete_state.get_mutable_vector(self._out).SetFromVector(out)

    def _write_hold(self, context, discrete_state) -> None:
        """Before any good plan: hold the estimated state and the weight (never NaN)."""
        x = np.nan_to_num(np.array(self.estimated_state_input.Eval(context), dtype=float))
        wrench = np.concatenate([np.zeros(3), -self.config.mass * GRAVITY_W])
        self._write_out(discrete_state, x, wrench, np.zeros(0), self._mpc.n_max)

    # ----- outputs -----
    def _calc_desired_state(self, context, output) -> None:
        output.SetFromVector(context.get_discrete_state(self._out).get_value()[:12])

    def _calc_wrench(self, context, output) -> None:
        output.SetFromVector(context.get_discrete_state(self._out).get_value()[12:18])

    def _calc_lambda(self, context, output) -> None:
        out = context.get_discrete_state(self._out).get_value()
        output.set_value(np.array(out[19 : 19 + int(out[18])]))

    def _calc_info(self, context, output) -> None:
        meta = context.get_discrete_state(self._meta).get_value()
        output.SetFromVector(
            [meta[_COST], meta[_ITER], meta[_TIME], meta[_CONV], meta[_FAIL], meta[_STATUS]]
        )
