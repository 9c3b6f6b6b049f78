"""The simulated sheets' cell forces (MujocoTactile.cell_forces) in one compiled call per tick.

The specification is `mujoco_tactile.sheet_forces` (numpy, per sheet: footprint rays, the
link's covered contacts, the affine or penetration pressure) with `affine_pressure`; the
tests compare them. `all_sheet_forces` runs it for every sheet whose link touches the
environment, on the contact snapshot's arrays and MjData's / MjModel's geom arrays, with the
ray kernels of `mujoco_rays`. A sheet touching an environment geom that is neither a plane
nor a box (MuJoCo casts those rays) goes back to the numpy specification (status NUMPY).
No fastmath: the results equal the specification's to rounding.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mcc_drake.sim import mujoco_rays

DONE, NUMPY = 0, 1  # status of a sheet: computed here (or no contact) / use the numpy path


@njit(cache=True, error_model="numpy")
def affine_pressure_kernel(u, cop_u0, cop_u1, total, p):
    """`mujoco_tactile.affine_pressure(u, [cop_u0, cop_u1], total)` into p (n,)."""
    n = u.shape[0]
    idx = np.arange(n)
    m = n
    p[:] = 0.0
    pa = np.empty(n)
    for _ in range(n):
        m0 = 0.0
        m1 = 0.0
        for i in range(m):
            m0 += u[idx[i], 0]
            m1 += u[idx[i], 1]
        m0 /= m
        m1 /= m
        a = 0.0
        b = 0.0
        d = 0.0
        for i in range(m):
            d0, d1 = u[idx[i], 0] - m0, u[idx[i], 1] - m1
            a += d0 * d0
            b += d0 * d1
            d += d1 * d1
        det = a * d - b * b
        if det > 1e-9 * (a + d) ** 2:  # mujoco_tactile._pinv_2x2
            i00, i01, i10, i11 = d / det, -b / det, -b / det, a / det
        else:  # cells on one line
            P = np.linalg.pinv(np.array([[a, b], [b, d]]))
            i00, i01, i10, i11 = P[0, 0], P[0, 1], P[1, 0], P[1, 1]
        r0, r1 = total * (cop_u0 - m0), total * (cop_u1 - m1)
        g0 = i00 * r0 + i01 * r1
        g1 = i10 * r0 + i11 * r1
        lowest = np.inf
        for i in range(m):
            pa[i] = total / m + ((u[idx[i], 0] - m0) * g0 + (u[idx[i], 1] - m1) * g1)
            lowest = min(lowest, pa[i])
        if m <= 1 or lowest >= 0.0:
            for i in range(m):
                p[idx[i]] = max(pa[i], 0.0)
            break
        kept = 0
        best = 0
        for i in range(m):
            if pa[i] > pa[best]:
                best = i
            if pa[i] > 0.0:
                idx[kept] = idx[i]
                kept += 1
        if kept == 0:
            idx[0] = idx[best]
            kept = 1
        m = kept
    s = 0.0
    for i in range(n):
        s += p[i]
    if s > 0.0:
        for i in range(n):
            p[i] = p[i] * (total / s)


@njit(cache=True, error_model="numpy")
def _sheet(link, p_L, n_L, xpos, xmat, body1, body2, geom1, geom2, pc_W, F_2_W, robot,
           geom_type, geom_xpos, geom_xmat, geom_size, depth, skin, margin, affine, out):
    """One sheet into out (n,) (zeros when no covered contact); the status."""
    n = p_L.shape[0]
    k = body1.shape[0]
    out[:] = 0.0
    R = xmat[link]
    p_W = np.empty((n, 3))
    n_W = np.empty((n, 3))
    for c in range(n):
        for r in range(3):
            p_W[c, r] = (p_L[c, 0] * R[3 * r] + p_L[c, 1] * R[3 * r + 1]
                         + p_L[c, 2] * R[3 * r + 2]) + xpos[link, r]
            n_W[c, r] = n_L[c, 0] * R[3 * r] + n_L[c, 1] * R[3 * r + 1] + n_L[c, 2] * R[3 * r + 2]
    # The link's contacts with the environment that lie under the sheet (contact order).
    sel = np.empty(k, np.int64)
    sign = np.empty(k)
    env = np.empty(k, np.int64)
    kc = 0
    for i in range(k):
        on2 = body2[i] == link and not robot[body1[i]]
        on1 = body1[i] == link and not robot[body2[i]]
        if not (on1 or on2):
            continue
        near = np.inf
        for c in range(n):
            e0, e1, e2 = pc_W[i, 0] - p_W[c, 0], pc_W[i, 1] - p_W[c, 1], pc_W[i, 2] - p_W[c, 2]
            near = min(near, np.sqrt(e0 * e0 + e1 * e1 + e2 * e2))
        if near <= margin:
            sel[kc] = i
            sign[kc] = 1.0 if on2 else -1.0
            env[kc] = geom1[i] if on2 else geom2[i]
            kc += 1
    if kc == 0:
        return DONE
    geoms = np.unique(env[:kc])
    for g in geoms:
        if geom_type[g] != mujoco_rays.PLANE and geom_type[g] != mujoco_rays.BOX:
            return NUMPY
    starts = np.empty((n, 3))
    for c in range(n):
        for r in range(3):
            starts[c, r] = p_W[c, r] - depth * n_W[c, r]
    overlap = np.full(n, -np.inf)
    x = np.empty(n)
    for g in geoms:
        mujoco_rays.ray_distances(geom_type[g], geom_xpos[g], geom_xmat[g], geom_size[g],
                                  starts, n_W, x)
        for c in range(n):
            if x[c] >= 0.0:
                overlap[c] = max(overlap[c], depth - x[c])
    fp = overlap > -skin
    if not fp.any():
        for j in range(kc):  # each covered contact's nearest cell (see sheet_forces)
            best, best_d = 0, np.inf
            i = sel[j]
            for c in range(n):
                e0, e1 = pc_W[i, 0] - p_W[c, 0], pc_W[i, 1] - p_W[c, 1]
                e2 = pc_W[i, 2] - p_W[c, 2]
                dist = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                if dist < best_d:
                    best, best_d = c, dist
            fp[best] = True
    nm = np.zeros(3)
    for c in range(n):
        if fp[c]:
            for r in range(3):
                nm[r] += n_W[c, r]
    norm = np.sqrt(nm[0] * nm[0] + nm[1] * nm[1] + nm[2] * nm[2])
    for r in range(3):
        nm[r] /= norm
    f_normal = np.empty(kc)
    total = 0.0
    for j in range(kc):
        i = sel[j]
        f_normal[j] = -(sign[j] * F_2_W[i, 3] * nm[0] + sign[j] * F_2_W[i, 4] * nm[1]
                        + sign[j] * F_2_W[i, 5] * nm[2])
        total += f_normal[j]
    if total <= 0.0:
        return DONE
    cells = np.flatnonzero(fp)
    m = cells.shape[0]
    cos = np.empty(m)
    for j in range(m):
        c = cells[j]
        cos[j] = n_W[c, 0] * nm[0] + n_W[c, 1] * nm[1] + n_W[c, 2] * nm[2]
    f_fp = np.empty(m)
    if not affine:
        wc = 0.0
        for j in range(m):
            f_fp[j] = max(overlap[cells[j]] + skin, 1e-9)
            wc += f_fp[j] * cos[j]
        for j in range(m):
            f_fp[j] = f_fp[j] * (total / wc)
    else:
        # The plane basis E (2,3) of mujoco_tactile._plane_basis.
        a0, a1 = (1.0, 0.0) if abs(nm[0]) < 0.9 else (0.0, 1.0)
        e = np.array([nm[1] * 0.0 - nm[2] * a1, nm[2] * a0 - nm[0] * 0.0,
                      nm[0] * a1 - nm[1] * a0])
        en = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        e /= en
        e2 = np.array([nm[1] * e[2] - nm[2] * e[1], nm[2] * e[0] - nm[0] * e[2],
                       nm[0] * e[1] - nm[1] * e[0]])
        wsum = 0.0
        cop = np.zeros(3)
        for j in range(kc):
            w = max(f_normal[j], 0.0)
            wsum += w
            for r in range(3):
                cop[r] += w * pc_W[sel[j], r]
        wsum = max(wsum, 1e-12)
        for r in range(3):
            cop[r] /= wsum
        cu0 = e[0] * cop[0] + e[1] * cop[1] + e[2] * cop[2]
        cu1 = e2[0] * cop[0] + e2[1] * cop[1] + e2[2] * cop[2]
        u = np.empty((m, 2))
        for j in range(m):
            c = cells[j]
            u[j, 0] = p_W[c, 0] * e[0] + p_W[c, 1] * e[1] + p_W[c, 2] * e[2]
            u[j, 1] = p_W[c, 0] * e2[0] + p_W[c, 1] * e2[1] + p_W[c, 2] * e2[2]
        affine_pressure_kernel(u, cu0, cu1, total, f_fp)
        for j in range(m):
            f_fp[j] = f_fp[j] / cos[j]
    for j in range(m):
        out[cells[j]] = f_fp[j]
    return DONE


@njit(cache=True, error_model="numpy")
def all_sheet_forces(links, starts, p_L, n_L, xpos, xmat, body1, body2, geom1, geom2, pc_W,
                     F_2_W, robot, geom_type, geom_xpos, geom_xmat, geom_size, depth, skin,
                     margin, affine, out, status):
    """Every sheet's true cell forces into out (N,) (the sheets' cells concatenated; sheet s
    is rows starts[s]:starts[s + 1] on body links[s]; p_L / n_L (N,3) in the link frames);
    status (S,) per sheet: DONE or NUMPY (use `mujoco_tactile.sheet_forces`). The contacts
    (k,) are the snapshot's (F_2_W (k,6) on body2 in W); xpos / xmat MjData's body poses;
    geom_type / geom_size MjModel's and geom_xpos / geom_xmat MjData's geom arrays."""
    out[:] = 0.0
    for s in range(links.shape[0]):
        status[s] = DONE
        touching = False
        for i in range(body1.shape[0]):
            if ((body2[i] == links[s] and not robot[body1[i]])
                    or (body1[i] == links[s] and not robot[body2[i]])):
                touching = True
                break
        if touching:
            rows = slice(starts[s], starts[s + 1])
            status[s] = _sheet(links[s], p_L[rows], n_L[rows], xpos, xmat, body1, body2, geom1,
                               geom2, pc_W, F_2_W, robot, geom_type, geom_xpos, geom_xmat,
                               geom_size, depth, skin, margin, affine, out[rows])
