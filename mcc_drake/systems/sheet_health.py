"""SheetHealth: checks every tactile sheet against the robot's balance (control/sheet_health.py).

Sits between each sheet's TactileArray and its ContactEstimator: tares the cells while the limb
is out of contact, compares the sheet's total normal force with what the rest of the robot
says (m (c'' + g) minus the feet F/T and the other contacts) and its CoP with the CoP of the
residual wrench the balance leaves to it, and when they disagree marks
the sheet degraded: its trust ramps to 0 (DampingController blends that limb to the
no-tactile gains, ContactRegionUpdate falls back to the planned polygon).
"""

from collections.abc import Mapping, Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from mcc_drake.control.sheet_health import (
    LIMB_STATE,
    SheetHealthConfig,
    cop_distance,
    cop_of_wrench,
    cop_tolerance,
    expected_normal_force,
    initial_limb_state,
    residual_wrench_C,
)
from mcc_drake.control.sheet_health_kernels import health_params, limb_step_into
from mcc_drake.control.tactile_kernels import tared_into
from mcc_drake.errors import ConfigError

#: Status per limb: [trust, degraded, time degraded [s] (NaN never), reason code,
#: filtered measured normal force [N], filtered expected normal force [N], filtered CoP
#: disagreement |sheet - balance| [m] (NaN while the CoP check does not apply), its tolerance
#: [m] (control/sheet_health.py cop_tolerance)].
STATUS_SIZE = 8

_ACC = 7  # common state: [previous CoM velocity (3), filtered c'' (3), initialized]


def _weight(plan, limb: str) -> float:
    for contact in plan.contacts:
        if contact.limb == limb:
            return min(max(float(contact.weight), 0.0), 1.0)
    return 0.0


class SheetHealth(LeafSystem):
    """Balance check, tare and trust of the tactile sheets of `sheets` (limb -> cell count).

    Inputs: `contact_plan` (abstract ContactPlan: weights, limb targets X_WL), `desired_contact_
    wrenches` (abstract dict limb -> (6,) in the limb's desired frame, distribution output),
    `estimated_centroidal_state` (12,) [c, rpy, v_c, omega], `measured_wrench_<foot>` (6,) per
    entry of `measured_limbs` (F/T limbs: wrench on the robot in the limb frame),
    `raw_cell_forces_<limb>` (n,) [N] and `cell_health_<limb>` (5,) of each sheet's
    TactileArray, optional `sheet_wrench_<limb>` (6,) its ContactEstimator's measured wrench
    (in the limb frame, on the robot; read only by the update: no feedthrough, no loop)
    for the CoP check (unconnected: no CoP check for that sheet).
    Outputs: `cell_forces_<limb>` (n,) [N] the tared cell forces (feed-through),
    `sheet_trust_<limb>` (1,) in [0, 1], `sheet_health` (STATUS_SIZE per limb).
    State: c'' filter (7), per limb LIMB_STATE + n tare values; update every `period`.
    """

    def __init__(self, sheets: Mapping[str, int], measured_limbs: Sequence[str], *,
                 mass: float, config: SheetHealthConfig | None = None,
                 period: float = 0.005, saturation_force: float = np.inf,
                 start_time: float = 0.0) -> None:
        super().__init__()
        if not mass > 0.0:
            raise ConfigError(f"SheetHealth mass = {mass!r}: must be > 0 kg")
        self._config = config or SheetHealthConfig()
        self._sheets = dict(sheets)
        self._limbs = tuple(self._sheets)
        self._measured = tuple(measured_limbs)
        self._mass, self._period = float(mass), float(period)
        # A cell at or above this force [N] is saturated (the calibration's clip; a reading
        # within 0.5 % of it counts, the noise being far larger than that).
        self._saturated_at = 0.995 * float(saturation_force)
        # Before the controller starts (scenario.controller_start) the servos hold the initial
        # posture while the robot settles into its contacts (the sitting robot's thighs find
        # the board, the loads move between pad and cells): nothing the controller does is
        # being checked, so the sheets are neither judged nor degraded then; the tare and the
        # c'' filter run.
        self._start_time = float(start_time)
        self.contact_plan_input = self.DeclareAbstractInputPort(
            "contact_plan", AbstractValue.Make(object()))
        self.desired_wrenches_input = self.DeclareAbstractInputPort(
            "desired_contact_wrenches", AbstractValue.Make({}))
        self.centroidal_state_input = self.DeclareVectorInputPort("estimated_centroidal_state", 12)
        self.measured_inputs = {
            limb: self.DeclareVectorInputPort(f"measured_wrench_{limb}", 6)
            for limb in self._measured}
        self.raw_inputs, self.health_inputs, self.wrench_inputs = {}, {}, {}
        offsets, k = {}, _ACC
        for limb, n in self._sheets.items():
            self.raw_inputs[limb] = self.DeclareVectorInputPort(f"raw_cell_forces_{limb}", n)
            self.health_inputs[limb] = self.DeclareVectorInputPort(f"cell_health_{limb}", 5)
            self.wrench_inputs[limb] = self.DeclareVectorInputPort(f"sheet_wrench_{limb}", 6)
            offsets[limb] = k
            k += LIMB_STATE + n
        self._offsets = offsets
        x0 = np.zeros(k)
        for limb in self._sheets:
            o = offsets[limb]
            x0[o : o + LIMB_STATE] = initial_limb_state()
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        # Per sheet, from one read of its input: [tared cell forces (n), saturated flags (n),
        # the input forces (n)], once per tick for both outputs and the update (one compiled
        # call, written in place).
        self._tared_caches = {
            limb: self.DeclareCacheEntry(
                f"tared_{limb}", ValueProducer(
                    allocate=AbstractValue.Make(np.zeros(3 * n)).Clone,
                    calc=lambda c, v, limb=limb: self._calc_tared(c, limb, v.get_mutable_value())),
                prerequisites_of_calc={self.raw_inputs[limb].ticket(), self.xd_ticket()})
            for limb, n in self._sheets.items()}
        state = np.zeros(k)
        state.setflags(write=False)  # compile now, with the argument types of a tick
        for n in set(self._sheets.values()):
            tared_into(np.zeros(n), state[:n], self._saturated_at, np.zeros(3 * n))
        self._params = health_params(self._config)
        self._no_health, self._no_cop = np.zeros(5), np.full(2, np.nan)
        x = np.zeros(_ACC + LIMB_STATE + 3)  # compile now, with a tick's argument types
        for started in (False, True):
            limb_step_into(x, _ACC, np.zeros(3), 0.0, np.zeros(5), 0.0, self._period, 0.0,
                           0.0, 0.0, False, np.nan, np.nan, started, self._params)
        self.cell_forces_outputs = {}
        self.trust_outputs = {}
        self.saturated_outputs = {}
        for limb, n in self._sheets.items():
            cached = {self._tared_caches[limb].ticket()}
            # 1 where the raw cell force reads the saturation (ContactEstimator
            # `saturated_cells`: the measured wrench is a lower bound there).
            self.saturated_outputs[limb] = self.DeclareVectorOutputPort(
                f"saturated_cells_{limb}", n, lambda c, o, limb=limb, n=n: o.SetFromVector(
                    self._tared_caches[limb].Eval(c)[n : 2 * n]),
                prerequisites_of_calc=cached)
            self.cell_forces_outputs[limb] = self.DeclareVectorOutputPort(
                f"cell_forces_{limb}", n, lambda c, o, limb=limb: o.SetFromVector(
                    self._tared(c, limb)), prerequisites_of_calc=cached)
            self.trust_outputs[limb] = self.DeclareVectorOutputPort(
                f"sheet_trust_{limb}", 1, lambda c, o, limb=limb: o.SetFromVector(
                    [self._limb_x(c, limb)[0]]),
                prerequisites_of_calc={self.xd_ticket()})
        self.status_output = self.DeclareVectorOutputPort(
            "sheet_health", STATUS_SIZE * len(self._limbs), self._calc_status,
            prerequisites_of_calc={self.xd_ticket()})

    @property
    def limbs(self) -> tuple[str, ...]:
        return self._limbs

    def _limb_x(self, context, limb: str) -> np.ndarray:
        o = self._offsets[limb]
        return context.get_discrete_state_vector().value()[o : o + LIMB_STATE]

    def _bias(self, x: np.ndarray, limb: str) -> np.ndarray:
        o = self._offsets[limb] + LIMB_STATE
        return x[o : o + self._sheets[limb]]

    def _tared(self, context, limb: str) -> np.ndarray:
        """The sheet's cell forces minus their tare, >= 0 (read-only: a cache entry)."""
        return self._tared_caches[limb].Eval(context)[: self._sheets[limb]]

    def _calc_tared(self, context, limb: str, out: np.ndarray) -> None:
        tared_into(self.raw_inputs[limb].Eval(context),
                   self._bias(context.get_discrete_state_vector().value(), limb),
                   self._saturated_at, out)

    def _sheet_wrench(self, context, limb: str) -> np.ndarray | None:
        port = self.wrench_inputs[limb]
        if not port.HasValue(context):
            return None
        w = np.asarray(port.Eval(context), dtype=float)
        return w if np.isfinite(w).all() else None

    def _other_wrenches_W(self, context, plan, limb: str, w_des: Mapping,
                          sheet_totals: Mapping[str, float]) -> list[tuple]:
        """(p_W, moment about p_W, force) [m, N m, N] in W on the robot of every contact but
        `limb`, at its planned frame: F/T where measured, the other sheets' readings when
        trusted (their total along the normal, their measured moment), else the desired
        wrench."""
        out = []
        for other in self._measured:
            port = self.measured_inputs[other]
            target = plan.limb_targets.get(other)
            if port.HasValue(context) and target is not None:
                w = np.asarray(port.Eval(context), dtype=float)
                if np.isfinite(w).all():
                    X = np.asarray(target.X_WL)
                    out.append((X[:3, 3], X[:3, :3] @ w[:3], X[:3, :3] @ w[3:]))
        for contact in plan.contacts:
            other = contact.limb
            if other == limb or other in self._measured or contact.weight <= 0.0:
                continue
            target = plan.limb_targets.get(other)
            if target is None:
                continue
            X = np.asarray(target.X_WL)
            R = X[:3, :3]
            if other in sheet_totals and self._limb_x(context, other)[0] >= 1.0:
                # The force as the force check counts it (total along the normal), the
                # moment from the sheet's measured wrench when connected.
                w = self._sheet_wrench(context, other)
                out.append((X[:3, 3], np.zeros(3) if w is None else R @ w[:3],
                            -sheet_totals[other] * R[:, 2]))
            elif other in w_des:
                w = np.asarray(w_des[other], dtype=float)
                out.append((X[:3, 3], R @ w[:3], R @ w[3:]))
        return out

    def _update(self, context, discrete_state) -> None:
        plan = self.contact_plan_input.Eval(context)
        x = context.get_discrete_state_vector().value().copy()
        cfg, dt = self._config, self._period
        centroidal = np.asarray(self.centroidal_state_input.Eval(context), dtype=float)
        com, v = centroidal[:3], centroidal[6:9]
        if np.isfinite(v).all():
            if x[6] > 0.5:
                acc = (v - x[:3]) / dt
                x[3:6] += dt / (cfg.filter_time + dt) * (acc - x[3:6])
            x[:3], x[6] = v, 1.0
        w_des = None
        # [tared, saturated, input forces] of each sheet (the cache entries).
        sheet_values = {limb: self._tared_caches[limb].Eval(context) for limb in self._limbs}
        totals = {limb: float(v[: self._sheets[limb]].sum()) for limb, v in sheet_values.items()}
        t = context.get_time()
        started = t >= self._start_time - 1e-9
        for limb in self._limbs:
            o, n = self._offsets[limb], self._sheets[limb]
            weight = _weight(plan, limb)
            values = sheet_values[limb]
            target = plan.limb_targets.get(limb)
            expected, cop_offset = np.nan, self._no_cop
            if target is not None and weight > 0.0:
                if w_des is None:  # read only when a limb in contact needs it
                    w_des = {}
                    if self.desired_wrenches_input.HasValue(context):
                        w_des = self.desired_wrenches_input.Eval(context) or {}
                X_WC = np.asarray(target.X_WL)
                others = self._other_wrenches_W(context, plan, limb, w_des, totals)
                expected = expected_normal_force(self._mass, x[3:6], X_WC[:3, 2],
                                                 [f for _, _, f in others])
                w_sheet = self._sheet_wrench(context, limb) if cfg.cop_check else None
                if w_sheet is not None and np.isfinite(com).all():
                    w_bal = residual_wrench_C(self._mass, com, x[3:6], X_WC, others)
                    cop_offset = cop_of_wrench(w_sheet) - cop_of_wrench(w_bal)
            # tare_step, then health_step (or the initial state before the start), compiled.
            forces = values[2 * n :]
            limb_step_into(
                x, o, forces, float(forces.sum()),
                self.health_inputs[limb].Eval(context) if started else self._no_health,
                t, dt, weight, totals[limb], 0.0 if np.isnan(expected) else expected,
                bool(values[n : 2 * n].any()), cop_offset[0], cop_offset[1], started,
                self._params)
        discrete_state.get_mutable_vector().SetFromVector(x)

    def _calc_status(self, context, output: BasicVector) -> None:
        out = np.zeros(STATUS_SIZE * len(self._limbs))
        for i, limb in enumerate(self._limbs):
            x = self._limb_x(context, limb)
            out[STATUS_SIZE * i : STATUS_SIZE * (i + 1)] = [
                x[0], x[2], x[3], x[4], x[5], x[6], cop_distance(x), cop_tolerance(x, self._config)]
        output.SetFromVector(out)
