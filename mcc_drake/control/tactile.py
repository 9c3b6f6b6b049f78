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

# R_FLIP_NORMAL (limb frame z out of the skin <-> constraint frame z into the robot) and
# inverse_transform are the frames module's, named here for this module's readers.
from mcc_drake.control.so3 import R_FLIP_NORMAL, cross, inverse_transform
from mcc_drake.errors import ConfigError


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
    # Per-cell gain error: cell s reports cell_gain[s] times its true force (empty: all 1);
    # one entry per cell of the sheet, each > 0 (a mis-calibrated f_tau).
    cell_gain: list[float] = field(default_factory=list)
    # Cells with an additive force bias (a zero-point drift of the cell) ...
    bias_cells: list[int] = field(default_factory=list)
    # ... of this many newtons (any sign; the reading stays clipped at zero force).
    bias_force: float = 0.0

    def __post_init__(self) -> None:
        _require(self.noise_std >= 0.0, "TactileSensorModel.noise_std", ">= 0", self.noise_std)
        gains = np.asarray(self.cell_gain, dtype=float)
        _require(bool(np.isfinite(gains).all() and (gains > 0.0).all()),
                 "TactileSensorModel.cell_gain", "finite and > 0 per cell", self.cell_gain)
        _require(bool(np.isfinite(self.bias_force)), "TactileSensorModel.bias_force", "finite",
                 self.bias_force)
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

    per-cell gain error and bias on the force, inverse f_tau, + N(0, noise_std), quantization,
    ADC clipping, then the faulty cells (dead, stuck, NaN).
    Pass a seeded `np.random.default_rng(seed)` for reproducible runs.
    """
    forces = np.asarray(forces, dtype=float)
    if model.cell_gain:
        if len(model.cell_gain) != len(forces):
            raise ConfigError(f"TactileSensorModel.cell_gain has {len(model.cell_gain)} entries"
                              f" for a sheet of {len(forces)} cells")
        forces = forces * np.asarray(model.cell_gain, dtype=float)
    if model.bias_cells and model.bias_force != 0.0:
        forces = forces.copy()
        forces[list(model.bias_cells)] += model.bias_force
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
# Cells -> contact wrench (eq. 11) and contact region
# --------------------------------------------------------------------------------------------
def transform_points(X_AB: np.ndarray, p_B: np.ndarray) -> np.ndarray:
    """Points (k,3) of frame B expressed in A, X_AB a 4x4 homogeneous transform."""
    return p_B @ X_AB[:3, :3].T + X_AB[:3, 3]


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
    # Sum of the unfiltered cell forces [N] when the region comes from low-passed forces
    # (ContactEstimator), NaN when not known; the steadiness of the load.
    instantaneous_force: float = float("nan")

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


# The fault monitor and the region-update rule live in their own modules; re-exported here so
# that `mcc_drake.control.tactile` stays the one import of the tactile pipeline.
from mcc_drake.control.tactile_faults import (  # noqa: E402,F401
    TactileFaultConfig,
    fault_masks,
    initial_monitor_state,
    masked_cell_forces,
    neighbour_table,
    update_fault_monitor,
)
from mcc_drake.control.tactile_region import (  # noqa: E402,F401
    RegionUpdateConfig,
    RegionUpdateState,
    polygon_area_xy,
    polygon_difference,
    region_confidence,
    region_sides,
    region_update,
    widen_to,
)
