"""TactileArray: raw cell intensities of one tactile sheet -> calibrated, fault-masked forces."""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from mcc_drake.control.tactile import (
    TactileCalibration,
    TactileFaultConfig,
    initial_monitor_state,
    neighbour_table,
)
from mcc_drake.control.tactile_kernels import SheetKernel
from mcc_drake.errors import ConfigError
from mcc_drake.systems.damping_controller import contact_weight

HEALTH_SIZE = 5  # [non-finite, dead, stuck, noisy, valid] cell counts


@dataclass
class TactileArrayConfig:
    """Settings of one TactileArray stage."""

    # Raw intensity -> force map f_tau (eq. 11).
    calibration: TactileCalibration = field(default_factory=TactileCalibration)
    # NaN / dead / stuck cell detection.
    faults: TactileFaultConfig = field(default_factory=TactileFaultConfig)
    # Cells within this many pitches of each other are neighbours (dead-cell test).
    neighbour_radius_pitches: float = 1.5

    def __post_init__(self) -> None:
        if not self.neighbour_radius_pitches >= 1.0:
            raise ConfigError(
                "TactileArrayConfig.neighbour_radius_pitches = "
                f"{self.neighbour_radius_pitches!r}: must be >= 1"
            )


class TactileArray(LeafSystem):
    """Calibrated cell forces of one sheet with NaN, dead, stuck and noisy cells masked (zero,
    or the mean of their loaded valid neighbours, TactileFaultConfig.interpolate_masked).

    Input: `raw` (n,) raw cell intensities [sensor units], the sheet's cell order.
    Optional input `contact_plan` (abstract ContactPlan): the noise statistic of the noisy-cell
    test is learned only while the plan has the sheet's limb (the sheet's name) out of contact
    (contact weight 0), and frozen otherwise; unconnected: learned at every update. From the
    cells alone a rigid pad resting on one cell and rocking to another (the elbow pad on its
    edge, 0-20 N moved per tick, neighbours unloaded) looks like a loose channel: learned as
    noise it masked the only loaded cell and the elbow sheet read 0 N of a 120 N load.
    Outputs: `cell_forces` (n,) [N] normal force of each cell (>= 0, never NaN; masked cells 0),
    `cell_health` (5,) counts of [non-finite, dead (configured or detected), stuck, noisy, valid]
    cells. The fault monitor (control/tactile_faults.py `initial_monitor_state`) lives in
    the discrete state, updated every `period`; outputs use the current raw input with the
    flags of the last update (no extra latency on the forces). Both outputs read one cache
    entry (the masked forces and counts are computed once per input / state change), and
    calibration, masking and monitor update are one compiled call each
    (control/tactile_kernels.py, equal to the numpy functions of control/tactile_faults.py).
    """

    def __init__(self, sheet, config: TactileArrayConfig | None = None, *,
                 period: float) -> None:
        """sheet: a TactileSheet (uses .name, .pitch, .cell_positions_L()); period [s]: the
        fault monitor's update period (the control period)."""
        super().__init__()
        if not (np.isfinite(period) and period > 0.0):
            raise ConfigError(f"TactileArray period = {period!r}: must be > 0 s")
        self._period = float(period)
        self._config = config or TactileArrayConfig()
        positions = np.asarray(sheet.cell_positions_L(), dtype=float)
        n = len(positions)
        bad = [i for i in self._config.faults.dead_cells if not 0 <= i < n]
        if bad:
            raise ConfigError(
                f"TactileFaultConfig.dead_cells {bad}: sheet {sheet.name!r} has cells 0..{n - 1}"
            )
        self._n = n
        self._positions = positions
        self._neighbours = neighbour_table(
            positions, self._config.neighbour_radius_pitches * sheet.pitch
        )
        self._kernel = SheetKernel(self._config.calibration, self._config.faults,
                                   self._neighbours, positions)
        self._limb = sheet.name
        self.raw_input = self.DeclareVectorInputPort("raw", n)
        self.contact_plan_input = self.DeclareAbstractInputPort(
            "contact_plan", AbstractValue.Make(object()))
        self._state = self.DeclareDiscreteState(initial_monitor_state(n))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        # [masked forces (n), health counts (HEALTH_SIZE)], written in place by the kernel.
        self._masked_cache = self.DeclareCacheEntry(
            "masked cell forces and health counts",
            ValueProducer(allocate=AbstractValue.Make(np.zeros(n + HEALTH_SIZE)).Clone,
                          calc=self._calc_masked),
            {self.input_port_ticket(self.raw_input.get_index()),
             self.discrete_state_ticket(self._state)},
        )
        cached = {self._masked_cache.ticket()}
        self.cell_forces_output = self.DeclareVectorOutputPort(
            "cell_forces", n, self._calc_forces, prerequisites_of_calc=cached)
        self.cell_health_output = self.DeclareVectorOutputPort(
            "cell_health", HEALTH_SIZE, self._calc_health, prerequisites_of_calc=cached)

    @property
    def num_cells(self) -> int:
        return self._n

    @property
    def period(self) -> float:
        return self._period

    @property
    def config(self) -> TactileArrayConfig:
        return self._config

    def _calc_masked(self, context, value) -> None:
        self._kernel.masked_into(self.raw_input.Eval(context),
                                 context.get_discrete_state_vector().value(),
                                 value.get_mutable_value())

    def _calc_forces(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._masked_cache.Eval(context)[: self._n])

    def _calc_health(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._masked_cache.Eval(context)[self._n :])

    def _update(self, context, discrete_state) -> None:
        learn = (not self.contact_plan_input.HasValue(context)
                 or contact_weight(self.contact_plan_input.Eval(context), self._limb) <= 0.0)
        self._kernel.update_into(context.get_discrete_state_vector().value(),
                                 self.raw_input.Eval(context), self._period, learn,
                                 discrete_state.get_mutable_vector().get_mutable_value())
