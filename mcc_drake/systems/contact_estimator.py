"""ContactEstimator: tactile cell forces -> contact wrench (eq. 11) and contact region."""

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from mcc_drake.control.tactile import (
    ContactRegion,
    cells_in_frame,
    contact_rectangle,
    inverse_transform,
    transform_points,
    wrench_matrix,
)
from mcc_drake.control.tactile_kernels import clipped_wrench_into, low_pass_into
from mcc_drake.errors import ConfigError


@dataclass
class ContactEstimatorConfig:
    """Settings of one ContactEstimator stage."""

    # A cell is in contact above this normal force [N] (reference 3.0 N).
    contact_threshold: float = 3.0
    # Grow the rectangle by `margin_pitches` cell pitches on each side (a single cell then
    # spans a patch instead of a degenerate point); False: no margin.
    extend_half_pitch: bool = True
    # Margin of the rectangle [cell pitches], in [0, 1]: each cell stands for the patch
    # around it, half a pitch to each side.
    margin_pitches: float = 0.5
    # Time constant [s] of the low-pass on the cell forces the REGION is computed from (the
    # wrench uses the unfiltered forces): an impact or a noisy tick does not make the region;
    # 0.2 s is a few periods of the balance (CoM) motion's fastest settling and 40 ticks of
    # per-cell noise averaging.
    region_filter_time: float = 0.2

    def __post_init__(self) -> None:
        if not (np.isfinite(self.contact_threshold) and self.contact_threshold >= 0.0):
            raise ConfigError(
                f"ContactEstimatorConfig.contact_threshold = {self.contact_threshold!r}:"
                " must be >= 0 N"
            )
        if not 0.0 <= self.margin_pitches <= 1.0:
            raise ConfigError(f"ContactEstimatorConfig.margin_pitches = {self.margin_pitches!r}:"
                              " must be in [0, 1]")
        if not self.region_filter_time >= 0.0:
            raise ConfigError("ContactEstimatorConfig.region_filter_time = "
                              f"{self.region_filter_time!r}: must be >= 0 s")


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
    `saturation_wrench` (6,) the same for a unit force at every cell flagged by the optional
    input `saturated_cells` (n,) (zero when none or unconnected);
    `contact_region` (abstract `ContactRegion`: corners_C (4,3), num_cells, cop_C (3,),
    normal_force, instantaneous_force), the rectangle axis-aligned in the sheet frame,
    expressed in C, of the LOW-PASSED cell forces (`region_filter_time`; state: the filtered
    forces, updated every control period), and `instantaneous_region` of this tick's forces.
    """

    def __init__(self, sheet, X_LC, config: ContactEstimatorConfig | None = None, *,
                 period: float) -> None:
        """sheet: a TactileSheet (.X_LS, .pitch, .cell_positions_L(), .cell_normals_L());
        period [s]: the control period (update of the region's low-pass)."""
        super().__init__()
        if not period > 0.0:
            raise ConfigError(f"ContactEstimator period = {period!r}: must be > 0 s")
        self._period = float(period)
        self._config = config or ContactEstimatorConfig()
        X_LC, X_LS = as_matrix(X_LC), as_matrix(sheet.X_LS)
        p_L = np.asarray(sheet.cell_positions_L(), dtype=float)
        n_L = np.asarray(sheet.cell_normals_L(), dtype=float)
        self._p_C, self._n_C = cells_in_frame(X_LC, p_L, n_L)
        self._A = wrench_matrix(self._p_C, self._n_C)  # eq. 11 as w = A f
        self._p_S = transform_points(inverse_transform(X_LS), p_L)
        self._X_CS = inverse_transform(X_LC) @ X_LS
        cfg = self._config
        self._margin = cfg.margin_pitches * sheet.pitch if cfg.extend_half_pitch else 0.0
        # The region filter's gain per period; -1: no filter (region_filter_time 0).
        tau = cfg.region_filter_time
        self._alpha = self._period / (tau + self._period) if tau > 0.0 else -1.0
        n = self._n = len(p_L)
        self.cell_forces_input = self.DeclareVectorInputPort("cell_forces", n)
        # [the clipped input forces (n), their wrench A f (6)], once per tick for the wrench,
        # the filter and the regions (one compiled call, written in place).
        self._forces_cache = self.DeclareCacheEntry(
            "forces and wrench", ValueProducer(allocate=AbstractValue.Make(np.zeros(n + 6)).Clone,
                                               calc=self._calc_forces),
            prerequisites_of_calc={self.cell_forces_input.ticket()})
        clipped_wrench_into(np.zeros(n), self._A, np.zeros(n + 6))  # compile now, not at a tick
        f = np.zeros(n)
        f.setflags(write=False)  # the Context's filter state is a read-only view
        low_pass_into(f, np.zeros(n), 0.5, np.zeros(n))
        # 1 for a cell reading its saturation force (SheetHealth `saturated_cells`), else 0;
        # unconnected: no cell saturated.
        self.saturated_cells_input = self.DeclareVectorInputPort("saturated_cells", n)
        # Low-passed cell forces (the region's input), NaN until the first update.
        self._filtered = self.DeclareDiscreteState(np.full(n, np.nan))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update_filter)
        self.measured_wrench_output = self.DeclareVectorOutputPort(
            "measured_wrench", 6, self._calc_wrench,
            prerequisites_of_calc={self._forces_cache.ticket()})
        # The wrench of a unit normal force at every saturated cell (zero when none): the
        # direction along which `measured_wrench` is only a lower bound (a saturated cell
        # carries its clip or more), for the damping control's lower-bound error.
        self.saturation_wrench_output = self.DeclareVectorOutputPort(
            "saturation_wrench", 6, self._calc_saturation_wrench,
            prerequisites_of_calc={self.saturated_cells_input.ticket()})
        self.contact_region_output = self.DeclareAbstractOutputPort(
            "contact_region", lambda: AbstractValue.Make(ContactRegion.empty()), self._calc_region,
            prerequisites_of_calc={self.xd_ticket(), self._forces_cache.ticket()})
        # The region of the instantaneous forces (tools and tests; the controller uses the
        # settled one).
        self.instantaneous_region_output = self.DeclareAbstractOutputPort(
            "instantaneous_region", lambda: AbstractValue.Make(ContactRegion.empty()),
            self._calc_instantaneous_region, prerequisites_of_calc={self._forces_cache.ticket()})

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

    def _calc_forces(self, context, value) -> None:
        # Never NaN out: non-finite forces read 0, negative ones are clipped.
        clipped_wrench_into(self.cell_forces_input.Eval(context), self._A,
                            value.get_mutable_value())

    def _forces(self, context) -> np.ndarray:
        """The input forces, non-finite ones as 0, negative ones clipped (read-only)."""
        return self._forces_cache.Eval(context)[: self._n]

    def _calc_wrench(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._forces_cache.Eval(context)[self._n :])

    def _calc_saturation_wrench(self, context, output: BasicVector) -> None:
        port = self.saturated_cells_input
        if not port.HasValue(context):
            output.SetFromVector(np.zeros(6))
            return
        mask = np.asarray(port.Eval(context), dtype=float)
        output.SetFromVector(self._A @ np.where(np.isfinite(mask) & (mask > 0.5), 1.0, 0.0))

    def _rectangle(self, forces: np.ndarray) -> ContactRegion:
        return contact_rectangle(forces, self._p_S, self._X_CS, self._config.contact_threshold,
                                 self._margin)

    def _settled_forces(self, context) -> np.ndarray:
        f = context.get_discrete_state_vector().value()  # the only state: the filtered forces
        return f if np.isfinite(f).all() else self._forces(context)

    def _update_filter(self, context, discrete_state) -> None:
        low_pass_into(context.get_discrete_state_vector().value(), self._forces(context),
                      self._alpha, discrete_state.get_mutable_vector().get_mutable_value())

    def _calc_region(self, context, output) -> None:
        """Region of the settled (low-passed) forces, with the instantaneous total."""
        region = self._rectangle(self._settled_forces(context))
        region.instantaneous_force = float(self._forces(context).sum())
        output.set_value(region)

    def _calc_instantaneous_region(self, context, output) -> None:
        output.set_value(self._rectangle(self._forces(context)))
