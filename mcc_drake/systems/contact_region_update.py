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

from mcc_drake.control.region_layout import region_status_layout, regions_used_layout
from mcc_drake.control.tactile import (
    ContactRegion,
    RegionUpdateConfig,
    RegionUpdateState,
    region_update,
    transform_points,
    vertices_to_frame,
)
from mcc_drake.models.tactile_layout import TACTILE_SHEETS

# Discrete state per limb: [replacing, decided, has corners, corners_C (4 x 3), confidence,
# time at full weight [s]].
_STATE_SIZE = 17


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
    region replaces the planned one; `regions_used` (named slices `regions_used_layout`,
    control/region_layout.py: a (4, 2) block per limb): the (x, y) of the 4 corners of the
    polygon in use, in C [m], for logging (zeros when the limb is not in contact).

    Optional inputs `sheet_trust_<limb>` (1,) in [0, 1] (systems/sheet_health.py): below 1
    the sheet is degraded and the limb uses its planned polygon for the rest of the phase
    (unconnected: trusted). Output `region_status` (named slices `region_status_layout`):
    per limb the confidence of the estimate at the decision ("once") or now ("continuous"),
    and 1 when the polygon in use is not the planned one.

    The rule decides per contact phase (control/tactile_region.py): "once" decides when the
    limb has been at full plan weight for config.settle_time and t >= config.start_time (t:
    this system's Context time, the scenario / simulation clock that starts at 0 with the
    run, not the motion clock that starts at controller_start), from the settled region; the
    state resets when the limb leaves contact, so a later contact phase is decided anew.
    Discrete state (17 per limb), periodic update at `period`.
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
        self.trust_inputs = {
            limb: self.DeclareVectorInputPort(f"sheet_trust_{limb}", 1) for limb in self._limbs
        }
        self._period = period
        self._min_width = {
            limb: self._config.min_width_pitches * TACTILE_SHEETS[limb].pitch
            if limb in TACTILE_SHEETS else 0.0 for limb in self._limbs
        }
        self._state = self.DeclareDiscreteState(_STATE_SIZE * len(self._limbs))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        deps = {self.contact_plan_input.ticket(), self.xd_ticket()}
        self.contact_plan_output = self.DeclareAbstractOutputPort(
            "contact_plan", lambda: AbstractValue.Make(object()), self._calc_plan,
            prerequisites_of_calc=deps)
        self._regions_layout = regions_used_layout(self._limbs)
        self._status_layout = region_status_layout(self._limbs)
        self.regions_used_output = self.DeclareVectorOutputPort(
            "regions_used", self._regions_layout.size, self._calc_regions,
            prerequisites_of_calc=deps)
        self.region_status_output = self.DeclareVectorOutputPort(
            "region_status", self._status_layout.size, self._calc_status,
            prerequisites_of_calc={self.xd_ticket()})

    @property
    def limbs(self) -> tuple[str, ...]:
        return self._limbs

    @property
    def config(self) -> RegionUpdateConfig:
        return self._config

    def _limb_state(self, x: np.ndarray, i: int) -> RegionUpdateState:
        s = x[_STATE_SIZE * i : _STATE_SIZE * (i + 1)]
        corners = s[3:15].reshape(4, 3).copy() if s[2] > 0.5 else None
        return RegionUpdateState(bool(s[0] > 0.5), bool(s[1] > 0.5), corners, float(s[15]),
                                 float(s[16]))

    def _trust(self, context, limb: str) -> float:
        port = self.trust_inputs[limb]
        return float(port.Eval(context)[0]) if port.HasValue(context) else 1.0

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
            if self._config.mode == "off":
                continue
            trust = self._trust(context, limb)
            if self._config.mode == "once" and block[1] > 0.5 and (trust >= 1.0 or block[0] < 0.5):
                block[16] += self._period  # decided for this phase: no need for the region
                continue
            region = self.region_inputs[limb].Eval(context)
            planned_C = vertices_to_frame(contact.constraint.vertices_W, contact.X_WC)
            force_now = region.instantaneous_force
            state, _ = region_update(
                self._limb_state(x, i), region, planned_C, context.get_time(), self._config,
                dt=self._period, min_width=self._min_width[limb], trust=trust,
                instantaneous_force=None if not np.isfinite(force_now) else force_now)
            block[0], block[1] = float(state.replacing), float(state.decided)
            block[2] = float(state.corners_C is not None)
            block[3:15] = state.corners_C.ravel() if state.corners_C is not None else 0.0
            block[15], block[16] = state.confidence, state.full_weight_time

    def _replacements_W(self, context, plan) -> dict[str, np.ndarray]:
        x = context.get_discrete_state_vector().value()
        out = {}
        for i, limb in enumerate(self._limbs):
            state = self._limb_state(x, i)
            contact = _find_contact(plan, limb) if state.corners_C is not None else None
            if contact is not None:
                out[limb] = transform_points(contact.X_WC, state.corners_C)
        return out

    def _calc_plan(self, context, output) -> None:
        plan = self.contact_plan_input.Eval(context)
        output.set_value(replace_polygon(plan, self._replacements_W(context, plan), self._memo))

    def _calc_regions(self, context, output: BasicVector) -> None:
        plan = self.contact_plan_input.Eval(context)
        x = context.get_discrete_state_vector().value()
        out = np.zeros(self._regions_layout.size)
        for i, limb in enumerate(self._limbs):
            contact = _find_contact(plan, limb)
            if contact is None:
                continue
            state = self._limb_state(x, i)
            V_C = state.corners_C if state.corners_C is not None else vertices_to_frame(
                contact.constraint.vertices_W, contact.X_WC)
            if V_C.shape[0] == 4:
                self._regions_layout.set(out, limb, V_C[:, :2])
        output.SetFromVector(out)

    def _calc_status(self, context, output: BasicVector) -> None:
        x = context.get_discrete_state_vector().value()
        out = np.zeros(self._status_layout.size)
        for i, limb in enumerate(self._limbs):
            state = self._limb_state(x, i)
            self._status_layout.set(out, f"confidence_{limb}", state.confidence)
            self._status_layout.set(out, f"replaced_{limb}", float(state.corners_C is not None))
        output.SetFromVector(out)
