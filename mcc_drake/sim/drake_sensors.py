"""The small LeafSystems inside DrakeRobot (sim/drake_robot.py): command hold, period-mean IMU,
pushes, and the read-out of every other robot-side port from the plant.

Sampling (the same instants as MujocoRobot, see drake_robot.py): the controller's stages read
their inputs in their 5 ms update events only, when the plant holds x(t_k); the outputs here
are functions of the plant state at the time they are evaluated, with noise seeded by the
control tick round(t / period), so a Context replays identically.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import BasicVector, LeafSystem

from mcc_drake import conventions
from mcc_drake.control.so3 import cross, exp_so3, log_so3
from mcc_drake.errors import ConfigError
from mcc_drake.models import jvrc1
from mcc_drake.sim.disturbance import ExternalForce, active_wrenches


class CommandHold(LeafSystem):
    """Samples `joint_position_command` (32,) every `period` at `offset` and outputs the PD
    desired state [q_d (32), v_d = 0 (32)]. With offset = period - time_step, the plant steps
    t_k .. t_k + period - time_step all use the command the controller held at t_k, exactly
    as MujocoRobot applies it. Unconnected input: hold `q_hold`."""

    def __init__(self, q_hold: np.ndarray, period: float, offset: float):
        super().__init__()
        self._q_hold = np.asarray(q_hold, float).copy()
        self.command_input = self.DeclareVectorInputPort("joint_position_command", 32)
        self._held = self.DeclareDiscreteState(self._q_hold)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._sample)
        self.desired_state_output = self.DeclareVectorOutputPort(
            "desired_state", 64, self._calc_desired_state,
            prerequisites_of_calc={self.discrete_state_ticket(self._held)})

    def _sample(self, context, state) -> None:
        if self.command_input.HasValue(context):
            state.get_mutable_vector(self._held).SetFromVector(self.command_input.Eval(context))

    def _calc_desired_state(self, context, out) -> None:
        q_d = context.get_discrete_state(self._held).value()
        out.SetFromVector(np.concatenate([q_d, np.zeros(32)]))


class PeriodMeanImu(LeafSystem):
    """`imu` (10,): [quat_WI wxyz, gyro (3) [rad/s] in I, specific force (3) [m/s^2] in I],
    the period means of a delta-angle / delta-velocity IMU, from the IMU frame's motion over
    the last control period [t_k - T, t_k]:

        gyro = log(R_WI(t_k - T)^T R_WI(t_k)) / T,
        specific force = R_WI_mid^T ((v_WI(t_k) - v_WI(t_k - T)) / T - g_W),

    R_WI_mid the rotation half way. MujocoRobot averages the five 1 ms samples of the states
    t_k - 4 h .. t_k: the same means to first order (the window is centred 0.5 ms earlier).
    One update per period stores the sample of x(t_k), so the IMU costs nothing at the
    1 ms plant steps (a per-step Python update costs ~0.15 ms a step)."""

    _SAMPLE = 8  # [t, quat_WI wxyz (4), v_WI (3)]

    def __init__(self, plant, robot, *, period: float, seed: int, gyro_bias: np.ndarray,
                 gyro_noise_std: float, accel_noise_std: float):
        """plant, robot: the finalized plant and the robot's model instance (the IMU frame
        is welded to the floating base, so its motion follows from the base state)."""
        super().__init__()
        self._period, self._seed = period, seed
        self._bias = np.asarray(gyro_bias, float)
        self._gyro_std, self._accel_std = gyro_noise_std, accel_noise_std
        self._g_W = np.asarray(plant.gravity_field().gravity_vector())
        base = plant.GetBodyByName(jvrc1.BASE_LINK, robot)
        imu = plant.GetBodyByName(jvrc1.IMU_GYRO_FRAME, robot)
        X_BI = plant.CalcRelativeTransform(plant.CreateDefaultContext(), base.body_frame(),
                                           imu.body_frame())
        self._R_BI, self._p_BI = X_BI.rotation().matrix(), X_BI.translation()
        self._nq = plant.num_positions(robot)
        # Drake floating base: q = [quat wxyz, p_WB], v = [w_WB_W, v_WB_W], first in the
        # robot's state.
        self.state_input = self.DeclareVectorInputPort(
            "robot_state", plant.num_multibody_states(robot))
        # the two latest stored samples [older, newer], time -1 = none yet
        empty = np.concatenate([[-1.0], [1.0, 0.0, 0.0, 0.0], np.zeros(3)])
        self._state = self.DeclareDiscreteState(np.tile(empty, 2))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._store)
        self.imu_output = self.DeclareVectorOutputPort(
            "imu", 10, self._calc_imu,
            prerequisites_of_calc={self.state_input.ticket(),
                                   self.discrete_state_ticket(self._state)})

    def _now(self, context) -> tuple[np.ndarray, np.ndarray]:
        """(R_WI (3,3), v_WI (3,)) of the current plant state."""
        xs = self.state_input.Eval(context)
        R_WB = conventions.quat_wxyz_to_matrix(xs[:4])
        w_W, v_WB = xs[self._nq:self._nq + 3], xs[self._nq + 3:self._nq + 6]
        return R_WB @ self._R_BI, v_WB + cross(w_W, R_WB @ self._p_BI)

    def _store(self, context, state) -> None:
        x = context.get_discrete_state(self._state).value()
        R_WI, v_W = self._now(context)
        sample = np.concatenate([[context.get_time()], conventions.matrix_to_quat_wxyz(R_WI),
                                 v_W])
        state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([x[self._SAMPLE:], sample]))

    def _calc_imu(self, context, out) -> None:
        x = context.get_discrete_state(self._state).value()
        t = context.get_time()
        R_WI, v_W = self._now(context)
        newer, older = x[self._SAMPLE:], x[:self._SAMPLE]
        ref = newer if newer[0] < t - 0.5 * self._period else older  # the sample before t
        if 0.0 <= ref[0] < t:
            dt = t - ref[0]
            R_ref = conventions.quat_wxyz_to_matrix(ref[1:5])
            delta = log_so3(R_ref.T @ R_WI)
            R_mid = R_ref @ exp_so3(0.5 * delta)
            gyro = delta / dt
            specific = R_mid.T @ ((v_W - ref[5:8]) / dt - self._g_W)
        else:  # no earlier sample (t = 0): at rest
            gyro, specific = np.zeros(3), R_WI.T @ -self._g_W
        rng = np.random.default_rng([self._seed, round(t / self._period), 2])
        gyro = gyro + self._bias + rng.normal(0.0, self._gyro_std, 3)
        specific = specific + rng.normal(0.0, self._accel_std, 3)
        out.SetFromVector(np.concatenate([conventions.matrix_to_quat_wxyz(R_WI), gyro,
                                          specific]))


class PlantPushes(LeafSystem):
    """The scheduled ExternalForce list as ExternallyAppliedSpatialForce on the plant (the
    force of the step starting at t is the one active at t, as in MuJoCo). A numeric
    parameter `enabled` (1.0) lets a settling run switch them off."""

    def __init__(self, plant, forces: list[ExternalForce]):
        super().__init__()
        self._forces = list(forces)
        self._bodies = {}
        for push in self._forces:
            if not plant.HasBodyNamed(push.body):
                raise ConfigError(f"ExternalForce.body '{push.body}' is not a body of the plant")
            self._bodies[push.body] = plant.GetBodyByName(push.body).index()
        self.body_poses_input = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._enabled = self.DeclareNumericParameter(BasicVector([1.0]))
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc)

    def set_enabled(self, context, enabled: bool) -> None:
        context.get_mutable_numeric_parameter(self._enabled).SetAtIndex(0, float(enabled))

    def _calc(self, context, out) -> None:
        if context.get_numeric_parameter(self._enabled).GetAtIndex(0) < 0.5:
            out.set_value([])
            return
        t = context.get_time()
        if not any(push.is_active(t) for push in self._forces):
            out.set_value([])
            return
        poses = self.body_poses_input.Eval(context)

        def body_pose(name):
            X = poses[self._bodies[name]]
            return X.rotation().matrix(), X.translation()

        result = []
        for name, F_Bo_W in active_wrenches(self._forces, t, body_pose).items():
            force = ExternallyAppliedSpatialForce()
            force.body_index = self._bodies[name]
            force.p_BoBq_B = np.zeros(3)
            force.F_Bq_W = SpatialForce(F_Bo_W[:3], F_Bo_W[3:])
            result.append(force)
        out.set_value(result)


def shift_wrench(F_P_W: np.ndarray, p_P: np.ndarray, p_Q: np.ndarray) -> np.ndarray:
    """[M about P; f] (6,) re-expressed about Q: M_Q = M_P + (p_P - p_Q) x f."""
    return np.concatenate([F_P_W[:3] + cross(p_P - p_Q, F_P_W[3:]), F_P_W[3:]])
