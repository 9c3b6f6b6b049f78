"""Closed-loop runs of the sitting scenario in MuJoCo (paper Fig. 8, METHOD.md §10 C), via
`mcc-drake compare`'s code path (studies/compare.py): the paper's three variants on the
reference's hinged seat board (thighs only, feet hanging, m g h = 125 N m/rad > 100 N m/rad).

Measured (10 s runs, README "Sitting"): with the region updated from the sheets the robot stays
seated, the sheets carry the body and the base pitch stays within 1 deg; with the full sheet as
region the damping control turns the thighs onto their pads' edges trying to make moments the
board cannot give: within 2 s the sheets lose the load (the contacts are not maintained);
without tactile data the board tips backward at a growing rate (the fall criterion, 30 deg, is
reached later, ~18 s: the hinge's damping and armature make the tipping slow). The runs are
short (the three variants' distinguishing behaviour shows within 3-6 s) to keep CI cost low.
"""

import numpy as np
import pytest

from mcc_drake.studies.compare import PAPER_VARIANTS, compare

pytestmark = pytest.mark.slow

WEIGHT = 62.4 * 9.81  # [N]
THIGHS = ("left_thigh", "right_thigh")


def _run(tmp_path, variant, duration):
    (row,) = compare("sitting", tmp_path / variant.name, [f"duration={duration}"], (variant,))
    log = dict(np.load(tmp_path / variant.name / variant.name / "log.npz"))
    return row, log


def _sheet_force(log):
    return -sum(log[f"wrench_measured_{limb}"][:, 5] for limb in THIGHS)


def _pitch_deg(log):
    return np.rad2deg(log["base_rpy"][:, 1])


def test_region_update_keeps_the_contact_and_the_seat_level(tmp_path):
    row, log = _run(tmp_path, PAPER_VARIANTS[2], 6.0)
    assert not row["fell"]
    pitch = _pitch_deg(log)
    assert np.max(np.abs(pitch - pitch[0])) < 1.5
    t = log["t"]
    after = t > 0.5
    # The sheets keep the contact all along: measured since the issue-14 merge, they carry
    # 50 / 155 / 350 N (10th / 50th / 90th percentile) of the 612 N weight, the rest resting on
    # the pads beyond the cells (before it: 300-560 N; README "Status").
    assert np.percentile(_sheet_force(log)[after], 10) > 0.05 * WEIGHT
    assert np.median(_sheet_force(log)[after]) > 0.15 * WEIGHT
    # The region was decided at the controller's initiation: smaller than the full sheet
    # (x +-0.09 m) from 0.5 s on, and never changed after.
    region_x = log["region_right_thigh"][after, :, 0]
    assert np.all(np.ptp(region_x, axis=1) < 0.12)
    assert np.allclose(region_x, region_x[0])


def test_full_sheet_region_loses_the_thigh_contacts(tmp_path):
    row, log = _run(tmp_path, PAPER_VARIANTS[1], 3.0)
    np.testing.assert_allclose(log["region_right_thigh"], log["region_planned_right_thigh"])
    late = log["t"] > 2.0
    assert np.mean(_sheet_force(log)[late]) < 0.15 * WEIGHT  # the sheets lost the load
    assert row["final_tactile_normal_force_N"] < 0.15 * WEIGHT


def test_without_tactile_data_the_board_tips_backward_at_a_growing_rate(tmp_path):
    row, log = _run(tmp_path, PAPER_VARIANTS[0], 8.0)
    assert row["use_tactile"] is False
    t, pitch = log["t"], _pitch_deg(log)
    assert pitch[-1] < -1.0  # backward (base pitch < 0: leaning back)
    rate = [np.polyfit(t[w], pitch[w], 1)[0] for w in ((t > 4) & (t < 6), (t > 6) & (t <= 8))]
    assert rate[1] < rate[0] < 0.0  # diverging: the tilt rate grows
