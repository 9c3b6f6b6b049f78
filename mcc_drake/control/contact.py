"""Contact model: polygon contacts with friction pyramids and the resultant wrench (eq. 1, 8).

A contact area i is a polygon of vertices p_ij (world frame W). At every vertex the force on
the robot is f_ij = sum_k lambda_ijk rho_ijk with lambda_ijk >= 0 and rho_ijk the ridges of a
friction pyramid, rho = normalize(mu cos t, mu sin t, 1) in the contact frame C (t = 2 pi k / r).
The contact frame's z axis is the environment surface normal pointing INTO the robot (the
direction of the normal force on the robot).

Wrenches are [moment (3); force (3)] (Drake order) applied by the environment on the robot.
The stacked input lambda is contact-major, then vertex, then ridge.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mcc_drake.control.so3 import cross
from mcc_drake.errors import ConfigError

_ORTHONORMAL_TOL = 1e-6


def _pyramid_ridges_C(mu: float, num_ridges: int) -> np.ndarray:
    """Unit ridges (r, 3) of the friction pyramid around +z of C (METHOD.md §1)."""
    t = 2.0 * np.pi * np.arange(1, num_ridges + 1) / num_ridges
    rho = np.column_stack([mu * np.cos(t), mu * np.sin(t), np.ones(num_ridges)])
    return rho / np.linalg.norm(rho, axis=1, keepdims=True)


def _grasp_ridges_C(mu: float, num_ridges: int) -> np.ndarray:
    """Ridges (2 r, 3) of an enclosing grasp of a bar along the x axis of C.

    The hand can push in every direction of the C y-z plane (num_ridges directions
    n_k = (0, cos t, sin t)) and pull/push along the bar by friction: rho = normalize(n_k +- mu x).
    Their conic hull is all of R^3, so the grasp is bilateral.
    """
    t = 2.0 * np.pi * np.arange(num_ridges) / num_ridges
    n = np.column_stack([np.zeros(num_ridges), np.cos(t), np.sin(t)])
    axial = np.array([mu, 0.0, 0.0])
    rho = np.vstack([n + axial, n - axial])
    return rho / np.linalg.norm(rho, axis=1, keepdims=True)


@dataclass(frozen=True, eq=False)
class ContactConstraint:
    """One contact area: polygon vertices and a friction pyramid per vertex (eq. 1).

    Fields:
      name: label (limb name) of the contact.
      vertices_W: (k, 3) [m] polygon vertices p_ij in W.
      R_WC: (3, 3) orientation of the contact frame C in W; C z = normal into the robot.
      mu: friction coefficient (> 0).
      num_ridges: ridges per friction pyramid (>= 3).
      max_ridge_force: [N] upper bound of every lambda_ijk of this contact (inf = none).
      ridges_C: (r, 3) unit ridges in C; None means the pyramid of mu and num_ridges.
    """

    name: str
    vertices_W: np.ndarray
    R_WC: np.ndarray
    mu: float
    num_ridges: int = 4
    max_ridge_force: float = np.inf
    ridges_C: np.ndarray | None = None
    # Per-input stacks (n, 3) of the vertex and the world ridge, filled in __post_init__.
    points_per_input: np.ndarray = field(init=False, repr=False)
    ridges_per_input: np.ndarray = field(init=False, repr=False)
    # Per-input p x rho (n, 3) [m]: the moment about the W origin of a unit ridge force.
    moments_per_input: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        V = np.array(self.vertices_W, dtype=float)
        R = np.array(self.R_WC, dtype=float)
        if V.ndim != 2 or V.shape[1] != 3 or V.shape[0] == 0:
            raise ConfigError(f"contact {self.name!r}: vertices_W must be (k>=1, 3), got {V.shape}")
        if R.shape != (3, 3):
            raise ConfigError(f"contact {self.name!r}: R_WC must be (3, 3), got {R.shape}")
        if not (np.isfinite(V).all() and np.isfinite(R).all()):
            raise ConfigError(f"contact {self.name!r}: vertices_W and R_WC must be finite")
        if np.abs(R.T @ R - np.eye(3)).max() > _ORTHONORMAL_TOL or np.linalg.det(R) < 0:
            raise ConfigError(f"contact {self.name!r}: R_WC must be a rotation matrix")
        if not (np.isfinite(self.mu) and self.mu > 0.0):
            raise ConfigError(f"contact {self.name!r}: mu must be in (0, inf), got {self.mu}")
        if int(self.num_ridges) != self.num_ridges or self.num_ridges < 3:
            raise ConfigError(f"contact {self.name!r}: num_ridges must be an int >= 3")
        if np.isnan(self.max_ridge_force) or self.max_ridge_force <= 0.0:
            raise ConfigError(f"contact {self.name!r}: max_ridge_force must be in (0, inf]")
        if self.ridges_C is None:
            rho_C = _pyramid_ridges_C(float(self.mu), int(self.num_ridges))
        else:
            rho_C = np.array(self.ridges_C, dtype=float)
            if rho_C.ndim != 2 or rho_C.shape[1] != 3 or not np.isfinite(rho_C).all():
                raise ConfigError(f"contact {self.name!r}: ridges_C must be finite (r, 3)")
            rho_C = rho_C / np.linalg.norm(rho_C, axis=1, keepdims=True)
        rho_W = rho_C @ R.T
        r = rho_W.shape[0]
        for name, value in [("vertices_W", V), ("R_WC", R), ("ridges_C", rho_C)]:
            value.flags.writeable = False
            object.__setattr__(self, name, value)
        P = np.repeat(V, r, axis=0)
        Rho = np.tile(rho_W, (V.shape[0], 1))
        P.flags.writeable = False
        Rho.flags.writeable = False
        object.__setattr__(self, "points_per_input", P)
        object.__setattr__(self, "ridges_per_input", Rho)
        PxR = cross(P, Rho)
        PxR.flags.writeable = False
        object.__setattr__(self, "moments_per_input", PxR)

    @classmethod
    def rectangle(
        cls,
        name: str,
        X_WC: np.ndarray,
        half_x: float,
        half_y: float,
        mu: float,
        num_ridges: int = 4,
    ) -> ContactConstraint:
        """Rectangle of half sizes (half_x, half_y) [m] centred at the origin of C (4 vertices)."""
        X_WC = np.asarray(X_WC, dtype=float)
        corners_C = np.array(
            [
                [half_x, half_y, 0.0],
                [-half_x, half_y, 0.0],
                [-half_x, -half_y, 0.0],
                [half_x, -half_y, 0.0],
            ]
        )
        vertices_W = corners_C @ X_WC[:3, :3].T + X_WC[:3, 3]
        return cls(name, vertices_W, X_WC[:3, :3], mu, num_ridges)

    @classmethod
    def grasp(
        cls,
        name: str,
        p_W: np.ndarray,
        R_WC: np.ndarray,
        *,
        mu: float = 1.0,
        half_width: float = 0.04,
        num_ridges: int = 4,
        max_ridge_force: float = np.inf,
    ) -> ContactConstraint:
        """Hand grasping a bar: the bar runs along the x axis of C through p_W [m].

        Two vertices at p_W +- half_width x_C [m] (the hand's width), each with the 2 r
        bilateral grasp ridges of `_grasp_ridges_C`; so the grasp transmits any force and the
        moments a hand of that width can hold. max_ridge_force [N] bounds each ridge force.
        """
        p_W = np.asarray(p_W, dtype=float)
        R_WC = np.asarray(R_WC, dtype=float)
        x_W = R_WC[:, 0]
        vertices_W = np.vstack([p_W + half_width * x_W, p_W - half_width * x_W])
        return cls(
            name, vertices_W, R_WC, mu, num_ridges, max_ridge_force, _grasp_ridges_C(mu, num_ridges)
        )

    @property
    def num_vertices(self) -> int:
        return int(self.vertices_W.shape[0])

    @property
    def num_inputs(self) -> int:
        """Number of ridge forces lambda_ijk of this contact (vertices x ridges)."""
        return int(self.points_per_input.shape[0])


def stack_inputs(contacts: Sequence[ContactConstraint]) -> tuple[np.ndarray, np.ndarray]:
    """Per-input vertex P (n, 3) [m] and ridge Rho (n, 3), contact-major order."""
    if len(contacts) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    P = np.concatenate([c.points_per_input for c in contacts])
    Rho = np.concatenate([c.ridges_per_input for c in contacts])
    return P, Rho


def num_inputs(contacts: Sequence[ContactConstraint]) -> int:
    """Total number of ridge forces of a contact set."""
    return sum(c.num_inputs for c in contacts)


def upper_bounds(contacts: Sequence[ContactConstraint]) -> np.ndarray:
    """(n,) [N] per-input upper bounds (inf where unbounded)."""
    return np.concatenate(
        [np.full(c.num_inputs, c.max_ridge_force) for c in contacts] or [np.zeros(0)]
    )


def resultant_wrench_matrix(contacts: Sequence[ContactConstraint], p_W: np.ndarray) -> np.ndarray:
    """G (6, n) with G lambda = sum [ (p_ij - p_W) x lambda rho ; lambda rho ] (eq. 1).

    Moment about p_W [N m] first, then force [N]; columns in stacked-input order.
    """
    P, Rho = stack_inputs(contacts)
    return np.vstack([cross(P - np.asarray(p_W, dtype=float), Rho).T, Rho.T])


def wrench_about(w: np.ndarray, p_from: np.ndarray, p_to: np.ndarray) -> np.ndarray:
    """Re-express a wrench [moment about p_from; force] (6,) about p_to (W frame).

    m_to = m_from + (p_from - p_to) x f.
    """
    w = np.asarray(w, dtype=float)
    d = np.asarray(p_from, dtype=float) - np.asarray(p_to, dtype=float)
    return np.concatenate([w[:3] + cross(d, w[3:]), w[3:]])
