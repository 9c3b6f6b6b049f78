"""FootWrenchConverter: foot F/T readings -> wrenches in the feet's contact (sole) frames."""

import numpy as np
import pinocchio as pin
from pydrake.systems.framework import BasicVector, LeafSystem

from mcc_drake.control.so3 import inverse_transform, transform_wrench
from mcc_drake.models import jvrc1

# F/T sensor frame of each foot in the URDF, in the order of the `foot_wrenches` port.
FOOT_SENSORS = (("left_foot", "lfsensor"), ("right_foot", "rfsensor"))


def sole_from_sensor_transforms() -> dict[str, np.ndarray]:
    """X_CS (4x4) of each foot: the F/T sensor frame S in the sole contact frame C.

    Both frames are fixed on the ankle link, so any configuration gives the same transform.
    """
    model, data = jvrc1.load_pinocchio()
    pin.framesForwardKinematics(model, data, jvrc1.initial_configuration())
    out = {}
    for limb, sensor in FOOT_SENSORS:
        link, X_LC = jvrc1.LIMB_FRAMES[limb]
        X_WL = data.oMf[model.getFrameId(link)].homogeneous
        X_WS = data.oMf[model.getFrameId(sensor)].homogeneous
        out[limb] = inverse_transform(X_WL @ np.asarray(X_LC)) @ X_WS
    return out


class FootWrenchConverter(LeafSystem):
    """Re-expresses the feet F/T wrenches in each sole's contact frame C (z out of the sole).

    Input `foot_wrenches` (12,): [left (moment, force), right (moment, force)] in the sensor
    frames about their origins [N m, N] (robot-side port). Outputs `measured_wrench_left_foot`
    and `measured_wrench_right_foot` (6,): the same wrenches in C about C's origin, as the
    DampingController expects (a foot pressing on the floor has force z < 0 in C).
    Stateless, feed-through. NaN readings pass through as NaN (the damping stage ignores them).
    """

    def __init__(self) -> None:
        super().__init__()
        self._X_CS = sole_from_sensor_transforms()
        self.foot_wrenches_input = self.DeclareVectorInputPort("foot_wrenches", 12)
        self.measured_wrench_outputs = {}
        for i, (limb, _) in enumerate(FOOT_SENSORS):
            self.measured_wrench_outputs[limb] = self.DeclareVectorOutputPort(
                f"measured_wrench_{limb}", 6,
                lambda context, output, limb=limb, i=i: self._calc(context, output, limb, i),
                prerequisites_of_calc={self.foot_wrenches_input.ticket()},
            )

    def _calc(self, context, output: BasicVector, limb: str, i: int) -> None:
        w_S = self.foot_wrenches_input.Eval(context)[6 * i : 6 * i + 6]
        output.SetFromVector(transform_wrench(self._X_CS[limb], w_S))
