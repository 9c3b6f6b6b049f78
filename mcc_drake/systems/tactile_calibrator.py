"""TactileCalibrator: raw cell intensities -> forces for a sheet the motion does not use."""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mcc_drake.control.tactile import TactileCalibration, calibrate


class TactileCalibrator(LeafSystem):
    """Stateless f_tau (eq. 11) of one sheet: input `raw` (n,), output `cell_forces` (n,) [N]
    with non-finite cells read as 0. It has no events, so a sheet that no contact of the
    motion uses costs nothing per control tick; its forces are computed only when read
    (for the log and the recording). Sheets that carry contacts use TactileArray (with the
    fault monitor) instead."""

    def __init__(self, sheet, calibration: TactileCalibration | None = None) -> None:
        super().__init__()
        self._calibration = calibration or TactileCalibration()
        n = sheet.num_cells
        self.raw_input = self.DeclareVectorInputPort("raw", n)
        self.cell_forces_output = self.DeclareVectorOutputPort(
            "cell_forces", n, self._calc, prerequisites_of_calc={self.raw_input.ticket()})

    def _calc(self, context, output: BasicVector) -> None:
        forces = calibrate(np.asarray(self.raw_input.Eval(context), float), self._calibration)
        output.SetFromVector(np.where(np.isfinite(forces), forces, 0.0))
