"""Closed-loop runs of the knee-contact scenario in MuJoCo (paper Fig. 5 B, 7).

Physical claims checked by simulation: the robot completes the nominal motion with and
without tactile feedback, keeps a sideways balance margin on one foot while the knee swings,
its knee carries load with the CoP inside the contact region, and it withstands a 50 N, 1 s
front push with tactile feedback.
"""

import numpy as np
import pytest

from mcc_drake.analysis.metrics import polygon_margin
from mcc_drake.run import run_scenario
from mcc_drake.scenario import load_scenario

pytestmark = pytest.mark.slow

KNEE_DOWN = 6.0  # [s] touch-down of the left knee (motion time 5.0 + controller start 1.0)
SWING = (4.3, KNEE_DOWN)  # [s] the knee's swing, on the right foot alone
SOLE_HALF_WIDTH = 0.05  # [m] the JVRC1 foot collision box's y half-size (models/jvrc1.py)


def _run(*overrides):
    return run_scenario(load_scenario("knee-contact", list(overrides)), None,
                        record_html=False, plots=False)


def _knee_cop_margins(log, t_from):
    """CoP margins [m] in the knee's contact region used by the controller, from t_from."""
    t, active = log["t"], log["active_left_knee"]
    cop, region = log["cop_left_knee"], log["region_left_knee"]
    return np.array([polygon_margin(cop[k], region[k])
                     for k in np.flatnonzero(active & (t >= t_from))
                     if np.all(np.isfinite(cop[k]))])


def _assert_balanced_on_foot_and_knee(result):
    s, log = result.summary, result.log
    assert not s["fell"], s["fall_reason"]
    assert s["completed"]
    end = log["t"] >= log["t"][-1] - 1.0
    knee_force = -log["wrench_measured_left_knee"][end, 5]
    foot_force = -log["wrench_measured_right_foot"][end, 5]
    # Standing on the right foot and the left knee: both carry a real share of the weight,
    # the left foot is off the ground.
    assert knee_force.min() > 50.0 and foot_force.min() > 150.0
    assert abs(np.mean(knee_force + foot_force) - 62.4 * 9.81) < 60.0
    assert not log["active_left_foot"][end].any()
    assert np.all(np.abs(log["base_rpy"][end, :2]) < 0.1)


def _assert_swing_keeps_a_balance_margin(log):
    """Over the knee's swing the true CoM stays near the plan sideways and the stance foot's
    CoP >= 10 mm inside its sole. With the stabilizer's angular feedback against the MPC's
    base orientation (orientation_reference planned) the IK's hip hike was fought with the
    CoP: 36 mm drift, CoP 47 mm of the 50 mm half-width; against the commanded base, 12-15 mm
    and <= 31 mm (seeds 0-3)."""
    t = log["t"]
    swing = (t >= SWING[0]) & (t < SWING[1])
    drift = np.abs(log["com_true"][swing, 1] - log["com_desired"][swing, 1])
    assert drift.max() < 0.025, drift.max()
    cop_y = np.abs(log["cop_right_foot"][swing, 1])
    assert np.isfinite(cop_y).all() and cop_y.max() < SOLE_HALF_WIDTH - 0.010, cop_y.max()


def test_knee_contact_with_tactile_feedback_balances_with_cop_in_region():
    result = _run()
    _assert_balanced_on_foot_and_knee(result)
    _assert_swing_keeps_a_balance_margin(result.log)
    margins = _knee_cop_margins(result.log, KNEE_DOWN + 1.0)
    assert margins.size > 500
    assert margins.min() > -0.002  # inside the region (2 mm of cell-grid slack)
    # A healthy sheet (issue 14): not degraded by the balance check, the region decided from
    # the settled load, and the knee's normal force tracks the desired one over the
    # balancing phase within 15 %.
    knee = result.summary["tactile"]["left_knee"]
    assert not knee["degraded"] and knee["region_confidence"] > 0.5
    assert knee["normal_force_tracking_error"] < 0.15


def test_knee_contact_without_tactile_feedback_completes():
    result = _run("controller.tactile_feedback=false")
    _assert_balanced_on_foot_and_knee(result)
    _assert_swing_keeps_a_balance_margin(result.log)


def test_50N_front_push_is_withstood_with_tactile_feedback():
    result = _run('pushes=[{"force": [50.0, 0.0, 0.0]}]')
    _assert_balanced_on_foot_and_knee(result)
    push = result.log["push_force_W"][:, 0]
    assert np.count_nonzero(push == 50.0) >= 199  # the 1 s push really acted


def test_120N_front_push_is_withstood_with_tactile_feedback_as_without():
    """+120 N at the base for 1 s from 8.0 s: the push the robot withstands without tactile
    feedback. With it, before the disturbance observer, the knee's normal-force loop took its
    share of the push for a distribution error and lifted the knee, and the robot fell at
    9.8 s (README Status). The observer sees the push through the foot F/T and the knee
    sheet, and the stabilizer asks the contacts for it."""
    result = _run('pushes=[{"force": [120.0, 0.0, 0.0]}]')
    _assert_balanced_on_foot_and_knee(result)
    log = result.log
    t = log["t"]
    push = log["push_force_W"][:, 0] == 120.0
    assert push.sum() >= 199
    estimate = log["external_force_estimate"][:, 0]
    compensated = log["external_force_compensated"][:, 0]
    # The push seen within 0.1 s of its start (before the knee's sheet saturates), and
    # nothing compensated in the quiet second before it.
    onset = push & (t < t[push][0] + 0.1)
    assert estimate[onset].max() > 80.0 and compensated[onset].max() > 60.0
    quiet = (t > 7.0) & (t < 8.0)
    assert np.abs(log["external_force_compensated"][quiet]).max() < 1e-9
