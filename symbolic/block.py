"""A closed-loop block as a CasADi Function with explicit state and parameters.

The loop's blocks (estimator, controller, compensator, allocator, plant, disturbance; see
:mod:`omnispin.toolbox.loop`) may be CasADi Functions of the form

    ``(signal_1, ..., signal_n, state, params) -> (output_1, ..., output_m, state_next)``.

:class:`CasadiBlock` pairs such a Function with its initial state and numeric parameters, so a
loop can be evaluated from Python or composed into one step Function and compiled.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

__all__ = ["CasadiBlock", "all_finite"]


def all_finite(v: ca.SX | ca.MX) -> ca.SX | ca.MX:
    """1 where every entry of ``v`` is finite, else 0: a block's guard on its inputs.

    ``|v_i| <= DBL_MAX`` is false for NaN and for infinities, in CasADi's evaluation and in its
    generated C (unless that is built with ``-ffast-math``, which lets the compiler assume the
    test away).

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> v = ca.SX.sym("v", 3)
    >>> guard = ca.Function("guard", [v], [all_finite(v)])
    >>> [int(guard(x)) for x in ([1.0, -2.0, 3.0], [1.0, np.nan, 3.0], [np.inf, 0.0, 0.0])]
    [1, 0, 0]
    """
    test = ca.fabs(v) <= np.finfo(float).max
    return ca.mmin(test) if isinstance(v, ca.MX) else ca.logic_all(test)


@dataclass(frozen=True)
class CasadiBlock:
    """A loop block as a CasADi Function with explicit state and parameters.

    Attributes
    ----------
    function
        ``(signal_1, ..., signal_n, state, params) -> (output_1, ..., output_m,
        state_next)``; ``state`` and ``params`` are column vectors (possibly empty).
    state0
        Initial state (defaults to zeros of the Function's state size).
    params
        Numeric parameters (defaults to zeros of the Function's parameter size).

    Examples
    --------
    An integrator block ``(u, state, params) -> (y, state_next)`` with ``y = s`` and
    ``s_next = s + k u``:

    >>> import casadi as ca
    >>> u, s, k = ca.SX.sym("u"), ca.SX.sym("s"), ca.SX.sym("k")
    >>> f = ca.Function("integrator", [u, s, k], [s, s + k * u], ["u", "state", "params"],
    ...                 ["y", "state_next"])
    >>> block = CasadiBlock(f, params=[0.1])
    >>> block.name, block.n_signals, block.state0.tolist(), block.params.tolist()
    ('integrator', 1, [0.0], [0.1])
    >>> y, state_next = block.function(2.0, block.state0, block.params)
    >>> float(state_next), block.with_params([0.5]).params.tolist()
    (0.2, [0.5])
    >>> CasadiBlock(ca.Function("bad", [u, s, k], [ca.vertcat(s, s)]))
    Traceback (most recent call last):
    ...
    ValueError: CasADi block 'bad': state_next has 2 entries, state has 1
    """

    function: ca.Function
    state0: np.ndarray | None = None
    params: np.ndarray | None = None
    name: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        f = self.function
        if f.n_in() < 2 or f.n_out() < 1:
            raise ValueError(
                f"CasADi block {f.name()!r} must be (signals..., state, params) -> "
                "(outputs..., state_next)"
            )
        n_state = f.numel_in(f.n_in() - 2)
        if f.numel_out(f.n_out() - 1) != n_state:
            raise ValueError(
                f"CasADi block {f.name()!r}: state_next has {f.numel_out(f.n_out() - 1)} "
                f"entries, state has {n_state}"
            )
        for attr, size in (("state0", n_state), ("params", f.numel_in(f.n_in() - 1))):
            value = getattr(self, attr)
            value = np.zeros(size) if value is None else np.asarray(value, float).ravel()
            if value.size != size:
                raise ValueError(f"CasADi block {f.name()!r}: {attr} must have {size} entries")
            object.__setattr__(self, attr, value)
        if not self.name:
            object.__setattr__(self, "name", f.name())

    @property
    def n_signals(self) -> int:
        """Number of signal inputs (without state and params)."""
        return self.function.n_in() - 2

    def with_params(self, params: np.ndarray) -> CasadiBlock:
        """The same block with other numeric parameters (e.g. another plant draw)."""
        return CasadiBlock(self.function, self.state0, params, self.name)
