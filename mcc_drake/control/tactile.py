"""Distributed tactile sensing (paper eq. 11, section IV-C; METHOD.md §7), pure numpy.

Frames and signs (read this before using any function here):
- L is the link frame, S the sheet frame (`TactileSheet.X_LS`), C the limb's contact frame
  (`LIMB_FRAMES[limb] = (link, X_LC)`), whose z axis is the OUTWARD skin normal.
- Each cell s has a position xi_s and an outward unit normal n_s. A cell measures only the
  normal pressure, so the force the environment applies ON the robot at cell s is
  f_s * nu_s with nu_s = -n_s (it pushes INTO the skin). The paper's nu in eq. 11 is this
  inward direction. Consequently a pressing contact gives a NEGATIVE force z in C.
- Wrenches are [moment; force] (Drake order), the paper writes [force; moment].
- `ContactConstraint` (control/contact.py) uses the opposite normal: its R_WC has z INTO the
  robot. `limb_to_constraint_rotation` and `flip_contact_normal` convert between the two;
  both are a rotation by pi about the x axis, R = diag(1, -1, -1).

Pipeline: raw intensity -> `calibrate` (f_tau) -> fault masking (NaN, dead, stuck cells; the
`TactileArray` system keeps the monitor state) -> `tactile_wrench` (eq. 11) and
`contact_rectangle` (region) -> `RegionUpdateRule` decides whether the estimated rectangle
replaces the planned polygon. `simulate_raw_intensities` is the inverse path for simulators.
"""

from dataclasses import dataclass, field

import numpy as np

from mcc_drake.control.so3 import cross
from mcc_drake.errors import ConfigError, SensorError

# Rotation by pi about x: maps the limb contact frame (z out of the skin) to the
# ContactConstraint frame (z into the robot) and back (it is its own inverse).
R_FLIP_NORMAL = np.diag([1.0, -1.0, -1.0])


def _require(ok: bool, name: str, allowed: str, value: object) -> None:
    if not ok:
        raise ConfigError(f"{name} = {value!r}: must be {allowed}")


# --------------------------------------------------------------------------------------------
# Calibration f_tau and its inverse
# --------------------------------------------------------------------------------------------
@dataclass
class TactileCalibration:
    """Linear intensity-to-force map f_tau(tau) = gain * (tau - offset), clipped to [0, sat].

    The paper identifies f_tau by a linear fit against a force gauge (section V-A).
    """

    # Force per raw intensity unit [N / unit], > 0.
    gain: float = 0.05
    # Raw reading of an unloaded cell [unit].
    offset: float = 100.0
    # Largest force a cell reports [N], > 0; calibrated forces are clipped to it.
    saturation_force: float = 190.0

    def __post_init__(self) -> None:
        _require(self.gain > 0.0, "TactileCalibration.gain", "> 0", self.gain)
        _require(np.isfinite(self.offset), "TactileCalibration.offset", "finite", self.offset)
        _require(
            self.saturation_force > 0.0,
            "TactileCalibration.saturation_force",
            "> 0",
            self.saturation_force,
        )


def calibrate(raw: np.ndarray, cal: TactileCalibration) -> np.ndarray:
    """Cell forces [N] (n,) from raw intensities (n,) via f_tau; NaN/inf raw give NaN."""
    raw = np.asarray(raw, dtype=float)
    # minimum(maximum()) is np.clip's arithmetic without its per-call dispatch overhead.
    with np.errstate(invalid="ignore"):
        f = np.minimum(np.maximum(cal.gain * (raw - cal.offset), 0.0), cal.saturation_force)
    return np.where(np.isfinite(raw), f, np.nan)


def inverse_calibrate(forces: np.ndarray, cal: TactileCalibration) -> np.ndarray:
    """Raw intensities (n,) that `calibrate` maps back to `forces` [N] (clipped to [0, sat])."""
    f = np.minimum(np.maximum(np.asarray(forces, dtype=float), 0.0), cal.saturation_force)
    return cal.offset + f / cal.gain


# --------------------------------------------------------------------------------------------
# Sensor model for simulators (the forward path: true cell forces -> raw intensities)
# --------------------------------------------------------------------------------------------
@dataclass
class TactileSensorModel:
    """Imperfections a simulated tactile sheet adds to the ideal inverse calibration."""

    # Standard deviation of additive Gaussian noise on the raw reading [unit], >= 0.
    noise_std: float = 0.0
    # Quantization step of the raw reading [unit], >= 0 (0 disables).
    quantization: float = 1.0
    # Largest raw reading (ADC full scale) [unit]; readings are clipped to [0, raw_max].
    raw_max: float = 4095.0
    # Cells that always read the unloaded value (indices into the sheet's cells).
    dead_cells: list[int] = field(default_factory=list)
    # Cells that read NaN (a broken channel).
    nan_cells: list[int] = field(default_factory=list)
    # Cells frozen at `stuck_value` whatever the load.
    stuck_cells: list[int] = field(default_factory=list)
    # Raw reading of the stuck cells [unit].
    stuck_value: float = 500.0

    def __post_init__(self) -> None:
        _require(self.noise_std >= 0.0, "TactileSensorModel.noise_std", ">= 0", self.noise_std)
        _require(
            self.quantization >= 0.0, "TactileSensorModel.quantization", ">= 0", self.quantization
        )
        _require(self.raw_max > 0.0, "TactileSensorModel.raw_max", "> 0", self.raw_max)


def simulate_raw_intensities(
    forces: np.ndarray,
    cal: TactileCalibration,
    model: TactileSensorModel,
    rng: np.random.Generator,
) -> np.ndarray:
    """Raw intensities (n,) a sheet reports for true normal cell forces [N] (n,).

    inverse f_tau, + N(0, noise_std), quantization, ADC clipping, then the faulty cells.
    Pass a seeded `np.random.default_rng(seed)` for reproducible runs.
    """
    raw = inverse_calibrate(forces, cal)
    if model.noise_std > 0.0:
        raw = raw + rng.normal(0.0, model.noise_std, size=raw.shape)
    if model.quantization > 0.0:
        raw = np.round(raw / model.quantization) * model.quantization
    raw = np.minimum(np.maximum(raw, 0.0), model.raw_max)
    if model.dead_cells:
        raw[list(model.dead_cells)] = cal.offset
    if model.stuck_cells:
        raw[list(model.stuck_cells)] = model.stuck_value
    if model.nan_cells:
        raw[list(model.nan_cells)] = np.nan
    return raw


# --------------------------------------------------------------------------------------------
# Fault monitor (NaN / dead / stuck cells); state is a flat array kept in a Drake Context
# --------------------------------------------------------------------------------------------
@dataclass
class TactileFaultConfig:
    """When a cell is declared faulty and masked to zero force."""

    # Cells known to be broken (indices), always masked.
    dead_cells: list[int] = field(default_factory=list)
    # A cell is stuck when its raw value has not changed by more than `stuck_tolerance` for
    # `stuck_time` [s] while it reports a force and other cells varied in that window.
    stuck_time: float = 2.0
    # Largest raw change still counted as "unchanged" [unit], >= 0.
    stuck_tolerance: float = 1e-9
    # Fraction of the other valid cells that must have varied within `stuck_time`, in (0, 1].
    stuck_min_varying_fraction: float = 0.2
    # A cell is dead when it reads ~zero (<= dead_force [N]) for `dead_time` [s] while every
    # neighbour (within 1.5 pitch) carries >= dead_neighbour_force [N].
    dead_time: float = 0.5
    dead_force: float = 0.05
    dead_neighbour_force: float = 3.0

    def __post_init__(self) -> None:
        _require(self.stuck_time > 0.0, "TactileFaultConfig.stuck_time", "> 0", self.stuck_time)
        _require(
            self.stuck_tolerance >= 0.0,
            "TactileFaultConfig.stuck_tolerance",
            ">= 0",
            self.stuck_tolerance,
        )
        _require(
            0.0 < self.stuck_min_varying_fraction <= 1.0,
            "TactileFaultConfig.stuck_min_varying_fraction",
            "in (0, 1]",
            self.stuck_min_varying_fraction,
        )
        _require(self.dead_time > 0.0, "TactileFaultConfig.dead_time", "> 0", self.dead_time)
        _require(self.dead_force >= 0.0, "TactileFaultConfig.dead_force", ">= 0", self.dead_force)
        _require(
            self.dead_neighbour_force > self.dead_force,
            "TactileFaultConfig.dead_neighbour_force",
            "> dead_force",
            self.dead_neighbour_force,
        )


def neighbour_table(positions: np.ndarray, radius: float) -> np.ndarray:
    """(n, m) indices of the cells within `radius` [m] of each cell, padded with -1.

    Layout-agnostic (square or hex grids, flat or curved sheets).
    """
    d = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=2)
    near = (d <= radius) & ~np.eye(len(positions), dtype=bool)
    m = max(int(near.sum(axis=1).max(initial=0)), 1)
    table = -np.ones((len(positions), m), dtype=int)
    for i, row in enumerate(near):
        idx = np.flatnonzero(row)
        table[i, : len(idx)] = idx
    return table


def initial_monitor_state(n: int) -> np.ndarray:
    """Monitor state (3n,) = [last raw (n) (NaN = none yet), time since the raw value last
    changed (n) [s], time spent at zero while surrounded by loaded cells (n) [s]]."""
    return np.concatenate([np.full(n, np.nan), np.zeros(n), np.zeros(n)])


def fault_masks(
    state: np.ndarray, forces: np.ndarray, config: TactileFaultConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(dead (n,) bool, stuck (n,) bool) flags from a monitor state and the current forces.

    Stuck: unchanged for >= stuck_time while reporting a force and while enough of the other
    valid cells changed within that window (a static load on a noiseless sheet is not a
    fault). Dead: configured, or zero while surrounded by loaded cells for >= dead_time.
    """
    n = len(forces)
    since_change, zero_time = state[n : 2 * n], state[2 * n :]
    finite = np.isfinite(forces)
    recent = finite & (since_change < config.stuck_time)
    needed = config.stuck_min_varying_fraction * max(np.count_nonzero(finite) - 1, 1)
    others_vary = (np.count_nonzero(recent) - recent) >= needed
    loaded = np.where(finite, forces, 0.0) > config.dead_force
    stuck = ~recent & loaded & others_vary
    dead = zero_time >= config.dead_time
    if config.dead_cells:
        dead[config.dead_cells] = True
    return dead, stuck


def update_fault_monitor(
    state: np.ndarray,
    raw: np.ndarray,
    forces: np.ndarray,
    neighbours: np.ndarray,
    config: TactileFaultConfig,
    dt: float,
) -> np.ndarray:
    """Next monitor state after one period dt [s] with raw (n,) and calibrated forces (n,).

    Timers run while their condition holds and reset otherwise, so a cell recovers as soon
    as it behaves again. `forces` is the unmasked calibration (NaN allowed), `neighbours`
    the (n, m) table of `neighbour_table`.
    """
    n = len(raw)
    last, since_change, zero_time = state[:n], state[n : 2 * n], state[2 * n :]
    finite = np.isfinite(raw)
    same = finite & (np.abs(raw - last) <= config.stuck_tolerance)  # NaN compares False
    f = np.where(finite, forces, 0.0)
    f_nb = np.where(neighbours >= 0, f[neighbours], np.inf)
    surrounded = ((neighbours >= 0).sum(axis=1) >= 2) & (
        f_nb.min(axis=1) >= config.dead_neighbour_force
    )
    zero_loaded = finite & (f <= config.dead_force) & surrounded
    return np.concatenate(
        [
            np.where(finite, raw, last),
            np.where(same, since_change + dt, 0.0),
            np.where(zero_loaded, zero_time + dt, 0.0),
        ]
    )


def masked_cell_forces(
    raw: np.ndarray, state: np.ndarray, cal: TactileCalibration, config: TactileFaultConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Calibrated forces [N] (n,) with faulty cells set to 0, and health counts (4,).

    health = [non-finite cells, dead cells (configured or detected), stuck cells, valid cells].
    A cell counted in several classes is counted once, in the first one. Never returns NaN.
    """
    raw = np.asarray(raw, dtype=float)
    n = len(raw)
    if state.shape != (3 * n,):
        raise SensorError(f"tactile monitor state has shape {state.shape}, expected ({3 * n},)")
    forces = calibrate(raw, cal)
    bad_value = ~np.isfinite(forces)
    dead, stuck = fault_masks(state, forces, config)
    dead &= ~bad_value
    stuck &= ~(bad_value | dead)
    valid = ~(bad_value | dead | stuck)
    counts = [np.count_nonzero(m) for m in (bad_value, dead, stuck, valid)]
    return np.where(valid, forces, 0.0), np.array(counts, dtype=float)


# --------------------------------------------------------------------------------------------
# Cells -> contact wrench (eq. 11) and contact region
# --------------------------------------------------------------------------------------------
def transform_points(X_AB: np.ndarray, p_B: np.ndarray) -> np.ndarray:
    """Points (k,3) of frame B expressed in A, X_AB a 4x4 homogeneous transform."""
    return p_B @ X_AB[:3, :3].T + X_AB[:3, 3]


def inverse_transform(X_AB: np.ndarray) -> np.ndarray:
    """X_BA from X_AB (4x4)."""
    X_BA = np.eye(4)
    X_BA[:3, :3] = X_AB[:3, :3].T
    X_BA[:3, 3] = -X_AB[:3, :3].T @ X_AB[:3, 3]
    return X_BA


def cells_in_frame(
    X_LC: np.ndarray, positions_L: np.ndarray, normals_L: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Cell positions p_C (n,3) [m] and outward normals n_C (n,3) in frame C (X_LC 4x4)."""
    X_CL = inverse_transform(X_LC)
    return transform_points(X_CL, positions_L), normals_L @ X_CL[:3, :3].T


def tactile_wrench(forces: np.ndarray, p_C: np.ndarray, n_C: np.ndarray) -> np.ndarray:
    """Eq. 11: wrench (6,) [moment about C's origin [N m]; force [N]] in C ON the robot.

    forces (n,) [N] are normal cell forces >= 0, p_C (n,3) cell positions, n_C (n,3) outward
    normals; each cell pushes along -n_C.
    """
    f_C = -forces[:, None] * n_C
    return np.concatenate([cross(p_C, f_C).sum(axis=0), f_C.sum(axis=0)])


def wrench_matrix(p_C: np.ndarray, n_C: np.ndarray) -> np.ndarray:
    """(6, n) matrix A with A @ forces == tactile_wrench(forces, p_C, n_C) (constant per sheet,
    so the per-tick eq. 11 is one small matrix product)."""
    return np.vstack([-cross(p_C, n_C).T, -n_C.T])


@dataclass
class ContactRegion:
    """Estimated contact region of one tactile area, everything in the contact frame C [m].

    corners_C: (4,3) axis-aligned rectangle (in the sheet frame's x-y axes) bounding the
    contact cells, extended by `margin` [m], counter-clockwise about the sheet's z axis.
    num_cells: number of cells above the contact threshold; the region is meaningful only if
    it is >= 1 (else corners are zeros). cop_C: (3,) force-weighted mean of the loaded cells'
    positions (zeros if no force). normal_force [N]: sum of cell forces.
    """

    corners_C: np.ndarray
    num_cells: int
    cop_C: np.ndarray
    normal_force: float

    @staticmethod
    def empty() -> "ContactRegion":
        return ContactRegion(np.zeros((4, 3)), 0, np.zeros(3), 0.0)

    def to_vector(self) -> np.ndarray:
        """(17,) = [corners_C row-major (12), num_cells, cop_C (3), normal_force] for logging."""
        return np.concatenate(
            [self.corners_C.ravel(), [self.num_cells], self.cop_C, [self.normal_force]]
        )

    def area(self) -> float:
        """Rectangle area [m^2] (0 when empty)."""
        if self.num_cells == 0:
            return 0.0
        return float(
            np.linalg.norm(self.corners_C[1] - self.corners_C[0])
            * np.linalg.norm(self.corners_C[3] - self.corners_C[0])
        )


def contact_rectangle(
    forces: np.ndarray,
    p_S: np.ndarray,
    X_CS: np.ndarray,
    threshold: float,
    margin: float,
) -> ContactRegion:
    """Axis-aligned bounding rectangle of the cells with force > threshold [N] (section IV-C).

    p_S (n,3) are the cell positions in the sheet frame S; the rectangle is axis-aligned in S's
    x-y plane at the mean z of the contact cells, grown by `margin` [m] on each side (half a
    cell pitch: each cell stands for a pitch x pitch patch, so one cell gives a non-degenerate
    pitch x pitch region), then expressed in C via X_CS (4x4).
    """
    total = float(forces.sum())
    on = forces > threshold
    num = int(np.count_nonzero(on))
    if total <= 0.0:
        return ContactRegion(np.zeros((4, 3)), num, np.zeros(3), total)
    cop_S = (forces @ p_S) / total
    if num == 0:
        return ContactRegion(np.zeros((4, 3)), 0, transform_points(X_CS, cop_S[None])[0], total)
    q = p_S[on]
    lo, hi = q.min(axis=0) - margin, q.max(axis=0) + margin
    z = q[:, 2].mean()
    pts_S = np.array(
        [[lo[0], lo[1], z], [hi[0], lo[1], z], [hi[0], hi[1], z], [lo[0], hi[1], z], cop_S]
    )
    pts_C = transform_points(X_CS, pts_S)
    return ContactRegion(pts_C[:4], num, pts_C[4], total)


# --------------------------------------------------------------------------------------------
# When the estimated region replaces the planned polygon
# --------------------------------------------------------------------------------------------
@dataclass
class RegionUpdateConfig:
    """Rule for replacing a planned contact polygon by the tactile rectangle (section III-A).

    mode "off": never; "once": decide once per contact phase at the first tick with
    t >= start_time and keep that rectangle (the reference: at controller start);
    "continuous": follow the latest rectangle while it differs, with hysteresis.
    """

    # "off" | "once" | "continuous".
    mode: str = "once"
    # [s] time of the "once" decision on the scenario (simulation) clock, the clock of
    # Scenario.controller_start, not the motion clock (ContactRegionUpdate's Context time).
    start_time: float = 2.0
    # Minimum number of contact cells for the estimate to be trusted.
    min_cells: int = 2
    # The polygons differ when |log(area_est / area_plan)| > log(1 + area_tolerance) ...
    area_tolerance: float = 0.3
    # ... or when some vertex is farther than this from every vertex of the other [m].
    vertex_tolerance: float = 0.02
    # "continuous": stop replacing when both measures fall below hysteresis * tolerance.
    hysteresis: float = 0.5

    def __post_init__(self) -> None:
        _require(
            self.mode in ("off", "once", "continuous"),
            "RegionUpdateConfig.mode",
            "one of off|once|continuous",
            self.mode,
        )
        _require(self.min_cells >= 1, "RegionUpdateConfig.min_cells", ">= 1", self.min_cells)
        _require(
            self.area_tolerance > 0.0,
            "RegionUpdateConfig.area_tolerance",
            "> 0",
            self.area_tolerance,
        )
        _require(
            self.vertex_tolerance > 0.0,
            "RegionUpdateConfig.vertex_tolerance",
            "> 0",
            self.vertex_tolerance,
        )
        _require(
            0.0 < self.hysteresis <= 1.0,
            "RegionUpdateConfig.hysteresis",
            "in (0, 1]",
            self.hysteresis,
        )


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


@dataclass
class RegionUpdateState:
    """Memory of the rule: whether it is replacing, the latched corners, "once" done."""

    replacing: bool = False
    decided: bool = False
    corners_C: np.ndarray | None = None


def region_update(
    state: RegionUpdateState,
    region: ContactRegion,
    planned_C: np.ndarray,
    t: float,
    config: RegionUpdateConfig,
) -> tuple[RegionUpdateState, np.ndarray]:
    """Apply the rule once per tick; returns (new state, polygon (k,3) in C to use now).

    planned_C (k,3) is the planned polygon in the contact frame C (see `vertices_to_frame`).
    """
    if config.mode == "off" or (config.mode == "once" and state.decided):
        return state, state.corners_C if state.replacing else planned_C
    if config.mode == "once" and t < config.start_time:
        return state, planned_C
    enough, differs = region.num_cells >= config.min_cells, False
    if enough:
        log_ratio, dist = polygon_difference(region.corners_C, planned_C)
        tol_a, tol_d = np.log1p(config.area_tolerance), config.vertex_tolerance
        if state.replacing and config.mode == "continuous":
            tol_a, tol_d = config.hysteresis * tol_a, config.hysteresis * tol_d
        differs = log_ratio > tol_a or dist > tol_d
    replacing = bool(enough and differs)
    corners = region.corners_C.copy() if replacing else None
    # "once" decides at the first tick with enough loaded cells: a contact that is still
    # being established (one cell touching) must not latch "keep the planned polygon".
    new = RegionUpdateState(replacing, config.mode == "once" and enough, corners)
    return new, corners if replacing else planned_C


# --------------------------------------------------------------------------------------------
# Frame helpers between the limb contact frame (z out) and ContactConstraint (z in)
# --------------------------------------------------------------------------------------------
def limb_to_constraint_rotation(R_WC: np.ndarray) -> np.ndarray:
    """R_WC of a ContactConstraint (z into the robot) from a limb contact frame (z out)."""
    return R_WC @ R_FLIP_NORMAL


def flip_contact_normal(w: np.ndarray) -> np.ndarray:
    """Re-express a wrench (6,) [moment; force] between the z-out and z-in contact frames
    (same origin; the map is its own inverse)."""
    d = np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])
    return d * w


def vertices_to_frame(vertices_W: np.ndarray, X_WC: np.ndarray) -> np.ndarray:
    """Polygon vertices (k,3) from world to frame C (X_WC 4x4)."""
    return transform_points(inverse_transform(X_WC), vertices_W)
