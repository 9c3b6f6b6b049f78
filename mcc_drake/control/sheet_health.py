"""Is a tactile sheet telling the truth? Pure numpy checks behind systems/sheet_health.py.

The cell-level monitor (control/tactile_faults.py) masks cells that misbehave on their own:
NaN, dead inside the load, stuck, noisy. What it cannot see is a sheet whose cells all look
plausible but whose total is wrong: three dead cells that carried the whole load of a pad
landing on an edge read "no contact" (issue 14: 1-8 N read against 43-85 N desired, the force
loop then pushed the knee down until the robot fell). The rest of the robot knows better. By
Newton, the contact forces on the robot sum to m (c'' + g e_z); subtracting the feet's F/T
readings and the other contacts (measured where a sensor exists, else their desired force)
leaves what this sheet should carry. Its normal component is compared with the sheet's
reading; a persistent disagreement beyond a tolerance marks the sheet DEGRADED for the rest
of the contact phase: its trust ramps smoothly to 0 (the limb's damping control blends to the
no-tactile gains) and its contact region falls back to the planned polygon.

The same balance gives the moment this sheet should carry (issue 14 item 3): the contact
moments about the CoM sum to the rate of the centroidal angular momentum, which is neglected
here (a quasi-static posture: L' is a few N m, against the ~100 N m the contact forces make
about the CoM); subtracting the other contacts' moments leaves this contact's, and the centre
of pressure of that residual wrench on the contact plane is compared with the sheet's own CoP.

A per-cell zero-point drift (bias) is removed by a tare while the limb is out of contact:
the e-skin's usual practice of zeroing before touch-down.
"""

from dataclasses import dataclass

import numpy as np

from mcc_drake.errors import ConfigError

GRAVITY = 9.81  # [m/s^2], the value of the centroidal model

# Why a sheet was degraded (the `reason` code of the status).
REASONS = {
    0: "healthy",
    1: "normal force below the balance estimate",
    2: "normal force above the balance estimate",
    3: "too many faulty cells",
    4: "cells saturated: the reading is only a lower bound",
    5: "centre of pressure away from the balance estimate",
}


@dataclass
class SheetHealthConfig:
    """When a tactile sheet is declared degraded, and how its limb falls back."""

    # False: never degrade (trust stays 1; the tare still runs if `tare`).
    enabled: bool = True
    # The sheet disagrees when measured < (1 - below_tolerance) expected - absolute_tolerance
    # or measured > (1 + above_tolerance) expected + absolute_tolerance [N] ... The balance
    # estimate carries the errors of the other contacts' forces (a contact without a sensor
    # counts with its desired force), of the CoM acceleration and of the feet F/T (~15 N). A
    # sheet covers only part of its link's contact surface and legitimately reads LESS than
    # the link carries: in the healthy runs the knee sheet reads 62-87 % of the balance
    # estimate, the sitting thighs' sheets 30-50 % (the rest of the thigh links' contact is
    # beside the cells). So only a sheet that sees almost nothing of a load the balance puts
    # on it (below 20 %: the dead cells under a point load, 1-8 N against ~80 N; a
    # knee slid off its sheet, 14 N against 290 N) is degraded from below; three dead cells
    # inside a spread load (130 N against 240 N) are not distinguishable from the coverage and
    # stay trusted. Reading MORE
    # than the balance allows has no such excuse (biased or stuck cells): 30 %, which covers
    # a +20 % gain error.
    below_tolerance: float = 0.8
    above_tolerance: float = 0.3
    absolute_tolerance: float = 15.0
    # ... for longer than degrade_time [s] (an impact or a push is a transient, not a fault).
    degrade_time: float = 0.3
    # The check starts after the limb has been at full plan weight for this long [s]: during
    # a touch-down the balance estimate lags (filtered CoM acceleration of a kinematic
    # estimate, the load moving between the limbs) by hundreds of newtons for ~0.3 s.
    settle_time: float = 0.5
    # The check runs only while the limb is at full plan weight and the balance says it
    # carries at least this much [N] (a lightly loaded contact has nothing to compare).
    min_expected_force: float = 30.0
    # Time [s] over which the trust of a degraded sheet ramps from 1 to 0 (a smooth blend of
    # the damping gains to the no-tactile ones, no step in the compliance rate).
    blend_time: float = 0.5
    # Time constant [s] of the low-pass on the measured and expected normal forces and on the
    # CoM acceleration (differentiated estimated velocity).
    filter_time: float = 0.1
    # Degrade also when more than this fraction of the sheet's cells is masked as faulty.
    max_faulty_fraction: float = 0.5
    # Degrade also when a loaded cell reads its saturation force (TactileCalibration.
    # saturation_force) for longer than degrade_time: a saturated cell reports a lower bound,
    # not the force, so the measured wrench is then wrong in both magnitude and CoP: the force
    # loop would drive the limb toward a reading that cannot reach the desired force. Seen in
    # the knee run under a 120 N front push: the pad rests on one corner cell pinned at 190 N
    # while the balance puts ~320 N on it (the sheet is degraded at 8.45 s with this check; the
    # force loop also takes a saturated reading as a lower bound from the first tick,
    # control/damping.py lower_bound_error; the run still falls at 10.1 s while the same push
    # without tactile feedback is withstood: README "Status"). False: no saturation check.
    saturation_check: bool = True
    # Tare: while the limb is out of contact (plan weight 0) and the sheet's total reading is
    # below tare_max_total [N], each cell's reading (up to tare_max_force [N]) is learned with
    # time constant tare_time_constant [s] and subtracted afterwards.
    tare: bool = True
    tare_time_constant: float = 0.5
    tare_max_force: float = 10.0
    tare_max_total: float = 40.0
    # CoP check (reason 5): the sheet's centre of pressure (from the ContactEstimator's
    # measured wrench) against the CoP of the residual wrench the balance leaves to the
    # contact, both on the contact plane of the planned limb frame. Only a disagreement the
    # other errors cannot explain counts; the tolerance [m] is cop_tolerance
    # + (1 - r) cop_uncovered_distance, r = sheet / balance normal force in [0, 1]:
    #  - cop_tolerance, the balance's own error: the CoM estimate error e_c times the force
    #    ratio (the residual moment carries e_c x m g, a CoP error e_c m g / f_n;
    #    knee-contact: e_c up to 1.6 cm lateral, m g / f_n ~ 612 / 245 N: ~4 cm), the
    #    neglected L' and the feet F/T moment errors (a few N m over ~250 N: ~1 cm), the
    #    limb's compliance offset from its planned frame where the balance CoP is taken
    #    (~1 cm) and the lag of c'' and L' while the load still settles at the check's start
    #    (knee-contact: the disagreement peaks at 5.5 cm in the 0.3 s after settle_time, then
    #    stays below 2 cm): 0.10 m;
    #  - the link's contact surface beyond the sheet: the part (1 - r) of the load the sheet
    #    does not see presses beside its cells, up to cop_uncovered_distance from its CoP,
    #    and moves the link's CoP by up to (1 - r) times that (the healthy knee sheet reads
    #    62-87 %, the sitting thighs' sheets 10-80 %: their pads are wider than the sheets and
    #    the seat carries only the middle of them; measured thigh disagreement 4.6 cm median,
    #    7.7 cm max at r = 0.41): 0.10 m, about a pad's width.
    # A CoP, unlike a force, cannot leave its sheet, so on the 7 x 9 cm knee sheet this check
    # sees only a balance CoP well off the sheet (the load taken beside it); a bias inside
    # the sheet (<= 4.4 cm from its centre) is not distinguishable from these errors.
    # The check runs only where a CoP is defined and settled: after settle_time at full
    # weight, with the balance normal force above cop_min_balance_force [N] (the e_c term
    # grows as 1 / f_n: ~6.5 cm at 150 N) and the sheet's reading above cop_min_sheet_force
    # [N] (a few cells above the estimator's 3 N contact threshold).
    # Off by default, as measured (robustness set, 2026-12-17): it caught none of the
    # injected faults (dead, stuck, noisy, biased cells, gain errors are all found by the
    # force and cell checks first) and it degraded healthy knee sheets under base pushes
    # (back 60 N, -100 N, +110 N: a push is an unmeasured external force and makes L' large,
    # both of which the balance's residual moment leaves out), which turns tactile feedback
    # off exactly when a push needs it. On (controller.tactile.health.cop_check=true) it
    # still guards against a sheet whose load sits well off its cells in quiet phases.
    cop_check: bool = False
    cop_tolerance: float = 0.10
    cop_uncovered_distance: float = 0.10
    cop_min_balance_force: float = 150.0
    cop_min_sheet_force: float = 30.0

    def __post_init__(self) -> None:
        for name in ("below_tolerance", "above_tolerance", "absolute_tolerance", "degrade_time",
                     "min_expected_force", "filter_time", "tare_max_force", "tare_max_total",
                     "settle_time", "cop_tolerance", "cop_uncovered_distance",
                     "cop_min_balance_force",
                     "cop_min_sheet_force"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ConfigError(f"SheetHealthConfig.{name} = {value!r}: must be >= 0")
        for name in ("blend_time", "tare_time_constant"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ConfigError(f"SheetHealthConfig.{name} = {value!r}: must be > 0 s")
        if not self.below_tolerance <= 1.0:
            raise ConfigError(f"SheetHealthConfig.below_tolerance = {self.below_tolerance!r}: "
                              "must be in [0, 1]")
        if not 0.0 < self.max_faulty_fraction <= 1.0:
            raise ConfigError("SheetHealthConfig.max_faulty_fraction = "
                              f"{self.max_faulty_fraction!r}: must be in (0, 1]")


def expected_normal_force(mass: float, com_acceleration_W: np.ndarray, normal_W: np.ndarray,
                          other_forces_W: list[np.ndarray]) -> float:
    """Pressing normal force [N] the balance leaves to a sheet of outward normal normal_W.

    m (c'' + g e_z) is the sum of the contact forces on the robot (W); the other contacts'
    forces on the robot are subtracted; the sheet's force on the robot points into the skin,
    so its pressing magnitude is the component along -normal_W.
    """
    total = mass * (np.asarray(com_acceleration_W, dtype=float) + [0.0, 0.0, GRAVITY])
    rest = np.sum(other_forces_W, axis=0) if other_forces_W else np.zeros(3)
    return float(-np.asarray(normal_W, dtype=float) @ (total - rest))


def cop_of_wrench(w_C: np.ndarray) -> np.ndarray:
    """CoP (2,) [m] on the plane z = 0 of C of a wrench [moment about C's origin; force] (C).

    A force f at p = (x, y, 0) makes the moment p x f, so n_x = y f_z and n_y = -x f_z; NaN
    when f_z = 0 (no CoP: the caller requires a normal force large enough).
    """
    w = np.asarray(w_C, dtype=float)
    if not abs(w[5]) > 1e-9:
        return np.full(2, np.nan)
    return np.array([-w[1] / w[5], w[0] / w[5]])


def residual_wrench_C(mass: float, com_W: np.ndarray, com_acceleration_W: np.ndarray,
                      X_WC: np.ndarray, other_wrenches_W: list[tuple]) -> np.ndarray:
    """Wrench (6,) [moment about C's origin; force] in C the balance leaves to contact C.

    The contact forces sum to m (c'' + g e_z) and their moments about the CoM c to L' ~ 0
    (neglected: quasi-static). other_wrenches_W: (p_W (3,), moment about p_W (3,), force
    (3,)) in W of every other contact on the robot.
    """
    c = np.asarray(com_W, dtype=float)
    f = mass * (np.asarray(com_acceleration_W, dtype=float) + [0.0, 0.0, GRAVITY])
    n_c = np.zeros(3)  # about the CoM
    for p, n, f_i in other_wrenches_W:
        f_i = np.asarray(f_i, dtype=float)
        f = f - f_i
        n_c = n_c - np.asarray(n, dtype=float) - np.cross(np.asarray(p, dtype=float) - c, f_i)
    X = np.asarray(X_WC, dtype=float)
    R, p_C = X[:3, :3], X[:3, 3]
    n_at_C = n_c + np.cross(c - p_C, f)
    return np.concatenate([R.T @ n_at_C, R.T @ f])


def disagreement(measured: float, expected: float, config: SheetHealthConfig) -> int:
    """Reason code (REASONS) when measured and expected normal forces [N] disagree, else 0."""
    e = max(expected, 0.0)
    if measured < (1.0 - config.below_tolerance) * e - config.absolute_tolerance:
        return 1
    if measured > (1.0 + config.above_tolerance) * e + config.absolute_tolerance:
        return 2
    return 0


# Per-limb state: [trust, disagreement time [s], degraded, time degraded [s] (NaN: never),
# reason, filtered measured [N], filtered expected [N] (NaN until the first sample), time at
# full plan weight [s], filtered CoP disagreement (sheet - balance) (2,) [m] in C (NaN while
# no CoP is defined)].
LIMB_STATE = 10


def initial_limb_state() -> np.ndarray:
    return np.array([1.0, 0.0, 0.0, np.nan, 0.0, np.nan, np.nan, 0.0, np.nan, np.nan])


def cop_tolerance(x: np.ndarray, config: SheetHealthConfig) -> float:
    """CoP tolerance [m] of a limb state: the balance's error plus the uncovered part."""
    r = x[5] / x[6] if np.isfinite(x[5]) and np.isfinite(x[6]) and x[6] > 0.0 else 0.0
    return config.cop_tolerance + (1.0 - min(max(r, 0.0), 1.0)) * config.cop_uncovered_distance


def cop_distance(x: np.ndarray) -> float:
    """|filtered CoP disagreement| [m] of a limb state, NaN while the check does not apply."""
    return float(np.hypot(x[8], x[9]))


def health_step(x: np.ndarray, *, t: float, dt: float, weight: float, measured: float,
                expected: float, faulty_fraction: float,
                config: SheetHealthConfig, saturated: bool = False,
                cop_offset=None) -> np.ndarray:
    """Next per-limb state (LIMB_STATE,) after one period dt [s] at time t [s].

    weight: the limb's plan weight (0 resets the phase: trust back to 1, timers cleared);
    measured / expected: the sheet's pressing normal force and the balance estimate [N];
    faulty_fraction: masked cells / cells; saturated: a cell reads its saturation force;
    cop_offset: the sheet's CoP minus the balance's (2,) [m] on the contact plane this tick
    (None / NaN: not available).
    """
    x = np.array(x, dtype=float)
    if weight <= 0.0:
        return initial_limb_state()
    alpha = dt / (config.filter_time + dt)
    for k, v in ((5, measured), (6, expected)):
        x[k] = v if not np.isfinite(x[k]) else x[k] + alpha * (v - x[k])
    x[7] = x[7] + dt if weight >= 1.0 else 0.0
    d = np.full(2, np.nan) if cop_offset is None else np.asarray(cop_offset, dtype=float)
    if (config.cop_check and np.isfinite(d).all() and x[7] >= config.settle_time - 1e-9
            and x[6] >= config.cop_min_balance_force and x[5] >= config.cop_min_sheet_force):
        x[8:10] = d if not np.isfinite(x[8:10]).all() else x[8:10] + alpha * (d - x[8:10])
    else:
        x[8:10] = np.nan
    if config.enabled and x[2] < 0.5:
        reason = 0
        if faulty_fraction > config.max_faulty_fraction:
            reason = 3
        elif saturated and config.saturation_check:
            reason = 4
        elif (x[7] >= config.settle_time - 1e-9
              and max(x[6], x[5]) >= config.min_expected_force):
            reason = disagreement(x[5], x[6], config)
            if not reason and cop_distance(x) > cop_tolerance(x, config):
                reason = 5
        x[1] = x[1] + dt if reason else 0.0
        if reason and x[1] >= config.degrade_time:
            x[2], x[3], x[4] = 1.0, t, float(reason)
    if x[2] > 0.5:
        x[0] = max(0.0, x[0] - dt / config.blend_time)
    return x


def tare_step(bias: np.ndarray, forces: np.ndarray, weight: float, dt: float,
              config: SheetHealthConfig) -> np.ndarray:
    """Next per-cell bias estimate (n,) [N] from the raw cell forces (n,) [N]."""
    if not config.tare or weight > 0.0 or float(forces.sum()) > config.tare_max_total:
        return bias
    alpha = dt / (config.tare_time_constant + dt)
    target = np.minimum(forces, config.tare_max_force)
    return bias + alpha * (target - bias)
