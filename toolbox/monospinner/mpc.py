"""Input-constrained linear MPC of the Monospinner's hover, a controller block of its loop.

The MPC acts on the motor-augmented reduced model ``(A_c, B_c)`` of (4.43) with the LQR's
weights ``Q``, ``R`` (4.44) and the thrust bounds ``0 <= f_bar + u <= f_max`` (4.45), i.e.
``-f_bar <= u <= f_max - f_bar``; at the default hover near 75 % of the maximum thrust
(section 5.2) the upper bound is only ``f_bar / 3`` away and a throw saturates it. The
condensed box QP and its solvers are in :mod:`omnispin.solvers.monospinner_mpc`.

**Rate and horizon.** The QP is re-solved at every control step (1 kHz, the LQR's rate), but
its prediction step is ``block`` control periods: each of the ``horizon`` predicted inputs is
held for ``block * dt`` (zero-order hold (4.46) at that period; a move-blocked 1 kHz horizon).
The defaults, 20 inputs of 20 ms, look 0.4 s ahead -- 1.6 periods of the nutation at the
spin rate (|omega_bar| = 25.6 rad/s for the reference vehicle, a 0.25 s period; the LQR's
closed loop has its oscillatory modes at 20-27 rad/s), sampled 12 times a period -- with 20
decision variables; a 1 kHz prediction grid would need 400. Shorter holds see less than a
period and longer ones sample the nutation too coarsely: on the same 500 throws at the
saturation limit (``compare_roa(n_samples=500, seed=0, settings=MPCSettings(block=b))``)
blocks of 5, 10, 15, 20, 25, 30 and 40 ms recover 0.916, 0.944, 0.964, 0.980, 0.974, 0.972
and 0.942 of them (``docs/mpc.md``). Re-solving at every step rather
than at a slower MPC rate with the LQR in between keeps the feedback delay of the LQR, and in
the compiled batch a slower rate would save nothing: both branches of a switch are evaluated
in every lane. The warm start is the previous solution (shifted by one input when
``block == 1``; with longer blocks the time moved by ``1 / block`` of an input, so the
previous solution is kept as is).

The terminal weight is the Riccati solution of the discrete LQR of the prediction model,
with the per-step weights ``Q block dt``, ``R block dt`` of
:func:`~omnispin.toolbox.monospinner.control.design_controller`; with no bound active the
first input is that LQR's ``-K x`` exactly. For ``block == 1`` that is the design's own
``K_d``.

**Solvers.** The compiled batch runs the projected fast gradient method with ``iterations``
steps (:func:`omnispin.solvers.monospinner_mpc.fast_gradient_function`); the Python loop runs
OSQP (``solver="osqp"``, the default; one persistent workspace,
:class:`~omnispin.solvers.monospinner_mpc.OSQPBoxSolver`) or the same fast gradient block
(``solver="fgm"``). :meth:`MPCController.compiled` is the same fast gradient method as
generated C for a flight computer (:mod:`omnispin.solvers.monospinner_mpc_codegen`), called
through ctypes: the Python loop then flies the code that is tested and shipped.

Examples
--------
>>> import numpy as np
>>> from omnispin.symbolic.monospinner import REDUCED_LAYOUT
>>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
>>> design = design_controller(MonospinnerParams.reference())
>>> mpc = MPCController(design)
>>> estimate = np.zeros(12)
>>> estimate[REDUCED_LAYOUT.index("s_z")] = -2.0  # 2 m below the reference: full thrust
>>> u = mpc(np.zeros(12), estimate, design.dt)
>>> bool(np.isclose(u, design.max_thrust - design.f_bar))
True
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cache
from typing import Any

import casadi as ca
import numpy as np
from omnispin.solvers.monospinner_mpc import (
    CondensedQP,
    OSQPBoxSolver,
    condensed_qp,
    fast_gradient_function,
    fast_gradient_layout,
    fast_gradient_parameters,
    riccati,
    solve_osqp,
)
from omnispin.solvers.monospinner_mpc_codegen import CompiledMPC, FastGradientMPC
from omnispin.symbolic.block import all_finite
from omnispin.toolbox.loop import CasadiBlock
from omnispin.toolbox.monospinner.blocks import ControllerBlock
from omnispin.toolbox.monospinner.control import N_STATES, ControllerDesign, discretize
from omnispin.toolbox.params import ParameterError, scalar

__all__ = [
    "MPC_SOLVERS",
    "CompiledMPCController",
    "MPCController",
    "MPCSettings",
    "mpc_block_function",
]

#: Solvers of the Python loop's MPC call.
MPC_SOLVERS: tuple[str, ...] = ("osqp", "fgm")


@dataclass(frozen=True)
class MPCSettings:
    """Settings of :class:`MPCController`, validated on construction.

    The prediction model is the zero-order hold (4.46) of ``(A_c, B_c)`` (4.43) at the step
    ``block * dt``.

    Attributes
    ----------
    horizon
        Number of predicted inputs ``N``.
    block
        Control periods each predicted input is held (prediction step ``block * dt``).
    iterations
        Fast-gradient iterations per control step (the compiled block; ``solver="fgm"``).
    solver
        Solver of the Python call: ``"osqp"`` (:mod:`qpsolvers`) or ``"fgm"`` (the compiled
        block's fast gradient method).
    tolerance
        OSQP's absolute and relative tolerance.

    Raises
    ------
    ParameterError
        If ``horizon`` is not an integer in [1, 100], ``block`` in [1, 1000], ``iterations``
        in [0, 1000] (the compiled block unrolls every iteration: a million instructions at
        the upper bounds), ``solver`` not one of :data:`MPC_SOLVERS` or ``tolerance`` not > 0;
        the error names the field.

    Examples
    --------
    >>> MPCSettings(horizon=0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: mpc.horizon: must be an integer >= 1 (got 0)
    """

    horizon: int = 20
    block: int = 20
    iterations: int = 20
    solver: str = "osqp"
    tolerance: float = 1e-9

    def __post_init__(self) -> None:
        for name, low, high in (("horizon", 1, 100), ("block", 1, 1000), ("iterations", 0, 1000)):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < low:
                raise ParameterError(f"mpc.{name}", f"must be an integer >= {low} (got "
                                     f"{value!r})")  # fmt: skip
            if value > high:
                raise ParameterError(f"mpc.{name}", f"must be at most {high} (got {value!r})")
            object.__setattr__(self, name, int(value))
        if self.solver not in MPC_SOLVERS:
            raise ParameterError("mpc.solver", f"must be one of {MPC_SOLVERS}")
        scalar(self.tolerance, "mpc.tolerance", positive=True)

    def replace(self, **changes: Any) -> MPCSettings:
        """A copy with some fields changed, validated."""
        return replace(self, **changes)


@cache
def mpc_block_function(horizon: int, iterations: int, shift: bool) -> ca.Function:
    """The MPC controller block ``(reference, estimate, dt, state, params) -> (u, state_next)``.

    ``x0 = estimate - reference``; the state is the previous solution ``U`` (N), the warm
    start (shifted by one input, the last repeated, if ``shift``); ``params`` are
    :func:`~omnispin.solvers.monospinner_mpc.fast_gradient_parameters`. Outputs the first
    input ``U[0]`` and the new solution. A NaN or infinite ``x0`` gives, as the generated C's
    ``nonfinite_input``, the previous first input inside the bounds (0 if it is not finite)
    and a zero warm start (evaluated by CasADi; a batch kernel built with ``-ffast-math`` may
    assume the test away). Cached, so equal settings share one Function (and one compiled
    batch kernel).

    Examples
    --------
    The block of the default :class:`MPCController` (20 inputs, 20 iterations, no shift),
    evaluated with that controller's parameters: 2 m below the reference the first input, and
    the plan's first 0.2 s, are at the upper thrust bound; a NaN estimate gives the previous
    first input clipped to the bounds and a zero warm start:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import REDUCED_LAYOUT
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> mpc = MPCController(design)
    >>> f = mpc_block_function(20, 20, False)
    >>> f is mpc.block.function, f.name_in(), f.name_out()
    (True, ['reference', 'estimate', 'dt', 'state', 'params'], ['u', 'state_next'])
    >>> low = np.zeros(12)
    >>> low[REDUCED_LAYOUT.index("s_z")] = -2.0
    >>> u, U = f(np.zeros(12), low, design.dt, np.zeros(20), mpc.block.params)
    >>> bool(np.isclose(float(u), mpc.upper)), bool(np.allclose(U.full()[:10], mpc.upper))
    (True, True)
    >>> low[0] = np.nan
    >>> u, U = f(np.zeros(12), low, design.dt, np.full(20, 5.0), mpc.block.params)
    >>> float(u) == mpc.upper, bool(np.all(U.full() == 0.0))
    (True, True)
    """
    fgm = fast_gradient_function(horizon, N_STATES, iterations)
    reference = ca.SX.sym("reference", N_STATES)
    estimate = ca.SX.sym("estimate", N_STATES)
    dt = ca.SX.sym("dt")
    previous = ca.SX.sym("state", horizon)
    params = ca.SX.sym("params", fgm.numel_in(2))
    warm = ca.vertcat(previous[1:], previous[-1]) if shift and horizon > 1 else previous
    x0 = estimate - reference
    U = fgm(x0, warm, params)
    part = fast_gradient_layout(horizon, N_STATES).split(params)
    inside = ca.fmin(ca.fmax(previous[0], part["lb"]), part["ub"])
    fallback = ca.if_else(all_finite(previous[0]), inside, 0.0)
    ok = all_finite(x0)
    return ca.Function("monospinner_mpc", [reference, estimate, dt, previous, params],
                       [ca.if_else(ok, U[0], fallback), ca.if_else(ok, U, ca.SX.zeros(horizon))],
                       ["reference", "estimate", "dt", "state", "params"],
                       ["u", "state_next"])  # fmt: skip


class MPCController(ControllerBlock):
    """Linear MPC of the hover with the thrust bounds (module docstring), a controller block.

    It minimises the LQR cost of (4.44) over the zero-order-hold prediction (4.46) of the
    motor-augmented model (4.43), subject to ``0 <= f_bar + u <= f_max`` on the command
    (4.45); it is called as ``mpc(reference, estimate, dt) -> u`` like the LQR it replaces.

    Parameters
    ----------
    design
        The controller design: ``(A_c, B_c)``, the LQR weights, ``dt``, ``f_bar``,
        ``max_thrust``.
    settings
        Horizon, input block, iterations, Python solver.

    Attributes
    ----------
    settings
        The settings.
    qp
        The condensed QP (:class:`~omnispin.solvers.monospinner_mpc.CondensedQP`).
    gain
        The LQR gain of the prediction model (1, 12): the unconstrained MPC's ``u = -K x``.
    terminal_weight
        The terminal weight ``P`` (12, 12), that LQR's Riccati solution.
    lower, upper
        Bounds of the thrust command deviation, ``-f_bar`` and ``f_max - f_bar`` [N].
    prediction_dt
        Prediction step ``block * dt`` [s].

    Examples
    --------
    Near hover no bound is active and the MPC's command is its LQR's ``-K x``; far below the
    reference it asks for the full thrust, where the LQR would ask for more:

    >>> from omnispin.symbolic.monospinner import REDUCED_LAYOUT
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> mpc = MPCController(design)
    >>> x = np.zeros(12)
    >>> x[REDUCED_LAYOUT.index("s_z")] = -0.01  # 1 cm low
    >>> bool(np.isclose(mpc.plan(x)[0], -(mpc.gain @ x).item(), atol=1e-6))
    True
    >>> x[REDUCED_LAYOUT.index("s_z")] = -2.0  # 2 m low
    >>> bool(-(mpc.gain @ x).item() > mpc.upper), bool(np.isclose(mpc.plan(x)[0], mpc.upper))
    (True, True)
    """

    def __init__(self, design: ControllerDesign, settings: MPCSettings | None = None) -> None:
        self.settings = s = settings or MPCSettings()
        self.prediction_dt = design.dt * s.block
        A, B = discretize(design.lin.A_c, design.lin.B_c, self.prediction_dt)
        Q, R = design.costs.Q() * self.prediction_dt, design.costs.R() * self.prediction_dt
        self.terminal_weight, self.gain = riccati(A, B, Q, R)
        self.qp: CondensedQP = condensed_qp(A, B, Q, R, self.terminal_weight, s.horizon)
        self.lower, self.upper = -design.f_bar, design.max_thrust - design.f_bar
        self._shift = s.block == 1
        function = mpc_block_function(s.horizon, s.iterations, self._shift)
        params = fast_gradient_parameters(self.qp, self.lower, self.upper)
        super().__init__(CasadiBlock(function, params=params, name="mpc"))
        self._osqp: OSQPBoxSolver | None = None

    def __call__(self, reference: np.ndarray, estimate: np.ndarray, dt: float) -> float:
        """The thrust command deviation [N] of one control period (first MPC input)."""
        if self.settings.solver == "fgm":
            return super().__call__(reference, estimate, dt)
        previous = self._runner.state
        warm = np.append(previous[1:], previous[-1]) if self._shift else previous
        for name, signal in (("reference", reference), ("estimate", estimate)):
            if np.size(signal) != N_STATES:
                raise ParameterError(name, f"must have the {N_STATES} entries of the reduced "
                                     f"state (got {np.size(signal)})")  # fmt: skip
        x0 = np.asarray(estimate, dtype=float) - np.asarray(reference, dtype=float)
        if not np.all(np.isfinite(x0)):
            return self._fail(previous)
        if self._osqp is None:
            self._osqp = OSQPBoxSolver(self.qp, self.lower, self.upper, self.settings.tolerance)
        try:
            U = self._osqp(x0, warm)
        except RuntimeError:  # no finite solution: the C's numerical_failure
            return self._fail(previous)
        self._runner.state = U
        return float(U[0])

    def _fail(self, previous: np.ndarray) -> float:
        """The generated C's fallback: the previous first input inside the bounds, then reset."""
        u = float(np.clip(previous[0], self.lower, self.upper)) if np.isfinite(previous[0]) else 0.0
        self.reset()
        return u

    def reset(self) -> None:
        """Zero the warm start and drop OSQP's workspace (a flight starts afresh)."""
        super().reset()
        self._osqp = None

    def fast_gradient(self) -> FastGradientMPC:
        """The MPC as its generated C solves it (the compiled block's fast gradient method)."""
        return FastGradientMPC(self.qp, self.lower, self.upper, self.settings.iterations,
                               self._shift)  # fmt: skip

    def compiled(self) -> CompiledMPCController:
        """The MPC as generated, compiled C, a controller block (:class:`CompiledMPCController`)."""
        return CompiledMPCController(self)

    def plan(self, estimate: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
        """The MPC's predicted inputs ``U`` (N,) from ``estimate`` by OSQP, no warm start."""
        x0 = np.asarray(estimate, dtype=float)
        if reference is not None:
            x0 = x0 - np.asarray(reference, dtype=float)
        return solve_osqp(self.qp, x0, self.lower, self.upper, None, self.settings.tolerance)


class CompiledMPCController:
    """The generated C of an :class:`MPCController`, a controller block of the Python loop.

    Each call is one ``omnispin_mpc_step`` of the compiled C (the code a flight computer runs,
    :class:`~omnispin.solvers.monospinner_mpc_codegen.CompiledMPC`): the same fast gradient
    iterations as the MPC's compiled-batch block. A call whose status is not ``"ok"`` still
    returns the C's finite fallback command; :attr:`status_counts` counts the statuses. The
    command is the MPC's: the LQR cost (4.44) on the prediction (4.46) under the thrust bounds
    of (4.45).

    Parameters
    ----------
    mpc
        The MPC to generate.

    Examples
    --------
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> controller = MPCController(design).compiled()  # generates and compiles the C
    >>> controller(np.zeros(12), np.zeros(12), design.dt)  # at hover: the hover thrust
    0.0
    """

    def __init__(self, mpc: MPCController) -> None:
        self.mpc = mpc
        self.solver = CompiledMPC(mpc.fast_gradient())
        self.status_counts: dict[str, int] = {}

    def __call__(self, reference: np.ndarray, estimate: np.ndarray, dt: float) -> float:
        """The thrust command deviation [N] of one control period (``dt`` is the design's)."""
        status, u = self.solver.step(estimate, reference)
        self.status_counts[status] = self.status_counts.get(status, 0) + 1
        return u

    def reset(self) -> None:
        """Zero the warm start (a flight starts afresh) and the status counts."""
        self.solver.reset()
        self.status_counts = {}
