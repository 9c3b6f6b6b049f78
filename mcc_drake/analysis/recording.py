"""A self-contained Meshcat HTML recording of a run: the robot's visual meshes in its scene, the
tactile cells coloured by force and the contact forces as arrows.

The recording is Meshcat's own animation (Meshcat.StartRecording): every add_frame() sets the
link poses (through a MeshcatVisualizer of a visualization-only plant), the sheet poses, the
cell colours and the arrows at the frame's time; save_html() publishes the animation and writes
Meshcat.StaticHtml(), which inlines three.js, the meshes and the animation (no network).

Meshcat paths: /robot (the plant's illustration geometry), /tactile/<sheet>/c<i> (one flat
cylinder per cell, child of the sheet's link pose), /forces/<limb> (arrow: shaft + head),
/tactile/<sheet>/region_planned/<k> and /region_used/<k> (the limb's planned contact polygon,
white, and the one the controller uses after the tactile region update, magenta, while the
limb is in contact; a new line loop <k> each time a polygon changes, the previous one hidden
from then on: Meshcat animates visibility, not vertices).
Cell colours are animated through the mesh's `material.color` (a three.js track on the
`<object>` node); Meshcat's own "color" property is not animatable. Colours are quantized to
COLOR_LEVELS and keyed only when they change (held with a key at the previous frame), so a
long run stays small.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Cylinder,
    Meshcat,
    MeshcatCone,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
)
from pydrake.math import RigidTransform, RotationMatrix

from mcc_drake import conventions
from mcc_drake.errors import ConfigError, SensorError
from mcc_drake.models import drake_model
from mcc_drake.models.tactile_layout import TACTILE_SHEETS, TactileSheet

#: Number of distinct cell colours between "no force" and "max_cell_force".
COLOR_LEVELS = 16
#: Cell force [N] drawn fully red (the legend's top).
MAX_CELL_FORCE = 10.0
_NO_FORCE_RGB = np.array([0.1, 0.75, 0.2])
_MID_RGB = np.array([1.0, 0.85, 0.0])
_HIGH_RGB = np.array([0.9, 0.05, 0.05])
_ARROW_RGBA = Rgba(0.1, 0.3, 1.0, 1.0)
_ARROW_HEAD = 0.05  # [m] length of the arrow head
_ARROW_RADIUS = 0.012  # [m] shaft radius: thick enough to see beside a leg
_ARROW_MAX = 0.6  # [m] longest arrow (a foot's 600 N would otherwise cross the robot)
_CELL_THICKNESS = 0.002  # [m]
_MIN_ARROW_FORCE = 1.0  # [N] below this an arrow is hidden
_REGION_RGBA = {"planned": Rgba(1.0, 1.0, 1.0, 1.0), "used": Rgba(1.0, 0.0, 0.85, 1.0)}
_REGION_LIFT = {"planned": 0.004, "used": 0.006}  # [m] above the skin, over the cells
_REGION_RESOLUTION = 1e-3  # [m] polygon changes smaller than this are not redrawn
# Initial camera: in front of the robot, to its right, looking at the pelvis; with a focus
# point (the contact limb's planned contact) in front of the robot on that point's side,
# slightly above it, so that the limb, its cells and its force arrow are in view.
_CAMERA_POSITION_W = np.array([2.2, -1.8, 1.4])
_CAMERA_TARGET_W = np.array([0.2, 0.0, 0.6])
_CAMERA_OFFSET_FOCUS = np.array([1.0, 0.85, 0.45])  # [m], y mirrored to the focus's side


def force_color(force: float, max_force: float) -> np.ndarray:
    """RGBA (4,) of a cell force [N]: green (<= 0) -> yellow -> red (>= max_force)."""
    s = float(np.clip(force / max_force, 0.0, 1.0))
    rgb = _NO_FORCE_RGB + (_MID_RGB - _NO_FORCE_RGB) * min(2 * s, 1.0)
    if s > 0.5:
        rgb = _MID_RGB + (_HIGH_RGB - _MID_RGB) * (2 * s - 1.0)
    return np.append(rgb, 1.0)


def _X_LCell(p_L: np.ndarray, n_L: np.ndarray) -> RigidTransform:
    """Pose of a cell disc in its link: origin on the skin, z along the outward normal, the disc
    lifted by half its thickness so it lies on the skin."""
    R = RotationMatrix.MakeFromOneVector(n_L, 2)
    return RigidTransform(R, p_L + 0.5 * _CELL_THICKNESS * np.asarray(n_L))


class MeshcatRecorder:
    """Records a run into a Meshcat animation and writes it as a self-contained HTML file.

    scene, scene_params: as for models.scenes.make_scene (e.g. "knee-contact", {}).
    meshcat: an existing Meshcat to draw into (default: a new one). Recorded frames are not
        sent live to connected browsers (only into the animation).
    frame_period: animation frame period [s] of sim time used by maybe_add_frame (1/30 s).
    force_scale: arrow length per newton [m/N] (1 mm/N).
    max_cell_force: cell force [N] drawn fully red.
    sheets: tactile sheets to draw (default: every sheet of TACTILE_SHEETS).
    focus_W: point the camera looks at (the contact limb's contact, e.g.), None: the pelvis.
    live: draw each frame into the Meshcat as it comes (a live view, run --meshcat) instead
        of recording an animation (no save_html then).
    """

    def __init__(
        self,
        scene: str = "flat",
        scene_params: dict | None = None,
        *,
        meshcat: Meshcat | None = None,
        frame_period: float = 1.0 / 30.0,
        force_scale: float = 0.0015,
        max_cell_force: float = MAX_CELL_FORCE,
        sheets: dict[str, TactileSheet] | None = None,
        focus_W: np.ndarray | None = None,
        live: bool = False,
    ) -> None:
        if not 1e-3 <= frame_period <= 1.0:
            raise ConfigError(f"frame_period = {frame_period}: allowed range [0.001, 1] s")
        if not force_scale > 0.0 or not max_cell_force > 0.0:
            raise ConfigError("force_scale [m/N] and max_cell_force [N] must be > 0")
        self.frame_period = frame_period
        self.live = live
        self.force_scale = force_scale
        self.max_cell_force = max_cell_force
        self.sheets = dict(TACTILE_SHEETS if sheets is None else sheets)
        self.meshcat = meshcat if meshcat is not None else Meshcat()
        model = drake_model.build_plant(scene, scene_params=scene_params)
        self._plant, self._robot, self._scene = model.plant, model.robot, model.scene
        params = MeshcatVisualizerParams(role=Role.kIllustration, prefix="robot")
        MeshcatVisualizer.AddToBuilder(model.builder, model.scene_graph, self.meshcat, params)
        self._diagram = model.builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._plant_context = self._plant.GetMyContextFromRoot(self._context)
        self._sheet_bodies = {
            name: self._plant.GetBodyByName(sheet.link, self._robot)
            for name, sheet in self.sheets.items()
        }
        self._diagram.ForcedPublish(self._context)  # the initial pose, outside the animation
        self.meshcat.SetCameraPose(*camera_pose(focus_W))
        self._add_cells()
        self._arrows: set[str] = set()
        self._cell_level: dict[str, np.ndarray] = {}
        self._arrow_visible: dict[str, bool] = {}
        # (sheet, kind) -> (rounded polygon, meshcat path) of the loop shown now; counters.
        self._region_shown: dict[tuple[str, str], tuple[tuple, str]] = {}
        self._region_count: dict[tuple[str, str], int] = {}
        self._last_time: float | None = None
        self._next_time = -np.inf
        self.num_frames = 0
        if not live:
            self.meshcat.StartRecording(frames_per_second=1.0 / frame_period,
                                        set_visualizations_while_recording=False)  # fmt: skip

    # ---- scene set-up -------------------------------------------------------------------------

    def _add_cells(self) -> None:
        for name, sheet in self.sheets.items():
            radius = 0.4 * sheet.pitch
            rgba = Rgba(*force_color(0.0, self.max_cell_force))
            for i, (p_L, n_L) in enumerate(
                zip(sheet.cell_positions_L(), sheet.cell_normals_L(), strict=True)
            ):
                path = f"tactile/{name}/c{i}"
                self.meshcat.SetObject(path, Cylinder(radius, _CELL_THICKNESS), rgba)
                self.meshcat.SetTransform(path, _X_LCell(p_L, n_L))
            self.meshcat.SetTransform(f"tactile/{name}", self._X_WL(name))

    def _add_arrow(self, limb: str, t: float) -> None:
        """An arrow along +z of /forces/<limb> (shaft of unit length scaled along z, head at
        its end), hidden outside the animation and before its first frame t [s]."""
        base = f"forces/{limb}"
        self.meshcat.SetObject(f"{base}/shaft/geometry", Cylinder(_ARROW_RADIUS, 1.0),
                               _ARROW_RGBA)
        self.meshcat.SetTransform(f"{base}/shaft/geometry", RigidTransform([0.0, 0.0, 0.5]))
        self.meshcat.SetObject(f"{base}/head", MeshcatCone(_ARROW_HEAD, 2.5 * _ARROW_RADIUS,
                                                           2.5 * _ARROW_RADIUS), _ARROW_RGBA)
        self.meshcat.SetProperty(base, "visible", False)
        if t > 0.0:
            self.meshcat.SetProperty(base, "visible", False, 0.0)
            self.meshcat.SetProperty(base, "visible", False, self._last_time or 0.0)
        self.meshcat.SetProperty(base, "visible", True, t)
        self._arrows.add(limb)
        self._arrow_visible[limb] = True

    def _X_WL(self, sheet: str) -> RigidTransform:
        return self._plant.EvalBodyPoseInWorld(self._plant_context, self._sheet_bodies[sheet])

    # ---- frames -------------------------------------------------------------------------------

    def maybe_add_frame(self, t: float, q_pin: np.ndarray, tactile_forces: dict | None = None,
                        contact_forces: dict | None = None, **kwargs) -> bool:  # fmt: skip
        """add_frame() if at least one frame period has passed since the last frame; returns
        whether a frame was added. Call it every control tick."""
        if not self.due(t):
            return False
        self.add_frame(t, q_pin, tactile_forces, contact_forces, **kwargs)
        return True

    def due(self, t: float) -> bool:
        """Whether a frame at sim time t [s] is due (one frame period since the last)."""
        return t >= self._next_time - 1e-9

    def add_frame(
        self,
        t: float,
        q_pin: np.ndarray,
        tactile_forces: dict[str, np.ndarray] | None = None,
        contact_forces: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
        *,
        scene_positions: np.ndarray | None = None,
        regions: dict[str, tuple[np.ndarray, np.ndarray, bool]] | None = None,
    ) -> None:
        """Record one frame at sim time t [s] (rounded to the frame grid).

        q_pin: (39,) Pinocchio configuration. tactile_forces: sheet -> (n_cells,) calibrated
        cell forces [N] (missing sheets are drawn with no force). contact_forces: limb ->
        (p_W (3,), f_W (3,)): application point [m] and force on the robot [N] in the world.
        scene_positions: Drake positions of the scene's joints (hinged boards), if any.
        regions: sheet (limb) -> (planned (4, 2), used (4, 2), in contact): contact polygons
        (x, y) in the limb's contact frame [m] (the log's region_planned_<L> and region_<L>);
        drawn while in contact.
        """
        q_pin = np.asarray(q_pin, dtype=float)
        if q_pin.shape != (39,):
            raise SensorError(f"add_frame: q_pin has shape {q_pin.shape}, expected (39,)")
        t_frame = round(t / self.frame_period) * self.frame_period
        if self._last_time is not None and t_frame <= self._last_time:
            return  # same frame as the previous one
        self._plant.SetPositions(
            self._plant_context, self._robot, conventions.pin_to_drake_q(q_pin)
        )
        if scene_positions is not None:
            self._plant.SetPositions(self._plant_context, self._scene, np.asarray(scene_positions))
        self._context.SetTime(t_frame)
        self._diagram.ForcedPublish(self._context)
        for name in self.sheets:
            self.meshcat.SetTransform(f"tactile/{name}", self._X_WL(name), t_frame)
            self._set_cell_colors(name, (tactile_forces or {}).get(name), t_frame)
        self._set_arrows(contact_forces or {}, t_frame)
        for name in self.sheets:
            planned, used, active = (regions or {}).get(name, (None, None, False))
            self._set_region(name, "planned", planned if active else None, t_frame)
            self._set_region(name, "used", used if active else None, t_frame)
        self._last_time = t_frame
        self._next_time = t_frame + self.frame_period
        self.num_frames += 1

    def _set_cell_colors(self, sheet: str, forces: np.ndarray | None, t: float) -> None:
        n = self.sheets[sheet].num_cells
        f = np.zeros(n) if forces is None else np.nan_to_num(np.asarray(forces, dtype=float))
        if f.shape != (n,):
            raise SensorError(
                f"add_frame: tactile_forces[{sheet!r}] has shape {f.shape}, expected ({n},)"
            )
        level = np.round(np.clip(f / self.max_cell_force, 0.0, 1.0) * (COLOR_LEVELS - 1)).astype(
            int
        )
        previous = self._cell_level.get(sheet)
        changed = np.arange(n) if previous is None else np.flatnonzero(level != previous)
        for i in changed:
            if self.live:  # Meshcat's "color" property: live, not animatable
                rgba = force_color(level[i] / (COLOR_LEVELS - 1) * self.max_cell_force,
                                   self.max_cell_force)
                self.meshcat.SetProperty(f"tactile/{sheet}/c{i}", "color", list(rgba))
                continue
            path = f"tactile/{sheet}/c{i}/<object>"
            if previous is not None:  # hold the old colour until the previous frame
                self._key_color(path, previous[i], self._last_time)
            self._key_color(path, level[i], t)
        self._cell_level[sheet] = level

    def _key_color(self, path: str, level: int, t: float) -> None:
        rgba = force_color(level / (COLOR_LEVELS - 1) * self.max_cell_force, self.max_cell_force)
        self.meshcat.SetProperty(path, "material.color", list(rgba), max(t, 0.0))

    def _set_arrows(self, contact_forces: dict, t: float) -> None:
        for limb in sorted(set(contact_forces) | self._arrows):
            p_W, f_W = contact_forces.get(limb, (np.zeros(3), np.zeros(3)))
            f_W = np.nan_to_num(np.asarray(f_W, dtype=float))
            magnitude = float(np.linalg.norm(f_W))
            visible = magnitude >= _MIN_ARROW_FORCE and np.all(np.isfinite(p_W))
            if limb not in self._arrows:
                if not visible:
                    continue
                self._add_arrow(limb, t)
            base = f"forces/{limb}"
            if visible != self._arrow_visible[limb]:
                self.meshcat.SetProperty(base, "visible", visible, t)
                self._arrow_visible[limb] = visible
            if not visible:
                continue
            # Arrow from the application point along the force, shaft + head = |f| force_scale
            # (at most _ARROW_MAX).
            shaft = max(min(magnitude * self.force_scale, _ARROW_MAX) - _ARROW_HEAD, 1e-3)
            R_WA = RotationMatrix.MakeFromOneVector(f_W, 2)
            self.meshcat.SetTransform(base, RigidTransform(R_WA, np.asarray(p_W, dtype=float)), t)
            self.meshcat.SetProperty(f"{base}/shaft", "scale", [1.0, 1.0, shaft], t)
            X_AH = RigidTransform(
                RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, shaft + _ARROW_HEAD]
            )
            self.meshcat.SetTransform(f"{base}/head", X_AH, t)

    def _set_region(self, sheet: str, kind: str, polygon, t: float) -> None:
        key = None
        if polygon is not None:
            polygon = np.asarray(polygon, dtype=float)
            if polygon.ndim != 2 or polygon.shape[1] != 2 or len(polygon) < 3:
                raise SensorError(f"add_frame: regions[{sheet!r}] {kind} polygon has shape "
                                  f"{polygon.shape}, expected (n >= 3, 2)")
            if np.all(np.isfinite(polygon)):
                key = tuple(np.round(polygon / _REGION_RESOLUTION).astype(int).ravel())
        shown = self._region_shown.get((sheet, kind))
        if (shown[0] if shown else None) == key:
            return
        if shown is not None:  # visible up to the previous frame, hidden from t
            self.meshcat.SetProperty(shown[1], "visible", True, self._last_time or 0.0)
            self.meshcat.SetProperty(shown[1], "visible", False, t)
            del self._region_shown[(sheet, kind)]
        if key is None:
            return
        k = self._region_count.get((sheet, kind), 0)
        self._region_count[(sheet, kind)] = k + 1
        path = f"tactile/{sheet}/region_{kind}/{k}"
        loop = np.vstack([polygon, polygon[:1]])
        vertices_S = np.column_stack([loop, np.full(len(loop), _REGION_LIFT[kind])])
        X_LS = np.asarray(self.sheets[sheet].X_LS)
        vertices_L = X_LS[:3, :3] @ vertices_S.T + X_LS[:3, 3:4]
        self.meshcat.SetLine(path, vertices_L, 3.0, _REGION_RGBA[kind])
        self.meshcat.SetProperty(path, "visible", False)
        if t > 0.0:
            self.meshcat.SetProperty(path, "visible", False, 0.0)
            if self._last_time is not None:
                self.meshcat.SetProperty(path, "visible", False, self._last_time)
        self.meshcat.SetProperty(path, "visible", True, t)
        self._region_shown[(sheet, kind)] = (key, path)

    # ---- output -------------------------------------------------------------------------------

    def save_html(self, path: str | Path) -> Path:
        """Publish the animation and write the self-contained HTML file; returns the path.
        Recording continues afterwards (a later save includes later frames)."""
        if self.live:
            raise ConfigError("save_html: a live MeshcatRecorder records no animation")
        path = Path(path)
        self.meshcat.StopRecording()
        self.meshcat.PublishRecording()
        html = _with_legend(self.meshcat.StaticHtml(), self.max_cell_force, self.force_scale)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(html, encoding="utf-8")
        tmp.replace(path)
        self.meshcat.StartRecording(frames_per_second=1.0 / self.frame_period,
                                    set_visualizations_while_recording=False)  # fmt: skip
        return path


def camera_pose(focus_W: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, target) [m] in W: the default view, or one framing focus_W."""
    if focus_W is None:
        return _CAMERA_POSITION_W, _CAMERA_TARGET_W
    focus = np.asarray(focus_W, dtype=float)
    side = 1.0 if focus[1] >= 0.0 else -1.0
    return focus + _CAMERA_OFFSET_FOCUS * np.array([1.0, side, 1.0]), focus


def legend_html(max_cell_force: float, force_scale: float) -> str:
    """A fixed overlay: the cell colour scale, the arrow scale and the region lines."""

    def css(force: float) -> str:
        r, g, b, _ = (255 * force_color(force, max_cell_force)).astype(int)
        return f"rgb({r},{g},{b})"

    stops = ", ".join(css(max_cell_force * k / 4) for k in range(5))
    return (
        '<div id="mcc-legend" style="position:fixed;left:8px;bottom:8px;z-index:10;'
        "background:rgba(255,255,255,0.85);padding:6px 8px;font:12px sans-serif;"
        'border-radius:4px;color:#222">'
        "<div>tactile cell force</div>"
        f'<div style="width:160px;height:10px;background:linear-gradient(to right, {stops})">'
        "</div>"
        f'<div style="display:flex;justify-content:space-between;width:160px"><span>0 N</span>'
        f"<span>{max_cell_force / 2:g} N</span><span>&ge; {max_cell_force:g} N</span></div>"
        f'<div style="margin-top:4px"><span style="color:rgb(26,77,255)">&#9632;</span> contact '
        f"force on the robot: 10 cm = {0.1 / force_scale:.0f} N</div>"
        "<div>region: <b>white</b> planned, <b style=\"color:#d0a\">magenta</b> used</div>"
        "</div>")


def _with_legend(html: str, max_cell_force: float, force_scale: float) -> str:
    at = html.rfind("</body>")
    legend = legend_html(max_cell_force, force_scale)
    return html + legend if at < 0 else html[:at] + legend + html[at:]


def demo_recording(duration: float = 1.0, scene: str = "knee-contact", dt: float = 0.005,
                   **kwargs) -> MeshcatRecorder:  # fmt: skip
    """A recorder filled with a synthetic motion (for tests and as a usage example): the initial
    posture with the left leg raised towards the block and the right arm swinging, the cells
    of every sheet pressed in a moving pattern, foot and knee forces. Called every dt [s]."""
    from mcc_drake.models import jvrc1

    recorder = MeshcatRecorder(scene, {}, **kwargs)
    q0 = jvrc1.initial_configuration()
    joint = {name: 7 + i for i, name in enumerate(jvrc1.JOINT_NAMES)}
    for k in range(int(round(duration / dt))):
        t = k * dt
        s, lift = np.sin(2 * np.pi * t), 0.5 * (1 - np.cos(np.pi * t))
        q = q0.copy()
        q[joint["L_HIP_P"]] -= 0.8 * lift
        q[joint["L_KNEE"]] += 1.0 * lift
        q[joint["R_SHOULDER_P"]] += 0.5 * s
        tactile = {
            name: np.clip(
                recorder.max_cell_force * np.sin(np.arange(sheet.num_cells) + 6 * t), 0, None
            )
            for name, sheet in recorder.sheets.items()
        }
        forces = {
            "right_foot": (np.array([0.0, -0.096, 0.0]), np.array([0.0, 0.0, 400.0 + 100.0 * s])),
            "left_knee": (np.array([0.32, 0.096, 0.35]), np.array([0.0, 0.0, 150.0 * max(s, 0.0)])),
        }
        recorder.maybe_add_frame(t, q, tactile, forces)
    return recorder
