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
from mcc_drake.control.so3 import cross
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
    gyro and specific force averaged over the last `samples` physics steps (the current state
    and the samples - 1 before it), as MujocoRobot's period-mean IMU.

    Every time_step an update stores the sample of the state x(t); the specific force of a
    sample is R_WI^T ((v_WI(t) - v_WI(t - h)) / h - g_W), a backward difference of the IMU
    point's velocity, so the mean over a period is the mean acceleration of that period."""

    def __init__(self, plant, *, time_step: float, period: float, samples: int, seed: int,
                 gyro_bias: np.ndarray, gyro_noise_std: float, accel_noise_std: float):
        super().__init__()
        self._h, self._period, self._n, self._seed = time_step, period, samples, seed
        self._bias = np.asarray(gyro_bias, float)
        self._gyro_std, self._accel_std = gyro_noise_std, accel_noise_std
        self._imu_body = plant.GetBodyByName(jvrc1.IMU_GYRO_FRAME).index()
        self._g_W = np.asarray(plant.gravity_field().gravity_vector())
        self.body_poses_input = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self.body_velocities_input = self.DeclareAbstractInputPort(
            "body_spatial_velocities", plant.get_body_spatial_velocities_output_port().Allocate())
        # [number of stored samples, samples - 1 stored samples (6 each), previous v_WI (3)]
        self._state = self.DeclareDiscreteState(np.zeros(1 + 6 * (samples - 1) + 3))
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._store)
        self.imu_output = self.DeclareVectorOutputPort("imu", 10, self._calc_imu)

    def _sample(self, context, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        X_WI = self.body_poses_input.Eval(context)[self._imu_body]
        V_WI = self.body_velocities_input.Eval(context)[self._imu_body]
        R_WI = X_WI.rotation().matrix()
        v_W = V_WI.translational()
        a_W = (v_W - x[-3:]) / self._h if x[0] > 0 else np.zeros(3)
        sample = np.concatenate([R_WI.T @ V_WI.rotational(), R_WI.T @ (a_W - self._g_W)])
        return sample, v_W, R_WI

    def _store(self, context, state) -> None:
        x = context.get_discrete_state(self._state).value()
        sample, v_W, _ = self._sample(context, x)
        k = self._n - 1
        buffer = x[1:1 + 6 * k].reshape(k, 6)
        if k > 0:
            buffer = np.vstack([buffer[1:], sample])
        new = np.concatenate([[min(x[0] + 1, k if k > 0 else 1)], buffer.ravel(), v_W])
        state.get_mutable_vector(self._state).SetFromVector(new)

    def _calc_imu(self, context, out) -> None:
        x = context.get_discrete_state(self._state).value()
        sample, _, R_WI = self._sample(context, x)
        k = int(min(x[0], self._n - 1))
        stored = x[1:1 + 6 * (self._n - 1)].reshape(self._n - 1, 6)[self._n - 1 - k:]
        mean = (stored.sum(axis=0) + sample) / (k + 1)
        rng = np.random.default_rng([self._seed, round(context.get_time() / self._period), 2])
        mean[:3] += self._bias + rng.normal(0.0, self._gyro_std, 3)
        mean[3:] += rng.normal(0.0, self._accel_std, 3)
        out.SetFromVector(np.concatenate([conventions.matrix_to_quat_wxyz(R_WI), mean]))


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
        poses = self.body_poses_input.Eval(context)

        def body_pose(name):
            X = poses[self._bodies[name]]
            return X.rotation().matrix(), X.translation()

        result = []
        for name, F_Bo_W in active_wrenches(self._forces, context.get_time(), body_pose).items():
            force = ExternallyAppliedSpatialForce()
            force.body_index = self._bodies[name]
            force.p_BoBq_B = np.zeros(3)
            force.F_Bq_W = SpatialForce(F_Bo_W[:3], F_Bo_W[3:])
            result.append(force)
        out.set_value(result)


def shift_wrench(F_P_W: np.ndarray, p_P: np.ndarray, p_Q: np.ndarray) -> np.ndarray:
    """[M about P; f] (6,) re-expressed about Q: M_Q = M_P + (p_P - p_Q) x f."""
    return np.concatenate([F_P_W[:3] + cross(p_P - p_Q, F_P_W[3:]), F_P_W[3:]])
