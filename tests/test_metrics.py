import numpy as np
import pytest

from mcc_drake.analysis.metrics import (
    FallCriteria,
    base_tilt_deg,
    cop_from_wrench,
    fall_reason,
    feet_only_zmp,
    polygon_margin,
    rectangle_margin,
)
from mcc_drake.control.so3 import rpy_to_matrix
from mcc_drake.errors import ConfigError


def test_tilt_and_fall_reasons():
    crit = FallCriteria()
    upright = np.eye(3)
    assert base_tilt_deg(rpy_to_matrix([0.0, 0.5, 0.0])) == pytest.approx(np.degrees(0.5))
    assert fall_reason(crit, upright, np.array([0, 0, 0.8]), {"R_ANKLE_P_S"},
                       {"R_ANKLE_P_S"}) is None
    assert "tilt" in fall_reason(crit, rpy_to_matrix([0.6, 0, 0]), np.array([0, 0, 0.8]),
                                 set(), set())
    assert "height" in fall_reason(crit, upright, np.array([0, 0, 0.2]), set(), set())
    assert "WAIST" in fall_reason(crit, upright, np.array([0, 0, 0.8]), {"WAIST_R_S"},
                                  {"R_ANKLE_P_S"})


def test_fall_criteria_validation():
    with pytest.raises(ConfigError, match="max_tilt_deg"):
        FallCriteria(max_tilt_deg=-1.0)


def test_cop_of_offset_force():
    # A 100 N normal force at (0.02, -0.01) in C gives moment r x f about the origin.
    f = np.array([0, 0, 100.0])
    r = np.array([0.02, -0.01, 0.0])
    w = np.concatenate([np.cross(r, f), f])
    np.testing.assert_allclose(cop_from_wrench(w), r[:2])
    assert cop_from_wrench(np.zeros(6)) is None


def test_feet_only_zmp_is_cop_of_both_feet():
    # Two feet with pure normal forces at their sensors (sensors 0.1 m above the sole).
    left = (np.array([0.0, 0.1, 0.1]), np.array([0, 0, 0, 0, 0, 300.0]))
    right = (np.array([0.0, -0.1, 0.1]), np.array([0, 0, 0, 0, 0, 100.0]))
    zmp = feet_only_zmp([left, right])
    np.testing.assert_allclose(zmp, [0.0, 0.05], atol=1e-12)
    # A horizontal force at a raised sensor shifts the ZMP (moment about the ground).
    push = (np.array([0.0, 0.0, 0.1]), np.array([0, 0, 0, 10.0, 0, 400.0]))
    np.testing.assert_allclose(feet_only_zmp([push]), [-10 * 0.1 / 400, 0.0], atol=1e-12)


def test_margins():
    square = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1.0]])
    assert polygon_margin(np.zeros(2), square) == pytest.approx(1.0)
    assert polygon_margin(np.array([1.5, 0]), square) == pytest.approx(-0.5)
    assert rectangle_margin(np.array([0.5, 0]), np.array([-1, -1]), np.array([1, 1])) == \
        pytest.approx(0.5)
