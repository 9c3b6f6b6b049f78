"""Compiled read-outs of the simulated robot against their numpy references."""

import mujoco
import numpy as np
import pytest

from mcc_drake.control import tactile as T
from mcc_drake.errors import ConfigError
from mcc_drake.sim.mujoco_robot_index import link_wrenches
from mcc_drake.sim.mujoco_tactile import contact_wrenches_W
from mcc_drake.sim.sensor_kernels import SheetSensor


def _shift(F_P_W, p_P, p_Q):
    """Wrenches (k,6) [M about P; f] re-expressed about Q: M_Q = M_P + (p_P - p_Q) x f."""
    return np.hstack([F_P_W[:, :3] + np.cross(p_P - p_Q, F_P_W[:, 3:]), F_P_W[:, 3:]])


def _reference_link_wrenches(body1, body2, F, p, robot, rigid, xpos, xmat, offset, feet, p_WF,
                             R_WF):
    """The numpy read-out link_wrenches compiles (the wrench ON the robot per link, and the
    feet's wrenches in their F/T frames)."""
    on2 = robot[body2] & ~robot[body1]
    on1 = robot[body1] & ~robot[body2]
    keep = on1 | on2
    sign = np.where(on2, 1.0, -1.0)[keep]
    links = np.where(on2, rigid[body2], rigid[body1])[keep]
    F_W, p_c = F[keep] * sign[:, None], p[keep]
    W, count, foot = np.zeros((len(robot), 6)), np.zeros(len(robot), int), np.zeros(12)
    for link in np.unique(links):
        rows = links == link
        ref = xpos[link] + xmat[link].reshape(3, 3) @ offset[link]
        W[link] = _shift(F_W[rows], p_c[rows], ref).sum(axis=0)
        count[link] = rows.sum()
    for side, link in enumerate(feet):
        rows = links == link
        if rows.any():
            F_F = _shift(F_W[rows], p_c[rows], p_WF[side]).sum(axis=0)
            R = R_WF[side].reshape(3, 3)
            foot[6 * side:6 * side + 6] = np.concatenate([R.T @ F_F[:3], R.T @ F_F[3:]])
    return W, count, foot


def test_link_wrenches_equals_the_numpy_read_out():
    rng = np.random.default_rng(0)
    nbody = 9
    robot = np.array([False, True, True, True, True, True, True, False, False])
    rigid = np.array([0, 1, 2, 2, 4, 5, 6, 7, 8], dtype=np.int64)  # body 3 welded to 2
    feet = np.array([5, 6], dtype=np.int64)
    for k in (0, 1, 3, 17, 40):
        body1 = rng.integers(0, nbody, k).astype(np.int64)
        body2 = rng.integers(0, nbody, k).astype(np.int64)
        F, p = rng.normal(0.0, 50.0, (k, 6)), rng.normal(0.0, 0.5, (k, 3))
        xpos = rng.normal(0.0, 0.5, (nbody, 3))
        xmat = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0].ravel() for _ in range(nbody)])
        offset = rng.normal(0.0, 0.1, (nbody, 3)) * (rng.random((nbody, 1)) < 0.5)
        p_WF = rng.normal(0.0, 0.5, (2, 3))
        R_WF = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0].ravel() for _ in range(2)])
        args = (body1, body2, F, p, robot, rigid, xpos, xmat, offset, feet, p_WF, R_WF)
        for got, expected in zip(link_wrenches(*args), _reference_link_wrenches(*args),
                                 strict=True):
            np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-10)


def test_contact_wrenches_w_rotates_mujoco_contact_forces_to_the_world():
    rng = np.random.default_rng(1)
    k = 7
    frames = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(k)])
    F_C = rng.normal(0.0, 10.0, (k, 6))
    expected = np.hstack([np.einsum("kij,ki->kj", frames, F_C[:, 3:]),
                          np.einsum("kij,ki->kj", frames, F_C[:, :3])])
    np.testing.assert_allclose(contact_wrenches_W(frames.reshape(k, 9), F_C), expected,
                               rtol=1e-13, atol=1e-12)


def test_a_mujoco_box_on_the_floor_reads_its_weight_through_the_compiled_rotation():
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom type='plane' size='1 1 0.1'/>"
        "<body pos='0 0 0.05'><freejoint/><geom type='box' size='0.1 0.1 0.05' mass='2'/>"
        "</body></worldbody></mujoco>")
    data = mujoco.MjData(model)
    for _ in range(500):
        mujoco.mj_step(model, data)
    from mcc_drake.sim.mujoco_tactile import contact_snapshot
    snap = contact_snapshot(model, data)
    assert snap.size >= 1 and snap.body1.dtype == np.int64
    # The floor (body 0, geom1) pushes the box (body 1, geom2) up with its weight.
    np.testing.assert_allclose(snap.F_2_W[:, 3:].sum(axis=0), [0.0, 0.0, 2.0 * 9.81], atol=0.05)


@pytest.mark.parametrize("model", [
    T.TactileSensorModel(),
    T.TactileSensorModel(noise_std=7.0, quantization=0.0),
    T.TactileSensorModel(noise_std=3.0, dead_cells=[0, 5], stuck_cells=[3], nan_cells=[7],
                         bias_cells=[2, 2, 9], bias_force=4.0, stuck_value=700.0),
    T.TactileSensorModel(cell_gain=list(np.linspace(0.8, 1.2, 12)), raw_max=2000.0,
                         quantization=3.0),
])
def test_sheet_sensor_equals_the_numpy_sensor_model_with_the_same_noise(model):
    cal = T.TactileCalibration()
    forces = np.array([0.0, 1.0, 5.0, 250.0, -3.0, 12.5, 40.0, 0.2, 90.0, 3.3, 180.0, 60.0])
    sensor = SheetSensor("sheet", len(forces), model, cal)
    for seed in range(3):
        got = sensor.raw(forces, np.random.default_rng(seed))
        expected = T.simulate_raw_intensities(forces, cal, model, np.random.default_rng(seed))
        np.testing.assert_allclose(got, expected, rtol=1e-15, atol=1e-12, equal_nan=True)


def test_sheet_sensor_refuses_a_cell_outside_the_sheet_and_a_wrong_gain_count():
    cal = T.TactileCalibration()
    with pytest.raises(ConfigError, match="dead_cells.*outside its 4 cells"):
        SheetSensor("left_knee", 4, T.TactileSensorModel(dead_cells=[4]), cal)
    with pytest.raises(ConfigError, match="cell_gain has 3 entries"):
        SheetSensor("left_knee", 4, T.TactileSensorModel(cell_gain=[1.0, 1.0, 1.0]), cal)
