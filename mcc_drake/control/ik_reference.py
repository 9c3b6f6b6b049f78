"""The numpy specifications of the whole-body IK's compiled pieces (`mcc_drake.control.ik`,
`ik_kernels`): the box QP's primal active set and the task-row assembly, kept for the tests
that run them side by side with the kernels (tests/test_ik.py)."""

import numpy as np

from mcc_drake.control import ik_kernels

_ZERO6 = np.zeros(6)  # no feed-forward (read only by the kernel; writeable: one numba type)


def solve_box_qp(
    H: np.ndarray,
    g: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    max_iterations: int = 60,
) -> tuple[np.ndarray, int]:
    """argmin 0.5 x^T H x - g^T x s.t. lower <= x <= upper (H positive definite, bounds may be
    +-inf). Primal active set: clamp the violated variables, release those whose multiplier has
    the wrong sign, re-solve the free block. Returns (x, number of active bounds); x is always
    clipped into the box, so the bounds hold even if the iteration cap is hit."""
    x = np.linalg.solve(H, g)
    if (x >= lower).all() and (x <= upper).all():
        return x, 0
    # Warm start of the active set: the bounds the unconstrained minimum violates.
    at_lower = x < lower
    at_upper = x > upper
    for _ in range(max_iterations):
        active = at_lower | at_upper
        free = ~active
        x[at_lower] = lower[at_lower]
        x[at_upper] = upper[at_upper]
        rhs = g[free] - H[np.ix_(free, active)] @ x[active]
        x[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
        below = free & (x < lower - 1e-12)
        above = free & (x > upper + 1e-12)
        if below.any() or above.any():
            at_lower |= below
            at_upper |= above
            continue
        grad = H @ x - g  # multipliers: >= 0 at a lower bound, <= 0 at an upper bound
        release = (at_lower & (grad < -1e-10)) | (at_upper & (grad > 1e-10))
        if not release.any():
            break
        # Release only the worst one: releasing several at once can cycle.
        worst = int(np.argmax(np.where(release, np.abs(grad), -1.0)))
        at_lower[worst] = at_upper[worst] = False
    return np.clip(x, lower, upper), int((at_lower | at_upper).sum())



def task_rows_reference(ik, q: np.ndarray, targets):
    """Weighted task rows A (m, nv), b (m,) and the task errors; kin.update(q) called.
    The specification of _tasks (numpy, one limb_task_rows call per limb)."""
    c, kin = ik.config, ik.kin
    dt = ik.period
    A = np.zeros((6 + 6 * len(targets.limbs), kin.model.nv))
    b = np.zeros(A.shape[0])
    com_error = np.zeros(3)
    if targets.com_W is not None:
        com_error = np.asarray(targets.com_W, float) - kin.com()
        w = np.sqrt(c.com_weight)
        A[0:3] = kin.com_jacobian() * w
        b[0:3] = (targets.com_velocity_W + c.com_gain / dt * com_error) * w
    base_error = np.zeros(3)
    if targets.R_WB is not None:
        _, R_WB = kin.base_pose(q)
        base_error = ik_kernels.log3(np.asarray(targets.R_WB, float) @ R_WB.T)
        w = np.sqrt(c.base_orientation_weight)
        A[3:6, 3:6] = R_WB * w  # omega_W = R_WB omega_B
        b[3:6] = (targets.omega_W + c.base_orientation_gain / dt * base_error) * w
    limb_errors = {}
    r = 6
    for limb, task in targets.limbs.items():
        if task.in_contact:
            w_rot, w_pos = c.contact_rotation_weight, c.contact_position_weight
            gain = c.contact_gain
            s = min(max(float(task.contact_blend), 0.0), 1.0)
            if s < 1.0 and c.blend_contacts_being_made:
                # A contact being made: its weights move from the swing's to the
                # contact's as its force ramps in, geometrically (the IK trades a task
                # against the others by their weight ratio, so equal ratio steps spread
                # the body's motion over the ramp). Switched in one tick (x10 position,
                # x100 rotation), the IK settled at once the error the swing had left
                # where it conflicts with the CoM task: on knee-contact the commanded
                # knee was 20 mm and 1.5 deg off its block pose at the swing's end, moved
                # 6.5 mm in the first contact tick and dragged the base 8 mm; the stance
                # leg's joints jumped 1.6 deg and the stance foot lifted and slid 15 mm.
                w_rot = c.swing_rotation_weight ** (1.0 - s) * w_rot ** s
                w_pos = c.swing_position_weight ** (1.0 - s) * w_pos ** s
                gain = c.swing_gain + s * (gain - c.swing_gain)
        else:
            w_rot, w_pos, gain = c.swing_rotation_weight, c.swing_position_weight, c.swing_gain
        # A writeable copy: the plan's twists can be read-only views of the motion
        # timeline, a second numba type compiled mid-run (a 40 ms stall at the knee's
        # lift-off, 6.0 s of knee-contact) had they been passed as they are.
        V_ff = _ZERO6 if task.V_WC is None else np.array(task.V_WC, dtype=float)
        limb_errors[limb] = ik_kernels.limb_task_rows(
            np.array(task.X_WC, dtype=float), kin.limb_pose(limb),
            kin.frame_jacobian_pinocchio_order(limb), gain / dt, V_ff, w_rot,
            w_pos if task.track_position else 0.0, A[r : r + 6], b[r : r + 6])
        r += 6
    return A, b, com_error, base_error, limb_errors
