import numpy as np
import pytest

from mcc_drake.control.contact import (
    ContactConstraint,
    resultant_wrench_matrix,
    wrench_about,
)
from mcc_drake.control.so3 import rpy_to_matrix
from mcc_drake.errors import ConfigError


def _foot(y: float) -> ContactConstraint:
    X = np.eye(4)
    X[:3, 3] = [0.0, y, 0.0]
    return ContactConstraint.rectangle(f"foot{y}", X, 0.1, 0.04, 0.5)


def _ridges_W(c: ContactConstraint) -> np.ndarray:
    """(r, 3) unit ridge directions in W (the same at every vertex)."""
    return c.ridges_C @ c.R_WC.T


def _tilted(seed: int) -> ContactConstraint:
    rng = np.random.default_rng(seed)
    X = np.eye(4)
    X[:3, :3] = rpy_to_matrix(rng.uniform(-1, 1, 3))
    X[:3, 3] = rng.normal(size=3)
    return ContactConstraint.rectangle("elbow", X, 0.05, 0.03, 0.7)


def test_ridges_are_unit_inside_cone_and_count():
    c = _tilted(0)
    rho = _ridges_W(c)
    assert rho.shape == (4, 3) and c.num_inputs == 16
    np.testing.assert_allclose(np.linalg.norm(rho, axis=1), 1.0)
    n = c.R_WC[:, 2]
    # Each ridge lies on the friction cone boundary: tan(angle to normal) == mu.
    cos = rho @ n
    np.testing.assert_allclose(np.sqrt(1 - cos**2) / cos, 0.7)
    np.testing.assert_allclose(c.ridges_per_input[4:8], rho)
    np.testing.assert_allclose(c.points_per_input[4], c.vertices_W[1])


def test_resultant_matrix_matches_eq1_sum():
    contacts = [_foot(0.1), _foot(-0.1), _tilted(1)]
    rng = np.random.default_rng(3)
    lam = rng.uniform(0, 10, 48)
    c = rng.normal(size=3)
    w = np.zeros(6)
    i = 0
    for con in contacts:
        for p in con.vertices_W:
            for rho in _ridges_W(con):
                w += np.concatenate([np.cross(p - c, lam[i] * rho), lam[i] * rho])
                i += 1
    G = resultant_wrench_matrix(contacts, c)
    assert G.shape == (6, 48)
    np.testing.assert_allclose(G @ lam, w, atol=1e-10)


def test_wrench_about_round_trip_and_consistency():
    contacts = [_tilted(5)]
    rng = np.random.default_rng(6)
    lam = rng.uniform(0, 5, 16)
    a, b = rng.normal(size=3), rng.normal(size=3)
    w_a = resultant_wrench_matrix(contacts, a) @ lam
    w_b = resultant_wrench_matrix(contacts, b) @ lam
    np.testing.assert_allclose(wrench_about(w_a, a, b), w_b, atol=1e-10)
    np.testing.assert_allclose(wrench_about(w_b, b, a), w_a, atol=1e-10)


def test_grasp_is_bilateral():
    R = np.eye(3)
    g = ContactConstraint.grasp("right_hand", [0.3, -0.3, 1.0], R, mu=1.0)
    assert g.num_inputs == 2 * 8
    # Any force is a non-negative combination of the ridges (conic hull = R^3).
    from scipy.optimize import nnls

    rho = _ridges_W(g)
    for f in [np.array([0, 0, -100.0]), np.array([50.0, 20.0, 30.0]), np.array([0, -80.0, 0])]:
        lam, res = nnls(rho.T, f)
        assert res < 1e-9


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(vertices_W=np.zeros((0, 3))),
        dict(mu=0.0),
        dict(mu=-1.0),
        dict(vertices_W=np.array([[np.nan, 0, 0]])),
        dict(R_WC=2 * np.eye(3)),
        dict(num_ridges=2),
    ],
)
def test_bad_contacts_raise_config_error(kwargs):
    args = dict(name="bad", vertices_W=np.zeros((1, 3)), R_WC=np.eye(3), mu=0.5)
    args.update(kwargs)
    with pytest.raises(ConfigError):
        ContactConstraint(**args)
