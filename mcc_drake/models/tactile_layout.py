"""Tactile sheets (e-skin) as data: parent link, sheet pose, hexagonal cell grid (METHOD.md §7).

Sheet frame S: origin at the sheet centre, z the OUTWARD skin normal (same sign as the limb's
contact frame in jvrc1.LIMB_FRAMES: pointing away from the robot), x along the limb (the
"rows" direction), y across it. Each sheet lies on a flat pad of the link's collision geometry,
with X_LS equal to the limb's contact frame X_LC, so every cell is exactly on the skin.

Hexagonal grid: `rows` lines of cells stacked along x with spacing pitch * sqrt(3) / 2, each
line holding `cols` cells along y with spacing `pitch`; odd lines are shifted by pitch / 2, so
every cell is `pitch` away from its neighbours. The grid is centred on the sheet origin.
Cell order: row-major (row index along x, then column index along y).

Surface "cylinder": the sheet is wrapped around an axis parallel to x at depth `radius` below
the sheet origin (centre (0, 0, -radius) in S); the y coordinate becomes arc length, so the
cells stay on a cylinder of that radius and their normals point radially outward.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mcc_drake.errors import ConfigError
from mcc_drake.models.jvrc1 import LIMB_FRAMES


@dataclass(frozen=True)
class TactileSheet:
    """One tactile sheet.

    name: the limb it covers (a key of LIMB_FRAMES). link: parent link name.
    X_LS: (4,4) pose of the sheet frame in the link. rows, cols: cell counts along x and y.
    pitch: distance between neighbouring cells [m]. surface: "flat" or "cylinder".
    radius: cylinder radius [m] (only for surface == "cylinder").
    """

    name: str
    link: str
    X_LS: np.ndarray = field(repr=False)
    rows: int
    cols: int
    pitch: float
    surface: str = "flat"
    radius: float = 0.0

    def __post_init__(self) -> None:
        if self.rows < 1 or self.cols < 1:
            raise ConfigError(f"TactileSheet {self.name}: rows and cols must be >= 1")
        if not self.pitch > 0.0:
            raise ConfigError(f"TactileSheet {self.name}: pitch must be > 0 [m], got {self.pitch}")
        if self.surface not in ("flat", "cylinder"):
            raise ConfigError(f"TactileSheet {self.name}: surface must be 'flat' or 'cylinder'")
        if self.surface == "cylinder" and not self.radius > 0.0:
            raise ConfigError(f"TactileSheet {self.name}: radius must be > 0 [m] for a cylinder")

    @property
    def num_cells(self) -> int:
        return self.rows * self.cols

    def grid_S(self) -> np.ndarray:
        """(n, 2) planar cell coordinates (x, y) in the unrolled sheet [m], row-major."""
        i, j = np.meshgrid(np.arange(self.rows), np.arange(self.cols), indexing="ij")
        x = (i - 0.5 * (self.rows - 1)) * self.pitch * np.sqrt(3.0) / 2.0
        shift = 0.5 * (i % 2) - (0.25 if self.rows > 1 else 0.0)
        y = (j - 0.5 * (self.cols - 1) + shift) * self.pitch
        return np.column_stack([x.ravel(), y.ravel()])

    def cell_positions_S(self) -> np.ndarray:
        """(n, 3) cell positions in the sheet frame [m]."""
        x, y = self.grid_S().T
        if self.surface == "flat":
            return np.column_stack([x, y, np.zeros_like(x)])
        t = y / self.radius
        return np.column_stack([x, self.radius * np.sin(t), self.radius * (np.cos(t) - 1.0)])

    def cell_normals_S(self) -> np.ndarray:
        """(n, 3) outward unit normals in the sheet frame."""
        x, y = self.grid_S().T
        if self.surface == "flat":
            return np.tile([0.0, 0.0, 1.0], (len(x), 1))
        t = y / self.radius
        return np.column_stack([np.zeros_like(t), np.sin(t), np.cos(t)])

    def cell_positions_L(self) -> np.ndarray:
        """(n, 3) cell positions p_LS_i in the link frame [m]."""
        return self.cell_positions_S() @ self.X_LS[:3, :3].T + self.X_LS[:3, 3]

    def cell_normals_L(self) -> np.ndarray:
        """(n, 3) outward unit cell normals in the link frame."""
        return self.cell_normals_S() @ self.X_LS[:3, :3].T


def _sheet(limb: str, rows: int, cols: int, pitch: float) -> TactileSheet:
    link, X_LC = LIMB_FRAMES[limb]
    return TactileSheet(limb, link, X_LC.copy(), rows, cols, pitch)


#: The simulated sheets of METHOD.md §7 (flat hexagonal grids), keyed by limb name.
TACTILE_SHEETS: dict[str, TactileSheet] = {
    "right_elbow": _sheet("right_elbow", 6, 4, 0.02),
    "left_knee": _sheet("left_knee", 6, 6, 0.016),
    "right_knee": _sheet("right_knee", 6, 6, 0.016),
    "left_thigh": _sheet("left_thigh", 9, 4, 0.02),
    "right_thigh": _sheet("right_thigh", 9, 4, 0.02),
}


def total_cells() -> int:
    """Number of cells over all sheets."""
    return sum(s.num_cells for s in TACTILE_SHEETS.values())
