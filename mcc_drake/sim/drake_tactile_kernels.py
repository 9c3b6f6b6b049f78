"""One compiled call per contact surface for the pressure-field tactile sheets.

The specification is the numpy path of sim/drake_tactile.py: `surface_samples` (each face
fanned from its centroid into triangles, each split into m x m sub-triangles no coarser than
the spacing, a sample per sub-triangle carrying pressure * area), the solver-force scaling of
`DrakeTactile.samples_of` and `distribute_to_cells` (each sample to its nearest cell when it
lies on it, normal component). In numpy that is ~60 calls on arrays of ~1000 samples plus a
k-d tree query per surface and tick: ~3.5 ms per 5 ms control period while the knee is down
(benchmarks/profile_drake_robot.py). `surface_cell_forces` runs the same arithmetic in one
loop over the samples, without storing them; the nearest cell is found by a scan of the
sheet's cells (24-36), ties to the lower index, skipped when the sample is well inside the
previous sample's cell (`nearest_cell_guards`: the same answer). No fastmath: equal to the
specification to rounding (tests/test_drake_tactile.py compares them on real contact
surfaces).

The face data (vertices, face index lists, Drake's centroids, centroid pressures, normals and,
for the "linear" mode, gradients) are gathered from the ContactSurface in Python by
`surface_arrays` (one Drake call per vertex and ~3 per face).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def surface_cell_forces(V, face_start, face_len, face_verts, c_f, p_f, g_f, n_f, linear,
                        spacing, R, p, cells_p, cells_n, guard, radius, depth_tolerance):
    """(cell forces (n,) [N] before the solver scaling, sum over samples of n_W * f (3,),
    total sample force [N]) of one surface on one sheet.

    V (nv,3) vertices in W; face f has the vertex indices face_verts[face_start[f] :
    face_start[f] + face_len[f]]; c_f (nf,3) centroids, p_f (nf,) centroid pressures [Pa],
    g_f (nf,3) pressure gradients (used when `linear`), n_f (nf,3) unit normals, all in W;
    spacing [m] the largest sub-triangle edge; R (3,3), p (3,) the sheet link's pose X_WB;
    cells_p, cells_n (n,3) the cells' positions and normals in the link frame, guard (n,)
    their `nearest_cell_guards`; radius [m] in-plane and depth_tolerance [m] along the
    normal: the sample lies on its nearest cell."""
    n_cells = cells_p.shape[0]
    out = np.zeros(n_cells)
    n_sum = np.zeros(3)
    best = 0
    total = 0.0
    a = np.empty(3)
    b = np.empty(3)
    x = np.empty(3)
    xl = np.empty(3)
    nl = np.empty(3)
    for f in range(face_start.shape[0]):
        start, count = face_start[f], face_len[f]
        C = c_f[f]
        for j in range(3):  # the face normal in the link frame: R^T n
            nl[j] = R[0, j] * n_f[f, 0] + R[1, j] * n_f[f, 1] + R[2, j] * n_f[f, 2]
        f_face = 0.0
        for e in range(count):
            ia = face_verts[start + e]
            ib = face_verts[start + (e + 1) % count]
            for j in range(3):
                a[j] = V[ia, j] - C[j]
                b[j] = V[ib, j] - C[j]
            ab = np.sqrt((V[ia, 0] - V[ib, 0]) ** 2 + (V[ia, 1] - V[ib, 1]) ** 2
                         + (V[ia, 2] - V[ib, 2]) ** 2)
            la = np.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
            lb = np.sqrt(b[0] ** 2 + b[1] ** 2 + b[2] ** 2)
            edge = max(ab, la, lb)
            m = max(1, int(np.ceil(edge / spacing)))
            cx = a[1] * b[2] - a[2] * b[1]
            cy = a[2] * b[0] - a[0] * b[2]
            cz = a[0] * b[1] - a[1] * b[0]
            area = 0.5 * np.sqrt(cx * cx + cy * cy + cz * cz) / (m * m)
            for i in range(m):
                for k in range(m):
                    for down in range(2):
                        if down == 0:
                            if i + k > m - 1:
                                continue
                            s, t = (i + 1.0 / 3.0) / m, (k + 1.0 / 3.0) / m
                        else:
                            if i + k > m - 2:
                                continue
                            s, t = (i + 2.0 / 3.0) / m, (k + 2.0 / 3.0) / m
                        pressure = p_f[f]
                        for j in range(3):
                            x[j] = C[j] + s * a[j] + t * b[j]
                        if linear:
                            pressure = pressure + ((x[0] - C[0]) * g_f[f, 0]
                                                   + (x[1] - C[1]) * g_f[f, 1]
                                                   + (x[2] - C[2]) * g_f[f, 2])
                        force = max(pressure, 0.0) * area
                        f_face += force
                        for j in range(3):  # into the link frame: R^T (x - p)
                            xl[j] = (R[0, j] * (x[0] - p[0]) + R[1, j] * (x[1] - p[1])
                                     + R[2, j] * (x[2] - p[2]))
                        # the previous sample's cell is the nearest one when the sample is
                        # inside its guard radius; otherwise scan every cell
                        d2 = ((xl[0] - cells_p[best, 0]) ** 2 + (xl[1] - cells_p[best, 1]) ** 2
                              + (xl[2] - cells_p[best, 2]) ** 2)
                        if not d2 < guard[best] ** 2:
                            best, best_d2 = 0, np.inf
                            for c in range(n_cells):
                                d2 = ((xl[0] - cells_p[c, 0]) ** 2
                                      + (xl[1] - cells_p[c, 1]) ** 2
                                      + (xl[2] - cells_p[c, 2]) ** 2)
                                if d2 < best_d2:
                                    best, best_d2 = c, d2
                        d0 = xl[0] - cells_p[best, 0]
                        d1 = xl[1] - cells_p[best, 1]
                        d2_ = xl[2] - cells_p[best, 2]
                        along = (d0 * cells_n[best, 0] + d1 * cells_n[best, 1]
                                 + d2_ * cells_n[best, 2])
                        e0 = d0 - along * cells_n[best, 0]
                        e1 = d1 - along * cells_n[best, 1]
                        e2 = d2_ - along * cells_n[best, 2]
                        if np.sqrt(e0 * e0 + e1 * e1 + e2 * e2) <= radius and (
                                abs(along) <= depth_tolerance):
                            cos = abs(nl[0] * cells_n[best, 0] + nl[1] * cells_n[best, 1]
                                      + nl[2] * cells_n[best, 2])
                            out[best] += force * cos
        total += f_face
        for j in range(3):
            n_sum[j] += n_f[f, j] * f_face
    return out, n_sum, total


def nearest_cell_guards(cells_p: np.ndarray) -> np.ndarray:
    """(n,) [m] per cell c: 0.999 / 2 of the distance to its nearest other cell. A point
    closer than that to c is closer to c than to any other cell (triangle inequality), by a
    margin far above rounding, so the cell scan can be skipped and its answer is the same."""
    d = np.linalg.norm(cells_p[:, None, :] - cells_p[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    return 0.4995 * d.min(axis=1) if len(cells_p) > 1 else np.full(len(cells_p), np.inf)


def surface_arrays(surface, linear: bool):
    """(V, face_start, face_len, face_verts, c_f, p_f, g_f, n_f) of a polygon or triangle
    ContactSurface for `surface_cell_forces` (the quantities sim/drake_tactile.py's
    `surface_samples` takes from Drake), or None without faces."""
    if surface.is_triangle():
        mesh, field_ = surface.tri_mesh_W(), surface.tri_e_MN()
        nf = mesh.num_elements()
        face_verts = np.array([mesh.element(f).vertex(i) for f in range(nf) for i in range(3)],
                              dtype=np.int64)
        face_len = np.full(nf, 3, dtype=np.int64)
    else:
        mesh, field_ = surface.poly_mesh_W(), surface.poly_e_MN()
        data = np.asarray(mesh.face_data(), dtype=np.int64)
        nf = mesh.num_faces()
        face_len = np.empty(nf, dtype=np.int64)
        face_verts = np.empty(len(data) - nf, dtype=np.int64)
        k = w = 0
        for f in range(nf):
            n = int(data[k])
            face_len[f] = n
            face_verts[w:w + n] = data[k + 1:k + 1 + n]
            k += n + 1
            w += n
    if nf == 0:
        return None
    face_start = np.concatenate([[0], np.cumsum(face_len)[:-1]]).astype(np.int64)
    V = np.array([mesh.vertex(v) for v in range(mesh.num_vertices())], dtype=float)
    if surface.is_triangle():
        c_f = V[face_verts.reshape(-1, 3)].mean(axis=1)
    else:
        c_f = np.array([mesh.element_centroid(f) for f in range(nf)], dtype=float)
    p_f = np.array([field_.EvaluateCartesian(f, c_f[f]) for f in range(nf)], dtype=float)
    g_f = (np.array([field_.EvaluateGradient(f) for f in range(nf)], dtype=float)
           if linear else np.zeros((nf, 3)))
    n_f = np.array([mesh.face_normal(f) for f in range(nf)], dtype=float)
    return V, face_start, face_len, face_verts, c_f, p_f, g_f, n_f


def warm_up() -> None:
    """Compile (or load from the cache) the kernel on a one-face surface."""
    V = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
    one = np.ones(1, dtype=np.int64)
    surface_cell_forces(V, np.zeros(1, dtype=np.int64), 3 * one,
                        np.arange(3, dtype=np.int64), V.mean(axis=0)[None], np.ones(1),
                        np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), False, 0.005,
                        np.eye(3), np.zeros(3), np.zeros((2, 3)),
                        np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]), np.zeros(2), 0.01, 0.01)
