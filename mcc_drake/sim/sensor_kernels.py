"""The simulated tactile sheets' sensor model in one compiled call per sheet and tick.

`mcc_drake.control.tactile.simulate_raw_intensities` is the specification (and what the tests
compare with): per-cell gain error and bias, inverse calibration, noise, quantization, ADC
clipping, then the faulty cells. In numpy it is ~15 calls on 24-36-element arrays per sheet,
~25 us each for five sheets at every tick of the simulated robot; `SheetSensor` binds a
sheet's constants (its sensor model as arrays) once and runs `raw_kernel`. The noise is
drawn by the caller's numpy Generator exactly as the specification draws it (one
`normal(0, std, n)` per sheet with std > 0, in sheet order), so runs keep their noise.
No fastmath: the results equal the specification's to rounding.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mcc_drake.control.tactile import TactileCalibration, TactileSensorModel
from mcc_drake.errors import ConfigError


@njit(cache=True, error_model="numpy")
def raw_kernel(forces, cell_gain, cell_bias, offset, gain, saturation, noise, quantization,
               raw_max, dead, stuck, stuck_value, nan_cells):
    """Raw intensities (n,) of true cell forces (n,) [N]: forces * cell_gain + cell_bias,
    clipped to [0, saturation], offset + f / gain, + noise (n,), rounded to `quantization`
    (> 0), clipped to [0, raw_max]; then dead cells read `offset`, stuck cells `stuck_value`
    and the nan cells NaN (index arrays, applied in that order)."""
    n = forces.shape[0]
    raw = np.empty(n)
    for s in range(n):
        f = forces[s] * cell_gain[s] + cell_bias[s]
        f = min(max(f, 0.0), saturation)
        raw[s] = (offset + f / gain) + noise[s]
    if quantization > 0.0:
        raw = np.round(raw / quantization) * quantization
    for s in range(n):
        raw[s] = min(max(raw[s], 0.0), raw_max)
    for s in dead:
        raw[s] = offset
    for s in stuck:
        raw[s] = stuck_value
    for s in nan_cells:
        raw[s] = np.nan
    return raw


def _indices(cells: list[int], n: int, what: str, sheet: str) -> np.ndarray:
    idx = np.asarray(sorted(set(int(c) for c in cells)), dtype=np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise ConfigError(f"tactile sheet '{sheet}': {what} {idx.tolist()} outside its "
                          f"{n} cells (0..{n - 1})")
    return idx


class SheetSensor:
    """One simulated sheet's sensor model (TactileSensorModel + calibration) as kernel arrays."""

    def __init__(self, name: str, num_cells: int, model: TactileSensorModel,
                 calibration: TactileCalibration):
        n = num_cells
        if model.cell_gain and len(model.cell_gain) != n:
            raise ConfigError(f"TactileSensorModel.cell_gain has {len(model.cell_gain)} entries"
                              f" for a sheet of {n} cells")
        self.name, self.num_cells = name, n
        self.noise_std = float(model.noise_std)
        self._gain = (np.asarray(model.cell_gain, dtype=float) if model.cell_gain
                      else np.ones(n))
        self._bias = np.zeros(n)
        if model.bias_force != 0.0:
            self._bias[_indices(model.bias_cells, n, "bias_cells", name)] = model.bias_force
        self._dead = _indices(model.dead_cells, n, "dead_cells", name)
        self._stuck = _indices(model.stuck_cells, n, "stuck_cells", name)
        self._nan = _indices(model.nan_cells, n, "nan_cells", name)
        self._zeros = np.zeros(n)
        self._scalars = (float(calibration.offset), float(calibration.gain),
                         float(calibration.saturation_force))
        self._quantization, self._raw_max = float(model.quantization), float(model.raw_max)
        self._stuck_value = float(model.stuck_value)
        self.raw(np.zeros(n), np.random.default_rng(0))  # compile now, not at a tick

    def raw(self, forces: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Raw intensities (n,) of the true cell forces (n,) [N]; draws the sheet's noise."""
        noise = (rng.normal(0.0, self.noise_std, size=self.num_cells) if self.noise_std > 0.0
                 else self._zeros)
        offset, gain, saturation = self._scalars
        return raw_kernel(np.ascontiguousarray(forces, dtype=float), self._gain, self._bias,
                          offset, gain, saturation, noise, self._quantization, self._raw_max,
                          self._dead, self._stuck, self._stuck_value, self._nan)
