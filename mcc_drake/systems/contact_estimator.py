"""ContactEstimator: tactile cell forces -> contact wrench (eq. 11) and contact region."""

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from mcc_drake.control.tactile import (
    ContactRegion,
    cells_in_frame,
    contact_rectangle,
    inverse_transform,
    transform_points,
    wrench_matrix,
)
from mcc_drake.errors import ConfigError


@dataclass
class ContactEstimatorConfig:
    """Settings of one ContactEstimator stage."""

    # A cell is in contact above this normal force [N] (reference 3.0 N).
    contact_threshold: float = 3.0
    # Grow the rectangle by half a cell pitch on each side (a single cell then spans one
    # pitch x pitch patch instead of a degenerate point).
    extend_half_pitch: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.contact_threshold) and self.contact_threshold >= 0.0):
            raise ConfigError(
                f"ContactEstimatorConfig.contact_threshold = {self.contact_threshold!r}:"
                " must be >= 0 N"
            )


def as_matrix(X) -> np.ndarray:
    """4x4 array of a pose given as a 4x4 array or a pydrake RigidTransform."""
    if hasattr(X, "GetAsMatrix4"):
        return X.GetAsMatrix4()
    X = np.asarray(X, dtype=float)
    if X.shape != (4, 4):
        raise ConfigError(f"pose has shape {X.shape}, expected (4, 4)")
    return X


class ContactEstimator(LeafSystem):
    """Measured wrench and contact region of one tactile area, in the limb contact frame C.

    C is given by X_LC (the limb's frame in the sheet's link, LIMB_FRAMES: z = outward skin
    normal). Input: `cell_forces` (n,) [N] (TactileArray). Outputs (stateless, feedthrough):
    `measured_wrench` (6,) [moment about C's origin [N m]; force [N]] expressed in C, applied
    BY the environment ON the robot (eq. 11; a pressing contact has force z < 0 in C);
    `contact_region` (abstract `ContactRegion`: corners_C (4,3), num_cells, cop_C (3,),
    normal_force), the rectangle axis-aligned in the sheet frame, expressed in C.
    """

    def __init__(self, sheet, X_LC, config: ContactEstimatorConfig | None = None) -> None:
        """sheet: a TactileSheet (.X_LS, .pitch, .cell_positions_L(), .cell_normals_L())."""
        super().__init__()
        self._config = config or ContactEstimatorConfig()
        X_LC, X_LS = as_matrix(X_LC), as_matrix(sheet.X_LS)
        p_L = np.asarray(sheet.cell_positions_L(), dtype=float)
        n_L = np.asarray(sheet.cell_normals_L(), dtype=float)
        self._p_C, self._n_C = cells_in_frame(X_LC, p_L, n_L)
        self._A = wrench_matrix(self._p_C, self._n_C)  # eq. 11 as w = A f
        self._p_S = transform_points(inverse_transform(X_LS), p_L)
        self._X_CS = inverse_transform(X_LC) @ X_LS
        self._margin = 0.5 * sheet.pitch if self._config.extend_half_pitch else 0.0
        n = len(p_L)
        self.cell_forces_input = self.DeclareVectorInputPort("cell_forces", n)
        self.measured_wrench_output = self.DeclareVectorOutputPort(
            "measured_wrench", 6, self._calc_wrench
        )
        self.contact_region_output = self.DeclareAbstractOutputPort(
            "contact_region", lambda: AbstractValue.Make(ContactRegion.empty()), self._calc_region
        )

    @property
    def config(self) -> ContactEstimatorConfig:
        return self._config

    @property
    def cell_positions_C(self) -> np.ndarray:
        """(n,3) [m] cell positions in C."""
        return self._p_C

    @property
    def cell_normals_C(self) -> np.ndarray:
        """(n,3) outward cell normals in C."""
        return self._n_C

    def _forces(self, context) -> np.ndarray:
        f = np.asarray(self.cell_forces_input.Eval(context), dtype=float)
        return np.where(np.isfinite(f), np.maximum(f, 0.0), 0.0)  # defensive: never NaN out

    def _calc_wrench(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._A @ self._forces(context))

    def _calc_region(self, context, output) -> None:
        region = contact_rectangle(
            self._forces(context),
            self._p_S,
            self._X_CS,
            self._config.contact_threshold,
            self._margin,
        )
        output.set_value(region)
