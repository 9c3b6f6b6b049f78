"""Closed-loop runs of the sitting scenario in MuJoCo (paper Fig. 8, METHOD.md §10 C), via
`mcc-drake compare`'s code path (studies/compare.py): the paper's three variants on the
reference's hinged seat board (thighs only, feet hanging, m g h = 125 N m/rad > 100 N m/rad).

Measured (35-45 s runs, README "Sitting"): with the region updated from the sheets the robot
stays seated, the sheets carry the body and the base pitch stays within 1 deg; with the full
sheet as region it stays seated too (unlike the paper): the balance never asks the thighs for
a CoP beyond a few millimetres, well inside the board's +-0.05 m, so the overestimated region
is never used; without tactile data the board tips backward at a growing rate and the robot
falls at 31 s (the hinge's damping and armature make the unstable mode slow). The runs here
are short (each variant's distinguishing behaviour shows within 3-14 s) to keep CI cost low.
"""

import numpy as np
import pytest

from mcc_drake.studies.compare import PAPER_VARIANTS, compare

pytestmark = pytest.mark.slow

WEIGHT = 62.4 * 9.81  # [N]
THIGHS = ("left_thigh", "right_thigh")
BOARD_HALF_DEPTH = 0.05  # [m] the board's +-x in the sheet frame (motions/sitting.yaml)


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
    after = t > 0.6
    # The thigh pads are the sheets' cell area (models/jvrc1.py): the sheets carry the whole
    # seated weight (measured 590-660 N of the 612 N) and the health check, on, keeps trusting
    # them.
    assert np.percentile(_sheet_force(log)[after], 10) > 0.85 * WEIGHT
    for limb in THIGHS:
        assert np.all(log[f"sheet_health_{limb}"][after, 0] == 1.0)
    # The region was decided at the controller's initiation (after the 0.5 s settling window):
    # the loaded cells over the board (x +-0.045 m), smaller than the full sheet (x +-0.09 m),
    # never changed after.
    region_x = log["region_right_thigh"][after, :, 0]
    assert np.all(np.ptp(region_x, axis=1) < 0.12)
    assert np.allclose(region_x, region_x[0])


def test_full_sheet_region_keeps_the_contacts_because_the_cop_stays_on_the_board(tmp_path):
    """The paper's second variant falls; here it does not (README "Sitting"): the planned
    region overestimates the contact, but the balance never asks for a CoP outside the real
    support, and the sheets see the whole load."""
    row, log = _run(tmp_path, PAPER_VARIANTS[1], 4.0)
    assert not row["fell"]
    np.testing.assert_allclose(log["region_right_thigh"], log["region_planned_right_thigh"])
    late = log["t"] > 1.0
    assert np.percentile(_sheet_force(log)[late], 10) > 0.85 * WEIGHT
    for limb in THIGHS:
        w = log[f"wrench_desired_{limb}"][late]
        cop_x = -w[:, 1] / w[:, 5]  # desired CoP along the thigh in the contact frame
        assert np.max(np.abs(cop_x)) < 0.5 * BOARD_HALF_DEPTH


def test_without_tactile_data_the_board_tips_backward_at_a_growing_rate(tmp_path):
    row, log = _run(tmp_path, PAPER_VARIANTS[0], 14.0)
    assert row["use_tactile"] is False
    t, pitch = log["t"], _pitch_deg(log)
    assert pitch[-1] < -0.4  # backward (base pitch < 0: leaning back); measured -0.68 deg
    rate = [np.polyfit(t[w], pitch[w], 1)[0] for w in ((t > 6) & (t < 10), (t > 10) & (t <= 14))]
    assert rate[1] < 1.3 * rate[0] < 0.0  # diverging: the tilt rate grows (measured x1.7)
