"""Control-limited DDP for the centroidal model (eq. 2-4), compiled with numba.

Tassa, Mansard, Todorov, "Control-limited differential dynamic programming", ICRA 2014:
iLQR backward pass with a projected-Newton box QP per knot, forward rollout with a
backtracking line search on the expected reduction, Levenberg-Marquardt regularization of
V'_xx with the quadratic increase/decrease schedule of Tassa et al. (IROS 2012).

Structure exploited (why this is fast): B = d x[l+1] / d lambda is zero but for its last six
rows Bs (6, n) (v and omega), so Q_uu = r I + Bs^T S Bs (r = 2 w_lambda, S (6, 6) a block of
V'_xx) is a scaled identity plus rank six. Every solve with Q_uu restricted to the free set F
goes through the 6x6 matrix T = r I + S C_F, C_F = Bs_F Bs_F^T (push-through/Woodbury
identities), and the feedback gain is stored factored: K_F = -Bs_F^T Z, Z = T^-1 M (6, 12).
A knot costs O(n) instead of O(n^3).

Variable input size: inputs are padded to (N, n_max) arrays with per-knot counts nu (N,);
a flight knot has nu = 0. Per-input data: Rho (N, n_max, 3) ridges and PxR = p x rho
(N, n_max, 3), so that the moment about c is sum lambda (p x rho) - c x f.
Cost (eq. 4): sum_{l<N} (x_l - xr_l)^T diag(wx) (x_l - xr_l) + w_lambda |lambda_l|^2
+ (x_N - xr_N)^T diag(wxN) (x_N - xr_N).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# fastmath without 'nnan'/'ninf': non-finite values must stay detectable (failure handling).
_FAST = {"nsz", "arcp", "contract", "reassoc"}
# Box QP active-set settings (iteration cap, gradient tolerance for releasing a bound).
_QP_MAX_ITER = 200
_QP_MIN_GRAD = 1e-12
# Regularization schedule (Tassa 2012).
MU_MIN = 1e-8
MU_MAX = 1e10
DELTA0 = 1.6
# Line search step sizes 10^linspace(0, -3, 11) and minimum actual/expected reduction.
ALPHAS = 10.0 ** np.linspace(0.0, -3.0, 11)
_Z_MIN = 0.0

# Status codes returned by `solve_kernel`.
STATUS_OK = 0
STATUS_LINE_SEARCH_FAILED = 1
STATUS_BACKWARD_FAILED = 2
STATUS_NOT_FINITE = 3


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def step_into(x, n, Rho, PxR, u, mass, I_W, I_inv, grav, dt, out):
    """out = x + dt f(x, u) (eq. 3) for one knot; Rho, PxR (n_max, 3), u (n_max,)."""
    fx = fy = fz = tx = ty = tz = 0.0
    for i in range(n):
        ui = u[i]
        fx += ui * Rho[i, 0]
        fy += ui * Rho[i, 1]
        fz += ui * Rho[i, 2]
        tx += ui * PxR[i, 0]
        ty += ui * PxR[i, 1]
        tz += ui * PxR[i, 2]
    cx, cy_, cz = x[0], x[1], x[2]
    tx -= cy_ * fz - cz * fy
    ty -= cz * fx - cx * fz
    tz -= cx * fy - cy_ * fx
    wx, wy, wz = x[9], x[10], x[11]
    Iw0 = I_W[0, 0] * wx + I_W[0, 1] * wy + I_W[0, 2] * wz
    Iw1 = I_W[1, 0] * wx + I_W[1, 1] * wy + I_W[1, 2] * wz
    Iw2 = I_W[2, 0] * wx + I_W[2, 1] * wy + I_W[2, 2] * wz
    rx = tx - (wy * Iw2 - wz * Iw1)
    ry = ty - (wz * Iw0 - wx * Iw2)
    rz = tz - (wx * Iw1 - wy * Iw0)
    cp, sp = np.cos(x[4]), np.sin(x[4])
    cyaw, syaw = np.cos(x[5]), np.sin(x[5])
    a = cyaw * wx + syaw * wy
    b = -syaw * wx + cyaw * wy
    for j in range(3):
        out[j] = x[j] + dt * x[6 + j]
    out[3] = x[3] + dt * a / cp
    out[4] = x[4] + dt * b
    out[5] = x[5] + dt * (wz + sp * a / cp)
    out[6] = x[6] + dt * (fx / mass + grav[0])
    out[7] = x[7] + dt * (fy / mass + grav[1])
    out[8] = x[8] + dt * (fz / mass + grav[2])
    for j in range(3):
        out[9 + j] = x[9 + j] + dt * (I_inv[j, 0] * rx + I_inv[j, 1] * ry + I_inv[j, 2] * rz)


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _linearize(x, n, Rho, PxR, u, mass, I_W, I_inv, dt, A, Bs):
    """A (12, 12) = d x+/dx and Bs (6, n_max) = rows 6..11 of d x+/du at (x, u)."""
    fx = fy = fz = 0.0
    for i in range(n):
        fx += u[i] * Rho[i, 0]
        fy += u[i] * Rho[i, 1]
        fz += u[i] * Rho[i, 2]
    A[:, :] = 0.0
    for j in range(12):
        A[j, j] = 1.0
    for j in range(3):
        A[j, 6 + j] = dt
    wx, wy, wz = x[9], x[10], x[11]
    cp, sp = np.cos(x[4]), np.sin(x[4])
    cyaw, syaw = np.cos(x[5]), np.sin(x[5])
    a = cyaw * wx + syaw * wy
    b = -syaw * wx + cyaw * wy
    A[3, 4] += dt * a * sp / (cp * cp)
    A[3, 5] += dt * b / cp
    A[3, 9] += dt * cyaw / cp
    A[3, 10] += dt * syaw / cp
    A[4, 5] += -dt * a
    A[4, 9] += -dt * syaw
    A[4, 10] += dt * cyaw
    A[5, 4] += dt * a / (cp * cp)
    A[5, 5] += dt * sp * b / cp
    A[5, 9] += dt * sp * cyaw / cp
    A[5, 10] += dt * sp * syaw / cp
    A[5, 11] += dt
    # d omega'/dc = I^-1 [f]x ; d omega'/domega = -I^-1 ([w]x I - [I w]x).
    Iw = I_W @ x[9:12]
    Sf = np.array([[0.0, -fz, fy], [fz, 0.0, -fx], [-fy, fx, 0.0]])
    Sw = np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
    SIw = np.array([[0.0, -Iw[2], Iw[1]], [Iw[2], 0.0, -Iw[0]], [-Iw[1], Iw[0], 0.0]])
    Jc = I_inv @ Sf
    Jw = -I_inv @ (Sw @ I_W - SIw)
    for r in range(3):
        for k in range(3):
            A[9 + r, k] += dt * Jc[r, k]
            A[9 + r, 9 + k] += dt * Jw[r, k]
    s = dt / mass
    cx, cy_, cz = x[0], x[1], x[2]
    for i in range(n):
        rx, ry, rz = Rho[i, 0], Rho[i, 1], Rho[i, 2]
        mx = PxR[i, 0] - (cy_ * rz - cz * ry)
        my = PxR[i, 1] - (cz * rx - cx * rz)
        mz = PxR[i, 2] - (cx * ry - cy_ * rx)
        Bs[0, i] = s * rx
        Bs[1, i] = s * ry
        Bs[2, i] = s * rz
        for r in range(3):
            Bs[3 + r, i] = dt * (I_inv[r, 0] * mx + I_inv[r, 1] * my + I_inv[r, 2] * mz)


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def rollout_cost(x0, us, nu, Rho, PxR, mass, I_W, I_inv, grav, dt, x_ref, wx, wxN, w_lambda, xs):
    """Fill xs (N+1, 12) from x0 and us (N, n_max); return the cost of eq. 4."""
    xs[0, :] = x0
    for l in range(us.shape[0]):
        step_into(xs[l], nu[l], Rho[l], PxR[l], us[l], mass, I_W, I_inv, grav, dt, xs[l + 1])
    return trajectory_cost(xs, us, nu, x_ref, wx, wxN, w_lambda)


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def trajectory_cost(xs, us, nu, x_ref, wx, wxN, w_lambda):
    """Cost of eq. 4 of a trajectory xs (N+1, 12), us (N, n_max)."""
    N = us.shape[0]
    cost = 0.0
    for l in range(N):
        for j in range(12):
            e = xs[l, j] - x_ref[l, j]
            cost += wx[j] * e * e
        for i in range(nu[l]):
            cost += w_lambda * us[l, i] * us[l, i]
    for j in range(12):
        e = xs[N, j] - x_ref[N, j]
        cost += wxN[j] * e * e
    return cost


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _lu_factor(T, piv):
    """In-place LU with partial pivoting of a small square matrix; False if singular."""
    m = T.shape[0]
    for k in range(m):
        p = k
        big = abs(T[k, k])
        for i in range(k + 1, m):
            if abs(T[i, k]) > big:
                big = abs(T[i, k])
                p = i
        if not big > 0.0:
            return False
        piv[k] = p
        if p != k:
            for j in range(m):
                T[k, j], T[p, j] = T[p, j], T[k, j]
        inv = 1.0 / T[k, k]
        for i in range(k + 1, m):
            T[i, k] *= inv
            f = T[i, k]
            for j in range(k + 1, m):
                T[i, j] -= f * T[k, j]
    return True


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _lu_solve(T, piv, b):
    """Solve in place (LU, piv) x = b for a vector b (m,)."""
    m = T.shape[0]
    for k in range(m):
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for i in range(m):
        for j in range(i):
            b[i] -= T[i, j] * b[j]
    for i in range(m - 1, -1, -1):
        for j in range(i + 1, m):
            b[i] -= T[i, j] * b[j]
        b[i] /= T[i, i]


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _factor_free(n, r, S, Bs, free, T, piv, C):
    """C = Bs_F Bs_F^T and the LU of T = r I + S C (6, 6)."""
    C[:, :] = 0.0
    for i in range(n):
        if free[i]:
            for a in range(6):
                ba = Bs[a, i]
                for b in range(a, 6):
                    C[a, b] += ba * Bs[b, i]
    for a in range(6):
        for b in range(a):
            C[a, b] = C[b, a]
    T[:, :] = S @ C
    for a in range(6):
        T[a, a] += r
    return _lu_factor(T, piv)


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _qp_value_grad(n, r, S, Bs, g, x, grad):
    """Value 0.5 x^T H x + g^T x and gradient H x + g of H = r I + Bs^T S Bs."""
    y = np.zeros(6)
    for i in range(n):
        for a in range(6):
            y[a] += Bs[a, i] * x[i]
    z = S @ y
    value = 0.5 * (y @ z)
    for i in range(n):
        value += x[i] * (g[i] + 0.5 * r * x[i])
        s = 0.0
        for a in range(6):
            s += Bs[a, i] * z[a]
        grad[i] = g[i] + r * x[i] + s
    return value


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _solve_free(n, r, S, Bs, free, T, piv, rhs, out):
    """out_F = H_FF^-1 rhs_F = (rhs - Bs_F^T T^-1 S Bs_F rhs) / r (Woodbury); out_C = 0."""
    y = np.zeros(6)
    for i in range(n):
        if free[i]:
            for a in range(6):
                y[a] += Bs[a, i] * rhs[i]
    w = S @ y
    _lu_solve(T, piv, w)
    for i in range(n):
        if free[i]:
            s = 0.0
            for a in range(6):
                s += Bs[a, i] * w[a]
            out[i] = (rhs[i] - s) / r
        else:
            out[i] = 0.0


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _update_free(n, x, grad, lo, hi, free):
    """Clamped set of Tassa 2014 Alg. 3: at a bound with the gradient pushing outward."""
    changed = False
    nfree = 0
    for i in range(n):
        clamped = (x[i] <= lo[i] and grad[i] > 0.0) or (x[i] >= hi[i] and grad[i] < 0.0)
        f = not clamped
        if f != free[i]:
            changed = True
        free[i] = f
        nfree += f
    return changed, nfree


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def box_qp(n, r, S, Bs, g, lo, hi, x, free, T, piv, C):
    """Box QP min 0.5 x^T H x + g^T x s.t. lo <= x <= hi, H = r I + Bs^T S Bs (r > 0).

    The box QP of Tassa 2014 (control-limited DDP), solved exactly by a primal active-set
    method (projected Newton along the projection arc stalls when many bounds become active
    at once, e.g. on a cold start): Newton step on the free set with the clamped variables
    held, ratio test against the bounds, release of the clamped variable whose gradient
    points inward the most. Every step costs O(n) through the 6x6 matrix T = r I + S C_F.
    x (n_max,) holds the initial guess and receives the solution; free, T (LU), piv and C
    describe the final free set. Returns False if a factorization failed.
    """
    grad = np.empty(n)
    step = np.empty(n)
    rhs = np.empty(n)
    xc = np.empty(n)
    for i in range(n):
        x[i] = min(max(x[i], lo[i]), hi[i])
    _qp_value_grad(n, r, S, Bs, g, x, grad)
    _update_free(n, x, grad, lo, hi, free)
    for _ in range(_QP_MAX_ITER):
        if not _factor_free(n, r, S, Bs, free, T, piv, C):
            return False
        # Minimizer over the free set with the clamped variables held: x_F + step_F.
        for i in range(n):
            xc[i] = 0.0 if free[i] else x[i]
        _qp_value_grad(n, r, S, Bs, g, xc, rhs)
        _solve_free(n, r, S, Bs, free, T, piv, rhs, step)
        t, blocking, size = 1.0, -1, 0.0
        for i in range(n):
            if not free[i]:
                step[i] = 0.0
                continue
            step[i] = -step[i] - x[i]
            size = max(size, abs(step[i]))
            if step[i] < 0.0 and x[i] + t * step[i] < lo[i]:
                t, blocking = (lo[i] - x[i]) / step[i], i
            elif step[i] > 0.0 and x[i] + t * step[i] > hi[i]:
                t, blocking = (hi[i] - x[i]) / step[i], i
        for i in range(n):
            x[i] = min(max(x[i] + t * step[i], lo[i]), hi[i])
        if blocking >= 0:
            free[blocking] = False
            continue
        _qp_value_grad(n, r, S, Bs, g, x, grad)
        worst, release = _QP_MIN_GRAD * (1.0 + size), -1
        for i in range(n):
            if not free[i]:
                inward = -grad[i] if x[i] <= lo[i] else grad[i]
                if inward > worst:
                    worst, release = inward, i
        if release < 0:
            break
        free[release] = True
    return _factor_free(n, r, S, Bs, free, T, piv, C)


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def backward_pass(
    xs,
    us,
    nu,
    Rho,
    PxR,
    umax,
    mass,
    I_W,
    I_inv,
    dt,
    x_ref,
    wx,
    wxN,
    w_lambda,
    mu,
    k,
    free,
    Z,
    Bs,
    dV,
):
    """Fill k (N, n_max), free (N, n_max), Z (N, 6, 12), Bs (N, 6, n_max); dV = [k^T Q_u,
    0.5 k^T Q_uu k] summed. Returns the gradient measure max_l max_i |k|/(|u|+1), or -1 on a
    failed box QP."""
    N = us.shape[0]
    Vx = 2.0 * wxN * (xs[N] - x_ref[N])
    Vxx = np.diag(2.0 * wxN)
    A = np.empty((12, 12))
    T = np.empty((6, 6))
    C = np.empty((6, 6))
    piv = np.empty(6, dtype=np.int64)
    r = 2.0 * w_lambda
    dV[0] = 0.0
    dV[1] = 0.0
    gnorm = 0.0
    for l in range(N - 1, -1, -1):
        n = nu[l]
        B = Bs[l]
        _linearize(xs[l], n, Rho[l], PxR[l], us[l], mass, I_W, I_inv, dt, A, B)
        VA = Vxx @ A
        Qx = 2.0 * wx * (xs[l] - x_ref[l]) + A.T @ Vx
        Qxx = A.T @ VA
        for j in range(12):
            Qxx[j, j] += 2.0 * wx[j]
        S0 = Vxx[6:12, 6:12].copy()
        M0 = VA[6:12, :].copy()
        S = S0.copy()
        M = M0.copy()
        for a in range(6):
            S[a, a] += mu
            for j in range(12):
                M[a, j] += mu * A[6 + a, j]
        Qu = np.empty(n)
        lo = np.empty(n)
        hi = np.empty(n)
        for i in range(n):
            s = 0.0
            for a in range(6):
                s += B[a, i] * Vx[6 + a]
            Qu[i] = r * us[l, i] + s
            lo[i] = -us[l, i]
            hi[i] = umax[l, i] - us[l, i]
            k[l, i] = 0.0
        Zl = Z[l]
        if n == 0:
            Zl[:, :] = 0.0
            Vx = Qx
            Vxx = 0.5 * (Qxx + Qxx.T)
            continue
        if not box_qp(n, r, S, B, Qu, lo, hi, k[l], free[l], T, piv, C):
            return -1.0
        # Z = T^-1 M, K_F = -Bs_F^T Z.
        for j in range(12):
            col = M[:, j].copy()
            _lu_solve(T, piv, col)
            Zl[:, j] = col
        Bk = np.zeros(6)
        Bk_free = np.zeros(6)
        BQu_free = np.zeros(6)
        kk = 0.0
        for i in range(n):
            ki = k[l, i]
            kk += ki * ki
            dV[0] += ki * Qu[i]
            for a in range(6):
                Bk[a] += B[a, i] * ki
            if free[l, i]:
                for a in range(6):
                    Bk_free[a] += B[a, i] * ki
                    BQu_free[a] += B[a, i] * Qu[i]
            g = abs(ki) / (abs(us[l, i]) + 1.0)
            if g > gnorm:
                gnorm = g
        dV[1] += 0.5 * (r * kk + Bk @ (S0 @ Bk))
        UK = -(C @ Zl)
        KtK = Zl.T @ (C @ Zl)
        Ktk = -(Zl.T @ Bk_free)
        S0UK = S0 @ UK
        Vx = Qx + r * Ktk + UK.T @ (S0 @ Bk) - Zl.T @ BQu_free + M0.T @ Bk
        KtQux = UK.T @ M0
        Vxx = Qxx + r * KtK + UK.T @ S0UK + KtQux + KtQux.T
        Vxx = 0.5 * (Vxx + Vxx.T)
    return gnorm


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def forward_pass(
    x0,
    xs,
    us,
    nu,
    Rho,
    PxR,
    umax,
    k,
    free,
    Z,
    Bs,
    alpha,
    mass,
    I_W,
    I_inv,
    grav,
    dt,
    x_ref,
    wx,
    wxN,
    w_lambda,
    xs_new,
    us_new,
):
    """Rollout of u = clamp(u + alpha k + K (x_new - x), 0, umax); returns the new cost."""
    N = us.shape[0]
    xs_new[0, :] = x0
    dx = np.empty(12)
    for l in range(N):
        for j in range(12):
            dx[j] = xs_new[l, j] - xs[l, j]
        zd = Z[l] @ dx
        B = Bs[l]
        for i in range(nu[l]):
            u = us[l, i] + alpha * k[l, i]
            if free[l, i]:
                for a in range(6):
                    u -= B[a, i] * zd[a]
            us_new[l, i] = min(max(u, 0.0), umax[l, i])
        for i in range(nu[l], us.shape[1]):
            us_new[l, i] = 0.0
        step_into(
            xs_new[l], nu[l], Rho[l], PxR[l], us_new[l], mass, I_W, I_inv, grav, dt, xs_new[l + 1]
        )
    return trajectory_cost(xs_new, us_new, nu, x_ref, wx, wxN, w_lambda)


@njit(cache=True, error_model="numpy")
def _increase_mu(reg):
    reg[1] = max(DELTA0, reg[1] * DELTA0)
    reg[0] = max(MU_MIN, reg[0] * reg[1])


@njit(cache=True, error_model="numpy")
def _decrease_mu(reg):
    reg[1] = min(1.0 / DELTA0, reg[1] / DELTA0)
    reg[0] = reg[0] * reg[1] if reg[0] * reg[1] > MU_MIN else 0.0


@njit(cache=True, error_model="numpy")
def solve_kernel(
    x0,
    us,
    nu,
    Rho,
    PxR,
    umax,
    mass,
    I_W,
    I_inv,
    grav,
    dt,
    x_ref,
    wx,
    wxN,
    w_lambda,
    max_iter,
    tol_cost,
    tol_grad,
    reg,
    xs,
    out,
    use_nominal,
):
    """Run up to max_iter DDP iterations in place on us (N, n_max) and xs (N+1, 12).

    use_nominal: xs holds on entry a nominal trajectory (the previous plan shifted in time)
    to linearize the first iteration about, instead of the open-loop rollout of us from x0.
    The rollout of a warm start from a perturbed x0 over a 2 s horizon diverges (CoM errors
    drive the base rotation), while the first forward pass runs closed loop with the gains.
    reg = [mu, delta] is the regularization state (kept across calls). out receives
    [cost, iterations, converged, status].
    """
    N, n_max = us.shape
    k = np.zeros((N, n_max))
    free = np.zeros((N, n_max), dtype=np.bool_)
    Z = np.zeros((N, 6, 12))
    Bs = np.zeros((N, 6, n_max))
    xs_new = np.empty_like(xs)
    us_new = np.empty_like(us)
    xs_open = np.empty_like(xs)
    dV = np.zeros(2)
    args = (mass, I_W, I_inv, grav, dt, x_ref, wx, wxN, w_lambda)
    cost = rollout_cost(x0, us, nu, Rho, PxR, *args, xs_open)
    if not use_nominal:
        xs[:, :] = xs_open
    status = STATUS_OK if np.isfinite(cost) or use_nominal else STATUS_NOT_FINITE
    converged = False
    it = 0
    while it < max_iter and status != STATUS_NOT_FINITE:
        it += 1
        gnorm = backward_pass(
            xs,
            us,
            nu,
            Rho,
            PxR,
            umax,
            mass,
            I_W,
            I_inv,
            dt,
            x_ref,
            wx,
            wxN,
            w_lambda,
            reg[0],
            k,
            free,
            Z,
            Bs,
            dV,
        )
        if gnorm < 0.0 or not np.isfinite(dV[0] + dV[1]):
            status = STATUS_BACKWARD_FAILED
            if use_nominal:
                use_nominal = False
                xs[:, :] = xs_open
                continue
            _increase_mu(reg)
            if reg[0] > MU_MAX:
                break
            continue
        if not use_nominal and (gnorm < tol_grad or dV[0] + dV[1] >= 0.0):
            # Stationary: no descent direction left within the bounds.
            converged = True
            status = STATUS_OK
            break
        accepted = False
        new_cost = cost
        for alpha in ALPHAS:
            new_cost = forward_pass(
                x0,
                xs,
                us,
                nu,
                Rho,
                PxR,
                umax,
                k,
                free,
                Z,
                Bs,
                alpha,
                mass,
                I_W,
                I_inv,
                grav,
                dt,
                x_ref,
                wx,
                wxN,
                w_lambda,
                xs_new,
                us_new,
            )
            if not np.isfinite(new_cost):
                continue
            expected = -alpha * (dV[0] + alpha * dV[1])
            if use_nominal:
                accepted = new_cost < cost or not np.isfinite(cost)
            else:
                accepted = expected > 0.0 and (cost - new_cost) / expected > _Z_MIN
            if accepted:
                break
        if not accepted:
            status = STATUS_LINE_SEARCH_FAILED
            if use_nominal:
                use_nominal = False
                xs[:, :] = xs_open
                continue
            _increase_mu(reg)
            if reg[0] > MU_MAX:
                break
            continue
        status = STATUS_OK
        _decrease_mu(reg)
        xs[:, :] = xs_new
        us[:, :] = us_new
        dcost = cost - new_cost
        cost = new_cost
        if not use_nominal and dcost < tol_cost * abs(cost):
            converged = True
            break
        use_nominal = False
    if use_nominal:
        xs[:, :] = xs_open
    out[0] = cost
    out[1] = it
    out[2] = 1.0 if converged else 0.0
    out[3] = status


@njit(cache=True, error_model="numpy")
def shift_states(prev_xs, shift_knots, xs):
    """xs (N+1, 12) = previous states linearly interpolated at knot times l + shift_knots."""
    Np = prev_xs.shape[0]
    j0 = int(np.floor(shift_knots))
    s = shift_knots - j0
    for l in range(xs.shape[0]):
        j = min(l + j0, Np - 1)
        j1 = min(j + 1, Np - 1)
        for m in range(12):
            xs[l, m] = (1.0 - s) * prev_xs[j, m] + s * prev_xs[j1, m]


@njit(cache=True, error_model="numpy")
def _same_layout(nu_a, sig_a, nu_b, sig_b):
    return nu_a == nu_b and abs(sig_a - sig_b) <= 1e-9 * (1.0 + abs(sig_b))


@njit(cache=True, error_model="numpy")
def gravity_share_into(n, Rho, umax, weight, u):
    """u_i = weight / sum_j max(rho_jz, 0) on upward ridges (equal share of m g), else 0."""
    total = 0.0
    for i in range(n):
        total += max(Rho[i, 2], 0.0)
    for i in range(u.shape[0]):
        u[i] = 0.0
    if total <= 0.0:
        return
    for i in range(n):
        if Rho[i, 2] > 0.0:
            u[i] = min(weight / total, umax[i])


@njit(cache=True, error_model="numpy")
def shift_warm_start(
    prev_us, prev_nu, prev_sig, nu, sig, Rho, umax, shift_knots, weight, us, reinit
):
    """Warm start us (N, n_max) from the previous inputs shifted by shift_knots (>= 0) knots.

    Knot l takes the linear interpolation of previous knots j = l + floor(shift) and j + 1
    (held at the last knot), using only those whose contact layout (count and signature)
    equals the new one; a knot with no matching neighbour gets the gravity share and is
    flagged in reinit (N,) so that the caller may replace it by a static-balance guess.
    """
    N = nu.shape[0]
    Np = prev_nu.shape[0]
    j0 = int(np.floor(shift_knots))
    s = shift_knots - j0
    for l in range(N):
        j = min(l + j0, Np - 1)
        j1 = min(j + 1, Np - 1)
        ok0 = Np > 0 and _same_layout(prev_nu[j], prev_sig[j], nu[l], sig[l])
        ok1 = Np > 0 and _same_layout(prev_nu[j1], prev_sig[j1], nu[l], sig[l])
        reinit[l] = not (ok0 or ok1)
        if ok0 and ok1:
            for i in range(us.shape[1]):
                us[l, i] = (1.0 - s) * prev_us[j, i] + s * prev_us[j1, i]
        elif ok0:
            us[l, :] = prev_us[j, :]
        elif ok1:
            us[l, :] = prev_us[j1, :]
        else:
            gravity_share_into(nu[l], Rho[l], umax[l], weight, us[l])


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def project_wrench_kernel(Rho, PxR, umax, c, w, regularization, lam):
    """lambda (n,) in [0, umax] minimizing ||G(c) lambda - w||^2 + regularization |lambda|^2.

    G(c) = [p x rho - c x rho; rho] (6, n) (eq. 1, moment about c first). The problem is the
    box QP above with H = 2 regularization I + G^T (2 I) G. Returns False on failure.
    """
    n = Rho.shape[0]
    G = np.empty((6, n))
    for i in range(n):
        rx, ry, rz = Rho[i, 0], Rho[i, 1], Rho[i, 2]
        G[0, i] = PxR[i, 0] - (c[1] * rz - c[2] * ry)
        G[1, i] = PxR[i, 1] - (c[2] * rx - c[0] * rz)
        G[2, i] = PxR[i, 2] - (c[0] * ry - c[1] * rx)
        G[3, i], G[4, i], G[5, i] = rx, ry, rz
    g = -2.0 * (G.T @ w)
    S = 2.0 * np.eye(6)
    lo = np.zeros(n)
    free = np.zeros(n, dtype=np.bool_)
    T, C = np.empty((6, 6)), np.empty((6, 6))
    piv = np.empty(6, dtype=np.int64)
    lam[:] = 0.0
    return box_qp(n, 2.0 * regularization, S, G, g, lo, umax, lam, free, T, piv, C)
