"""CentroidalStabilizerSystem: the desired resultant wrench w^d of eq. 5-6."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from mcc_drake.control import stabilizer_kernels
from mcc_drake.control.stabilizer import (
    CENTROIDAL_STATE_SIZE,
    StabilizerConfig,
    angular_reference,
    filter_velocity,
    stabilizing_wrench,
)
from mcc_drake.errors import ConfigError

# Filter state: [v (3) [m/s], omega (3) [rad/s], initialized (1)], then with the commanded
# reference [its omega (3) [rad/s], initialized (1)]: one state, one update per tick.
_FILTER_STATE = 7
_REFERENCE_FILTER_STATE = 4


class CentroidalStabilizerSystem(LeafSystem):
    """PD stabilization of the centroidal state around the MPC plan (eq. 5-6).

    Inputs:
    - `desired_centroidal_state` (12,) x^d = [c [m], rpy [rad], v [m/s], omega [rad/s]], W.
    - `estimated_centroidal_state` (12,) x^a, same layout (state estimator output).
    - `mpc_wrench` (6,) w(lambda^mpc, c^d): [moment about c^d [N m]; force [N]] in W.
    - `external_force` (3,) [N] in W, optional (unconnected: none): an estimated push on the
      robot through its CoM (systems/disturbance_observer.py); the contacts are asked to
      carry it, F subtracted from the desired force (no moment about the CoM).
    - `commanded_base_state` (6,) [rpy [rad], omega_W [rad/s]] of the IK's commanded base,
      only with config.orientation_reference "commanded": the reference of the angular
      feedback (control/stabilizer.py `angular_reference`); the CoM feedback keeps x^d.
    Output:
    - `desired_wrench` (6,) w^d = mpc_wrench + dw - [0; F], [moment about c^d [N m]; force
      [N]] in W.
      Direct feed-through of its inputs (no added period of latency).
    State (only when config.filter_velocity): the low-passed measured [v; omega] and an
    initialized flag (with the commanded reference also its low-passed omega and a flag),
    updated every `period` [s] by one event. The output applies this tick's filter step to
    the stored value, so it equals what the update then stores; the first sample
    initializes the filter (no start-up transient from zero).
    """

    def __init__(self, config: StabilizerConfig | None = None, *, period: float) -> None:
        super().__init__()
        if not (np.isfinite(period) and period > 0.0):
            raise ConfigError(f"CentroidalStabilizerSystem period must be > 0 [s], got {period}")
        self._config = config or StabilizerConfig()
        self._period = float(period)
        c = self._config
        self._gains = np.array([c.position_gain, c.velocity_gain, c.orientation_gain,
                                c.angular_velocity_gain], dtype=float)
        stabilizer_kernels.warm_up()  # no compile at the first tick of a real-time run
        self.desired_state_input = self.DeclareVectorInputPort(
            "desired_centroidal_state", CENTROIDAL_STATE_SIZE
        )
        self.estimated_state_input = self.DeclareVectorInputPort(
            "estimated_centroidal_state", CENTROIDAL_STATE_SIZE
        )
        self.mpc_wrench_input = self.DeclareVectorInputPort("mpc_wrench", 6)
        self.external_force_input = self.DeclareVectorInputPort("external_force", 3)
        ports = [self.desired_state_input, self.estimated_state_input, self.mpc_wrench_input,
                 self.external_force_input]
        self.commanded_base_state_input = None
        if self._config.orientation_reference == "commanded":
            self.commanded_base_state_input = self.DeclareVectorInputPort(
                "commanded_base_state", 6)
            ports.append(self.commanded_base_state_input)
        prerequisites = {self.input_port_ticket(port.get_index()) for port in ports}
        # The commanded base angular velocity is the reference of a low-passed measurement:
        # filtered alike (in the same state), the D term sees filter(omega^c - omega^a), and
        # the filter's lag (0.1 s) is not read as an error while the IK turns the base.
        self._filter_state = None
        self._filter_reference = (self._config.filter_velocity
                                  and self.commanded_base_state_input is not None)
        if self._config.filter_velocity:
            size = _FILTER_STATE + _REFERENCE_FILTER_STATE * self._filter_reference
            self._filter_state = self.DeclareDiscreteState(size)
            self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update_filter)
            prerequisites.add(self.discrete_state_ticket(self._filter_state))
        self.desired_wrench_output = self.DeclareVectorOutputPort(
            "desired_wrench", 6, self._calc_desired_wrench, prerequisites_of_calc=prerequisites
        )

    def _filtered_velocity(self, context, measured: np.ndarray) -> np.ndarray:
        state = context.get_discrete_state(self._filter_state).get_value()
        if state[6] < 0.5:
            return measured.copy()
        return filter_velocity(state[:6], measured, self._period,
                               self._config.velocity_filter_time_constant)

    def _filtered_reference_omega(self, context, omega_c: np.ndarray) -> np.ndarray:
        state = context.get_discrete_state(self._filter_state).get_value()[_FILTER_STATE:]
        if state[3] < 0.5:
            return np.array(omega_c, dtype=float)
        return filter_velocity(state[:3], omega_c, self._period,
                               self._config.velocity_filter_time_constant)

    def _update_filter(self, context, discrete_state) -> None:
        """One filter step for each finite input; a non-finite one keeps its last good value
        (the output raises on a bad measured sample)."""
        x = context.get_discrete_state(self._filter_state).get_value().copy()
        measured = self.estimated_state_input.Eval(context)[6:]
        if np.isfinite(measured).all():
            x[:6], x[6] = self._filtered_velocity(context, measured), 1.0
        if self._filter_reference:
            omega_c = self.commanded_base_state_input.Eval(context)[3:]
            if np.isfinite(omega_c).all():
                x[_FILTER_STATE:_FILTER_STATE + 3] = self._filtered_reference_omega(
                    context, omega_c)
                x[-1] = 1.0
        discrete_state.get_mutable_vector(self._filter_state).SetFromVector(x)

    def _calc_desired_wrench(self, context, output) -> None:
        x_des = self.desired_state_input.Eval(context)
        if self.commanded_base_state_input is not None:
            base = np.array(self.commanded_base_state_input.Eval(context), dtype=float)
            if self._filter_reference and np.isfinite(base[3:]).all():
                base[3:] = self._filtered_reference_omega(context, base[3:])
            x_des = angular_reference(x_des, base)
        x_act = np.array(self.estimated_state_input.Eval(context), dtype=float)
        if self._filter_state is not None and np.isfinite(x_act[6:]).all():
            x_act[6:] = self._filtered_velocity(context, x_act[6:])
        w_mpc = self.mpc_wrench_input.Eval(context)
        out = np.empty(6)
        # eq. 5-6 compiled (stabilizer_kernels); the numpy function raises the SensorError
        # naming a non-finite input.
        if not stabilizer_kernels.stabilizing_wrench(np.array(x_des, dtype=float), x_act,
                                                     np.array(w_mpc, dtype=float),
                                                     self._gains, out):
            out = stabilizing_wrench(self._config, x_des, x_act, w_mpc)
        if self.external_force_input.HasValue(context):
            F = self.external_force_input.Eval(context)
            if np.isfinite(F).all():  # the observer's output is finite by construction
                out[3:] -= F
        output.SetFromVector(out)
