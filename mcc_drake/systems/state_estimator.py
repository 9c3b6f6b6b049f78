"""StateEstimator: IMU orientation EKF + anchor-point placement of the kinematic model (III-D)."""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from mcc_drake.control import anchor_kernels, ekf_kernels
from mcc_drake.control.estimation import (
    AnchorPointCache,
    BaseEstimate,
    FloatingBaseEstimator,
    ImuEkfConfig,
    ImuOrientationEkf,
    ekf_orientation,
    ekf_reset_vector,
    ekf_step_into,
)
from mcc_drake.control.kinematics import RobotKinematics
from mcc_drake.control.so3 import exp_so3
from mcc_drake.errors import ConfigError
from mcc_drake.systems.robot_clock import robot_time_step

STATUS_SIZE = 3  # [held (0/1), invalid sample count, EKF initialized (0/1)]


@dataclass
class StateEstimatorConfig:
    """Settings of the StateEstimator stage (its update period is the control period, given
    to the system)."""

    # IMU orientation EKF noise model.
    ekf: ImuEkfConfig = field(default_factory=ImuEkfConfig)
    # Longest prediction over the loop delay (input `prediction_horizon`) [s], >= 0 (0: off).
    max_prediction: float = 0.05

    def __post_init__(self) -> None:
        if not (np.isfinite(self.max_prediction) and 0.0 <= self.max_prediction <= 0.2):
            raise ConfigError(f"StateEstimatorConfig.max_prediction = {self.max_prediction!r}: "
                              "allowed [0, 0.2] s")


_MAX_DT = 0.1  # [s] longest EKF prediction step from robot timestamps


class StateEstimator(LeafSystem):
    """Estimated floating-base state from joint encoders, the pelvis IMU and the contact plan.

    Inputs: `joint_positions` (n,) [rad], `joint_velocities` (n,) [rad/s] (JOINT_NAMES order),
    `imu` (10,) [quat_WI wxyz (unused), gyro (3) rad/s, specific force (3) m/s^2, IMU frame],
    `contact_plan` (abstract ContactPlan: its .contacts, see INTERFACES.md; the anchor is
    recomputed from them with the kinematic anchor's weights, see control/estimation.py).
    Outputs: `estimated_centroidal_state` (12,) [c m, base rpy rad, v_c m/s, omega_W rad/s],
    `estimated_configuration` (nq,) and `estimated_velocity` (nv,) (Pinocchio convention),
    `estimator_status` (3,) [held: 1 while inputs are non-finite and the last valid estimate is
    output, count of rejected samples, 1 once the EKF is initialized].
    Optional input `measurement_time` (1,) [s] (measurement_time_input=True): the robot's
    clock of the sensor sample (a real robot's state timestamp). The EKF then predicts over
    the robot time since the previous sample instead of one period (a controller tick that
    came late, or a lost state packet, is not integrated as 5 ms), clamped to (0, 0.1] s, and
    a sample it has already used (same time) changes nothing.
    Optional input `prediction_horizon` (1,) [s] (prediction_input=True): the loop delay of
    a networked robot, from its sensor sample to the command computed from it taking effect
    (RobotHardwareInterface `loop_delay`). The estimate is then that of the robot when the
    command arrives: encoders advanced by their velocities and the IMU orientation by the
    bias-corrected gyro over the horizon (clamped to [0, config.max_prediction]; NaN: 0),
    and the base placed from those by the anchor as usual. The EKF itself fuses the samples
    at their own times. Without it a 40 ms round trip drove the robot into a 2 Hz sway that
    grew until it fell (README "Running on a robot").
    The EKF state [R_WI, b_g, P] and the last valid estimate live in the discrete state; the
    outputs are computed from it and the current encoders (no extra tick of latency on them).
    """

    def __init__(
        self,
        config: StateEstimatorConfig | None = None,
        *,
        period: float,
        kinematics: RobotKinematics | None = None,
        q_initial: np.ndarray | None = None,
        measurement_time_input: bool = False,
        prediction_input: bool = False,
    ) -> None:
        """period [s]: the EKF update period (the control period), in (0, 0.1]."""
        super().__init__()
        ekf_kernels.warm_up()  # no compile at the first tick of a real-time run
        anchor_kernels.warm_up()
        if not (np.isfinite(period) and 0.0 < period <= 0.1):
            raise ConfigError(f"StateEstimator period = {period!r}: allowed (0, 0.1] s")
        self._period = float(period)
        self._config = config or StateEstimatorConfig()
        self._kin = kinematics or RobotKinematics.jvrc1()
        self._base = FloatingBaseEstimator(self._kin)
        self._anchor_points = AnchorPointCache()
        model = self._kin.model
        n, nq, nv = self._kin.num_joints, model.nq, model.nv
        if q_initial is None:
            from mcc_drake.models import jvrc1

            q_initial = jvrc1.initial_configuration()
        q_initial = np.asarray(q_initial, float)
        # State layout: [ekf (48) | q (nq) | v (nv) | x (12) | invalid count | initialized |
        # time of the last sample used (robot clock, NaN: none)].
        self._i_q = ImuOrientationEkf.VECTOR_SIZE
        self._i_v = self._i_q + nq
        self._i_x = self._i_v + nv
        self._i_count = self._i_x + 12
        self._i_init = self._i_count + 1
        self._i_time = self._i_init + 1
        _, R_WB0 = self._kin.base_pose(q_initial)
        x0 = np.concatenate(
            (ImuOrientationEkf(self._config.ekf).to_vector(), q_initial, np.zeros(nv),
             np.zeros(12), [0.0, 0.0, np.nan])
        )
        x0[:9] = (R_WB0 @ self._kin.R_BI).ravel()
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)

        self.joint_positions_input = self.DeclareVectorInputPort("joint_positions", n)
        self.joint_velocities_input = self.DeclareVectorInputPort("joint_velocities", n)
        self.imu_input = self.DeclareVectorInputPort("imu", 10)
        self.measurement_time_input = (
            self.DeclareVectorInputPort("measurement_time", 1) if measurement_time_input else None)
        self.prediction_horizon_input = (
            self.DeclareVectorInputPort("prediction_horizon", 1) if prediction_input else None)
        self.contact_plan_input = self.DeclareAbstractInputPort(
            "contact_plan", AbstractValue.Make(None)
        )
        self._estimate_cache = self.DeclareCacheEntry(
            "estimate",
            ValueProducer(
                allocate=AbstractValue.Make((None, True)).Clone, calc=self._calc_estimate
            ),
            prerequisites_of_calc={self.all_sources_ticket()},
        )
        self.estimated_centroidal_state_output = self.DeclareVectorOutputPort(
            "estimated_centroidal_state",
            12,
            self._calc_centroidal_state,
            prerequisites_of_calc={self._estimate_cache.ticket()},
        )
        self.estimated_configuration_output = self.DeclareVectorOutputPort(
            "estimated_configuration",
            nq,
            self._calc_configuration,
            prerequisites_of_calc={self._estimate_cache.ticket()},
        )
        self.estimated_velocity_output = self.DeclareVectorOutputPort(
            "estimated_velocity",
            nv,
            self._calc_velocity,
            prerequisites_of_calc={self._estimate_cache.ticket()},
        )
        self.estimator_status_output = self.DeclareVectorOutputPort(
            "estimator_status",
            STATUS_SIZE,
            self._calc_status,
            prerequisites_of_calc={self._estimate_cache.ticket()},
        )

    @property
    def config(self) -> StateEstimatorConfig:
        return self._config

    @property
    def period(self) -> float:
        return self._period

    def kinematics(self) -> RobotKinematics:
        return self._kin

    # -- computation -----------------------------------------------------------------------
    def _read_inputs(self, context):
        joints = self.joint_positions_input.Eval(context)
        rates = self.joint_velocities_input.Eval(context)
        imu = self.imu_input.Eval(context)
        plan = self.contact_plan_input.Eval(context)
        anchor = self._anchor_points.arrays(getattr(plan, "contacts", None) or [])
        valid = anchor.finite and bool(anchor_kernels.inputs_finite(joints, rates, imu))
        return joints, rates, imu, anchor, valid

    def _horizon(self, context) -> float:
        if self.prediction_horizon_input is None:
            return 0.0
        h = float(self.prediction_horizon_input.Eval(context)[0])
        return min(h, self._config.max_prediction) if h > 0.0 else 0.0  # NaN -> 0

    def _estimate(self, x_state, joints, rates, imu, anchor, horizon=0.0) -> BaseEstimate:
        """The estimate of `estimate_reference`, by the compiled steps of
        FloatingBaseEstimator.estimate_from_imu."""
        R_WI, b_g = ekf_orientation(x_state[: self._i_q] if x_state[self._i_init] > 0.5
                                    else ekf_reset_vector(imu[7:10], self._config.ekf))
        p_WB_last = x_state[self._i_q : self._i_q + 3]
        return self._base.estimate_from_imu(joints, rates, R_WI, b_g, imu[4:7], horizon,
                                            anchor, p_WB_last)

    def estimate_reference(self, x_state, joints, rates, imu, anchor,
                           horizon=0.0) -> BaseEstimate:
        """The estimate from the discrete state x_state and the inputs, with numpy and
        FloatingBaseEstimator.estimate (the specification of _estimate)."""
        kin = self._kin
        R_WI, b_g = ekf_orientation(x_state[: self._i_q] if x_state[self._i_init] > 0.5
                                    else ekf_reset_vector(imu[7:10], self._config.ekf))
        omega_I = imu[4:7] - b_g
        if horizon > 0.0:
            R_WI = R_WI @ exp_so3(omega_I * horizon)
            joints = joints + rates * horizon
        R_WB = R_WI @ kin.R_BI.T
        omega_B = kin.R_BI @ omega_I
        p_WB_last = x_state[self._i_q : self._i_q + 3]
        return self._base.estimate(joints, rates, R_WB, omega_B, anchor.points(), p_WB_last)

    def _held(self, x_state) -> BaseEstimate:
        return BaseEstimate(
            q=x_state[self._i_q : self._i_v].copy(),
            v=x_state[self._i_v : self._i_x].copy(),
            x=x_state[self._i_x : self._i_count].copy(),
        )

    def _calc_estimate(self, context, value) -> None:
        x_state = context.get_discrete_state(self._state).get_value()
        joints, rates, imu, anchor, valid = self._read_inputs(context)
        if valid:
            estimate = self._estimate(x_state, joints, rates, imu, anchor,
                                      self._horizon(context))
        else:
            estimate = self._held(x_state)
        value.set_value((estimate, not valid))

    def _update(self, context, discrete_state) -> None:
        # discrete_state holds the current state on entry: updated in place (a C view).
        x_state = discrete_state.get_mutable_vector(self._state).get_mutable_value()
        # The estimate the outputs show at this tick (from the EKF state before this step),
        # usually already cached since downstream stages evaluated it; it also says whether
        # the inputs were valid, so they are read and checked once per tick.
        estimate, held = self._estimate_cache.Eval(context)
        if held:
            x_state[self._i_count] += 1.0
            return
        dt = self._step(context, x_state)
        if dt is not None:  # a new sample: fuse it
            imu = self.imu_input.Eval(context)
            if x_state[self._i_init] > 0.5:
                static = context.get_time() < self._config.ekf.static_time
                ekf_step_into(  # in place on the state's EKF block (a C view of the copy)
                    x_state[: self._i_q], imu[4:7], imu[7:10], dt, self._config.ekf,
                    self._config.ekf.static_accel_noise if static else None)
            else:
                x_state[: self._i_q] = ekf_reset_vector(imu[7:10], self._config.ekf)
                x_state[self._i_init] = 1.0
        x_state[self._i_q : self._i_v] = estimate.q
        x_state[self._i_v : self._i_x] = estimate.v
        x_state[self._i_x : self._i_count] = estimate.x

    def _step(self, context, x_state) -> float | None:
        """EKF prediction step [s] for this tick: one period, or with robot timestamps the
        robot time since the last sample used (robot_clock.robot_time_step, at most _MAX_DT;
        that sample's time is recorded in x_state); None when the sample was used already."""
        if self.measurement_time_input is None:
            return self._period
        dt, x_state[self._i_time] = robot_time_step(
            float(self.measurement_time_input.Eval(context)[0]), x_state[self._i_time],
            self._period, _MAX_DT)
        return dt if dt > 0.0 else None

    # -- outputs ---------------------------------------------------------------------------
    def _calc_centroidal_state(self, context, output: BasicVector) -> None:
        estimate, _ = self._estimate_cache.Eval(context)
        output.SetFromVector(estimate.x)

    def _calc_configuration(self, context, output: BasicVector) -> None:
        estimate, _ = self._estimate_cache.Eval(context)
        output.SetFromVector(estimate.q)

    def _calc_velocity(self, context, output: BasicVector) -> None:
        estimate, _ = self._estimate_cache.Eval(context)
        output.SetFromVector(estimate.v)

    def _calc_status(self, context, output: BasicVector) -> None:
        _, held = self._estimate_cache.Eval(context)
        x_state = context.get_discrete_state(self._state).get_value()
        output.SetFromVector([float(held), x_state[self._i_count], x_state[self._i_init]])
