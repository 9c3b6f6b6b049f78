"""MeshcatRobotView: draws a robot configuration and its tactile cells into a Meshcat, live.

The view of MakeControllerDiagram(scenario, meshcat=...): the robot as the controller
estimates it (the state estimator's configuration) in the scenario's scene, the cells of every
tactile sheet coloured by their calibrated force, redrawn at `period` of sim time by a periodic
publish event (drawing is analysis/recording.py's MeshcatRecorder in live mode; no animation
is recorded).

Inputs: `configuration` (39,) Pinocchio q [m, quaternion xyzw, rad]; `cell_forces_<sheet>`
(n_cells,) [N] for every sheet of TACTILE_SHEETS.
"""

from __future__ import annotations

from pydrake.systems.framework import EventStatus, LeafSystem

from mcc_drake.errors import ConfigError
from mcc_drake.models.tactile_layout import TACTILE_SHEETS


class MeshcatRobotView(LeafSystem):
    """See the module docstring. period [s] of the redraw, in [0.01, 1]."""

    def __init__(self, meshcat, scene: str, scene_params: dict | None = None, *,
                 period: float = 0.1) -> None:
        super().__init__()
        if not 0.01 <= period <= 1.0:
            raise ConfigError(f"MeshcatRobotView period = {period}: allowed [0.01, 1] s")
        from mcc_drake.analysis.recording import MeshcatRecorder

        self._view = MeshcatRecorder(scene, scene_params or {}, meshcat=meshcat,
                                     frame_period=period, live=True)
        self.configuration_input = self.DeclareVectorInputPort("configuration", 39)
        self.cell_force_inputs = {
            name: self.DeclareVectorInputPort(f"cell_forces_{name}", sheet.num_cells)
            for name, sheet in TACTILE_SHEETS.items()}
        self.DeclarePeriodicPublishEvent(period, 0.0, self._draw)

    def _draw(self, context) -> EventStatus:
        tactile = {name: port.Eval(context) for name, port in self.cell_force_inputs.items()}
        self._view.add_frame(context.get_time(), self.configuration_input.Eval(context), tactile)
        return EventStatus.Succeeded()
