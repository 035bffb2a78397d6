"""The Omav's loop blocks: turning what a user passes into callables and CasADi blocks.

:func:`resolve_blocks` takes the six blocks as a user gives them to
:func:`omnispin.toolbox.omav.simulate` (``None`` for the default, a Python callable, a
:class:`~omnispin.toolbox.loop.CasadiBlock`, a CasADi Function or an object with a
``casadi_block`` method) and returns :class:`LoopBlocks`: the Python callables the Python loop
calls, and, for the compiled batched simulator, each block's CasADi form
(:meth:`LoopBlocks.casadi_blocks`). The call conventions are those of
:mod:`omnispin.toolbox.loop`, with the Omav's signals:

* estimator ``(measurement: Measurement) -> Estimate``; CasADi ``measurement -> estimate``;
* controller ``(reference: Reference, estimate: Estimate, dt) -> W_des``; CasADi
  ``(reference, estimate) -> W_des``; an object's ``casadi_block(dt)`` gets the control
  period;
* compensator ``(W_des[, estimate=..., t=...]) -> W_cmd``; CasADi ``(W_des, estimate, t) ->
  W_cmd`` (a bare Function may also be ``W_des -> W_cmd``);
* allocator ``(W_cmd) -> result`` with ``result.u`` and ``result.status``; CasADi ``W_cmd ->
  (u, status)`` (a bare Function may be ``W_cmd -> u``);
* plant: :func:`omnispin.toolbox.omav.plant.as_plant`;
* disturbance ``(t, state) -> w_dist``; CasADi ``(t, x) -> w_dist``.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from omnispin.solvers.allocation import make_allocator, status_name
from omnispin.symbolic.omav import N_ACTUATORS, N_STATES
from omnispin.symbolic.omav_loop import (
    ESTIMATE,
    MEASUREMENT,
    REFERENCE,
    identity_compensator,
    zero_disturbance,
)
from omnispin.toolbox.loop import BlockRunner, CasadiBlock
from omnispin.toolbox.omav.control import Estimate, GeometricController, Reference
from omnispin.toolbox.omav.estimation import Measurement, MocapImuEstimator
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import as_plant
from omnispin.toolbox.omav.trajectories import Trajectory

if TYPE_CHECKING:
    from omnispin.toolbox.omav.simulation import SimulationConfig as SimulationSettings

__all__ = ["ROLES", "LoopBlocks", "loop_blocks", "resolve_blocks"]

ROLES = ("estimator", "controller", "compensator", "allocator", "plant", "disturbance")


def _wrap(
    function: ca.Function, inputs: list[ca.SX], outputs: list[ca.SX], name: str
) -> CasadiBlock:
    """A block from a bare Function: its signals plus empty state and parameters."""
    state, params = ca.SX.sym("state", 0), ca.SX.sym("params", 0)
    block = ca.Function(name, [*inputs, state, params], [*outputs, state])
    return CasadiBlock(block)


#: Each role's CasADi block: sizes of its signals in and its outputs out (then the state).
_SIGNATURES: dict[str, tuple[tuple[int, ...], tuple[int, ...]]] = {
    "estimator": ((MEASUREMENT.size,), (ESTIMATE.size,)),
    "controller": ((REFERENCE.size, ESTIMATE.size), (6,)),
    "compensator": ((6, ESTIMATE.size, 1), (6,)),
    "allocator": ((6,), (N_ACTUATORS, 1)),
    "disturbance": ((1, N_STATES), (6,)),
}


def _checked(block: CasadiBlock, role: str) -> CasadiBlock:
    """``block``, if its Function has the role's signature; else a ValueError naming both.

    ``(signals..., state, params) -> (outputs..., state_next)`` with the sizes of
    :data:`_SIGNATURES` and ``state_next`` the size of ``state``.
    """
    f = block.function
    signals, outputs = _SIGNATURES[role]
    n_in, n_out = len(signals) + 2, len(outputs) + 1
    shape = (f"({', '.join(map(str, signals))}, state, params) -> "
             f"({', '.join(map(str, outputs))}, state_next)")
    ok = f.n_in() == n_in and f.n_out() == n_out
    ok = ok and all(f.numel_in(i) == n for i, n in enumerate(signals))
    ok = ok and all(f.numel_out(i) == n for i, n in enumerate(outputs))
    ok = ok and f.numel_out(n_out - 1) == f.numel_in(n_in - 2)
    if not ok:
        sizes_in = ", ".join(str(f.numel_in(i)) for i in range(f.n_in()))
        sizes_out = ", ".join(str(f.numel_out(i)) for i in range(f.n_out()))
        raise ValueError(f"the {role} block {f.name()!r} must be {shape} (sizes); it is "
                         f"({sizes_in}) -> ({sizes_out})")  # fmt: skip
    return block


def _bare(function: ca.Function) -> ca.Function:
    return function.expand() if function.is_a("MXFunction") else function


def _controller_block(function: ca.Function) -> CasadiBlock:
    if function.n_in() != 2:
        raise ValueError("a CasADi controller is (reference, estimate) -> W_des")
    ref, est = ca.SX.sym("reference", REFERENCE.size), ca.SX.sym("estimate", ESTIMATE.size)
    return _wrap(function, [ref, est], [ca.reshape(_bare(function)(ref, est), 6, 1)],
                 f"{function.name()}_block")  # fmt: skip


def _compensator_block(function: ca.Function) -> CasadiBlock:
    w, est, t = ca.SX.sym("W_des", 6), ca.SX.sym("estimate", ESTIMATE.size), ca.SX.sym("t")
    f = _bare(function)
    if function.n_in() == 1:
        out = f(w)
    elif function.n_in() == 3:
        out = f(w, est, t)
    else:
        raise ValueError("a CasADi compensator is W_des -> W_cmd or (W_des, estimate, t) -> W_cmd")
    return _wrap(function, [w, est, t], [ca.reshape(out, 6, 1)], f"{function.name()}_block")


def _allocator_block(function: ca.Function) -> CasadiBlock:
    if function.n_in() != 1:
        raise ValueError("a CasADi allocator is W_cmd -> u or W_cmd -> (u, status)")
    w = ca.SX.sym("W_cmd", 6)
    out = _bare(function).call([w])
    status = out[1] if len(out) > 1 else ca.SX(0)
    return _wrap(function, [w], [ca.reshape(out[0], N_ACTUATORS, 1), status],
                 f"{function.name()}_block")  # fmt: skip


def _disturbance_block(function: ca.Function) -> CasadiBlock:
    if function.n_in() != 2:
        raise ValueError("a CasADi disturbance is (t, x) -> w_dist")
    t, x = ca.SX.sym("t"), ca.SX.sym("x", N_STATES)
    return _wrap(function, [t, x], [ca.reshape(_bare(function)(t, x), 6, 1)],
                 f"{function.name()}_block")  # fmt: skip


class _RunnerBlock:
    """A CasADi block called from Python (the adapters below add the role's call)."""

    def __init__(self, block: CasadiBlock) -> None:
        self.block, self.runner = block, BlockRunner(block)

    def casadi_block(self, dt: float | None = None) -> CasadiBlock:
        return self.block

    def reset(self) -> None:
        self.runner.reset()


class _BlockController(_RunnerBlock):
    def __call__(self, reference: Reference, estimate: Estimate, dt: float) -> np.ndarray:
        return self.runner(reference.vector(), estimate.vector())[0]


class _BlockEstimator(_RunnerBlock):
    def __call__(self, measurement: Measurement) -> Estimate:
        return Estimate.from_vector(self.runner(measurement.vector())[0])


class _BlockCompensator(_RunnerBlock):
    def __call__(
        self, wrench_des: np.ndarray, *, estimate: Estimate | None = None, t: float = 0.0
    ) -> np.ndarray:
        est = np.zeros(ESTIMATE.size) if estimate is None else estimate.vector()
        return self.runner(wrench_des, est, t)[0]


@dataclass(frozen=True)
class _Allocation:
    u: np.ndarray
    status: str


class _BlockAllocator(_RunnerBlock):
    def __call__(self, wrench_cmd: np.ndarray) -> _Allocation:
        u, code = self.runner(wrench_cmd)
        return _Allocation(u, status_name(int(code[0])))


class _BlockDisturbance(_RunnerBlock):
    def __call__(self, t: float, state: np.ndarray) -> np.ndarray:
        return self.runner(t, state)[0]


def _takes_context(function: Callable[..., Any]) -> bool:
    """Whether a compensator accepts the ``estimate`` and ``t`` keywords."""
    try:
        params = inspect.signature(function).parameters.values()
    except (TypeError, ValueError):
        return False
    names = {p.name for p in params}
    return any(p.kind is p.VAR_KEYWORD for p in params) or {"estimate", "t"} <= names


@dataclass
class LoopBlocks:
    """The six blocks of one Omav loop, as Python callables with their CasADi forms.

    Examples
    --------
    The default blocks all have CasADi forms, with the identity and the zero wrench standing
    in for the missing compensator and disturbance; a compensator that takes the keywords
    gets the estimate and the time, and must return a 6-vector:

    >>> import numpy as np
    >>> from dataclasses import replace
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> from omnispin.toolbox.omav.simulation import SimulationConfig
    >>> pitch = trajectory("pitch")
    >>> blocks = loop_blocks(OmavParams.reference(), pitch, SimulationConfig(), plant="nominal")
    >>> forms = blocks.casadi_blocks()
    >>> list(forms) == list(ROLES), forms["compensator"].function.name()
    (True, 'omav_identity_compensator')
    >>> ref = pitch.sample(0.0)
    >>> estimate = Estimate(ref.position, ref.velocity, ref.rotation, ref.omega)
    >>> wrench = np.array([0.0, 0.0, 39.24, 0.0, 0.0, 0.0])
    >>> bool(np.array_equal(blocks.compensate(wrench, estimate, 0.0), wrench))
    True
    >>> late = replace(blocks, compensator=lambda w, estimate, t: w + [0.0, 0.0, t, 0.0, 0.0, 0.0])
    >>> late.compensate(wrench, estimate, 2.0).tolist()
    [0.0, 0.0, 41.24, 0.0, 0.0, 0.0]
    >>> replace(blocks, compensator=lambda w: w[:3]).compensate(wrench, estimate, 0.0)
    Traceback (most recent call last):
    ...
    ValueError: a compensator must return the 6-vector W_cmd
    """

    estimator: Any
    controller: Any
    compensator: Any | None  #: ``None``: the identity
    allocator: Any
    plant: Any
    disturbance: Any | None  #: ``None``: no external wrench
    dt_control: float

    def compensate(self, wrench_des: np.ndarray, estimate: Estimate, t: float) -> np.ndarray:
        """Call the compensator as the protocol says (identity when there is none)."""
        if self.compensator is None:
            return wrench_des
        if _takes_context(self.compensator):
            out = self.compensator(wrench_des, estimate=estimate, t=t)
        else:
            out = self.compensator(wrench_des)
        wrench = np.asarray(out, dtype=float).ravel()
        if wrench.shape != (6,):
            raise ValueError("a compensator must return the 6-vector W_cmd")
        return wrench

    def casadi_blocks(self) -> dict[str, CasadiBlock]:
        """Every block's CasADi form, for the compiled simulator.

        Raises
        ------
        ValueError
            Naming a block that is a Python callable without a CasADi form.
        """
        out = {}
        for role in ROLES:
            block = getattr(self, role)
            if block is None:
                fallback = identity_compensator() if role == "compensator" else zero_disturbance()
                out[role] = CasadiBlock(fallback)
                continue
            form = getattr(block, "casadi_block", None)
            if isinstance(block, CasadiBlock):
                out[role] = block
            elif callable(form):
                out[role] = form(self.dt_control) if role == "controller" else form()
            else:
                raise ValueError(
                    f"the {role} {block!r} is a Python callable; the compiled simulator needs "
                    "every block as a CasADi block (a CasadiBlock, a CasADi Function or an "
                    "object with casadi_block())"
                )
        return out

    def reset(self) -> None:
        """Reset every block that can be reset."""
        for role in ROLES:
            reset = getattr(getattr(self, role), "reset", None)
            if callable(reset):
                reset()


def loop_blocks(
    params: OmavParams, trajectory: Trajectory, config: SimulationSettings, **blocks: Any
) -> LoopBlocks:
    """:func:`resolve_blocks` for a flight along ``trajectory`` with the settings ``config``.

    The default estimator starts from the reference's pose at ``t = 0``.

    Examples
    --------
    The defaults: at rest on the start of the pitching trajectory the geometric controller
    commands the hover wrench, which the allocation (5.8) reproduces through ``h(u)`` (5.2):

    >>> import numpy as np
    >>> from omnispin.symbolic.omav import actuation_map
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> from omnispin.toolbox.omav.simulation import SimulationConfig
    >>> omav, pitch = OmavParams.reference(), trajectory("pitch")
    >>> blocks = loop_blocks(omav, pitch, SimulationConfig(), plant="nominal")
    >>> [type(getattr(blocks, role)).__name__ for role in ("estimator", "controller", "allocator")]
    ['MocapImuEstimator', 'GeometricController', 'PinvAllocator']
    >>> blocks.compensator, blocks.disturbance, blocks.dt_control
    (None, None, 0.004)
    >>> ref = pitch.sample(0.0)
    >>> estimate = Estimate(ref.position, ref.velocity, ref.rotation, ref.omega)
    >>> wrench = blocks.controller(ref, estimate, blocks.dt_control)
    >>> (wrench.round(3) + 0.0).tolist()
    [0.0, 0.0, 39.24, 0.0, 0.0, 0.0]
    >>> allocation = blocks.allocator(blocks.compensate(wrench, estimate, 0.0))
    >>> achieved = actuation_map()(allocation.u, omav.vector()).full().ravel()
    >>> allocation.status, bool(np.allclose(achieved, wrench))
    ('exact', True)
    """
    timing = config.timing
    ref = trajectory.sample(0.0)
    return resolve_blocks(
        params,
        Estimate(ref.position, ref.velocity, ref.rotation, ref.omega),
        dt_control=config.dt_control,
        dt_mocap=timing.mocap_every * timing.dt,
        allocation=config.allocation,
        rate_limit=config.tilt_rate_limit,
        filter_alpha=config.filter_alpha,
        filter_beta=config.filter_beta,
        plant_seed=config.plant_seed,
        **blocks,
    )


def resolve_blocks(
    params: OmavParams,
    initial: Estimate,
    *,
    dt_control: float,
    dt_mocap: float,
    allocation: str,
    rate_limit: bool,
    filter_alpha: float,
    filter_beta: float,
    plant: Any,
    plant_seed: int,
    controller: Any = None,
    compensator: Any = None,
    allocator: Any = None,
    estimator: Any = None,
    disturbance: Any = None,
    true_params: OmavParams | None = None,
) -> LoopBlocks:
    """The loop's blocks from what the user passed (``None``: the default block).

    The blocks of the flight computer (estimator, controller, allocator) are ``params``'s; a
    named plant is the true vehicle's, ``true_params`` (``params`` if ``None``).

    Raises
    ------
    ValueError
        If a block is of no accepted kind, naming the block.

    Examples
    --------
    A CasADi Function becomes a block called from Python; a Python callable runs in the
    Python loop only, and something that is not callable is refused:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> rest = Estimate(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
    >>> settings = dict(dt_control=0.004, dt_mocap=0.01, allocation="pinv", rate_limit=False,
    ...                 filter_alpha=0.5, filter_beta=0.1, plant="nominal", plant_seed=0)
    >>> W = ca.SX.sym("W", 6)
    >>> half = ca.Function("half", [W], [0.5 * W])
    >>> blocks = resolve_blocks(omav, rest, **settings, compensator=half,
    ...                         disturbance=lambda t, x: np.zeros(6))
    >>> blocks.compensate(np.array([0.0, 0.0, 39.24, 0.0, 0.0, 0.0]), rest, 0.0).tolist()
    [0.0, 0.0, 19.62, 0.0, 0.0, 0.0]
    >>> blocks.casadi_blocks()
    Traceback (most recent call last):
    ...
    ValueError: the disturbance <function <lambda> at 0x...> is a Python callable; the ...
    >>> resolve_blocks(omav, rest, **settings, controller=42)
    Traceback (most recent call last):
    ...
    ValueError: the controller must be callable or a CasADi block, got 42
    """
    if estimator is None:
        estimator = MocapImuEstimator(
            params, initial, dt=dt_control, dt_mocap=dt_mocap, alpha=filter_alpha,
            beta=filter_beta,
        )  # fmt: skip
    elif isinstance(estimator, (CasadiBlock, ca.Function)):
        if isinstance(estimator, ca.Function):
            m = ca.SX.sym("measurement", MEASUREMENT.size)
            estimator = _wrap(estimator, [m], [ca.reshape(_bare(estimator)(m), ESTIMATE.size, 1)],
                              f"{estimator.name()}_block")  # fmt: skip
        estimator = _BlockEstimator(_checked(estimator, "estimator"))
    if controller is None:
        controller = GeometricController(params)
    elif isinstance(controller, ca.Function):
        controller = _BlockController(_controller_block(controller))
    elif isinstance(controller, CasadiBlock):
        controller = _BlockController(_checked(controller, "controller"))
    if isinstance(compensator, ca.Function):
        compensator = _BlockCompensator(_compensator_block(compensator))
    elif isinstance(compensator, CasadiBlock):
        compensator = _BlockCompensator(_checked(compensator, "compensator"))
    if allocator is None:
        allocator = make_allocator(
            allocation, params, dt=dt_control if rate_limit and allocation != "qp" else None
        )
    elif isinstance(allocator, ca.Function):
        allocator = _BlockAllocator(_allocator_block(allocator))
    elif isinstance(allocator, CasadiBlock):
        allocator = _BlockAllocator(_checked(allocator, "allocator"))
    if isinstance(disturbance, ca.Function):
        disturbance = _BlockDisturbance(_disturbance_block(disturbance))
    elif isinstance(disturbance, CasadiBlock):
        disturbance = _BlockDisturbance(_checked(disturbance, "disturbance"))
    for role, block in (
        ("estimator", estimator), ("controller", controller), ("compensator", compensator),
        ("allocator", allocator), ("disturbance", disturbance),
    ):  # fmt: skip
        if block is not None and not callable(block):
            raise ValueError(f"the {role} must be callable or a CasADi block, got {block!r}")
    return LoopBlocks(
        estimator=estimator,
        controller=controller,
        compensator=compensator,
        allocator=allocator,
        plant=as_plant(plant, params if true_params is None else true_params, seed=plant_seed),
        disturbance=disturbance,
        dt_control=dt_control,
    )

