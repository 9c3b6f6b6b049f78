"""Pressure-field tactile sheets (sim/drake_tactile.py) on a compliant pad pressed on a floor.

Physical claims: at rest the cells of a sheet covering the pad sum to the pad's hydroelastic
normal force (the solver's) and to its weight within 2 %, their centre of pressure is below
the pad's centre of mass, cells outside the pad read zero and a sheet on the far side of the
link reads nothing.
"""

import numpy as np
import pytest
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    ProximityProperties,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from mcc_drake.errors import ConfigError
from mcc_drake.models.tactile_layout import TactileSheet
from mcc_drake.sim.drake_tactile import (
    DrakeTactile,
    DrakeTactileConfig,
    SurfaceSamples,
    distribute_to_cells,
)

MASS = 20.0  # [kg]
PAD = (0.10, 0.10, 0.03)  # [m] full sizes


def _sheet(z_sign: float = -1.0, rows: int = 9, cols: int = 8) -> TactileSheet:
    """A 1.6 cm hex sheet on the pad's bottom face (z_sign = -1) or top face (+1)."""
    X_LS = np.eye(4)
    if z_sign < 0:
        X_LS[:3, :3] = np.diag([1.0, -1.0, -1.0])  # outward normal -z
    X_LS[2, 3] = z_sign * 0.5 * PAD[2]
    return TactileSheet("pad", "pad", X_LS, rows, cols, 0.016)


def _pressed_pad(representation: str = "polygon", tilt: float = 0.0):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=1e-3, discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback",
        contact_surface_representation=representation), builder)
    rigid = ProximityProperties()
    AddRigidHydroelasticProperties(rigid)
    AddContactMaterial(dissipation=5.0, friction=CoulombFriction(1.0, 1.0), properties=rigid)
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0, 0, -0.5]),
                                    Box(1.0, 1.0, 1.0), "floor", rigid)
    com = np.array([0.02, 0.0, 0.0])
    M = SpatialInertia(MASS, com, UnitInertia.SolidBox(*PAD).ShiftFromCenterOfMass(-com))
    pad = plant.AddRigidBody("pad", M)
    soft = ProximityProperties()
    AddCompliantHydroelasticProperties(0.01, 1.0e6 * 0.015 / 0.005, soft)
    AddContactMaterial(dissipation=5.0, friction=CoulombFriction(1.0, 1.0), properties=soft)
    plant.RegisterCollisionGeometry(pad, RigidTransform(), Box(*PAD), "pad", soft)
    plant.Finalize()
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.SetFreeBodyPose(context, pad, RigidTransform(RollPitchYaw(tilt, 0.0, 0.3),
                                                       [0.0, 0.0, 0.5 * PAD[2]]))
    simulator.AdvanceTo(1.0 if tilt == 0.0 else 0.02)
    inspector = scene_graph.model_inspector()

    def body_of(g):
        return plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index()

    results = plant.get_contact_results_output_port().Eval(context)
    X_WP = plant.EvalBodyPoseInWorld(context, pad)
    return plant, pad, results, body_of, X_WP


@pytest.fixture(scope="module")
def pressed_pad():
    """A 20 kg compliant pad (CoM 2 cm off centre in x) at rest on a rigid floor after 1 s."""
    return _pressed_pad()


def _cells(pressed_pad, sheet, **config):
    plant, pad, results, body_of, X_WP = pressed_pad
    tactile = DrakeTactile(plant, {"pad": sheet}, robot_bodies={pad.index()},
                           config=DrakeTactileConfig(**config))
    return tactile.cell_forces(results, body_of, lambda b: X_WP)["pad"]


def test_cells_sum_to_the_hydroelastic_normal_force_within_2_percent(pressed_pad):
    _, _, results, _, _ = pressed_pad
    assert results.num_hydroelastic_contacts() == 1
    solver_fz = results.hydroelastic_contact_info(0).F_Ac_W().translational()[2]
    weight = MASS * 9.81
    assert abs(abs(solver_fz) - weight) < 0.005 * weight  # at rest
    for within_face in ("centroid", "linear"):  # the pressure integral, unscaled
        raw = _cells(pressed_pad, _sheet(), match_solver_force=False,
                     pressure_within_face=within_face)
        assert abs(raw.sum() - abs(solver_fz)) < 0.02 * abs(solver_fz)
    matched = _cells(pressed_pad, _sheet())
    assert abs(matched.sum() - abs(solver_fz)) < 0.02 * abs(solver_fz)
    assert np.all(matched >= 0.0)


def test_centre_of_pressure_of_the_cells_is_below_the_centre_of_mass(pressed_pad):
    sheet = _sheet()
    f = _cells(pressed_pad, sheet)
    cop_L = f @ sheet.cell_positions_L() / f.sum()
    assert abs(cop_L[0] - 0.02) < 0.004 and abs(cop_L[1]) < 0.003


def test_cells_off_the_pad_read_zero_and_the_far_side_reads_nothing(pressed_pad):
    sheet = TactileSheet("pad", "pad", _sheet().X_LS, 13, 12, 0.016)  # wider than the pad
    f = _cells(pressed_pad, sheet)
    outside = np.any(np.abs(sheet.cell_positions_L()[:, :2]) > 0.05 + 0.016, axis=1)
    assert outside.any() and np.all(f[outside] == 0.0) and f.sum() > 150.0
    assert np.all(_cells(pressed_pad, _sheet(z_sign=+1.0)) == 0.0)


def test_a_sample_goes_to_its_nearest_cell_only_when_on_it():
    p = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    n = np.tile([0.0, 0.0, 1.0], (2, 1))
    samples = SurfaceSamples(np.array([[0.001, 0, 0], [0.012, 0, 0], [0.5, 0, 0], [0, 0, 0.5]]),
                             np.tile([0.0, 0.0, -1.0], (4, 1)), np.array([1.0, 2.0, 4.0, 8.0]))
    radius = 0.01 / np.sqrt(3.0)
    np.testing.assert_allclose(distribute_to_cells(samples, p, n, radius, 0.01), [1.0, 2.0])


def test_bad_config_is_rejected():
    with pytest.raises(ConfigError, match="depth_tolerance"):
        DrakeTactileConfig(depth_tolerance=0.0)
    with pytest.raises(ConfigError, match="coverage_radius"):
        DrakeTactileConfig(coverage_radius=0.5)
    with pytest.raises(ConfigError, match="pressure_within_face"):
        DrakeTactileConfig(pressure_within_face="cubic")


@pytest.mark.parametrize("representation, tilt", [("polygon", 0.0), ("polygon", 0.15),
                                                  ("triangle", 0.15)])
def test_the_compiled_cells_equal_the_numpy_specification(representation, tilt):
    """cell_forces (sim/drake_tactile_kernels.py) = cell_forces_reference to rounding, on a
    resting pad and on a pad landing on an edge (tilted 0.15 rad, 20 ms after the drop:
    a surface with a steep pressure field), for sheets that cover it, overhang it, are
    rotated in their plane and tilted off it (depth and cosine terms), in both pressure
    modes, with and without the solver-force scaling."""
    plant, pad, results, body_of, X_WP = _pressed_pad(representation, tilt)
    assert results.num_hydroelastic_contacts() == 1
    X_tilted = _sheet().X_LS.copy()
    c, s = np.cos(0.35), np.sin(0.35)
    X_tilted[:3, :3] = X_tilted[:3, :3] @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    X_turned = _sheet().X_LS.copy()
    c, s = np.cos(0.5), np.sin(0.5)
    X_turned[:3, :3] = X_turned[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    X_turned[:2, 3] = [0.013, -0.007]
    sheets = {"under": _sheet(), "wide": TactileSheet("wide", "pad", _sheet().X_LS, 13, 12,
                                                      0.016),
              "turned": TactileSheet("turned", "pad", X_turned, 5, 4, 0.011),
              "tilted": TactileSheet("tilted", "pad", X_tilted, 9, 8, 0.016),
              "far": _sheet(z_sign=+1.0)}
    # (Drake's triangle-surface field has no per-face gradient: "linear" needs polygons.)
    modes = ("centroid", "linear") if representation == "polygon" else ("centroid",)
    for within_face in modes:
        for match in (True, False):
            tactile = DrakeTactile(plant, sheets, robot_bodies={pad.index()},
                                   config=DrakeTactileConfig(match_solver_force=match,
                                                             pressure_within_face=within_face))
            fast = tactile.cell_forces(results, body_of, lambda b: X_WP)
            ref = tactile.cell_forces_reference(results, body_of, lambda b: X_WP)
            assert ref["under"].sum() > 50.0 and ref["turned"].sum() > 1.0
            for name in sheets:
                np.testing.assert_allclose(fast[name], ref[name], rtol=1e-12,
                                           atol=1e-12 * max(ref["under"].max(), 1.0))
