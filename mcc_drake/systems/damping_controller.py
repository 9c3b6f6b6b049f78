"""DampingController: per-limb damping control (eq. 9-10) -> compliance poses of the limbs."""

from collections.abc import Mapping, Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from mcc_drake.control import damping_kernels
from mcc_drake.control.damping import (
    DampingConfig,
    blend_gains,
    blend_weight_step,
    bound_offset,
    compliance_pose,
    damping_step,
    delay_gain_scale,
    lower_bound_error,
    lowpass_step,
)
from mcc_drake.errors import ConfigError
from mcc_drake.systems.robot_clock import robot_time_step

# Per-limb discrete state: [dr (6) [rad; m], gain blend s (1), filtered measured wrench (6)
# (NaN until the first finite measurement)].
_LIMB_STATE = 13


def contact_weight(plan, limb: str) -> float:
    """Contact weight of `limb` in [0, 1]: its PlannedContact.weight if listed, else 1 when its
    LimbTarget says in_contact, else 0 (duck-typed ContactPlan, docs/INTERFACES.md)."""
    for contact in plan.contacts:
        if contact.limb == limb:
            return min(max(float(contact.weight), 0.0), 1.0)
    target = plan.limb_targets.get(limb)
    return 1.0 if target is not None and target.in_contact else 0.0


def limb_update(
    x: np.ndarray,
    weight: float,
    w_meas: np.ndarray | None,
    w_des: np.ndarray | None,
    gains,
    config: DampingConfig,
    dt: float,
    *,
    trust: float = 1.0,
    bounds: np.ndarray | None = None,
    saturation: np.ndarray | None = None,
) -> np.ndarray:
    """Next per-limb state (13,) from the state x (13,) and this tick's inputs, after dt [s]
    (one control period, or the robot time since the last measurement).

    w_meas / w_des (6,) in the desired contact frame, or None when unavailable (then the wrench
    error is zero: the springs act alone). Non-finite measurements are ignored. trust in
    [0, 1] scales K_f and adds a decay of the feedback axes' offset (a degraded tactile sheet
    blends to the no-tactile behaviour: K_f = 0, offset back to 0);
    bounds (6,) clamp the offset (DampingConfig.offset_bounds); saturation (6,): the unit
    wrench of the sheet's saturated cells in the same frame (zero or None: none saturated),
    along which the measurement is only a lower bound (`lower_bound_error`).
    The specification of damping_kernels.limb_step, which DampingController runs.
    """
    dr, s, w_filt = x[:6], float(x[6]), x[7:]
    s = blend_weight_step(s, weight, dt, config.gain_ramp_time)
    if w_meas is not None and np.isfinite(w_meas).all():
        if not np.isfinite(w_filt).all():  # first sample seeds the filter (no transient)
            w_filt = np.asarray(w_meas, dtype=float)
        w_filt = lowpass_step(w_filt, w_meas, dt, config.wrench_filter_time_constant)
        have_meas = True
    else:
        have_meas = False
    err = np.zeros(6)
    if have_meas and w_des is not None and np.isfinite(w_des).all():
        err = w_filt - w_des
    K_d, K_s, K_f = blend_gains(gains, s)
    if saturation is not None and np.isfinite(saturation).all():
        err = lower_bound_error(err, saturation, (K_d, K_s, K_f))
    if trust < 1.0:
        trust = min(max(trust, 0.0), 1.0)
        # No tactile feedback means no offset on the feedback axes (K_f > 0, most with K_s =
        # 0): with K_f scaled down alone, the offset the sheet's feedback built stays frozen.
        # A spring of rate (1 - trust) / degraded_offset_decay_time on those axes takes it
        # back to zero as the trust falls, so a degraded limb converges to the no-tactile pose.
        decay = np.where(K_f > 0.0, (1.0 - trust) * K_d / config.degraded_offset_decay_time,
                         0.0)
        K_s, K_f = K_s + decay, K_f * trust
    dr_new = damping_step(dr, err, np.zeros(6), (K_d, K_s, K_f), dt)
    if not np.isfinite(dr_new).all():
        dr_new = dr
    dr_new = bound_offset(dr_new, bounds)
    return np.concatenate([dr_new, [s], w_filt])


class DampingController(LeafSystem):
    """Compliance poses of a set of limbs by damping control (eq. 9-10, Table II).

    Inputs:
    - `contact_plan` (abstract ContactPlan): .limb_targets[limb].X_WL (4,4) desired pose D of
      the limb's contact frame (z = outward skin normal), .in_contact, .contacts[..].weight.
    - `desired_contact_wrenches` (abstract dict limb -> (6,)) w^d [moment about D's origin
      [N m]; force [N]] expressed in D, on the robot (wrench distribution output); missing
      limbs have no wrench feedback.
    - `measured_wrench_<limb>` (6,) per limb, w^a in the same frame and convention (e.g. the
      ContactEstimator `measured_wrench` of that limb's sheet); a vector port per limb so that
      sensors wire directly without an aggregator; leaving it unconnected disables the wrench
      feedback of that limb.
    Outputs:
    - `compliance_poses` (abstract dict limb -> X_WL (4,4)): desired pose displaced by the
      offset (R = R_WD exp(dr_A), p = p_WD + R_WD dr_L) for every limb of the plan's targets.
    - `compliance_offsets` (6 * n_limbs,) the offsets dr [rad; m] in D, limbs in constructor
      order.
    - `tactile_trust_<limb>` (1,) per tactile limb (optional, unconnected = 1): scales that
      limb's K_f (SheetHealth: a degraded sheet blends to the no-tactile behaviour).
    - `saturation_wrench_<limb>` (6,) per tactile limb (optional, unconnected: none): the
      unit wrench of the sheet's saturated cells (ContactEstimator), along which the measured
      wrench is a lower bound (control/damping.py `lower_bound_error`).
    - Optional `loop_delay` (1,) [s] (loop_delay_input=True): the link's loop delay
      (RobotHardwareInterface `loop_delay`); above DampingConfig.reference_loop_delay every
      limb's K_f is scaled down by their ratio (control/damping.py `delay_gain_scale`).
    - Optional `measurement_time` (1,) [s] (measurement_time_input=True): the robot clock of
      the measurements (RobotHardwareInterface `robot_time`). Each update then integrates
      over the robot time since the last measurement used (robot_clock.robot_time_step)
      instead of one period, so that a controller running late
      (behind real time) keeps the damping dynamics of eq. 9 in real time.
    State: 13 per limb [dr (6), gain blend 0..1 (1), filtered w^a (6), NaN until the first
    finite sample], then the robot time of the last measurement used (NaN: none), updated
    every `period` [s] (the control period). tactile_feedback False: no wrench feedback on the
    tactile limbs (DampingConfig.limb_gains). The gain blend starts at the initial contact
    weight, then follows it with a rate limit, so the gains (and hence dr') change smoothly
    when a limb makes or breaks contact.
    """

    def __init__(self, limbs: Sequence[str], config: DampingConfig | None = None, *,
                 period: float, tactile_feedback: bool = True,
                 measurement_time_input: bool = False, loop_delay_input: bool = False) -> None:
        super().__init__()
        self._config = config or DampingConfig()
        self._config.check_period(period)
        self._period = float(period)
        self._limbs = tuple(limbs)
        if len(set(self._limbs)) != len(self._limbs) or not self._limbs:
            raise ConfigError(f"DampingController limbs {limbs!r}: must be distinct, non-empty")
        self._gains = {limb: self._config.limb_gains(limb, tactile_feedback).phase_arrays()
                       for limb in self._limbs}
        self.contact_plan_input = self.DeclareAbstractInputPort(
            "contact_plan", AbstractValue.Make(object())
        )
        self.desired_wrenches_input = self.DeclareAbstractInputPort(
            "desired_contact_wrenches", AbstractValue.Make({})
        )
        self.measured_wrench_inputs = {
            limb: self.DeclareVectorInputPort(f"measured_wrench_{limb}", 6) for limb in self._limbs
        }
        # Trust of each limb's tactile sheet in [0, 1] (systems/sheet_health.py); unconnected:
        # 1. Only limbs with a tactile sheet get the port (`trust_limbs`).
        self.trust_inputs = {
            limb: self.DeclareVectorInputPort(f"tactile_trust_{limb}", 1)
            for limb in self._limbs if self._config.offset_bounds(limb) is not None
        }
        # Unit wrench of each tactile limb's saturated cells (ContactEstimator
        # `saturation_wrench`, same frame as the measured wrench); unconnected: none.
        self.saturation_inputs = {
            limb: self.DeclareVectorInputPort(f"saturation_wrench_{limb}", 6)
            for limb in self.trust_inputs
        }
        self._bounds = {limb: (None if b is None else np.array(b, dtype=float))
                        for limb in self._limbs for b in [self._config.offset_bounds(limb)]}
        # Gains of damping_kernels.limb_step: rows contact K_d, K_s, K_f, non-contact K_d,
        # K_s, K_f (6, 6).
        self._gain_rows = {limb: np.array(np.vstack((*g.contact, *g.non_contact)), dtype=float)
                           for limb, g in self._gains.items()}
        self._none6 = np.zeros(6)
        damping_kernels.warm_up()  # no compile at the first tick of a real-time run
        self.measurement_time_input = (
            self.DeclareVectorInputPort("measurement_time", 1) if measurement_time_input
            else None)
        self.loop_delay_input = (
            self.DeclareVectorInputPort("loop_delay", 1) if loop_delay_input else None)
        x0 = np.tile(np.r_[np.zeros(7), np.full(6, np.nan)], len(self._limbs))
        self._state = self.DeclareDiscreteState(np.r_[x0, np.nan])
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.compliance_poses_output = self.DeclareAbstractOutputPort(
            "compliance_poses",
            lambda: AbstractValue.Make({}),
            self._calc_poses,
            prerequisites_of_calc={
                self.input_port_ticket(self.contact_plan_input.get_index()),
                self.discrete_state_ticket(self._state),
            },
        )
        self.compliance_offsets_output = self.DeclareVectorOutputPort(
            "compliance_offsets",
            6 * len(self._limbs),
            self._calc_offsets,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)},
        )

    @property
    def limbs(self) -> tuple[str, ...]:
        return self._limbs

    @property
    def period(self) -> float:
        return self._period

    def phase_gains(self, limb: str):
        """The (contact, non-contact) gain arrays `limb` uses (PhaseGains)."""
        return self._gains[limb]

    def _limb_states(self, context) -> np.ndarray:
        x = context.get_discrete_state(self._state).value()
        return x[:-1].reshape(len(self._limbs), _LIMB_STATE)  # the last entry: robot time

    def _measured(self, context, limb: str) -> np.ndarray | None:
        port = self.measured_wrench_inputs[limb]
        return np.asarray(port.Eval(context)) if port.HasValue(context) else None

    def _saturation(self, context, limb: str) -> np.ndarray | None:
        port = self.saturation_inputs.get(limb)
        if not self._config.saturation_lower_bound or port is None or not port.HasValue(context):
            return None
        return np.asarray(port.Eval(context), dtype=float)

    def _initialize(self, context, discrete_state) -> None:
        """Start each limb's gain blend at its current contact weight (no start-up ramp)."""
        plan = self.contact_plan_input.Eval(context)
        xs = self._limb_states(context).copy()
        xs[:, 6] = [contact_weight(plan, limb) for limb in self._limbs]
        t_last = context.get_discrete_state(self._state).value()[-1]
        discrete_state.get_mutable_vector(self._state).SetFromVector(np.append(xs.ravel(), t_last))

    def _step(self, context, t_last: float) -> tuple[float, float]:
        """(dt [s] of this update, robot time of the measurement used)."""
        period = self._period
        if self.measurement_time_input is None:
            return period, t_last
        return robot_time_step(float(self.measurement_time_input.Eval(context)[0]), t_last,
                               period)

    def _delay_scale(self, context) -> float:
        if self.loop_delay_input is None:
            return 1.0
        return delay_gain_scale(float(self.loop_delay_input.Eval(context)[0]),
                                self._config.reference_loop_delay)

    def _update(self, context, discrete_state) -> None:
        plan = self.contact_plan_input.Eval(context)
        w_des: Mapping = {}
        if self.desired_wrenches_input.HasValue(context):
            w_des = self.desired_wrenches_input.Eval(context) or {}
        x = context.get_discrete_state(self._state).value()
        xs = np.array(x[:-1], dtype=float).reshape(len(self._limbs), _LIMB_STATE)
        dt, t_used = self._step(context, x[-1])
        new = np.empty(x.shape[0])
        new[-1] = t_used
        c, none = self._config, self._none6
        scale = self._delay_scale(context)
        # limb_update (above) in one compiled call per limb (damping_kernels.limb_step).
        for i, limb in enumerate(self._limbs):
            rows = self._gain_rows[limb]
            if scale < 1.0:  # K_f rows of both phases (a slow link: DampingConfig)
                rows = rows.copy()
                rows[[2, 5]] *= scale
            des = w_des.get(limb)
            port = self.trust_inputs.get(limb)
            trust = float(port.Eval(context)[0]) if port is not None and port.HasValue(
                context) else 1.0
            meas = self._measured(context, limb)
            bounds = self._bounds[limb]
            saturation = self._saturation(context, limb)
            damping_kernels.limb_step(
                xs[i], contact_weight(plan, limb),
                none if meas is None else np.array(meas, dtype=float), meas is not None,
                none if des is None else np.array(des, dtype=float), des is not None,
                rows, float(c.gain_ramp_time),
                float(c.wrench_filter_time_constant), float(c.degraded_offset_decay_time),
                float(dt), trust, none if bounds is None else bounds, bounds is not None,
                none if saturation is None else saturation, saturation is not None,
                new[_LIMB_STATE * i : _LIMB_STATE * (i + 1)])
        discrete_state.get_mutable_vector(self._state).SetFromVector(new)

    def _calc_poses(self, context, output) -> None:
        plan = self.contact_plan_input.Eval(context)
        xs = self._limb_states(context)
        poses = {}
        for i, limb in enumerate(self._limbs):
            target = plan.limb_targets.get(limb)
            if target is not None:
                poses[limb] = compliance_pose(np.asarray(target.X_WL), xs[i, :6])
        output.set_value(poses)

    def _calc_offsets(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._limb_states(context)[:, :6].ravel())
