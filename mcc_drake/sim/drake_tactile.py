"""Distributed tactile sheets from Drake's hydroelastic pressure field (METHOD.md §7).

A hydroelastic contact gives a contact surface (polygons, `contact_surface_representation =
"polygon"`) with a pressure field e_MN that is linear on each face. A sheet's cell forces are
the integral of that pressure over the part of the surface that lies on the cell:

1. Every face of every contact surface between the sheet's link and the environment is fanned
   into triangles from its centroid and each triangle split into m^2 sub-triangles (m chosen
   so that a sub-triangle is smaller than half the cell pitch); a sub-triangle carries
   pressure * area with the face's pressure at its centroid (Drake's SAP quadrature: one
   force p(c_f) A_f at each face centroid c_f; so the cells reproduce the force AND the centre
   of pressure the solver applied) or, optionally, the linear field evaluated in the face.
2. Each sample goes to the nearest cell in the sheet plane, but only if it lies on the sheet:
   within `coverage_radius` pitches of that cell in the plane (inside the grid every point is
   within pitch / sqrt(3) of a cell; the default rim of one pitch lets the outer cells cover
   the border of the pad the sheet lies on: the knee sheet's grid spans +-4.4 cm of a 5 cm
   half-width pad, and without the rim it would miss ~3 % of the knee's force) and within
   `depth_tolerance` of the sheet along its normal (the field extrapolates outside a face,
   so samples are taken inside faces only, never by evaluating the field at a cell).
   A cell reports the normal component: sample force * |n_face . n_cell|.
3. `match_solver_force` (default on): each surface's samples are scaled so that the whole
   surface integrates to the normal force the contact solver applied (`F_Ac_W` of the
   contact, projected on the area-weighted face normal). At rest the two agree to well under
   1 % (tests/test_drake_tactile.py); during impacts SAP's implicit force differs from the
   pressure of the start-of-step surface, and the sheet should report what the solver did.

So a sheet that covers its link's contact surface sums to that link's hydroelastic normal
force. Raw intensities use the same sensor model as the MuJoCo path
(`mcc_drake.control.tactile.simulate_raw_intensities`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from mcc_drake.control.tactile import (
    TactileCalibration,
    TactileSensorModel,
)
from mcc_drake.errors import ConfigError, ModelError
from mcc_drake.sim.drake_tactile_kernels import (
    nearest_cell_guards,
    surface_arrays,
    surface_cell_forces,
    warm_up,
)
from mcc_drake.sim.mujoco_tactile import SheetLayout
from mcc_drake.sim.sensor_kernels import SheetSensor


@dataclass
class DrakeTactileConfig:
    """Settings of the pressure-field sheets and their sensor model."""

    # Samples farther than this from the sheet plane along its normal are not on it [m], > 0.
    depth_tolerance: float = 0.01
    # A sample belongs to its nearest cell when this close in the sheet plane [pitches],
    # >= 1 / sqrt(3) (the cell's own hexagon); 1.0 covers a rim of one pitch around the grid.
    coverage_radius: float = 1.0
    # Scale each contact surface to the solver's normal force (see the module docstring).
    match_solver_force: bool = True
    # Pressure inside a face: "centroid" (uniform p(centroid), the solver's quadrature: the
    # cells reproduce the solver's force and centre of pressure) or "linear" (the exact
    # integral of the linear pressure field). See `surface_samples`.
    pressure_within_face: str = "centroid"
    # Intensity-to-force map f_tau (shared with the MuJoCo path).
    calibration: TactileCalibration = field(default_factory=TactileCalibration)
    # Noise, quantization, saturation, faulty cells (shared with the MuJoCo path).
    sensor: TactileSensorModel = field(default_factory=lambda: TactileSensorModel(noise_std=2.0))
    # Per-sheet sensor models (sheet name -> model) replacing `sensor` on those sheets:
    # the faulty cells, gain errors and biases of one sheet (diagrams/simulation.py).
    sheet_sensors: dict[str, TactileSensorModel] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.depth_tolerance > 0.0:
            raise ConfigError(
                f"DrakeTactileConfig.depth_tolerance = {self.depth_tolerance}: must be > 0 [m]"
            )
        if not self.coverage_radius >= 1.0 / np.sqrt(3.0) - 1e-12:
            raise ConfigError(f"DrakeTactileConfig.coverage_radius = {self.coverage_radius}: "
                              "must be >= 1/sqrt(3) [pitches]")
        if self.pressure_within_face not in ("centroid", "linear"):
            raise ConfigError(f"DrakeTactileConfig.pressure_within_face = "
                              f"{self.pressure_within_face!r}: must be 'centroid' or 'linear'")


@dataclass
class SurfaceSamples:
    """A contact surface as area samples: points p_W (k,3), outward-of-N face normals n_W
    (k,3), normal force per sample f (k,) [N] = pressure * area (>= 0)."""

    p_W: np.ndarray
    n_W: np.ndarray
    f: np.ndarray


@functools.lru_cache(maxsize=64)
def _subdivision(m: int) -> np.ndarray:
    """(m^2, 2) coordinates (s, t) of the centroids of the m x m sub-triangles of a triangle
    a + s (b - a) + t (c - a): m(m+1)/2 upward and m(m-1)/2 downward ones, equal areas."""
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    up = i + j <= m - 1
    down = i + j <= m - 2
    st = np.vstack([np.column_stack([i[up] + 1 / 3, j[up] + 1 / 3]),
                    np.column_stack([i[down] + 2 / 3, j[down] + 2 / 3])])
    return st / m


def _faces(surface):
    """(mesh, field, list of vertex-index lists) of a polygon or triangle ContactSurface."""
    if surface.is_triangle():
        mesh = surface.tri_mesh_W()
        faces = [[mesh.element(f).vertex(i) for i in range(3)]
                 for f in range(mesh.num_elements())]
        return mesh, surface.tri_e_MN(), faces
    mesh = surface.poly_mesh_W()
    data = mesh.face_data()
    faces, k = [], 0
    while k < len(data):
        n = data[k]
        faces.append(data[k + 1 : k + 1 + n])
        k += n + 1
    return mesh, surface.poly_e_MN(), faces


def surface_samples(surface, spacing: float, within_face: str = "centroid") -> SurfaceSamples:
    """Area samples of a polygon or triangle ContactSurface, no coarser than `spacing` [m].

    Each face is fanned from its centroid c into triangles (c, v_i, v_i+1) (faces are convex)
    and each triangle split into m x m sub-triangles. within_face "centroid": p = p(c) on the
    whole face (the quadrature of Drake's discrete solvers, one force p(c) A at c per face, so
    the samples carry the solver's normal force AND moment); "linear": p = p(c) + grad_f .
    (x - c) (the exact integral of the pressure field; on coarse faces with a steep field its
    centre of pressure differs from the solver's by millimetres)."""
    mesh, field_, faces = _faces(surface)
    if not faces:
        return SurfaceSamples(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    V = np.array([mesh.vertex(v) for v in range(mesh.num_vertices())])
    a_idx = np.concatenate([f for f in faces])
    b_idx = np.concatenate([np.roll(f, -1) for f in faces])
    face_of = np.repeat(np.arange(len(faces)), [len(f) for f in faces])
    c_f = np.array([mesh.element_centroid(f) if not surface.is_triangle()
                    else V[faces[f]].mean(axis=0) for f in range(len(faces))])
    p_f = np.array([field_.EvaluateCartesian(f, c_f[f]) for f in range(len(faces))])
    g_f = (np.array([field_.EvaluateGradient(f) for f in range(len(faces))])
           if within_face == "linear" else None)
    n_f = np.array([mesh.face_normal(f) for f in range(len(faces))])
    C, A, B = c_f[face_of], V[a_idx], V[b_idx]
    edge = np.max([np.linalg.norm(A - B, axis=1), np.linalg.norm(A - C, axis=1),
                   np.linalg.norm(B - C, axis=1)], axis=0)
    m_t = np.maximum(1, np.ceil(edge / spacing).astype(int))
    area_t = 0.5 * np.linalg.norm(np.cross(A - C, B - C), axis=1) / m_t**2
    points, normals, forces = [], [], []
    for m in np.unique(m_t):
        t = np.flatnonzero(m_t == m)
        st = _subdivision(int(m))  # (s, 2)
        cents = (C[t, None, :] + st[None, :, :1] * (A - C)[t, None, :]
                 + st[None, :, 1:] * (B - C)[t, None, :])  # (T, s, 3)
        f = face_of[t]
        p = np.repeat(p_f[f, None], len(st), axis=1)
        if within_face == "linear":
            p = p + np.einsum("tsj,tj->ts", cents - C[t, None, :], g_f[f])
        points.append(cents.reshape(-1, 3))
        forces.append((np.maximum(p, 0.0) * area_t[t, None]).ravel())
        normals.append(np.repeat(n_f[f], len(st), axis=0))
    return SurfaceSamples(np.vstack(points), np.vstack(normals), np.concatenate(forces))


def distribute_to_cells(samples: SurfaceSamples, p_W: np.ndarray, n_W: np.ndarray,
                        radius: float, depth_tolerance: float, tree=None) -> np.ndarray:
    """Cell forces (n,) [N] of one sheet (cells at p_W (n,3), outward normals n_W (n,3)):
    each sample to its nearest cell, if it lies on that cell (in-plane distance <= radius
    [m], depth along the cell normal <= depth_tolerance [m]). tree: a scipy cKDTree of p_W
    (optional, for speed)."""
    out = np.zeros(len(p_W))
    if samples.f.size == 0:
        return out
    tree = tree or cKDTree(p_W)
    _, nearest = tree.query(samples.p_W)
    d = samples.p_W - p_W[nearest]
    n = n_W[nearest]
    along = np.einsum("kj,kj->k", d, n)
    in_plane = np.linalg.norm(d - along[:, None] * n, axis=1)
    on = (in_plane <= radius) & (np.abs(along) <= depth_tolerance)
    cos = np.abs(np.einsum("kj,kj->k", samples.n_W, n))
    np.add.at(out, nearest[on], (samples.f * cos)[on])
    return out


class DrakeTactile:
    """Cell forces and raw intensities of every sheet, from a plant's ContactResults.

    Stateless across calls: everything comes from the given contact results and body poses.
    """

    def __init__(self, plant, sheets: Mapping[str, SheetLayout], *, robot_bodies: set,
                 config: DrakeTactileConfig | None = None):
        """plant: the finalized MultibodyPlant; robot_bodies: BodyIndex set of the robot
        (every other body is environment); sheets: name -> TactileSheet (with `pitch`)."""
        self.config = config or DrakeTactileConfig()
        self._robot = set(robot_bodies)
        self._sheets = []
        for name, sheet in sheets.items():
            if not plant.HasBodyNamed(sheet.link):
                raise ModelError(f"tactile sheet '{name}': link '{sheet.link}' not in the plant")
            body = plant.GetBodyByName(sheet.link).index()
            p_L = np.asarray(sheet.cell_positions_L(), float)
            n_L = np.asarray(sheet.cell_normals_L(), float)
            self._sheets.append((name, body, p_L, n_L, float(sheet.pitch)))
        self.sheet_names = tuple(s[0] for s in self._sheets)
        self._trees = {s[0]: cKDTree(s[2]) for s in self._sheets}
        self._guards = {s[0]: nearest_cell_guards(s[2]) for s in self._sheets}
        self.num_cells = {s[0]: len(s[2]) for s in self._sheets}
        self._sheet_bodies = {s[1] for s in self._sheets}
        cfg = self.config  # its sensor models are bound here, once
        self._sensors = {name: SheetSensor(name, n, cfg.sheet_sensors.get(name, cfg.sensor),
                                           cfg.calibration)
                         for name, n in self.num_cells.items()}
        warm_up()

    def _by_body(self, contact_results, body_of_geometry) -> dict:
        """Sheet body -> the hydroelastic contacts between it and the environment."""
        by_body: dict = {}
        for i in range(contact_results.num_hydroelastic_contacts()):
            info = contact_results.hydroelastic_contact_info(i)
            s = info.contact_surface()
            bM, bN = body_of_geometry(s.id_M()), body_of_geometry(s.id_N())
            for b, other in ((bM, bN), (bN, bM)):
                if b in self._sheet_bodies and other not in self._robot:
                    by_body.setdefault(b, []).append(info)
        return by_body

    def cell_forces(self, contact_results, body_of_geometry, X_WB_of) -> dict[str, np.ndarray]:
        """Sheet name -> true normal cell forces [N] (n_cells,) >= 0: `cell_forces_reference`
        in one compiled call per surface (sim/drake_tactile_kernels.py), equal to rounding.

        body_of_geometry(GeometryId) -> BodyIndex; X_WB_of(BodyIndex) -> RigidTransform."""
        by_body = self._by_body(contact_results, body_of_geometry)
        cfg = self.config
        linear = cfg.pressure_within_face == "linear"
        out = {}
        for name, body, p_L, n_L, pitch in self._sheets:
            forces = np.zeros(len(p_L))
            if body in by_body:
                X_WB = X_WB_of(body)
                R, p = X_WB.rotation().matrix(), X_WB.translation()
                for info in by_body[body]:
                    arrays = surface_arrays(info.contact_surface(), linear)
                    if arrays is None:
                        continue
                    cells, n_sum, total = surface_cell_forces(
                        *arrays, linear, pitch / 2.0, R, p, p_L, n_L, self._guards[name],
                        cfg.coverage_radius * pitch, cfg.depth_tolerance)
                    if cfg.match_solver_force and total > 0.0:
                        norm = float(np.linalg.norm(n_sum))
                        solver = abs(float(info.F_Ac_W().translational() @ n_sum)) / norm
                        cells = cells * (solver / norm)
                    forces += cells
            out[name] = forces
        return out

    def cell_forces_reference(self, contact_results, body_of_geometry,
                              X_WB_of) -> dict[str, np.ndarray]:
        """`cell_forces` in numpy (its specification): `samples_of` and `distribute_to_cells`
        per surface."""
        by_body = self._by_body(contact_results, body_of_geometry)
        out = {}
        for name, body, p_L, n_L, pitch in self._sheets:
            forces = np.zeros(len(p_L))
            if body in by_body:
                X_WB = X_WB_of(body)
                R, p = X_WB.rotation().matrix(), X_WB.translation()
                for info in by_body[body]:
                    samples = self.samples_of(info, pitch)
                    # into the link frame, where the cells' k-d tree was built once
                    samples.p_W = (samples.p_W - p) @ R
                    samples.n_W = samples.n_W @ R
                    forces += distribute_to_cells(
                        samples, p_L, n_L, self.config.coverage_radius * pitch,
                        self.config.depth_tolerance, self._trees[name])
            out[name] = forces
        return out

    def samples_of(self, info, pitch: float) -> SurfaceSamples:
        """Samples of one hydroelastic contact, scaled to the solver force if configured."""
        samples = surface_samples(info.contact_surface(), pitch / 2.0,
                                  self.config.pressure_within_face)
        if self.config.match_solver_force and samples.f.sum() > 0.0:
            n_mean = samples.n_W.T @ samples.f
            n_mean /= np.linalg.norm(n_mean)
            solver = abs(float(info.F_Ac_W().translational() @ n_mean))
            pressure = float((samples.n_W @ n_mean) @ samples.f)
            samples.f = samples.f * (solver / pressure)
        return samples

    def raw_intensities(self, forces: Mapping[str, np.ndarray],
                        rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Sheet name -> raw intensities (the sensor model of control/tactile.py, compiled in
        sim/sensor_kernels.py)."""
        return {name: self._sensors[name].raw(forces[name], rng) for name in self.sheet_names}
