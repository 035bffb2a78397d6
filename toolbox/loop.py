"""The closed loop as blocks, shared by every vehicle (thesis Fig. 5.2).

One control step of a flight calls the blocks in this order::

    estimate    = estimator(measurement)                       sensor data -> state estimate
    command     = controller(reference, estimate, dt)          e.g. the desired wrench W_des
    command     = compensator(command, estimate=..., t=...)    W_des -> W_cmd (identity default)
    allocation  = allocator(command)                           W_cmd -> actuator command u
    # then, at every integration step until the next control step:
    wrench      = plant(u, history, state)                     true actuation h*(u) (5.3)
    w_dist      = disturbance(t, state)                        contact / external wrench (0)
    state       = rigid body (7.1) advanced with wrench + w_dist

GP compensation is a compensator, MPC is a controller, contact is a disturbance. What the
signals hold is the vehicle's business (:mod:`omnispin.symbolic.omav_loop` documents the Omav's
layouts); the protocols below fix how blocks are called.

**Any block may be a Python callable or a CasADi block.** A Python block is called as the
protocol says and may keep its own state; an object with ``reset()`` is reset when a flight
starts. A :class:`CasadiBlock` is a CasADi Function with explicit state and parameters,

    ``(signal_1, ..., signal_n, state, params) -> (output_1, ..., output_m, state_next)``,

with its initial state and numeric parameters. Python loops call it through
:class:`BlockRunner`; loops made only of CasADi blocks are composed into one step Function
and compiled for batches of flights (:mod:`omnispin.solvers.batch`).

Examples
--------
A compensator that adds a constant torque, as a CasADi block:

>>> import casadi as ca
>>> import numpy as np
>>> from omnispin.toolbox.loop import BlockRunner, CasadiBlock
>>> w = ca.SX.sym("W_des", 6)
>>> s = ca.SX.sym("state", 0)
>>> c = ca.SX.sym("params", 6)
>>> torque = np.array([0, 0, 0, 0, 0, 0.1])
>>> offset = CasadiBlock(ca.Function("offset", [w, s, c], [w + c, s]), params=torque)
>>> wrench_cmd, = BlockRunner(offset)(np.zeros(6))
>>> wrench_cmd.tolist()
[0.0, 0.0, 0.0, 0.0, 0.0, 0.1]
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np
from omnispin.symbolic.block import CasadiBlock
from omnispin.symbolic.errors import ParameterError

__all__ = [
    "Allocator",
    "BlockRunner",
    "NumericFunction",
    "BlockTimer",
    "CasadiBlock",
    "Compensator",
    "Controller",
    "Disturbance",
    "Estimator",
    "Plant",
    "import_attribute",
    "reset_block",
]


def import_attribute(spec: str, expected: str) -> Any:
    """What a command line's ``MODULE:NAME`` names: the attribute ``NAME`` of ``MODULE``.

    How a user's plant or trajectory comes in (``--plant``, ``--trajectory``); ``expected``
    says what ``spec`` may be, for the error when it is not ``MODULE:NAME``.

    Raises
    ------
    ValueError
        If ``spec`` is not ``MODULE:NAME``, the module does not import or has no ``NAME``.

    Examples
    --------
    >>> import_attribute("math:pi", "MODULE:NAME")
    3.141592653589793
    >>> import_attribute("pi", "one of nominal, default or MODULE:FUNCTION")
    Traceback (most recent call last):
    ...
    ValueError: must be one of nominal, default or MODULE:FUNCTION (got 'pi')
    >>> import_attribute("math:tau_", "MODULE:NAME")
    Traceback (most recent call last):
    ...
    ValueError: module 'math' has no attribute 'tau_'
    """
    module_name, sep, attribute = spec.partition(":")
    if not sep or not module_name or not attribute:
        raise ValueError(f"must be {expected} (got {spec!r})")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"cannot import module {module_name!r} ({exc})") from None
    obj = getattr(module, attribute, None)
    if obj is None:
        raise ValueError(f"module {module_name!r} has no attribute {attribute!r}")
    return obj


@runtime_checkable
class Estimator(Protocol):
    """Sensor data of one control step to the state estimate.

    Examples
    --------
    A Python estimator may keep its own state; an object with ``reset()`` is reset when a
    flight starts (:func:`reset_block`). A first-order low-pass filter of a scalar sensor:

    >>> class LowPass:
    ...     def __init__(self, alpha):
    ...         self.alpha, self.x = alpha, 0.0
    ...     def reset(self):
    ...         self.x = 0.0
    ...     def __call__(self, measurement):
    ...         self.x += self.alpha * (measurement - self.x)
    ...         return self.x
    >>> estimator = LowPass(0.5)
    >>> isinstance(estimator, Estimator), [estimator(1.0) for _ in range(3)]  # 1 - 0.5^k
    (True, [0.5, 0.75, 0.875])
    """

    def __call__(self, measurement: Any) -> Any:
        """Return the estimate after ``measurement``."""
        ...


@runtime_checkable
class Controller(Protocol):
    """Reference and estimate to the command (the Omav's desired wrench ``W_des^B``).

    Examples
    --------
    Any callable ``controller(reference, estimate, dt)`` plugs in, e.g. a PD law on a
    position and a velocity:

    >>> import numpy as np
    >>> K = np.array([4.0, 2.0])  # gains on the position and the velocity error
    >>> pd = lambda reference, estimate, dt: np.atleast_1d(-K @ (estimate - reference))
    >>> isinstance(pd, Controller)
    True
    >>> pd(np.array([1.0, 0.0]), np.array([0.5, 0.1]), 0.004)  # -(4 (-0.5) + 2 (0.1))
    array([1.8])
    """

    def __call__(self, reference: Any, estimate: Any, dt: float) -> np.ndarray:
        """Return the command for a control period of ``dt`` seconds."""
        ...


@runtime_checkable
class Compensator(Protocol):
    """Desired to commanded wrench, ``W_des -> W_cmd = W_des + dW`` (5.15).

    Examples
    --------
    A compensator that adds a known residual ``dW`` (here 0.5 N of missing lift), taking the
    loop's ``estimate`` and ``t`` as keywords it need not use:

    >>> import numpy as np
    >>> dW = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    >>> offset = lambda wrench_des, **context: wrench_des + dW
    >>> isinstance(offset, Compensator)
    True
    >>> offset(np.array([0.0, 0.0, 39.24, 0.0, 0.0, 0.0]), estimate=None, t=0.0).tolist()
    [0.0, 0.0, 39.74, 0.0, 0.0, 0.0]
    """

    def __call__(self, wrench_des: np.ndarray, **context: Any) -> np.ndarray:
        """Return ``W_cmd``; ``context`` may hold ``estimate`` and ``t``."""
        ...


@runtime_checkable
class Allocator(Protocol):
    """Commanded wrench to actuator commands, ``u = sat(n(W_cmd))`` (5.8), with a status.

    Examples
    --------
    The Omav's pseudo-inverse allocator is one; its result holds ``u`` and the ``status``:

    >>> import numpy as np
    >>> from omnispin.solvers.allocation import PinvAllocator, actuation
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> allocator = PinvAllocator(omav)
    >>> hover = np.array([0.0, 0.0, omav.mass * omav.gravity, 0.0, 0.0, 0.0])
    >>> result = allocator(hover)
    >>> isinstance(allocator, Allocator), result.status, result.u.shape
    (True, 'exact', (18,))
    >>> bool(np.allclose(actuation(result.u, omav), hover))  # h(u) = W_cmd
    True
    """

    def __call__(self, wrench_cmd: np.ndarray) -> Any:
        """Return a result with the command ``u`` and a ``status``."""
        ...


@runtime_checkable
class Plant(Protocol):
    """The true actuation: body wrench from the command, its history and the state (5.3).

    Examples
    --------
    A plant whose rotors give 10 % less thrust than the model ``h`` (5.2) assumes; a static
    plant ignores the command history and the state:

    >>> import numpy as np
    >>> from omnispin.solvers.allocation import PinvAllocator, actuation
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> weak = lambda u, history, state: 0.9 * actuation(u, omav)
    >>> u = PinvAllocator(omav)(np.array([0.0, 0.0, omav.mass * omav.gravity, 0, 0, 0])).u
    >>> isinstance(weak, Plant), round(float(weak(u, None, np.zeros(13))[2]), 3)  # 0.9 m g
    (True, 35.316)
    """

    def __call__(self, u: np.ndarray, history: Any, state: np.ndarray) -> np.ndarray:
        """Return the wrench acting over the next integration step."""
        ...


@runtime_checkable
class Disturbance(Protocol):
    """External wrench on the rigid body (contact, wind), ``w_dist`` of (7.1), body frame.

    Examples
    --------
    A gust of 1.5 N along body x from ``t = 1 s`` on:

    >>> import numpy as np
    >>> gust = lambda t, state: np.array([1.5 if t >= 1.0 else 0.0, 0, 0, 0, 0, 0])
    >>> isinstance(gust, Disturbance)
    True
    >>> float(gust(0.5, np.zeros(13))[0]), float(gust(2.0, np.zeros(13))[0])  # f_dist^B x
    (0.0, 1.5)
    """

    def __call__(self, t: float, state: np.ndarray) -> np.ndarray:
        """Return ``(f_dist^B, tau_dist^B)`` acting over the next integration step."""
        ...


def reset_block(block: Any) -> None:
    """Call ``block.reset()`` if the block has one.

    Examples
    --------
    >>> class Counter:
    ...     def __init__(self):
    ...         self.calls = 0
    ...     def reset(self):
    ...         self.calls = 0
    ...     def __call__(self, measurement):
    ...         self.calls += 1
    ...         return measurement
    >>> counter = Counter()
    >>> _ = counter(1.0), counter(2.0)
    >>> counter.calls
    2
    >>> reset_block(counter)
    >>> counter.calls
    0
    >>> reset_block(lambda measurement: measurement)  # no reset(): nothing to do
    """
    reset = getattr(block, "reset", None)
    if callable(reset):
        reset()


class NumericFunction:
    """Repeated numeric evaluation of a CasADi Function with little call overhead.

    A plain call converts every argument to a ``DM`` (tens of microseconds per call); a
    Function with dense inputs and outputs is evaluated here through its buffer interface
    (:meth:`casadi.Function.buffer`) into preallocated arrays instead, with the same
    results. Other Functions fall back to the plain call.

    Parameters
    ----------
    function
        The Function; ``self(*args)`` returns its outputs as flat arrays (column-major).

    Examples
    --------
    The same outputs as a plain call, flattened column-major:

    >>> import casadi as ca
    >>> import numpy as np
    >>> x = ca.SX.sym("x", 2)
    >>> f = ca.Function("f", [x], [ca.horzcat(x, 2 * x), ca.sumsqr(x)])
    >>> outer, norm2 = NumericFunction(f)([3.0, 4.0])
    >>> outer.tolist(), norm2.tolist()  # columns x and 2 x, then |x|^2
    ([3.0, 4.0, 6.0, 8.0], [25.0])
    >>> bool(np.array_equal(outer, np.asarray(f([3.0, 4.0])[0]).ravel(order="F")))
    True
    """

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        f = function
        dense = all(f.sparsity_in(i).is_dense() for i in range(f.n_in())) and all(
            f.sparsity_out(i).is_dense() for i in range(f.n_out())
        )
        self._buffer = None
        if dense:
            self._args = [np.zeros(f.numel_in(i)) for i in range(f.n_in())]
            self._res = [np.zeros(f.numel_out(i)) for i in range(f.n_out())]
            buffer, self._trigger = f.buffer()
            for i, a in enumerate(self._args):
                buffer.set_arg(i, memoryview(a))
            for i, r in enumerate(self._res):
                buffer.set_res(i, memoryview(r))
            self._buffer = buffer  # keeps the memory views alive

    def __call__(self, *args: Any) -> list[np.ndarray]:
        """The outputs for ``args``, as flat NumPy arrays."""
        if self._buffer is None:
            out = self.function(*args)
            out = out if isinstance(out, (list, tuple)) else [out]
            return [np.asarray(o, dtype=float).ravel(order="F") for o in out]
        for i, (a, value) in enumerate(zip(self._args, args, strict=True)):
            flat = np.asarray(value, dtype=float).ravel(order="F")
            if flat.size != a.size:
                raise ParameterError(self.function.name_in(i), f"must have {a.size} entries "
                                     f"(got {flat.size})")  # fmt: skip
            a[:] = flat
        self._trigger()
        return [r.copy() for r in self._res]


class BlockRunner:
    """Calls a :class:`CasadiBlock` from Python, keeping its state between calls.

    ``runner(*signals)`` returns the block's outputs as a list of NumPy arrays (column
    vectors flattened) and stores ``state_next``; ``reset()`` restores ``state0``.

    Examples
    --------
    An integrator block ``y = s``, ``s_next = s + k u`` with ``k = 0.1``: the runner carries
    the state from call to call:

    >>> import casadi as ca
    >>> from omnispin.toolbox.loop import CasadiBlock
    >>> u, s, k = ca.SX.sym("u"), ca.SX.sym("s"), ca.SX.sym("k")
    >>> integrator = CasadiBlock(ca.Function("integrator", [u, s, k], [s, s + k * u]),
    ...                          params=[0.1])
    >>> runner = BlockRunner(integrator)
    >>> [round(float(runner(1.0)[0][0]), 6) for _ in range(3)]
    [0.0, 0.1, 0.2]
    >>> runner.reset()
    >>> runner.state.tolist()
    [0.0]
    """

    def __init__(self, block: CasadiBlock) -> None:
        self.block = block
        self.function = NumericFunction(block.function)
        self.reset()

    def reset(self) -> None:
        """Restore the initial state."""
        self.state = self.block.state0.copy()

    def __call__(self, *signals: Any) -> list[np.ndarray]:
        """Evaluate one step of the block."""
        out = self.function(*signals, self.state, self.block.params)
        self.state = out[-1]
        return out[:-1]


class BlockTimer:
    """Wall-clock seconds spent in each named block, per control step.

    Examples
    --------
    >>> timer = BlockTimer(("controller", "allocator"))
    >>> timer.call("controller", lambda reference, estimate, dt: reference - estimate, 3.0,
    ...            1.0, dt=0.004)
    2.0
    >>> times = timer.arrays()
    >>> times["controller"].shape, times["allocator"].shape, bool(times["controller"][0] >= 0)
    ((1,), (0,), True)
    """

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.samples: dict[str, list[float]] = {name: [] for name in names}

    def call(self, name: str, block: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """Call ``block`` and record its duration under ``name``."""
        start = time.perf_counter()
        out = block(*args, **kwargs)
        self.samples[name].append(time.perf_counter() - start)
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        """Recorded durations per block [s]."""
        return {name: np.asarray(values) for name, values in self.samples.items()}
