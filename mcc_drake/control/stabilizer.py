"""Centroidal stabilization (Murooka et al., RA-L 2024, eq. 5-6).

The MPC plans a centroidal state x^d and contact forces lambda^mpc; the stabilizer adds a PD
feedback on the centroidal error to the planned resultant wrench:

    dw  = [ P_A log(R^d R^a^T) + D_A (omega^d - omega^a) ;      (moment, N m)
            P_L (c^d - c^a)    + D_L (v^d - v^a) ]               (force, N)
    w^d = w(lambda^mpc, c^d) + dw                                 (eq. 6)

The paper writes the wrench [force; moment]; this project uses Drake's [moment; force].

Centroidal states are x = [c (3) [m], alpha = rpy (3) [rad], v (3) [m/s], omega (3) [rad/s]],
everything in the world frame (omega too, as in the MPC's Newton-Euler model). The orientation
error is computed on SO(3) from the rotation matrices R = rpy_to_matrix(alpha), never by
subtracting Euler angles: rpy differences are wrong for large rotations and near the pitch
singularity, and log(R^d R^a^T) is the world-frame rotation vector taking R^a to R^d, which
matches the world-frame moment it drives.
"""

from dataclasses import dataclass, field

import numpy as np

from mcc_drake.control.so3 import log_so3, rpy_to_matrix
from mcc_drake.errors import ConfigError, SensorError

CENTROIDAL_STATE_SIZE = 12
ORIENTATION_REFERENCES = ("commanded", "planned")


def _check_gain(name: str, value: list[float]) -> None:
    gain = np.asarray(value, dtype=float)
    if gain.shape != (3,) or not np.isfinite(gain).all() or (gain < 0.0).any():
        raise ConfigError(f"StabilizerConfig.{name} must be 3 finite values >= 0, got {value!r}")


@dataclass
class StabilizerConfig:
    """Gains of eq. 5 (diagonals, Table I defaults) and the measured-velocity filter."""

    # P_L, CoM position gain diag(x, y, z) [N/m].
    position_gain: list[float] = field(default_factory=lambda: [750.0, 750.0, 10000.0])
    # D_L, CoM velocity gain diag(x, y, z) [N s/m].
    velocity_gain: list[float] = field(default_factory=lambda: [150.0, 150.0, 150.0])
    # P_A, base orientation gain diag(x, y, z) [N m/rad], on the world-frame rotation vector.
    orientation_gain: list[float] = field(default_factory=lambda: [750.0, 750.0, 750.0])
    # D_A, base angular velocity gain diag(x, y, z) [N m s/rad].
    angular_velocity_gain: list[float] = field(default_factory=lambda: [150.0, 150.0, 150.0])
    # Low-pass the measured v and omega before the D terms (the reference does).
    filter_velocity: bool = True
    # First-order filter time constant [s], > 0 when filter_velocity.
    velocity_filter_time_constant: float = 0.1
    # Reference of the angular feedback (P_A, D_A): "commanded", the base orientation and
    # angular velocity of the IK's commanded configuration q^c; "planned", the MPC's (eq. 5
    # as written). See `angular_reference`.
    orientation_reference: str = "commanded"

    def __post_init__(self) -> None:
        for name in ("position_gain", "velocity_gain", "orientation_gain",
                     "angular_velocity_gain"):
            _check_gain(name, getattr(self, name))
        if self.orientation_reference not in ORIENTATION_REFERENCES:
            raise ConfigError(
                f"StabilizerConfig.orientation_reference = {self.orientation_reference!r}: "
                f"one of {', '.join(ORIENTATION_REFERENCES)}"
            )
        tau = self.velocity_filter_time_constant
        if not np.isfinite(tau) or tau < 0.0 or (self.filter_velocity and tau == 0.0):
            raise ConfigError(
                "StabilizerConfig.velocity_filter_time_constant must be finite and > 0 [s] "
                f"(>= 0 when filter_velocity is false), got {tau!r}"
            )


def _check_state(name: str, x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (CENTROIDAL_STATE_SIZE,) or not np.isfinite(x).all():
        raise SensorError(f"{name} must be a finite centroidal state (12,), got {x!r}")
    return x


def stabilizing_wrench_delta(
    config: StabilizerConfig, x_des: np.ndarray, x_act: np.ndarray
) -> np.ndarray:
    """dw of eq. 5, [moment (3) [N m]; force (3) [N]] in the world frame.

    x_des, x_act: centroidal states (12,) [c, rpy, v, omega], world frame.
    """
    x_des = _check_state("x_des", x_des)
    x_act = _check_state("x_act", x_act)
    c_d, rpy_d, v_d, omega_d = x_des[0:3], x_des[3:6], x_des[6:9], x_des[9:12]
    c_a, rpy_a, v_a, omega_a = x_act[0:3], x_act[3:6], x_act[6:9], x_act[9:12]
    R_d = rpy_to_matrix(rpy_d)
    R_a = rpy_to_matrix(rpy_a)
    moment = np.asarray(config.orientation_gain) * log_so3(R_d @ R_a.T) + np.asarray(
        config.angular_velocity_gain
    ) * (omega_d - omega_a)
    force = np.asarray(config.position_gain) * (c_d - c_a) + np.asarray(config.velocity_gain) * (
        v_d - v_a
    )
    return np.concatenate([moment, force])


def stabilizing_wrench(
    config: StabilizerConfig, x_des: np.ndarray, x_act: np.ndarray, w_mpc: np.ndarray
) -> np.ndarray:
    """w^d of eq. 6, [moment about c^d [N m]; force [N]] in the world frame.

    w_mpc (6,): the MPC's resultant wrench w(lambda^mpc, c^d), [moment about c^d; force].
    """
    w_mpc = np.asarray(w_mpc, dtype=float)
    if w_mpc.shape != (6,) or not np.isfinite(w_mpc).all():
        raise SensorError(f"w_mpc must be a finite wrench (6,), got {w_mpc!r}")
    return w_mpc + stabilizing_wrench_delta(config, x_des, x_act)


def angular_reference(x_des: np.ndarray, commanded_base: np.ndarray) -> np.ndarray:
    """x^d (12,) with its orientation and angular velocity replaced by the commanded base's,
    commanded_base (6,) = [rpy [rad], omega_W [rad/s]] of the IK's q^c (the reference of the
    angular feedback with orientation_reference "commanded").

    Why: the MPC's single rigid body stands for the whole robot, its orientation for the
    base's. The whole-body IK may turn the base away from it to reach a limb target (it
    trades its base-orientation task against the limb's), and the position servos then hold
    that turn: it is a posture, not a disturbance, and no contact moment removes it. A moment
    asked to undo it only moves the CoP, and what the body's angular momentum does not absorb
    of it accelerates the CoM sideways (m h c'' = L' - (p_cop - c) x f, CoM height h).
    Measured on knee-contact (5 ms, plain MuJoCo): to lift the swing knee the IK rolls the
    base 1.7 deg (a hip hike); fed back against the MPC's level base, the angular terms asked
    -9 N m at the swing's start (CoP 22 mm to the stance foot's outer side while the swing's
    L' needs it inside) and up to -22 N m later; the CoM drifted 36 mm to the swing side and
    the stance CoP reached 47 mm of the 50 mm half-width (the foot rolled 1.1 deg on its inner
    edge). Against the commanded base the feedback acts on what the servos and contacts did
    not realize (a body rolling about a foot edge, joints deflecting, a push): drift 14 mm
    (what is left is the IK's own CoM error, ~12 mm, where the knee's target pulls the body),
    CoP within +-29 mm (with the commanded rate low-passed as the measured one is: the
    CentroidalStabilizerSystem does that). The CoM feedback keeps the MPC's plan."""
    x = np.array(x_des, dtype=float)
    b = np.asarray(commanded_base, dtype=float)
    if b.shape != (6,) or not np.isfinite(b).all():
        raise SensorError(f"commanded base state must be finite (6,), got {commanded_base!r}")
    x[3:6] = b[:3]
    x[9:12] = b[3:]
    return x


def filter_velocity(
    filtered: np.ndarray, measured: np.ndarray, dt: float, time_constant: float
) -> np.ndarray:
    """One step of the first-order low-pass y += a (u - y), a = dt / (dt + tau) (backward Euler).

    Stable and non-overshooting for every dt > 0; a = 1 (no filtering) when tau == 0.
    """
    a = dt / (dt + time_constant) if dt + time_constant > 0.0 else 1.0
    return filtered + a * (np.asarray(measured, dtype=float) - filtered)


def filter_update(
    state: np.ndarray, measured: np.ndarray, commanded_omega: np.ndarray | None, dt: float,
    time_constant: float,
) -> np.ndarray:
    """The stabilizer's filter state after one tick: state (7,) [v (3) [m/s], omega (3)
    [rad/s], initialized] or (11,) with [commanded omega_W (3) [rad/s], initialized]; each
    finite input (measured [v; omega] (6,), commanded_omega (3,)) takes one filter_velocity
    step (an uninitialized filter takes the sample), a non-finite one keeps its last value."""
    x = np.array(state, dtype=float)
    measured = np.asarray(measured, dtype=float)
    if np.isfinite(measured).all():
        x[:6] = measured if x[6] < 0.5 else filter_velocity(x[:6], measured, dt, time_constant)
        x[6] = 1.0
    if x.size > 7 and commanded_omega is not None:
        w = np.asarray(commanded_omega, dtype=float)
        if np.isfinite(w).all():
            x[7:10] = w if x[10] < 0.5 else filter_velocity(x[7:10], w, dt, time_constant)
            x[10] = 1.0
    return x


def desired_wrench(
    config: StabilizerConfig, x_des: np.ndarray, x_act: np.ndarray, w_mpc: np.ndarray,
    commanded_base: np.ndarray | None = None, external_force: np.ndarray | None = None,
    filtered: np.ndarray | None = None,
) -> np.ndarray:
    """The CentroidalStabilizerSystem's output w^d (6,) [moment about c^d; force]: eq. 5-6
    with the measured rate replaced by the filter's (filtered = filter_update's state of the
    tick, None: unfiltered), the angular reference the commanded base (`angular_reference`,
    its rate filtered too when the state holds it), minus [0; F] for a finite external force
    F (3,). A finite input takes the filtered value; SensorError names a non-finite one."""
    x_act = np.array(x_act, dtype=float)
    if filtered is not None and np.isfinite(x_act[6:]).all():
        x_act[6:] = filtered[:6]
    if commanded_base is not None:
        base = np.array(commanded_base, dtype=float)
        if filtered is not None and filtered.size > 7 and np.isfinite(base[3:]).all():
            base[3:] = filtered[7:10]
        x_des = angular_reference(x_des, base)
    out = stabilizing_wrench(config, x_des, x_act, w_mpc)
    if external_force is not None and np.isfinite(external_force).all():
        out[3:] -= external_force
    return out
