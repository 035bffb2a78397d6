"""Input-constrained linear MPC of the Monospinner: the condensed box QP and its two solvers.

The model is a discrete linear system ``x[k+1] = A x[k] + B u[k]`` with one input (the
Monospinner's thrust deviation (4.45) on the motor-augmented model (4.43), (4.46)). Over a
horizon of ``N`` inputs ``U = (u_0, ..., u_{N-1})`` the MPC minimises

    ``sum_{k<N} x_k^T Q x_k + u_k^T R u_k  +  x_N^T P x_N``     s.t.  ``lb <= u_k <= ub``,

with the terminal weight ``P`` the LQR's Riccati solution, so that without active constraints
the first input is the infinite-horizon LQR's ``u_0 = -K x_0`` exactly (dynamic programming:
``P`` is the cost-to-go of the LQR from ``x_N`` on). Eliminating the states (``X = Phi x0 +
Gamma U``) leaves the *condensed* QP (:func:`condensed_qp`)

    ``minimize_U  1/2 U^T H U + (F x0)^T U``     s.t.  ``lb <= U <= ub``,

whose only constraints are boxes, because the vehicle has one actuator. Two solvers:

* :func:`solve_osqp` -- OSQP through :mod:`qpsolvers`, warm-started from a given ``U``, one
  call one setup; :class:`OSQPBoxSolver` keeps one OSQP workspace and changes only the
  linear term between calls (a control step's solve, warm-started), for the Python loop;
* :func:`fast_gradient_function` -- the projected fast gradient method with a fixed number of
  iterations (Nesterov's constant-momentum scheme for a strongly convex ``H``, the method
  certified for input-constrained MPC by Richter, Jones and Morari, IEEE TAC 57(6), 2012), as
  one SX expression. It is written here by hand because no QP library offers a
  fixed-iteration solver as a CasADi SX graph that embeds in the compiled batched loop step
  (:mod:`omnispin.solvers.batch`); the projection onto the box is exact (``fmin``/``fmax``),
  so every iterate, and the output, satisfies the bounds whatever the iteration count.

Its contraction per iteration is ``1 - sqrt(mu / L)`` (``mu``, ``L`` the extreme eigenvalues
of ``H``; :attr:`CondensedQP.condition`), so a well-conditioned ``H`` needs few iterations.

Examples
--------
>>> import numpy as np
>>> A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
>>> Q, R = np.eye(2), np.array([[0.1]])
>>> P, K = riccati(A, B, Q, R)
>>> qp = condensed_qp(A, B, Q, R, P, horizon=10)
>>> x0 = np.array([0.1, 0.0])
>>> U = qp.unconstrained(x0)
>>> bool(np.isclose(U[0], -(K @ x0)[0]))  # the LQR's input when no bound is active
True
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import osqp
import scipy.linalg
import scipy.sparse
from omnispin.symbolic.layout import Layout
from qpsolvers import solve_qp

__all__ = [
    "CondensedQP",
    "OSQPBoxSolver",
    "condensed_qp",
    "fast_gradient_function",
    "fast_gradient_layout",
    "fast_gradient_parameters",
    "riccati",
    "solve_osqp",
]


@dataclass(frozen=True)
class CondensedQP:
    """The condensed MPC QP ``min 1/2 U^T H U + (F x0)^T U`` over ``N`` scalar inputs.

    Attributes
    ----------
    H
        Hessian (N, N), symmetric positive definite (``R > 0``).
    F
        Linear term per initial state (N, n): ``g = F x0``.

    Examples
    --------
    The double integrator's QP over 10 inputs: ``H`` is symmetric positive definite, and the
    unconstrained minimiser zeroes the gradient ``H U + F x0``:

    >>> import numpy as np
    >>> A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    >>> Q, R = np.eye(2), np.array([[0.1]])
    >>> P, K = riccati(A, B, Q, R)
    >>> qp = condensed_qp(A, B, Q, R, P, horizon=10)
    >>> qp.horizon, bool(np.allclose(qp.H, qp.H.T)), qp.eigenvalue_bounds[0] > 0
    (10, True, True)
    >>> mu, L = qp.eigenvalue_bounds
    >>> round(mu, 3), round(L, 3), round(qp.condition, 1)  # condition = L / mu
    (0.205, 3.385, 16.5)
    >>> x0 = np.array([1.0, 0.0])
    >>> U = qp.unconstrained(x0)
    >>> bool(np.allclose(qp.H @ U + qp.F @ x0, 0.0)), qp.cost(U, x0) < qp.cost(U + 0.01, x0)
    (True, True)
    """

    H: np.ndarray
    F: np.ndarray

    @property
    def horizon(self) -> int:
        """Number of inputs ``N``."""
        return self.H.shape[0]

    @property
    def eigenvalue_bounds(self) -> tuple[float, float]:
        """Smallest and largest eigenvalue ``(mu, L)`` of ``H``."""
        e = np.linalg.eigvalsh(self.H)
        return float(e[0]), float(e[-1])

    @property
    def condition(self) -> float:
        """Condition number ``L / mu`` of ``H``."""
        mu, L = self.eigenvalue_bounds
        return L / mu

    def unconstrained(self, x0: np.ndarray) -> np.ndarray:
        """The minimiser ``-H^-1 F x0`` without bounds (N,)."""
        return -np.linalg.solve(self.H, self.F @ np.asarray(x0, dtype=float))

    def cost(self, U: np.ndarray, x0: np.ndarray) -> float:
        """``1/2 U^T H U + (F x0)^T U`` (the MPC cost without its constant in ``x0``)."""
        U = np.asarray(U, dtype=float)
        return float(0.5 * U @ self.H @ U + (self.F @ np.asarray(x0, dtype=float)) @ U)


def riccati(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Discrete algebraic Riccati solution ``P`` and LQR gain ``K`` (``u = -K x``).

    ``P = A^T P A - A^T P B (R + B^T P B)^-1 B^T P A + Q``, ``K = (R + B^T P B)^-1 B^T P A``
    (:func:`scipy.linalg.solve_discrete_are`).

    Examples
    --------
    A double integrator sampled at 0.1 s: ``P`` solves the Riccati equation and ``u = -K x``
    stabilises it (eigenvalues inside the unit circle):

    >>> import numpy as np
    >>> A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    >>> Q, R = np.eye(2), np.array([[0.1]])
    >>> P, K = riccati(A, B, Q, R)
    >>> gain = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    >>> bool(np.allclose(A.T @ P @ A - A.T @ P @ B @ gain + Q, P))
    True
    >>> K.round(3), np.abs(np.linalg.eigvals(A - B @ K)).round(3)
    (array([[2.586, 3.443]]), array([0.899, 0.744]))
    """
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    P = 0.5 * (P + P.T)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return P, K


def condensed_qp(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, P: np.ndarray, horizon: int
) -> CondensedQP:
    """The condensed QP of the MPC over ``horizon`` inputs (module docstring).

    With ``x_{k+1} = A x_k + B u_k``, ``X = (x_1, ..., x_N) = Phi x_0 + Gamma U``, stage weight
    ``Q`` on ``x_1..x_{N-1}``, terminal ``P`` on ``x_N`` and ``R`` on each input:
    ``H = 2 (Gamma^T Qbar Gamma + R I)``, ``F = 2 Gamma^T Qbar Phi`` (the stage cost of
    ``x_0`` does not depend on ``U``).

    Raises
    ------
    ValueError
        If the shapes do not fit one input, or ``horizon < 1``.

    Examples
    --------
    :meth:`CondensedQP.cost` differs from the MPC cost of a simulated input sequence by a
    constant in ``x0`` (its value at ``U = 0``):

    >>> import numpy as np
    >>> A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    >>> Q, R = np.eye(2), np.array([[0.1]])
    >>> P, K = riccati(A, B, Q, R)
    >>> qp = condensed_qp(A, B, Q, R, P, horizon=10)
    >>> qp.H.shape, qp.F.shape
    ((10, 10), (10, 2))
    >>> def mpc_cost(U, x):
    ...     total = 0.0
    ...     for u in U:
    ...         total += x @ Q @ x + R[0, 0] * u**2
    ...         x = A @ x + B[:, 0] * u
    ...     return total + x @ P @ x
    >>> U, x0 = np.linspace(-1.0, 1.0, 10), np.array([0.1, 0.0])
    >>> bool(np.isclose(qp.cost(U, x0), mpc_cost(U, x0) - mpc_cost(np.zeros(10), x0)))
    True
    >>> condensed_qp(A, np.eye(2), Q, R, P, horizon=10)
    Traceback (most recent call last):
    ...
    ValueError: one input expected: B is (2, 2), R is (1, 1)
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    R = np.atleast_2d(np.asarray(R, dtype=float))
    if B.shape[1] != 1 or R.shape != (1, 1):
        raise ValueError(f"one input expected: B is {B.shape}, R is {R.shape}")
    if A.shape != (n, n) or np.shape(Q) != (n, n) or np.shape(P) != (n, n):
        raise ValueError(f"A, Q and P must be {n}x{n}")
    if int(horizon) != horizon or horizon < 1:
        raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
    N = int(horizon)
    powers = [np.eye(n)]
    for _ in range(N):
        powers.append(A @ powers[-1])
    Phi = np.vstack(powers[1:])
    Gamma = np.zeros((N * n, N))
    for k in range(N):  # x_{k+1} = ... + A^(k-j) B u_j
        for j in range(k + 1):
            Gamma[k * n : (k + 1) * n, j] = (powers[k - j] @ B)[:, 0]
    Qbar = scipy.linalg.block_diag(*([np.asarray(Q, dtype=float)] * (N - 1) + [P]))
    H = 2.0 * (Gamma.T @ Qbar @ Gamma + R[0, 0] * np.eye(N))
    return CondensedQP(H=0.5 * (H + H.T), F=2.0 * Gamma.T @ Qbar @ Phi)


#: OSQP updates its step size ``rho`` every this many iterations. OSQP's default (0) times
#: its setup and adapts at a fraction of that time, so its iterates, and whether it converges
#: within its limit, would depend on the machine's load; a fixed interval makes them repeatable.
OSQP_RHO_INTERVAL = 25

#: Iteration limit of :func:`solve_osqp`.
OSQP_MAX_ITERATIONS = 20000


def solve_osqp(
    qp: CondensedQP,
    x0: np.ndarray,
    lb: float,
    ub: float,
    warm_start: np.ndarray | None = None,
    tolerance: float = 1e-9,
) -> np.ndarray:
    """Solve the box QP at ``x0`` with OSQP (:func:`qpsolvers.solve_qp`), warm-started.

    Parameters
    ----------
    qp
        The condensed QP.
    x0
        Initial state (n,).
    lb, ub
        Bounds of every input.
    warm_start
        Primal initial guess (N,), e.g. the previous solution shifted.
    tolerance
        OSQP's absolute and relative tolerances.

    Returns
    -------
    numpy.ndarray
        The inputs (N,), clipped to the box (OSQP meets the bounds to its tolerance only).

    Raises
    ------
    RuntimeError
        If OSQP returns no solution.

    Examples
    --------
    From ``x0 = (1, 0)`` the LQR asks for ``u_0 = -2.59``; with ``|u| <= 1`` the first
    inputs saturate, and with a wide box the solution is the unconstrained one:

    >>> import numpy as np
    >>> A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    >>> Q, R = np.eye(2), np.array([[0.1]])
    >>> P, K = riccati(A, B, Q, R)
    >>> qp = condensed_qp(A, B, Q, R, P, horizon=10)
    >>> x0 = np.array([1.0, 0.0])
    >>> solve_osqp(qp, x0, -1.0, 1.0).round(3)
    array([-1.   , -1.   , -1.   , -1.   , -1.   , -0.541, -0.218,  0.003,  0.151,  0.246])
    >>> bool(np.allclose(solve_osqp(qp, x0, -10.0, 10.0), qp.unconstrained(x0), atol=1e-6))
    True
    """
    N = qp.horizon
    g = qp.F @ np.asarray(x0, dtype=float)
    U = solve_qp(
        scipy.sparse.csc_matrix(qp.H), g, lb=np.full(N, lb), ub=np.full(N, ub),
        solver="osqp", initvals=warm_start, eps_abs=tolerance, eps_rel=tolerance,
        max_iter=OSQP_MAX_ITERATIONS, adaptive_rho_interval=OSQP_RHO_INTERVAL, verbose=False,
        raise_error=False,  # a failed solve returns None, checked below
    )  # fmt: skip
    if U is None:
        raise RuntimeError("OSQP found no solution of the MPC QP")
    return np.clip(U, lb, ub)


class OSQPBoxSolver:
    """A persistent OSQP workspace of the box QP at changing ``x0``, warm-started per call.

    The Hessian and the bounds are set up once; each call updates the linear term ``F x0``
    and the primal warm start and solves (the dual warm start is OSQP's previous one).

    Parameters
    ----------
    qp
        The condensed QP.
    lb, ub
        Bounds of every input.
    tolerance
        OSQP's absolute and relative tolerances.
    max_iterations
        OSQP's iteration limit: past it the last iterate, clipped to the box, is returned.

    Examples
    --------
    One workspace solves the QP at each new state as :func:`solve_osqp` does:

    >>> import numpy as np
    >>> A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    >>> Q, R = np.eye(2), np.array([[0.1]])
    >>> P, K = riccati(A, B, Q, R)
    >>> qp = condensed_qp(A, B, Q, R, P, horizon=10)
    >>> solver = OSQPBoxSolver(qp, -1.0, 1.0)
    >>> states = [np.array([1.0, 0.0]), np.array([0.5, -1.0]), np.array([-2.0, 0.0])]
    >>> [bool(np.allclose(solver(x), solve_osqp(qp, x, -1.0, 1.0), atol=1e-6)) for x in states]
    [True, True, True]
    """

    def __init__(
        self, qp: CondensedQP, lb: float, ub: float, tolerance: float = 1e-9,
        max_iterations: int = 4000,
    ) -> None:  # fmt: skip
        self.qp, self.lb, self.ub = qp, float(lb), float(ub)
        N = qp.horizon
        self._solver = osqp.OSQP()
        self._solver.setup(
            scipy.sparse.triu(qp.H, format="csc"), np.zeros(N),
            scipy.sparse.identity(N, format="csc"), np.full(N, lb), np.full(N, ub),
            eps_abs=tolerance, eps_rel=tolerance, max_iter=max_iterations,
            adaptive_rho_interval=OSQP_RHO_INTERVAL, verbose=False,
        )  # fmt: skip

    def __call__(self, x0: np.ndarray, warm_start: np.ndarray | None = None) -> np.ndarray:
        """The inputs ``U`` (N,) at ``x0``, inside the box.

        Raises
        ------
        RuntimeError
            If OSQP returns a non-finite iterate.
        """
        self._solver.update(q=self.qp.F @ np.asarray(x0, dtype=float))
        if warm_start is not None:
            self._solver.warm_start(x=np.asarray(warm_start, dtype=float))
        U = self._solver.solve(raise_error=False).x  # the check below raises
        if U is None or not np.all(np.isfinite(U)):
            raise RuntimeError("OSQP returned no finite solution of the MPC QP")
        return np.clip(U, self.lb, self.ub)


def fast_gradient_layout(horizon: int, n_states: int) -> Layout:
    """The ``params`` of :func:`fast_gradient_function` (:func:`fast_gradient_parameters`).

    Examples
    --------
    Ten inputs and two states: ``M`` (10 x 10), ``G`` (10 x 2) and three scalars:

    >>> layout = fast_gradient_layout(horizon=10, n_states=2)
    >>> layout.names, layout.size, layout.width("M"), layout.width("G")
    (('M', 'G', 'lb', 'ub', 'beta'), 123, 100, 20)
    """
    return Layout(("M", horizon * horizon), ("G", horizon * n_states), "lb", "ub", "beta")


def fast_gradient_parameters(qp: CondensedQP, lb: float, ub: float) -> np.ndarray:
    """Parameters of :func:`fast_gradient_function`: ``M = I - H/L``, ``G = F/L``, bounds.

    Laid out as ``[M (N*N, column-major), G (N*n, column-major), lb, ub, beta]`` with the
    momentum ``beta = (sqrt(L) - sqrt(mu)) / (sqrt(L) + sqrt(mu))``.

    Examples
    --------
    The gradient step ``M`` contracts by ``1 - mu / L``, and the unconstrained minimiser
    (inside a wide box) is a fixed point of the step ``U = M U - G x0``:

    >>> import numpy as np
    >>> A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    >>> Q, R = np.eye(2), np.array([[0.1]])
    >>> P, K = riccati(A, B, Q, R)
    >>> qp = condensed_qp(A, B, Q, R, P, horizon=10)
    >>> part = fast_gradient_layout(10, 2).split(fast_gradient_parameters(qp, -10.0, 10.0))
    >>> part["lb"].tolist(), part["ub"].tolist(), round(float(part["beta"][0]), 4)
    ([-10.0], [10.0], 0.6049)
    >>> M, G = part["M"].reshape(10, 10, order="F"), part["G"].reshape(10, 2, order="F")
    >>> mu, L = qp.eigenvalue_bounds
    >>> bool(np.isclose(np.abs(np.linalg.eigvalsh(M)).max(), 1.0 - mu / L))
    True
    >>> x0 = np.array([1.0, 0.0])
    >>> U = qp.unconstrained(x0)
    >>> bool(np.allclose(M @ U - G @ x0, U))
    True
    """
    mu, L = qp.eigenvalue_bounds
    M = np.eye(qp.horizon) - qp.H / L
    G = qp.F / L
    beta = (np.sqrt(L) - np.sqrt(mu)) / (np.sqrt(L) + np.sqrt(mu))
    layout = fast_gradient_layout(qp.horizon, qp.F.shape[1])
    return layout.pack(M=M.ravel(order="F"), G=G.ravel(order="F"), lb=lb, ub=ub, beta=beta)


def fast_gradient_function(horizon: int, n_states: int, iterations: int) -> ca.Function:
    """The projected fast gradient method on the box QP, ``iterations`` steps unrolled in SX.

    ``(x0[n], U_warm[N], params) -> U[N]`` with ``params`` from
    :func:`fast_gradient_parameters`. From ``z_0 = y_0 = clip(U_warm)``::

        z_{i+1} = clip(M y_i - G x0, lb, ub)          (gradient step 1/L, exact projection)
        y_{i+1} = z_{i+1} + beta (z_{i+1} - z_i)

    and ``U = z_iterations``, inside the box by construction.

    Raises
    ------
    ValueError
        If a size is not a positive integer (``iterations`` may be 0: the clipped warm start).

    Examples
    --------
    Fifty iterations reach OSQP's solution to 1e-6, and every iterate is inside the box:

    >>> import numpy as np
    >>> A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    >>> Q, R = np.eye(2), np.array([[0.1]])
    >>> P, K = riccati(A, B, Q, R)
    >>> qp = condensed_qp(A, B, Q, R, P, horizon=10)
    >>> params = fast_gradient_parameters(qp, -1.0, 1.0)
    >>> x0 = np.array([1.0, 0.0])
    >>> fgm = fast_gradient_function(horizon=10, n_states=2, iterations=50)
    >>> U = np.asarray(fgm(x0, np.zeros(10), params)).ravel()
    >>> bool(np.allclose(U, solve_osqp(qp, x0, -1.0, 1.0), rtol=0, atol=1e-6))
    True
    >>> U5 = np.asarray(fast_gradient_function(10, 2, 5)(x0, np.zeros(10), params)).ravel()
    >>> bool(np.all(np.abs(U5) <= 1.0))
    True
    """
    for name, value, low in (("horizon", horizon, 1), ("n_states", n_states, 1),
                             ("iterations", iterations, 0)):  # fmt: skip
        if int(value) != value or value < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    N, n = int(horizon), int(n_states)
    x0 = ca.SX.sym("x0", n)
    warm = ca.SX.sym("U_warm", N)
    layout = fast_gradient_layout(N, n)
    params = ca.SX.sym("params", layout.size)
    part = layout.split(params)
    M = ca.reshape(part["M"], N, N)
    G = ca.reshape(part["G"], N, n)
    lb, ub, beta = part["lb"], part["ub"], part["beta"]
    g = ca.mtimes(G, x0)

    def clip(v: ca.SX) -> ca.SX:
        return ca.fmin(ca.fmax(v, lb), ub)

    z = clip(warm)
    y = z
    for _ in range(int(iterations)):
        z_next = clip(ca.mtimes(M, y) - g)
        y = z_next + beta * (z_next - z)
        z = z_next
    return ca.Function("monospinner_mpc_fgm", [x0, warm, params], [z],
                       ["x0", "U_warm", "params"], ["U"])  # fmt: skip
