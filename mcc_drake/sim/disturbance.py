"""Timed external forces ("pushes") on robot or scene bodies, shared by every physics backend.

The specification (`ExternalForce`) and the schedule logic (`active_wrenches`) are engine
neutral: they produce, for a simulation time t, the wrench to apply on each body, about the
body origin, in the world frame. A small adapter per engine writes those wrenches:
`MujocoDisturbances` fills `MjData.xfrc_applied` (a Drake adapter will use
`ExternallyAppliedSpatialForce`).

Time window: a force is active for start <= t < start + duration (half-open), so a
duration that is a multiple of the physics step gives exactly duration / step steps and the
momentum change is exactly force_W * duration.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from mcc_drake.control.so3 import cross
from mcc_drake.errors import ConfigError

# Tolerance on the window bounds [s], so that t = k * dt lands on the right side of a bound
# that is itself a multiple of dt despite floating-point accumulation of time.
_TIME_EPS = 1e-9


@dataclass
class ExternalForce:
    """A constant force applied to one body during a time window.

    The force acts at a point fixed in the body; its moment about the body origin is
    (R_WB p_B) x f_W.
    """

    # Name of the body the force acts on (engine body / link name, e.g. "PELVIS_S").
    body: str = "PELVIS_S"
    # Start of the window [s] (simulation time).
    start: float = 0.0
    # Length of the window [s]; the force acts for start <= t < start + duration.
    duration: float = 1.0
    # Force in the world frame [N], (3,).
    force_W: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    # Application point in the body frame [m], (3,); the body origin by default.
    point_B: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def __post_init__(self) -> None:
        if not self.body:
            raise ConfigError("ExternalForce.body must name a body (got an empty string)")
        for name in ("start", "duration"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ConfigError(f"ExternalForce.{name} must be finite and >= 0 (got {value})")
        for name in ("force_W", "point_B"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ConfigError(f"ExternalForce.{name} must be 3 finite numbers (got {value})")

    @property
    def end(self) -> float:
        """End of the window [s] (exclusive)."""
        return self.start + self.duration

    def is_active(self, t: float) -> bool:
        """True when the force acts at simulation time t [s]."""
        return self.start - _TIME_EPS <= t < self.end - _TIME_EPS


def active_wrenches(
    forces: Sequence[ExternalForce],
    t: float,
    body_pose: Callable[[str], tuple[np.ndarray, np.ndarray]],
) -> dict[str, np.ndarray]:
    """Sum of the active forces per body at time t, as F_Bo_W = [moment about Bo; force] (6,).

    body_pose(name) -> (R_WB (3,3), p_WB (3,)) gives the current pose of a body; only the
    rotation is needed (the moment of an offset point is about the body origin Bo).
    """
    wrenches: dict[str, np.ndarray] = {}
    for push in forces:
        if not push.is_active(t):
            continue
        R_WB, _ = body_pose(push.body)
        f_W = np.asarray(push.force_W, dtype=float)
        p_BoP_W = R_WB @ np.asarray(push.point_B, dtype=float)
        F_Bo_W = np.concatenate([cross(p_BoP_W, f_W), f_W])
        wrenches[push.body] = wrenches.get(push.body, np.zeros(6)) + F_Bo_W
    return wrenches


class MujocoDisturbances:
    """Writes the active ExternalForce list into MjData.xfrc_applied before each physics step.

    xfrc_applied[b] = [force (3), torque (3)] in world coordinates with the force applied at
    the body's centre of mass (xipos), so the moment about the body origin from
    active_wrenches is shifted to the CoM: M_Bcm = M_Bo + (p_WBo - p_WBcm) x f.
    Only the rows this object owns are written, so other users of xfrc_applied (e.g. an
    interactive viewer perturbation) are left alone when no push is active.
    """

    def __init__(self, model, forces: Sequence[ExternalForce]):
        import mujoco

        self._forces = list(forces)
        self._body_ids: dict[str, int] = {}
        for push in self._forces:
            body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, push.body)
            if body_id < 0:
                names = [model.body(i).name for i in range(model.nbody)]
                raise ConfigError(
                    f"ExternalForce.body '{push.body}' is not a body of the MuJoCo model "
                    f"(bodies: {', '.join(n for n in names if n)})"
                )
            self._body_ids[push.body] = body_id
        self._rows = sorted(set(self._body_ids.values()))

    @property
    def forces(self) -> list[ExternalForce]:
        return list(self._forces)

    @property
    def empty(self) -> bool:
        """True when there is no force to apply (apply is a no-op)."""
        return not self._rows

    def apply(self, data) -> None:
        """Set xfrc_applied for the owned bodies from the forces active at data.time."""
        if not self._rows:
            return
        data.xfrc_applied[self._rows] = 0.0

        def body_pose(name: str) -> tuple[np.ndarray, np.ndarray]:
            body_id = self._body_ids[name]
            return data.xmat[body_id].reshape(3, 3), data.xpos[body_id]

        for name, F_Bo_W in active_wrenches(self._forces, data.time, body_pose).items():
            body_id = self._body_ids[name]
            f_W = F_Bo_W[3:]
            p_BcmBo_W = data.xpos[body_id] - data.xipos[body_id]
            data.xfrc_applied[body_id, :3] = f_W
            data.xfrc_applied[body_id, 3:] = F_Bo_W[:3] + cross(p_BcmBo_W, f_W)
