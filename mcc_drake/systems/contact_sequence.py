"""ContactSequence: the motion file played over time -> the contact plan (METHOD.md §9)."""

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiscreteValues,
    EventStatus,
    LeafSystem,
)

from mcc_drake.control import so3_kernels
from mcc_drake.control.contact_plan import ContactPlan, SequenceState, TouchDown
from mcc_drake.control.motion import Motion, plan_at
from mcc_drake.control.touch_down import detect_touch_down
from mcc_drake.errors import ConfigError

_ROW = 18  # state numbers per swing (see ContactSequence)


class ContactSequence(LeafSystem):
    """Outputs the ContactPlan of a motion at the current time (docs/INTERFACES.md).

    Input `measured_contact_wrenches` (abstract dict limb -> (6,) [moment; force] [N m, N],
    the wrench applied on the robot, in the limb's contact frame C about C's origin, as the
    ContactEstimator / FootWrenchConverter give it; optional): every `period` [s] a swinging
    limb is detected as touched down early when its swing has at most 0.2 s left, its swing pose
    is within 5 cm of the target and its normal force -f_z(C) >= 50 N (the motion file's
    `touch_down` section); with late touch-down handling on, a limb that reads no contact at
    its swing end waits for it (control/motion_file.py TouchDownSpec). The touch-down state lives
    in the Context as a discrete vector of 18 numbers per swing of the motion, [detection time
    (NaN: none); X_WL row-major (16); waiting for a late touch-down (0/1)]
    (sequence_state() decodes it into a SequenceState): a discrete update is simultaneous with
    the other stages' updates, whereas an unrestricted one at the same instant would run first
    and invalidate every cached output of the diagram (each would be computed twice a tick).

    Output `contact_plan` (abstract ContactPlan): plan_at(motion, t - start_time, horizon,
    horizon_dt, state); it depends on time and the state only, so it adds no feed-through.
    The motion clock starts at `start_time` [s] (e.g. after the settle time of a scenario);
    before it the plan of motion time 0 is held, with a static horizon.
    """

    def __init__(
        self,
        motion: Motion,
        *,
        horizon: int,
        horizon_dt: float,
        period: float,
        start_time: float = 0.0,
    ) -> None:
        super().__init__()
        so3_kernels.warm_up()  # the swings' compiled rotations: no compile at the first tick
        if horizon < 1 or not horizon_dt > 0.0 or not period > 0.0 or not start_time >= 0.0:
            raise ConfigError(
                f"ContactSequence: need horizon >= 1 (got {horizon}), horizon_dt > 0 s (got "
                f"{horizon_dt}), period > 0 s (got {period}), start_time >= 0 s (got {start_time})"
            )
        self._motion = motion
        self._horizon = int(horizon)
        self._horizon_dt = float(horizon_dt)
        self._start_time = float(start_time)
        self._period = float(period)
        self.measured_contact_wrenches_input = self.DeclareAbstractInputPort(
            "measured_contact_wrenches", AbstractValue.Make({})
        )
        self._swings = [(s.limb, s.command) for s in motion.nominal.swings]
        self._state_index = self.DeclareDiscreteState(
            BasicVector(self._encode(SequenceState())))
        self._decoded: tuple[bytes, SequenceState] = (b"", SequenceState())
        model = plan_at(motion, 0.0, self._horizon, self._horizon_dt)
        self.contact_plan_output = self.DeclareAbstractOutputPort(
            "contact_plan",
            lambda: AbstractValue.Make(model),
            self._calc_contact_plan,
            prerequisites_of_calc={
                self.time_ticket(),
                self.discrete_state_ticket(self._state_index),
            },
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._detect_touch_down)

    @property
    def motion(self) -> Motion:
        return self._motion

    def motion_time(self, context: Context) -> float:
        """[s] time along the motion."""
        return max(context.get_time() - self._start_time, 0.0)

    def sequence_state(self, context: Context) -> SequenceState:
        x = context.get_discrete_state(self._state_index).value()
        key = x.tobytes()
        if key != self._decoded[0]:
            self._decoded = (key, self._decode(x))
        return self._decoded[1]

    def touch_down_log(self, context: Context) -> list[dict]:
        """One entry per add-swing of the motion: limb, command index, planned touch-down
        `planned_s` and detected `detected_s` (simulation clock [s]; None: not detected), and
        `kind`: "early", "on time" (late handling saw the force at the swing end), "late",
        "waiting" (still approaching) or "nominal" (no decision: the contact starts at the
        swing end as planned; no measurement, late handling off, or the swing has not ended)."""
        state = self.sequence_state(context)
        found = {(d.limb, d.command): d.time for d in state.touchdowns}
        out = []
        for swing in self._motion.nominal.swings:
            key = (swing.limb, swing.command)
            t = found.get(key)
            if t is not None:
                kind = ("early" if t < swing.end - 1e-9 else
                        "late" if t > swing.end + 1e-9 else "on time")
            else:
                kind = "waiting" if key in state.pending else "nominal"
            out.append({"limb": swing.limb, "command": swing.command,
                        "planned_s": swing.end + self._start_time,
                        "detected_s": None if t is None else t + self._start_time,
                        "kind": kind})
        return out

    def _encode(self, state: SequenceState) -> np.ndarray:
        x = np.full((len(self._swings), _ROW), np.nan)
        x[:, 17] = 0.0
        for d in state.touchdowns:
            i = self._swings.index((d.limb, d.command))
            x[i, 0] = d.time
            x[i, 1:17] = np.asarray(d.X_WL, float).ravel()
        for key in state.pending:
            x[self._swings.index(key), 17] = 1.0
        return x.ravel()

    def _decode(self, x: np.ndarray) -> SequenceState:
        rows = x.reshape(len(self._swings), _ROW)
        found = [(rows[i, 0], i) for i in range(len(self._swings)) if np.isfinite(rows[i, 0])]
        touchdowns = []
        for t, i in sorted(found):  # detection order, as detect_touch_down appends them
            limb, command = self._swings[i]
            X = tuple(map(tuple, rows[i, 1:17].reshape(4, 4)))
            touchdowns.append(TouchDown(limb, command, float(t), X))
        pending = tuple(self._swings[i] for i in range(len(self._swings)) if rows[i, 17] > 0.5)
        return SequenceState(tuple(touchdowns), pending)

    def _calc_contact_plan(self, context: Context, output: AbstractValue) -> None:
        plan: ContactPlan = plan_at(
            self._motion,
            self.motion_time(context),
            self._horizon,
            self._horizon_dt,
            self.sequence_state(context),
        )
        if context.get_time() < self._start_time:
            # Before the start the robot stands still: the horizon shows no motion either
            # (the estimator calibrates on a static robot, the MPC does not anticipate).
            plan = dataclasses.replace(
                plan,
                horizon_contacts=[plan.horizon_contacts[0]] * len(plan.horizon_contacts),
                x_ref=np.repeat(plan.x_ref[:1], len(plan.x_ref), axis=0),
            )
        output.set_value(plan)

    def _detect_touch_down(self, context: Context, discrete: DiscreteValues) -> EventStatus:
        if not self.measured_contact_wrenches_input.HasValue(context):
            return EventStatus.DidNothing()
        normal_forces = {}
        for limb, wrench_C in self.measured_contact_wrenches_input.Eval(context).items():
            f_n = -float(wrench_C[5])
            if math.isfinite(f_n):  # a NaN reading never triggers a touch-down
                normal_forces[limb] = f_n
        current = self.sequence_state(context)
        # The state decided in this update is what the plan uses from the next tick on: decide
        # for that time, so that the tick at a swing's end already plans a contact that waits
        # for a late touch-down (deciding at this tick's time would show the nominal contact
        # there for one tick).
        t_next = max(context.get_time() + self._period - self._start_time, 0.0)
        new = detect_touch_down(self._motion, current, t_next, normal_forces)
        if new is current:
            return EventStatus.DidNothing()
        discrete.get_mutable_vector(self._state_index).SetFromVector(self._encode(new))
        return EventStatus.Succeeded()
