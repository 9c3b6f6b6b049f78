"""MujocoRobot: the JVRC1 simulated in MuJoCo behind the robot-side ports of docs/INTERFACES.md.

Every controller period (default 5 ms, a periodic unrestricted update) the system applies the
latest `joint_position_command` to the position servos (tau = kp (q_cmd - q) - kd qdot with
jvrc1.SERVO_GAINS), steps MuJoCo period / time_step times (default 5 x 1 ms) with the
scheduled disturbances, runs one mj_forward at the final state and stores every measurement.

State lives in the Context, never in self:
- discrete group `mujoco_state`: MuJoCo's full integration state (mjSTATE_INTEGRATION: time,
  qpos, qvel, act, warm start, ctrl, applied forces, ...);
- discrete group `measurements`: every numeric output, computed once per period at the end of
  the update (sensors and tactile sheets are not evaluated at each 1 ms step: the real sheets
  publish at 10-30 Hz and the controller reads once per period);
- abstract state: the ground-truth contact summary (wrench per limb or body, touching bodies).
The MjData on self is a scratch workspace, fully overwritten from the Context (mj_setState)
at the start of each update, so two Contexts of one system never interfere. What self keeps
is a cache: the state at which the scratch data last ran mj_forward (the end of an update),
so that an update starting from exactly that state skips the first step's mj_step1 (same
values, bit-identical physics; tests/test_sim_readout.py).

Timing: the update at t_k advances the physics from t_k to t_k + period, so after it the
outputs describe the robot one period ahead of the Drake clock (as a discrete
MultibodyPlant does); the physics time is element 0 of `mujoco_state`.

Noise is reproducible: the generator of the period starting at t_k is seeded with
(seed, round(t_k / period)), so a Context replays identically whatever else ran before.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import SimpleNamespace

import mujoco
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from mcc_drake.sim import readout_kernels
from mcc_drake.sim.disturbance import MujocoDisturbances
from mcc_drake.sim.measure_kernel import Readout
from mcc_drake.sim.mujoco_robot_index import RobotIndex, contact_dicts
from mcc_drake.sim.mujoco_tactile import MujocoTactile, TactileSimConfig
from mcc_drake.sim.robot_config import SimRobotConfig

_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


class ContactSummary(dict):
    """The ground-truth contact read-out of one period (abstract state). A new one is made at
    every update and never mutated, so Drake's state copies may share it: deepcopy returns
    the object itself (it costs ~50 us per tick otherwise)."""

    def __deepcopy__(self, memo):
        return self


@dataclass
class MujocoRobotConfig(SimRobotConfig):
    """Stepping and sensor imperfections of the simulated robot (SimRobotConfig: time_step is
    the MuJoCo physics step, it overrides the model's option.timestep), and its tactile sheets."""

    # The simulated tactile sheets (ray cast, pressure model, sensor model).
    tactile: TactileSimConfig = field(default_factory=TactileSimConfig)


def _build_model(scene: str, scene_params, robot_options) -> mujoco.MjModel:
    """The robot in a scene, from the project's MuJoCo model builder."""
    from mcc_drake.models import mujoco_model

    return mujoco_model.build_model(scene, scene_params=scene_params, robot_options=robot_options)


class MujocoRobot(LeafSystem):
    """JVRC1 in MuJoCo with position servos, IMU, foot F/T sensors and tactile sheets.

    Input: `joint_position_command` (32,) [rad], JOINT_NAMES order (unconnected: hold the
    initial posture). Outputs: see docs/INTERFACES.md "Robot-side ports" and `output_layout`.
    """

    def __init__(
        self,
        scene: str = "flat",
        *,
        scene_params=None,
        robot_options=None,
        config: MujocoRobotConfig | None = None,
        model: mujoco.MjModel | None = None,
        sheets: Mapping | None = None,
        initial_qpos: np.ndarray | None = None,
    ):
        """scene, scene_params, robot_options go to the model builder unless `model` (an
        MjModel of the robot in a scene) is given. sheets: name -> TactileSheet (default
        TACTILE_SHEETS). initial_qpos: MuJoCo qpos (default jvrc1.initial_configuration())."""
        super().__init__()
        self.config = config or MujocoRobotConfig()
        if model is None:
            model = _build_model(scene, scene_params, robot_options)
        self._model = copy.copy(model)  # owned: time_step is set on it
        self._model.opt.timestep = self.config.time_step
        self._data = mujoco.MjData(self._model)  # scratch, see the module docstring
        self._index = RobotIndex(self._model)
        self._state_size = mujoco.mj_stateSize(self._model, _STATE_SPEC)
        # mj_step = mj_step1 (position and velocity stages) + mj_step2 (actuation,
        # acceleration, constraint solve, integration) for these integrators (RK4 has no
        # split step): after _measure's mj_forward at a state, mj_step1 there recomputes the
        # same values (their inputs, the integration state, are unchanged; the new ctrl enters
        # in mj_step2), so an update that starts from that state runs mj_step2 only.
        integrators = (mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICIT,
                       mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
        self._split_step = self._model.opt.integrator in integrators
        self._forwarded: np.ndarray | None = None
        if sheets is None:
            from mcc_drake.models.tactile_layout import TACTILE_SHEETS

            sheets = TACTILE_SHEETS
        self._tactile = MujocoTactile(
            self._model, sheets, robot_bodies=self._index.robot_bodies, config=self.config.tactile
        )
        self._disturbances = MujocoDisturbances(self._model, self.config.disturbances)
        self._gyro_bias = self.config.sensors.drawn_gyro_bias(self.config.seed)
        self._layout = self._make_layout()
        self._init_readout()
        self._declare_ports_and_state(initial_qpos)

    # ---------------------------------------------------------------------------------------
    @property
    def mj_model(self) -> mujoco.MjModel:
        """The MjModel (read-only use: changing it changes every Context's physics)."""
        return self._model

    @property
    def output_layout(self) -> dict[str, slice]:
        """Numeric output name -> slice of the `measurements` state vector."""
        return dict(self._layout)

    def _make_layout(self) -> dict[str, slice]:
        sizes = {
            "joint_positions": 32,
            "joint_velocities": 32,
            "imu": 10,
            "foot_wrenches": 12,
            "true_base_pose": 7,
            "true_base_velocity": 6,
            "true_com": 3,
        }
        sizes |= {f"tactile_{n}": self._tactile.num_cells[n] for n in self._tactile.sheet_names}
        layout, start = {}, 0
        for name, size in sizes.items():
            layout[name] = slice(start, start + size)
            start += size
        return layout

    def _init_readout(self) -> None:
        """The compiled read-out's constants and views of the scratch MjData's arrays (fixed
        buffers for the MjData's lifetime; the contact arrays change size and are read per
        call)."""
        readout_kernels.warm_up()
        d, L, noise = self._data, self._layout, self.config.sensors
        self._noise = readout_kernels.PeriodNoise(self.config.seed)
        # Attribute reads of MjData / MjModel build a numpy view per call (~0.5 us each):
        # the read-outs take these views (fixed arrays: the same memory for the objects'
        # lifetime) through a namespace with the attributes they read.
        names = ("qpos", "qvel", "ctrl", "sensordata", "site_xpos", "site_xmat", "xpos", "xmat",
                 "subtree_com", "geom_xpos", "geom_xmat")
        self._views = SimpleNamespace(**{k: getattr(d, k) for k in names},
                                      geom_type=self._model.geom_type,
                                      geom_size=self._model.geom_size,
                                      geom_bodyid=self._model.geom_bodyid)
        g, a = self._index._gyro_adr, self._index._accel_adr
        # The per-step IMU samples: one slice when the accelerometer follows the gyro.
        self._imu_rows = slice(g.start, a.stop) if a.start == g.stop else None
        # Per-step inputs: motor servos' torques, pushes (none: no call between the steps).
        self._per_step = not (self._index.servo_in_model and self._disturbances.empty)
        self._stds = np.array([noise.joint_position_noise_std, noise.joint_velocity_noise_std,
                               noise.gyro_noise_std, noise.accel_noise_std])
        self._offsets = np.array([L[k].start for k in ("joint_positions", "joint_velocities",
                                                        "imu", "true_base_pose",
                                                        "true_base_velocity", "true_com")],
                                 dtype=np.int64)
        # The period's draws, in the order of the specification (Generator.normal per
        # read-out): joint q (32), qd (32), gyro (3), accelerometer (3), the noisy sheets.
        self._num_draws = 70 + self._tactile.all_sensors.num_draws
        names = self._tactile.sheet_names
        self._tactile_rows = (slice(L[f"tactile_{names[0]}"].start, L[f"tactile_{names[-1]}"].stop)
                              if names else slice(0, 0))
        self._size = L[next(reversed(L))].stop
        self._readout = Readout(self._model, self._index, self._tactile, self._views,
                                self._stds, self._offsets, L["foot_wrenches"].start,
                                self._tactile_rows.start, self._gyro_bias)

    def _declare_ports_and_state(self, initial_qpos) -> None:
        m, d = self._model, self._data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self._index.initial_qpos(m) if initial_qpos is None else initial_qpos
        self._q_hold = d.qpos[self._index.qpos_adr].copy()
        # The servos hold the initial posture from the first instant (mj_resetData zeroes
        # ctrl, which would pull every joint to 0 rad in the first measurement).
        self._index.set_servo_targets(d, self._q_hold)
        self._settle()
        measurements, contacts = self._measure(t_tick=0)
        self._mj_state_index = self.DeclareDiscreteState(self._forwarded_state())
        self._measurements_index = self.DeclareDiscreteState(measurements)
        self._contacts_index = self.DeclareAbstractState(AbstractValue.Make(contacts))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.config.control_period, 0.0, self._update)
        self.joint_position_command_port = self.DeclareVectorInputPort("joint_position_command", 32)
        ticket = {self.discrete_state_ticket(self._measurements_index)}
        self.output_ports = {}
        for name, rows in self._layout.items():
            self.output_ports[name] = self.DeclareVectorOutputPort(
                name,
                rows.stop - rows.start,
                lambda context, out, rows=rows: out.SetFromVector(
                    context.get_discrete_state(self._measurements_index).value()[rows]
                ),
                prerequisites_of_calc=ticket,
            )
        abstract_ticket = {self.abstract_state_ticket(self._contacts_index)}
        for key in ("true_contact_wrenches", "true_contact_bodies", "true_tactile_forces"):
            self.output_ports[key] = self.DeclareAbstractOutputPort(
                key,
                lambda key=key: AbstractValue.Make(contacts[key]),
                lambda context, out, key=key: out.set_value(
                    context.get_abstract_state(self._contacts_index).get_value()[key]
                ),
                prerequisites_of_calc=abstract_ticket,
            )

    def _load_state(self, context) -> bool:
        """Overwrite the scratch MjData with the Context's MuJoCo state. True when the
        scratch data already holds mj_forward at exactly this state (the end of this
        Context's previous update): the first physics step then needs only mj_step2."""
        mj_state = context.get_discrete_state(self._mj_state_index).value()
        mujoco.mj_setState(self._model, self._data, mj_state, _STATE_SPEC)
        return self._forwarded is not None and readout_kernels.same_values(self._forwarded,
                                                                            mj_state)

    def _settle(self) -> None:
        """Let the robot come to rest in its initial posture for config.settle_time, then
        restart the clock at 0: a run starts from a physical equilibrium (as a real robot
        that already stands), not from the transient of a model placed at zero penetration."""
        m, d = self._model, self._data
        for _ in range(round(self.config.settle_time / self.config.time_step)):
            mujoco.mj_step(m, d)
        d.time = 0.0

    def _get_state(self) -> np.ndarray:
        state = np.empty(self._state_size)
        mujoco.mj_getState(self._model, self._data, state, _STATE_SPEC)
        return state

    def _forwarded_state(self) -> np.ndarray:
        """The scratch data's state, right after _measure's mj_forward at it: marked as
        forwarded (see _load_state) until the next _measure."""
        state = self._get_state()
        self._forwarded = state if self._split_step else None
        return state

    # ---------------------------------------------------------------------------------------
    def set_mujoco_state(self, context, qpos: np.ndarray, qvel: np.ndarray | None = None) -> None:
        """Place the robot (MuJoCo qpos (nq,), qvel (nv,)) in `context` and refresh outputs."""
        d = self._data
        self._load_state(context)
        d.qpos[:] = qpos
        d.qvel[:] = 0.0 if qvel is None else qvel
        measurements, contacts = self._measure(t_tick=round(d.time / self.config.control_period))
        context.SetDiscreteState(self._mj_state_index, self._forwarded_state())
        context.SetDiscreteState(self._measurements_index, measurements)
        context.SetAbstractState(self._contacts_index, contacts)

    def _update(self, context, state) -> None:
        m, d, cfg = self._model, self._data, self.config
        forwarded = self._load_state(context)
        if self.joint_position_command_port.HasValue(context):
            q_cmd = self.joint_position_command_port.Eval(context)
        else:
            q_cmd = self._q_hold
        t_tick = round(d.time / cfg.control_period)
        self._index.set_servo_targets(self._views, q_cmd)  # views: its data.ctrl
        # A real IMU samples at >= 1 kHz and reports the mean rate and specific force of the
        # period (delta angle / delta velocity); a single sample at the period's end aliases
        # the servo's high-frequency vibration into a drifting orientation estimate.
        imu_sum = np.zeros(6)
        sensordata, rows = self._views.sensordata, self._imu_rows
        for i in range(cfg.substeps):
            if self._per_step:
                self._index.apply_servo_torques(d)
                self._disturbances.apply(d)
            if i == 0 and forwarded:
                mujoco.mj_step2(m, d)  # = mj_step here (see __init__)
            else:
                mujoco.mj_step(m, d)  # its sensors describe the state at the start of the step
            if i == 0:
                continue
            if rows is not None:  # = self._index.add_imu_rates(d, imu_sum)
                imu_sum += sensordata[rows]
            else:
                self._index.add_imu_rates(d, imu_sum)
        measurements, contacts = self._measure(t_tick + 1, imu_sum, cfg.substeps - 1)
        state.get_mutable_discrete_state(self._mj_state_index).set_value(self._forwarded_state())
        state.get_mutable_discrete_state(self._measurements_index).set_value(measurements)
        state.get_mutable_abstract_state(self._contacts_index).set_value(contacts)

    def _measure(self, t_tick: int, imu_sum: np.ndarray | None = None,
                 imu_samples: int = 0) -> tuple[np.ndarray, dict]:
        """Every output at the scratch MjData's state (runs one mj_forward). imu_sum: the sum
        of `imu_samples` earlier gyro+accelerometer samples of this period, averaged in.

        The noise of the period is drawn from a generator seeded with (seed, t_tick), in one
        call: joint q, qd, gyro, accelerometer, then the noisy sheets (what one
        Generator.normal(0, std) per read-out draws, scaled here)."""
        m, d = self._model, self._data
        self._forwarded = None  # see _forwarded_state
        mujoco.mj_forward(m, d)
        z = self._noise.generator(t_tick).standard_normal(self._num_draws)
        out = np.empty(self._size)
        _, W, touching, forces = self._readout.measure(d, z, imu_sum, imu_samples, out)
        wrenches, bodies = contact_dicts(self._index, W, touching)
        contacts = ContactSummary(
            true_contact_wrenches=wrenches,
            true_contact_bodies=bodies,
            true_tactile_forces=self._tactile.split(forces),
        )
        return out, contacts
