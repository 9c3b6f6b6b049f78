"""Named slices of a flat float vector: the one definition of a system's discrete state or
info port layout, read and written by name (never by a bare index).

Drake keeps numeric discrete state as flat vectors; abstract state would carry typed objects
but costs ~25 us per system and tick. A `VectorLayout` gives the flat vector typed fields:
`layout.get(x, "failures")`, `layout.pack(cost=..., iterations=...)`, `layout.index("held")`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from mcc_drake.errors import ConfigError

Shape = int | tuple[int, ...]


class VectorLayout:
    """Ordered named fields of a flat vector; a field of shape () or 1 is a scalar.

    fields: (name, shape) pairs in vector order; shape is an int (a (n,) block) or a tuple.
    """

    def __init__(self, fields: Sequence[tuple[str, Shape]]) -> None:
        self._slices: dict[str, slice] = {}
        self._shapes: dict[str, tuple[int, ...]] = {}
        start = 0
        for name, shape in fields:
            if name in self._slices:
                raise ConfigError(f"VectorLayout: field {name!r} defined twice")
            shape = (int(shape),) if isinstance(shape, int | np.integer) else tuple(shape)
            size = int(np.prod(shape))
            self._slices[name] = slice(start, start + size)
            self._shapes[name] = shape
            start += size
        self.size = start
        # Per field (slice, start, shape or None for a plain (n,) block, scalar): get / set /
        # pack run every tick on ~30 fields, so their per-call work is looked up once here.
        self._fields = {
            name: (sl, sl.start, None if len(self._shapes[name]) == 1 else self._shapes[name],
                   sl.stop - sl.start == 1 and self._shapes[name] in ((), (1,)))
            for name, sl in self._slices.items()}

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._slices)

    def slice(self, name: str) -> slice:
        return self._slices[name]

    def index(self, name: str) -> int:
        """Position of a scalar field."""
        sl = self._slices[name]
        if sl.stop - sl.start != 1:
            raise ConfigError(f"VectorLayout: field {name!r} is not a scalar")
        return sl.start

    def get(self, x: np.ndarray, name: str):
        """The field of x: a float for a scalar, else a view of its shape."""
        sl, start, shape, scalar = self._fields[name]
        if scalar:
            return float(x[start])
        return x[sl] if shape is None else x[sl].reshape(shape)

    def set(self, x: np.ndarray, name: str, value) -> None:
        sl, start, _, scalar = self._fields[name]
        if scalar and isinstance(value, float | int):  # bool is an int
            x[start] = value
        else:
            x[sl] = np.asarray(value, dtype=float).reshape(-1)

    def pack(self, values: Mapping[str, object] | None = None, **kw) -> np.ndarray:
        """A new vector with the given fields set (the others zero); unknown names raise."""
        x = np.zeros(self.size)
        for name, value in ({**values, **kw} if values else kw).items():
            if name not in self._fields:
                raise ConfigError(f"VectorLayout: unknown field {name!r}; known: {self.names}")
            self.set(x, name, value)
        return x

    def unpack(self, x: np.ndarray) -> dict[str, object]:
        """Every field of x by name (scalars as float, blocks as views)."""
        return {name: self.get(x, name) for name in self._slices}
