"""Simulated tactile sheet in MuJoCo: a link carrying a 6x6 sheet pressed on a smaller block."""

from dataclasses import dataclass

import mujoco
import numpy as np
import pytest
from scipy import ndimage

from mcc_drake.control.tactile import TactileSensorModel, calibrate
from mcc_drake.errors import ConfigError
from mcc_drake.sim.mujoco_tactile import (
    MujocoTactile,
    TactileSimConfig,
    affine_pressure,
    contact_snapshot,
    robot_body_mask,
)

ROWS = COLS = 6
PITCH = 0.016
LINK_HALF = (0.06, 0.06, 0.02)  # the link is a box; the sheet covers its bottom face
BLOCK_HALF = 0.03  # the block's top face (6 x 6 cm) is under 4 x 4 cells

_XML = f"""
<mujoco>
  <option timestep="0.001" cone="pyramidal" solver="Newton" iterations="50"/>
  <worldbody>
    <geom name="block" type="box" size="{BLOCK_HALF} {BLOCK_HALF} 0.1" pos="0 0 -0.1"/>
    <body name="link" pos="0 0 {LINK_HALF[2]}">
      <freejoint/>
      <geom type="box" size="{LINK_HALF[0]} {LINK_HALF[1]} {LINK_HALF[2]}" mass="5"/>
    </body>
  </worldbody>
</mujoco>
"""


@dataclass
class GridSheet:
    """A flat rows x cols sheet on the link's bottom face (outward normal -z)."""

    name: str = "pad"
    link: str = "link"

    def cell_positions_L(self) -> np.ndarray:
        ticks = (np.arange(ROWS) - (ROWS - 1) / 2) * PITCH
        x, y = np.meshgrid(ticks, ticks, indexing="ij")
        return np.stack([x.ravel(), y.ravel(), np.full(x.size, -LINK_HALF[2])], axis=1)

    def cell_normals_L(self) -> np.ndarray:
        return np.tile([0.0, 0.0, -1.0], (ROWS * COLS, 1))


def _setup(config=None):
    model = mujoco.MjModel.from_xml_string(_XML)
    data = mujoco.MjData(model)
    sheet = GridSheet()
    tactile = MujocoTactile(
        model, {"pad": sheet}, robot_bodies=robot_body_mask(model, "link"), config=config
    )
    return model, data, sheet, tactile


def _link_normal_force(model, data):
    """MuJoCo's total contact force ON the link along the sheet's inward normal (link +z)."""
    contacts = contact_snapshot(model, data)
    link = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "link")
    sign = np.where(contacts.body2 == link, 1.0, -1.0)
    nu_W = data.xmat[link].reshape(3, 3)[:, 2]
    return float(sign @ (contacts.F_2_W[:, 3:] @ nu_W)), contacts


def _settle(model, data, seconds=0.5):
    for _ in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)


def _tilted_press(data, angle, depth):
    """Place the link rotated by `angle` about y (its +x side lower) with its bottom face's
    centre `depth` below the block's top (z = 0), at rest."""
    data.qpos[:3] = [0.0, 0.0, LINK_HALF[2] * np.cos(angle) - depth]
    data.qpos[3:7] = [np.cos(angle / 2), 0.0, np.sin(angle / 2), 0.0]
    data.qvel[:] = 0.0


def _cop_x(forces, p_L):
    return float(forces @ p_L[:, 0] / forces.sum())


def test_flat_press_lights_a_contiguous_patch_summing_to_the_contact_force():
    model, data, sheet, tactile = _setup()
    _settle(model, data)
    f_normal, contacts = _link_normal_force(model, data)
    weight = 5.0 * 9.81
    assert f_normal == pytest.approx(weight, rel=0.01)  # at rest on the block

    forces = tactile.cell_forces(model, data, contacts)["pad"]
    raw = tactile.raw_intensities({"pad": forces}, np.random.default_rng(0))["pad"]
    measured = calibrate(raw, tactile.config.calibration)

    p_L = sheet.cell_positions_L()
    over_block = (np.abs(p_L[:, 0]) < BLOCK_HALF) & (np.abs(p_L[:, 1]) < BLOCK_HALF)
    lit = measured > 0.5
    np.testing.assert_array_equal(lit, over_block)
    labels, count = ndimage.label(lit.reshape(ROWS, COLS))
    assert count == 1
    assert measured[lit].sum() == pytest.approx(f_normal, rel=0.02)
    assert forces.sum() == pytest.approx(f_normal, rel=1e-9)  # before the sensor model
    assert np.all(measured[~over_block] < 0.5)  # cells outside the contact read ~0
    assert np.all(forces[~over_block] == 0.0)


@pytest.mark.parametrize("pressure_model", ["affine", "penetration"])
def test_tilted_press_moves_the_cop_toward_the_deeper_side(pressure_model):
    config = TactileSimConfig(pressure_model=pressure_model, sensor=TactileSensorModel())
    model, data, sheet, tactile = _setup(config)
    p_L = sheet.cell_positions_L()
    cops = {}
    for angle in (0.0, np.deg2rad(0.5), -np.deg2rad(0.5)):
        _tilted_press(data, angle, depth=3e-4)
        mujoco.mj_forward(model, data)
        f_normal, contacts = _link_normal_force(model, data)
        forces = tactile.cell_forces(model, data, contacts)["pad"]
        assert forces.sum() == pytest.approx(f_normal, rel=1e-9)
        cops[angle] = _cop_x(forces, p_L)
    flat, deeper_plus_x, deeper_minus_x = cops.values()
    assert abs(flat) < 1e-3
    assert deeper_plus_x > flat + 1e-3
    assert deeper_minus_x < flat - 1e-3


def test_affine_model_reproduces_mujocos_centre_of_pressure():
    model, data, sheet, tactile = _setup(TactileSimConfig(sensor=TactileSensorModel()))
    _tilted_press(data, np.deg2rad(0.3), depth=3e-4)
    mujoco.mj_forward(model, data)
    _, contacts = _link_normal_force(model, data)
    fz = np.abs(contacts.F_2_W[:, 5])
    cop_mujoco = float(fz @ contacts.p_W[:, 0] / fz.sum())
    forces = tactile.cell_forces(model, data, contacts)["pad"]
    # Cell positions in world: the link is barely rotated, its origin at x = 0.
    assert _cop_x(forces, sheet.cell_positions_L()) == pytest.approx(cop_mujoco, abs=1e-3)


def test_no_contact_reads_zero_and_noise_stays_small():
    model, data, sheet, tactile = _setup()
    data.qpos[2] = 0.5  # lifted off the block
    mujoco.mj_forward(model, data)
    contacts = contact_snapshot(model, data)
    forces = tactile.cell_forces(model, data, contacts)["pad"]
    np.testing.assert_array_equal(forces, 0.0)
    raw = tactile.raw_intensities({"pad": forces}, np.random.default_rng(1))["pad"]
    assert np.all(calibrate(raw, tactile.config.calibration) < 0.5)


def test_affine_pressure_matches_total_and_cop_and_clips_outside_the_hull():
    ticks = np.arange(4) * 0.01
    u = np.stack(np.meshgrid(ticks, ticks, indexing="ij"), axis=-1).reshape(-1, 2)
    p = affine_pressure(u, np.array([0.012, 0.02]), 10.0)
    assert p.sum() == pytest.approx(10.0)
    np.testing.assert_allclose(p @ u / p.sum(), [0.012, 0.02], atol=1e-12)
    assert np.all(p >= 0.0)
    p_out = affine_pressure(u, np.array([0.05, 0.015]), 10.0)  # CoP beyond the last column
    assert p_out.sum() == pytest.approx(10.0) and np.all(p_out >= 0.0)
    assert p_out @ u[:, 0] / 10.0 > 0.025


@pytest.mark.parametrize(
    "kwargs",
    [{"ray_start_depth": 0.0}, {"skin_thickness": -1e-3}, {"pressure_model": "nearest"}],
)
def test_bad_config_is_a_config_error(kwargs):
    with pytest.raises(ConfigError):
        TactileSimConfig(**kwargs)


@pytest.mark.parametrize("geom_type", [mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_BOX])
@pytest.mark.parametrize("size", [(0.0, 0.0, 0.05), (0.3, 0.2, 0.1)])
def test_compiled_rays_match_mujoco_ray_geom(geom_type, size):
    """The compiled plane/box rays give mju_rayGeom's distance (or its miss) for every ray:
    starts around and inside the geom, directions of every orientation and length."""
    from mcc_drake.control.so3 import rpy_to_matrix
    from mcc_drake.sim.mujoco_rays import ray_distances

    rng = np.random.default_rng(int(geom_type) * 10 + int(size[0] > 0))
    size = np.array(size) if geom_type == mujoco.mjtGeom.mjGEOM_PLANE else np.array([0.1, 0.2, 0.3])
    hits = 0
    for _ in range(20):
        pos = rng.uniform(-0.5, 0.5, 3)
        mat = rpy_to_matrix(rng.uniform(-np.pi, np.pi, 3)).ravel()
        starts = pos + rng.uniform(-0.6, 0.6, (200, 3))
        # Aimed at points in and around the geom (1.2 x its extent; an infinite plane: 0.5 m)
        # with half of the rays in random directions, of random lengths.
        extent = np.where(size[:3] > 0.0, 1.2 * size[:3], 0.5)
        if geom_type == mujoco.mjtGeom.mjGEOM_PLANE:
            extent[2] = 0.0
        targets = pos + rng.uniform(-extent, extent, (200, 3)) @ mat.reshape(3, 3).T
        directions = np.where(rng.random((200, 1)) < 0.5, targets - starts,
                              rng.normal(size=(200, 3))) * rng.uniform(0.1, 3.0, (200, 1))
        got = np.empty(200)
        ray_distances(int(geom_type), pos, mat, size, starts, directions, got)
        want = np.array([mujoco.mju_rayGeom(pos, mat, size, p, v, geom_type)
                         for p, v in zip(starts, directions, strict=True)])
        np.testing.assert_array_equal(got < 0.0, want < 0.0)
        np.testing.assert_allclose(got[want >= 0.0], want[want >= 0.0], rtol=1e-12, atol=1e-14)
        hits += int((want >= 0.0).sum())
    assert hits > 500  # of 4000 rays: the comparison covers hits, not only misses


def test_a_pad_tilted_onto_its_edge_beyond_the_last_cells_is_felt():
    # A pad 1 cm wider than the cell centres on each side (as the elbow pad: its corners lie
    # on the outer cells' areas), tilted 15 deg onto its +x edge on a floor: the rays at the
    # cell centres all find a gap (> 2.6 mm) but the edge cells feel the whole load.
    half = 0.05
    xml = f"""
<mujoco>
  <option timestep="0.001" cone="pyramidal"/>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <body name="link" pos="0 0 0.1">
      <freejoint/>
      <geom type="box" size="{half} {half} {LINK_HALF[2]}" mass="5"/>
    </body>
  </worldbody>
</mujoco>
"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    sheet = GridSheet()
    tactile = MujocoTactile(model, {"pad": sheet}, robot_bodies=robot_body_mask(model, "link"),
                            config=TactileSimConfig(sensor=TactileSensorModel()))
    angle = np.deg2rad(15.0)
    data.qpos[3:7] = [np.cos(angle / 2), 0.0, np.sin(angle / 2), 0.0]  # +x side lower
    # The +x bottom edge 0.3 mm into the floor.
    data.qpos[2] = half * np.sin(angle) + LINK_HALF[2] * np.cos(angle) - 3e-4
    mujoco.mj_forward(model, data)
    f_normal, contacts = _link_normal_force(model, data)
    assert f_normal > 10.0
    forces = tactile.cell_forces(model, data, contacts)["pad"]
    assert forces.sum() == pytest.approx(f_normal, rel=1e-9)
    p_L = sheet.cell_positions_L()
    assert np.all(p_L[forces > 0.0, 0] == p_L[:, 0].max())  # on the edge row
