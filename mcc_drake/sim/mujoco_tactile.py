"""Distributed tactile sheets simulated in MuJoCo (METHOD.md §7).

MuJoCo resolves a contact with a few points per geom pair (4 for a box on a box, 1-2 for a
capsule), so binning its contact forces to the nearest cell would light a few cells only.
Here each sheet gets a distributed reading in two steps, once per controller period:

1. Footprint: for every cell, a ray from `ray_start_depth` inside the skin along the cell's
   outward normal n_s is intersected with the environment geoms that touch the sheet's link
   (MuJoCo's ray-geom distance on exactly those geoms, so the robot's own geoms never occlude
   it; planes and boxes in one compiled call per geom, `mcc_drake.sim.mujoco_rays`). The
   signed overlap d_s = ray_start_depth - hit distance [m] is > 0 where the environment
   penetrates the skin; a cell is in the footprint when d_s > -skin_thickness (the soft skin
   is compressed before the rigid collision geometry touches).
2. Pressure: the cell forces f_s >= 0 [N] sum to the link's total contact force from MuJoCo
   (`mj_contactForce` over the link's contacts with the environment) projected on the
   sheet's mean inward normal. Two pressure models:
   - "affine" (default): a linear pressure field over the footprint whose centre of pressure
     equals that of MuJoCo's contact forces, i.e. a rigid link pressed on an elastic
     (Winkler) skin; the sheet then reproduces MuJoCo's normal force AND moment.
   - "penetration": f_s proportional to d_s + skin_thickness.

Contacts farther than `coverage_margin` from every cell are not under the sheet and do not
count (a knee link touching the block beside its sheet gives no reading); when covered
contacts exist but every ray finds a gap (a tilted pad on its corner), their nearest cells
(on whose areas they lie) are the footprint.

The raw intensities (inverse calibration, noise, quantization, saturation, faulty cells) are
the sensor model `mcc_drake.control.tactile.simulate_raw_intensities`, run compiled per sheet
(`mcc_drake.sim.sensor_kernels.SheetSensor`, bound to the config's sensor models when the
object is made); `MujocoTactile.raw_intensities` only supplies the cell forces and a seeded
generator, `raw_into` runs every sheet in one call on the period's normal draws.

Steps 1-2 of every sheet run in one compiled call (`tactile_sim_kernels.all_sheet_forces`);
`sheet_forces` here is their numpy specification, and the path of the cases the kernel
leaves to it (an environment geom that is neither a plane nor a box, cells on one line).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import mujoco
import numpy as np

from mcc_drake.control.so3 import cross
from mcc_drake.control.tactile import (
    TactileCalibration,
    TactileSensorModel,
)
from mcc_drake.errors import ConfigError, ModelError
from mcc_drake.sim import mujoco_rays, tactile_sim_kernels
from mcc_drake.sim.readout_kernels import contact_arrays, contact_wrenches_W
from mcc_drake.sim.sensor_kernels import SheetSensor, SheetSensors

_PRESSURE_MODELS = ("affine", "penetration")


class SheetLayout(Protocol):
    """What the simulation needs of a `mcc_drake.models.tactile_layout.TactileSheet`."""

    name: str
    link: str

    def cell_positions_L(self) -> np.ndarray: ...

    def cell_normals_L(self) -> np.ndarray: ...


@dataclass
class TactileSimConfig:
    """Settings of the simulated sheets (geometry of the reading and the sensor model)."""

    # Distance inside the skin where each cell's ray starts [m]; must exceed the deepest
    # penetration MuJoCo produces (sub-millimetre for the reference solref), > 0.
    ray_start_depth: float = 0.02
    # Soft skin thickness [m]: a cell feels the environment closer than this, >= 0.
    skin_thickness: float = 0.002
    # Contacts farther than this from every cell of a sheet are not under it [m], > 0.
    coverage_margin: float = 0.02
    # "affine" (matches MuJoCo's normal force and CoP) or "penetration" (f ~ overlap).
    pressure_model: str = "affine"
    # Intensity-to-force map f_tau; its inverse turns cell forces into raw intensities.
    calibration: TactileCalibration = field(default_factory=TactileCalibration)
    # Noise, quantization, saturation, faulty cells of the simulated sheets. Default: a
    # realistic noise level (2 raw units = 0.1 N with the default calibration), no faults.
    sensor: TactileSensorModel = field(default_factory=lambda: TactileSensorModel(noise_std=2.0))
    # Per-sheet sensor models (sheet name -> model) replacing `sensor` on those sheets:
    # the faulty cells, gain errors and biases of one sheet (diagrams/simulation.py).
    sheet_sensors: dict[str, TactileSensorModel] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.ray_start_depth > 0.0:
            raise ConfigError(
                f"TactileSimConfig.ray_start_depth = {self.ray_start_depth}: must be > 0 [m]"
            )
        if not self.skin_thickness >= 0.0:
            raise ConfigError(
                f"TactileSimConfig.skin_thickness = {self.skin_thickness}: must be >= 0 [m]"
            )
        if not self.coverage_margin > 0.0:
            raise ConfigError(
                f"TactileSimConfig.coverage_margin = {self.coverage_margin}: must be > 0 [m]"
            )
        if self.pressure_model not in _PRESSURE_MODELS:
            raise ConfigError(
                f"TactileSimConfig.pressure_model = {self.pressure_model!r}: must be one of "
                f"{', '.join(_PRESSURE_MODELS)}"
            )


@dataclass
class ContactSnapshot:
    """All active MuJoCo contacts at one instant, in world coordinates.

    The MuJoCo contact frame's x axis points from geom1 to geom2 and mj_contactForce gives
    the force geom1 exerts on geom2, so `F_2_W` is the wrench ON body2 (and -F_2_W on body1)
    about the contact point `p_W`.
    """

    geom1: np.ndarray  # (k,) int
    geom2: np.ndarray  # (k,) int
    body1: np.ndarray  # (k,) int
    body2: np.ndarray  # (k,) int
    p_W: np.ndarray  # (k, 3) [m] contact points
    # (k, 6) [moment (torsional/rolling, about p_W) [N m]; force [N]] on body2, world frame.
    F_2_W: np.ndarray

    @property
    def size(self) -> int:
        return len(self.geom1)


def contact_snapshot(model: mujoco.MjModel, data: mujoco.MjData,
                     pyramidal: bool | None = None) -> ContactSnapshot:
    """The contacts of `data` (after mj_forward / mj_step) with their world-frame wrenches
    (mj_contactForce's decoding of efc_force, compiled: `readout_kernels.contact_arrays`).
    pyramidal: whether model.opt.cone is pyramidal (read from the model when None)."""
    if pyramidal is None:
        pyramidal = model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    c = data.contact
    g1, g2, b1, b2, p_W, F_2_W = contact_arrays(c.geom, c.pos, c.frame, c.efc_address, c.dim,
                                                c.friction, data.efc_force, model.geom_bodyid,
                                                pyramidal)
    return ContactSnapshot(geom1=g1, geom2=g2, body1=b1, body2=b2, p_W=p_W, F_2_W=F_2_W)


def robot_body_mask(model: mujoco.MjModel, root_body: str) -> np.ndarray:
    """(nbody,) bool: the bodies of the kinematic tree rooted where `root_body` is."""
    body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, root_body)
    if body_id < 0:
        raise ModelError(f"robot root body '{root_body}' is not in the MuJoCo model")
    return model.body_rootid == model.body_rootid[body_id]


def ray_overlaps(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    geom_ids: np.ndarray,
    p_W: np.ndarray,
    n_W: np.ndarray,
    ray_start_depth: float,
) -> np.ndarray:
    """Signed overlap d_s [m] (n,) of the given geoms with the skin along each cell normal.

    The ray of cell s starts at p_s - ray_start_depth n_s and runs along n_s; d_s =
    ray_start_depth - hit distance (> 0: penetration, < 0: gap), -inf when no geom is hit.
    """
    overlap = np.full(len(p_W), -np.inf)
    starts = np.ascontiguousarray(p_W - ray_start_depth * n_W)
    n_W = np.ascontiguousarray(n_W, dtype=float)
    x = np.empty(len(p_W))
    for g in geom_ids:
        geom_type = int(model.geom_type[g])
        if geom_type in (mujoco_rays.PLANE, mujoco_rays.BOX):  # all rays in one compiled call
            mujoco_rays.ray_distances(geom_type, data.geom_xpos[g], data.geom_xmat[g],
                                      model.geom_size[g], starts, n_W, x)
        else:
            x[:] = [_cast(model, data, g, geom_type, starts[s], n_W[s]) for s in range(len(x))]
        hit = x >= 0.0
        overlap[hit] = np.maximum(overlap[hit], ray_start_depth - x[hit])
    return overlap


def _cast(model, data, g: int, geom_type: int, pnt: np.ndarray, vec: np.ndarray) -> float:
    """One ray against geom g by MuJoCo (meshes, height fields and the other primitives)."""
    if geom_type == mujoco.mjtGeom.mjGEOM_MESH:
        return mujoco.mj_rayMesh(model, data, g, pnt, vec)
    if geom_type == mujoco.mjtGeom.mjGEOM_HFIELD:
        return mujoco.mj_rayHfield(model, data, g, pnt, vec)
    return mujoco.mju_rayGeom(data.geom_xpos[g], data.geom_xmat[g], model.geom_size[g], pnt, vec,
                              geom_type)


def _pinv_2x2(S: np.ndarray) -> np.ndarray:
    """Pseudo-inverse of a symmetric PSD 2x2 matrix: the closed-form inverse when it is well
    conditioned (the usual case, ~20x cheaper than an SVD), np.linalg.pinv otherwise (cells on
    one line)."""
    a, b, d = S[0, 0], S[0, 1], S[1, 1]
    det = a * d - b * b
    if det > 1e-9 * (a + d) ** 2:
        return np.array([[d, -b], [-b, a]]) / det
    return np.linalg.pinv(S)


def affine_pressure(u: np.ndarray, cop_u: np.ndarray, total: float) -> np.ndarray:
    """Cell forces (n,) >= 0 of a linear pressure over cells at plane coordinates u (n,2),
    summing to `total` [N] with centre of pressure `cop_u` (2,) (exact unless clipped).

    p_s = total / n + g . (u_s - u_mean), with g from the first moment; cells driven below
    zero are dropped and the fit repeated on the rest (the CoP moves to the footprint edge
    when MuJoCo's lies outside the cells' hull).
    """
    n = len(u)
    idx = np.arange(n)  # indices of the cells still in the fit
    p = np.zeros(n)
    for _ in range(n):
        ua = u[idx]
        mean = ua.sum(axis=0) / len(idx)
        du = ua - mean
        g = _pinv_2x2(du.T @ du) @ (total * (cop_u - mean))
        p_a = total / len(idx) + du @ g
        if len(idx) <= 1 or p_a.min() >= 0.0:
            p[idx] = np.maximum(p_a, 0.0)
            break
        keep = p_a > 0.0
        if not keep.any():
            keep[np.argmax(p_a)] = True
        idx = idx[keep]
    s = p.sum()
    return p * (total / s) if s > 0.0 else p


def _plane_basis(n: np.ndarray) -> np.ndarray:
    """(2,3) two unit vectors orthogonal to the unit vector n and to each other."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = cross(n, a)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, cross(n, e1)])


def sheet_forces(model, data, contacts: ContactSnapshot, link_id: int, p_L: np.ndarray,
                 n_L: np.ndarray, on1: np.ndarray, on2: np.ndarray,
                 cfg: TactileSimConfig) -> np.ndarray:
    """True normal cell forces [N] (n,) >= 0 of one sheet (cells p_L, n_L (n,3) on body
    link_id) whose link touches the environment in the contacts on1 (the link is body1) /
    on2 (body2) (k,) bool: steps 1-2 of the module docstring in numpy, the specification of
    `tactile_sim_kernels.all_sheet_forces`."""
    R_WL = data.xmat[link_id].reshape(3, 3)
    p_W = p_L @ R_WL.T + data.xpos[link_id]
    n_W = n_L @ R_WL.T
    idx = np.flatnonzero(on1 | on2)
    sign = np.where(on2[idx], 1.0, -1.0)
    p_c = contacts.p_W[idx]
    near = np.linalg.norm(p_c[:, None, :] - p_W[None], axis=2).min(axis=1)
    covered = near <= cfg.coverage_margin
    if not covered.any():
        return np.zeros(len(p_L))
    idx, sign, p_c = idx[covered], sign[covered], p_c[covered]
    f_c = sign[:, None] * contacts.F_2_W[idx, 3:]  # (k,3) forces on the link
    env_geoms = np.unique(np.where(on2[idx], contacts.geom1[idx], contacts.geom2[idx]))
    overlap = ray_overlaps(model, data, env_geoms, p_W, n_W, cfg.ray_start_depth)
    footprint = overlap > -cfg.skin_thickness
    if not footprint.any():
        # The covered contacts lie on the areas of their nearest cells (hexagons of radius
        # pitch / sqrt(3) around the centres the rays start from; the sheet covers the pad
        # face, jvrc1.py), which feel them where every ray at a centre finds a gap: a pad
        # tilted by > ~4 deg resting on its corner, 1.2-1.9 cm beyond the last cell
        # centres (the elbow pad on a lower wall read 0 N of 130-150 N without this). A
        # footprint found by the rays already carries the whole force (affine model).
        footprint[np.argmin(np.linalg.norm(p_c[:, None, :] - p_W[None], axis=2),
                            axis=1)] = True
    n_mean = n_W[footprint].sum(axis=0)
    n_mean /= np.linalg.norm(n_mean)
    f_normal = -(f_c @ n_mean)  # per contact, pushing into the skin
    total = float(f_normal.sum())
    if total <= 0.0:
        return np.zeros(len(p_L))
    cos = n_W[footprint] @ n_mean  # a cell's force projects on n_mean by its cosine
    if cfg.pressure_model == "penetration":
        # Cells added for a contact on their area past the ray's gap weigh ~0.
        w = np.maximum(overlap[footprint] + cfg.skin_thickness, 1e-9)
        f_fp = w * (total / float(w @ cos))
    else:
        E = _plane_basis(n_mean)
        cop_u = E @ (np.clip(f_normal, 0.0, None) @ p_c / max(f_normal.clip(0.0).sum(), 1e-12))
        f_fp = affine_pressure(p_W[footprint] @ E.T, cop_u, total) / cos
    forces = np.zeros(len(p_L))
    forces[footprint] = f_fp
    return forces


class MujocoTactile:
    """Cell forces and raw intensities of every tactile sheet of a MuJoCo model.

    Stateless across calls (safe for several Drake Contexts): everything is computed from
    the given MjData and contact snapshot.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        sheets: Mapping[str, SheetLayout],
        *,
        robot_bodies: np.ndarray,
        config: TactileSimConfig | None = None,
    ):
        """robot_bodies: (nbody,) bool mask of the robot's bodies; every other geom is
        environment (see `robot_body_mask`)."""
        self.config = config or TactileSimConfig()
        mujoco_rays.warm_up()  # no compile in a real-time run (the robot emulator)
        contact_wrenches_W(np.zeros((1, 9)), np.zeros((1, 6)))
        self._robot_bodies = np.asarray(robot_bodies, dtype=bool)
        self._sheets = []
        for name, sheet in sheets.items():
            link_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, sheet.link)
            if link_id < 0:
                raise ModelError(f"tactile sheet '{name}': link '{sheet.link}' not in the model")
            p_L = np.asarray(sheet.cell_positions_L(), dtype=float)
            n_L = np.asarray(sheet.cell_normals_L(), dtype=float)
            self._sheets.append((name, link_id, p_L, n_L))
        self.sheet_names = tuple(name for name, *_ in self._sheets)
        self.num_cells = {name: len(p_L) for name, _, p_L, _ in self._sheets}
        cfg = self.config  # its sensor models are bound here, once
        self._sensors = {name: SheetSensor(name, n, cfg.sheet_sensors.get(name, cfg.sensor),
                                           cfg.calibration)
                         for name, n in self.num_cells.items()}
        self.all_sensors = SheetSensors([self._sensors[n] for n in self.sheet_names])
        # The sheets' cells concatenated, in sheet order (the kernel's arrays).
        sizes = [len(p_L) for _, _, p_L, _ in self._sheets]
        self._starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.rows = {name: slice(int(self._starts[i]), int(self._starts[i + 1]))
                     for i, name in enumerate(self.sheet_names)}
        self._links = np.array([link for _, link, _, _ in self._sheets], dtype=np.int64)
        cells = [np.concatenate([sh[i] for sh in self._sheets]) if self._sheets
                 else np.zeros((0, 3)) for i in (2, 3)]
        self._p_L, self._n_L = (np.ascontiguousarray(c) for c in cells)
        self._status = np.zeros(len(self._sheets), np.int64)
        self._affine = self.config.pressure_model == "affine"
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        self.all_cell_forces(model, data, contact_snapshot(model, data))  # compile now

    def cell_forces(
        self, model: mujoco.MjModel, data: mujoco.MjData, contacts: ContactSnapshot,
        *, compiled: bool = True
    ) -> dict[str, np.ndarray]:
        """Sheet name -> true normal cell forces [N] (n_cells,) >= 0 at the current state
        (compiled=False: the numpy specification, `sheet_forces`, for every sheet)."""
        if compiled:
            return self.split(self.all_cell_forces(model, data, contacts))
        return {name: self._numpy_sheet(model, data, contacts, link_id, p_L, n_L)
                for name, link_id, p_L, n_L in self._sheets}

    def split(self, forces: np.ndarray) -> dict[str, np.ndarray]:
        """Sheet name -> its rows (views) of the concatenated cells (N,)."""
        return {name: forces[rows] for name, rows in self.rows.items()}

    def all_cell_forces(self, model, data, contacts: ContactSnapshot,
                        arrays=None) -> np.ndarray:
        """Every sheet's true normal cell forces [N], concatenated in sheet order (N,).
        arrays: an object with data's xpos, xmat, geom_xpos, geom_xmat and model's geom_type,
        geom_size as attributes (views kept by the caller), default data and model."""
        cfg = self.config
        out = np.empty(len(self._p_L))
        status = self._status
        a = data if arrays is None else arrays
        geom_type, geom_size = ((model.geom_type, model.geom_size) if arrays is None
                                else (arrays.geom_type, arrays.geom_size))
        tactile_sim_kernels.all_sheet_forces(
            self._links, self._starts, self._p_L, self._n_L, a.xpos, a.xmat,
            contacts.body1, contacts.body2, contacts.geom1, contacts.geom2, contacts.p_W,
            contacts.F_2_W, self._robot_bodies, geom_type, a.geom_xpos, a.geom_xmat,
            geom_size, cfg.ray_start_depth, cfg.skin_thickness, cfg.coverage_margin,
            self._affine, out, status)
        if status.any():  # the cases left to the numpy specification
            for s in np.flatnonzero(status):
                name, link_id, p_L, n_L = self._sheets[s]
                out[self.rows[name]] = self._numpy_sheet(model, data, contacts, link_id, p_L,
                                                         n_L)
        return out

    def _numpy_sheet(self, model, data, contacts, link_id, p_L, n_L) -> np.ndarray:
        env1 = ~self._robot_bodies[contacts.body1]
        env2 = ~self._robot_bodies[contacts.body2]
        # Wrench on the link: + when the link is body2, - when it is body1.
        on2 = (contacts.body2 == link_id) & env1
        on1 = (contacts.body1 == link_id) & env2
        if not (on1.any() or on2.any()):
            return np.zeros(len(p_L))
        return sheet_forces(model, data, contacts, link_id, p_L, n_L, on1, on2, self.config)

    def raw_intensities(
        self, forces: Mapping[str, np.ndarray], rng: np.random.Generator
    ) -> dict[str, np.ndarray]:
        """Sheet name -> raw intensities (sensor model of control/tactile.py, compiled in
        sim/sensor_kernels.py) of cell forces."""
        return {name: self._sensors[name].raw(forces[name], rng) for name in self.sheet_names}

    def raw_into(self, forces: np.ndarray, z: np.ndarray, out: np.ndarray) -> None:
        """out (N,) = every sheet's raw intensities of the concatenated cell forces (N,) [N],
        z (all_sensors.num_draws,): the standard normal draws of the noisy sheets' cells (what
        raw_intensities draws from its generator, in the same order)."""
        self.all_sensors.raw_into(forces, z, out)
