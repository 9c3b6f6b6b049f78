"""Closed-loop knee runs with tactile feedback ON under the two fault classes that made it fall
(issue 14): a slippery knee block (friction 0.3 while the motion plans 0.5) and three dead
cells under the knee's load. Without tactile feedback neither falls (README "Tactile feedback
under faults": the full on/off x 2-seed sweep over every fault class); these CI runs check
that with tactile feedback the robot does not fall either, and how the controller got there.
"""

import numpy as np
import pytest

from mcc_drake.run import run_scenario
from mcc_drake.scenario import load_scenario

pytestmark = pytest.mark.slow

# Three adjacent cells of the left knee sheet that carry ~40 N of the settled load in the
# nominal run (rows 2-3, columns 1-2 of its 6 x 6 grid).
DEAD_UNDER_LOAD = "sim.dead_cells=[left_knee:13, left_knee:14, left_knee:19]"


def _run(*overrides):
    return run_scenario(load_scenario("knee-contact", list(overrides)), None,
                        record_html=False, plots=False)


@pytest.mark.parametrize("fault", ["scene.block_friction=0.3", DEAD_UNDER_LOAD])
def test_tactile_feedback_does_not_fall_under_the_fault(fault):
    result = _run(fault)
    s, log = result.summary, result.log
    assert not s["fell"], s["fall_reason"]
    assert s["completed"]
    knee = s["tactile"]["left_knee"]
    end = log["t"] >= log["t"][-1] - 1.0
    # Balanced on the right foot and the left knee at the end (the knee really carries load,
    # as the foot F/T says: the weight minus the foot's share).
    foot = -log["wrench_measured_right_foot"][end, 5]
    assert 150.0 < foot.mean() < 62.4 * 9.81 - 50.0
    assert np.all(np.abs(log["base_rpy"][end, :2]) < 0.1)
    if knee["degraded"]:
        # The knee slid off its sheet on the slippery block (measured: the sheet reads ~10 N of
        # the ~280 N the balance puts on the knee): degraded, trust ramped to zero, the
        # region is the planned one, and the reason is reported.
        assert knee["min_trust"] == 0.0 and not knee["region_replaced"]
        assert "below the balance" in knee["degraded_reason"]
    else:
        # Dead cells inside a spread load: the sheet reads about half of the knee's load,
        # which the balance check cannot tell from the sheet's partial coverage; the force
        # loop tracks the sheet's reading and the robot stays up.
        assert knee["normal_force_tracking_error"] < 0.15
