"""Compiled per-sheet step of the sheet health check (tare and health state in one call).

The numpy functions of control/sheet_health.py stay the specification: `limb_step_into` is
`tare_step` followed by `health_step` (or, before the controller starts, the initial limb
state), with the same operations in the same order (no fastmath), and is compared with them
in tests/test_sheet_health_kernels.py. `health_params` packs a SheetHealthConfig for it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mcc_drake.control.sheet_health import LIMB_STATE, SheetHealthConfig

# Order of the settings in the packed array (health_params).
_FIELDS = ("tare", "tare_max_total", "tare_time_constant", "tare_max_force", "filter_time",
           "cop_check", "settle_time", "cop_min_balance_force", "cop_min_sheet_force",
           "enabled", "max_faulty_fraction", "saturation_check", "min_expected_force",
           "below_tolerance", "above_tolerance", "absolute_tolerance", "cop_tolerance",
           "cop_uncovered_distance", "degrade_time", "blend_time")


def health_params(config: SheetHealthConfig) -> np.ndarray:
    """The settings of `config` as the float array limb_step_into reads (booleans as 0 / 1)."""
    return np.array([float(getattr(config, name)) for name in _FIELDS], dtype=float)


@njit(cache=True, error_model="numpy")
def _limb_health(x, t, dt, weight, measured, expected, faulty, saturated, cop0, cop1, p):
    """health_step on the limb state x (LIMB_STATE,) in place."""
    if weight <= 0.0:
        _initial(x)
        return
    alpha = dt / (p[4] + dt)
    x[5] = measured if not np.isfinite(x[5]) else x[5] + alpha * (measured - x[5])
    x[6] = expected if not np.isfinite(x[6]) else x[6] + alpha * (expected - x[6])
    x[7] = x[7] + dt if weight >= 1.0 else 0.0
    settled = x[7] >= p[6] - 1e-9
    if (p[5] > 0.5 and np.isfinite(cop0) and np.isfinite(cop1) and settled
            and x[6] >= p[7] and x[5] >= p[8]):
        if np.isfinite(x[8]) and np.isfinite(x[9]):
            x[8] = x[8] + alpha * (cop0 - x[8])
            x[9] = x[9] + alpha * (cop1 - x[9])
        else:
            x[8], x[9] = cop0, cop1
    else:
        x[8], x[9] = np.nan, np.nan
    if p[9] > 0.5 and x[2] < 0.5:
        reason = 0
        larger = x[5] if x[5] > x[6] else x[6]  # Python's max(x[6], x[5])
        if faulty > p[10]:
            reason = 3
        elif saturated and p[11] > 0.5:
            reason = 4
        elif settled and larger >= p[12]:
            e = 0.0 if 0.0 > x[6] else x[6]  # disagreement
            if x[5] < (1.0 - p[13]) * e - p[15]:
                reason = 1
            elif x[5] > (1.0 + p[14]) * e + p[15]:
                reason = 2
            if reason == 0 and np.hypot(x[8], x[9]) > _cop_tolerance(x, p):
                reason = 5
        x[1] = x[1] + dt if reason else 0.0
        if reason and x[1] >= p[18]:
            x[2], x[3], x[4] = 1.0, t, float(reason)
    if x[2] > 0.5:
        v = x[0] - dt / p[19]
        x[0] = v if v > 0.0 else 0.0  # Python's max(0.0, v)


@njit(cache=True, error_model="numpy")
def _cop_tolerance(x, p):
    """cop_tolerance of the limb state x."""
    r = x[5] / x[6] if np.isfinite(x[5]) and np.isfinite(x[6]) and x[6] > 0.0 else 0.0
    r = r if not 0.0 > r else 0.0
    r = r if not 1.0 < r else 1.0
    return p[16] + (1.0 - r) * p[17]


@njit(cache=True, error_model="numpy")
def _initial(x):
    """initial_limb_state() into x."""
    x[:] = np.nan
    x[0], x[1], x[2], x[4], x[7] = 1.0, 0.0, 0.0, 0.0, 0.0


@njit(cache=True, error_model="numpy")
def limb_step_into(x, o, forces, forces_total, health, t, dt, weight, measured, expected,
                   saturated, cop0, cop1, started, p):
    """One sheet's update on the SheetHealth state x in place: its tare (the n = forces.size
    values after x[o : o + LIMB_STATE]) by tare_step(bias, forces, weight, dt) with
    forces_total = float(forces.sum()) (numpy's sum, given by the caller), then its limb state
    x[o : o + LIMB_STATE] by health_step(..., faulty_fraction = health[:4].sum() /
    max(health.sum(), 1), cop_offset = (cop0, cop1) (NaN: none)) when started, else the
    initial limb state. p: health_params(config)."""
    n = forces.size
    b = o + LIMB_STATE
    if not (p[0] < 0.5 or weight > 0.0 or forces_total > p[1]):
        alpha = dt / (p[2] + dt)
        for i in range(n):
            f = forces[i]
            target = f if f < p[3] or f != f else p[3]  # np.minimum(forces, tare_max_force)
            x[b + i] = x[b + i] + alpha * (target - x[b + i])
    limb = x[o:b]
    if not started:
        _initial(limb)
        return
    bad = 0.0
    for i in range(4):
        bad += health[i]
    total = bad + health[4]
    faulty = bad / (total if total > 1.0 else 1.0)
    _limb_health(limb, t, dt, weight, measured, expected, faulty, saturated, cop0, cop1, p)
