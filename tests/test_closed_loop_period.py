"""Closed loop at a control period other than the default 5 ms (every stage, the robot's
sample and the log at 4 ms): the knee motion's CoM shift onto the right foot and the start of
the left foot's unloading, in MuJoCo."""

import numpy as np
import pytest

from mcc_drake.run import run_scenario
from mcc_drake.scenario import load_scenario

pytestmark = pytest.mark.slow

RIGHT_FOOT_Y = -0.096  # [m] (knee_contact.yaml)


def test_knee_motion_com_shift_at_a_4ms_control_period():
    scenario = load_scenario("knee-contact", ["controller.control_period=0.004",
                                              "duration=4.6"])
    result = run_scenario(scenario, None, record_html=False, plots=False)
    s, log = result.summary, result.log
    assert not s["fell"], s["fall_reason"]
    t = log["t"]
    np.testing.assert_allclose(np.diff(t), 0.004, atol=1e-9)  # logged at the control period
    # Motion time 2.0 (scenario 3.0): the CoM is over the right foot; it stays there while
    # the left foot unloads (motion 3.0 on).
    late = t >= 3.4
    com = log["com_true"][late]
    assert np.all(np.abs(com[:, 1] - RIGHT_FOOT_Y) < 0.02), com[:, 1].min()
    assert np.all(np.abs(log["base_rpy"][late, :2]) < 0.05)
    # The right foot carries the weight by the end, the left foot little.
    right = -log["wrench_measured_right_foot"][t >= 4.4, 5]
    left = -log["wrench_measured_left_foot"][t >= 4.4, 5]
    assert right.min() > 0.8 * 62.4 * 9.81 and left.max() < 0.2 * 62.4 * 9.81
