"""Timed external forces: the schedule, the moment of an offset point, the MuJoCo adapter."""

import mujoco
import numpy as np
import pytest

from mcc_drake.errors import ConfigError
from mcc_drake.sim.disturbance import ExternalForce, MujocoDisturbances, active_wrenches

# A free-floating body whose CoM is offset from its origin (so the adapter's CoM shift matters),
# in zero gravity, plus a static "ground" that it never touches.
_FREE_BODY_XML = """
<mujoco>
  <option timestep="0.001" gravity="0 0 0"/>
  <worldbody>
    <geom name="ground" type="plane" size="5 5 0.1" pos="0 0 -3"/>
    <body name="PELVIS_S" pos="0 0 1">
      <freejoint/>
      <inertial pos="0.05 0 0" mass="10" diaginertia="0.2 0.3 0.4"/>
      <geom type="box" size="0.1 0.1 0.1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
"""


def _momenta(model, data):
    """(linear momentum (3,), angular momentum about the CoM (3,)) of the free body."""
    mujoco.mj_forward(model, data)
    mujoco.mj_subtreeVel(model, data)
    mass = model.body_subtreemass[1]
    return mass * data.subtree_linvel[1].copy(), data.subtree_angmom[1].copy()


def _simulate(pushes, t_end):
    model = mujoco.MjModel.from_xml_string(_FREE_BODY_XML)
    data = mujoco.MjData(model)
    disturbances = MujocoDisturbances(model, pushes)
    mujoco.mj_forward(model, data)
    for _ in range(round(t_end / model.opt.timestep)):
        disturbances.apply(data)
        mujoco.mj_step(model, data)
    return model, data


@pytest.mark.parametrize("point_B, rtol", [([0.05, 0.0, 0.0], 1e-9), ([0.0, 0.0, 0.0], 1e-4)])
def test_push_changes_momentum_by_force_times_duration(point_B, rtol):
    # At the CoM the change is exact; at the origin the body also spins and the free joint's
    # semi-implicit Euler integration of the rotating offset costs ~1e-5 relative.
    f_W = np.array([50.0, -20.0, 10.0])
    push = ExternalForce(
        body="PELVIS_S", start=0.1, duration=0.2, force_W=list(f_W), point_B=point_B
    )
    model, data = _simulate([push], t_end=0.5)
    p, _ = _momenta(model, data)
    np.testing.assert_allclose(p, f_W * 0.2, rtol=rtol, atol=1e-9)


def test_no_momentum_outside_the_window():
    push = ExternalForce(body="PELVIS_S", start=0.2, duration=0.1, force_W=[50.0, 0.0, 0.0])
    model, data = _simulate([push], t_end=0.2)
    p, L = _momenta(model, data)
    np.testing.assert_allclose(p, 0.0, atol=1e-12)
    np.testing.assert_allclose(L, 0.0, atol=1e-12)


def test_force_at_the_com_does_not_rotate_the_body():
    push = ExternalForce(
        body="PELVIS_S", start=0.0, duration=0.1, force_W=[0.0, 30.0, 0.0], point_B=[0.05, 0, 0]
    )
    model, data = _simulate([push], t_end=0.1)
    _, L = _momenta(model, data)
    np.testing.assert_allclose(L, 0.0, atol=1e-9)


def test_offset_point_adds_its_moment():
    # A short push at a point 0.15 m from the CoM along x: the body barely turns during it,
    # so the angular momentum about the CoM is (p_CmP x f) * duration.
    f_W = np.array([0.0, 20.0, 0.0])
    push = ExternalForce(
        body="PELVIS_S", start=0.0, duration=0.01, force_W=list(f_W), point_B=[0.2, 0.0, 0.0]
    )
    model, data = _simulate([push], t_end=0.01)
    _, L = _momenta(model, data)
    expected = np.cross([0.15, 0.0, 0.0], f_W) * 0.01
    np.testing.assert_allclose(L, expected, rtol=1e-3, atol=1e-9)


def test_active_wrenches_sums_per_body_about_the_origin():
    pushes = [
        ExternalForce(body="a", start=0.0, duration=1.0, force_W=[1.0, 0, 0], point_B=[0, 1, 0]),
        ExternalForce(body="a", start=0.5, duration=1.0, force_W=[0, 0, 2.0]),
        ExternalForce(body="b", start=2.0, duration=1.0, force_W=[0, 0, 3.0]),
    ]
    identity = lambda name: (np.eye(3), np.zeros(3))  # noqa: E731
    at_0_7 = active_wrenches(pushes, 0.7, identity)
    assert set(at_0_7) == {"a"}
    np.testing.assert_allclose(at_0_7["a"], [0, 0, -1.0, 1.0, 0, 2.0])
    assert active_wrenches(pushes, 1.0, identity)["a"][5] == 2.0
    assert set(active_wrenches(pushes, 3.0, identity)) == set()


def test_unknown_body_is_a_config_error_naming_it():
    model = mujoco.MjModel.from_xml_string(_FREE_BODY_XML)
    with pytest.raises(ConfigError, match="NO_SUCH_LINK"):
        MujocoDisturbances(model, [ExternalForce(body="NO_SUCH_LINK")])


@pytest.mark.parametrize(
    "kwargs",
    [{"duration": -1.0}, {"start": float("nan")}, {"force_W": [1.0, 2.0]}, {"body": ""}],
)
def test_bad_values_are_config_errors(kwargs):
    with pytest.raises(ConfigError):
        ExternalForce(**kwargs)
