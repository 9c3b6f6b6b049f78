"""The run log: one `log.npz` per run (numpy's `np.savez_compressed`), readable with `np.load`.

Every array has the sample index first: T samples at the control period (5 ms). Frames and
units follow docs/INTERFACES.md (SI, world frame W z up, wrenches [moment (3); force (3)]).

Robot-level keys (always present):

    key               shape          meaning
    t                 (T,)           time [s]
    base_position     (T, 3)         p_WB of the pelvis, ground truth [m]
    base_rpy          (T, 3)         roll, pitch, yaw of the pelvis in W, ground truth [rad]
    com_true          (T, 3)         centre of mass, ground truth [m]
    com_desired       (T, 3)         c^d of the centroidal planner [m]
    com_estimated     (T, 3)         c of the state estimator [m]
    q                 (T, 39)        Pinocchio configuration [p, quat xyzw, joints] of the
                                     simulated robot (for replay)
    joint_command     (T, 32)        joint position command [rad], JOINT_NAMES order
    feet_zmp          (T, 2)         feet-only ZMP (x, y) in W [m]; NaN when undefined
    foot_active       (T, 2) bool    [left, right] foot in planned contact
    foot_support_W    (T, 2, 4, 2)   sole corners (x, y) in W [m] per foot [left, right]
    push_force_W      (T, 3)         external push applied to the base, in W [N]
    limbs             (L,) str       the contact limbs logged below (names of LIMB_FRAMES)

Per contact limb `<L>` in `limbs` (C = the limb's contact frame of jvrc1.LIMB_FRAMES, z out of
the skin: a pressing normal force has a NEGATIVE z component):

    wrench_measured_<L>   (T, 6)       measured contact wrench on the robot in C, about C's
                                       origin [N m, N]
    wrench_desired_<L>    (T, 6)       desired contact wrench (distribution QP), same frame
    cop_<L>               (T, 2)       measured CoP (x, y) in C [m]; NaN when not in contact
    region_<L>            (T, 4, 2)    contact polygon used by the controller, (x, y) in C [m]
    region_planned_<L>    (T, 4, 2)    planned contact polygon, (x, y) in C [m]
    active_<L>            (T,) bool    limb in contact in the plan

Per tactile sheet `<S>` of tactile_layout.TACTILE_SHEETS (optional):

    tactile_<S>           (T, n_cells) calibrated cell forces [N], the sheet's cell order
                                       (masked, filled and tared as the controller uses them
                                       for the sheets of contact limbs)

Per tactile contact limb `<L>` (optional, systems/contact_region_update.py, sheet_health.py):

    region_confidence_<L> (T,)         confidence of the contact region estimate [0, 1]
    region_replaced_<L>   (T,)         1 when the polygon in use is not the planned one
    sheet_health_<L>      (T, 8)       [trust 0..1, degraded 0/1, time degraded [s] (NaN:
                                       never), reason (control/sheet_health.py REASONS),
                                       filtered sheet normal force [N], filtered balance
                                       estimate of it [N], filtered CoP disagreement sheet
                                       vs balance [m] (NaN: not checked), its tolerance [m]]

Further keys may be added by a run; readers ignore keys they do not know.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from mcc_drake.errors import MccError

#: Required robot-level keys and the shape of one sample (None: any length).
ROBOT_KEYS: dict[str, tuple] = {
    "t": (),
    "base_position": (3,),
    "base_rpy": (3,),
    "com_true": (3,),
    "com_desired": (3,),
    "com_estimated": (3,),
    "q": (39,),
    "joint_command": (32,),
    "feet_zmp": (2,),
    "foot_active": (2,),
    "foot_support_W": (2, 4, 2),
    "push_force_W": (3,),
}

#: Required per-limb key prefixes and the shape of one sample.
LIMB_KEYS: dict[str, tuple] = {
    "wrench_measured_": (6,),
    "wrench_desired_": (6,),
    "cop_": (2,),
    "region_": (4, 2),
    "region_planned_": (4, 2),
    "active_": (),
}

TACTILE_PREFIX = "tactile_"


class LogFormatError(MccError):
    """A run log misses a required key or has a wrongly shaped array."""


def limb_key(prefix: str, limb: str) -> str:
    """The key of a per-limb signal, e.g. limb_key("cop_", "left_knee") -> "cop_left_knee"."""
    return prefix + limb


def required_keys(limbs) -> dict[str, tuple]:
    """Every required key of a log with these contact limbs -> per-sample shape."""
    keys = dict(ROBOT_KEYS)
    for limb in limbs:
        for prefix, shape in LIMB_KEYS.items():
            keys[limb_key(prefix, limb)] = shape
    return keys


def validate_log(log) -> None:
    """Raise LogFormatError naming the first missing key or wrongly shaped array."""
    if "limbs" not in log:
        raise LogFormatError("run log: missing required key 'limbs' (string array of limbs)")
    limbs = [str(x) for x in np.asarray(log["limbs"]).ravel()]
    if "t" not in log:
        raise LogFormatError("run log: missing required key 't'")
    T = np.asarray(log["t"]).shape[0]
    for key, shape in required_keys(limbs).items():
        if key not in log:
            raise LogFormatError(f"run log: missing required key {key!r}")
        got = np.asarray(log[key]).shape
        if got != (T, *shape):
            raise LogFormatError(f"run log: key {key!r} has shape {got}, expected {(T, *shape)}")


def save_log(path: str | Path, log: dict) -> Path:
    """Validate `log` and write it compressed to `path` atomically (temporary file in the same
    folder, then os.replace), so a reader never sees a half-written file. Returns the path."""
    validate_log(log)
    path = Path(path)
    arrays = {k: np.asarray(v) for k, v in log.items()}
    arrays["limbs"] = np.asarray([str(x) for x in np.asarray(log["limbs"]).ravel()], dtype=str)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    os.chmod(tmp, 0o644)  # mkstemp makes it private; results are for sharing
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read a run log into a dict of arrays and check its required keys (LogFormatError)."""
    with np.load(Path(path), allow_pickle=False) as data:
        log = {k: data[k] for k in data.files}
    validate_log(log)
    return log


def limbs_of(log) -> list[str]:
    """The contact limbs of a log, as plain strings."""
    return [str(x) for x in np.asarray(log.get("limbs", [])).ravel()]


def tactile_sheets_of(log) -> list[str]:
    """The tactile sheets logged (names after the `tactile_` prefix)."""
    return sorted(k[len(TACTILE_PREFIX) :] for k in log if k.startswith(TACTILE_PREFIX))


def synthetic_log(
    duration: float = 2.0, dt: float = 0.005, limbs=("left_knee",), sheets=()
) -> dict:
    """A log of the right format with smooth made-up signals (for tests and examples): the
    knee contact starts at 1/4 of the run, a 50 N push acts over the middle fifth."""
    t = np.arange(0.0, duration, dt)
    T = len(t)
    s = np.sin(2 * np.pi * 0.5 * t)
    q = np.zeros((T, 39))
    q[:, 2], q[:, 6] = 0.8, 1.0
    corners = np.array([[0.157, 0.05], [0.157, -0.05], [-0.095, -0.05], [-0.095, 0.05]])
    support = np.stack([corners + [0.0, 0.096], corners - [0.0, 0.096]], axis=0)
    push = np.zeros((T, 3))
    push[(t > 0.4 * duration) & (t < 0.6 * duration), 0] = 50.0
    double = t < 0.25 * duration
    zmp = np.column_stack([0.03 * s, np.where(double, 0.05 * s, -0.096 + 0.03 * s)])
    zmp[: T // 10] = np.nan
    log = {
        "t": t,
        "base_position": np.column_stack([0.01 * s, 0 * t, 0.8 + 0 * t]),
        "base_rpy": np.column_stack([0 * t, 0.05 * s, 0 * t]),
        "com_true": np.column_stack([0.02 * s, 0.01 * s, 0.78 + 0 * t]),
        "com_desired": np.column_stack([0.02 * s, 0 * t, 0.78 + 0 * t]),
        "com_estimated": np.column_stack([0.021 * s, 0.01 * s, 0.78 + 0 * t]),
        "q": q,
        "joint_command": np.zeros((T, 32)),
        "feet_zmp": zmp,
        "foot_active": np.column_stack([double, np.ones(T, bool)]),
        "foot_support_W": np.broadcast_to(support, (T, 2, 4, 2)).copy(),
        "push_force_W": push,
        "limbs": np.asarray(list(limbs), dtype=str),
    }
    box = np.array([[0.03, 0.03], [0.03, -0.03], [-0.03, -0.03], [-0.03, 0.03]])
    active = ~double
    for limb in limbs:
        w = np.zeros((T, 6))
        w[:, 5] = np.where(active, -150.0 - 20.0 * s, 0.0)
        cop = np.column_stack([0.02 * s, 0.01 * np.cos(t)])
        cop[~active] = np.nan
        log |= {
            limb_key("wrench_measured_", limb): w,
            limb_key("wrench_desired_", limb): w * 1.05,
            limb_key("cop_", limb): cop,
            limb_key("region_", limb): np.broadcast_to(box, (T, 4, 2)).copy(),
            limb_key("region_planned_", limb): np.broadcast_to(1.2 * box, (T, 4, 2)).copy(),
            limb_key("active_", limb): active,
        }
    for name, n in dict(sheets).items():
        log[TACTILE_PREFIX + name] = np.outer(np.where(active, 4.0, 0.0), np.ones(n))
    return log
