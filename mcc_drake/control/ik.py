"""Whole-body differential IK of the floating-base robot (METHOD.md §8).

Velocity-based, not acceleration-based: the robot is position-controlled, so the product is a
joint position command theta^c, and the commanded configuration q^c is simply integrated,
q^c <- q^c (+) v dt, with v from one small QP per control tick. An acceleration-based IK (the
paper's mc_rtc QP) also ends by double integration into positions; it earns its keep with
torque/dynamics constraints that a position-controlled robot does not use. The velocity form
needs no joint-velocity state, turns joint position limits into exact bounds on v for the next
tick, and has the velocity feed-forward of the targets (CoM, swing limbs) as its natural input.

QP over v = [v_B, omega_B, qdot] (nv = 38 for JVRC1), at configuration q^c:
    min  sum_k  w_k || J_k v - (v_k^ff + g_k e_k / dt) ||^2 + w_p ||qdot - g_p (q_0 - q)/dt||^2
         + eps ||v||^2
    s.t. max(-qdot_max, (q_min - q)/dt) <= qdot <= min(qdot_max, (q_max - q)/dt)
Tasks k: CoM position, base orientation, one 6-D pose task per limb (contact limbs at their
compliance poses, swing limbs along their trajectories); e_k the task error, g_k in (0, 1] the
fraction of it corrected per tick. The QP has bounds only, so it is solved exactly by a small
primal active-set method on the normal equations (ik_kernels.box_qp; its numpy
specification `ik_reference.solve_box_qp`): a generic solver through
MathematicalProgram costs ~10x the 0.3 ms budget for 38 variables.
"""

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from mcc_drake.control import ik_kernels
from mcc_drake.control.ik_reference import task_rows_reference
from mcc_drake.control.kinematics import RobotKinematics
from mcc_drake.control.so3 import matrix_to_rpy
from mcc_drake.control.vector_layout import VectorLayout
from mcc_drake.errors import ConfigError


@dataclass
class WholeBodyIkConfig:
    """Weights [-] (on squared velocity errors, m/s or rad/s) and gains (fraction of the task
    error corrected per tick, in (0, 1]) of the whole-body IK."""

    com_weight: float = 1e3
    com_gain: float = 0.5
    base_orientation_weight: float = 1e2
    base_orientation_gain: float = 0.5
    # Limbs in contact (at their compliance poses): [rotation, translation] weights.
    contact_rotation_weight: float = 1e4
    contact_position_weight: float = 1e4
    contact_gain: float = 0.5
    # Swing limbs (following their trajectories).
    swing_rotation_weight: float = 1e2
    swing_position_weight: float = 1e3
    swing_gain: float = 0.5
    # Posture task toward the initial joint angles (per joint, rad/s).
    posture_weight: float = 1.0
    # Small: the posture task only regularizes. A stiff one (0.05 per tick = 10/s) pulls a
    # lifted leg back toward standing and the knee's swing never reaches its block.
    posture_gain: float = 0.005
    # The posture weight of the waist, neck and arm joints is scaled by this, >= 1: the legs
    # and the floating base, not a bending torso, should move the CoM (the reference keeps the
    # torso upright with its own orientation task).
    upper_body_posture_scale: float = 100.0
    # Tikhonov regularization of v.
    damping: float = 1e-6
    # Joint limits are tightened by this margin [rad].
    joint_limit_margin: float = 0.005
    # Fraction of the URDF joint velocity limits usable, in (0, 1].
    velocity_limit_scale: float = 1.0
    # Per tick, the base of q^c moves this fraction toward the estimated base pose, in [0, 1]
    # (0: the base floats freely, driven by the tasks; 1: re-placed on the estimate each tick).
    base_reanchor_gain: float = 0.0
    # Active-set iteration cap.
    max_iterations: int = 60
    # A contact being made (LimbTask.contact_blend < 1) moves its task weights from the
    # swing's to the contact's with its plan weight instead of switching them in one tick.
    # Off by default, measured closed loop (branch td35): on knee-contact it removes the
    # first-tick jump of the stance leg at the knee's touch-down (1.62 -> 0.16 deg per tick,
    # stance foot 585 -> 0 N and 15 mm slip -> >= 92 N and 1.2 mm), but the knee then lands
    # where the real robot puts it, 10 mm ahead of the plan (the commanded model's knee is
    # on the plan; the joints' deflection puts the real one 10-12 mm forward; before, the
    # foot's slip moved it back), its front cell row on the block's edge: with tactile
    # feedback the sheet reads ~1 N of 300-500 N, is degraded at 7.1 s and -100 N at 8.0 s
    # falls (withstood without the blend); the elbow-wall walk falls at ~18 s.
    blend_contacts_being_made: bool = False

    def __post_init__(self) -> None:
        positive = [
            "com_weight",
            "base_orientation_weight",
            "contact_rotation_weight",
            "contact_position_weight",
            "swing_rotation_weight",
            "swing_position_weight",
            "posture_weight",
            "upper_body_posture_scale",
            "damping",
        ]
        for name in positive:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ConfigError(f"WholeBodyIkConfig.{name} = {value!r}: must be finite and > 0")
        unit = ["com_gain", "base_orientation_gain", "contact_gain", "swing_gain", "posture_gain"]
        for name in unit + ["velocity_limit_scale"]:
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise ConfigError(f"WholeBodyIkConfig.{name} = {value!r}: allowed range (0, 1]")
        if not 0.0 <= self.base_reanchor_gain <= 1.0:
            raise ConfigError(
                f"WholeBodyIkConfig.base_reanchor_gain = {self.base_reanchor_gain!r}: "
                "allowed range [0, 1]"
            )
        if not 0.0 <= self.joint_limit_margin < 0.1:
            raise ConfigError(
                f"WholeBodyIkConfig.joint_limit_margin = {self.joint_limit_margin!r}: "
                "allowed range [0, 0.1) rad"
            )
        if self.max_iterations < 1:
            raise ConfigError(f"WholeBodyIkConfig.max_iterations = {self.max_iterations}: >= 1")


@dataclass
class LimbTask:
    """Target of one limb's contact frame: X_WC (4,4), V_WC (6,) [omega; v] feed-forward
    [rad/s, m/s] in world axes, whether the limb is in contact (selects the weights), and
    whether its position is tracked (False: orientation only, e.g. a lifted foot whose leg
    is placed by its knee). contact_blend in [0, 1]: for a contact being made, how far its
    weights have moved from the swing's (0) to the contact's (1) (its plan weight)."""

    X_WC: np.ndarray
    V_WC: np.ndarray | None = None
    in_contact: bool = True
    track_position: bool = True
    contact_blend: float = 1.0


@dataclass
class IkTargets:
    """All targets of one tick. com_W (3,) [m], com_velocity_W (3,) [m/s], R_WB (3,3),
    omega_W (3,) [rad/s] base angular-velocity feed-forward, limbs: limb -> LimbTask.
    A None com_W or R_WB switches that task off (its error is reported as zero)."""

    com_W: np.ndarray | None
    R_WB: np.ndarray | None
    com_velocity_W: np.ndarray = field(default_factory=lambda: np.zeros(3))
    omega_W: np.ndarray = field(default_factory=lambda: np.zeros(3))
    limbs: dict[str, LimbTask] = field(default_factory=dict)


@dataclass
class IkResult:
    """q_next (nq,) integrated commanded configuration, v (nv,) the QP solution, errors of the
    tasks at the start of the tick: com (3,) [m], base rotation (3,) [rad], per limb
    (6,) [rotation rad; position m]; active_bounds: number of joints at a bound."""

    q_next: np.ndarray
    v: np.ndarray
    com_error: np.ndarray
    base_rotation_error: np.ndarray
    limb_errors: dict[str, np.ndarray]
    active_bounds: int
    # The limb errors stacked (L, 6) in the order of limb_errors (None: not stacked).
    limb_error_rows: np.ndarray | None = None


def pose_error(X_target: np.ndarray, X: np.ndarray) -> np.ndarray:
    """[log(R_t R^T); p_t - p] (6,) in world axes [rad; m]."""
    return ik_kernels.pose_error(np.asarray(X_target, float), np.asarray(X, float))


class WholeBodyIk:
    """Velocity-based whole-body IK (see module doc). Stateless: q^c is passed in and out."""

    def __init__(self, kin: RobotKinematics, q_posture: np.ndarray, config=None, *,
                 period: float) -> None:
        """q_posture (n,) port-ordered posture-task joint angles [rad] (the initial posture);
        period [s]: the control period, over which q^c is integrated."""
        if not (np.isfinite(period) and period > 0.0):
            raise ConfigError(f"WholeBodyIk period = {period!r}: must be > 0 s")
        self.kin = kin
        self.period = float(period)
        self.config = config or WholeBodyIkConfig()
        self.q_posture = np.asarray(q_posture, float)
        c = self.config
        self._q_min = kin.joint_lower + c.joint_limit_margin
        self._q_max = kin.joint_upper - c.joint_limit_margin
        self._qdot_max = c.velocity_limit_scale * kin.joint_velocity_limit
        # Legs are the first 12 joints of JOINT_NAMES; the rest is the upper body.
        self._posture_w = np.full(len(self.q_posture), c.posture_weight)
        self._posture_w[12:] *= c.upper_body_posture_scale
        self._posture_g = self._posture_w * c.posture_gain / self.period
        self._iv = np.ascontiguousarray(kin.joint_v_index, dtype=np.int64)
        self._iq = np.ascontiguousarray(kin.joint_q_index, dtype=np.int64)
        self._damping = float(c.damping)
        self._max_iterations = int(c.max_iterations)
        self._com_w = float(np.sqrt(c.com_weight))
        self._base_w = float(np.sqrt(c.base_orientation_weight))
        self._I3 = np.eye(3)

    def clamp_to_limits(self, q: np.ndarray) -> np.ndarray:
        """q with its joint part clipped into the URDF limits (tightened by the margin)."""
        q = np.array(q, float)
        idx = self.kin.joint_q_index
        q[idx] = np.clip(q[idx], self._q_min, self._q_max)
        return q

    def solve(self, q: np.ndarray, targets: IkTargets, R_WB: np.ndarray | None = None
              ) -> IkResult:
        """One tick from the commanded configuration q (nq,): QP, then q (+) v dt. R_WB: the
        base rotation of q, when the caller has it (kin.base_pose(q))."""
        kin = self.kin
        dt = self.period
        q = np.ascontiguousarray(q, dtype=float)
        # kin.update(q) without its pass over all 139 frames: _tasks reads only the limb
        # frames, whose placements getFrameJacobian updates (data.oMf[limb] = oMi * X_JF).
        pin.computeJointJacobians(kin.model, kin.data, q)
        pin.jacobianCenterOfMass(kin.model, kin.data, False)
        A, b, com_error, base_error, errors = self._tasks(q, targets, R_WB)
        # One compiled call: bounds, H = A^T A + damping + posture, g, the box QP (the numpy
        # formulation is _bounds and solve_box_qp; tests/test_ik.py compares them).
        v, dq = np.empty(kin.model.nv), np.empty(kin.model.nv)
        active = ik_kernels.velocity_step(
            A, b, self._damping, q, self._iq, self._iv, self._q_min, self._q_max,
            self._qdot_max, dt, self._posture_w, self._posture_g, self.q_posture,
            self._max_iterations, v, dq)
        q_next = pin.integrate(kin.model, q, dq)
        ik_kernels.clamp_joints(q_next, self._iq, self._q_min, self._q_max)
        return IkResult(q_next, v, com_error, base_error,
                        dict(zip(targets.limbs, errors, strict=True)), active, errors)

    def _limb_weights(self, task: LimbTask) -> tuple[float, float, float]:
        """(rotation weight, position weight, gain) of a limb task (see _tasks_reference)."""
        c = self.config
        if not task.in_contact:
            return c.swing_rotation_weight, c.swing_position_weight, c.swing_gain
        s = min(max(float(task.contact_blend), 0.0), 1.0)
        if s < 1.0 and c.blend_contacts_being_made:
            return (c.swing_rotation_weight ** (1.0 - s) * c.contact_rotation_weight ** s,
                    c.swing_position_weight ** (1.0 - s) * c.contact_position_weight ** s,
                    c.swing_gain + s * (c.contact_gain - c.swing_gain))
        return c.contact_rotation_weight, c.contact_position_weight, c.contact_gain

    def _tasks(self, q: np.ndarray, targets: IkTargets, R_WB: np.ndarray | None = None):
        """Weighted task rows A (m, nv), b (m,) and the task errors (the limb errors (L, 6)
        in the order of targets.limbs); kin.update(q) called. One compiled call
        (ik_kernels.task_rows) on the stacked limb data; the numpy formulation is
        _tasks_reference (tests/test_ik.py compares them). Reads the joint placements and
        Jacobians and the CoM of kin.data (the limb frames are placed here)."""
        kin, dt = self.kin, self.period
        data, model = kin.data, kin.model
        limbs = targets.limbs
        L, nv = len(limbs), model.nv
        X_targets, X_limbs = np.empty((L, 4, 4)), np.empty((L, 4, 4))
        J_limbs, V_ff = np.empty((L, 6, nv)), np.zeros((L, 6))
        gains, w_rot, w_pos = np.empty(L), np.empty(L), np.empty(L)
        oMf, frame_id = data.oMf, kin.limb_frame_id
        for l, (limb, task) in enumerate(limbs.items()):
            fid = frame_id[limb]
            X_targets[l] = task.X_WC
            J_limbs[l] = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            X_limbs[l] = oMf[fid].homogeneous  # placed by getFrameJacobian
            if task.V_WC is not None:
                V_ff[l] = task.V_WC
            w_rot[l], w_pos_l, gain = self._limb_weights(task)
            w_pos[l] = w_pos_l if task.track_position else 0.0
            gains[l] = gain / dt
        com_on, base_on = targets.com_W is not None, targets.R_WB is not None
        com_target = self._vector3(targets.com_W)
        R_target = np.array(targets.R_WB, dtype=float, order="C") if base_on else self._I3
        if base_on and R_WB is None:
            R_WB = kin.base_pose(q)[1]
        m = 6 + 6 * L
        A, b = np.empty((m, nv)), np.empty(m)
        com_error, base_error, errors = np.empty(3), np.empty(3), np.empty((L, 6))
        c = self.config
        ik_kernels.task_rows(
            com_on, com_target, self._vector3(targets.com_velocity_W),
            np.array(data.com[0]), np.ascontiguousarray(data.Jcom), self._com_w,
            c.com_gain / dt, base_on, R_target, self._vector3(targets.omega_W),
            np.ascontiguousarray(R_WB if base_on else self._I3, dtype=float), self._base_w,
            c.base_orientation_gain / dt, X_targets, X_limbs, J_limbs, gains, V_ff, w_rot,
            w_pos, A, b, com_error, base_error, errors)
        return A, b, com_error, base_error, errors

    @staticmethod
    def _vector3(x) -> np.ndarray:
        """A writeable C float (3,) copy of x (zeros for None): one numba type per argument."""
        return np.zeros(3) if x is None else np.array(x, dtype=float)

    def _tasks_reference(self, q: np.ndarray, targets: IkTargets):
        """The numpy specification of _tasks (control/ik_reference.py)."""
        return task_rows_reference(self, q, targets)

    def _bounds(self, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Box on v (nv,): joint rates within velocity limits and keeping q + qdot dt in range."""
        dt, nv, iv = self.period, self.kin.model.nv, self.kin.joint_v_index
        lower = np.full(nv, -np.inf)
        upper = np.full(nv, np.inf)
        lo = np.maximum(-self._qdot_max, (self._q_min - joints) / dt)
        hi = np.minimum(self._qdot_max, (self._q_max - joints) / dt)
        # Outside the (tightened) range already: move back in, never further out.
        lower[iv] = np.minimum(lo, np.maximum(hi, 0.0))
        upper[iv] = np.maximum(hi, np.minimum(lo, 0.0))
        return lower, upper


def reanchor_base(
    kin: RobotKinematics, q_c: np.ndarray, q_est: np.ndarray, gain: float
) -> np.ndarray:
    """q_c with its base moved the fraction `gain` toward the base of q_est (on SE(3))."""
    if gain <= 0.0:
        return q_c
    p_c, R_c = kin.base_pose(q_c)
    p_e, R_e = kin.base_pose(q_est)
    X = pin.SE3(R_c, p_c)
    dX = pin.log6(X.inverse() * pin.SE3(R_e, p_e))
    X_new = X * pin.exp6(gain * dX)
    q = np.array(q_c, float)
    q[:7] = pin.SE3ToXYZQUAT(X_new)
    return q


# The `ik_info` port: task errors at the start of the tick, com (3,) [m], base rotation (3,)
# [rad], the largest limb position [m] and rotation [rad] errors, joints at a bound; held (1
# while the inputs are non-finite and the last command is held), rejected ticks so far.
IK_INFO = VectorLayout([
    ("com_error", 3), ("base_rotation_error", 3), ("limb_position_error", 1),
    ("limb_rotation_error", 1), ("active_bounds", 1), ("held", 1), ("rejected", 1),
])


_INFO_COM, _INFO_BASE = IK_INFO.slice("com_error"), IK_INFO.slice("base_rotation_error")
_INFO_POSITION, _INFO_ROTATION = IK_INFO.index("limb_position_error"), IK_INFO.index(
    "limb_rotation_error")
_INFO_ACTIVE, _INFO_REJECTED = IK_INFO.index("active_bounds"), IK_INFO.index("rejected")


@dataclass
class IkState:
    """What the IK keeps between ticks: q_c (nq,) the commanded configuration (Pinocchio q),
    initialized (q_c started from the estimate), info (IK_INFO.size,) of the last tick,
    base_omega_W (3,) [rad/s] the angular velocity of q_c's base over the last tick, world
    axes (zero when the tick held q_c)."""

    q_c: np.ndarray
    initialized: bool
    info: np.ndarray
    base_omega_W: np.ndarray = field(default_factory=lambda: np.zeros(3))


def ik_state_layout(nq: int) -> VectorLayout:
    """The flat layout of an IkState (the WholeBodyIK system's discrete state)."""
    return VectorLayout([("q_c", nq), ("initialized", 1), ("info", IK_INFO.size),
                         ("base_omega", 3)])


def commanded_base_state(kin: RobotKinematics, s: IkState) -> np.ndarray:
    """[rpy (3) [rad] of q_c's base, base_omega_W (3) [rad/s]]: the base orientation the IK
    commands (what the robot's servos hold) and its angular velocity, the layout of the
    orientation part of a centroidal state (x[3:6], x[9:12])."""
    _, R_WB = kin.base_pose(np.asarray(s.q_c, float))
    return np.concatenate([matrix_to_rpy(R_WB), np.asarray(s.base_omega_W, float)])


def ik_step(ik: WholeBodyIk, s: IkState, *, x_d: np.ndarray, q_est: np.ndarray,
            limbs: dict[str, LimbTask] | None) -> IkState:
    """One tick: q_c integrated toward x^d (12,) [c m, base rpy rad, v_c m/s, omega_W rad/s]
    and the limb tasks. The first tick starts from the estimate q_est (nq,) (clamped into the
    limits); later ticks float the base of q_c, re-anchored toward q_est by
    config.base_reanchor_gain. Non-finite inputs (limbs None) hold q_c and count the tick."""
    info = np.array(s.info, dtype=float)
    if limbs is None or not (np.isfinite(x_d).all() and np.isfinite(q_est).all()):
        info[IK_INFO.index("held")] = 1.0
        info[IK_INFO.index("rejected")] += 1.0
        return IkState(np.array(s.q_c, dtype=float), s.initialized, info, np.zeros(3))
    if not s.initialized:
        q_c = ik.clamp_to_limits(q_est)
    else:
        q_c = reanchor_base(ik.kin, np.array(s.q_c, dtype=float), q_est,
                            ik.config.base_reanchor_gain)
    x_d = np.array(x_d, dtype=float)  # writeable C copies: one numba type per argument
    R_d = np.empty((3, 3))
    ik_kernels.rpy_matrix(x_d[3:6], R_d)  # so3.rpy_to_matrix compiled (tests compare)
    targets = IkTargets(com_W=x_d[:3], R_WB=R_d, com_velocity_W=x_d[6:9], omega_W=x_d[9:12],
                        limbs=limbs)
    R_WB = ik.kin.base_pose(q_c)[1]
    result = ik.solve(q_c, targets, R_WB)
    # Pinocchio's free-flyer velocity is in the base frame: omega_W = R_WB omega_B.
    base_omega_W = R_WB @ result.v[3:6]
    errors = result.limb_error_rows
    if errors is None:
        errors = np.array(list(result.limb_errors.values())).reshape(-1, 6)
    position, rotation = ik_kernels.largest_limb_errors(np.ascontiguousarray(errors))
    out = np.zeros(IK_INFO.size)
    out[_INFO_COM] = result.com_error
    out[_INFO_BASE] = result.base_rotation_error
    out[_INFO_POSITION] = position
    out[_INFO_ROTATION] = rotation
    out[_INFO_ACTIVE] = result.active_bounds
    out[_INFO_REJECTED] = info[_INFO_REJECTED]
    return IkState(result.q_next, True, out, base_omega_W)
