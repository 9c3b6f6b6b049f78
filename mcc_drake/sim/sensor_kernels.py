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


@njit(cache=True, error_model="numpy")
def raw_all_kernel(forces, cell_gain, cell_bias, offset, gain, saturation, noise_std, z,
                   quantization, raw_max, dead, stuck, stuck_value, nan_cells, out):
    """`raw_kernel` of every sheet at once, into out (n,): per-cell arrays (n,) for the
    per-sheet settings (noise_std, quantization, raw_max, stuck_value), z (n,) the standard
    normal draws (0 for the cells of sheets without noise: they draw none), dead / stuck /
    nan_cells the sheets' faulty cells as indices into the concatenated cells."""
    n = forces.shape[0]
    for s in range(n):
        f = forces[s] * cell_gain[s] + cell_bias[s]
        f = min(max(f, 0.0), saturation)
        r = (offset + f / gain) + (0.0 + noise_std[s] * z[s])
        if quantization[s] > 0.0:
            r = np.round(r / quantization[s]) * quantization[s]
        out[s] = min(max(r, 0.0), raw_max[s])
    for s in dead:
        out[s] = offset
    for s in stuck:
        out[s] = stuck_value[s]
    for s in nan_cells:
        out[s] = np.nan


class SheetSensors:
    """Every sheet's SheetSensor in one compiled call per tick (`raw_into`): the sheets in
    order, their cells concatenated; the same values and draws as SheetSensor.raw per sheet
    (each sheet with noise_std > 0 draws its cells' standard normals, in sheet order)."""

    def __init__(self, sensors: list[SheetSensor]):
        self.sensors = list(sensors)
        n = sum(s.num_cells for s in self.sensors)
        self.num_cells = n
        per_cell = {k: np.empty(n) for k in ("noise_std", "quantization", "raw_max", "stuck")}
        gains, biases, dead, stuck, nan, draws = [], [], [], [], [], []
        start = 0
        for s in self.sensors:
            rows = slice(start, start + s.num_cells)
            per_cell["noise_std"][rows] = s.noise_std
            per_cell["quantization"][rows] = s._quantization
            per_cell["raw_max"][rows] = s._raw_max
            per_cell["stuck"][rows] = s._stuck_value
            gains.append(s._gain)
            biases.append(s._bias)
            dead.append(s._dead + start)
            stuck.append(s._stuck + start)
            nan.append(s._nan + start)
            if s.noise_std > 0.0:
                draws.append(np.arange(start, start + s.num_cells))
            start += s.num_cells
        scalars = {s._scalars for s in self.sensors}
        if len(scalars) > 1:
            raise ConfigError("SheetSensors: the sheets must share one calibration")
        self._scalars = scalars.pop() if scalars else (0.0, 1.0, 0.0)
        self._per_cell = per_cell
        def cat(parts, dtype):
            return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)

        self._gain, self._bias = cat(gains, float), cat(biases, float)
        self._dead, self._stuck = cat(dead, np.int64), cat(stuck, np.int64)
        self._nan = cat(nan, np.int64)
        #: Cells that draw noise, in draw order; the number of draws per tick.
        self.draw_cells = cat(draws, np.int64)
        self.num_draws = len(self.draw_cells)
        self._z = np.zeros(n)
        self.raw_into(np.zeros(n), np.zeros(self.num_draws), np.empty(n))  # compile now

    def raw_into(self, forces: np.ndarray, z: np.ndarray, out: np.ndarray) -> None:
        """out (n,) = the raw intensities of the concatenated true cell forces (n,) [N]; z
        (num_draws,): the standard normal draws of the noisy sheets' cells, in order."""
        self._z[self.draw_cells] = z
        offset, gain, saturation = self._scalars
        c = self._per_cell
        raw_all_kernel(forces, self._gain, self._bias, offset, gain, saturation,
                       c["noise_std"], self._z, c["quantization"], c["raw_max"], self._dead,
                       self._stuck, c["stuck"], self._nan, out)
