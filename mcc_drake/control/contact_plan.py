"""The contact plan: what ContactSequence hands to the other systems each tick
(docs/INTERFACES.md "The contact plan"), and its touch-down state.

Produced by `control/motion.py` `plan_at`; read by the MPC (horizon_contacts, x_ref), the
wrench distributor and the damping stage (contacts), the IK (limb_targets) and the estimator
(anchor_W). Poses are of the limb's contact frame L in W (z = outward skin normal).
"""

from dataclasses import dataclass

import numpy as np

from mcc_drake.control.contact import ContactConstraint


@dataclass(frozen=True)
class TouchDown:
    """An early touch-down: the `command`-th command of `limb` touched down at `time`."""

    limb: str
    command: int
    # [s] detection time.
    time: float
    # (4, 4) swing pose at detection, the contact pose from then on.
    X_WL: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class SequenceState:
    """The touch-down state of a ContactSequence (kept in its Context): the detected
    touch-downs (early, on time or late), and the contacts still waiting for a late one,
    as (limb, command) pairs."""

    touchdowns: tuple[TouchDown, ...] = ()
    pending: tuple[tuple[str, int], ...] = ()

    def __deepcopy__(self, memo) -> "SequenceState":
        # Frozen and made of tuples of frozen records: a copy is the object itself. Drake
        # clones abstract state (copy.deepcopy) twice per period for the unrestricted update.
        return self


@dataclass
class PlannedContact:
    limb: str
    # Planned polygon at the planned pose, world frame.
    constraint: ContactConstraint
    # [0, 1], ramps over ramp_duration at contact start / end.
    weight: float
    # (4, 4) planned pose of the limb's contact frame in W.
    X_WC: np.ndarray
    tactile: bool
    # True while the contact is being made (its weight ramps up from its touch-down); the IK
    # then blends the limb's task weights from the swing's to the contact's with `weight`.
    ramping_in: bool = False


@dataclass
class LimbTarget:
    # (4, 4) target pose of the limb's contact frame in W.
    X_WL: np.ndarray
    # (6,) [omega; v] in W [rad/s, m/s].
    V_WL: np.ndarray
    # (6,) [omega_dot; a] in W [rad/s^2, m/s^2].
    A_WL: np.ndarray
    in_contact: bool
    # False: only the orientation of the limb is a target (LimbCommand.orientation_only).
    track_position: bool = True


@dataclass
class ContactPlan:
    """The output of ContactSequence (docs/INTERFACES.md). Treat every array as read-only."""

    # [s] the time the plan is for.
    t: float
    contacts: list[PlannedContact]
    # One list per MPC knot l = 0..N-1 at t + l dt (empty = flight).
    horizon_contacts: list[list[ContactConstraint]]
    # (N+1, 12) [c, rpy, v, omega] per knot; the velocities are zero (piecewise-constant ref).
    x_ref: np.ndarray
    limb_targets: dict[str, LimbTarget]
    # (3,) [m] planned-force-weighted average of the planned contact points.
    anchor_W: np.ndarray
