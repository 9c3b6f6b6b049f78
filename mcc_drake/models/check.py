"""`mcc-drake models check` and `models show`: the three engines agree, and the robot in a scene.

run_check compares Pinocchio, Drake and MuJoCo on the same random configurations: pose of every
URDF link (MuJoCo: body or site), position of every tactile cell (MuJoCo: its own cell sites),
total mass and centre of mass.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin

from mcc_drake import conventions
from mcc_drake.models import drake_model, jvrc1, mujoco_model
from mcc_drake.models.tactile_layout import TACTILE_SHEETS, total_cells

#: Largest allowed disagreement between engines [m] (and [kg] for the mass).
TOLERANCE = 1e-9


@dataclass
class EngineSummary:
    name: str
    mass: float
    nq: int
    nv: int
    collision_geometries: int
    tactile_cells: int


@dataclass
class Comparison:
    """Worst disagreements w.r.t. Pinocchio over all configurations ([m], rotations [-])."""

    engines: list[EngineSummary] = field(default_factory=list)
    link_position: dict[str, float] = field(default_factory=dict)
    link_rotation: dict[str, float] = field(default_factory=dict)
    cell_position: dict[str, float] = field(default_factory=dict)
    com: dict[str, float] = field(default_factory=dict)

    def worst(self) -> float:
        values = [
            *self.link_position.values(),
            *self.link_rotation.values(),
            *self.cell_position.values(),
            *self.com.values(),
        ]
        masses = [e.mass for e in self.engines]
        return max(values + [max(masses) - min(masses)])

    def ok(self) -> bool:
        return self.worst() <= TOLERANCE


def random_configuration(rng: np.random.Generator) -> np.ndarray:
    """A Pinocchio q: random base pose and joints uniform within their limits."""
    lo, hi = np.array([jvrc1.joint_limits()[n] for n in jvrc1.JOINT_NAMES]).T
    quat = rng.normal(size=4)
    return np.concatenate([rng.uniform(-1, 1, 3), quat / np.linalg.norm(quat), rng.uniform(lo, hi)])


class _Pin:
    def __init__(self):
        self.model, self.data = jvrc1.load_pinocchio()

    def summary(self) -> EngineSummary:
        return EngineSummary(
            "pinocchio",
            pin.computeTotalMass(self.model),
            self.model.nq,
            self.model.nv,
            len(jvrc1.COLLISION_PRIMITIVES),
            total_cells(),
        )

    def poses(self, q: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        pin.framesForwardKinematics(self.model, self.data, q)
        X = {
            lk: self.data.oMf[self.model.getFrameId(lk, pin.FrameType.BODY)].homogeneous
            for lk in jvrc1.model_tree().links
        }
        return X, pin.centerOfMass(self.model, self.data, q)


class _Drake:
    def __init__(self):
        m = drake_model.build_plant("flat")
        self.plant, self.robot = m.plant, m.robot
        self.ctx = self.plant.CreateDefaultContext()

    def summary(self) -> EngineSummary:
        bodies = [self.plant.get_body(b) for b in self.plant.GetBodyIndices(self.robot)]
        ncol = sum(len(self.plant.GetCollisionGeometriesForBody(b)) for b in bodies)
        return EngineSummary(
            "drake",
            self.plant.CalcTotalMass(self.ctx, [self.robot]),
            self.plant.num_positions(self.robot),
            self.plant.num_velocities(self.robot),
            ncol,
            total_cells(),
        )

    def poses(self, q: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        self.plant.SetPositions(self.ctx, self.robot, conventions.pin_to_drake_q(q))
        X = {
            lk: self.plant.EvalBodyPoseInWorld(
                self.ctx, self.plant.GetBodyByName(lk, self.robot)
            ).GetAsMatrix4()
            for lk in jvrc1.model_tree().links
        }
        return X, self.plant.CalcCenterOfMassPositionInWorld(self.ctx, [self.robot])


class _Mujoco:
    def __init__(self):
        self.model, self.data = mujoco_model.load_mujoco("flat")
        self.index = mujoco_model.robot_index(self.model)
        self.base = self.model.body(jvrc1.BASE_LINK).id

    def summary(self) -> EngineSummary:
        robot = [
            g
            for g in range(self.model.ngeom)
            if self.model.geom_contype[g]
            and self.model.body_rootid[self.model.geom_bodyid[g]] == self.base
        ]
        cells = sum(1 for s in range(self.model.nsite) if "_cell" in self.model.site(s).name)
        mass = self.model.body_subtreemass[self.base]
        return EngineSummary(
            "mujoco",
            mass,
            7 + len(self.index.joint_qpos),
            6 + len(self.index.joint_dof),
            len(robot),
            cells,
        )

    def _pose(self, name: str) -> np.ndarray:
        X = np.eye(4)
        if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name) >= 0:
            b = self.model.body(name).id
            X[:3, :3], X[:3, 3] = self.data.xmat[b].reshape(3, 3), self.data.xpos[b]
        else:
            s = self.model.site(name).id
            X[:3, :3], X[:3, 3] = self.data.site_xmat[s].reshape(3, 3), self.data.site_xpos[s]
        return X

    def poses(self, q: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        self.index.set_pin_state(self.data, q)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        X = {lk: self._pose(lk) for lk in jvrc1.model_tree().links}
        return X, self.data.subtree_com[self.base].copy()

    def cells(self, sheet: str, n: int) -> np.ndarray:
        return np.array(
            [self.data.site_xpos[self.model.site(f"{sheet}_cell{i}").id] for i in range(n)]
        )


def _cells_from_links(X: dict[str, np.ndarray], sheet) -> np.ndarray:
    X_WL = X[sheet.link]
    return sheet.cell_positions_L() @ X_WL[:3, :3].T + X_WL[:3, 3]


def _update(worst: dict[str, float], key: str, value: float) -> None:
    worst[key] = max(worst.get(key, 0.0), float(value))


def compare_engines(num_configs: int = 10, seed: int = 0) -> Comparison:
    """Masses, sizes and worst FK / CoM disagreement of Drake and MuJoCo against Pinocchio."""
    engines = {"pinocchio": _Pin(), "drake": _Drake(), "mujoco": _Mujoco()}
    out = Comparison(engines=[e.summary() for e in engines.values()])
    rng = np.random.default_rng(seed)
    for _ in range(num_configs):
        q = random_configuration(rng)
        X_ref, com_ref = engines["pinocchio"].poses(q)
        for name in ("drake", "mujoco"):
            X, com = engines[name].poses(q)
            for lk, X_WL in X.items():
                _update(out.link_position, name, np.abs(X_WL[:3, 3] - X_ref[lk][:3, 3]).max())
                _update(out.link_rotation, name, np.abs(X_WL[:3, :3] - X_ref[lk][:3, :3]).max())
            _update(out.com, name, np.abs(com - com_ref).max())
            for sheet in TACTILE_SHEETS.values():
                ref = _cells_from_links(X_ref, sheet)
                cells = (
                    engines["mujoco"].cells(sheet.name, sheet.num_cells)
                    if name == "mujoco"
                    else _cells_from_links(X, sheet)
                )
                _update(out.cell_position, name, np.abs(cells - ref).max())
    return out


def run_check(num_configs: int = 20, seed: int = 0) -> int:
    """Print the per-engine summary and worst disagreements; 0 if all agree within TOLERANCE."""
    result = compare_engines(num_configs, seed)
    print(
        f"{'engine':10s} {'mass [kg]':>14s} {'nq':>4s} {'nv':>4s} {'collision':>9s} {'cells':>6s}"
    )
    for e in result.engines:
        print(
            f"{e.name:10s} {e.mass:14.9f} {e.nq:4d} {e.nv:4d} {e.collision_geometries:9d} "
            f"{e.tactile_cells:6d}"
        )
    print(
        f"worst disagreement vs pinocchio over {num_configs} random configurations "
        f"({len(jvrc1.model_tree().links)} links, {total_cells()} tactile cells):"
    )
    for name in ("drake", "mujoco"):
        print(
            f"  {name:8s} link position {result.link_position[name]:.2e} m, rotation "
            f"{result.link_rotation[name]:.2e}, cells {result.cell_position[name]:.2e} m, "
            f"CoM {result.com[name]:.2e} m"
        )
    ok = result.ok()
    print(("OK" if ok else "FAIL") + f": worst {result.worst():.2e} (tolerance {TOLERANCE:.0e})")
    return 0 if ok else 1


def run_show(scene: str = "flat", html: str | None = None, block: bool | None = None) -> int:
    """Show JVRC1 at its initial posture in `scene` in Meshcat and print the URL; with `html`,
    also write a static HTML snapshot to that file. block (default: when no html is written)
    keeps the Meshcat server alive until Ctrl-C."""
    from pydrake.geometry import MeshcatVisualizer, StartMeshcat

    from mcc_drake.errors import ConfigError

    try:
        model = drake_model.build_plant(scene)
    except ConfigError as exc:
        print(f"mcc-drake: error: {exc}", file=sys.stderr)
        return 2
    meshcat = StartMeshcat()
    MeshcatVisualizer.AddToBuilder(model.builder, model.scene_graph, meshcat)
    diagram = model.builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.ForcedPublish(context)
    print(f"Meshcat: {meshcat.web_url()}  (JVRC1 in scene '{scene}')")
    if html:
        try:
            with open(html, "w") as f:
                f.write(meshcat.StaticHtml())
        except OSError as exc:
            print(f"mcc-drake: error: --html {html}: cannot write: {exc.strerror}",
                  file=sys.stderr)
            return 2
        print(f"wrote {html}")
    if block if block is not None else html is None:
        _wait_for_interrupt()
    return 0


def _wait_for_interrupt() -> None:
    import time

    print("Ctrl-C to quit")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
