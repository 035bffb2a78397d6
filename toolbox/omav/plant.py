"""The true plant of the Omav: the actuation ``h*(u) = h(u) + eta(u)`` of (5.3).

The simulator calls a plant once per integration step as ``plant(u_cmd, history, state)`` and
integrates the rigid body (5.1)/(7.1) with the returned body wrench ``W^B`` held over the step.
Users may supply their own plant (:func:`as_plant`):

* a Python callable ``f(u) -> W`` (static actuation) or ``f(u, history, state) -> W``
  (dynamic effects: ``history`` is a :class:`CommandHistory`, ``state`` the 13-vector
  ``(p^E, v^E, q, omega_BE^B)``);
* a CasADi Function with one input ``u`` (18) or three inputs ``u`` (18), ``U`` (18 x K, the
  last K commands, oldest first, the current one last) and ``x`` (13); its first output is
  ``W`` (6).

An object with a ``reset()`` method is reset at the start of every simulation.

:class:`DefaultMismatch` is the shipped true plant, built from the causes of model-plant
mismatch the thesis names (conclusions; Part B1 sections 4.2 and 6.1; Part B2 section 4).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any, Protocol

import casadi as ca
import numpy as np
from omnispin.solvers.allocation import actuation
from omnispin.symbolic.omav import (
    ARM_AZIMUTHS,
    N_ACTUATORS,
    N_ARMS,
    N_PARAMETERS,
    N_ROTORS,
    N_STATES,
    Params,
    arm_tangent,
    rotor_position,
    thrust_direction,
)
from omnispin.toolbox.omav.params import OmavParams


@dataclass(frozen=True)
class CommandHistory:
    """The recent actuator commands, as seen by a plant at simulation time ``t``."""

    t: float  #: current simulation time [s]
    dt: float  #: integration step: the wrench returned is held for this long [s]
    times: np.ndarray  #: issue times of the commands, oldest first, shape (K,)
    commands: np.ndarray  #: the commands, oldest first, the current one last, shape (K, 18)


class Plant(Protocol):
    """A true actuation: body wrench ``W^B`` from the actuator command, history and state."""

    def __call__(self, u: np.ndarray, history: CommandHistory, state: np.ndarray) -> np.ndarray:
        """Return the wrench (force [N], torque [N m], body frame) acting over the next step."""
        ...


class NominalPlant:
    """The plant without mismatch, ``h*(u) = h(u)`` (5.2): what the allocation assumes."""

    def __init__(self, params: OmavParams) -> None:
        self.params = params

    def __call__(self, u: np.ndarray, history: CommandHistory, state: np.ndarray) -> np.ndarray:
        """Return ``h(u)``."""
        return actuation(u, self.params)


class CallablePlant:
    """Adapter for a user's Python callable ``f(u)`` or ``f(u, history, state)``."""

    def __init__(self, function: Callable[..., Any]) -> None:
        self.function = function
        self.dynamic = _accepts_three(function)

    def reset(self) -> None:
        """Reset the wrapped object if it can be reset."""
        reset = getattr(self.function, "reset", None)
        if callable(reset):
            reset()

    def __call__(self, u: np.ndarray, history: CommandHistory, state: np.ndarray) -> np.ndarray:
        """Evaluate the wrapped callable and check its output."""
        out = self.function(u, history, state) if self.dynamic else self.function(u)
        return _check_wrench(out)


class CasadiPlant:
    """Adapter for a CasADi Function ``W = f(u)`` or ``W = f(u, U, x)``."""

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

    def __call__(self, u: np.ndarray, history: CommandHistory, state: np.ndarray) -> np.ndarray:
        """Evaluate the Function, padding the history with its oldest command if short."""
        if self.history_length == 0:
            return _check_wrench(self.function(u))
        commands = history.commands[-self.history_length :]
        missing = self.history_length - commands.shape[0]
        if missing > 0:
            commands = np.vstack([np.repeat(commands[:1], missing, axis=0), commands])
        return _check_wrench(self.function(u, commands.T, state))


def _accepts_three(function: Callable[..., Any]) -> bool:
    try:
        signature = inspect.signature(function)
    except (TypeError, ValueError):
        return False
    try:
        signature.bind(None, None, None)
    except TypeError:
        return False
    return True


def _check_wrench(out: Any) -> np.ndarray:
    wrench = np.asarray(out, dtype=float).ravel()
    if wrench.shape != (6,) or not np.all(np.isfinite(wrench)):
        raise ValueError("a plant must return a finite 6-vector wrench")
    return wrench


def as_plant(obj: Any, params: OmavParams) -> Plant:
    """Turn a plant specification into a :class:`Plant`.

    ``obj`` is ``"nominal"``, ``"default"`` (:class:`DefaultMismatch` with seed 0), a CasADi
    Function, an object already following the :class:`Plant` call convention with three
    arguments, or a Python callable of ``u`` alone.
    """
    if isinstance(obj, str):
        if obj == "nominal":
            return NominalPlant(params)
        if obj == "default":
            return DefaultMismatch(params)
        raise ValueError(f"unknown plant {obj!r} (known: nominal, default)")
    if isinstance(obj, ca.Function):
        return CasadiPlant(obj)
    if isinstance(obj, (NominalPlant, DefaultMismatch, CallablePlant, CasadiPlant)):
        return obj
    if callable(obj):
        return CallablePlant(obj)
    raise ValueError("a plant must be 'nominal', 'default', a callable or a CasADi Function")


@cache
def true_actuation_map() -> ca.Function:
    """Static part of the default true actuation ``h*``: ``W = h*(f, alpha; c, k_int)``.

    Inputs: actual rotor thrust commands ``f`` (12) and actual arm tilts ``alpha`` (6), the
    per-rotor thrust factors ``c`` (12, thrust-coefficient spread times the lower-rotor
    ratio), the interference gain ``k_int`` and ``p``. Each rotor produces ``c_k f_k (1 -
    loss_i)`` along ``n_i`` with the drag torque ``kappa`` times that thrust (its ratio is
    unchanged). The interference loss of pair ``i`` is
    ``k_int sum_j max(0, -n_j . d_ji)^2`` over its two neighbours ``j``, with ``d_ji`` the
    unit vector from pair ``j`` to pair ``i``: a neighbour's wake (along ``-n_j``) aimed at the
    pair costs ``k_int`` of its thrust.
    """
    thrust = ca.SX.sym("f", N_ROTORS)
    tilt = ca.SX.sym("alpha", N_ARMS)
    factors = ca.SX.sym("c", N_ROTORS)
    gain = ca.SX.sym("k_int")
    p = ca.SX.sym("p", N_PARAMETERS)
    par = Params(p)
    force = ca.SX.zeros(3)
    torque = ca.SX.zeros(3)
    for i in range(N_ARMS):
        loss = 0
        for j in ((i - 1) % N_ARMS, (i + 1) % N_ARMS):
            chord = np.array(
                [np.cos(ARM_AZIMUTHS[i]) - np.cos(ARM_AZIMUTHS[j]),
                 np.sin(ARM_AZIMUTHS[i]) - np.sin(ARM_AZIMUTHS[j]), 0.0]
            )  # fmt: skip
            chord /= np.linalg.norm(chord)
            # -n_j . d_ji = -sin(alpha_j) t_j . d_ji (the vertical part is orthogonal).
            aim = -ca.sin(tilt[j]) * float(np.dot(np.asarray(arm_tangent(j)).ravel(), chord))
            loss += ca.fmax(aim, 0) ** 2
        n_i = thrust_direction(i, tilt[i])
        upper = factors[2 * i] * thrust[2 * i] * (1 - gain * loss)
        lower = factors[2 * i + 1] * thrust[2 * i + 1] * (1 - gain * loss)
        force += (upper + lower) * n_i
        torque += ca.cross(rotor_position(i, par), n_i) * (upper + lower)
        torque += par.kappa * (upper - lower) * n_i
    return ca.Function(
        "omav_true_actuation_map",
        [thrust, tilt, factors, gain, p],
        [ca.vertcat(force, torque)],
        ["f", "alpha", "c", "k_int", "p"],
        ["W"],
    )


class DefaultMismatch:
    """The shipped true plant ``h*(u) = h(u) + eta(u)`` (5.3), with dynamics.

    Causes modelled (magnitudes in :class:`omnispin.toolbox.omav.params.MismatchParams`):

    1. per-powertrain thrust-coefficient spread: each rotor's thrust is scaled by
       ``1 + spread * N(0, 1)`` (drawn once per seed, clipped to +-3 sigma); the thesis's
       conclusions name it the dominant cause;
    2. coaxial loss: the lower rotor of each pair produces ``lower_rotor_thrust_ratio`` of its
       nominal thrust;
    3. interference between neighbouring rotor pairs depending on their tilts
       (:func:`true_actuation_map`);
    4. servo zero offsets (``N(0, servo_offset_std)`` per arm, drawn once per seed) and
       backlash: the arm follows the servo horn only once the play of ``servo_backlash``
       (total) is taken up;
    5. first-order servo dynamics (time constant ``servo_time_constant``, rate limited by
       ``tilt_rate_max``) and first-order motor (thrust) dynamics (``motor_time_constant``):
       effects a static map of the command cannot capture.

    The actuator states start at the first command received after :meth:`reset`, and are
    advanced exactly over each call's ``history.dt`` with the command held.
    """

    def __init__(self, params: OmavParams, seed: int = 0) -> None:
        self.params = params
        m = params.mismatch
        rng = np.random.default_rng(seed)
        spread = np.clip(rng.standard_normal(N_ROTORS), -3.0, 3.0) * m.thrust_coefficient_spread
        ratio = np.tile([1.0, m.lower_rotor_thrust_ratio], N_ARMS)
        self.thrust_factors = (1.0 + spread) * ratio
        self.servo_offsets = rng.standard_normal(N_ARMS) * m.servo_offset_std
        self._p = params.vector()
        self.reset()

    def reset(self) -> None:
        """Forget the actuator states (servo, arm and motor positions)."""
        self.thrust: np.ndarray | None = None
        self.servo: np.ndarray | None = None
        self.arm: np.ndarray | None = None

    def _advance(self, u: np.ndarray, dt: float) -> None:
        m = self.params.mismatch
        f_cmd, tilt_cmd = u[:N_ROTORS], u[N_ROTORS:]
        if self.thrust is None:
            self.thrust = f_cmd.copy()
            self.servo = tilt_cmd.copy()
            self.arm = tilt_cmd.copy()
            return
        if m.motor_time_constant > 0.0:
            self.thrust += (1.0 - np.exp(-dt / m.motor_time_constant)) * (f_cmd - self.thrust)
        else:
            self.thrust = f_cmd.copy()
        if m.servo_time_constant > 0.0:
            step = (1.0 - np.exp(-dt / m.servo_time_constant)) * (tilt_cmd - self.servo)
        else:
            step = tilt_cmd - self.servo
        reach = self.params.tilt_rate_max * dt
        self.servo = self.servo + np.clip(step, -reach, reach)
        half = 0.5 * m.servo_backlash
        self.arm = np.clip(self.arm, self.servo - half, self.servo + half)

    def __call__(self, u: np.ndarray, history: CommandHistory, state: np.ndarray) -> np.ndarray:
        """True wrench over the next step: advance the actuators, then apply ``h*``."""
        self._advance(np.asarray(u, dtype=float), history.dt)
        out = true_actuation_map()(
            self.thrust,
            self.arm + self.servo_offsets,
            self.thrust_factors,
            self.params.mismatch.interference_gain,
            self._p,
        )
        return np.asarray(out).ravel()
