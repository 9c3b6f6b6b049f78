"""Evaluation metrics of a run: fall detection, feet-only ZMP, CoP and support margins.

All functions are pure (numpy). Wrenches are [moment; force] (Drake order) and are the wrench
applied by the environment on the robot.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull

from mcc_drake.errors import ConfigError


@dataclass
class FallCriteria:
    """When a run counts as a fall (METHOD.md §10: tilt over 30 deg or base out of a window)."""

    # Largest allowed tilt of the base z axis from the world z axis [deg], in (0, 90].
    max_tilt_deg: float = 30.0
    # Lowest allowed base (pelvis) height above the ground [m], >= 0.
    min_base_height: float = 0.45
    # Robot bodies allowed to touch the environment besides those in planned contact.
    allowed_contact_bodies: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not 0.0 < self.max_tilt_deg <= 90.0:
            raise ConfigError(f"fall.max_tilt_deg={self.max_tilt_deg} must be in (0, 90]")
        if not self.min_base_height >= 0.0:
            raise ConfigError(f"fall.min_base_height={self.min_base_height} must be >= 0")


def base_tilt_deg(R_WB: np.ndarray) -> float:
    """Angle between the base z axis and the world z axis [deg]."""
    return float(np.degrees(np.arccos(np.clip(R_WB[2, 2], -1.0, 1.0))))


def fall_reason(
    criteria: FallCriteria,
    R_WB: np.ndarray,
    p_WB: np.ndarray,
    touching_bodies: set[str] | frozenset[str],
    planned_bodies: set[str] | frozenset[str],
) -> str | None:
    """Why the robot has fallen, or None. `touching_bodies` are robot bodies touching the
    environment now; `planned_bodies` those allowed to (feet and planned contact links)."""
    tilt = base_tilt_deg(R_WB)
    if tilt > criteria.max_tilt_deg:
        return f"base tilt {tilt:.1f} deg > {criteria.max_tilt_deg:.1f} deg"
    if p_WB[2] < criteria.min_base_height:
        return f"base height {p_WB[2]:.3f} m < {criteria.min_base_height:.3f} m"
    allowed = set(planned_bodies) | set(criteria.allowed_contact_bodies)
    unplanned = sorted(set(touching_bodies) - allowed)
    if unplanned:
        return "unplanned contact of " + ", ".join(unplanned)
    return None


def cop_from_wrench(wrench_C: np.ndarray, min_normal_force: float = 1.0) -> np.ndarray | None:
    """Center of pressure (x, y) in a contact frame C whose z is the surface normal, from the
    wrench [moment about C origin; force] in C. None when the normal force is too small."""
    tau, f = wrench_C[:3], wrench_C[3:]
    if abs(f[2]) < min_normal_force:
        return None
    return np.array([-tau[1] / f[2], tau[0] / f[2]])


def feet_only_zmp(foot_wrenches_W: list[tuple[np.ndarray, np.ndarray]], min_fz: float = 10.0
                  ) -> np.ndarray | None:
    """ZMP on the ground plane z = 0 of the feet contact wrenches alone.

    foot_wrenches_W: per foot (p_WS sensor position (3,), wrench (6,) [moment about p_WS;
    force] in world). Returns (x, y) [m] or None when the feet carry less than min_fz [N].
    """
    tau = np.zeros(3)
    f = np.zeros(3)
    for p_WS, w in foot_wrenches_W:
        tau += w[:3] + np.cross(p_WS, w[3:])  # moment about the world origin
        f += w[3:]
    if f[2] < min_fz:
        return None
    # Moment about P = (x, y, 0) is tau - p x f; its horizontal part vanishes at the ZMP:
    # tau_x - y f_z = 0 and tau_y + x f_z = 0.
    return np.array([-tau[1] / f[2], tau[0] / f[2]])


def polygon_margin(point_xy: np.ndarray, vertices_xy: np.ndarray) -> float:
    """Signed distance [m] from a point to the edges of the convex hull of vertices:
    positive inside, negative outside."""
    hull = ConvexHull(vertices_xy)
    # hull.equations rows: n . x + d <= 0 inside, with unit outward normal n.
    dists = -(hull.equations[:, :2] @ point_xy + hull.equations[:, 2])
    return float(np.min(dists))


def rectangle_margin(point_xy: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Signed distance of a point to the edges of the axis-aligned rectangle [lo, hi]."""
    return float(min(point_xy[0] - lo[0], hi[0] - point_xy[0], point_xy[1] - lo[1],
                     hi[1] - point_xy[1]))
