"""State estimation of the floating base (paper III-D, METHOD.md §4).

1. `ImuOrientationEkf`: error-state EKF on SO(3) x R^3 (IMU orientation R_WI, gyro bias b_g).
   Predict with the bias-corrected gyro, update with the accelerometer taken as a measurement
   of the gravity direction in the IMU frame. Only roll and pitch are observable from gravity:
   yaw (rotation about world z) is open-loop integration of the gyro and drifts with the
   part of the bias along the vertical; the EKF says so through its growing yaw covariance.
2. The anchor point: the weighted average of the planned contact points (`AnchorPoint`: one
   per planned contact, the centroid of its planned polygon). Its kinematic counterpart is the
   same weighted average of the same points carried by the robot's limbs at the current joint
   angles. Both averages are computed here with ONE set of weights (a contact's
   `anchor_weight` if it has one, i.e. weight x planned force, else its ramp `weight`): the
   plan's own `anchor_W` is not used, because pairing it with a kinematic anchor of other
   weights would shift the base by the difference of the two weightings of the contact
   positions (decimetres with a foot and an elbow on a wall), while with the same weights the
   placement is exact whenever the limbs are where they were planned.
3. `FloatingBaseEstimator`: measured joint angles + estimated base orientation -> base position
   such that the kinematic anchor coincides with the planned one; base linear velocity such
   that the anchor does not move (contacts hold); CoM and its velocity from the model.
See https://scaron.info/robotics/floating-base-estimation.html.
"""

from dataclasses import dataclass

import numpy as np

from mcc_drake.control import anchor_kernels, ekf_kernels
from mcc_drake.control.kinematics import RobotKinematics
from mcc_drake.control.so3 import exp_so3, matrix_to_rpy, skew
from mcc_drake.errors import ConfigError

GRAVITY = ekf_kernels.GRAVITY
E_Z = np.array([0.0, 0.0, 1.0])


@dataclass
class ImuEkfConfig:
    """Noise model of the IMU orientation EKF."""

    # Gyro white-noise density [rad/s/sqrt(Hz)].
    gyro_noise_density: float = 0.002
    # Gyro bias random walk [rad/s^2/sqrt(Hz)].
    gyro_bias_random_walk: float = 1e-5
    # Accelerometer noise, including the robot's own accelerations [m/s^2]. A humanoid's
    # pelvis accelerates by 1-2 m/s^2 when it shifts its weight: trusting the accelerometer
    # more tilts the estimate the wrong way in every weight shift (seen in closed loop).
    accel_noise: float = 30.0
    # Skip the gravity update when | |a| - g | exceeds this [m/s^2] (the robot is accelerating).
    accel_magnitude_gate: float = 3.0
    # While the robot is known to stand still with no controller acting (the first
    # static_time seconds, e.g. a standing calibration before the controller is enabled),
    # the accelerometer is trusted with this noise [m/s^2] so that tilt and gyro bias
    # converge fast. 0 disables it: with a controller reacting to the estimate, a trusted
    # accelerometer turns every small sway into a tilt error that the controller amplifies.
    static_accel_noise: float = 0.1
    static_time: float = 0.0
    # Initial orientation standard deviation (roll, pitch and yaw) [rad].
    initial_orientation_std: float = 0.005
    # Initial gyro-bias standard deviation [rad/s].
    initial_bias_std: float = 0.01

    def __post_init__(self) -> None:
        if not (np.isfinite(self.static_time) and self.static_time >= 0.0):
            raise ConfigError(f"ImuEkfConfig.static_time = {self.static_time!r}: must be >= 0")
        for name in (
            "gyro_noise_density",
            "gyro_bias_random_walk",
            "accel_noise",
            "accel_magnitude_gate",
            "static_accel_noise",
            "initial_orientation_std",
            "initial_bias_std",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ConfigError(f"ImuEkfConfig.{name} = {value!r}: must be finite and > 0")


def tilt_from_accel(accel_I: np.ndarray, yaw: float = 0.0) -> np.ndarray:
    """R_WI whose gravity direction matches the specific force accel_I (3,), with this yaw."""
    a = np.asarray(accel_I, float)
    norm = float(np.linalg.norm(a))
    if abs(norm - GRAVITY) > 0.2 * GRAVITY:
        # Not a gravity reading (the robot is accelerating): start level, let the EKF converge.
        return exp_so3(np.array([0.0, 0.0, yaw]))
    z_I = a / norm  # world z axis in the IMU frame
    roll = np.arctan2(z_I[1], z_I[2])
    pitch = np.arctan2(-z_I[0], np.hypot(z_I[1], z_I[2]))
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    R_tilt = np.array([[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]])
    return exp_so3(np.array([0.0, 0.0, yaw])) @ R_tilt


class ImuOrientationEkf:
    """Error-state EKF of the IMU orientation R_WI and gyro bias b_g [rad/s].

    Error: R_WI = R_hat exp([d_theta]x) (local, IMU frame), b_g = b_hat + d_b; P (6, 6) is the
    covariance of [d_theta, d_b]. The state packs into a flat vector (`to_vector`, 48 values:
    R_WI row-major 9, b_g 3, P 36) so that a System can keep it in its Context.
    """

    VECTOR_SIZE = 48

    def __init__(self, config: ImuEkfConfig | None = None) -> None:
        self.config = config or ImuEkfConfig()
        self.R_WI = np.eye(3)
        self.gyro_bias = np.zeros(3)
        self.P = self.initial_covariance()

    def initial_covariance(self) -> np.ndarray:
        c = self.config
        return np.diag([c.initial_orientation_std**2] * 3 + [c.initial_bias_std**2] * 3)

    def reset(self, R_WI: np.ndarray, gyro_bias: np.ndarray | None = None) -> None:
        self.R_WI = np.array(R_WI, dtype=float, order="C")
        self.gyro_bias = np.zeros(3) if gyro_bias is None else np.array(gyro_bias, float)
        self.P = self.initial_covariance()

    def to_vector(self) -> np.ndarray:
        return np.concatenate((self.R_WI.ravel(), self.gyro_bias, self.P.ravel()))

    def load_vector(self, x: np.ndarray) -> None:
        self.R_WI = np.array(x[:9]).reshape(3, 3)
        self.gyro_bias = np.array(x[9:12])
        self.P = np.array(x[12:48]).reshape(6, 6)

    def angular_velocity_I(self, gyro_I: np.ndarray) -> np.ndarray:
        """Bias-corrected angular velocity omega_I (3,) [rad/s] in the IMU frame."""
        return np.asarray(gyro_I, float) - self.gyro_bias

    def predict(self, gyro_I: np.ndarray, dt: float) -> None:
        """Propagate over dt [s] with the gyro reading gyro_I (3,) [rad/s], IMU frame.

        Error dynamics: d_theta' = -[omega]x d_theta - d_b - n_g,  d_b' = n_b, i.e.
        F = [[exp(omega dt)^T, -dt I], [0, I]], P' = F P F^T + Q (compiled: ekf_kernels)."""
        c = self.config
        ekf_kernels.predict(self.R_WI, self.gyro_bias, self.P, np.asarray(gyro_I, float),
                            float(dt), c.gyro_noise_density**2, c.gyro_bias_random_walk**2)

    def update(self, accel_I: np.ndarray, accel_noise: float | None = None) -> bool:
        """Gravity-direction update with the specific force accel_I (3,) [m/s^2], IMU frame.

        R^T e_z with R = R_hat exp(d_theta) is z_pred + [z_pred]x d_theta to first order, so
        H = [[z_pred]x, 0]; the Joseph form keeps P symmetric; one Newton step re-orthonormalizes
        R (compiled: ekf_kernels). accel_noise [m/s^2] overrides config.accel_noise (e.g. while
        the robot stands still). Returns False (no update) when the magnitude is too far from g
        to be gravity."""
        sigma = (self.config.accel_noise if accel_noise is None else accel_noise) / GRAVITY
        return bool(ekf_kernels.update(self.R_WI, self.gyro_bias, self.P,
                                       np.asarray(accel_I, float),
                                       float(self.config.accel_magnitude_gate), float(sigma)))


# -- the EKF as pure steps on its flat state (what a System keeps in its Context) ----------
def ekf_from_vector(x: np.ndarray, config: ImuEkfConfig) -> ImuOrientationEkf:
    """A fresh filter holding the flat state x (ImuOrientationEkf.VECTOR_SIZE,)."""
    ekf = ImuOrientationEkf(config)
    ekf.load_vector(x)
    return ekf


def ekf_reset_vector(accel_I: np.ndarray, config: ImuEkfConfig) -> np.ndarray:
    """The flat state of a filter started from the gravity direction of accel_I (3,)."""
    ekf = ImuOrientationEkf(config)
    ekf.reset(tilt_from_accel(accel_I))
    return ekf.to_vector()


def ekf_step(x: np.ndarray, gyro_I: np.ndarray, accel_I: np.ndarray, dt: float,
             config: ImuEkfConfig, accel_noise: float | None = None) -> np.ndarray:
    """One prediction over dt [s] and one gravity update: the new flat state (x unchanged).
    The compiled steps of ImuOrientationEkf.predict / update, as one call on a copy."""
    out = np.array(x[:ImuOrientationEkf.VECTOR_SIZE], dtype=float)
    ekf_step_into(out, gyro_I, accel_I, dt, config, accel_noise)
    return out


def ekf_step_into(x: np.ndarray, gyro_I: np.ndarray, accel_I: np.ndarray, dt: float,
                  config: ImuEkfConfig, accel_noise: float | None = None) -> None:
    """ekf_step in place on x (48,), a writeable C-contiguous float64 array (or view)."""
    sigma = (config.accel_noise if accel_noise is None else accel_noise) / GRAVITY
    ekf_kernels.step(x, np.ascontiguousarray(gyro_I, dtype=float),
                     np.ascontiguousarray(accel_I, dtype=float), float(dt),
                     config.gyro_noise_density**2, config.gyro_bias_random_walk**2,
                     float(config.accel_magnitude_gate), float(sigma))


def ekf_orientation(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R_WI (3, 3), gyro bias b_g (3,)) of the flat state x (views: do not modify)."""
    return x[:9].reshape(3, 3), x[9:12]


# -- anchor point ---------------------------------------------------------------------------
@dataclass(frozen=True)
class AnchorPoint:
    """One contact's share of the anchor: the planned point p_W (3,) [m] in the world, the same
    point p_C (3,) [m] fixed in the limb's contact frame, and its weight [-] (> 0)."""

    limb: str
    p_W: np.ndarray
    p_C: np.ndarray
    weight: float


def anchor_points(contacts) -> list[AnchorPoint]:
    """Per planned contact, the centroid of its planned polygon, in the world and in the limb's
    contact frame (through the planned pose X_WC), with the contact's anchor weight.

    `contacts`: PlannedContact-like objects (.limb, .constraint.vertices_W (k,3), .weight,
    optionally .anchor_weight and .X_WC (4,4)); without X_WC the polygon is taken as centred
    on the frame origin. Contacts of zero weight are left out."""
    points = []
    for contact in contacts:
        weight = float(getattr(contact, "anchor_weight", contact.weight))
        if not weight > 0.0:
            continue
        p_W = np.asarray(contact.constraint.vertices_W, float).mean(axis=0)
        X_WC = getattr(contact, "X_WC", None)
        if X_WC is None:
            p_C = np.zeros(3)
        else:
            X_WC = np.asarray(X_WC, float)
            p_C = X_WC[:3, :3].T @ (p_W - X_WC[:3, 3])
        points.append(AnchorPoint(contact.limb, p_W, p_C, weight))
    return points


class AnchorPointCache:
    """`anchor_points` for a contact plan that is rebuilt every tick from the same constraint
    and pose objects (the motion's timeline, the region update's memo): the centroid of a
    contact's polygon and its point in the contact frame are computed once per (constraint,
    pose) pair and reused while both objects are the same ones (they are held by the cache, so
    their ids stay theirs). Each call returns (points, all points finite)."""

    MAX_SIZE = 64

    def __init__(self) -> None:
        self._memo: dict[tuple, tuple] = {}
        self._stacked: dict[tuple, tuple] = {}
        self._last: tuple = (None, None)  # (the contact list of the last call, its arrays)

    def __call__(self, contacts) -> tuple[list[AnchorPoint], bool]:
        points, finite = [], True
        for contact in contacts:
            weight = float(getattr(contact, "anchor_weight", contact.weight))
            if not weight > 0.0:
                continue
            constraint, X_WC = contact.constraint, getattr(contact, "X_WC", None)
            key = (contact.limb, id(constraint), id(X_WC))
            hit = self._memo.get(key)
            if hit is None or hit[0] is not constraint or hit[1] is not X_WC:
                if len(self._memo) >= self.MAX_SIZE:
                    self._memo.clear()
                (point,) = anchor_points([_Weighted(contact.limb, constraint, 1.0, X_WC)])
                ok = bool(np.isfinite(point.p_C).all() and np.isfinite(point.p_W).all())
                hit = self._memo[key] = (constraint, X_WC, point.p_W, point.p_C, ok)
            points.append(AnchorPoint(contact.limb, hit[2], hit[3], weight))
            finite = finite and hit[4]
        return points, finite

    def arrays(self, contacts) -> "AnchorArrays":
        """The points of __call__ stacked for the compiled estimate, memoized on the contact
        objects and weights (the same arrays while the plan's contacts and weights stay;
        plan_at hands the same contact list while they do, a plan's contacts are read only)."""
        if contacts is self._last[0]:
            return self._last[1]
        refs, key = [], []
        for contact in contacts:
            constraint, X_WC = contact.constraint, getattr(contact, "X_WC", None)
            weight = float(getattr(contact, "anchor_weight", contact.weight))
            refs += (constraint, X_WC)
            key.append((contact.limb, id(constraint), id(X_WC), weight))
        key = tuple(key)
        hit = self._stacked.get(key)
        if hit is not None and all(a is b for a, b in zip(hit[0], refs, strict=True)):
            self._last = (contacts, hit[1])
            return hit[1]
        points, finite = self(contacts)
        stacked = AnchorArrays(
            tuple(p.limb for p in points),
            np.array([p.p_C for p in points], dtype=float).reshape(-1, 3),
            np.array([p.p_W for p in points], dtype=float).reshape(-1, 3),
            np.array([p.weight for p in points], dtype=float), finite)
        if len(self._stacked) >= self.MAX_SIZE:
            self._stacked.clear()
        self._stacked[key] = (tuple(refs), stacked)
        self._last = (contacts, stacked)
        return stacked


@dataclass(frozen=True)
class AnchorArrays:
    """AnchorPointCache's points as arrays: limbs (m,), p_C and p_W (m, 3) [m], weights (m,)
    (> 0), and whether every point is finite. Shared by the ticks of one plan: do not modify."""

    limbs: tuple[str, ...]
    p_C: np.ndarray
    p_W: np.ndarray
    weights: np.ndarray
    finite: bool

    def points(self) -> list[AnchorPoint]:
        return [AnchorPoint(limb, self.p_W[i], self.p_C[i], float(self.weights[i]))
                for i, limb in enumerate(self.limbs)]


@dataclass(frozen=True)
class _Weighted:
    """A contact for anchor_points (limb, constraint, weight, X_WC)."""

    limb: str
    constraint: object
    weight: float
    X_WC: np.ndarray | None


def planned_anchor(points: list[AnchorPoint]) -> np.ndarray | None:
    """Weighted average (3,) [m] of the planned points (None without points)."""
    if not points:
        return None
    total = sum(p.weight for p in points)
    return sum(p.weight * p.p_W for p in points) / total


def kinematic_anchor(
    kin: RobotKinematics, points: list[AnchorPoint]
) -> tuple[np.ndarray, np.ndarray]:
    """Anchor p_WA (3,) [m] on the robot and its Jacobian (3, nv); kin.update(q) called first."""
    total = sum(p.weight for p in points)
    p_WA = np.zeros(3)
    J_A = np.zeros((3, kin.model.nv))
    for point in points:
        X_WC = kin.limb_pose(point.limb)
        r_W = X_WC[:3, :3] @ point.p_C
        J = kin.frame_jacobian_pinocchio_order(point.limb)  # [v; omega] of the frame origin
        w = point.weight / total
        p_WA += w * (X_WC[:3, 3] + r_W)
        J_A += w * (J[:3] - skew(r_W) @ J[3:])  # v_point = v_origin + omega x r
    return p_WA, J_A


def kinematic_anchor_compiled(
    kin: RobotKinematics, points: list[AnchorPoint]
) -> tuple[np.ndarray, np.ndarray]:
    """kinematic_anchor (its specification) with each point's share added by one compiled
    call (anchor_kernels.add_anchor_point)."""
    total = sum(p.weight for p in points)
    p_WA = np.zeros(3)
    J_A = np.zeros((3, kin.model.nv))
    for point in points:
        anchor_kernels.add_anchor_point(
            np.array(kin.limb_pose(point.limb), dtype=float),
            np.array(kin.frame_jacobian_pinocchio_order(point.limb), dtype=float),
            np.array(point.p_C, dtype=float), float(point.weight / total), p_WA, J_A)
    return p_WA, J_A


@dataclass
class BaseEstimate:
    """Floating-base estimate: Pinocchio q (nq,), v (nv,) and the centroidal state
    x = [c (3) [m], rpy of the base (3) [rad], v_c (3) [m/s], omega_W (3) [rad/s]] (12,)."""

    q: np.ndarray
    v: np.ndarray
    x: np.ndarray


class FloatingBaseEstimator:
    """Anchor-point placement of the kinematic model (paper III-D).

    `estimate` (numpy) is the specification of `estimate_from_imu` (what the StateEstimator
    runs: the same steps as two compiled calls around the Pinocchio update, anchor_kernels)."""

    def __init__(self, kin: RobotKinematics) -> None:
        self.kin = kin
        self._q_index = np.ascontiguousarray(kin.joint_q_index, dtype=np.int64)
        self._v_index = np.ascontiguousarray(kin.joint_v_index, dtype=np.int64)
        self._R_BI = np.asfortranarray(kin.R_BI, dtype=float)  # as Pinocchio's
        self._nq, self._nv = int(kin.model.nq), int(kin.model.nv)
        self._views: tuple = (None, None, None)  # (kin.data, its CoM, its CoM Jacobian)
        self._R_WB, self._omega_B = np.empty((3, 3)), np.empty(3)  # scratch

    def _com_views(self) -> tuple[np.ndarray, np.ndarray]:
        """Views of the CoM (3,) and its Jacobian (3, nv) in kin.data (updated in place by
        kin.update), taken once per data object."""
        data = self.kin.data
        if self._views[0] is not data:
            self._views = (data, data.com[0], data.Jcom)
        return self._views[1], self._views[2]

    def estimate_from_imu(self, joint_positions: np.ndarray, joint_velocities: np.ndarray,
                          R_WI: np.ndarray, gyro_bias: np.ndarray, gyro_I: np.ndarray,
                          horizon: float, anchor: AnchorArrays,
                          p_WB_fallback: np.ndarray) -> BaseEstimate:
        """`estimate` of the IMU orientation R_WI (3, 3), gyro bias (3,) and gyro reading (3,)
        [rad/s] (R_WB = R_WI R_BI^T, omega_B = R_BI (gyro - bias)), with the IMU orientation
        advanced by exp((gyro - bias) horizon) and the joints by their rates over horizon [s]
        when horizon > 0, and the anchor points as arrays (AnchorPointCache.arrays)."""
        kin, f = self.kin, np.array  # writeable C copies: the kernels' compiled types
        q, v = np.empty(self._nq), np.empty(self._nv)
        R_WB, omega_B = self._R_WB, self._omega_B
        anchor_kernels.base_configuration(
            f(R_WI, dtype=float), f(gyro_bias, dtype=float), f(gyro_I, dtype=float), self._R_BI,
            f(joint_positions, dtype=float), f(joint_velocities, dtype=float), float(horizon),
            self._q_index, self._v_index, q, v, R_WB, omega_B)
        kin.update(q)
        m = len(anchor.limbs)
        X, J = np.empty((m, 4, 4)), np.empty((m, 6, self._nv))
        for i, limb in enumerate(anchor.limbs):
            X[i] = kin.limb_pose(limb)
            J[i] = kin.frame_jacobian_pinocchio_order(limb)
        x = np.empty(12)
        com, Jcom = self._com_views()
        anchor_kernels.place_base(X, J, anchor.p_C, anchor.p_W, anchor.weights,
                                  f(p_WB_fallback, dtype=float), com, Jcom, R_WB, omega_B,
                                  q, v, x)
        return BaseEstimate(q=q, v=v, x=x)

    def estimate(
        self,
        joint_positions: np.ndarray,
        joint_velocities: np.ndarray,
        R_WB: np.ndarray,
        omega_B: np.ndarray,
        points: list[AnchorPoint],
        p_WB_fallback: np.ndarray,
    ) -> BaseEstimate:
        """Place the base so that the kinematic anchor sits at the planned anchor of `points`.

        joint_* (n,) port order [rad, rad/s]; R_WB (3,3) estimated base orientation; omega_B (3,)
        [rad/s] base angular velocity in the base frame. Without contacts (no points) the base
        keeps p_WB_fallback (3,) [m] and its linear velocity is taken as zero."""
        kin = self.kin
        q = kin.configuration(np.zeros(3), R_WB, joint_positions)
        v = kin.velocity(np.zeros(3), omega_B, joint_velocities)
        kin.update(q)
        if points:
            # Translating the base translates every point: p_A(q) = p_A(q at origin) + p_WB.
            # Jacobians in world-aligned axes do not depend on that translation.
            p_WA0, J_A = kinematic_anchor_compiled(kin, points)
            p_WB = planned_anchor(points) - p_WA0
            # The anchor holds still: J_A v = 0 gives the base-frame linear velocity.
            v[:3] = np.linalg.solve(J_A[:, :3], -J_A[:, 3:] @ v[3:])
        else:
            p_WB = np.asarray(p_WB_fallback, float)
        q[:3] = p_WB
        c = kin.com() + p_WB
        v_c = kin.com_jacobian() @ v
        x = np.concatenate((c, matrix_to_rpy(R_WB), v_c, R_WB @ omega_B))
        return BaseEstimate(q=q, v=v, x=x)
