"""Compiled SO(3) helpers against their numpy / Pinocchio specifications, bit for bit."""

import numpy as np
import pinocchio as pin

from mcc_drake.control import so3, so3_kernels


def test_exp_so3_is_bitwise_equal_to_the_numpy_exp():
    rng = np.random.default_rng(1)
    for _ in range(3000):  # from below the 1e-9 series threshold to several turns
        w = rng.normal(size=3) * 10.0 ** rng.uniform(-12.0, 1.0)
        np.testing.assert_array_equal(so3_kernels.exp_so3(w), so3.exp_so3(w))
    np.testing.assert_array_equal(so3_kernels.exp_so3(np.zeros(3)), np.eye(3))


def test_quaternion_is_bitwise_pinocchios():
    rng = np.random.default_rng(2)
    rotations = [pin.exp3(rng.normal(size=3) * 2.0) for _ in range(2000)]
    # negative traces with each diagonal element the largest: turns near pi about each axis
    rotations += [pin.exp3(np.pi * 0.999 * np.eye(3)[i] + rng.normal(size=3) * 1e-3)
                  for i in range(3) for _ in range(50)]
    out = np.empty(4)
    for R in rotations:
        so3_kernels.quaternion_xyzw(R, out)
        np.testing.assert_array_equal(out, pin.SE3ToXYZQUAT(pin.SE3(R, np.zeros(3)))[3:])
