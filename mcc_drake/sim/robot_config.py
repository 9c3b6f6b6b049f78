"""Settings both simulated robots share: the joint and IMU sensor imperfections
(SensorNoiseConfig) and the stepping, seed, settling and pushes (SimRobotConfig, the base of
MujocoRobotConfig and DrakeRobotConfig, which add their tactile sheets and contact model)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mcc_drake.errors import ConfigError
from mcc_drake.sim.disturbance import ExternalForce

_STDS = ("joint_position_noise_std", "joint_velocity_noise_std", "gyro_noise_std",
         "gyro_bias_std", "accel_noise_std")


@dataclass
class SensorNoiseConfig:
    """Joint encoder and IMU imperfections of a simulated robot (the tactile sheets have their
    own sensor model)."""

    # Standard deviation of the joint encoder noise [rad], >= 0.
    joint_position_noise_std: float = 0.0
    # Standard deviation of the joint velocity noise [rad/s], >= 0.
    joint_velocity_noise_std: float = 0.0
    # Standard deviation of the gyro white noise [rad/s], >= 0.
    gyro_noise_std: float = 0.0
    # Constant gyro bias [rad/s] (3,) in the IMU frame, added to a random one ...
    gyro_bias: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    # ... drawn once from the seed with this standard deviation per axis [rad/s], >= 0.
    gyro_bias_std: float = 0.0
    # Standard deviation of the accelerometer white noise [m/s^2], >= 0.
    accel_noise_std: float = 0.0

    def __post_init__(self) -> None:
        for name in _STDS:
            if not getattr(self, name) >= 0.0:
                raise ConfigError(f"SensorNoiseConfig.{name} = {getattr(self, name)}: must be >= 0")
        if np.asarray(self.gyro_bias).shape != (3,):
            raise ConfigError(f"SensorNoiseConfig.gyro_bias = {self.gyro_bias}: must be 3 numbers")

    def drawn_gyro_bias(self, seed: int) -> np.ndarray:
        """The run's gyro bias (3,) [rad/s]: gyro_bias + N(0, gyro_bias_std) per axis, drawn
        from the robot's seed (the same draw on both backends)."""
        rng = np.random.default_rng([seed, 0x6B1A5])
        return np.asarray(self.gyro_bias, float) + rng.normal(0.0, self.gyro_bias_std, 3)


@dataclass
class SimRobotConfig:
    """Stepping and sensor imperfections of a simulated robot (either backend)."""

    # Controller period [s]: one update applies one command, > 0, a multiple of time_step.
    control_period: float = 0.005
    # Physics step [s], > 0.
    time_step: float = 0.001
    # Seed of every random draw (sensor noise, gyro bias, tactile noise).
    seed: int = 0
    # Joint encoder and IMU noise and bias.
    sensors: SensorNoiseConfig = field(default_factory=SensorNoiseConfig)
    # Time the robot settles in its initial posture before t = 0 [s], >= 0.
    settle_time: float = 0.5
    # Timed external forces (pushes) on any body of the model.
    disturbances: list[ExternalForce] = field(default_factory=list)

    def __post_init__(self) -> None:
        owner = type(self).__name__
        if not self.time_step > 0.0:
            raise ConfigError(f"{owner}.time_step = {self.time_step}: must be > 0 [s]")
        ratio = self.control_period / self.time_step
        if not (self.control_period > 0.0 and ratio >= 1.0 and abs(ratio - round(ratio)) < 1e-6):
            raise ConfigError(f"{owner}.control_period = {self.control_period}: must be a "
                              f"positive multiple of time_step = {self.time_step} [s]")
        if not self.settle_time >= 0.0:
            raise ConfigError(f"{owner}.settle_time = {self.settle_time}: must be >= 0 [s]")

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period / self.time_step)
