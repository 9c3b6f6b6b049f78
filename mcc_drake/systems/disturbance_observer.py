"""DisturbanceObserver: the external force on the robot from its contact wrenches
(control/disturbance_observer.py), for the stabilizer to ask the contacts for it."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from mcc_drake.control.disturbance_observer import (
    GRAVITY_W,
    DisturbanceObserverConfig,
    MeasuredContact,
    compensated_force,
    external_force_kernel,
    lowpass_alpha,
    observable,
    warm_up,
)
from mcc_drake.errors import ConfigError

# State: [low-passed CoM velocity (3), low-passed static estimate (3), estimate (3),
# initialized (1), time since the last contact ramp [s] (1), the loaded sheet's normal in W
# (3, zeros: none)]; the estimate = static part + m d/dt(low-passed velocity).
_STATE = 14
# A sheet carrying less than this normal force [N] touches nothing: no tangential unknown.
_SHEET_CONTACT_FORCE = 5.0


class DisturbanceObserver(LeafSystem):
    """Inputs: `contact_plan` (its limb targets give each measured wrench's frame D),
    `estimated_centroidal_state` (12,) [c, rpy, v, omega], `measured_wrench_<limb>` (6,) per
    limb in `six_axis` and `sheets` (D frame, [moment; force]), and per sheet
    `tactile_trust_<limb>` (1,) and `saturation_wrench_<limb>` (6,) (unconnected: trusted,
    not saturated).
    Output: `external_force` (3,) [N] in W, the compensated part of the estimate
    (`compensated_force`; zeros when disabled); `estimate` (3,) the filtered estimate itself.
    Both read the state (one period of delay: no feed-through into the stabilizer). The
    compensated force has no component along the loaded sheet's normal: a sheet that reads
    more or less than its load (coverage, calibration) is indistinguishable from a push along
    its normal, so only the directions across it are observable (the knee's vertical normal
    leaves the horizontal push; an elbow on a wall leaves the push along the wall).
    While a loaded sheet is saturated or not fully trusted, or two sheets are loaded
    (`observable`), or the vertical balance is off by more than `max_vertical_residual` or
    m |a| exceeds `max_dynamic_force`, the estimate is not updated and decays to zero; while
    a contact is being made or broken and `transition_hold` after, it is held."""

    def __init__(self, six_axis: Sequence[str], sheets: Sequence[str], *, mass: float,
                 period: float, config: DisturbanceObserverConfig | None = None) -> None:
        super().__init__()
        if not (np.isfinite(period) and period > 0.0):
            raise ConfigError(f"DisturbanceObserver period = {period!r}: must be > 0 s")
        if not (np.isfinite(mass) and mass > 0.0):
            raise ConfigError(f"DisturbanceObserver mass = {mass!r}: must be > 0 kg")
        self._config = config or DisturbanceObserverConfig()
        warm_up()  # no compile at the first tick of a real-time run
        self._period, self._mass = float(period), float(mass)
        self._six_axis, self._sheets = tuple(six_axis), tuple(sheets)
        self._zero3 = np.zeros(3)
        self.contact_plan_input = self.DeclareAbstractInputPort(
            "contact_plan", AbstractValue.Make(object()))
        self.centroidal_state_input = self.DeclareVectorInputPort(
            "estimated_centroidal_state", 12)
        self.measured_wrench_inputs = {
            limb: self.DeclareVectorInputPort(f"measured_wrench_{limb}", 6)
            for limb in (*self._six_axis, *self._sheets)}
        self.trust_inputs = {limb: self.DeclareVectorInputPort(f"tactile_trust_{limb}", 1)
                             for limb in self._sheets}
        self.saturation_inputs = {
            limb: self.DeclareVectorInputPort(f"saturation_wrench_{limb}", 6)
            for limb in self._sheets}
        self._state = self.DeclareDiscreteState(_STATE)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        ticket = {self.discrete_state_ticket(self._state)}
        self.external_force_output = self.DeclareVectorOutputPort(
            "external_force", 3, self._calc_force, prerequisites_of_calc=ticket)
        self.estimate_output = self.DeclareVectorOutputPort(
            "estimate", 3, self._calc_estimate, prerequisites_of_calc=ticket)

    def _wrench(self, context, limb: str) -> np.ndarray | None:
        port = self.measured_wrench_inputs[limb]
        if not port.HasValue(context):
            return None
        w = np.asarray(port.Eval(context), dtype=float)
        return w if np.isfinite(w).all() else None

    def _sheet_valid(self, context, limb: str) -> bool:
        trust = self.trust_inputs[limb]
        if trust.HasValue(context) and not float(trust.Eval(context)[0]) >= 0.99:
            return False
        sat = self.saturation_inputs[limb]
        return not (sat.HasValue(context) and np.any(np.asarray(sat.Eval(context)) != 0.0))

    def _measured_contacts(self, context, plan) -> list[MeasuredContact] | None:
        """The limbs' measurements, or None when a loaded sheet cannot be used or a planned
        contact's sheet reads nothing (its load, if any, would be taken for a push)."""
        targets = plan.limb_targets
        planned = {k.limb for k in plan.contacts if float(k.weight) > 0.0}
        contacts = []
        for limb in (*self._six_axis, *self._sheets):
            target, w = targets.get(limb), self._wrench(context, limb)
            sheet = limb in self._sheets
            if w is None:
                if sheet:
                    return None  # a sheet without a reading: its load is unknown
                continue
            if sheet and abs(w[5]) < _SHEET_CONTACT_FORCE:
                if limb in planned:
                    return None  # planned in contact, its sheet sees no load
                continue  # touches nothing
            if target is None or (sheet and not self._sheet_valid(context, limb)):
                return None  # a load that cannot be placed or trusted
            X = np.asarray(target.X_WL, dtype=float)
            contacts.append(MeasuredContact(w, X[:3, :3], X[:3, 3], sheet))
        return contacts

    def _update(self, context, discrete_state) -> None:
        c = self._config
        x = context.get_discrete_state(self._state).get_value().copy()
        state = np.asarray(self.centroidal_state_input.Eval(context), dtype=float)
        if not np.isfinite(state).all():
            return
        com, v = state[:3], state[6:9]
        dt, alpha = self._period, lowpass_alpha(self._period, c.time_constant)
        if x[9] < 0.5:  # first sample: the filters start at this velocity, no estimate
            x[:3], x[3:9], x[9], x[10], x[11:14] = v, 0.0, 1.0, np.inf, 0.0
            discrete_state.get_mutable_vector(self._state).SetFromVector(x)
            return
        v_filtered = x[:3] + alpha * (v - x[:3])
        accel = (v_filtered - x[:3]) / dt  # derivative of the low-passed velocity
        x[:3] = v_filtered
        plan = self.contact_plan_input.Eval(context)
        x[10] = 0.0 if any(0.0 < float(k.weight) < 1.0 for k in plan.contacts) else x[10] + dt
        decay = 1.0 - lowpass_alpha(dt, c.invalid_decay_time)
        if x[10] < c.transition_hold - 1e-9:
            pass  # a contact being made or broken, or just made: hold the estimate
        elif (contacts := self._measured_contacts(context, plan)) is None or not observable(
                contacts):
            x[3:9] *= decay
        else:
            # control/disturbance_observer.external_force compiled (tests compare the two)
            static = np.zeros(3)
            if contacts:
                external_force_kernel(
                    np.array([k.wrench_D for k in contacts], dtype=float),
                    np.array([k.R_WD for k in contacts], dtype=float),
                    np.array([k.p_WD for k in contacts], dtype=float),
                    np.array([k.sheet for k in contacts]), np.array(com, dtype=float),
                    self._mass, self._zero3, c.tangential_ridge, static)
            else:
                static = -self._mass * GRAVITY_W  # nothing measured: the weight is "pushed"
            vertical = static[2] + self._mass * accel[2]
            if (abs(vertical) > c.max_vertical_residual
                    or self._mass * np.linalg.norm(accel) > c.max_dynamic_force):
                x[3:9] *= decay  # not a quasi-static push: a contact misreads, or an impact
            elif np.isfinite(static).all():
                x[3:6] += alpha * (static - x[3:6])
                x[6:9] = x[3:6] + self._mass * accel
                sheets = [k for k in contacts if k.sheet]
                x[11:14] = sheets[0].R_WD[:, 2] if sheets else 0.0
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _calc_force(self, context, output: BasicVector) -> None:
        x = context.get_discrete_state(self._state).get_value()
        if not self._config.enabled:
            output.SetFromVector(np.zeros(3))
            return
        n = x[11:14]
        force = x[6:9] - n * float(n @ x[6:9])  # nothing along the loaded sheet's normal
        output.SetFromVector(compensated_force(force, self._config))

    def _calc_estimate(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[6:9])
