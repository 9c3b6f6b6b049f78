"""Layouts of the region-update system's vector ports (systems/contact_region_update.py),
one block per tactile limb in the system's limb order, read by name in the run log."""

from __future__ import annotations

from collections.abc import Sequence

from mcc_drake.control.vector_layout import VectorLayout


def regions_used_layout(limbs: Sequence[str]) -> VectorLayout:
    """`regions_used`: per limb the (x, y) of the 4 corners (4, 2) of the polygon in use, in
    the limb contact frame C [m] (zeros when the limb is not in contact)."""
    return VectorLayout([(limb, (4, 2)) for limb in limbs])


def region_status_layout(limbs: Sequence[str]) -> VectorLayout:
    """`region_status`: per limb the confidence [0, 1] of the region estimate and 1 when the
    polygon in use is not the planned one."""
    fields = []
    for limb in limbs:
        fields += [(f"confidence_{limb}", 1), (f"replaced_{limb}", 1)]
    return VectorLayout(fields)
