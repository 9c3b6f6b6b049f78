"""Many rays against one MuJoCo plane or box geom in one compiled call (the tactile footprint).

`mujoco.mju_rayGeom` casts one ray per Python call; a tactile sheet casts one per cell and
environment geom (~30 x 2 per sheet in contact), so the call overhead dominated. These
kernels give the same distances for the two primitive types of the scenes (plane: the floor;
box: blocks, walls, boards), with MuJoCo's conventions (engine_ray.c):
- the ray is p + x v, x >= 0 (v need not be unit); -1 when nothing is hit;
- plane: hit only from its front side (v . z_G < 0), within the rendered half sizes when
  they are > 0 (an infinite plane otherwise);
- box: the nearest face crossing with x >= 0 (from inside the box: the exit).
Other geom types are cast by MuJoCo (`mcc_drake.sim.mujoco_tactile.ray_overlaps`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

PLANE, BOX = 0, 6  # mujoco.mjtGeom.mjGEOM_PLANE, mjGEOM_BOX
_MINVAL = 1e-15  # mjMINVAL


@njit(cache=True, error_model="numpy")
def _to_local(pos, mat, pnt, vec):
    """Ray start and direction in the geom frame (mat: geom_xmat row-major, world = R local)."""
    lp = np.empty(3)
    lv = np.empty(3)
    for i in range(3):
        lp[i] = (mat[i] * (pnt[0] - pos[0]) + mat[3 + i] * (pnt[1] - pos[1])
                 + mat[6 + i] * (pnt[2] - pos[2]))
        lv[i] = mat[i] * vec[0] + mat[3 + i] * vec[1] + mat[6 + i] * vec[2]
    return lp, lv


@njit(cache=True, error_model="numpy")
def _ray_plane(size, lp, lv) -> float:
    if lv[2] > -_MINVAL:
        return -1.0
    x = -lp[2] / lv[2]
    if x < 0.0:
        return -1.0
    p0, p1 = lp[0] + x * lv[0], lp[1] + x * lv[1]
    if (size[0] <= 0.0 or abs(p0) <= size[0]) and (size[1] <= 0.0 or abs(p1) <= size[1]):
        return x
    return -1.0


@njit(cache=True, error_model="numpy")
def _ray_box(size, lp, lv) -> float:
    best = -1.0
    for i in range(3):
        if abs(lv[i]) <= _MINVAL:
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        for side in (-1.0, 1.0):
            x = (side * size[i] - lp[i]) / lv[i]
            if x < 0.0:
                continue
            if abs(lp[j] + x * lv[j]) <= size[j] and abs(lp[k] + x * lv[k]) <= size[k]:
                if best < 0.0 or x < best:
                    best = x
    return best


@njit(cache=True, error_model="numpy")
def ray_distances(geom_type, pos, mat, size, starts, directions, out) -> None:
    """out (n,) = mju_rayGeom distance of each ray (starts, directions (n, 3)) to one plane or
    box geom (pos (3,), mat (9,) geom_xmat, size (3,) half sizes), -1 where it misses."""
    for s in range(starts.shape[0]):
        lp, lv = _to_local(pos, mat, starts[s], directions[s])
        out[s] = _ray_plane(size, lp, lv) if geom_type == PLANE else _ray_box(size, lp, lv)


def warm_up() -> None:
    """Compile (or load from numba's cache) ray_distances with the argument types of
    `mcc_drake.sim.mujoco_tactile.ray_overlaps` (int geom type; rows of MjData / MjModel
    arrays; C float64 arrays), so that no compile happens in a real-time run."""
    starts, directions = np.zeros((1, 3)), np.array([[0.0, 0.0, -1.0]])
    out = np.empty(1)
    for geom_type in (PLANE, BOX):
        ray_distances(geom_type, np.zeros(3), np.eye(3).ravel(), np.ones(3), starts,
                      directions, out)
