import numpy as np

from mcc_drake.control.so3 import inverse_transform, transform_wrench
from mcc_drake.systems.foot_wrench_converter import FootWrenchConverter


def test_transform_wrench_round_trip_and_moment_arm():
    rng = np.random.default_rng(0)
    from mcc_drake.control.so3 import exp_so3

    X = np.eye(4)
    X[:3, :3] = exp_so3(rng.normal(size=3))
    X[:3, 3] = rng.normal(size=3)
    w = rng.normal(size=6)
    np.testing.assert_allclose(transform_wrench(inverse_transform(X), transform_wrench(X, w)), w,
                               atol=1e-12)
    # A pure force at B's origin has moment p_AB x f about A.
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 0.1]
    out = transform_wrench(T, np.array([0, 0, 0, 10.0, 0, 0]))
    np.testing.assert_allclose(out, [0, 1.0, 0, 10.0, 0, 0])


def test_standing_foot_reading_maps_to_sole_frame():
    conv = FootWrenchConverter()
    ctx = conv.CreateDefaultContext()
    # 300 N up in the (world-aligned, upright) sensor frame on each foot, no moment.
    w = np.array([0, 0, 0, 0, 0, 300.0] * 2)
    conv.foot_wrenches_input.FixValue(ctx, w)
    for limb in ("left_foot", "right_foot"):
        w_C = conv.measured_wrench_outputs[limb].Eval(ctx)
        # Sole frame z points out of the sole (down): the floor pushes along -z_C.
        assert abs(w_C[5] + 300.0) < 1e-6, w_C
        # The line of action passes through the sensor: the CoP in C is the sensor's (x, y).
        p_CS = conv._X_CS[limb][:3, 3]
        cop = np.array([-w_C[1] / w_C[5], w_C[0] / w_C[5]])
        np.testing.assert_allclose(cop, p_CS[:2], atol=1e-9)
        assert abs(p_CS[2]) > 0.05  # the sensor sits above the sole
