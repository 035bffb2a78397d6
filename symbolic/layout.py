"""Named layouts of flat vectors: states, inputs, parameters and loop signals.

A :class:`Layout` gives each named entry of a flat vector its slice, so code takes
``x[STATE["omega"]]`` instead of ``x[10:13]``. The same slices index NumPy arrays (on their
last axis with ``x[..., STATE["omega"]]``) and CasADi column vectors.

Examples
--------
>>> import numpy as np
>>> state = Layout(("p", 3), ("v", 3), ("q", 4), ("omega", 3))
>>> state.size, state["q"]
(13, slice(6, 10, None))
>>> x = np.arange(13.0)
>>> x[state["omega"]]
array([10., 11., 12.])
>>> state.pack(p=[0, 0, 1], v=np.zeros(3), q=[1, 0, 0, 0], omega=np.zeros(3))[:4]
array([0., 0., 1., 0.])
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np
from omnispin.symbolic.errors import ParameterError

__all__ = ["Layout", "grouped_layout"]


class Layout:
    """Names and sizes of the consecutive blocks of a flat vector.

    Parameters
    ----------
    *entries
        ``(name, size)`` pairs, or bare names for entries of size one, in vector order.

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> signal = Layout(("F", 3), ("M", 3), "t")
    >>> signal.names, signal.size, signal.index("t"), signal.width("M")
    (('F', 'M', 't'), 7, 6, 3)
    >>> x = np.arange(7.0)
    >>> signal.split(x)["M"], bool(np.array_equal(signal.pack(signal.split(x)), x))
    (array([3., 4., 5.]), True)
    >>> w = ca.SX.sym("w", 7)
    >>> signal.vertcat(signal.split(w))  # the same slices on a CasADi vector
    SX([w_0, w_1, w_2, w_3, w_4, w_5, w_6])
    >>> Layout("a", ("a", 2))
    Traceback (most recent call last):
    ...
    ValueError: duplicate layout entry 'a'

    ``pack`` fills an entry from as many numbers as it holds (or one number), and names an
    entry given another number of them:

    >>> signal.pack(F=[0.0, 0.0, 39.24], M=0.0, t=1.5).tolist()
    [0.0, 0.0, 39.24, 0.0, 0.0, 0.0, 1.5]
    >>> signal.pack(F=[0.0, 39.24], M=0.0, t=1.5)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: F: must have 3 entries (got 2)
    """

    def __init__(self, *entries: tuple[str, int] | str) -> None:
        self._slices: dict[str, slice] = {}
        start = 0
        for entry in entries:
            name, size = (entry, 1) if isinstance(entry, str) else entry
            if name in self._slices:
                raise ValueError(f"duplicate layout entry {name!r}")
            if size < 0:
                raise ValueError(f"layout entry {name!r} has negative size {size}")
            self._slices[name] = slice(start, start + size)
            start += size
        self.size = start

    @classmethod
    def from_names(cls, names: Iterable[str]) -> Layout:
        """A layout of scalar entries, e.g. from a tuple of parameter names."""
        return cls(*names)

    @property
    def names(self) -> tuple[str, ...]:
        """Entry names in vector order."""
        return tuple(self._slices)

    def __getitem__(self, name: str) -> slice:
        """Slice of the entry ``name``."""
        try:
            return self._slices[name]
        except KeyError:
            raise KeyError(f"no entry {name!r} in layout {self.names}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._slices

    def __len__(self) -> int:
        return self.size

    def __repr__(self) -> str:
        parts = ", ".join(f"{n}:{s.stop - s.start}" for n, s in self._slices.items())
        return f"Layout({parts})"

    def index(self, name: str) -> int:
        """Position of a scalar entry."""
        s = self[name]
        if s.stop - s.start != 1:
            raise ValueError(f"layout entry {name!r} is not a scalar")
        return s.start

    def width(self, name: str) -> int:
        """Size of the entry ``name``."""
        s = self[name]
        return s.stop - s.start

    def split(self, vector: Any) -> dict[str, Any]:
        """The entries of ``vector`` by name (NumPy: along the last axis; CasADi: rows)."""
        if isinstance(vector, (ca.SX, ca.MX, ca.DM)):
            return {name: vector[s] for name, s in self._slices.items()}
        array = np.asarray(vector)
        return {name: array[..., s] for name, s in self._slices.items()}

    def pack(self, values: Mapping[str, Any] | None = None, **named: Any) -> np.ndarray:
        """A NumPy vector from its entries; every entry must be given."""
        values = {**(values or {}), **named}
        missing = [name for name in self._slices if name not in values]
        if missing:
            raise ValueError(f"missing layout entries {missing}")
        out = np.empty(self.size)
        for name, s in self._slices.items():
            flat = np.asarray(values[name], dtype=float).ravel()
            width = s.stop - s.start
            if flat.size not in (1, width):  # one number fills an entry
                raise ParameterError(name, f"must have {width} entries (got {flat.size})")
            out[s] = flat
        return out

    def vertcat(self, values: Mapping[str, Any]) -> ca.SX | ca.MX:
        """A CasADi column vector from its entries, in layout order."""
        return ca.vertcat(*(values[name] for name in self._slices))


def grouped_layout(names: Sequence[str], **groups: Sequence[str]) -> Layout:
    """A layout of ``names`` whose runs of consecutive names listed in ``groups`` are blocks.

    Every name not in a group is a scalar entry of its own name; a group must list
    consecutive names in their order, so the layout cannot drift from the name tuple.

    Examples
    --------
    >>> grouped_layout(("a", "x1", "x2", "b"), x=("x1", "x2"))
    Layout(a:1, x:2, b:1)
    """
    names = tuple(names)
    entries: list[tuple[str, int]] = []
    owner = {member: group for group, members in groups.items() for member in members}
    i = 0
    while i < len(names):
        group = owner.get(names[i])
        if group is None:
            entries.append((names[i], 1))
            i += 1
            continue
        members = tuple(groups[group])
        if names[i : i + len(members)] != members:
            raise ValueError(f"group {group!r} is not a run of consecutive names: {members}")
        entries.append((group, len(members)))
        i += len(members)
    return Layout(*entries)
