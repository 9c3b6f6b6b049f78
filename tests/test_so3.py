import numpy as np

from mcc_drake.control.so3 import exp_so3, log_so3, matrix_to_rpy, rpy_to_matrix, skew


def test_skew_is_cross_product():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b))


def test_exp_log_round_trip_including_near_pi():
    rng = np.random.default_rng(1)
    for theta in [0.0, 1e-8, 5e-6, 5e-5, 0.3, 2.0, np.pi - 1e-5, np.pi - 1e-3]:
        axis = rng.normal(size=3)
        w = theta * axis / np.linalg.norm(axis)
        R = exp_so3(w)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(exp_so3(log_so3(R)), R, atol=1e-7)
        if theta < 3.0:
            np.testing.assert_allclose(log_so3(R), w, atol=1e-9)


def test_rpy_round_trip():
    rng = np.random.default_rng(2)
    for _ in range(20):
        rpy = rng.uniform([-np.pi, -1.4, -np.pi], [np.pi, 1.4, np.pi])
        np.testing.assert_allclose(matrix_to_rpy(rpy_to_matrix(rpy)), rpy, atol=1e-12)
