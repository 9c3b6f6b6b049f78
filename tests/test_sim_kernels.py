"""Compiled read-outs of the simulated robot against their numpy references."""

import numpy as np

from mcc_drake.sim.mujoco_robot_index import _shift, shifted_sum


def test_shifted_sum_equals_the_numpy_shift_and_sum():
    rng = np.random.default_rng(0)
    for k in (0, 1, 3, 17):
        F = rng.normal(0.0, 50.0, (k, 6))
        p = rng.normal(0.0, 0.5, (k, 3))
        links = rng.integers(0, 4, k).astype(np.int64)
        q = rng.normal(0.0, 0.5, 3)
        for link in range(5):
            rows = links == link
            expected = _shift(F[rows], p[rows], q).sum(axis=0) if rows.any() else np.zeros(6)
            np.testing.assert_allclose(shifted_sum(F, p, links, link, q), expected,
                                       rtol=1e-14, atol=1e-12)
