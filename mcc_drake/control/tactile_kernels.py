"""Compiled per-sheet steps of the tactile pipeline (calibration, fault masks, monitor update).

One call per sheet and tick instead of ~60 numpy calls on 24-36-element arrays. The math is
exactly that of the numpy references, which stay the specification and are what the tests
compare these kernels with:
- `masked_forces` = control/tactile_faults.py `masked_cell_forces` (calibrate, fault_masks,
  noisy_cells, masking and neighbour interpolation, health counts) and also returns the
  unmasked calibration `calibrate`;
- `monitor_update` = `update_fault_monitor` with the "inside the load" rule (`_inside_load`;
  the sheet plane's basis, a constant of the sheet, is computed once by `sheet_plane_basis`).
No fastmath: results equal the numpy functions to rounding.

`SheetKernel` binds one sheet's constants (calibration, fault configuration, neighbour table,
cell positions) to the kernels.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mcc_drake.control.tactile import TactileCalibration
from mcc_drake.control.tactile_faults import STATE_BLOCKS, TactileFaultConfig
from mcc_drake.errors import SensorError


@njit(cache=True, error_model="numpy")
def _calibrate(raw, gain, offset, saturation, out):
    for i in range(raw.size):
        r = raw[i]
        if np.isfinite(r):
            out[i] = min(max(gain * (r - offset), 0.0), saturation)
        else:
            out[i] = np.nan


@njit(cache=True, error_model="numpy")
def masked_forces(raw, state, gain, offset, saturation, neighbours, dead_configured,
                  stuck_time, min_varying_fraction, dead_force, dead_time, noisy_factor,
                  noisy_min_rms, interpolate):
    """(masked forces (n,), health counts (5,), calibrated forces (n,)) of masked_cell_forces
    with `neighbours` (n, m) (an (n, 0) table: no interpolation) and dead_configured (n,) bool
    (TactileFaultConfig.dead_cells as a mask)."""
    n = raw.size
    forces = np.empty(n)
    _calibrate(raw, gain, offset, saturation, forces)
    # fault_masks
    n_finite = 0
    n_recent = 0
    recent = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if np.isfinite(forces[i]):
            n_finite += 1
            if state[n + i] < stuck_time:
                recent[i] = True
                n_recent += 1
    needed = min_varying_fraction * max(n_finite - 1, 1)
    rms = np.sqrt(state[4 * n:5 * n])
    median = np.median(rms) if n > 0 else 0.0
    valid = np.zeros(n, dtype=np.bool_)
    counts = np.zeros(5)
    out = np.zeros(n)
    for i in range(n):
        f = forces[i]
        if not np.isfinite(f):
            counts[0] += 1.0
            continue
        if state[2 * n + i] >= dead_time or dead_configured[i]:
            counts[1] += 1.0
            continue
        others_vary = (n_recent - (1 if recent[i] else 0)) >= needed
        if (not recent[i]) and f > dead_force and others_vary:
            counts[2] += 1.0
            continue
        if rms[i] > noisy_factor * median and rms[i] > noisy_min_rms:
            counts[3] += 1.0
            continue
        valid[i] = True
        counts[4] += 1.0
        out[i] = f
    m = neighbours.shape[1]
    if interpolate and m > 0 and counts[4] < n:
        filled = out.copy()
        for i in range(n):
            if valid[i]:
                continue
            k = 0
            num_loaded = 0
            total = 0.0
            for j in range(m):
                c = neighbours[i, j]
                if c >= 0 and valid[c]:
                    k += 1
                    total += out[c]
                    if out[c] > dead_force:
                        num_loaded += 1
            if num_loaded >= 2:
                filled[i] = total / k
        out = filled
    return out, counts, forces


@njit(cache=True, error_model="numpy")
def monitor_update(state, raw, gain, offset, saturation, neighbours, positions, basis,
                   use_positions, stuck_tolerance, dead_force, dead_neighbour_force,
                   dead_neighbour_fraction, noisy_time_constant, noisy_max_force,
                   noisy_load_hold, dt, learn_noise):
    """Next monitor state of update_fault_monitor(state, raw, calibrate(raw), neighbours, ...,
    positions if use_positions else None, learn_noise); basis (2, 3):
    sheet_plane_basis(positions)."""
    n = raw.size
    m = neighbours.shape[1]
    forces = np.empty(n)
    _calibrate(raw, gain, offset, saturation, forces)
    f = np.empty(n)
    finite = np.empty(n, dtype=np.bool_)
    for i in range(n):
        finite[i] = np.isfinite(raw[i])
        f[i] = forces[i] if finite[i] else 0.0
    new = np.empty(STATE_BLOCKS * n)
    change = np.empty(n)
    for i in range(n):
        p = state[3 * n + i]
        change[i] = f[i] - (p if np.isfinite(p) else f[i])
    alpha = dt / (noisy_time_constant + dt)
    loaded = False
    for i in range(n):
        changing = (finite[i] and np.isfinite(state[i])
                    and abs(raw[i] - state[i]) > stuck_tolerance)
        if changing and f[i] >= noisy_max_force:
            loaded = True  # a changing load (a stuck cell is none)
    for i in range(n):
        new[5 * n + i] = 0.0 if loaded else state[5 * n + i] + dt
    for i in range(n):
        nhas = 0
        nb_min = np.inf
        nb_max = 0.0
        nb_change = 0.0
        n_loaded = 0
        for j in range(m):
            c = neighbours[i, j]
            if c >= 0:
                nhas += 1
                nb_min = min(nb_min, f[c])
                nb_max = max(nb_max, f[c])
                nb_change += change[c]
                if f[c] >= dead_neighbour_force:
                    n_loaded += 1
        surrounded = nhas >= 2 and nb_min >= dead_neighbour_force
        zero = finite[i] and f[i] <= dead_force
        zero_loaded = zero and surrounded
        if use_positions and zero and not surrounded and n_loaded >= 3 \
                and n_loaded >= dead_neighbour_fraction * nhas:
            zero_loaded = _surrounded_by_load(i, positions, neighbours, f, basis,
                                              dead_neighbour_force)
        last = state[i]
        same = finite[i] and abs(raw[i] - last) <= stuck_tolerance
        new[i] = raw[i] if finite[i] else last
        new[n + i] = state[n + i] + dt if same else 0.0
        new[2 * n + i] = state[2 * n + i] + dt if zero_loaded else 0.0
        p = state[3 * n + i]
        new[3 * n + i] = f[i] if finite[i] else p
        previous = p if np.isfinite(p) else f[i]
        quiet = (learn_noise and nhas >= 2 and nb_max < dead_neighbour_force
                 and f[i] < noisy_max_force and previous < noisy_max_force
                 and new[5 * n + i] >= noisy_load_hold)
        noise = state[4 * n + i]
        if finite[i] and quiet:
            d = change[i] - nb_change / max(nhas, 1)
            new[4 * n + i] = noise + alpha * (d * d - noise)
        else:
            new[4 * n + i] = noise
    return new



@njit(cache=True, error_model="numpy")
def _surrounded_by_load(i, positions, neighbours, f, basis, dead_neighbour_force):
    """_inside_load's angular test for cell i: its loaded cells within 2.2 neighbour spacings
    leave no gap of half a turn or more around it (in the sheet's plane)."""
    n = positions.shape[0]
    r = np.empty(n)
    for c in range(n):
        s = 0.0
        for a in range(3):
            d = positions[c, a] - positions[i, a]
            s += d * d
        r[c] = np.sqrt(s)
    spacing = 0.0
    k = 0
    for j in range(neighbours.shape[1]):
        c = neighbours[i, j]
        if c >= 0:
            spacing += r[c]
            k += 1
    spacing /= k
    ang = np.empty(n)
    count = 0
    for c in range(n):
        if r[c] > 0.0 and r[c] < 2.2 * spacing and f[c] >= dead_neighbour_force:
            x = 0.0
            y = 0.0
            for a in range(3):
                d = positions[c, a] - positions[i, a]
                x += d * basis[0, a]
                y += d * basis[1, a]
            ang[count] = np.arctan2(y, x)
            count += 1
    if count < 3:
        return False
    ang = np.sort(ang[:count])
    gap = ang[0] + 2.0 * np.pi - ang[count - 1]
    for c in range(count - 1):
        gap = max(gap, ang[c + 1] - ang[c])
    return gap < np.pi - 1e-6


@njit(cache=True, error_model="numpy")
def masked_into(raw, state, params, neighbours, dead_configured, out):
    """masked_forces with its settings packed in params (SheetKernel: gain, offset,
    saturation, stuck_time, min_varying_fraction, dead_force, dead_time, noisy_factor,
    noisy_min_rms, interpolate (> 0.5)), written into out (n + 5,) = [masked forces (n),
    health counts (5)]: one dispatch of six arguments per tick."""
    n = raw.size
    forces, counts, _ = masked_forces(raw, state, params[0], params[1], params[2], neighbours,
                                      dead_configured, params[3], params[4], params[5],
                                      params[6], params[7], params[8], params[9] > 0.5)
    out[:n] = forces
    out[n:] = counts


@njit(cache=True, error_model="numpy")
def monitor_update_into(state, raw, params, neighbours, positions, basis, dt, learn_noise, out):
    """monitor_update with its settings packed in params (SheetKernel: gain, offset,
    saturation, use_positions (> 0.5), stuck_tolerance, dead_force, dead_neighbour_force,
    dead_neighbour_fraction, noisy_time_constant, noisy_max_force, noisy_load_hold), written
    into out (6n,) (the next monitor state)."""
    out[:] = monitor_update(state, raw, params[0], params[1], params[2], neighbours,
                            positions, basis, params[3] > 0.5, params[4], params[5], params[6],
                            params[7], params[8], params[9], params[10], dt, learn_noise)


@njit(cache=True, error_model="numpy")
def clipped_wrench_into(f, A, out):
    """out (n + 6,) = [clipped (n), A @ clipped (6)] of cell forces f (n,): the non-finite
    forces read 0, the negative ones are clipped to 0 (ContactEstimator's
    np.where(np.isfinite(f), np.maximum(f, 0.0), 0.0), then eq. 11 as w = A f)."""
    n = f.size
    for i in range(n):
        v = f[i]
        out[i] = v if np.isfinite(v) and v > 0.0 else 0.0
    out[n:] = np.dot(A, out[:n])  # BLAS, as numpy's A @ f: the same rounding


@njit(cache=True, error_model="numpy")
def tared_into(f, bias, saturated_at, out):
    """out (3n,) = [max(f - bias, 0) (the tared forces), 1.0 where f >= saturated_at else 0.0,
    f] of cell forces f (n,) and their tare bias (n,) (SheetHealth's np.maximum(f - bias, 0)
    and (f >= saturated_at).astype(float))."""
    n = f.size
    for i in range(n):
        d = f[i] - bias[i]
        out[i] = d if d > 0.0 or d != d else 0.0  # np.maximum: NaN stays NaN
        out[n + i] = 1.0 if f[i] >= saturated_at else 0.0
        out[2 * n + i] = f[i]


@njit(cache=True, error_model="numpy")
def low_pass_into(f, f_now, alpha, out):
    """out = f + alpha (f_now - f), or f_now when f has a non-finite entry or alpha < 0 (no
    filter): ContactEstimator's region filter."""
    restart = alpha < 0.0
    for i in range(f.size):
        if not np.isfinite(f[i]):
            restart = True
    for i in range(f.size):
        out[i] = f_now[i] if restart else f[i] + alpha * (f_now[i] - f[i])


def sheet_plane_basis(positions: np.ndarray) -> np.ndarray:
    """(2, 3) the first two principal directions of the cell positions (_inside_load's)."""
    centred = positions - positions.mean(axis=0)
    return np.ascontiguousarray(np.linalg.svd(centred, full_matrices=False)[2][:2])


class SheetKernel:
    """One sheet's calibration, fault configuration and geometry bound to the kernels."""

    def __init__(self, calibration: TactileCalibration, faults: TactileFaultConfig,
                 neighbours: np.ndarray | None, positions: np.ndarray | None) -> None:
        self._cal = (float(calibration.gain), float(calibration.offset),
                     float(calibration.saturation_force))
        self._faults = faults
        self._positions = None if positions is None else np.ascontiguousarray(positions, float)
        n = None if positions is None else len(positions)
        self._neighbours = (np.zeros((0 if n is None else n, 0), dtype=np.int64)
                            if neighbours is None
                            else np.ascontiguousarray(neighbours, dtype=np.int64))
        n = self._neighbours.shape[0] if n is None else n
        self._n = n
        self._dead = np.zeros(n, dtype=np.bool_)
        self._dead[list(faults.dead_cells)] = True
        self._basis = (np.zeros((2, 3)) if self._positions is None
                       else sheet_plane_basis(self._positions))
        c = faults
        self._masked_params = np.array(
            [*self._cal, c.stuck_time, c.stuck_min_varying_fraction, c.dead_force, c.dead_time,
             c.noisy_factor, c.noisy_min_rms, float(bool(c.interpolate_masked))], dtype=float)
        self._update_params = np.array(
            [*self._cal, float(self._positions is not None), c.stuck_tolerance, c.dead_force,
             c.dead_neighbour_force, c.dead_neighbour_fraction, c.noisy_time_constant,
             c.noisy_max_force, c.noisy_load_hold], dtype=float)
        self._positions_or_zeros = (np.zeros((n, 3)) if self._positions is None
                                    else self._positions)
        # Compile (or load from numba's cache) now, at construction, not at the first tick
        # of a real-time run. masked / update take writeable float64 copies; the *_into
        # calls of the TactileArray system take the raw input (a writeable array), the
        # Context's monitor state (a read-only view) and a writeable output: those are
        # the signatures warmed here.
        self.masked(np.zeros(n), np.zeros(STATE_BLOCKS * n))
        self.update(np.zeros(STATE_BLOCKS * n), np.zeros(n), 0.005)
        state = np.zeros(STATE_BLOCKS * n)
        state.setflags(write=False)
        self.masked_into(np.zeros(n), state, np.zeros(n + 5))
        self.update_into(state, np.zeros(n), 0.005, True, np.zeros(STATE_BLOCKS * n))

    def masked_into(self, raw: np.ndarray, state: np.ndarray, out: np.ndarray) -> None:
        """out (n + 5,) = [masked forces, health counts] of masked(raw, state) (no copies,
        no shape checks: the caller's ports and state have the sheet's sizes)."""
        masked_into(raw, state, self._masked_params, self._neighbours, self._dead, out)

    def update_into(self, state: np.ndarray, raw: np.ndarray, dt: float, learn_noise: bool,
                    out: np.ndarray) -> None:
        """out (6n,) = update(state, raw, dt, learn_noise) (no copies, no shape checks)."""
        monitor_update_into(state, raw, self._update_params, self._neighbours,
                            self._positions_or_zeros, self._basis, dt, learn_noise, out)

    def _check(self, raw: np.ndarray, state: np.ndarray) -> None:
        if raw.shape != (self._n,) or state.shape != (STATE_BLOCKS * self._n,):
            raise SensorError(f"tactile kernel: raw {raw.shape}, monitor state {state.shape}; "
                              f"expected ({self._n},) and ({STATE_BLOCKS * self._n},)")

    def masked(self, raw, state) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(masked forces, health counts, calibrated forces) = masked_cell_forces + calibrate."""
        raw, state = np.array(raw, dtype=float), np.array(state, dtype=float)
        self._check(raw, state)
        c = self._faults
        return masked_forces(raw, state, *self._cal, self._neighbours, self._dead,
                             float(c.stuck_time), float(c.stuck_min_varying_fraction),
                             float(c.dead_force), float(c.dead_time), float(c.noisy_factor),
                             float(c.noisy_min_rms), bool(c.interpolate_masked))

    def update(self, state, raw, dt: float, learn_noise: bool = True) -> np.ndarray:
        """update_fault_monitor(state, raw, calibrate(raw), neighbours, faults, dt, positions,
        learn_noise)."""
        raw, state = np.array(raw, dtype=float), np.array(state, dtype=float)
        self._check(raw, state)
        c = self._faults
        use = self._positions is not None
        positions = self._positions if use else np.zeros((self._n, 3))
        return monitor_update(state, raw, *self._cal, self._neighbours, positions, self._basis,
                              use, float(c.stuck_tolerance), float(c.dead_force),
                              float(c.dead_neighbour_force), float(c.dead_neighbour_fraction),
                              float(c.noisy_time_constant), float(c.noisy_max_force),
                              float(c.noisy_load_hold), float(dt), bool(learn_noise))
