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
    # while the balance puts ~320 N on it (the sheet is degraded at 8.47 s with this check; the
    # run still falls at 9.6 s, as without the check at 9.55 s, while the same push without
    # tactile data is withstood: README "Status"). False: no saturation check.
    saturation_check: bool = True
    # Tare: while the limb is out of contact (plan weight 0) and the sheet's total reading is
    # below tare_max_total [N], each cell's reading (up to tare_max_force [N]) is learned with
    # time constant tare_time_constant [s] and subtracted afterwards.
    tare: bool = True
    tare_time_constant: float = 0.5
    tare_max_force: float = 10.0
    tare_max_total: float = 40.0

    def __post_init__(self) -> None:
        for name in ("below_tolerance", "above_tolerance", "absolute_tolerance", "degrade_time",
                     "min_expected_force", "filter_time", "tare_max_force", "tare_max_total",
                     "settle_time"):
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
# full plan weight [s]].
LIMB_STATE = 8


def initial_limb_state() -> np.ndarray:
    return np.array([1.0, 0.0, 0.0, np.nan, 0.0, np.nan, np.nan, 0.0])


def health_step(x: np.ndarray, *, t: float, dt: float, weight: float, measured: float,
                expected: float, faulty_fraction: float,
                config: SheetHealthConfig, saturated: bool = False) -> np.ndarray:
    """Next per-limb state (LIMB_STATE,) after one period dt [s] at time t [s].

    weight: the limb's plan weight (0 resets the phase: trust back to 1, timers cleared);
    measured / expected: the sheet's pressing normal force and the balance estimate [N];
    faulty_fraction: masked cells / cells; saturated: a cell reads its saturation force.
    """
    x = np.array(x, dtype=float)
    if weight <= 0.0:
        return initial_limb_state()
    alpha = dt / (config.filter_time + dt)
    for k, v in ((5, measured), (6, expected)):
        x[k] = v if not np.isfinite(x[k]) else x[k] + alpha * (v - x[k])
    x[7] = x[7] + dt if weight >= 1.0 else 0.0
    if config.enabled and x[2] < 0.5:
        reason = 0
        if faulty_fraction > config.max_faulty_fraction:
            reason = 3
        elif saturated and config.saturation_check:
            reason = 4
        elif (x[7] >= config.settle_time - 1e-9
              and max(x[6], x[5]) >= config.min_expected_force):
            reason = disagreement(x[5], x[6], config)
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
