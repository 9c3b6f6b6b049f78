"""When the tactile contact region replaces the planned polygon (paper III-A, IV-C), pure numpy.

Split from control/tactile.py (which re-exports it).

The paper takes the rectangle of the cells in contact and uses its corners in eq. 1 and 7 when
it differs much from the planned polygon. Taken at one tick this is a snapshot: at the impact
of a touch-down only one row of cells at the sheet's edge may be loaded, and the distributor
then plans the CoP in that strip (issue 14). The rule here therefore decides from a SETTLED
load and says how much it trusts the estimate:
- the rectangle comes from low-passed cell forces (ContactEstimator `region_filter_time`);
- "once" decides when the limb has been at full plan weight for `settle_time` (and
  t >= start_time), not at the first tick with loaded cells;
- a confidence in [0, 1] (`region_confidence`) combines the load (a light touch says little
  about where the load will be), its steadiness (filtered vs instantaneous total) and the
  sheet's trust (systems/sheet_health.py); below `min_confidence` the planned polygon is kept;
- the region used is never thinner than `min_width`: a thinner side is widened about its
  centre (`widen_to`). A narrow region is often the real contact (a thigh on a board's edge,
  a pad on a line), and the distributor must then plan the moments that region can give, so
  a narrow but confident estimate replaces the planned polygon;
- "continuous" follows the estimate with hysteresis and moves the corners at most
  `max_corner_speed`, so the distributor's constraints never jump.
"""

from dataclasses import dataclass

import numpy as np

from mcc_drake.control.tactile import ContactRegion, _require


@dataclass
class RegionUpdateConfig:
    """Rule for replacing a planned contact polygon by the tactile rectangle (section III-A).

    mode "off": never; "once": decide once per contact phase, at the first tick with
    t >= start_time once the limb has been at full weight for settle_time, and keep that
    polygon; "continuous": follow the settled rectangle while it differs (hysteresis, rate
    limit).
    """

    # "off" | "once" | "continuous".
    mode: str = "once"
    # [s] earliest time of the "once" decision on the scenario (simulation) clock, the clock
    # of Scenario.controller_start, not the motion clock (ContactRegionUpdate's Context time).
    start_time: float = 2.0
    # Minimum number of contact cells for the estimate to be trusted.
    min_cells: int = 2
    # The polygons differ when |log(area_est / area_plan)| > log(1 + area_tolerance) ...
    area_tolerance: float = 0.3
    # ... or when some vertex is farther than this from every vertex of the other [m].
    vertex_tolerance: float = 0.02
    # "continuous": stop replacing when both measures fall below hysteresis * tolerance.
    hysteresis: float = 0.5
    # [s] time at full plan weight before the region is decided: the impact of a touch-down
    # is over and the load has moved to where the balance puts it (the low-pass of the
    # estimator, 0.2 s, has then settled too).
    settle_time: float = 0.5
    # Smallest side of the region used, in cell pitches of the sheet (a thinner estimate is
    # widened to it about its centre): one row of cells with its half-pitch margins, the
    # narrowest contact the sheet can resolve.
    min_width_pitches: float = 1.0
    # Normal force [N] at which the load term of the confidence reaches 1.
    full_confidence_force: float = 30.0
    # Relative change of the total force (filtered vs now) at which the steadiness term is 0.
    steadiness_tolerance: float = 0.5
    # Below this confidence the planned polygon is kept, in (0, 1].
    min_confidence: float = 0.5
    # Largest speed of a corner of the region in use [m/s] ("continuous"; and, in every mode,
    # the return of a measured region to the planned polygon when the sheet degrades).
    max_corner_speed: float = 0.05

    def __post_init__(self) -> None:
        _require(
            self.mode in ("off", "once", "continuous"),
            "RegionUpdateConfig.mode",
            "one of off|once|continuous",
            self.mode,
        )
        _require(self.min_cells >= 1, "RegionUpdateConfig.min_cells", ">= 1", self.min_cells)
        for name in ("area_tolerance", "vertex_tolerance", "full_confidence_force",
                     "steadiness_tolerance", "max_corner_speed"):
            _require(getattr(self, name) > 0.0, f"RegionUpdateConfig.{name}", "> 0",
                     getattr(self, name))
        _require(
            0.0 < self.hysteresis <= 1.0,
            "RegionUpdateConfig.hysteresis",
            "in (0, 1]",
            self.hysteresis,
        )
        _require(self.settle_time >= 0.0, "RegionUpdateConfig.settle_time", ">= 0",
                 self.settle_time)
        _require(self.min_width_pitches >= 0.0, "RegionUpdateConfig.min_width_pitches", ">= 0",
                 self.min_width_pitches)
        _require(0.0 < self.min_confidence <= 1.0, "RegionUpdateConfig.min_confidence",
                 "in (0, 1]", self.min_confidence)


def polygon_area_xy(vertices: np.ndarray) -> float:
    """Shoelace area [m^2] of a polygon (k,3) projected on its frame's x-y plane."""
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def polygon_difference(est_C: np.ndarray, planned_C: np.ndarray) -> tuple[float, float]:
    """(|log area ratio|, symmetric vertex Hausdorff distance [m]) of two polygons in C."""
    a_est, a_plan = polygon_area_xy(est_C), polygon_area_xy(planned_C)
    log_ratio = abs(np.log(max(a_est, 1e-12) / max(a_plan, 1e-12)))
    d = np.linalg.norm(est_C[:, None, :2] - planned_C[None, :, :2], axis=2)
    return float(log_ratio), float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def region_sides(corners_C: np.ndarray) -> tuple[float, float]:
    """Lengths [m] of the two sides of a rectangle (4,3) given counter-clockwise."""
    return (float(np.linalg.norm(corners_C[1] - corners_C[0])),
            float(np.linalg.norm(corners_C[3] - corners_C[0])))


def widen_to(corners_C: np.ndarray, min_width: float) -> np.ndarray:
    """The rectangle (4,3) (counter-clockwise, sides 0-1 and 0-3) with every side shorter than
    min_width [m] widened to it about the rectangle's centre."""
    c = corners_C.mean(axis=0)
    out = corners_C.copy()
    for i in (1, 3):  # side 0-i, grown along its own direction
        d = corners_C[i] - corners_C[0]
        length = float(np.linalg.norm(d))
        if length >= min_width or min_width <= 0.0:
            continue
        u = d / length if length > 1e-12 else np.eye(3)[0 if i == 1 else 1]
        for k in range(4):
            along = (out[k] - c) @ u
            out[k] = out[k] + (np.sign(along) * 0.5 * min_width - along) * u
    return out


def region_confidence(region: ContactRegion, config: RegionUpdateConfig, *,
                      trust: float = 1.0, instantaneous_force: float | None = None) -> float:
    """Confidence in [0, 1] that `region` (from settled cell forces) is the real contact.

    Product of: load (normal force / full_confidence_force, capped at 1), steadiness
    (1 - |F_now - F_settled| / (steadiness_tolerance F_settled), >= 0; 1 when F_now is not
    given), the sheet's trust in [0, 1]; 0 with fewer than min_cells loaded cells.
    """
    if region.num_cells < config.min_cells or region.normal_force <= 0.0:
        return 0.0
    load = min(region.normal_force / config.full_confidence_force, 1.0)
    steady = 1.0
    if instantaneous_force is not None:
        rel = abs(instantaneous_force - region.normal_force) / region.normal_force
        steady = max(0.0, 1.0 - rel / config.steadiness_tolerance)
    return float(load * steady * min(max(trust, 0.0), 1.0))


@dataclass
class RegionUpdateState:
    """Memory of the rule: whether it is replacing, the decision taken ("once"), the polygon
    in use (corners_C (4,3) in C, None when the planned one), its confidence, and the time the
    limb has been at full plan weight [s]."""

    replacing: bool = False
    decided: bool = False
    corners_C: np.ndarray | None = None
    confidence: float = 0.0
    full_weight_time: float = 0.0


def _rate_limited(current: np.ndarray, target: np.ndarray, step: float) -> np.ndarray:
    """Each corner of `current` moved toward `target` by at most `step` [m]."""
    d = target - current
    n = np.linalg.norm(d, axis=1, keepdims=True)
    scale = np.where(n > step, step / np.maximum(n, 1e-15), 1.0)
    return current + scale * d


def region_update(
    state: RegionUpdateState,
    region: ContactRegion,
    planned_C: np.ndarray,
    t: float,
    config: RegionUpdateConfig,
    *,
    dt: float = 0.005,
    min_width: float = 0.0,
    trust: float = 1.0,
    instantaneous_force: float | None = None,
) -> tuple[RegionUpdateState, np.ndarray]:
    """Apply the rule once per tick of dt [s] while the limb is at full plan weight; returns
    (new state, polygon (k,3) in C to use now).

    planned_C (k,3) is the planned polygon in the contact frame C (see `vertices_to_frame`);
    region the settled estimate; trust the sheet's trust (a degraded sheet, trust < 1, makes
    the rule fall back to the planned polygon for the rest of the contact phase);
    instantaneous_force [N] the unfiltered total (steadiness), min_width [m] the smallest side
    of the region used (`widen_to`).
    """
    full_time = state.full_weight_time + dt
    if config.mode == "off":
        return RegionUpdateState(full_weight_time=full_time), planned_C
    if trust < 1.0:  # degraded sheet: planned polygon, no later decision in this phase
        # A region in use moves back to the planned polygon at max_corner_speed, not in one
        # tick: a sheet degrades in the middle of a disturbance (a push that saturates it), and
        # a jump of the distributor's and the MPC's constraints then would be one more
        # disturbance (issue 14: the knee's desired force jumped 260 -> 140 -> 280 N in 0.2 s).
        current = state.corners_C
        if current is None or current.shape != planned_C.shape:
            return RegionUpdateState(False, True, None, 0.0, full_time), planned_C
        corners = _rate_limited(current, planned_C, config.max_corner_speed * dt)
        if np.abs(corners - planned_C).max(initial=0.0) < 1e-9:
            return RegionUpdateState(False, True, None, 0.0, full_time), planned_C
        return RegionUpdateState(True, True, corners, 0.0, full_time), corners
    if config.mode == "once":
        if state.decided:
            state.full_weight_time = full_time
            return state, state.corners_C if state.replacing else planned_C
        if t < config.start_time or full_time < config.settle_time - 1e-9:
            return RegionUpdateState(full_weight_time=full_time), planned_C
    conf = region_confidence(region, config, trust=trust, instantaneous_force=instantaneous_force)
    differs = False
    estimate = region.corners_C
    if conf >= config.min_confidence and estimate.shape == planned_C.shape == (4, 3):
        estimate = widen_to(estimate, min_width)
        log_ratio, dist = polygon_difference(estimate, planned_C)
        tol_a, tol_d = np.log1p(config.area_tolerance), config.vertex_tolerance
        if state.replacing and config.mode == "continuous":
            tol_a, tol_d = config.hysteresis * tol_a, config.hysteresis * tol_d
        differs = log_ratio > tol_a or dist > tol_d
    if config.mode == "once":
        corners = estimate.copy() if differs else None
        return RegionUpdateState(differs, True, corners, conf, full_time), (
            corners if differs else planned_C)
    # continuous: move the polygon in use toward the target at a bounded corner speed.
    target = estimate if differs else planned_C
    current = state.corners_C if state.corners_C is not None else planned_C
    if current.shape != target.shape:
        current = target
    corners = _rate_limited(current, target, config.max_corner_speed * dt)
    at_planned = not differs and np.abs(corners - planned_C).max(initial=0.0) < 1e-9
    new = RegionUpdateState(differs, False, None if at_planned else corners, conf, full_time)
    return new, planned_C if at_planned else corners
