"""2 s of JVRC1 standing on flat ground with only its joint servos, in MuJoCo and in Drake."""

import time

import mujoco
import numpy as np
import pinocchio as pin
from pydrake.systems.analysis import Simulator

from mcc_drake import conventions
from mcc_drake.models import drake_model, jvrc1, mujoco_model


def _assert_standing(q: np.ndarray) -> None:
    q0 = jvrc1.initial_configuration()
    assert np.all(np.isfinite(q))
    assert np.linalg.norm(q[:3] - q0[:3]) < 0.01  # the base barely moves
    z_B = conventions.quat_xyzw_to_matrix(q[3:7])[:, 2]
    assert z_B[2] > np.cos(np.deg2rad(2.0))  # upright
    assert np.abs(q[7:] - q0[7:]).max() < 0.02  # posture held by the servos
    model, data = jvrc1.load_pinocchio()
    pin.framesForwardKinematics(model, data, q)
    for limb in ("left_foot", "right_foot"):
        assert data.oMf[model.getFrameId(limb)].translation[2] > -0.003  # < 3 mm into the floor


def test_mujoco_standing_2s():
    model, data = mujoco_model.load_mujoco("flat")
    index = mujoco_model.robot_index(model)
    floor = model.geom("floor").id
    deepest, times = 0.0, []
    for _ in range(2000):
        t = time.perf_counter()
        mujoco.mj_step(model, data)
        times.append(time.perf_counter() - t)
        for c in data.contact[: data.ncon]:
            if floor in (c.geom1, c.geom2):
                deepest = min(deepest, c.dist)
    q, _ = index.get_pin_state(data)
    _assert_standing(q)
    assert deepest > -0.003
    # Each foot carries about half the weight: the parent pushes down on the foot.
    f_z = [data.sensor(f"{s}_force").data[2] for s in ("lfsensor", "rfsensor")]
    assert np.allclose(f_z, -0.5 * (jvrc1.TOTAL_MASS - 3.0) * 9.81, rtol=0.1)
    assert data.sensor("imu_accel").data[2] > 9.7
    print(f"MuJoCo median step {1e3 * np.median(times):.3f} ms")


def test_drake_standing_2s():
    m = drake_model.build_plant("flat")
    diagram = m.builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = m.plant.GetMyMutableContextFromRoot(context)
    x_d = drake_model.desired_state(jvrc1.initial_joint_vector())
    m.plant.get_desired_state_input_port(m.robot).FixValue(plant_context, x_d)
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    t = time.perf_counter()
    simulator.AdvanceTo(2.0)
    elapsed = time.perf_counter() - t
    q = conventions.drake_to_pin_q(m.plant.GetPositions(plant_context, m.robot))
    _assert_standing(q)
    print(f"Drake mean step {elapsed / 2.0:.3f} ms")
