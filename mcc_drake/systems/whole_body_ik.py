"""WholeBodyIK: kinematic targets -> joint position command theta^c (METHOD.md §8)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from mcc_drake.control import ik_kernels
from mcc_drake.control.ik import (
    IK_INFO,
    IkState,
    LimbTask,
    WholeBodyIk,
    WholeBodyIkConfig,
    ik_state_layout,
    ik_step,
)
from mcc_drake.control.kinematics import RobotKinematics
from mcc_drake.errors import ConfigError


def _finite(a) -> bool:
    return bool(np.isfinite(np.asarray(a, float)).all())


def limb_tasks(compliance_poses, contact_plan, known_limbs) -> dict[str, LimbTask] | None:
    """Every planned limb at its compliance pose (or its plan target when the damping stage
    gives none), weighted as a contact or a swing limb by the plan, swing limbs with their
    velocity feed-forward. Limbs without a plan target are left free. None if a target is
    non-finite."""
    tasks: dict[str, LimbTask] = {}
    poses = compliance_poses or {}
    targets = getattr(contact_plan, "limb_targets", None) or {}
    for limb in poses:
        if limb not in known_limbs:
            raise ConfigError(f"WholeBodyIK: unknown limb {limb!r}; known: {sorted(known_limbs)}")
    # Contacts being made: their plan weight blends the task weights (control/ik.py).
    blends = {c.limb: float(c.weight) for c in getattr(contact_plan, "contacts", None) or ()
              if getattr(c, "ramping_in", False)}
    for limb, target in targets.items():
        in_contact = bool(target.in_contact)
        X_WL = poses.get(limb, target.X_WL)
        V_WL = None if in_contact else np.asarray(target.V_WL, float)
        tasks[limb] = LimbTask(np.asarray(X_WL, float), V_WL, in_contact,
                               bool(getattr(target, "track_position", True)),
                               blends.get(limb, 1.0) if in_contact else 1.0)
    for limb, task in tasks.items():
        if limb not in known_limbs:
            raise ConfigError(f"WholeBodyIK: unknown limb {limb!r}; known: {sorted(known_limbs)}")
        if not _finite(task.X_WC) or (task.V_WC is not None and not _finite(task.V_WC)):
            return None
    return tasks


class WholeBodyIK(LeafSystem):
    """Velocity-based whole-body IK, integrating the commanded configuration q^c each tick.

    Inputs: `desired_centroidal_state` (12,) [c m, base rpy rad, v_c m/s, omega_W rad/s] (x^d),
    `compliance_poses` (abstract dict limb -> X_WL (4,4), contact limbs' targets),
    `contact_plan` (abstract ContactPlan; .limb_targets limb -> LimbTarget(X_WL, V_WL, A_WL,
    in_contact)), `estimated_configuration` (nq,) Pinocchio q (first tick: q^c starts there;
    then the base of q^c floats, optionally re-anchored by `base_reanchor_gain`).
    Outputs: `joint_position_command` (n,) [rad] JOINT_NAMES order, always within the URDF
    limits and finite (non-finite inputs hold the last command); `ik_info` (IK_INFO.size,)
    named slices IK_INFO (control/ik.py); `commanded_base_state` (6,) [rpy rad, omega_W
    rad/s] of q^c's base (`commanded_base_state`: the orientation the servos hold, read by
    the stabilizer's angular feedback).
    State: an IkState in the named slices of `ik_state_layout` (q^c, initialized, ik_info,
    base angular velocity of the last tick);
    each tick is `ik_step`. Outputs read the state (a zero-order hold).
    """

    def __init__(
        self,
        config: WholeBodyIkConfig | None = None,
        *,
        period: float,
        kinematics: RobotKinematics | None = None,
        q_initial: np.ndarray | None = None,
    ) -> None:
        super().__init__()
        ik_kernels.warm_up()  # no compile at the first tick of a real-time run
        self._config = config or WholeBodyIkConfig()
        self._kin = kinematics or RobotKinematics.jvrc1()
        if q_initial is None:
            from mcc_drake.models import jvrc1

            q_initial = jvrc1.initial_configuration()
        q_initial = np.asarray(q_initial, float)
        self._ik = WholeBodyIk(self._kin, self._kin.joints(q_initial), self._config,
                               period=period)
        nq, n = self._kin.model.nq, self._kin.num_joints
        self._layout = ik_state_layout(nq)
        self._q_c, self._info = self._layout.slice("q_c"), self._layout.slice("info")
        self._initialized = self._layout.index("initialized")
        self._base_omega = self._layout.slice("base_omega")
        self._state = self.DeclareDiscreteState(
            self._layout.pack(q_c=self._ik.clamp_to_limits(q_initial)))
        self.DeclarePeriodicDiscreteUpdateEvent(self._ik.period, 0.0, self._update)

        self.desired_centroidal_state_input = self.DeclareVectorInputPort(
            "desired_centroidal_state", 12
        )
        self.compliance_poses_input = self.DeclareAbstractInputPort(
            "compliance_poses", AbstractValue.Make({})
        )
        self.contact_plan_input = self.DeclareAbstractInputPort(
            "contact_plan", AbstractValue.Make(None)
        )
        self.estimated_configuration_input = self.DeclareVectorInputPort(
            "estimated_configuration", nq
        )
        self.joint_position_command_output = self.DeclareVectorOutputPort(
            "joint_position_command",
            n,
            self._calc_command,
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.ik_info_output = self.DeclareVectorOutputPort(
            "ik_info", IK_INFO.size, self._calc_info, prerequisites_of_calc={self.xd_ticket()}
        )
        self.commanded_base_state_output = self.DeclareVectorOutputPort(
            "commanded_base_state", 6, self._calc_base_state,
            prerequisites_of_calc={self.xd_ticket()},
        )

    def kinematics(self) -> RobotKinematics:
        return self._kin

    def state(self, context) -> IkState:
        """The IK state held in context (views: do not modify)."""
        x = context.get_discrete_state(self._state).get_value()
        g = self._layout.get
        return IkState(g(x, "q_c"), g(x, "initialized") > 0.0, g(x, "info"), g(x, "base_omega"))

    def _update(self, context, discrete_state) -> None:
        limbs = limb_tasks(
            self.compliance_poses_input.Eval(context),
            self.contact_plan_input.Eval(context),
            self._kin.limb_frame_id,
        )
        new = ik_step(self._ik, self.state(context),
                      x_d=self.desired_centroidal_state_input.Eval(context),
                      q_est=self.estimated_configuration_input.Eval(context), limbs=limbs)
        x = discrete_state.get_mutable_vector(self._state).get_mutable_value()
        x[self._q_c] = new.q_c  # every field of the layout, in place
        x[self._initialized] = float(new.initialized)
        x[self._info] = new.info
        x[self._base_omega] = new.base_omega_W

    def _calc_command(self, context, output: BasicVector) -> None:
        x = context.get_discrete_state(self._state).get_value()
        output.SetFromVector(self._kin.joints(self._layout.get(x, "q_c")))

    def _calc_base_state(self, context, output: BasicVector) -> None:
        # commanded_base_state (its specification) compiled: ik_kernels.base_state.
        x = context.get_discrete_state(self._state).get_value()
        R_WB = np.ascontiguousarray(self._kin.base_pose(self._layout.get(x, "q_c"))[1])
        out = np.empty(6)
        ik_kernels.base_state(R_WB, np.array(self._layout.get(x, "base_omega")), out)
        output.SetFromVector(out)

    def _calc_info(self, context, output: BasicVector) -> None:
        x = context.get_discrete_state(self._state).get_value()
        output.SetFromVector(self._layout.get(x, "info"))
