"""Per-cell fault monitor of a tactile sheet (NaN, dead, stuck, noisy cells), pure numpy.

Split from control/tactile.py (which re-exports it). The monitor state is a flat array kept in
a Drake Context by the `TactileArray` system.
"""

from dataclasses import dataclass, field

import numpy as np

from mcc_drake.control.tactile import TactileCalibration, _require, calibrate
from mcc_drake.errors import SensorError


# --------------------------------------------------------------------------------------------
# Fault monitor (NaN / dead / stuck cells); state is a flat array kept in a Drake Context
# --------------------------------------------------------------------------------------------
@dataclass
class TactileFaultConfig:
    """When a cell is declared faulty and masked to zero force."""

    # Cells known to be broken (indices), always masked.
    dead_cells: list[int] = field(default_factory=list)
    # A cell is stuck when its raw value has not changed by more than `stuck_tolerance` for
    # `stuck_time` [s] while it reports a force and other cells varied in that window.
    stuck_time: float = 2.0
    # Largest raw change still counted as "unchanged" [unit], >= 0.
    stuck_tolerance: float = 1e-9
    # Fraction of the other valid cells that must have varied within `stuck_time`, in (0, 1].
    stuck_min_varying_fraction: float = 0.2
    # A cell is dead when it reads ~zero (<= dead_force [N]) for `dead_time` [s] while every
    # neighbour (within 1.5 pitch) carries >= dead_neighbour_force [N].
    dead_time: float = 0.5
    dead_force: float = 0.05
    dead_neighbour_force: float = 3.0
    # ... or while at least this fraction (and at least 3) of its neighbours carry load, on
    # all sides of it: a cluster of dead cells under the load has dead neighbours itself, so
    # "every neighbour loaded" misses all but isolated dead cells (the issue-14 fall with
    # three dead cells); "on all sides" keeps the cells just outside a contact's edge healthy.
    dead_neighbour_fraction: float = 0.5
    # A cell is noisy when the RMS of its tick-to-tick force change minus its neighbours'
    # mean change (low-passed over noisy_time_constant [s], learned while its neighbours are
    # unloaded, kept under a load) exceeds noisy_factor times the sheet's median and
    # noisy_min_rms [N]: a loose or damaged channel. A uniformly noisy sheet flags no cell.
    noisy_time_constant: float = 0.5
    noisy_factor: float = 4.0
    noisy_min_rms: float = 2.0
    # A reading above this [N] is a load, not noise: the statistic is not updated when the
    # reading or the one before it is above it.
    noisy_max_force: float = 20.0
    # ... and not for this long [s] after ANY cell of the sheet read above noisy_max_force
    # with a changing value (a stuck cell is no load):
    # the sheet is in contact, and its light cells are the contact's, not noise. A rigid pad
    # resting on one edge cell rocks to a neighbour or to the opposite corner and lifts off
    # for up to ~0.1 s between 50-150 N ticks (the elbow pad on the wall; learned, those
    # 0-20 N hops masked the loaded cells); a loose channel out of contact (5 N RMS) stays
    # below 20 N and keeps being learned.
    noisy_load_hold: float = 1.0
    # A masked (faulty) cell whose valid neighbours carry load reads their mean instead of 0,
    # so that a dead cell under the load does not remove its share from the sheet's total and
    # centre of pressure (the pressure of a pad on a surface is smooth at one cell pitch).
    interpolate_masked: bool = True

    def __post_init__(self) -> None:
        _require(self.stuck_time > 0.0, "TactileFaultConfig.stuck_time", "> 0", self.stuck_time)
        _require(
            self.stuck_tolerance >= 0.0,
            "TactileFaultConfig.stuck_tolerance",
            ">= 0",
            self.stuck_tolerance,
        )
        _require(
            0.0 < self.stuck_min_varying_fraction <= 1.0,
            "TactileFaultConfig.stuck_min_varying_fraction",
            "in (0, 1]",
            self.stuck_min_varying_fraction,
        )
        _require(self.dead_time > 0.0, "TactileFaultConfig.dead_time", "> 0", self.dead_time)
        _require(self.dead_force >= 0.0, "TactileFaultConfig.dead_force", ">= 0", self.dead_force)
        _require(
            self.dead_neighbour_force > self.dead_force,
            "TactileFaultConfig.dead_neighbour_force",
            "> dead_force",
            self.dead_neighbour_force,
        )
        _require(0.0 < self.dead_neighbour_fraction <= 1.0,
                 "TactileFaultConfig.dead_neighbour_fraction", "in (0, 1]",
                 self.dead_neighbour_fraction)
        _require(self.noisy_time_constant > 0.0, "TactileFaultConfig.noisy_time_constant", "> 0",
                 self.noisy_time_constant)
        _require(self.noisy_factor > 1.0, "TactileFaultConfig.noisy_factor", "> 1",
                 self.noisy_factor)
        _require(self.noisy_min_rms >= 0.0, "TactileFaultConfig.noisy_min_rms", ">= 0",
                 self.noisy_min_rms)
        _require(self.noisy_load_hold >= 0.0, "TactileFaultConfig.noisy_load_hold", ">= 0",
                 self.noisy_load_hold)


def neighbour_table(positions: np.ndarray, radius: float) -> np.ndarray:
    """(n, m) indices of the cells within `radius` [m] of each cell, padded with -1.

    Layout-agnostic (square or hex grids, flat or curved sheets).
    """
    d = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=2)
    near = (d <= radius) & ~np.eye(len(positions), dtype=bool)
    m = max(int(near.sum(axis=1).max(initial=0)), 1)
    table = -np.ones((len(positions), m), dtype=int)
    for i, row in enumerate(near):
        idx = np.flatnonzero(row)
        table[i, : len(idx)] = idx
    return table


STATE_BLOCKS = 6


def initial_monitor_state(n: int) -> np.ndarray:
    """Monitor state (6n,) = [last raw (n) (NaN = none yet), time since the raw value last
    changed (n) [s], time spent at zero while surrounded by loaded cells (n) [s], last force
    (n) [N] (NaN = none yet), low-passed squared tick-to-tick force change (n) [N^2], time
    since a cell of the sheet last read above noisy_max_force with a changing raw value (n,
    all equal) [s] (1e9: never)]."""
    n5 = np.full(n, np.nan)
    return np.concatenate([n5, np.zeros(n), np.zeros(n), n5, np.zeros(n), np.full(n, 1e9)])


def noisy_cells(state: np.ndarray, config: TactileFaultConfig) -> np.ndarray:
    """(n,) bool: cells whose force-change RMS stands out from the sheet's median."""
    n = len(state) // STATE_BLOCKS
    rms = np.sqrt(state[4 * n : 5 * n])
    median = float(np.median(rms)) if n else 0.0
    return (rms > config.noisy_factor * median) & (rms > config.noisy_min_rms)


def fault_masks(
    state: np.ndarray, forces: np.ndarray, config: TactileFaultConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(dead (n,) bool, stuck (n,) bool) flags from a monitor state and the current forces.

    Stuck: unchanged for >= stuck_time while reporting a force and while enough of the other
    valid cells changed within that window (a static load on a noiseless sheet is not a
    fault). Dead: configured, or zero while surrounded by loaded cells for >= dead_time.
    """
    n = len(forces)
    since_change, zero_time = state[n : 2 * n], state[2 * n : 3 * n]
    finite = np.isfinite(forces)
    recent = finite & (since_change < config.stuck_time)
    needed = config.stuck_min_varying_fraction * max(np.count_nonzero(finite) - 1, 1)
    others_vary = (np.count_nonzero(recent) - recent) >= needed
    loaded = np.where(finite, forces, 0.0) > config.dead_force
    stuck = ~recent & loaded & others_vary
    dead = zero_time >= config.dead_time
    if config.dead_cells:
        dead[config.dead_cells] = True
    return dead, stuck


def _inside_load(positions: np.ndarray, neighbours: np.ndarray, loaded: np.ndarray,
                 forces: np.ndarray, config: TactileFaultConfig) -> np.ndarray:
    """(n,) bool: at least 3 and dead_neighbour_fraction of the neighbours are loaded, and the
    loaded cells within 2.2 neighbour distances surround the cell (no angular gap of half a
    turn or more, seen in the sheet's plane): the cell is inside the contact. A cell just
    outside a contact's edge has its loaded cells on one side only."""
    has = neighbours >= 0
    k = loaded.sum(axis=1)
    out = (k >= 3) & (k >= config.dead_neighbour_fraction * has.sum(axis=1))
    if not out.any():
        return out
    centred = positions - positions.mean(axis=0)
    basis = np.linalg.svd(centred, full_matrices=False)[2][:2]  # the sheet's plane
    for i in np.flatnonzero(out):
        d = positions - positions[i]
        r = np.linalg.norm(d, axis=1)
        spacing = r[neighbours[i][has[i]]].mean()
        near = (r > 0.0) & (r < 2.2 * spacing) & (forces >= config.dead_neighbour_force)
        ang = np.sort(np.arctan2(d[near] @ basis[1], d[near] @ basis[0]))
        gaps = np.diff(np.concatenate([ang, ang[:1] + 2.0 * np.pi]))
        out[i] = ang.size >= 3 and gaps.max() < np.pi - 1e-6
    return out


def update_fault_monitor(
    state: np.ndarray,
    raw: np.ndarray,
    forces: np.ndarray,
    neighbours: np.ndarray,
    config: TactileFaultConfig,
    dt: float,
    positions: np.ndarray | None = None,
    learn_noise: bool = True,
) -> np.ndarray:
    """Next monitor state after one period dt [s] with raw (n,) and calibrated forces (n,).

    positions (n,3) [m] of the cells enable the "inside the load" dead-cell rule (loaded
    neighbours on all sides, see TactileFaultConfig.dead_neighbour_fraction).
    learn_noise False freezes the noise statistic (TactileArray: while the sheet's limb is
    planned in contact; from the sheet alone a load on one cell is not told from noise).

    Timers run while their condition holds and reset otherwise, so a cell recovers as soon
    as it behaves again. `forces` is the unmasked calibration (NaN allowed), `neighbours`
    the (n, m) table of `neighbour_table`.
    """
    n = len(raw)
    last, since_change, zero_time = state[:n], state[n : 2 * n], state[2 * n : 3 * n]
    f_prev, noise, since_load = state[3 * n : 4 * n], state[4 * n : 5 * n], state[5 * n :]
    finite = np.isfinite(raw)
    same = finite & (np.abs(raw - last) <= config.stuck_tolerance)  # NaN compares False
    f = np.where(finite, forces, 0.0)
    has = neighbours >= 0
    f_nb = np.where(has, f[neighbours], np.inf)
    surrounded = (has.sum(axis=1) >= 2) & (f_nb.min(axis=1) >= config.dead_neighbour_force)
    zero_loaded = finite & (f <= config.dead_force) & surrounded
    if positions is not None:
        zero = finite & (f <= config.dead_force) & ~surrounded
        if zero.any():
            zero_loaded |= zero & _inside_load(
                positions, neighbours, has & (f_nb >= config.dead_neighbour_force), f, config)
    # Noise statistic: a cell's force change minus its neighbours' mean change. A load change
    # is smooth at one cell pitch (it cancels), a noisy channel's change is not.
    change = f - np.where(np.isfinite(f_prev), f_prev, f)
    nb_change = np.where(has, change[neighbours], 0.0).sum(axis=1) / np.maximum(has.sum(axis=1), 1)
    # Learned only while the neighbourhood is unloaded (the sheet's noise floor, before a
    # touch-down or after lift-off) and frozen under a load: a point load rocking on one
    # cell changes that cell alone and would otherwise look like noise (then masking the only
    # loaded cell makes the force loop press on; seen in the closed loop).
    # Both ends of the change below noisy_max_force: a cell that lets go of a load (190 N ->
    # 0 when a rigid pad rocks off the single cell it rested on, the seated thighs) unloads,
    # it is not noisy; learning that drop as noise masked the sitting robot's only loaded
    # cells and the sheets read ~1 N of a 300 N load.
    previous = np.where(np.isfinite(f_prev), f_prev, f)
    # Nor while the sheet is (or just was) in contact: a rigid pad resting on ONE cell rocks
    # to another cell or lifts off between ticks (the elbow pad on the wall's edge: 0-20 N
    # moved per tick with that cell's neighbours unloaded), which looks like a loose channel
    # from the cells alone and, learned, masked the only loaded cell (a 23-126 N elbow load
    # read as 0 N); hence noisy_load_hold and learn_noise (the plan: limb out of contact).
    # A cell counts as loaded only while its value changes (a stuck cell at 20 N is no load).
    changing = finite & np.isfinite(last) & (np.abs(raw - last) > config.stuck_tolerance)
    loaded = bool(np.any(changing & (f >= config.noisy_max_force)))
    since_new = np.zeros(n) if loaded else since_load + dt
    quiet = ((has.sum(axis=1) >= 2) & (np.where(has, f_nb, 0.0).max(axis=1)
                                       < config.dead_neighbour_force)
             & (f < config.noisy_max_force) & (previous < config.noisy_max_force)
             & (since_new >= config.noisy_load_hold) & bool(learn_noise))
    alpha = dt / (config.noisy_time_constant + dt)
    noise_new = np.where(finite & quiet, noise + alpha * ((change - nb_change) ** 2 - noise),
                         noise)
    return np.concatenate(
        [
            np.where(finite, raw, last),
            np.where(same, since_change + dt, 0.0),
            np.where(zero_loaded, zero_time + dt, 0.0),
            np.where(finite, f, f_prev),
            noise_new,
            since_new,
        ]
    )


def masked_cell_forces(
    raw: np.ndarray,
    state: np.ndarray,
    cal: TactileCalibration,
    config: TactileFaultConfig,
    neighbours: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Calibrated forces [N] (n,) with faulty cells masked, and health counts (5,).

    health = [non-finite cells, dead cells (configured or detected), stuck cells, noisy cells,
    valid cells]. A cell counted in several classes is counted once, in the first one.
    A masked cell reads 0, or, with `neighbours` given and config.interpolate_masked, the mean
    of its valid neighbours when at least two of them carry more than dead_force. Never NaN.
    """
    raw = np.asarray(raw, dtype=float)
    n = len(raw)
    if state.shape != (STATE_BLOCKS * n,):
        raise SensorError(f"tactile monitor state has shape {state.shape}, "
                          f"expected ({STATE_BLOCKS * n},)")
    forces = calibrate(raw, cal)
    bad_value = ~np.isfinite(forces)
    dead, stuck = fault_masks(state, forces, config)
    dead &= ~bad_value
    stuck &= ~(bad_value | dead)
    noisy = noisy_cells(state, config) & ~(bad_value | dead | stuck)
    valid = ~(bad_value | dead | stuck | noisy)
    counts = [np.count_nonzero(m) for m in (bad_value, dead, stuck, noisy, valid)]
    out = np.where(valid, forces, 0.0)
    if neighbours is not None and config.interpolate_masked and not valid.all():
        has = (neighbours >= 0) & valid[np.maximum(neighbours, 0)]
        f_nb = np.where(has, out[np.maximum(neighbours, 0)], 0.0)
        k = has.sum(axis=1)
        loaded = (has & (f_nb > config.dead_force)).sum(axis=1) >= 2
        fill = ~valid & loaded
        out[fill] = f_nb[fill].sum(axis=1) / k[fill]
    return out, np.array(counts, dtype=float)
