"""Control allocation of the Omav: from a wrench command to the 18 actuator commands (5.8).

Three allocations, each returning an :class:`AllocationResult` (actuator commands ``u``, the
wrench ``h(u)`` they achieve under the approximate actuation map (5.2), the wrench error and a
status):

* :func:`allocate_pinv` -- the mapping ``n(W)`` of (5.8) as in the works the thesis cites
  (Bodie et al. 2019, Kamel et al. 2018): each arm's force is decomposed into a vertical and a
  lateral component, which makes the wrench the static linear map ``W = A v`` of
  :func:`omnispin.symbolic.omav.decomposed_matrix`; ``v = A^+ W``, tilt ``alpha_i = atan2(v_2i+1,
  v_2i)``, arm thrust ``T_i = ||(v_2i, v_2i+1)||`` split equally between the coaxial pair, then
  ``sat(.)``.
* :class:`QPAllocator` -- the same decomposition as a warm-started QP (qpsolvers, OSQP by
  default): rotor effort plus a penalty on tilt change, thrust bounds as linear inequalities;
  the weighted wrench error is minimised instead when the wrench is infeasible.
* :class:`NLPAllocator` -- a CasADi NLP in the original 18 actuators, with the pair's
  differential thrust and tilt-rate limits, as a reference for the other two.

The coaxial pair's differential thrust ``D_i = f_iu - f_il`` produces the drag torque
``kappa D_i n_i`` (mostly about the body z-axis). The decomposition keeps ``D_i = 0`` (equal
split), so the drag torques of each pair cancel and the linear map is exact; only the NLP uses
``D_i`` as an extra degree of freedom.

Statuses: ``"exact"`` when ``||h(u) - W_cmd|| <= EXACT_TOL * max(1, ||W_cmd||)``,
``"saturated"`` when the bounds prevent that (the returned ``u`` is the method's best
bounded solution), ``"rate_limited"`` when the servo rate limit changed a tilt (pinv and NLP
with a control period ``dt``; for the NLP, when a tilt lies on its rate bound and the wrench
is not achieved; a step both saturated and rate-limited is ``"rate_limited"``),
``"infeasible"`` when no solution could be computed
(non-finite wrench command or solver failure); ``u`` then falls back to the previous command
or to idle thrust at zero tilt. ``u`` is never NaN. A least-error solution (QP, NLP) is never
worse than the saturated pseudo-inverse's: that allocation is the solvers' first candidate.

The allocators take the vehicle as its parameter vector (layout
:data:`omnispin.symbolic.omav.PARAMETERS`) or any object with a ``vector()`` method, such as
:class:`omnispin.toolbox.omav.OmavParams`. :data:`ALLOCATORS` is the registry the simulator
and the command line read.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np
import osqp
import qpsolvers
import scipy.sparse as sp
from omnispin.symbolic.block import CasadiBlock, all_finite
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.omav import (
    ACTUATORS,
    N_ACTUATORS,
    N_ARMS,
    N_DECOMPOSED,
    N_PARAMETERS,
    N_ROTORS,
    PARAMETER,
    Params,
    actuation_map,
    actuation_wrench,
    decomposed_matrix,
    parameter_vector,
)
from omnispin.symbolic.omav_loop import (
    ALLOCATION_STATUS,
    ALLOCATOR_PARAMETERS,
    ALLOCATOR_STATE,
    EXACT_TOL,
    pinv_allocator,
)
from qpsolvers.exceptions import QPError

__all__ = [
    "ALLOCATORS",
    "STATUSES",
    "WRENCH_LIMIT",
    "AllocationResult",
    "NLPAllocator",
    "PinvAllocator",
    "QPAllocator",
    "actuation",
    "allocate_pinv",
    "make_allocator",
    "pinv_allocation",
    "status_name",
]

#: The statuses of an allocation (:attr:`AllocationResult.status`), from the best to the worst.
STATUSES: tuple[str, ...] = ("exact", "saturated", "rate_limited", "infeasible")

#: Largest entry of a wrench command the allocations take as it is [N, N m]; a larger command
#: is scaled down to it (same direction) before the allocation. Far beyond any wrench an Omav
#: achieves (the reference vehicle's rotors sum to 96 N), and below the magnitudes at which
#: the pseudo-inverse would overflow or a QP solver refuse its data.
WRENCH_LIMIT = 1e6


def _norm(x: np.ndarray) -> float:
    """Euclidean norm without overflow (a wrench of 1e155 N has a finite norm)."""
    return math.hypot(*np.ravel(x))


@dataclass(frozen=True)
class AllocationResult:
    """Outcome of one allocation.

    Examples
    --------
    A wrench command that is not six finite numbers is ``infeasible``; the commands fall back
    to idle thrust at zero tilt, never NaN:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> result = allocate_pinv(np.full(6, np.nan), omav)
    >>> result.status, result.method, result.message
    ('infeasible', 'pinv', 'the wrench command must be six finite numbers')
    >>> bool(np.all(result.u[:12] == omav.thrust_min)), bool(np.all(result.u[12:] == 0.0))
    (True, True)
    """

    u: np.ndarray  #: actuator commands: 12 rotor thrusts [N], 6 tilt angles [rad]
    wrench_achieved: np.ndarray  #: h(u), the wrench the commands produce under (5.2)
    wrench_error: float  #: ||h(u) - W_cmd||_2 over (N, N m)
    status: str  #: one of :data:`STATUSES`
    method: str  #: "pinv", "qp" or "nlp"
    message: str = ""  #: what happened when the status is not "exact"
    #: the method's own solution before the final clipping to the bounds (for checks)
    unclipped: np.ndarray | None = None


def status_name(code: int) -> str:
    """The status of an allocation status code (bits of ``ALLOCATION_STATUS``).

    Examples
    --------
    A code with several bits set is named by the one that takes precedence:

    >>> status_name(0), status_name(1), status_name(1 | 2), status_name(4 | 1)
    ('exact', 'saturated', 'rate_limited', 'infeasible')
    """
    code = int(code)
    if code & ALLOCATION_STATUS["infeasible"]:
        return "infeasible"
    if code & ALLOCATION_STATUS["rate_limited"]:
        return "rate_limited"
    if code & ALLOCATION_STATUS["saturated"]:
        return "saturated"
    return "exact"


class _Bounds:
    """The actuator bounds of a parameter vector."""

    def __init__(self, p: np.ndarray) -> None:
        named = {name: float(p[PARAMETER.index(name)]) for name in PARAMETER.names}
        self.thrust_min = named["thrust_min"]
        self.thrust_max = named["thrust_max"]
        self.tilt_min = named["tilt_min"]
        self.tilt_max = named["tilt_max"]
        self.tilt_rate_max = named["tilt_rate_max"]
        self.arm_length = named["arm_length"]


def actuation(u: np.ndarray, params: object) -> np.ndarray:
    """Evaluate the actuation map ``h(u)`` (5.2) numerically.

    Examples
    --------
    Equal thrusts with the arms untilted give a pure vertical force, the sum of the twelve
    thrusts; the coaxial pairs' drag torques cancel:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> u = np.r_[np.full(12, 3.0), np.zeros(6)]  # 3 N per rotor, zero tilt
    >>> actuation(u, OmavParams.reference()).round(9)
    array([ 0.,  0., 36.,  0.,  0.,  0.])
    """
    return np.asarray(actuation_map()(u, parameter_vector(params))).ravel()


def decomposed(params: object) -> np.ndarray:
    """The 6 x 12 matrix ``A`` of the decomposed linear map ``W = A v``."""
    return np.asarray(decomposed_matrix()(parameter_vector(params)))


def actuators_from_decomposed(v: np.ndarray) -> np.ndarray:
    """Actuator commands from the decomposed forces: tilt = atan2, arm thrust = norm.

    The arm thrust ``T_i`` is split equally between the coaxial pair (no differential thrust).
    """
    pairs = np.reshape(v, (N_ARMS, 2))
    thrust = np.hypot(pairs[:, 0], pairs[:, 1])
    tilt = np.arctan2(pairs[:, 1], pairs[:, 0])
    return np.concatenate([np.repeat(0.5 * thrust, 2), tilt])


def decomposed_from_actuators(u: np.ndarray) -> np.ndarray:
    """Decomposed forces ``v`` of actuator commands (exact for equal split in each pair)."""
    thrust = u[ACTUATORS["f"]].reshape(N_ARMS, 2).sum(axis=1)
    tilt = u[ACTUATORS["alpha"]]
    return np.column_stack([thrust * np.cos(tilt), thrust * np.sin(tilt)]).ravel()


def saturate(u: np.ndarray, params: object) -> np.ndarray:
    """The saturation ``sat(.)`` of (5.8): clip thrusts and tilt angles to their bounds."""
    b = _Bounds(parameter_vector(params))
    return np.concatenate(
        [
            np.clip(u[ACTUATORS["f"]], b.thrust_min, b.thrust_max),
            np.clip(u[ACTUATORS["alpha"]], b.tilt_min, b.tilt_max),
        ]
    )


def idle_command(params: object) -> np.ndarray:
    """Idle thrust on every rotor at zero tilt, the fallback of an infeasible allocation."""
    b = _Bounds(parameter_vector(params))
    return np.concatenate([np.full(N_ROTORS, b.thrust_min), np.zeros(N_ARMS)])


def _result(
    u: np.ndarray,
    wrench: np.ndarray,
    params: object,
    method: str,
    message: str = "",
    unclipped: np.ndarray | None = None,
) -> AllocationResult:
    achieved = actuation(u, params)
    error = _norm(achieved - wrench)
    exact = error <= EXACT_TOL * max(1.0, _norm(wrench))
    status = "exact" if exact else "saturated"
    if status == "saturated" and not message:
        message = "the wrench command is not achievable within the actuator bounds"
    return AllocationResult(u, achieved, error, status, method, message, unclipped)


def _infeasible(
    wrench: np.ndarray, params: object, method: str, message: str, fallback: np.ndarray | None
) -> AllocationResult:
    u = idle_command(params) if fallback is None else saturate(np.asarray(fallback), params)
    achieved = actuation(u, params)
    finite = np.where(np.isfinite(wrench), wrench, 0.0)
    return AllocationResult(
        u, achieved, _norm(achieved - finite), "infeasible", method, message
    )


@cache
def pinv_allocation() -> ca.Function:
    """The allocation ``u_cmd = sat(n(W_cmd))`` of (5.8) as a CasADi Function.

    Inputs ``W`` (wrench command, body frame) and ``p``; outputs ``u`` and ``status``. The
    pseudo-inverse is ``A^T (A A^T)^-1`` of the decomposed matrix. A wrench command with a
    NaN or infinite entry gives ``status = -1`` and the idle command (:func:`idle_command`,
    as :class:`PinvAllocator` returns for it); otherwise ``status = 0``. A command with an
    entry above :data:`WRENCH_LIMIT` is scaled down to it first. ``u`` is finite and inside
    the actuator bounds for every input (in C built without ``-ffast-math``, which would let
    the compiler assume the NaN test away). This Function is the one exported to C
    (``omnispin omav codegen``, :mod:`omnispin.toolbox.bench.omav`).

    Examples
    --------
    The Function's commands reproduce the wrench (5.2) and are those of
    :func:`allocate_pinv`; a NaN command gives status -1 and idle thrust at zero tilt:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> allocation = pinv_allocation()
    >>> wrench = np.array([1.0, -0.5, omav.mass * omav.gravity, 0.1, 0.0, 0.05])
    >>> u, status = allocation(wrench, omav.vector())
    >>> u = np.asarray(u).ravel()
    >>> float(status), u.shape, bool(np.allclose(actuation(u, omav), wrench))
    (0.0, (18,), True)
    >>> bool(np.allclose(u, allocate_pinv(wrench, omav).u))
    True
    >>> u, status = allocation(np.full(6, np.nan), omav.vector())
    >>> float(status), bool(np.array_equal(np.asarray(u).ravel(), idle_command(omav)))
    (-1.0, True)
    """
    wrench = ca.SX.sym("W", 6)
    p = ca.SX.sym("p", N_PARAMETERS)
    par = Params(p)
    big_a = decomposed_matrix()(p)
    # entries above WRENCH_LIMIT scaled down to it, as the allocators do (no division by zero)
    command = wrench * (WRENCH_LIMIT / ca.fmax(ca.mmax(ca.fabs(wrench)), WRENCH_LIMIT))
    v = ca.mtimes(big_a.T, ca.solve(ca.mtimes(big_a, big_a.T), command))
    thrusts, tilts = [], []
    for i in range(N_ARMS):
        half = 0.5 * ca.norm_2(v[2 * i : 2 * i + 2])
        half = ca.fmin(ca.fmax(half, par.thrust_min), par.thrust_max)
        thrusts += [half, half]
        tilt = ca.atan2(v[2 * i + 1], v[2 * i])
        tilts.append(ca.fmin(ca.fmax(tilt, par.tilt_min), par.tilt_max))
    u = ca.vertcat(*thrusts, *tilts)
    finite = all_finite(wrench)
    idle = ca.vertcat(ca.repmat(par.thrust_min, N_ROTORS, 1), ca.SX.zeros(N_ARMS))
    u = ca.if_else(finite, u, idle)
    status = ca.if_else(finite, 0.0, -1.0)
    return ca.Function("omav_pinv_allocation", [wrench, p], [u, status], ["W", "p"],
                       ["u", "status"])  # fmt: skip


class _Allocator:
    """Common entry point: a wrench command that is not six finite numbers is ``infeasible``.

    Subclasses set ``method``, call :meth:`_setup` and implement ``_allocate`` for a valid
    wrench command; ``previous`` is the last command or ``None``.
    """

    method: str
    previous: np.ndarray | None

    def _setup(self, params: object) -> None:
        self.params = params
        self.p = parameter_vector(params)
        self.bounds = _Bounds(self.p)
        self.matrix = decomposed(self.p)
        self.pinv = np.linalg.pinv(self.matrix)
        self.previous = None

    def reset(self) -> None:
        """Forget the previous command."""
        self.previous = None

    def __call__(self, wrench: np.ndarray) -> AllocationResult:
        """Allocate the wrench command ``W_cmd`` (force [N], torque [N m], body frame).

        A command that is not finite gives the status ``"infeasible"`` and a safe command (the
        previous one, or idle); one of another size is a :class:`ParameterError`.
        """
        wrench = np.asarray(wrench, dtype=float).ravel()
        if wrench.shape != (6,):
            raise ParameterError("wrench", f"must have the 6 entries F_x, F_y, F_z, M_x, M_y, "
                                 f"M_z of a wrench command (got {wrench.size})")  # fmt: skip
        if not bool(np.all(np.isfinite(wrench))):
            return _infeasible(
                wrench, self.p, self.method,
                "the wrench command must be six finite numbers", self.previous,
            )
        largest = float(np.max(np.abs(wrench)))
        if largest <= WRENCH_LIMIT:
            return self._allocate(wrench)
        result = self._allocate(wrench * (WRENCH_LIMIT / largest))
        return dataclasses.replace(
            result, wrench_error=_norm(result.wrench_achieved - wrench), status="saturated",
            message=f"the wrench command was scaled down to entries of at most {WRENCH_LIMIT:g}"
            + (f"; {result.message}" if result.message else ""),
        )  # fmt: skip

    def _allocate(self, wrench: np.ndarray) -> AllocationResult:
        raise NotImplementedError

    def _least_error_guard(
        self, candidate: np.ndarray | None, wrench: np.ndarray, weights: np.ndarray
    ) -> tuple[np.ndarray | None, bool]:
        """The better of a solver's candidate and the saturated pseudo-inverse, by weighted error.

        The pseudo-inverse allocation is feasible for every least-error problem here, so a
        solver that stopped at a worse point (e.g. for a wrench of 1e30) is overruled by it.
        Returns the command and whether the pseudo-inverse's was taken.
        """
        fallback = saturate(actuators_from_decomposed(self.pinv @ wrench), self.p)

        def cost(u: np.ndarray) -> float:
            r = actuation(u, self.p) - wrench
            return float(r @ (weights * r))

        if candidate is None or cost(fallback) < cost(candidate):
            return fallback, True
        return candidate, False


class PinvAllocator(_Allocator):
    """The pseudo-inverse allocation ``sat(n(W))`` of (5.8) with ``A^+`` computed once.

    With a control period ``dt`` the saturation also limits each tilt change to
    ``tilt_rate_max * dt`` (status ``"rate_limited"``), so the commands respect the servo's
    rate. The allocation is the CasADi block
    :func:`omnispin.symbolic.omav_loop.pinv_allocator` (see :meth:`casadi_block`).

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> hover = PinvAllocator(omav)(np.array([0, 0, omav.mass * omav.gravity, 0, 0, 0]))
    >>> hover.status, round(float(hover.u[0]), 4), bool(abs(hover.u[12:]).max() < 1e-12)
    ('exact', 3.27, True)
    """

    method = "pinv"

    def __init__(self, params: object, *, dt: float | None = None) -> None:
        self._setup(params)
        self.dt = dt
        b = self.bounds
        self.block = CasadiBlock(
            pinv_allocator(),
            np.zeros(ALLOCATOR_STATE.size),
            ALLOCATOR_PARAMETERS.pack(
                pinv=self.pinv.ravel(order="F"), matrix=self.matrix.ravel(order="F"),
                thrust_min=b.thrust_min, thrust_max=b.thrust_max, tilt_min=b.tilt_min,
                tilt_max=b.tilt_max, tilt_reach=b.tilt_rate_max * (dt or 0.0),
                rate_limit=float(dt is not None),
            ),
        )  # fmt: skip
        self.reset()

    def casadi_block(self) -> CasadiBlock:
        """The allocation as a CasADi block (fresh state)."""
        return self.block

    def reset(self) -> None:
        """Forget the previous command (and the rate limit's reference)."""
        self.previous = None
        self._state = self.block.state0.copy()

    def _allocate(self, wrench: np.ndarray) -> AllocationResult:
        u, code, state = self.block.function(wrench, self._state, self.block.params)
        self._state = np.asarray(state).ravel()
        u = np.asarray(u).ravel()
        self.previous = u
        status = status_name(int(code))
        result = _result(u, wrench, self.p, self.method)
        if status == "rate_limited":
            return dataclasses.replace(
                result, status=status, message="the servo rate limit changed a tilt command"
            )
        return result


def allocate_pinv(wrench: np.ndarray, params: object) -> AllocationResult:
    """Allocate a wrench command with the pseudo-inverse mapping ``sat(n(W))`` of (5.8).

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> wrench = np.array([1.0, -0.5, omav.mass * omav.gravity, 0.1, 0.0, 0.05])
    >>> result = allocate_pinv(wrench, omav)
    >>> result.status, result.u.shape  # 12 rotor thrusts, 6 tilt angles
    ('exact', (18,))
    >>> bool(np.allclose(actuation(result.u, omav), wrench))  # h(u) = W_cmd
    True
    """
    return PinvAllocator(params)(wrench)


def _wrench_weights(weights: np.ndarray | None, bounds: _Bounds) -> np.ndarray:
    """Weights ``S`` of the wrench error: given, or torques weighted by ``1/arm_length^2``."""
    if weights is None:
        torque = 1.0 / bounds.arm_length**2
        weights = np.array([1.0, 1.0, 1.0, torque, torque, torque])
    return np.asarray(weights, dtype=float)


def polygon_normals(sides: int) -> np.ndarray:
    """Outward unit normals of a regular polygon with ``sides`` sides, shape (sides, 2)."""
    angles = 2.0 * np.pi * np.arange(sides) / sides
    return np.column_stack([np.cos(angles), np.sin(angles)])


class QPAllocator(_Allocator):
    """Warm-started QP allocation in the decomposed forces ``v`` (qpsolvers, OSQP by default).

    With ``(x_i, y_i) = (v_2i, v_2i+1)`` and the reference tilt ``alpha_ref,i`` (the previous
    command's, or the pseudo-inverse's on the first call), the QP is::

        min_v  sum_i (x_i^2 + y_i^2) + tilt_weight * sum_i (m_i . (x_i, y_i))^2
        s.t.   A v = W_cmd
               c_k . (x_i, y_i) <= 2 f_max cos(pi / sides)     (k = 1..sides)
               n_i . (x_i, y_i) >= 2 f_min

    where ``n_i = (cos alpha_ref,i, sin alpha_ref,i)`` and ``m_i`` is ``n_i`` turned by 90
    degrees, so ``(m_i . (x_i, y_i))^2 = T_i^2 sin^2(alpha_i - alpha_ref,i)`` penalises the
    tilt change. The polygon is inscribed in the thrust circle ``T_i <= 2 f_max`` and the
    half-plane lies inside ``T_i >= 2 f_min``, so both rotor bounds hold exactly. The effort
    ``sum_i T_i^2`` is twice the rotors' ``sum f^2`` with equal split: without active bounds and
    with ``tilt_weight = 0`` the minimiser is the pseudo-inverse's ``A^+ W``.

    When the equality is infeasible under the bounds, the QP
    ``min (A v - W)^T S (A v - W) + regularization * (effort + tilt penalty)`` over the same
    bounds is solved instead. The idle bound's half-planes lie along the reference headings,
    which may point away from the force an arm has to make near idle; so, up to
    ``heading_rounds`` times in all, the headings of the least-error solution become the
    reference and the equality is tried again (the rounds the envelope computation makes,
    :mod:`omnispin.solvers.wrench_envelope`). If none succeeds, the last least-error solution
    is returned and the result's status says ``"saturated"``. ``S`` is
    ``diag(wrench_weights)``; by default torques are weighted by ``1/arm_length^2``.

    The polygon costs ``1 - cos(pi / polygon_sides)`` of the largest arm thrust (0.86 % with
    24 sides), so near the edge of the envelope a wrench the NLP allocation reaches exactly
    comes out ``"saturated"`` here.

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> wrench = np.array([1.0, -0.5, omav.mass * omav.gravity, 0.1, 0.0, 0.05])
    >>> result = QPAllocator(omav)(wrench)
    >>> result.status, bool(np.allclose(result.wrench_achieved, wrench))
    ('exact', True)

    Without the tilt penalty and with no bound active, the minimiser is the pseudo-inverse's:

    >>> plain = QPAllocator(omav, tilt_weight=0.0)(wrench)
    >>> bool(np.allclose(plain.u, allocate_pinv(wrench, omav).u, atol=1e-6))
    True

    A lift of 1000 N is beyond the twelve 8 N rotors: every rotor at its maximum, 904 N short.

    >>> lift = QPAllocator(omav)(np.array([0.0, 0.0, 1000.0, 0.0, 0.0, 0.0]))
    >>> lift.status, bool(np.all(lift.u[:12] == omav.thrust_max)), round(lift.wrench_error, 6)
    ('saturated', True, 904.0)
    """

    method = "qp"

    def __init__(
        self,
        params: object,
        *,
        tilt_weight: float = 1.0,
        solver: str = "osqp",
        polygon_sides: int = 24,
        wrench_weights: np.ndarray | None = None,
        regularization: float = 1e-6,
        tolerance: float = 1e-9,
        heading_rounds: int = 2,
    ) -> None:
        if solver not in qpsolvers.available_solvers:
            raise ValueError(
                f"QP solver {solver!r} is not available (available: {qpsolvers.available_solvers})"
            )
        if polygon_sides < 4:
            raise ValueError("polygon_sides must be >= 4")
        if heading_rounds < 1:
            raise ValueError("heading_rounds must be >= 1")
        self._setup(params)
        self.heading_rounds = int(heading_rounds)
        self.tilt_weight = float(tilt_weight)
        self.solver = solver
        self.regularization = float(regularization)
        self.tolerance = float(tolerance)
        self.wrench_weights = _wrench_weights(wrench_weights, self.bounds)
        normals = polygon_normals(polygon_sides)
        self._upper_rows = sp.block_diag([normals] * N_ARMS, format="csc")
        self._upper_bound = np.full(
            N_ARMS * polygon_sides, 2.0 * self.bounds.thrust_max * np.cos(np.pi / polygon_sides)
        )
        self._warm: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous command (and the warm start)."""
        self.previous = None
        self._warm = None

    def _solve(self, P, q, G, h, A=None, b=None) -> np.ndarray | None:  # noqa: N803 (QP names)
        problem = qpsolvers.Problem(P, q, G, h, A, b)
        options = {}
        if self.solver == "osqp":
            options = {
                "eps_abs": self.tolerance,
                "eps_rel": self.tolerance,
                "polish": True,
                "max_iter": 20000,
                "raise_error": False,  # a failed solve is reported through solution.found
            }
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                solution = qpsolvers.solve_problem(
                    problem, solver=self.solver, initvals=self._warm, **options
                )
            except (QPError, osqp.OSQPException):  # data the solver refuses (e.g. overflow)
                return None
        if not solution.found or solution.x is None or not np.all(np.isfinite(solution.x)):
            return None
        return np.asarray(solution.x, dtype=float)

    def _round(self, wrench: np.ndarray, ref_tilt: np.ndarray) -> tuple[np.ndarray | None, bool]:
        """One round at the reference headings ``ref_tilt``.

        Returns the least-effort solution ``v`` and ``True``, or the least-error one (``None``
        if that failed too) and ``False``.
        """
        n_ref = np.column_stack([np.cos(ref_tilt), np.sin(ref_tilt)])
        m_ref = np.column_stack([-np.sin(ref_tilt), np.cos(ref_tilt)])
        penalty = sp.block_diag([np.outer(m, m) for m in m_ref], format="csc")
        effort = sp.identity(N_DECOMPOSED, format="csc") + self.tilt_weight * penalty
        lower_rows = sp.block_diag([-n[None, :] for n in n_ref], format="csc")
        G = sp.vstack([self._upper_rows, lower_rows], format="csc")  # noqa: N806
        h = np.concatenate([self._upper_bound, np.full(N_ARMS, -2.0 * self.bounds.thrust_min)])
        v = self._solve(2.0 * effort, np.zeros(N_DECOMPOSED), G, h, self.matrix, wrench)
        if v is not None:
            return v, True
        weights = sp.diags(self.wrench_weights)
        A = sp.csc_matrix(self.matrix)  # noqa: N806
        P = 2.0 * (A.T @ weights @ A + self.regularization * effort)  # noqa: N806
        q = -2.0 * (A.T @ (self.wrench_weights * wrench))
        return self._solve(sp.csc_matrix(P), np.asarray(q).ravel(), G, h), False

    def _error(self, v: np.ndarray, wrench: np.ndarray) -> float:
        """The weighted wrench error of the decomposed forces ``v``, saturated."""
        r = actuation(saturate(actuators_from_decomposed(v), self.p), self.p) - wrench
        return float(r @ (self.wrench_weights * r))

    def _allocate(self, wrench: np.ndarray) -> AllocationResult:
        if self.previous is not None:
            ref_tilt = self.previous[ACTUATORS["alpha"]]
        else:
            pairs = (self.pinv @ wrench).reshape(N_ARMS, 2)
            ref_tilt = np.arctan2(pairs[:, 1], pairs[:, 0])
        best: np.ndarray | None = None  # the least-error solution of least error so far
        for _ in range(self.heading_rounds):
            v, exact = self._round(wrench, ref_tilt)
            if exact or v is None:
                break
            if best is None or self._error(v, wrench) < self._error(best, wrench):
                best = v
            pairs = v.reshape(N_ARMS, 2)  # the least-error solution's headings
            ref_tilt = np.arctan2(pairs[:, 1], pairs[:, 0])
        if not exact:
            v = best
        message = ""
        unclipped = None if v is None else actuators_from_decomposed(v)
        if exact:
            u = saturate(unclipped, self.p)
        else:
            message = "infeasible wrench command: minimised the weighted wrench error instead"
            candidate = None if v is None else saturate(unclipped, self.p)
            u, from_pinv = self._least_error_guard(candidate, wrench, self.wrench_weights)
            if from_pinv:
                message += " (the saturated pseudo-inverse's error was lower)"
        if v is not None:
            self._warm = v
        self.previous = u
        return _result(u, wrench, self.p, self.method, message, unclipped)


@cache
def _nlp_solver(mode: str, plugin: str, equal_split: bool) -> ca.Function:
    """NLP in the 18 actuators; ``mode`` is ``"equality"`` (h(u) = W) or ``"least_error"``.

    Parameters of the NLP: ``(W, alpha_ref, p, tilt_weight, S, regularization)``; with
    ``equal_split`` the constraints ``f_iu = f_il`` are added.
    """
    u = ca.SX.sym("u", N_ACTUATORS)
    wrench = ca.SX.sym("W", 6)
    ref_tilt = ca.SX.sym("alpha_ref", N_ARMS)
    p = ca.SX.sym("p", N_PARAMETERS)
    tilt_weight = ca.SX.sym("tilt_weight")
    weights = ca.SX.sym("S", 6)
    regularization = ca.SX.sym("regularization")
    thrust = u[ACTUATORS["f"]]
    tilt = u[ACTUATORS["alpha"]]
    arm_thrust = thrust[0::2] + thrust[1::2]
    effort = ca.sumsqr(thrust) + 0.5 * tilt_weight * ca.sumsqr(arm_thrust * ca.sin(tilt - ref_tilt))
    residual = actuation_wrench(u, Params(p)) - wrench
    split = thrust[0::2] - thrust[1::2] if equal_split else ca.SX.zeros(0)
    if mode == "equality":
        objective, constraints = effort, ca.vertcat(residual, split)
    else:
        objective = ca.sum1(weights * residual**2) + regularization * effort
        constraints = split
    parameters = ca.vertcat(wrench, ref_tilt, p, tilt_weight, weights, regularization)
    nlp = {"x": u, "p": parameters, "f": objective, "g": constraints}
    if plugin == "ipopt":
        options = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-12,
            "ipopt.max_iter": 500,
            "print_time": False,
        }
    else:
        options = {
            "print_time": False,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "qpsol": "qrqp",
            "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
            "error_on_fail": False,
            "max_iter": 200,
            "tol_pr": 1e-12,
            "tol_du": 1e-12,
        }
    return ca.nlpsol(f"omav_nlp_allocation_{mode}", plugin, nlp, options)


class NLPAllocator(_Allocator):
    """Allocation as a CasADi NLP in the original 18 actuators (ipopt or sqpmethod).

    The NLP minimises the rotor effort ``sum f_k^2`` plus ``tilt_weight / 2 * sum_i
    T_i^2 sin^2(alpha_i - alpha_ref,i)`` (the QP's objective, halved) subject to ``h(u) = W``
    (5.2), the rotor thrust bounds, the tilt bounds and, when ``dt`` is given and a previous
    command exists, the tilt-rate limit ``|alpha_i - alpha_prev,i| <= tilt_rate_max * dt``.
    Unlike the decomposition it may use each pair's differential thrust (its drag torque);
    ``equal_split=True`` removes that freedom, making its feasible set the QP's with exact
    circular thrust bounds. When ``h(u) = W`` is infeasible, the weighted wrench error is
    minimised instead (status ``"saturated"``). The start is the saturated pseudo-inverse.

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> wrench = np.array([1.0, -0.5, omav.mass * omav.gravity, 0.1, 0.0, 0.05])
    >>> result = NLPAllocator(omav)(wrench)
    >>> result.status, bool(np.allclose(result.wrench_achieved, wrench))
    ('exact', True)

    The pseudo-inverse's commands are feasible for the NLP, so its rotor effort is no larger;
    with ``equal_split`` each coaxial pair shares its thrust equally:

    >>> effort = lambda u: float(np.sum(u[:12] ** 2))
    >>> effort(result.u) <= effort(allocate_pinv(wrench, omav).u) + 1e-9
    True
    >>> pairs = NLPAllocator(omav, equal_split=True)(wrench).u[:12].reshape(6, 2)
    >>> bool(np.allclose(pairs[:, 0], pairs[:, 1]))
    True
    """

    method = "nlp"

    def __init__(
        self,
        params: object,
        *,
        tilt_weight: float = 1.0,
        dt: float | None = None,
        equal_split: bool = False,
        plugin: str = "ipopt",
        wrench_weights: np.ndarray | None = None,
        regularization: float = 1e-6,
    ) -> None:
        if plugin not in ("ipopt", "sqpmethod"):
            raise ValueError("plugin must be 'ipopt' or 'sqpmethod'")
        self._setup(params)
        self.tilt_weight = float(tilt_weight)
        self.dt = dt
        self.equal_split = bool(equal_split)
        self.plugin = plugin
        self.regularization = float(regularization)
        self.wrench_weights = _wrench_weights(wrench_weights, self.bounds)
        self._unclipped: np.ndarray | None = None

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        b = self.bounds
        lower_tilt = np.full(N_ARMS, b.tilt_min)
        upper_tilt = np.full(N_ARMS, b.tilt_max)
        if self.previous is not None and self.dt is not None:
            reach = b.tilt_rate_max * self.dt
            prev = self.previous[ACTUATORS["alpha"]]
            lower_tilt = np.maximum(lower_tilt, prev - reach)
            upper_tilt = np.minimum(upper_tilt, prev + reach)
        lower = np.concatenate([np.full(N_ROTORS, b.thrust_min), lower_tilt])
        upper = np.concatenate([np.full(N_ROTORS, b.thrust_max), upper_tilt])
        return lower, upper

    def _solve(
        self,
        mode: str,
        parameters: np.ndarray,
        x0: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> np.ndarray | None:
        solver = _nlp_solver(mode, self.plugin, self.equal_split)
        result = solver(x0=x0, p=parameters, lbx=lower, ubx=upper, lbg=0.0, ubg=0.0)
        x = np.asarray(result["x"]).ravel()
        if not solver.stats()["success"] or not np.all(np.isfinite(x)):
            return None
        self._unclipped = x
        return np.clip(x, lower, upper)

    def _allocate(self, wrench: np.ndarray) -> AllocationResult:
        lower, upper = self._bounds()
        start = saturate(actuators_from_decomposed(self.pinv @ wrench), self.p)
        tilts = ACTUATORS["alpha"]
        ref_tilt = start[tilts] if self.previous is None else self.previous[tilts]
        x0 = np.clip(start, lower, upper)
        parameters = np.concatenate(
            [
                wrench,
                ref_tilt,
                self.p,
                [self.tilt_weight],
                self.wrench_weights,
                [self.regularization],
            ]
        )
        self._unclipped = None
        u = self._solve("equality", parameters, x0, lower, upper)
        message = ""
        if u is None:
            u = self._solve("least_error", parameters, x0, lower, upper)
            message = "infeasible wrench command: minimised the weighted wrench error instead"
            weights = self.wrench_weights

            def cost(command: np.ndarray) -> float:
                r = actuation(command, self.p) - wrench
                return float(r @ (weights * r))

            # the saturated pseudo-inverse, within this step's bounds, is a feasible point
            if u is None or cost(x0) < cost(u):
                u = x0
                message += " (the saturated pseudo-inverse's error was lower)"
        rate_bound = self._at_rate_bound(u, lower, upper)
        self.previous = u
        result = _result(u, wrench, self.p, self.method, message, self._unclipped)
        if result.status == "saturated" and rate_bound:  # the pinv allocation's precedence
            return dataclasses.replace(result, status="rate_limited", message=(
                "the servo rate limit bounded a tilt and the wrench command was not achieved; "
                + result.message))  # fmt: skip
        return result

    def _at_rate_bound(self, u: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
        """Whether a tilt of ``u`` lies on a bound of this step set by the rate limit."""
        if self.previous is None or self.dt is None:
            return False
        tilt, b = ACTUATORS["alpha"], self.bounds
        low, high = lower[tilt], upper[tilt]
        on_low = (low > b.tilt_min + 1e-12) & (u[tilt] <= low + 1e-9)
        on_high = (high < b.tilt_max - 1e-12) & (u[tilt] >= high - 1e-9)
        return bool(np.any(on_low | on_high))


#: The allocations by name, as the simulator and the command line read them.
ALLOCATORS: dict[str, type[_Allocator]] = {
    "pinv": PinvAllocator,
    "qp": QPAllocator,
    "nlp": NLPAllocator,
}


def make_allocator(name: str, params: object, *, dt: float | None = None) -> _Allocator:
    """The allocation ``name`` of :data:`ALLOCATORS` for a control period ``dt``.

    The pseudo-inverse and the NLP take ``dt`` for the servo rate limit; the QP has none
    (its tilt-change penalty keeps consecutive commands close instead).

    Examples
    --------
    With ``dt`` a sudden lateral force is reached over several steps: each tilt moves by at
    most ``tilt_rate_max * dt`` per call.

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> allocate = make_allocator("pinv", omav, dt=0.004)
    >>> hover = allocate(np.array([0.0, 0.0, omav.mass * omav.gravity, 0.0, 0.0, 0.0]))
    >>> push = allocate(np.array([20.0, 0.0, omav.mass * omav.gravity, 0.0, 0.0, 0.0]))
    >>> hover.status, push.status
    ('exact', 'rate_limited')
    >>> bool(np.abs(push.u[12:] - hover.u[12:]).max() <= omav.tilt_rate_max * 0.004 + 1e-12)
    True
    >>> make_allocator("lqr", omav)
    Traceback (most recent call last):
    ...
    ValueError: unknown allocation 'lqr' (known: pinv, qp, nlp)
    """
    if name not in ALLOCATORS:
        raise ValueError(f"unknown allocation {name!r} (known: {', '.join(ALLOCATORS)})")
    if name == "qp":
        return QPAllocator(params)
    return ALLOCATORS[name](params, dt=dt)
