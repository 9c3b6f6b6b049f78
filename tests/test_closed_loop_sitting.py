"""Closed-loop runs of the sitting scenario in MuJoCo (paper Fig. 8, METHOD.md §10 C).

The paper reports that only the third variant (tactile feedback with the contact region updated
from the sheets) keeps its balance. In this simulation all three variants stay seated for the
8 s run: the seated CoM (x = -0.278) lies over the real, partial contact (the board's
x in [-0.34, -0.22], sheet x in [-0.08, 0.04] of the thigh frame), so the distribution never asks
for a CoP in the unsupported front of the sheet, and the feet carry almost nothing. These tests
assert that measured behaviour (see the README "Sitting" note).
"""

import numpy as np
import pytest

from mcc_drake.run import run_scenario
from mcc_drake.scenario import load_scenario

pytestmark = pytest.mark.slow

WEIGHT = 62.4 * 9.81  # [N]


def _run(name):
    return run_scenario(load_scenario(name), None, record_html=False, plots=False)


def _assert_seated(result):
    s, log = result.summary, result.log
    assert not s["fell"], s["fall_reason"]
    assert s["completed"]
    end = log["t"] >= log["t"][-1] - 1.0
    # The thighs carry the body: the sheets measure > 250 N together (the sheets' cells cover
    # about 3/4 of the loaded pad, so they read less than the true thigh load).
    thighs = -(log["wrench_measured_left_thigh"][end, 5]
               + log["wrench_measured_right_thigh"][end, 5])
    assert thighs.min() > 250.0
    assert thighs.max() < WEIGHT
    pitch = log["base_rpy"][:, 1]
    assert np.max(np.abs(pitch - pitch[0])) < np.deg2rad(3.0)
    return log


def test_sitting_with_region_update_stays_seated_and_shrinks_the_region():
    log = _assert_seated(_run("sitting"))
    # The region update replaced the motion's full-sheet polygon (x +-0.09 m) by a smaller
    # rectangle. Measured: the update happens between 4 and 5 s, not at 2.0 s, and the
    # rectangle is x +-0.045 m (right thigh), not the supported x in [-0.08, 0.04] (report).
    end = log["t"] >= log["t"][-1] - 1.0
    used = log["region_right_thigh"][end, :, 0]
    assert np.all(np.ptp(used, axis=1) < 0.18 - 0.02)
    start = (log["t"] > 2.0) & (log["t"] < 3.0)
    assert np.allclose(np.ptp(log["region_right_thigh"][start, :, 0], axis=1), 0.18)


def test_sitting_with_full_sheet_region_stays_seated_in_this_simulation():
    log = _assert_seated(_run("sitting-full-region"))
    end = log["t"] >= log["t"][-1] - 1.0
    np.testing.assert_allclose(log["region_right_thigh"][end],
                               log["region_planned_right_thigh"][end])


def test_sitting_without_tactile_feedback_stays_seated_in_this_simulation():
    _assert_seated(_run("sitting-no-tactile"))
