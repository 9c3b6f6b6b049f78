"""Damping control of contact limbs (paper eq. 9-10, Table II; METHOD.md §6), pure numpy.

Per contact area i the compliance offset dr = [dr_A; dr_L] (rotation vector [rad];
translation [m], Drake [rotational; translational] order; the paper writes [linear; angular])
obeys  K_d dr' + K_s dr = K_f (w^a - w^d)  (eq. 9), integrated as (eq. 10)
  dr_L <- dr_L + dt dr'_L,   dr_A <- log(exp(dt dr'_A) exp(dr_A)),
  dr'  = (-K_s dr + K_f (w^a - w^d)) / K_d   (element-wise, diagonal gains).

Frames and signs:
- The offset, the wrenches and the gains are all expressed in the limb's DESIRED contact frame
  D (`LimbTarget.X_WL`, the LIMB_FRAMES contact frame: z = outward skin normal), wrenches
  about its origin, as the wrench applied by the environment ON the robot. Using contact-frame
  axes (rather than the paper's world axes) is what lets a flat tactile sheet switch off the
  axes it cannot measure; the map is only a change of axes (dr_C = R_WD^T dr_W, and eq. 10
  keeps its form), so the dynamics are the paper's.
- Compliance pose: R_WC = R_WD exp(dr_A), p_WC = p_WD + R_WD dr_L.
- Sign check: pushing harder than desired (w^a - w^d along the force on the robot) moves the
  compliance pose along that force, i.e. away from the surface, which unloads the contact.
- Gains are diagonal and symmetric under the z-in / z-out flip (diag(1,-1,-1)), so the same
  numbers serve a ContactConstraint-frame wrench after `tactile.flip_contact_normal`.
"""

import copy
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from mcc_drake.control.so3 import log_so3
from mcc_drake.errors import ConfigError


def _three(name: str, value: list[float], positive: bool = False) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise ConfigError(f"{name} = {value!r}: must be 3 finite numbers")
    if positive and not (a > 0.0).all():
        raise ConfigError(f"{name} = {value!r}: every entry must be > 0")
    if not positive and not (a >= 0.0).all():
        raise ConfigError(f"{name} = {value!r}: every entry must be >= 0")
    return a


@dataclass
class DampingGains:
    """Diagonal gains of eq. 9 for one phase, split by block to avoid ordering mistakes.

    Axes are x, y, z of the limb's contact frame (z = outward normal).
    """

    # K_d translation [N s/m], > 0.
    kd_linear: list[float] = field(default_factory=lambda: [1e4, 1e4, 1e4])
    # K_d rotation [N m s/rad], > 0.
    kd_angular: list[float] = field(default_factory=lambda: [100.0, 100.0, 100.0])
    # K_s translation [N/m], >= 0.
    ks_linear: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    # K_s rotation [N m/rad], >= 0.
    ks_angular: list[float] = field(default_factory=lambda: [0.0, 0.0, 2000.0])
    # K_f on the force error [-], >= 0.
    kf_linear: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    # K_f on the moment error [-], >= 0.
    kf_angular: list[float] = field(default_factory=lambda: [1.0, 1.0, 0.0])

    def __post_init__(self) -> None:
        for name in ("kd_linear", "kd_angular"):
            _three(f"DampingGains.{name}", getattr(self, name), positive=True)
        for name in ("ks_linear", "ks_angular", "kf_linear", "kf_angular"):
            _three(f"DampingGains.{name}", getattr(self, name))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K_d, K_s, K_f) as (6,) diagonals in [angular; linear] order."""
        return (
            np.r_[self.kd_angular, self.kd_linear],
            np.r_[self.ks_angular, self.ks_linear],
            np.r_[self.kf_angular, self.kf_linear],
        )


def _gains(kd, ks, kf) -> DampingGains:
    """Build from the paper's [lin | ang] 6-lists."""
    return DampingGains(
        list(kd[:3]), list(kd[3:]), list(ks[:3]), list(ks[3:]), list(kf[:3]), list(kf[3:])
    )


# Table II, non-contact phase: springs pull the offset back to zero, no wrench feedback.
NON_CONTACT_GAINS = _gains([300, 300, 300, 40, 40, 40], [2250, 2250, 2250, 400, 400, 400], [0] * 6)
# Table II, contact phase (feet and hands with 6-axis measurement).
CONTACT_GAINS = _gains([1e4, 1e4, 1e4, 100, 100, 100], [0, 0, 0, 0, 0, 2000], [1, 1, 1, 1, 1, 0])
# METHOD.md §6 tactile limbs: a flat sheet measures only f_z, m_x, m_y; springs hold the rest.
_TACTILE_KS, _TACTILE_KF = [2250, 2250, 0, 0, 0, 400], [0, 0, 1, 1, 1, 0]
TACTILE_CONTACT_GAINS = {
    "elbow": _gains([300, 300, 1e3, 80, 80, 40], _TACTILE_KS, _TACTILE_KF),
    "knee": _gains([300, 300, 2e3, 80, 80, 40], _TACTILE_KS, _TACTILE_KF),
    "thigh": _gains([300, 300, 1e5, 300, 250, 40], _TACTILE_KS, _TACTILE_KF),
}
LIMB_KINDS = ("foot", "hand", "elbow", "knee", "thigh")


def limb_kind(limb: str) -> str:
    """Kind of a limb name ('left_knee' -> 'knee'); raises ConfigError if unknown."""
    for kind in LIMB_KINDS:
        if limb.endswith(kind):
            return kind
    raise ConfigError(f"limb {limb!r}: name must end with one of {LIMB_KINDS}")


@dataclass
class LimbDampingGains:
    """Gains of one limb in both phases."""

    contact: DampingGains = field(default_factory=DampingGains)
    non_contact: DampingGains = field(default_factory=lambda: copy.deepcopy(NON_CONTACT_GAINS))

    def phase_arrays(self) -> "PhaseGains":
        """Both phases as arrays (compute once, blend every tick)."""
        return PhaseGains(self.contact.arrays(), self.non_contact.arrays())


def default_limb_gains(limb: str) -> LimbDampingGains:
    """Preset by limb kind: Table II for feet/hands, METHOD.md §6 for tactile limbs."""
    kind = limb_kind(limb)
    contact = TACTILE_CONTACT_GAINS.get(kind, CONTACT_GAINS)
    return LimbDampingGains(copy.deepcopy(contact), copy.deepcopy(NON_CONTACT_GAINS))


def _preset(kind: str):
    return lambda: default_limb_gains(kind)


@dataclass
class DampingGainTable:
    """Gains of both phases per limb kind (a limb uses the entry of its kind, `limb_kind`).
    Defaults: Table II for feet and hands, METHOD.md §6 for the tactile limbs."""

    foot: LimbDampingGains = field(default_factory=_preset("foot"))
    hand: LimbDampingGains = field(default_factory=_preset("hand"))
    elbow: LimbDampingGains = field(default_factory=_preset("elbow"))
    knee: LimbDampingGains = field(default_factory=_preset("knee"))
    thigh: LimbDampingGains = field(default_factory=_preset("thigh"))


@dataclass
class DampingConfig:
    """Configuration of the DampingController stage (the control period dt of eq. 10 is the
    controller's, given to the system, not a field here)."""

    # Per limb kind gains of eq. 9 (contact and non-contact phase).
    gains: DampingGainTable = field(default_factory=DampingGainTable)
    # Blend weight 0 (non-contact gains) .. 1 (contact gains) follows the plan's contact weight
    # rate-limited to a full switch in this time [s] (>= the control period), so gains never
    # jump.
    gain_ramp_time: float = 0.1
    # Time constant of the first-order low-pass on the measured wrench [s] (0 = off).
    wrench_filter_time_constant: float = 0.01
    # Bounded compliance of the tactile limbs (an addition to the paper's eq. 9, whose gains
    # are kept): their tilt axes (x, y of the contact frame) have K_s = 0 and their normal
    # axis too, so an unmet moment or force demand (a moment the real contact cannot give, on
    # a slippery surface or at an edge; a sheet that reads too little) integrates the offset
    # without bound (issue 14: the knee rotated until the wrist hit the bar). The offset is
    # clamped instead:
    # - tilt [rad]: a flat pad tilted by more than its skin's compression over its half
    #   width (~5 mm / 30 mm, 0.15 rad for the knee pad) stands on an edge and cannot give
    #   more moment; 0.1 rad stays below that for every sheet.
    tactile_max_tilt_offset: float = 0.1
    # - normal [m]: the surface height errors the motions are meant to absorb are a few
    #   centimetres (paper: -0.03..0.04 m); pressing farther than this cannot find a surface.
    tactile_max_normal_offset: float = 0.06
    # Time constant [s] with which the offset of a limb whose tactile sheet is degraded
    # (trust 0, systems/sheet_health.py) returns to zero on its feedback axes (the
    # no-tactile pose); 0.5 s, the trust's own blend time.
    degraded_offset_decay_time: float = 0.5
    # A saturated cell's reading as a lower bound for the force loop (`lower_bound_error`).
    # Off by default, as measured (2026-12-17): it did not prevent the fall it was built for
    # (the knee under a +120 N front push falls with and without it), and in the elbow-wall
    # walk a saturated cell at the elbow pad's edge "explained" any shortfall, so the loop
    # stopped pressing the elbow to the wall and a placement carried 7-34 N on average
    # instead of the > 40 N the walk needs (tests/test_closed_loop_elbow_wall.py). One
    # saturated cell bounds the load from below but says nothing about how much of the
    # shortfall it carries.
    saturation_lower_bound: bool = False
    # Force feedback over a slow link (an addition to the paper; a real robot's link only),
    # OFF by default (0): with a reference > 0 and the link's measured loop delay
    # (RobotHardwareInterface `loop_delay`: from a sensor sample to the arrival of the command
    # computed from it) above it, every limb's K_f is scaled by reference / loop_delay, to
    # keep each force loop's crossover times its delay. Why it exists (2026-12-18): the
    # knee's normal-force loop (K_f / K_d z = 1 / 2e3) over the fault relay (10 % loss, 0-20
    # ms jitter, loop delay ~24 ms) runs a 3-6 Hz limit cycle of lift-off and impact; in
    # simulation-time link emulation (benchmarks/study_link_faults' LinkEmulator) K_f x 0.33
    # (the scale 0.008 gives at 24 ms) removes it. Why it is off: over the real relay with
    # 0.008 the knee motion fell in 1 of 10 runs at full real-time speed (8.26 s: the knee,
    # once lifted off, came back three times slower and the robot rolled over it), where the
    # unscaled gains had completed 20 of 20. Scaling the gain trades the cycle for slower
    # re-contact; a remedy for both (e.g. a predictor of the delayed force) is not built.
    reference_loop_delay: float = 0.0

    def __post_init__(self) -> None:
        if not self.gain_ramp_time > 0.0:
            raise ConfigError(f"DampingConfig.gain_ramp_time = {self.gain_ramp_time}: must be > 0")
        if not self.wrench_filter_time_constant >= 0.0:
            raise ConfigError(
                "DampingConfig.wrench_filter_time_constant = "
                f"{self.wrench_filter_time_constant}: must be >= 0"
            )
        if not (np.isfinite(self.reference_loop_delay) and self.reference_loop_delay >= 0.0):
            raise ConfigError(f"DampingConfig.reference_loop_delay = "
                              f"{self.reference_loop_delay}: must be >= 0 s (0: off)")
        for name in ("tactile_max_tilt_offset", "tactile_max_normal_offset",
                     "degraded_offset_decay_time"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ConfigError(f"DampingConfig.{name} = {value}: must be > 0")

    def offset_bounds(self, limb: str) -> np.ndarray | None:
        """(6,) bounds |dr| <= b [rad; m] of a tactile limb ([tilt x, tilt y, inf; inf, inf,
        normal]), None for other limbs (feet and hands have 6-axis springs or sensors)."""
        if limb_kind(limb) not in TACTILE_CONTACT_GAINS:
            return None
        a, z = self.tactile_max_tilt_offset, self.tactile_max_normal_offset
        return np.array([a, a, np.inf, np.inf, np.inf, z])

    def check_period(self, period: float) -> None:
        """Raise ConfigError unless the control period suits these settings."""
        if not (math.isfinite(period) and period > 0.0):
            raise ConfigError(f"damping control period = {period}: must be > 0 s")
        if not self.gain_ramp_time >= period:
            raise ConfigError(
                f"DampingConfig.gain_ramp_time = {self.gain_ramp_time}: must be"
                f" >= the control period ({period})"
            )

    def limb_gains(self, limb: str, tactile_feedback: bool = True) -> LimbDampingGains:
        """Gains for `limb` (its kind's entry); tactile_feedback False: K_f = 0 on tactile
        limbs (elbow, knee, thigh), the paper's "without tactile feedback" ablation."""
        kind = limb_kind(limb)
        g = getattr(self.gains, kind)
        if not tactile_feedback and kind in TACTILE_CONTACT_GAINS:
            c = g.contact
            g = LimbDampingGains(
                DampingGains(
                    c.kd_linear, c.kd_angular, c.ks_linear, c.ks_angular, [0.0] * 3, [0.0] * 3
                ),
                g.non_contact,
            )
        return g


GainArrays = tuple[np.ndarray, np.ndarray, np.ndarray]


class PhaseGains(NamedTuple):
    """(K_d, K_s, K_f) (6,) diagonals [angular; linear] of the contact and non-contact phases."""

    contact: GainArrays
    non_contact: GainArrays


def blend_gains(gains: LimbDampingGains | PhaseGains, s: float) -> GainArrays:
    """(K_d, K_s, K_f) (6,) each between phases: s = 0 non-contact, s = 1 contact.

    What eq. 10 uses are the rate coefficients K_s / K_d and K_f / K_d; they blend linearly
    (so dr' moves smoothly and monotonically from one phase's law to the other), with K_d
    blended harmonically (its inverse, the admittance, is linear). Blending K_d linearly
    instead would put almost the whole change in the last few percent of a 300 .. 1e4 ramp.
    """
    if isinstance(gains, LimbDampingGains):
        gains = gains.phase_arrays()
    if s <= 0.0:
        return gains.non_contact
    if s >= 1.0:
        return gains.contact
    (cd, cs, cf), (nd, ns, nf) = gains.contact, gains.non_contact
    K_d = 1.0 / ((1.0 - s) / nd + s / cd)
    a = (1.0 - s) * ns / nd + s * cs / cd
    b = (1.0 - s) * nf / nd + s * cf / cd
    return K_d, a * K_d, b * K_d


def blend_weight_step(s: float, target: float, dt: float, ramp_time: float) -> float:
    """Move the blend weight toward target in [0, 1] by at most dt / ramp_time."""
    step = dt / ramp_time
    return min(max(float(target), s - step), s + step)


def lowpass_step(w_filt: np.ndarray, w: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """One step of a first-order low-pass (discretized as alpha = dt / (tau + dt))."""
    if tau <= 0.0:
        return np.asarray(w, dtype=float).copy()
    return w_filt + dt / (tau + dt) * (w - w_filt)


def offset_rate(
    dr: np.ndarray, w_meas: np.ndarray, w_des: np.ndarray, gains: GainArrays
) -> np.ndarray:
    """dr' (6,) of eq. 9: (-K_s dr + K_f (w^a - w^d)) / K_d."""
    K_d, K_s, K_f = gains
    return (-K_s * dr + K_f * (w_meas - w_des)) / K_d


def _exp_rows(x: float, y: float, z: float) -> list[list[float]]:
    """exp([w]x) as nested lists (scalar Rodrigues; the 3-vector hot path of eq. 10 is ~5x
    faster in plain floats than with numpy, checked against so3.exp_so3 in the tests)."""
    t2 = x * x + y * y + z * z
    if t2 < 1e-12:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    c = 1.0 - b * t2
    return [
        [b * x * x + c, b * x * y - a * z, b * x * z + a * y],
        [b * x * y + a * z, b * y * y + c, b * y * z - a * x],
        [b * x * z - a * y, b * y * z + a * x, b * z * z + c],
    ]


def _compose_rotvec(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """log(exp(a) exp(b)) (3,) for rotation vectors a, b [rad]."""
    A, B = _exp_rows(*a.tolist()), _exp_rows(*b.tolist())
    (b0, b1, b2) = B
    R = [[r[0] * b0[j] + r[1] * b1[j] + r[2] * b2[j] for j in (0, 1, 2)] for r in A]
    v = (R[2][1] - R[1][2], R[0][2] - R[2][0], R[1][0] - R[0][1])
    sin_t = 0.5 * math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    cos_t = 0.5 * (R[0][0] + R[1][1] + R[2][2] - 1.0)
    theta = math.atan2(sin_t, cos_t)
    if sin_t < 1e-4 and cos_t < 0.0:  # near pi: the general routine handles the axis
        return log_so3(np.array(R))
    k = 0.5 * (1.0 + theta * theta / 6.0) if theta < 1e-6 else theta / (2.0 * sin_t)
    return np.array([k * v[0], k * v[1], k * v[2]])


def bound_offset(dr: np.ndarray, bounds: np.ndarray | None) -> np.ndarray:
    """dr (6,) clamped to |dr_i| <= bounds_i (element-wise on the rotation vector's x, y and
    the translation; None: unchanged)."""
    if bounds is None:
        return dr
    return np.minimum(np.maximum(dr, -bounds), bounds)


def lower_bound_error(err: np.ndarray, direction: np.ndarray | None,
                      gains: GainArrays) -> np.ndarray:
    """The wrench error (6,) w^a - w^d ([moment; force]) of a reading that is only a LOWER
    BOUND along one wrench direction: err + e a, e >= 0 the extra force that closes the
    shortfall of the fed-back force axes (K_f > 0; the normal at a tactile limb).

    A saturated tactile cell reports its clip, not its force: the true wrench is the reading
    plus e >= 0 times the unit wrench `direction` a (6,) of a normal force at the saturated
    cells (ContactEstimator `saturation_wrench`). The sheet cannot tell e. A reading short of
    the desired normal force is then consistent with the desired force carried (the rest at
    the saturated cells), so the loop does not press for it (issue 14: under a 120 N push the
    knee pad stood on one corner cell reading 190 N while ~300 N were desired; the loop
    pressed and tilted the knee further until the robot fell). The moment error is the one
    left with that extra load at the saturated cells (where the reading says the load is). A
    reading ABOVE the desired force is acted on as before (the truth is higher still): e = 0.
    direction None or zero, or gains without force feedback: err unchanged.
    """
    if direction is None:
        return err
    a = np.asarray(direction, dtype=float)
    fed = np.r_[np.zeros(3), gains[2][3:] > 0.0]  # fed-back force axes
    aa = float(np.sum(fed * a * a))
    if not (np.isfinite(aa) and aa > 1e-12):
        return err
    e = max(0.0, -float(np.sum(fed * a * err)) / aa)
    return err + e * a


def damping_step(
    dr: np.ndarray, w_meas: np.ndarray, w_des: np.ndarray, gains: GainArrays, dt: float
) -> np.ndarray:
    """Eq. 10: the compliance offset (6,) [rad; m] after one period dt [s].

    dr, w_meas, w_des (6,) in the desired contact frame ([moment; force] about its origin
    [N m; N]); gains (K_d, K_s, K_f) diagonals in [angular; linear] order.
    """
    rate = offset_rate(dr, w_meas, w_des, gains)
    out = np.empty(6)
    out[:3] = _compose_rotvec(dt * rate[:3], dr[:3])
    out[3:] = dr[3:] + dt * rate[3:]
    return out


def compliance_pose(X_WD: np.ndarray, dr: np.ndarray) -> np.ndarray:
    """X_WC (4,4): the desired contact pose X_WD (4,4) displaced by the offset dr (6,)."""
    X = np.eye(4)
    R_WD = X_WD[:3, :3]
    X[:3, :3] = R_WD @ np.array(_exp_rows(*dr[:3].tolist()))
    X[:3, 3] = X_WD[:3, 3] + R_WD @ dr[3:]
    return X


def compliance_offset(X_WD: np.ndarray, X_WC: np.ndarray) -> np.ndarray:
    """Inverse of `compliance_pose`: dr (6,) = [log(R_WD^T R_WC); R_WD^T (p_WC - p_WD)]."""
    R_WD = X_WD[:3, :3]
    return np.concatenate([log_so3(R_WD.T @ X_WC[:3, :3]), R_WD.T @ (X_WC[:3, 3] - X_WD[:3, 3])])


def steady_state_offset(w_err: np.ndarray, gains: GainArrays) -> np.ndarray:
    """dr (6,) where eq. 9 is at rest for a constant error w^a - w^d: K_f e / K_s.

    Axes with K_s = 0 have no rest point unless K_f e = 0 (NaN there otherwise, 0 if K_f e = 0).
    """
    _, K_s, K_f = gains
    num = K_f * w_err
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(
            K_s > 0.0, num / np.where(K_s > 0.0, K_s, 1.0), np.where(num == 0.0, 0.0, np.nan)
        )


def delay_gain_scale(loop_delay: float, reference: float) -> float:
    """The K_f scale for a link's loop delay [s] (DampingConfig.reference_loop_delay):
    reference / loop_delay when the delay exceeds the reference, else 1; 1 when the delay is
    not known (NaN: before the first acknowledged command, or no robot link) or the
    reference is 0 (off)."""
    if not (reference > 0.0 and math.isfinite(loop_delay) and loop_delay > reference):
        return 1.0
    return reference / loop_delay
