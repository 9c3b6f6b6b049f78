"""External force on the robot from the measured contact wrenches (an addition to the paper).

The stabilizer (eq. 5-6) asks the contacts for the planned resultant plus a PD term on the
CoM and base errors. An unmeasured push is carried by the contacts at once, but the
stabilizer sees it only once the CoM and the base have moved; until then each limb's damping
loop treats its share of the push as a distribution error and fights it. On knee-contact,
+120 N at the base loaded the knee 45 N above its desired force within 0.1 s; its normal loop
lifted the knee 3-5 mm to "unload" it, which pitched the robot forward over its toe (README
Status). Estimating the push lets the stabilizer ask the contacts for it.

The estimate: the robot's linear momentum balance, m a = sum_i f_i + m g + F, with F the
external force, taken to act at the CoM (no moment about it), and the angular one about the
CoM quasi-static (sum_i (p_i - c) x f_i + tau_i = 0 with F through the CoM). Feet (6-axis
sensors) give f_i and tau_i; a flat tactile sheet gives only its normal force and tilt
moments, its tangential (friction) force t_i is unknown. The push is what the sheets' friction
carries, so F and the t_i are solved together from the six equations (least squares). With
two or more loaded sheets (7+ unknowns) a push and the sheets' frictions cannot be told apart
(the least-squares ridge would take the frictions for a push): `observable` says so and the
observer then makes no estimate. Frames: each limb's wrench (6,) [moment about its frame
origin; force] in its desired contact frame D (R_WD, p_WD), as the damping control receives it.
"""

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from mcc_drake.errors import ConfigError

GRAVITY_W = np.array([0.0, 0.0, -9.81])


@dataclass
class DisturbanceObserverConfig:
    """Settings of the external-force estimate and its use by the stabilizer."""

    # Off: the stabilizer asks for the planned wrench only (the paper's eq. 6). Off by
    # default: its assumptions (a quasi-static push through the CoM, every contact's load
    # measured, the sheet's normal force read right) are checked closed loop on knee-contact
    # (on there), not in the elbow-wall walk, where its residual without any push is 20-25 N
    # rms with 60-80 N peaks (the elbow stepping and sliding along the wall).
    enabled: bool = False
    # Low-pass time constant [s] of the estimate: the static part (the contact wrenches) and
    # the momentum part (m times the derivative of the low-passed CoM velocity) pass the same
    # first-order filter, so a tracked acceleration leaves no residual (a momentum
    # observer). 30 ms: a push's first 0.1 s is what matters (the knee's loop moved it 3-5 mm
    # in 0.2 s).
    time_constant: float = 0.03
    # The fraction of the estimate compensated per axis (W x, y, z; in [0, 1]). The vertical
    # is off: there the estimate
    # is dominated by the mass model and the vertical CoM acceleration of a swinging leg
    # (50-100 N on knee-contact's swing), and the stabilizer's stiff CoM-height gain holds the
    # vertical balance; the paper's disturbances are horizontal pushes.
    axes: list[float] = field(default_factory=lambda: [1.0, 1.0, 0.0])
    # Per axis, estimates below this [N] are model error, not a push: without any push on
    # knee-contact the horizontal residual was 2-10 N rms in every phase, 46 N at most (the
    # CoM shifts' transients; the mass model, the sheet's calibration); only the excess is
    # compensated (soft threshold).
    dead_band: float = 20.0
    # Upper bound [N] of the compensated force per axis (a plausible push; the paper's largest
    # is 100 N): a wrong estimate cannot ask the contacts for more.
    max_force: float = 250.0
    # While a sheet in contact is saturated or not trusted (its normal force is then a lower
    # bound or unknown) the estimate is not updated and decays to zero with this time
    # constant [s]. While a contact is being made or broken (its plan weight ramping) it is
    # held: an impact's momentum rate is not in the quasi-static moment balance.
    invalid_decay_time: float = 0.5
    # Ridge weight on the sheets' tangential forces [-] (relative to the 1 N equations).
    tangential_ridge: float = 1e-3
    # Plausibility: the estimate is a quasi-static push (the contacts carry it, the CoM
    # barely accelerates). A vertical residual above max_vertical_residual [N] says that a
    # contact does not measure the load it carries (a sheet's partial coverage, the pad on an
    # edge: knee-contact seed 1, the sheet read 128 N of the knee's ~240 N, a 111 N vertical
    # residual that the solution turned into a 40 N "push" backwards) or that the motion is
    # not quasi-static (a foot's impact in the elbow-wall walk: 1130 N on the feet, residuals
    # of 200-500 N); so does |m a| above max_dynamic_force [N]. Either: no update, the
    # estimate decays. Without a push the vertical residual stayed below 25 N in the
    # balancing phases.
    max_vertical_residual: float = 60.0
    max_dynamic_force: float = 60.0
    # After a contact has been made or broken (its plan weight ramp ended), the estimate
    # stays held this long [s]: the impact or lift-off transient and the state estimator's
    # anchor switch (measured on knee-contact: a 50-80 N spike at the left foot's lift-off).
    transition_hold: float = 0.1

    def __post_init__(self) -> None:
        for name in ("time_constant", "invalid_decay_time"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ConfigError(f"DisturbanceObserverConfig.{name} = {value!r}: must be > 0 s")
        for name in ("dead_band", "max_force", "tangential_ridge", "transition_hold",
                     "max_vertical_residual", "max_dynamic_force"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ConfigError(f"DisturbanceObserverConfig.{name} = {value!r}: must be >= 0")
        axes = np.asarray(self.axes, dtype=float)
        if axes.shape != (3,) or not ((axes >= 0.0) & (axes <= 1.0)).all():
            raise ConfigError(f"DisturbanceObserverConfig.axes = {self.axes!r}: three"
                              " fractions in [0, 1]")


@dataclass
class MeasuredContact:
    """One contact's measurement: wrench (6,) [moment about p_WD; force] in D; R_WD (3, 3),
    p_WD (3,); sheet: True for a flat tactile sheet (force along D's z and moments about D's
    x, y only; its tangential force is unknown)."""

    wrench_D: np.ndarray
    R_WD: np.ndarray
    p_WD: np.ndarray
    sheet: bool


def observable(contacts: list[MeasuredContact]) -> bool:
    """Whether a push through the CoM can be told from the contacts' unmeasured frictions:
    at most one flat sheet among them (2 + 3 unknowns for the 6 balance equations)."""
    return sum(k.sheet for k in contacts) <= 1


def external_force(contacts: list[MeasuredContact], com_W: np.ndarray, mass: float,
                   com_acceleration_W: np.ndarray, ridge: float = 1e-3) -> np.ndarray:
    """The external force F (3,) [N] in W through the CoM that, with the measured contact
    wrenches and the sheets' unknown tangential forces, balances m a (force) and a zero rate
    of angular momentum about the CoM (least squares; see the module doc)."""
    c = np.asarray(com_W, dtype=float)
    known = np.zeros(6)  # [moment about c; force] of the measured parts, W
    columns = []
    for k in contacts:
        w = np.asarray(k.wrench_D, dtype=float)
        R, p = np.asarray(k.R_WD, dtype=float), np.asarray(k.p_WD, dtype=float)
        tau_D, f_D = w[:3].copy(), w[3:].copy()
        if k.sheet:  # only the normal force and the tilt moments are measured
            f_D[:2] = 0.0
            tau_D[2] = 0.0
        f, r = R @ f_D, p - c
        known[:3] += R @ tau_D + np.cross(r, f)
        known[3:] += f
        if k.sheet:  # its friction acts where its load is: at the sheet's CoP
            cop_D = (np.array([-tau_D[1] / f_D[2], tau_D[0] / f_D[2], 0.0])
                     if abs(f_D[2]) > 1e-9 else np.zeros(3))
            r_cop = r + R @ cop_D
            for axis in (0, 1):
                e = R[:, axis]
                columns.append(np.r_[np.cross(r_cop, e), e])
    n_t = len(columns)
    for axis in range(3):  # F at the CoM: no moment
        columns.append(np.r_[np.zeros(3), np.eye(3)[axis]])
    A = np.array(columns).T  # (6, n_t + 3)
    rhs = np.r_[np.zeros(3), mass * (np.asarray(com_acceleration_W, float) - GRAVITY_W)] - known
    if ridge > 0.0 and n_t:
        reg = np.zeros((n_t + 3, n_t + 3))
        reg[np.arange(n_t), np.arange(n_t)] = np.sqrt(ridge)
        A = np.vstack([A, reg[:n_t]])
        rhs = np.r_[rhs, np.zeros(n_t)]
    x, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    return x[n_t:]


def lowpass_alpha(dt: float, tau: float) -> float:
    """Step weight of a first-order low-pass of time constant tau over dt (as damping's)."""
    return dt / (tau + dt)


def compensated_force(estimate: np.ndarray, config: DisturbanceObserverConfig) -> np.ndarray:
    """The part of the estimate the stabilizer compensates: per axis, the dead band removed
    (soft threshold) and clipped to +-max_force."""
    e = np.asarray(estimate, dtype=float)
    shrunk = np.sign(e) * np.maximum(np.abs(e) - config.dead_band, 0.0)
    return np.clip(shrunk, -config.max_force, config.max_force) * np.asarray(config.axes, float)


@njit(cache=True, error_model="numpy")
def external_force_kernel(wrenches, rotations, positions, sheet, com, mass, accel, ridge,
                          out):
    """`external_force` compiled (the same equations, normal equations instead of lstsq):
    wrenches (n, 6) in D, rotations (n, 3, 3) R_WD, positions (n, 3) p_WD, sheet (n,) bool,
    com (3,), accel (3,); the force into out (3,). At most one sheet (`observable`)."""
    known = np.zeros(6)
    cols = np.zeros((6, 5))
    n_t = 0
    for k in range(wrenches.shape[0]):
        R, w = rotations[k], wrenches[k]
        tau_D = w[:3].copy()
        f_D = w[3:].copy()
        if sheet[k]:
            f_D[0] = 0.0
            f_D[1] = 0.0
            tau_D[2] = 0.0
        f = R @ f_D
        tau = R @ tau_D
        r = positions[k] - com
        known[0] += tau[0] + r[1] * f[2] - r[2] * f[1]
        known[1] += tau[1] + r[2] * f[0] - r[0] * f[2]
        known[2] += tau[2] + r[0] * f[1] - r[1] * f[0]
        known[3:] += f
        if sheet[k] and n_t == 0:
            cop = np.zeros(3)
            if abs(f_D[2]) > 1e-9:
                cop[0], cop[1] = -tau_D[1] / f_D[2], tau_D[0] / f_D[2]
            rc = r + R @ cop
            for axis in range(2):
                e = R[:, axis]
                cols[0, n_t] = rc[1] * e[2] - rc[2] * e[1]
                cols[1, n_t] = rc[2] * e[0] - rc[0] * e[2]
                cols[2, n_t] = rc[0] * e[1] - rc[1] * e[0]
                cols[3:, n_t] = e
                n_t += 1
    m = n_t + 3
    for axis in range(3):
        cols[3 + axis, n_t + axis] = 1.0
    A = np.ascontiguousarray(cols[:, :m])
    rhs = np.zeros(6)
    for i in range(3):
        rhs[3 + i] = mass * (accel[i] - GRAVITY_W[i])
    rhs -= known
    At = np.ascontiguousarray(A.T)
    H = At @ A
    for i in range(n_t):
        H[i, i] += ridge
    x = np.linalg.solve(H, At @ rhs)
    out[:] = x[n_t:]


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernel with DisturbanceObserver's types."""
    out = np.zeros(3)
    R = np.eye(3).reshape(1, 3, 3).repeat(2, axis=0)
    external_force_kernel(np.zeros((2, 6)) + np.r_[0, 0, 0, 0, 0, 300.0], R, np.zeros((2, 3)),
                          np.array([False, True]), np.zeros(3), 62.4, np.zeros(3), 1e-3, out)
