"""The compiled read-out of MujocoRobot (sim/readout_kernels.py, sim/tactile_sim_kernels.py,
SheetSensors) against the numpy / MuJoCo-binding code it replaces, and the split first step."""

import mujoco
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, Sine

from mcc_drake.control import tactile as T
from mcc_drake.sim import readout_kernels as rk
from mcc_drake.sim.disturbance import ExternalForce
from mcc_drake.sim.mujoco_robot import MujocoRobot, MujocoRobotConfig, _build_model
from mcc_drake.sim.mujoco_tactile import (
    MujocoTactile,
    TactileSimConfig,
    contact_snapshot,
    contact_wrenches_W,
    robot_body_mask,
)
from mcc_drake.sim.robot_config import SensorNoiseConfig
from mcc_drake.sim.sensor_kernels import SheetSensor, SheetSensors


@pytest.mark.parametrize("raw_state", [True, False])
@pytest.mark.parametrize("seed", [0, 3, 2**32 - 1, 2**32, 2**45 + 17])
def test_period_noise_draws_what_default_rng_draws(seed, raw_state):
    noise = rk.PeriodNoise(seed)
    if not raw_state:
        noise._raw = None  # the state set through PCG64.state (the fallback)
    for t in (0, 1, 2, 199, 2**31 + 7, 2**32 - 1, 2**32 + 5, 10**13):
        expected = np.random.default_rng([seed, t])
        got = noise.generator(t)
        np.testing.assert_array_equal(got.standard_normal(40), expected.standard_normal(40))
        np.testing.assert_array_equal(got.normal(0.0, 0.3, 7), expected.normal(0.0, 0.3, 7))
        words = np.array(rk._words(seed) + rk._words(t), dtype=np.int64)
        np.testing.assert_array_equal(
            rk.seed_sequence_words(words),
            np.random.SeedSequence([seed, t]).generate_state(8, np.uint32).astype(np.int64))


def test_the_pcg64_state_on_limbs_equals_the_python_integer_one():
    rng = np.random.default_rng(3)
    out = np.empty(4, np.int64)
    for _ in range(500):
        words = rng.integers(0, 2**32, 8)
        state, inc = rk.pcg64_state(words)
        rk.pcg64_raw_state(words, rk._PCG_MULT_LIMBS, out)
        u = [int(x) for x in out.view(np.uint64)]
        assert (u[0] | u[1] << 64, u[2] | u[3] << 64) == (state, inc)


def test_period_noise_of_a_negative_seed_is_numpys_error():
    with pytest.raises(ValueError):
        rk.PeriodNoise(-1)


def test_normal_draws_are_scaled_standard_normals():
    # What MujocoRobot._measure relies on: one standard_normal call replaces the per-read-out
    # Generator.normal(0, std, n) calls, std = 0 included (it still consumes its draws).
    a = np.random.default_rng([5, 9])
    parts = [a.normal(0.0, s, n) for s, n in ((0.01, 32), (0.0, 32), (2.0, 3), (0.5, 30))]
    z = np.random.default_rng([5, 9]).standard_normal(97)
    scaled = np.concatenate([0.0 + 0.01 * z[:32], 0.0 + 0.0 * z[32:64], 0.0 + 2.0 * z[64:67],
                             0.0 + 0.5 * z[67:]])
    np.testing.assert_array_equal(np.concatenate(parts), scaled)


_BOXES = """
<mujoco>
  <option timestep="0.001" cone="{cone}"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" condim="{condim}"/>
    <body pos="0 0 0.05"><freejoint/><geom type="box" size="0.1 0.1 0.05" condim="{condim}"/>
    </body>
    <body pos="0.05 0.02 0.2" euler="10 20 30"><freejoint/>
      <geom type="box" size="0.05 0.04 0.03" condim="{condim}"/></body>
    <body pos="-0.3 0 0.05"><freejoint/><geom type="capsule" size="0.03 0.08"
      euler="0 80 0" condim="{condim}"/></body>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize("cone", ["pyramidal", "elliptic"])
@pytest.mark.parametrize("condim", [1, 3, 4, 6])
def test_contact_arrays_equal_mj_contact_force_per_contact(cone, condim):
    model = mujoco.MjModel.from_xml_string(_BOXES.format(cone=cone, condim=condim))
    data = mujoco.MjData(model)
    for _ in range(400):
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    k = data.ncon
    assert k >= 4
    F_C = np.zeros((k, 6))
    for i in range(k):
        mujoco.mj_contactForce(model, data, i, F_C[i])
    expected = contact_wrenches_W(np.asarray(data.contact.frame, dtype=float).reshape(k, 9), F_C)
    snap = contact_snapshot(model, data)
    np.testing.assert_array_equal(snap.F_2_W, expected)
    np.testing.assert_array_equal(snap.geom1, data.contact.geom[:, 0])
    np.testing.assert_array_equal(snap.body2, model.geom_bodyid[data.contact.geom[:, 1]])
    np.testing.assert_array_equal(snap.p_W, data.contact.pos)
    assert np.abs(snap.F_2_W).max() > 1.0


def test_robot_readout_equals_the_index_read_outs_with_their_noise():
    noise = SensorNoiseConfig(joint_position_noise_std=0.01, joint_velocity_noise_std=0.02,
                              gyro_noise_std=0.03, gyro_bias_std=0.01, accel_noise_std=0.2)
    robot = MujocoRobot(model=_build_model("flat", None, None),
                        config=MujocoRobotConfig(sensors=noise, seed=11))
    context = robot.CreateDefaultContext()
    simulator = Simulator(robot, context)
    simulator.AdvanceTo(0.1)
    d, idx, L = robot._data, robot._index, robot.output_layout
    imu_sum = np.array([0.1, -0.2, 0.3, 1.0, 2.0, 9.0])
    for t_tick, sum_, samples in ((21, None, 0), (22, imu_sum, 4)):
        out, _ = robot._measure(t_tick, sum_, samples)
        rng = np.random.default_rng([11, t_tick])
        q = d.qpos[idx.qpos_adr] + rng.normal(0.0, 0.01, 32)
        qd = d.qvel[idx.dof_adr] + rng.normal(0.0, 0.02, 32)
        imu = idx.imu(d)
        if samples:
            imu[4:10] = (imu[4:10] + sum_) / (samples + 1)
        imu[4:7] += robot._gyro_bias + rng.normal(0.0, 0.03, 3)
        imu[7:10] += rng.normal(0.0, 0.2, 3)
        for name, want in (("joint_positions", q), ("joint_velocities", qd), ("imu", imu),
                           ("true_base_pose", idx.base_pose(d)),
                           ("true_base_velocity", idx.base_velocity(d)),
                           ("true_com", d.subtree_com[idx.base_body])):
            np.testing.assert_allclose(out[L[name]], want, rtol=1e-15, atol=1e-15, err_msg=name)


def test_sheet_sensors_equal_each_sheets_sensor_model_with_the_same_draws():
    cal = T.TactileCalibration()
    models = [T.TactileSensorModel(noise_std=2.0),
              T.TactileSensorModel(),  # no noise: draws nothing
              T.TactileSensorModel(noise_std=3.0, dead_cells=[0, 5], stuck_cells=[3],
                                   nan_cells=[7], bias_cells=[2, 9], bias_force=4.0,
                                   stuck_value=700.0, quantization=3.0, raw_max=2000.0),
              T.TactileSensorModel(noise_std=1.0, cell_gain=list(np.linspace(0.8, 1.2, 10)))]
    sensors = [SheetSensor(f"s{i}", 10 + 2 * (i == 0), m, cal) for i, m in enumerate(models)]
    bundle = SheetSensors(sensors)
    forces = np.random.default_rng(0).uniform(-5.0, 300.0, bundle.num_cells)
    rows = np.cumsum([0] + [s.num_cells for s in sensors])
    for seed in range(3):
        rng = np.random.default_rng(seed)
        expected = np.concatenate([s.raw(forces[rows[i]:rows[i + 1]], rng)
                                   for i, s in enumerate(sensors)])
        out = np.empty(bundle.num_cells)
        bundle.raw_into(forces, np.random.default_rng(seed).standard_normal(bundle.num_draws),
                        out)
        np.testing.assert_array_equal(out, expected)
    assert bundle.num_draws == bundle.num_cells - 10


_PAD = """
<mujoco>
  <option timestep="0.001" cone="pyramidal"/>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <geom name="block" type="box" size="0.03 0.05 0.1" pos="0.02 0 0.0"/>
    <geom name="ball" type="sphere" size="0.05" pos="0.5 0.5 0.0"/>
    <body name="link" pos="0 0 0.2">
      <freejoint/>
      <geom type="box" size="0.06 0.06 0.02" mass="5"/>
    </body>
  </worldbody>
</mujoco>
"""


class _Grid:
    """A 6 x 6 sheet on the link's bottom face (outward normal -z)."""

    name, link = "pad", "link"

    def cell_positions_L(self):
        ticks = (np.arange(6) - 2.5) * 0.016
        x, y = np.meshgrid(ticks, ticks, indexing="ij")
        return np.stack([x.ravel(), y.ravel(), np.full(36, -0.02)], axis=1)

    def cell_normals_L(self):
        return np.tile([0.0, 0.0, -1.0], (36, 1))


@pytest.mark.parametrize("pressure_model", ["affine", "penetration"])
def test_compiled_sheet_forces_equal_the_numpy_specification(pressure_model):
    model = mujoco.MjModel.from_xml_string(_PAD)
    data = mujoco.MjData(model)
    tactile = MujocoTactile(model, {"pad": _Grid()}, robot_bodies=robot_body_mask(model, "link"),
                            config=TactileSimConfig(pressure_model=pressure_model))
    rng = np.random.default_rng(4)
    loaded = on_ball = 0
    for case in range(300):
        over_ball = case % 10 == 0  # a sphere: MuJoCo casts its rays (the numpy path)
        x, y = (0.5, 0.5) if over_ball else rng.uniform(-0.08, 0.12, 2)
        top = 0.05 if over_ball else 0.1
        ax, ay = rng.normal(0.0, np.deg2rad(6.0), 2) * (case % 3 != 0)
        quat = np.empty(4)
        mujoco.mju_euler2Quat(quat, np.array([ax, ay, 0.0]), "xyz")
        data.qpos[:3] = [x, y, top + 0.02 - rng.uniform(-0.0005, 0.0015)]  # mostly pressed
        data.qpos[3:7] = quat
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        snap = contact_snapshot(model, data)
        got = tactile.cell_forces(model, data, snap)["pad"]
        want = tactile.cell_forces(model, data, snap, compiled=False)["pad"]
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-9 * max(want.sum(), 1.0))
        if want.sum() > 1.0:
            loaded += 1
            on_ball += over_ball
    assert loaded > 150 and on_ball >= 10  # most poses load the sheet, the ball ones too


def test_compiled_affine_pressure_equals_the_numpy_one_on_a_line_of_cells():
    from mcc_drake.sim.mujoco_tactile import affine_pressure
    from mcc_drake.sim.tactile_sim_kernels import affine_pressure_kernel

    rng = np.random.default_rng(2)
    for u in (np.stack([np.linspace(0.0, 0.08, 6), np.zeros(6)], axis=1),  # one line: pinv
              rng.uniform(-0.05, 0.05, (30, 2))):
        for cop in (u.mean(axis=0) + 0.01, u.mean(axis=0) + [0.2, -0.1]):  # inside, outside
            p = np.empty(len(u))
            affine_pressure_kernel(u, cop[0], cop[1], 80.0, p)
            np.testing.assert_allclose(p, affine_pressure(u, cop, 80.0), rtol=1e-12,
                                       atol=1e-12)
            assert p.sum() == pytest.approx(80.0)


def _commanded_run(model, split: bool) -> tuple[np.ndarray, np.ndarray]:
    config = MujocoRobotConfig(disturbances=[ExternalForce(start=0.2, duration=0.1,
                                                           force_W=[40.0, 0.0, 0.0])])
    builder = DiagramBuilder()
    robot = builder.AddSystem(MujocoRobot(model=model, config=config))
    robot._split_step = split  # False: every step by mj_step (the forwarded mark is never set)
    robot._forwarded = robot._forwarded if split else None
    sine = builder.AddSystem(Sine(np.full(32, 0.05), np.linspace(3.0, 9.0, 32), np.zeros(32)))
    hold = builder.AddSystem(ConstantVectorSource(robot._q_hold))
    add = builder.AddSystem(Adder(2, 32))
    builder.Connect(sine.get_output_port(0), add.get_input_port(0))
    builder.Connect(hold.get_output_port(), add.get_input_port(1))
    builder.Connect(add.get_output_port(), robot.joint_position_command_port)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.6)
    context = robot.GetMyContextFromRoot(simulator.get_context())
    return (context.get_discrete_state(robot._mj_state_index).value().copy(),
            context.get_discrete_state(robot._measurements_index).value().copy())


def test_the_split_first_step_is_bitwise_the_plain_step(monkeypatch):
    model = _build_model("flat", None, None)
    calls = {"step2": 0}
    step2 = mujoco.mj_step2

    def counted(m, d):
        calls["step2"] += 1
        step2(m, d)

    monkeypatch.setattr(mujoco, "mj_step2", counted)
    split_state, split_out = _commanded_run(model, True)
    assert calls["step2"] == 120  # every update of the run (0.6 s / 5 ms) took the split step
    plain_state, plain_out = _commanded_run(model, False)
    assert calls["step2"] == 120
    np.testing.assert_array_equal(split_state, plain_state)
    np.testing.assert_array_equal(split_out, plain_out)
    # The run is not at rest: the joints follow the 0.05 rad sine commands.
    q_hold = MujocoRobot(model=model)._q_hold
    assert np.abs(split_out[:32] - q_hold).max() > 0.02
