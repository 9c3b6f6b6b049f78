"""Closed-loop run of the whole elbow-wall walk in MuJoCo (METHOD.md §10 A).

The scenario as shipped: the right elbow pad (posterior-lateral side of the forearm) is placed on
the 45-degree wall and carries load while the CoM shifts toward the wall; then three cycles of a
0.2 m right step, a 0.2 m left step and the elbow re-placed 0.2 m forward; finally the elbow is
released and the robot stands. Measured on the reference run: ~75-80 N mean elbow force per
contact (peaks ~280 N), the CoM reaches y = -0.12..-0.14 (planned -0.15: the CoM lags its target
by ~3 cm in y and ~4-7 cm in x), the feet end at x = 0.58 / 0.61 (planned 0.6), no fall.
"""

import numpy as np
import pinocchio as pin
import pytest

from mcc_drake.models import jvrc1
from mcc_drake.run import run_scenario
from mcc_drake.scenario import load_scenario

pytestmark = pytest.mark.slow


def _frame_x(model, data, q, frame: str) -> float:
    pin.framesForwardKinematics(model, data, q)
    return float(data.oMf[model.getFrameId(frame)].translation[0])


def test_elbow_wall_walk_completes_with_the_elbow_loaded():
    result = run_scenario(load_scenario("elbow-wall"), None, record_html=False, plots=False)
    s, log = result.summary, result.log
    assert not s["fell"], s["fall_reason"]
    assert s["completed"]
    assert np.all(np.abs(log["base_rpy"][:, :2]) < 0.2)

    t = log["t"]
    f_elbow = -log["wrench_measured_right_elbow"][:, 5]  # pressing normal force [N]
    active = log["active_right_elbow"].astype(bool)
    edges = np.flatnonzero(np.diff(active.astype(int))) + 1
    phases = [seg for seg in np.split(np.arange(len(t)), edges) if active[seg[0]]]
    assert len(phases) == 4  # placed once, re-placed three times
    model, data = jvrc1.load_pinocchio()
    pad_x = []
    for seg in phases:
        # Each placement carries load (tens of newtons on average, not a graze) ...
        assert f_elbow[seg].mean() > 40.0, t[seg[0]]
        # ... and the sheet sees it all along: before the noisy-cell statistic was frozen in
        # contact, the pad resting on one corner cell had that cell masked as noisy and the
        # sheet read < 5 N on 25-33 % of the second and third placements (0 N of 120 N).
        assert np.mean(f_elbow[seg] < 5.0) < 0.15, t[seg[0]]
        pad_x.append(_frame_x(model, data, log["q"][seg[-1]], "right_elbow"))
    # ... with the CoM shifted toward the wall while the elbow holds.
    first = phases[0]
    assert log["com_true"][first, 1].min() < -0.12
    assert f_elbow[first][log["com_true"][first, 1] < -0.12].mean() > 60.0
    # The balance check never distrusts the elbow sheet (it did at 18.1 s: sheet 1 N,
    # balance 139 N).
    assert not s["tactile"]["right_elbow"]["degraded"], s["tactile"]["right_elbow"]
    # The elbow moved forward along the wall with the feet (0.6 m planned).
    assert pad_x[-1] - pad_x[0] > 0.5
    # Both feet walked 0.6 m forward (a few cm of slip allowed), and the robot stands over them
    # with the elbow released.
    for foot in ("left_foot", "right_foot"):
        assert _frame_x(model, data, log["q"][-1], foot) > 0.55
    assert not active[-1] and f_elbow[-1] < 5.0
    assert abs(log["com_true"][-1, 1]) < 0.06 and log["com_true"][-1, 0] > 0.5
