"""Backend parity: every scenario starts on Drake as on MuJoCo, from its motion's initial
configuration (a seated start seated, not standing inside the seat), and runs its first
second in closed loop."""

import numpy as np
import pytest

from mcc_drake.control.motion import load_motion
from mcc_drake.models import jvrc1
from mcc_drake.run import run_scenario
from mcc_drake.scenario import available_scenarios, load_scenario

pytestmark = pytest.mark.slow


def _distinct_starts() -> list[str]:
    """One scenario per (motion, scene, scene parameters): the variants of one set-up differ
    only in controller options, which act from controller_start on (>= 1 s in every
    scenario), so their first second is the same run."""
    seen, names = set(), []
    for name in available_scenarios():
        s = load_scenario(name)
        key = (s.motion, s.scene, repr(sorted(s.scene_parameters().items())))
        assert s.controller_start >= 1.0, name
        if key not in seen:
            seen.add(key)
            names.append(name)
    return names


@pytest.mark.parametrize("name", _distinct_starts())
def test_first_second_on_drake_starts_from_the_motions_configuration(name):
    scenario = load_scenario(name, ["sim.backend=drake", "duration=1.0"])
    result = run_scenario(scenario, None, record_html=False, plots=False)
    s, log = result.summary, result.log
    assert not s["fell"], s["fall_reason"]
    assert s["completed"] and log["t"][-1] >= 1.0 - 1e-9
    q0 = load_motion(scenario.motion_path()).initial_configuration()
    q0 = jvrc1.initial_configuration() if q0 is None else q0
    # The base starts where the motion says (after the settling, within its sag) and stays.
    base = log["base_position"]
    np.testing.assert_allclose(base[0], q0[:3], atol=0.03)
    assert np.abs(base - base[0]).max() < 0.02
