"""The true plant of the Omav: the actuation ``h*(u) = h(u) + eta(u)`` of (5.3).

The simulator calls a plant once per integration step as ``plant(u_cmd, history, state)`` and
integrates the rigid body (5.1)/(7.1) with the returned body wrench ``W^B`` held over the step.
Users may supply their own plant (:func:`as_plant`):

* a Python callable ``f(u) -> W`` (static actuation) or ``f(u, history, state) -> W``
  (dynamic effects: ``history`` is a :class:`CommandHistory`, ``state`` the 13-vector
  ``(p^E, v^E, q, omega_BE^B)``);
* a CasADi Function with one input ``u`` (18) or three inputs ``u`` (18), ``U`` (18 x K, the
  last K commands, oldest first, the current one last) and ``x`` (13); its first output is
  ``W`` (6);
* a :class:`~omnispin.toolbox.loop.CasadiBlock` ``(u, x, dt, state, params) -> (W,
  state_next)`` with explicit actuator state (:mod:`omnispin.symbolic.omav_plant`).

An object with a ``reset()`` method is reset at the start of every simulation. Plants with a
CasADi form (:meth:`casadi_block`: the nominal plant, :class:`DefaultMismatch`, a static
CasADi Function, a CasADi block) also fly in the compiled batched simulator.

:class:`DefaultMismatch` is the shipped true plant, built from the causes of model-plant
mismatch the thesis names (conclusions; Part B1 sections 4.2 and 6.1; Part B2 section 4).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from omnispin.solvers.allocation import actuation
from omnispin.symbolic.omav import N_ACTUATORS, N_ARMS, N_ROTORS, N_STATES
from omnispin.symbolic.omav_plant import (
    MISMATCH_PARAMETERS,
    MISMATCH_STATE,
    mismatch_plant,
    nominal_plant,
)
from omnispin.toolbox.loop import BlockRunner, CasadiBlock, Plant, import_attribute
from omnispin.toolbox.omav.params import MISMATCH_PRESETS, OmavParams

__all__ = [
    "PLANTS",
    "BlockPlant",
    "CallablePlant",
    "CasadiPlant",
    "CommandHistory",
    "DefaultMismatch",
    "NominalPlant",
    "Plant",
    "PlantError",
    "as_plant",
    "load_plant",
]


class PlantError(ValueError):
    """A true plant given by the user failed in flight, or returned no finite wrench.

    A ``ValueError`` (what the adapters raised before it had its own class); the ``omnispin``
    command prints it as one line, ``omnispin: error: --plant: MESSAGE``, with exit status 2,
    whichever command flew the plant (``omav fly``, ``omav learn``, a study's ``--plant``).

    Examples
    --------
    >>> error = PlantError("the plant <function f> failed: table out of range")
    >>> isinstance(error, ValueError), str(error)
    (True, 'the plant <function f> failed: table out of range')
    """


@dataclass(frozen=True)
class CommandHistory:
    """The recent actuator commands, as seen by a plant at simulation time ``t``.

    A plant with dynamics (the true ``h*`` of (5.3)) may depend on the commands ``u_cmd`` of
    (5.8) it received before the current one.

    Attributes
    ----------
    t
        Current simulation time [s].
    dt
        Integration step: the wrench returned is held for this long [s].
    times
        Issue times of the commands, oldest first, shape (K,).
    commands
        The commands, oldest first, the current one last, shape (K, 18).

    Examples
    --------
    A plant one command late reads the previous command, here the hover command, while the
    current one is zero:

    >>> import numpy as np
    >>> from omnispin.solvers.allocation import PinvAllocator, actuation
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> hover = PinvAllocator(omav)(np.array([0, 0, omav.mass * omav.gravity, 0, 0, 0])).u
    >>> history = CommandHistory(
    ...     t=0.004, dt=0.001, times=np.array([0.0, 0.004]), commands=np.vstack([hover, 0 * hover])
    ... )
    >>> late = CallablePlant(lambda u, history, state: actuation(history.commands[-2], omav))
    >>> round(float(late(history.commands[-1], history, np.zeros(13))[2]), 2)  # m g [N]
    39.24
    """

    t: float
    dt: float
    times: np.ndarray
    commands: np.ndarray


class NominalPlant:
    """The plant without mismatch, ``h*(u) = h(u)`` (5.2): what the allocation assumes.

    Parameters
    ----------
    params
        The vehicle, whose actuation model ``h`` the plant is.

    Examples
    --------
    The plant produces the wrench the allocation asked for, and so does its CasADi block:

    >>> import numpy as np
    >>> from omnispin.solvers.allocation import PinvAllocator
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> wrench = np.array([1.0, -0.5, omav.mass * omav.gravity, 0.1, 0.0, -0.2])
    >>> u = PinvAllocator(omav)(wrench).u
    >>> history = CommandHistory(0.0, 0.001, np.zeros(1), u[None, :])
    >>> plant = NominalPlant(omav)
    >>> bool(np.allclose(plant(u, history, np.zeros(13)), wrench))
    True
    >>> block = BlockPlant(plant.casadi_block())
    >>> bool(np.allclose(block(u, history, np.zeros(13)), wrench))
    True
    """

    def __init__(self, params: OmavParams) -> None:
        self.params = params

    def casadi_block(self) -> CasadiBlock:
        """The plant as a CasADi block (:func:`omnispin.symbolic.omav_plant.nominal_plant`)."""
        return CasadiBlock(nominal_plant(), params=self.params.vector())

    def __call__(self, u: np.ndarray, history: CommandHistory, state: np.ndarray) -> np.ndarray:
        """Return ``h(u)``."""
        return actuation(u, self.params)


class CallablePlant:
    """Adapter for a user's Python callable ``f(u)`` or ``f(u, history, state)``.

    Examples
    --------
    A static plant with 10 % less thrust than the model, and a callable that is no plant:

    >>> import numpy as np
    >>> from omnispin.solvers.allocation import PinvAllocator, actuation
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> u = PinvAllocator(omav)(np.array([0, 0, omav.mass * omav.gravity, 0, 0, 0])).u
    >>> history = CommandHistory(0.0, 0.001, np.zeros(1), u[None, :])
    >>> weak = CallablePlant(lambda u: 0.9 * actuation(u, omav))
    >>> weak.dynamic, round(float(weak(u, history, np.zeros(13))[2]), 3)  # 0.9 m g
    (False, 35.316)
    >>> CallablePlant(lambda u: u)(u, history, np.zeros(13))  # returns u, not W
    Traceback (most recent call last):
    ...
    omnispin.toolbox.omav.plant.PlantError: a plant must return a finite 6-vector wrench
    """

    def __init__(self, function: Callable[..., Any]) -> None:
        arity = _arity(function)
        if arity is None:
            raise ValueError(
                f"a plant must be callable as f(u) or f(u, history, state); {function!r} is not"
            )
        self.function = function
        self.dynamic = arity == 3

    def reset(self) -> None:
        """Reset the wrapped object if it can be reset."""
        reset = getattr(self.function, "reset", None)
        if callable(reset):
            reset()

    def __call__(self, u: np.ndarray, history: CommandHistory, state: np.ndarray) -> np.ndarray:
        """Evaluate the wrapped callable and check its output."""
        try:
            out = self.function(u, history, state) if self.dynamic else self.function(u)
        except Exception as exc:  # a user's plant: report what failed, not a traceback
            raise PlantError(f"the plant {self.function!r} failed: {exc}") from exc
        return _check_wrench(out)


class CasadiPlant:
    """Adapter for a CasADi Function ``W = f(u)`` or ``W = f(u, U, x)``.

    A static Function of ``u`` alone also has a CasADi block form (:meth:`casadi_block`);
    the history form ``f(u, U, x)`` flies in the Python loop only.

    Examples
    --------
    A plant with 10 % less thrust than the model's actuation map ``h(u, p)``:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.solvers.allocation import PinvAllocator
    >>> from omnispin.symbolic.omav import actuation_map
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> u = ca.SX.sym("u", 18)
    >>> weak = CasadiPlant(ca.Function("weak", [u], [0.9 * actuation_map()(u, omav.vector())]))
    >>> u_hover = PinvAllocator(omav)(np.array([0, 0, omav.mass * omav.gravity, 0, 0, 0])).u
    >>> history = CommandHistory(0.0, 0.001, np.zeros(1), u_hover[None, :])
    >>> round(float(weak(u_hover, history, np.zeros(13))[2]), 3)  # 0.9 m g
    35.316
    >>> CasadiPlant(actuation_map())  # two inputs (u, p)
    Traceback (most recent call last):
    ...
    ValueError: a CasADi plant takes 1 input (u) or 3 inputs (u, U, x)
    """

    def __init__(self, function: ca.Function) -> None:
        n_in = function.n_in()
        if n_in not in (1, 3):
            raise ValueError("a CasADi plant takes 1 input (u) or 3 inputs (u, U, x)")
        if function.size_in(0) != (N_ACTUATORS, 1):
            raise ValueError(f"the input u of a CasADi plant must be {N_ACTUATORS} x 1")
        if function.size1_out(0) * function.size2_out(0) != 6:
            raise ValueError("the first output of a CasADi plant must be the 6-vector W")
        self.function = function
        self.history_length = 0
        if n_in == 3:
            rows, self.history_length = function.size_in(1)
            if rows != N_ACTUATORS or self.history_length < 1:
                raise ValueError(f"the input U of a CasADi plant must be {N_ACTUATORS} x K")
            if function.size_in(2) != (N_STATES, 1):
                raise ValueError(f"the input x of a CasADi plant must be {N_STATES} x 1")

    def casadi_block(self) -> CasadiBlock:
        """The static plant as a block ``(u, x, dt, state, params) -> (W, state_next)``."""
        if self.history_length:
            raise ValueError(
                "a CasADi plant of the command history f(u, U, x) flies in the Python loop "
                "only; give the compiled simulator a CasadiBlock with explicit state"
            )
        u, x, dt = ca.SX.sym("u", N_ACTUATORS), ca.SX.sym("x", N_STATES), ca.SX.sym("dt")
        state, params = ca.SX.sym("state", 0), ca.SX.sym("params", 0)
        f = self.function.expand() if self.function.is_a("MXFunction") else self.function
        wrench = ca.reshape(f(u), 6, 1)
        block = ca.Function(
            f"{self.function.name()}_block", [u, x, dt, state, params], [wrench, state],
            ["u", "x", "dt", "state", "params"], ["W", "state_next"],
        )  # fmt: skip
        return CasadiBlock(block)

    def __call__(self, u: np.ndarray, history: CommandHistory, state: np.ndarray) -> np.ndarray:
        """Evaluate the Function, padding the history with its oldest command if short."""
        if self.history_length == 0:
            return _check_wrench(self.function(u))
        commands = history.commands[-self.history_length :]
        missing = self.history_length - commands.shape[0]
        if missing > 0:
            commands = np.vstack([np.repeat(commands[:1], missing, axis=0), commands])
        return _check_wrench(self.function(u, commands.T, state))


class BlockPlant:
    """Adapter for a :class:`~omnispin.toolbox.loop.CasadiBlock` ``(u, x, dt, ...) -> W``.

    Examples
    --------
    A plant one command late, its state the previous command (zero at first): it gives no
    wrench at the first step, the hover wrench ``m g`` at the next, and none again after a
    reset; a block of the twelve thrusts alone is refused:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.solvers.allocation import PinvAllocator
    >>> from omnispin.symbolic.omav import actuation_map
    >>> from omnispin.toolbox.loop import CasadiBlock
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> u, x, dt = ca.SX.sym("u", 18), ca.SX.sym("x", 13), ca.SX.sym("dt")
    >>> previous, p = ca.SX.sym("state", 18), ca.SX.sym("params", omav.vector().size)
    >>> late = ca.Function("late", [u, x, dt, previous, p], [actuation_map()(previous, p), u])
    >>> plant = BlockPlant(CasadiBlock(late, params=omav.vector()))
    >>> hover = PinvAllocator(omav)(np.array([0, 0, omav.mass * omav.gravity, 0, 0, 0])).u
    >>> history = CommandHistory(0.0, 0.001, np.zeros(1), hover[None, :])
    >>> [round(float(plant(hover, history, np.zeros(13))[2]), 2) for _ in range(2)]  # F_z [N]
    [0.0, 39.24]
    >>> plant.reset()
    >>> round(float(plant(hover, history, np.zeros(13))[2]), 2)
    0.0
    >>> f = ca.SX.sym("f", 12)
    >>> lift = ca.vertcat(0, 0, ca.sum1(f), 0, 0, 0)
    >>> BlockPlant(CasadiBlock(ca.Function("lift", [f, x, dt, previous, p], [lift, previous])))
    Traceback (most recent call last):
    ...
    ValueError: a plant block takes u (18), x (13), dt and returns W (6)
    """

    def __init__(self, block: CasadiBlock) -> None:
        f = block.function
        if f.n_in() != 5 or f.n_out() != 2:
            raise ValueError("a plant block is (u, x, dt, state, params) -> (W, state_next)")
        if f.numel_in(0) != N_ACTUATORS or f.numel_in(1) != N_STATES or f.numel_out(0) != 6:
            raise ValueError(
                f"a plant block takes u ({N_ACTUATORS}), x ({N_STATES}), dt and returns W (6)"
            )
        self.block = block
        self.runner = BlockRunner(block)

    def casadi_block(self) -> CasadiBlock:
        """The block itself."""
        return self.block

    def reset(self) -> None:
        """Restore the block's initial state."""
        self.runner.reset()

    def __call__(self, u: np.ndarray, history: CommandHistory, state: np.ndarray) -> np.ndarray:
        """One integration step of the block."""
        (wrench,) = self.runner(u, state, history.dt)
        return _check_wrench(wrench)


def _arity(function: Callable[..., Any]) -> int | None:
    """1 or 3 if ``function`` can be called with that many positional arguments, else None."""
    if not callable(function):
        return None
    try:
        signature = inspect.signature(function)
    except (TypeError, ValueError):
        return 1  # no signature to read (some builtins): assume f(u)
    for arity in (3, 1):
        try:
            signature.bind(*([None] * arity))
        except TypeError:
            continue
        return arity
    return None


def _check_wrench(out: Any) -> np.ndarray:
    wrench = np.asarray(out, dtype=float).ravel()
    if wrench.shape != (6,) or not np.all(np.isfinite(wrench)):
        raise PlantError("a plant must return a finite 6-vector wrench")
    return wrench


#: The named plants of :func:`as_plant`.
PLANTS = ("nominal", *MISMATCH_PRESETS)


def as_plant(obj: Any, params: OmavParams, *, seed: int = 0) -> Plant:
    """Turn a plant specification into a :class:`Plant`.

    Parameters
    ----------
    obj
        ``"nominal"``, ``"default"`` (:class:`DefaultMismatch` of the vehicle's ``[mismatch]``
        table, drawn with ``seed``), ``"severe"``, ``"partb2"`` and ``"partb2-static"`` (the
        ``SEVERE``, ``PART_B2`` and ``PART_B2_STATIC`` magnitudes of
        :mod:`omnispin.toolbox.omav.params`), a CasADi
        Function, a :class:`~omnispin.toolbox.loop.CasadiBlock`, an object already following
        the :class:`Plant` call convention with three arguments, or a Python callable of
        ``u`` alone.
    params
        The vehicle.
    seed
        Seed of the random draw of a named mismatched plant.

    Returns
    -------
    Plant
        A plant called as ``plant(u, history, state) -> W``: the true wrench ``h*(u)`` of
        (5.3) (``h(u)`` of (5.2) for ``"nominal"``).

    Raises
    ------
    ValueError
        If ``obj`` is none of these, naming what is wrong.

    Examples
    --------
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> type(as_plant("partb2", omav, seed=3)).__name__
    'DefaultMismatch'
    >>> as_plant("ideal", omav)
    Traceback (most recent call last):
    ...
    ValueError: unknown plant 'ideal' (known: ...)
    """
    if isinstance(obj, str):
        if obj == "nominal":
            return NominalPlant(params)
        if obj == "default":
            return DefaultMismatch(params, seed=seed)
        if obj in MISMATCH_PRESETS:
            return DefaultMismatch(params.replace(mismatch=MISMATCH_PRESETS[obj]), seed=seed)
        raise ValueError(f"unknown plant {obj!r} (known: {', '.join(PLANTS)})")
    if isinstance(obj, ca.Function):
        return CasadiPlant(obj)
    if isinstance(obj, CasadiBlock):
        return BlockPlant(obj)
    if isinstance(obj, (NominalPlant, DefaultMismatch, CallablePlant, CasadiPlant, BlockPlant)):
        return obj
    if callable(obj):
        return CallablePlant(obj)
    raise ValueError("a plant must be 'nominal', 'default', a callable or a CasADi Function "
                     f"(got {type(obj).__name__})")


def load_plant(spec: str, params: OmavParams, *, seed: int = 0) -> Plant:
    """The plant a command line names: one of :data:`PLANTS`, or ``MODULE:FUNCTION``.

    ``MODULE:FUNCTION`` imports ``MODULE`` and passes its attribute ``FUNCTION`` (a callable,
    a CasADi Function or block) to :func:`as_plant`.

    Raises
    ------
    ValueError
        Saying what is wrong with ``spec``.

    Examples
    --------
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> type(load_plant("nominal", omav)).__name__, type(load_plant("partb2", omav)).__name__
    ('NominalPlant', 'DefaultMismatch')
    >>> load_plant("ideal", omav)
    Traceback (most recent call last):
    ...
    ValueError: must be one of nominal, default, ... or MODULE:FUNCTION (got 'ideal')

    ``MODULE:FUNCTION`` imports the module; the model's ``h(u, params)`` is no plant:

    >>> load_plant("omnispin.solvers.allocation:actuation", omav)
    Traceback (most recent call last):
    ...
    ValueError: omnispin.solvers.allocation:actuation: a plant must be callable as f(u) or ...
    """
    if spec in PLANTS:
        return as_plant(spec, params, seed=seed)
    obj = import_attribute(spec, f"one of {', '.join(PLANTS)} or MODULE:FUNCTION")
    try:
        return as_plant(obj, params)
    except ValueError as exc:
        raise ValueError(f"{spec}: {exc}") from None


class DefaultMismatch:
    """The shipped true plant ``h*(u) = h(u) + eta(u)`` (5.3), with dynamics.

    Causes modelled (magnitudes in :class:`omnispin.toolbox.omav.params.MismatchParams`):

    1. per-powertrain thrust-coefficient spread: each rotor's thrust is scaled by
       ``1 + spread * N(0, 1)`` (drawn once per seed, clipped to +-3 sigma); the thesis's
       conclusions name it the dominant cause;
    2. coaxial loss: the lower rotor of each pair produces ``lower_rotor_thrust_ratio`` of the
       upper one's thrust; ``thrust_scale`` scales both (the model's thrust coefficient may
       have been identified on the pair);
    3. interference between neighbouring rotor pairs depending on their tilts
       (:func:`omnispin.symbolic.omav_plant.true_actuation_map`);
    4. servo zero offsets (``servo_offset_common + N(0, servo_offset_std)`` per arm, drawn
       once per seed; a common offset turns every arm's lateral thrust the same way about its
       arm, a pure yaw torque in hover) and
       backlash: the arm follows the servo horn only once the play of ``servo_backlash``
       (total) is taken up;
    5. first-order servo dynamics (time constant ``servo_time_constant``, rate limited by
       ``tilt_rate_max``) and first-order motor (thrust) dynamics (``motor_time_constant``):
       effects a static map of the command cannot capture.

    The actuator states start at the first command received after :meth:`reset`, and are
    advanced exactly over each call's ``history.dt`` with the command held. The model is the
    CasADi block :func:`omnispin.symbolic.omav_plant.mismatch_plant`; this draw's numbers are
    its parameters (:meth:`casadi_block`).

    Parameters
    ----------
    params
        The vehicle; its ``mismatch`` table gives the magnitudes.
    seed
        Seed of the draw of the thrust spread and the servo offsets.

    Examples
    --------
    Without the thrust spread, the factors of each pair are the coaxial loss times
    ``thrust_scale``, which keeps the mean lift of the model:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> even = omav.replace(mismatch=omav.mismatch.replace(thrust_coefficient_spread=0.0))
    >>> factors = DefaultMismatch(even).thrust_factors
    >>> factors[:2].round(3).tolist(), bool(np.isclose(factors.mean(), 1.0))
    ([1.081, 0.919], True)
    >>> a, b = DefaultMismatch(omav, seed=1), DefaultMismatch(omav, seed=1)
    >>> bool(np.array_equal(a.servo_offsets, b.servo_offsets))  # one draw per seed
    True
    """

    def __init__(self, params: OmavParams, seed: int = 0) -> None:
        self.params = params
        m = params.mismatch
        rng = np.random.default_rng(seed)
        spread = np.clip(rng.standard_normal(N_ROTORS), -3.0, 3.0) * m.thrust_coefficient_spread
        ratio = np.tile([1.0, m.lower_rotor_thrust_ratio], N_ARMS)
        self.thrust_factors = m.thrust_scale * (1.0 + spread) * ratio
        offsets = rng.standard_normal(N_ARMS) * m.servo_offset_std
        self.servo_offsets = m.servo_offset_common + offsets
        block_params = MISMATCH_PARAMETERS.pack(
            thrust_factors=self.thrust_factors,
            servo_offsets=self.servo_offsets,
            interference_gain=m.interference_gain,
            servo_backlash=m.servo_backlash,
            servo_time_constant=m.servo_time_constant,
            motor_time_constant=m.motor_time_constant,
            vehicle=params.vector(),
        )
        self._block = CasadiBlock(mismatch_plant(), np.zeros(MISMATCH_STATE.size), block_params)
        self._plant = BlockPlant(self._block)

    def casadi_block(self) -> CasadiBlock:
        """The draw as a CasADi block (actuators not started)."""
        return self._block

    def reset(self) -> None:
        """Forget the actuator states (servo, arm and motor positions)."""
        self._plant.reset()

    def __call__(self, u: np.ndarray, history: CommandHistory, state: np.ndarray) -> np.ndarray:
        """True wrench over the next step: advance the actuators, then apply ``h*``."""
        return self._plant(np.asarray(u, dtype=float), history, state)
