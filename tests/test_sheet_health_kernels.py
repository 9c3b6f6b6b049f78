"""The compiled sheet health step (control/sheet_health_kernels.py) against the numpy
specification (control/sheet_health.py tare_step + health_step) on random limb states around
every threshold, with NaN filters, saturation, faulty cells, CoP offsets, partial and zero
plan weights and the time before the controller start."""

import numpy as np
import pytest

from mcc_drake.control import sheet_health as H
from mcc_drake.control.sheet_health_kernels import health_params, limb_step_into

DT = 0.005
ACC = 7  # SheetHealth's common state before the first limb


def _reference(x, o, forces, health, t, weight, measured, expected, saturated, cop, started,
               cfg):
    x = x.copy()
    n, b = len(forces), o + H.LIMB_STATE
    x[b : b + n] = H.tare_step(x[b : b + n], forces, weight, DT, cfg)
    if not started:
        x[o:b] = H.initial_limb_state()
        return x
    faulty = float(health[:4].sum()) / max(float(health.sum()), 1.0)
    x[o:b] = H.health_step(x[o:b], t=t, dt=DT, weight=weight, measured=measured,
                           expected=expected, faulty_fraction=faulty, config=cfg,
                           saturated=saturated, cop_offset=cop)
    return x


def _random_limb_state(rng, cfg) -> np.ndarray:
    x = H.initial_limb_state()
    x[0] = rng.choice([1.0, 0.5, 0.001])
    x[1] = rng.choice([0.0, cfg.degrade_time - DT, cfg.degrade_time, rng.uniform(0, 1)])
    x[2] = rng.choice([0.0, 1.0], p=[0.8, 0.2])
    x[3] = np.nan if x[2] < 0.5 else rng.uniform(0, 10)
    x[4] = 0.0 if x[2] < 0.5 else float(rng.integers(1, 6))
    x[5] = rng.choice([np.nan, rng.uniform(0, 300), 0.0])
    x[6] = rng.choice([np.nan, rng.uniform(-50, 300), 0.0, 160.0])
    x[7] = rng.choice([0.0, cfg.settle_time - 1e-9 - DT, cfg.settle_time, rng.uniform(0, 2)])
    if rng.random() < 0.5:
        x[8:10] = rng.normal(0.0, 0.08, 2)
    return x


@pytest.mark.parametrize("cfg", [
    H.SheetHealthConfig(),
    H.SheetHealthConfig(cop_check=True, cop_min_balance_force=10.0, cop_min_sheet_force=5.0),
    H.SheetHealthConfig(enabled=False, tare=False),
    H.SheetHealthConfig(saturation_check=False, absolute_tolerance=0.0, degrade_time=0.0),
], ids=["default", "cop", "disabled-no-tare", "strict"])
def test_kernel_equals_numpy_on_random_limb_states(cfg):
    rng = np.random.default_rng(11)
    p = health_params(cfg)
    n = 36
    reasons, trusts = set(), []
    for k in range(3000):
        o = ACC + (k % 2) * (H.LIMB_STATE + n)  # the first or the second sheet of two
        x = rng.normal(0.0, 1.0, ACC + 2 * (H.LIMB_STATE + n))
        for first in (ACC, ACC + H.LIMB_STATE + n):
            x[first : first + H.LIMB_STATE] = _random_limb_state(rng, cfg)
            x[first + H.LIMB_STATE : first + H.LIMB_STATE + n] = rng.uniform(0, 8, n)
        forces = rng.uniform(0.0, rng.choice([0.5, 2.0, 15.0]), n)
        health = [np.array([0.0, 0, 0, 0, 36]), np.array([5.0, 10, 3, 2, 16]),
                  np.zeros(5)][rng.integers(3)]
        weight = float(rng.choice([0.0, 0.4, 1.0]))
        measured = float(rng.choice([0.0, rng.uniform(0, 300)]))
        expected = float(rng.choice([0.0, rng.uniform(-20, 300)]))
        saturated = bool(rng.random() < 0.1)
        cop = [None, rng.normal(0.0, 0.15, 2), np.array([np.nan, 0.1])][rng.integers(3)]
        started = bool(rng.random() < 0.9)
        t = float(rng.uniform(0.0, 10.0))
        ref = _reference(x, o, forces, health, t, weight, measured, expected, saturated, cop,
                         started, cfg)
        got = x.copy()
        c = np.full(2, np.nan) if cop is None else cop
        limb_step_into(got, o, forces, float(forces.sum()), health, t, DT, weight, measured,
                       expected, saturated, c[0], c[1], started, p)
        np.testing.assert_array_equal(got, ref)  # the same operations: bit-identical
        reasons.add(ref[o + 4])
        trusts.append(ref[o])
    if cfg.enabled:  # the cases reach degradations of several reasons and a trust ramp
        assert len(reasons) >= 4, reasons
        assert min(trusts) < 1.0


def test_health_params_follow_the_config_fields():
    cfg = H.SheetHealthConfig(tare_max_total=12.5, blend_time=0.25, cop_check=True)
    p = health_params(cfg)
    assert p[1] == 12.5 and p[19] == 0.25 and p[5] == 1.0 and p[0] == 1.0
