"""CentroidalStabilizerSystem: the desired resultant wrench w^d of eq. 5-6."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from mcc_drake.control import stabilizer_kernels
from mcc_drake.control.stabilizer import (
    CENTROIDAL_STATE_SIZE,
    StabilizerConfig,
    desired_wrench,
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
        # One cache entry per tick shared by the output and the update event: the filter step
        # and w^d (stabilizer_kernels.stabilizer_step, the compiled filter_update and
        # desired_wrench).
        self._step = self.DeclareCacheEntry(
            "stabilizer_step",
            ValueProducer(allocate=lambda: AbstractValue.Make(object()), calc=self._calc_step),
            prerequisites,
        )
        tau = self._config.velocity_filter_time_constant
        dt = self._period
        self._a = dt / (dt + tau) if dt + tau > 0.0 else 1.0  # filter_velocity's coefficient
        self._no_state = np.zeros(0)
        self.desired_wrench_output = self.DeclareVectorOutputPort(
            "desired_wrench", 6, self._calc_desired_wrench,
            prerequisites_of_calc={self._step.ticket()}
        )

    def _calc_step(self, context, value) -> None:
        """(valid, w^d (6,), the filter state after this tick) of the tick's inputs."""
        x_des = self.desired_state_input.Eval(context)
        x_act = self.estimated_state_input.Eval(context)
        w_mpc = self.mpc_wrench_input.Eval(context)
        use_base = self.commanded_base_state_input is not None
        base = self.commanded_base_state_input.Eval(context) if use_base else _ZERO6
        has_F = self.external_force_input.HasValue(context)
        F = self.external_force_input.Eval(context) if has_F else _ZERO3
        state = (self._no_state if self._filter_state is None else
                 context.get_discrete_state(self._filter_state).get_value())
        out, new_state = np.empty(6), np.empty(state.shape[0])
        valid = stabilizer_kernels.stabilizer_step(
            _float(x_des), _float(x_act), _float(w_mpc), _float(base), use_base, _float(F),
            has_F, _float(state), self._a, self._gains, out, new_state)
        value.set_value((valid, out, new_state))

    def _update_filter(self, context, discrete_state) -> None:
        """One filter step for each finite input; a non-finite one keeps its last good value
        (the output raises on a bad measured sample)."""
        discrete_state.get_mutable_vector(self._filter_state).SetFromVector(
            self._step.Eval(context)[2])

    def _calc_desired_wrench(self, context, output) -> None:
        valid, out, new_state = self._step.Eval(context)
        if not valid:  # the numpy functions name the non-finite input (SensorError)
            base = (None if self.commanded_base_state_input is None
                    else self.commanded_base_state_input.Eval(context))
            F = (self.external_force_input.Eval(context)
                 if self.external_force_input.HasValue(context) else None)
            out = desired_wrench(
                self._config, self.desired_state_input.Eval(context),
                self.estimated_state_input.Eval(context), self.mpc_wrench_input.Eval(context),
                base, F, None if self._filter_state is None else new_state)
        output.SetFromVector(out)


def _float(x) -> np.ndarray:
    """x as a writeable C float array (one numba type per argument)."""
    return np.array(x, dtype=float)


_ZERO3, _ZERO6 = np.zeros(3), np.zeros(6)
