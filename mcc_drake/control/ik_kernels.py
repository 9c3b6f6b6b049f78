"""Compiled pieces of the whole-body IK's task assembly (`mcc_drake.control.ik`).

A 6-D limb task costs ~15 numpy calls on 3- and 6-vectors in Python (pose error with its
log map, feed-forward, the [v; omega] row swap, the weights); here it is one compiled call
that writes its weighted rows straight into the task matrix, with no temporary arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def log3(R):
    """Rotation vector w (3,) [rad] with exp([w]x) = R, |w| <= pi (as so3.log_so3)."""
    cos_t = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    sin_t = 0.5 * np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    theta = np.arctan2(sin_t, cos_t)
    if theta < 1e-6:
        return 0.5 * v
    if sin_t > 1e-4 or cos_t > 0.0:
        return theta / (2.0 * sin_t) * v
    # Near pi the antisymmetric part vanishes: M = (R + R^T)/2 - cos I = (1 - cos) a a^T.
    M = 0.5 * (R + R.T)
    for i in range(3):
        M[i, i] -= cos_t
    i = 0
    for k in range(1, 3):
        if M[k, k] > M[i, i]:
            i = k
    axis = M[i].copy()
    axis /= np.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    if v[0] * axis[0] + v[1] * axis[1] + v[2] * axis[2] < 0.0:
        axis = -axis
    return theta * axis


@njit(cache=True, error_model="numpy")
def pose_error(X_target, X):
    """[log(R_t R^T); p_t - p] (6,) in world axes [rad; m] of two poses (4, 4)."""
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = (X_target[i, 0] * X[j, 0] + X_target[i, 1] * X[j, 1]
                       + X_target[i, 2] * X[j, 2])
    e = np.empty(6)
    e[:3] = log3(R)
    for i in range(3):
        e[3 + i] = X_target[i, 3] - X[i, 3]
    return e


@njit(cache=True, error_model="numpy")
def limb_task_rows(X_target, X, J, gain_over_dt, V_ff, w_rot, w_pos, A_rows, b_rows):
    """Weighted rows of one limb's 6-D pose task; returns its error (6,) [rad; m].

    J (6, nv) Pinocchio-ordered [v; omega] frame Jacobian; target velocity
    gain/dt * error + V_ff ([omega; v], world axes), swapped into [v; omega] row order;
    A_rows (6, nv), b_rows (6,) receive sqrt(w) times the rows and the target.
    """
    e = pose_error(X_target, X)
    s_pos, s_rot = np.sqrt(w_pos), np.sqrt(w_rot)
    for i in range(3):
        b_rows[i] = s_pos * (gain_over_dt * e[3 + i] + V_ff[3 + i])
        b_rows[3 + i] = s_rot * (gain_over_dt * e[i] + V_ff[i])
    for k in range(J.shape[1]):
        for i in range(3):
            A_rows[i, k] = J[i, k] * s_pos
            A_rows[3 + i, k] = J[3 + i, k] * s_rot
    return e


@njit(cache=True, error_model="numpy")
def velocity_bounds(joints, q_min, q_max, qdot_max, dt, iv, lower, upper):
    """The IK's box on v (nv,) into lower / upper (as WholeBodyIk._bounds): joint rates
    within their limits and keeping q + qdot dt in range; moving back into a range already
    left, never further out; the base is free."""
    lower[:] = -np.inf
    upper[:] = np.inf
    for j in range(iv.shape[0]):
        lo = max(-qdot_max[j], (q_min[j] - joints[j]) / dt)
        hi = min(qdot_max[j], (q_max[j] - joints[j]) / dt)
        lower[iv[j]] = min(lo, max(hi, 0.0))
        upper[iv[j]] = max(hi, min(lo, 0.0))


@njit(cache=True, error_model="numpy")
def box_qp(H, g, lower, upper, max_iterations, x):
    """x = argmin 0.5 x^T H x - g^T x s.t. lower <= x <= upper (H positive definite, bounds
    may be +-inf), the primal active set of `ik_reference.solve_box_qp` (its specification):
    clamp the violated variables, release the worst bound whose multiplier has the wrong
    sign, re-solve the free block. Writes x (clipped into the box); returns the number of
    active bounds."""
    n = g.shape[0]
    x[:] = np.linalg.solve(H, g)
    inside = True
    for i in range(n):
        if not (x[i] >= lower[i] and x[i] <= upper[i]):
            inside = False
    if inside:
        return 0
    at_lower = x < lower
    at_upper = x > upper
    for _ in range(max_iterations):
        nf = 0
        for i in range(n):
            if at_lower[i]:
                x[i] = lower[i]
            elif at_upper[i]:
                x[i] = upper[i]
            else:
                nf += 1
        free = np.empty(nf, np.int64)
        k = 0
        for i in range(n):
            if not (at_lower[i] or at_upper[i]):
                free[k] = i
                k += 1
        if nf > 0:
            Hf = np.empty((nf, nf))
            rhs = np.empty(nf)
            for a in range(nf):
                i = free[a]
                r = g[i]
                for j in range(n):
                    if at_lower[j] or at_upper[j]:
                        r -= H[i, j] * x[j]
                rhs[a] = r
                for c in range(nf):
                    Hf[a, c] = H[i, free[c]]
            xf = np.linalg.solve(Hf, rhs)
            for a in range(nf):
                x[free[a]] = xf[a]
        added = False
        for a in range(nf):
            i = free[a]
            if x[i] < lower[i] - 1e-12:
                at_lower[i] = True
                added = True
            elif x[i] > upper[i] + 1e-12:
                at_upper[i] = True
                added = True
        if added:
            continue
        worst, worst_grad = -1, -1.0
        for i in range(n):
            if not (at_lower[i] or at_upper[i]):
                continue
            grad = -g[i]
            for j in range(n):
                grad += H[i, j] * x[j]
            if (at_lower[i] and grad < -1e-10) or (at_upper[i] and grad > 1e-10):
                if abs(grad) > worst_grad:
                    worst, worst_grad = i, abs(grad)
        if worst < 0:
            break
        at_lower[worst] = False
        at_upper[worst] = False
    active = 0
    for i in range(n):
        x[i] = min(max(x[i], lower[i]), upper[i])
        if at_lower[i] or at_upper[i]:
            active += 1
    return active


@njit(cache=True, error_model="numpy")
def velocity_qp(A, b, damping, iv, posture_w, posture_g, lower, upper, max_iterations, v):
    """The IK's QP on v (nv,) into v: H = A^T A + damping I + diag(posture_w) on the joints,
    g = A^T b + posture_g on the joints, within [lower, upper] (box_qp); returns the number
    of active bounds."""
    H = A.T @ A
    g = A.T @ b
    for i in range(H.shape[0]):
        H[i, i] += damping
    for j in range(iv.shape[0]):
        H[iv[j], iv[j]] += posture_w[j]
        g[iv[j]] += posture_g[j]
    return box_qp(H, g, lower, upper, max_iterations, v)


@njit(cache=True, error_model="numpy")
def task_rows(com_on, com_target, com_velocity, com, Jcom, com_w, com_gain_dt,
              base_on, R_target, omega_ff, R_WB, base_w, base_gain_dt,
              X_targets, X_limbs, J_limbs, limb_gain_dt, V_ff, w_rot, w_pos,
              A, b, com_error, base_error, limb_errors):
    """All weighted task rows of one tick into A (6 + 6 L, nv), b (6 + 6 L,), as
    `WholeBodyIk._tasks_reference` (its specification): the CoM rows (com_on; Jcom (3, nv),
    weight sqrt com_w, target velocity com_velocity + com_gain_dt * error), the base
    orientation rows (base_on; omega_W = R_WB omega_B), then one 6-row block per limb
    (`limb_task_rows` on X_targets[l], X_limbs[l] (L, 4, 4), J_limbs[l] (L, 6, nv)). The
    errors of the tasks go to com_error (3,), base_error (3,) and limb_errors (L, 6); a task
    that is off has zero rows and zero error."""
    A[:] = 0.0
    b[:] = 0.0
    nv = A.shape[1]
    com_error[:] = 0.0
    if com_on:
        for i in range(3):
            com_error[i] = com_target[i] - com[i]
            for k in range(nv):
                A[i, k] = Jcom[i, k] * com_w
            b[i] = (com_velocity[i] + com_gain_dt * com_error[i]) * com_w
    base_error[:] = 0.0
    if base_on:
        E = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                E[i, j] = (R_target[i, 0] * R_WB[j, 0] + R_target[i, 1] * R_WB[j, 1]
                           + R_target[i, 2] * R_WB[j, 2])
        e = log3(E)
        for i in range(3):
            base_error[i] = e[i]
            for j in range(3):
                A[3 + i, 3 + j] = R_WB[i, j] * base_w
            b[3 + i] = (omega_ff[i] + base_gain_dt * e[i]) * base_w
    for l in range(X_targets.shape[0]):
        r = 6 + 6 * l
        limb_errors[l] = limb_task_rows(X_targets[l], X_limbs[l], J_limbs[l], limb_gain_dt[l],
                                        V_ff[l], w_rot[l], w_pos[l], A[r:r + 6], b[r:r + 6])


@njit(cache=True, error_model="numpy")
def velocity_step(A, b, damping, q, iq, iv, q_min, q_max, qdot_max, dt, posture_w,
                  posture_g, q_posture, max_iterations, v, dq):
    """The IK's box and QP of one tick from the task rows, into v (nv,) and dq = v dt: the
    joint angles q[iq] of the configuration q (nq,), `velocity_bounds`, the posture target
    posture_g * (q_posture - joints) and `velocity_qp`; returns the number of active
    bounds."""
    n = iq.shape[0]
    joints = np.empty(n)
    target = np.empty(n)
    for j in range(n):
        joints[j] = q[iq[j]]
        target[j] = posture_g[j] * (q_posture[j] - joints[j])
    nv = v.shape[0]
    lower, upper = np.empty(nv), np.empty(nv)
    velocity_bounds(joints, q_min, q_max, qdot_max, dt, iv, lower, upper)
    active = velocity_qp(A, b, damping, iv, posture_w, target, lower, upper, max_iterations, v)
    for i in range(nv):
        dq[i] = v[i] * dt
    return active


@njit(cache=True, error_model="numpy")
def rpy_matrix(rpy, R):
    """R = Rz(yaw) Ry(pitch) Rx(roll) of rpy (3,) [rad] into R (3, 3), the formulas of
    so3.rpy_to_matrix."""
    r, p, y = rpy[0], rpy[1], rpy[2]
    cr, sr, cp, sp = np.cos(r), np.sin(r), np.cos(p), np.sin(p)
    cy, sy = np.cos(y), np.sin(y)
    R[0, 0], R[0, 1], R[0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
    R[1, 0], R[1, 1], R[1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
    R[2, 0], R[2, 1], R[2, 2] = -sp, cp * sr, cp * cr


@njit(cache=True, error_model="numpy")
def clamp_joints(q, iq, q_min, q_max):
    """q (nq,) with its joints q[iq] clipped into [q_min, q_max], in place (as
    WholeBodyIk.clamp_to_limits)."""
    for j in range(iq.shape[0]):
        q[iq[j]] = min(max(q[iq[j]], q_min[j]), q_max[j])


@njit(cache=True, error_model="numpy")
def base_state(R_WB, omega_W, out):
    """[rpy (3) of R_WB, omega_W (3)] into out (6,) (as ik.commanded_base_state with
    so3.matrix_to_rpy)."""
    out[0] = np.arctan2(R_WB[2, 1], R_WB[2, 2])
    out[1] = np.arcsin(min(max(-R_WB[2, 0], -1.0), 1.0))
    out[2] = np.arctan2(R_WB[1, 0], R_WB[0, 0])
    for i in range(3):
        out[3 + i] = omega_W[i]


@njit(cache=True, error_model="numpy")
def largest_limb_errors(limb_errors):
    """(largest position error norm [m], largest rotation error norm [rad]) of the limb
    errors (L, 6) [rotation; position]; zeros when L = 0."""
    pos, rot = 0.0, 0.0
    for l in range(limb_errors.shape[0]):
        e = limb_errors[l]
        pos = max(pos, np.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5]))
        rot = max(rot, np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]))
    return pos, rot


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels with the argument types of
    `mcc_drake.control.ik` (writeable C float64 arrays, floats; the task rows are slices of
    the task matrix), so that no compile happens at the first tick of a real-time run."""
    X = np.eye(4)
    pose_error(X, X.copy())
    log3(np.eye(3))
    A, b = np.zeros((6, 8)), np.zeros(6)
    limb_task_rows(X, X.copy(), np.zeros((6, 8)), 1.0, np.zeros(6), 1.0, 1.0, A[0:6], b[0:6])
    iv = np.arange(2, 8)
    lower, upper, v = np.empty(8), np.empty(8), np.empty(8)
    velocity_bounds(np.zeros(6), -np.ones(6), np.ones(6), np.ones(6), 0.005, iv, lower, upper)
    velocity_qp(np.vstack((A, np.eye(8))), np.concatenate((b, np.ones(8))), 1e-3, iv,
                np.ones(6), np.zeros(6), lower, upper, 60, v)
    box_qp(np.eye(8), np.ones(8), lower, upper, 60, v)
    for L in (0, 2):  # 3-D stacks: a tick without and with limb tasks
        A, b = np.zeros((6 + 6 * L, 8)), np.zeros(6 + 6 * L)
        task_rows(True, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros((3, 8)), 1.0, 1.0,
                  True, np.eye(3), np.zeros(3), np.eye(3), 1.0, 1.0,
                  np.zeros((L, 4, 4)), np.zeros((L, 4, 4)), np.zeros((L, 6, 8)), np.ones(L),
                  np.zeros((L, 6)), np.ones(L), np.ones(L), A, b, np.empty(3), np.empty(3),
                  np.empty((L, 6)))
        largest_limb_errors(np.zeros((L, 6)))
    q = np.zeros(9)
    iq = np.arange(3, 9)
    velocity_step(np.vstack((A, np.eye(8))), np.concatenate((b, np.ones(8))), 1e-3, q, iq, iv,
                  -np.ones(6), np.ones(6), np.ones(6), 0.005, np.ones(6), np.ones(6),
                  np.zeros(6), 60, v, np.empty(8))
    rpy_matrix(np.zeros(12)[3:6], np.empty((3, 3)))
    clamp_joints(q, iq, -np.ones(6), np.ones(6))
    base_state(np.eye(3), np.zeros(3), np.empty(6))
