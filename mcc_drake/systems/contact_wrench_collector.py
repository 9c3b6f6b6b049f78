"""ContactWrenchCollector: per-limb measured contact wrenches -> one map for ContactSequence."""

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from mcc_drake.errors import ConfigError


class ContactWrenchCollector(LeafSystem):
    """Gathers the measured wrench of each listed limb into the map that ContactSequence's
    touch-down detection reads (METHOD.md §9).

    Inputs `measured_wrench_<limb>` (6,) [moment about C's origin [N m]; force [N]] in the
    limb's contact frame C, applied by the environment on the robot (FootWrenchConverter,
    ContactEstimator). Output `measured_contact_wrenches` (abstract dict limb -> (6,) copy of
    the same wrench). A limb left out of `limbs` has no measurement for the sequence: its
    contacts keep the nominal timing (no early or late touch-down). Stateless, feed-through.
    """

    def __init__(self, limbs: tuple[str, ...]) -> None:
        super().__init__()
        if len(set(limbs)) != len(limbs):
            raise ConfigError(f"ContactWrenchCollector: limbs {limbs} contain a repeat")
        self._limbs = tuple(limbs)
        self.measured_wrench_inputs = {
            limb: self.DeclareVectorInputPort(f"measured_wrench_{limb}", 6)
            for limb in self._limbs
        }
        self.measured_contact_wrenches_output = self.DeclareAbstractOutputPort(
            "measured_contact_wrenches", lambda: AbstractValue.Make({}), self._calc,
            prerequisites_of_calc={p.ticket() for p in self.measured_wrench_inputs.values()}
            or {self.nothing_ticket()},
        )

    @property
    def limbs(self) -> tuple[str, ...]:
        return self._limbs

    def _calc(self, context, output: AbstractValue) -> None:
        # A vector port's Eval is already a new float64 array (a copy of the upstream value).
        output.set_value({limb: port.Eval(context)
                          for limb, port in self.measured_wrench_inputs.items()})
