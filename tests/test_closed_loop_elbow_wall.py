"""Closed-loop run of the elbow-wall scenario's first phase in MuJoCo (METHOD.md §10 A).

What works today: from the standing start with the right arm raised (the motion's
initial_configuration), the CoM shifts toward the wall (to y = -0.09, over the right sole's
edge) while the elbow swings toward the wall, without any unplanned contact or fall. The elbow
touch-down and the walk do not yet work (the pad ends the swing short of the wall; see the
scenario file and the report), so this test stops before the touch-down.
"""

import numpy as np
import pytest

from mcc_drake.run import run_scenario
from mcc_drake.scenario import load_scenario

pytestmark = pytest.mark.slow


def test_elbow_wall_approach_phase_completes_without_falling():
    result = run_scenario(load_scenario("elbow-wall", ["duration=3.5"]), None,
                          record_html=False, plots=False)
    s, log = result.summary, result.log
    assert not s["fell"], s["fall_reason"]
    assert s["completed"]
    # The CoM moved toward the wall (y < -0.05) and stayed over the feet (feet ZMP defined).
    assert log["com_true"][-1, 1] < -0.05
    assert np.all(np.abs(log["base_rpy"][:, :2]) < 0.1)
