"""ContactRegionUpdate: replaces planned contact polygons by the tactile contact regions.

Section III-A / IV-C of the paper: when the rectangle of loaded cells differs much from the
planned polygon, its 4 corners replace the polygon's vertices in eq. 1 and 7 (MPC and wrench
distribution). The rule itself is control/tactile.py `region_update`; this system applies it
per tactile limb and rewrites the contact plan.
"""

import dataclasses
from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from mcc_drake.control.tactile import (
    ContactRegion,
    RegionUpdateConfig,
    RegionUpdateState,
    region_update,
    transform_points,
    vertices_to_frame,
)

# Discrete state per limb: [replacing, decided, corners_C (4 x 3)].
_STATE_SIZE = 14


def _find_contact(plan, limb: str):
    for contact in plan.contacts:
        if contact.limb == limb:
            return contact
    return None


def replace_polygon(plan, polygons_W: dict[str, np.ndarray], memo: dict | None = None):
    """A copy of the contact plan whose constraints of the given limbs (now and along the
    horizon) have the given world-frame vertices instead of the planned ones.

    memo: optional content-keyed cache of replaced constraints (a latched region gives the
    same constraint every tick; rebuilding its friction pyramids each tick is wasted work)."""
    if not polygons_W:
        return plan
    memo = {} if memo is None else memo
    if len(memo) > 256:
        memo.clear()

    seen: dict[int, object] = {}  # the horizon repeats the same constraint objects

    def swap(constraint):
        V = polygons_W.get(constraint.name)
        if V is None:
            return constraint
        hit = seen.get(id(constraint))
        if hit is not None:
            return hit
        ridges = None if constraint.ridges_C is None else np.asarray(constraint.ridges_C).tobytes()
        key = (constraint.name, constraint.mu, constraint.num_ridges, constraint.max_ridge_force,
               np.asarray(constraint.R_WC).tobytes(), ridges, np.asarray(V).tobytes())
        if key not in memo:
            memo[key] = dataclasses.replace(constraint, vertices_W=V)
        seen[id(constraint)] = memo[key]
        return memo[key]

    contacts = [dataclasses.replace(c, constraint=swap(c.constraint)) for c in plan.contacts]
    horizon = [[swap(c) for c in knot] for knot in plan.horizon_contacts]
    return dataclasses.replace(plan, contacts=contacts, horizon_contacts=horizon)


class ContactRegionUpdate(LeafSystem):
    """Applies the region-update rule to every tactile limb of the plan.

    Inputs: `contact_plan` (abstract ContactPlan) and, per tactile limb, `contact_region_<limb>`
    (abstract ContactRegion from that limb's ContactEstimator, corners in the limb contact frame
    C). Output `contact_plan` (abstract): the input plan with the polygon of every limb whose
    region replaces the planned one; `regions_used` (8 per limb): the (x, y) of the 4 corners
    of the polygon in use, in C [m], for logging (zeros when the limb is not in contact).

    The rule decides per contact phase: the first decision is taken at the first tick with
    t >= config.start_time (t: this system's Context time, the scenario / simulation clock
    that starts at 0 with the run, not the motion clock that starts at controller_start) at
    which the limb is fully in contact (plan weight 1), and the state
    resets when the limb leaves contact, so a later contact phase is decided anew.
    Discrete state (14 per limb), periodic update at `period`.
    """

    def __init__(self, limbs: Sequence[str], config: RegionUpdateConfig | None = None, *,
                 period: float) -> None:
        super().__init__()
        self._limbs = tuple(limbs)
        self._config = config or RegionUpdateConfig()
        # Content-keyed memo of replaced constraints: a pure function of its key, shared by
        # every Context without leaking state between them.
        self._memo: dict = {}
        self.contact_plan_input = self.DeclareAbstractInputPort(
            "contact_plan", AbstractValue.Make(object()))
        self.region_inputs = {
            limb: self.DeclareAbstractInputPort(
                f"contact_region_{limb}", AbstractValue.Make(ContactRegion.empty()))
            for limb in self._limbs
        }
        self._state = self.DeclareDiscreteState(_STATE_SIZE * len(self._limbs))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        deps = {self.contact_plan_input.ticket(), self.xd_ticket()}
        self.contact_plan_output = self.DeclareAbstractOutputPort(
            "contact_plan", lambda: AbstractValue.Make(object()), self._calc_plan,
            prerequisites_of_calc=deps)
        self.regions_used_output = self.DeclareVectorOutputPort(
            "regions_used", 8 * len(self._limbs), self._calc_regions,
            prerequisites_of_calc=deps)

    @property
    def limbs(self) -> tuple[str, ...]:
        return self._limbs

    @property
    def config(self) -> RegionUpdateConfig:
        return self._config

    def _limb_state(self, x: np.ndarray, i: int) -> RegionUpdateState:
        s = x[_STATE_SIZE * i : _STATE_SIZE * (i + 1)]
        replacing = bool(s[0] > 0.5)
        return RegionUpdateState(replacing, bool(s[1] > 0.5),
                                 s[2:].reshape(4, 3).copy() if replacing else None)

    def _update(self, context, discrete_state) -> None:
        plan = self.contact_plan_input.Eval(context)
        x = discrete_state.get_mutable_vector().get_mutable_value()
        for i, limb in enumerate(self._limbs):
            contact = _find_contact(plan, limb)
            block = x[_STATE_SIZE * i : _STATE_SIZE * (i + 1)]
            if contact is None or contact.weight <= 0.0:
                block[:] = 0.0  # out of contact: the next contact phase decides anew
                continue
            if contact.weight < 1.0 or contact.constraint.num_vertices != 4:
                continue
            if self._config.mode == "off" or (self._config.mode == "once" and block[1] > 0.5):
                continue  # decided for this contact phase: no need to estimate the region
            region = self.region_inputs[limb].Eval(context)
            planned_C = vertices_to_frame(contact.constraint.vertices_W, contact.X_WC)
            state, _ = region_update(self._limb_state(x, i), region, planned_C,
                                     context.get_time(), self._config)
            block[0], block[1] = float(state.replacing), float(state.decided)
            block[2:] = state.corners_C.ravel() if state.replacing else 0.0

    def _replacements_W(self, context, plan) -> dict[str, np.ndarray]:
        x = context.get_discrete_state_vector().value()
        out = {}
        for i, limb in enumerate(self._limbs):
            state = self._limb_state(x, i)
            contact = _find_contact(plan, limb) if state.replacing else None
            if contact is not None:
                out[limb] = transform_points(contact.X_WC, state.corners_C)
        return out

    def _calc_plan(self, context, output) -> None:
        plan = self.contact_plan_input.Eval(context)
        output.set_value(replace_polygon(plan, self._replacements_W(context, plan), self._memo))

    def _calc_regions(self, context, output: BasicVector) -> None:
        plan = self.contact_plan_input.Eval(context)
        x = context.get_discrete_state_vector().value()
        out = np.zeros(8 * len(self._limbs))
        for i, limb in enumerate(self._limbs):
            contact = _find_contact(plan, limb)
            if contact is None:
                continue
            state = self._limb_state(x, i)
            V_C = state.corners_C if state.replacing else vertices_to_frame(
                contact.constraint.vertices_W, contact.X_WC)
            if V_C.shape[0] == 4:
                out[8 * i : 8 * i + 8] = V_C[:, :2].ravel()
        output.SetFromVector(out)
