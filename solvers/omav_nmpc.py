"""Trajectory-tracking nonlinear MPC of the Omav: the NLP, ipopt and the real-time iteration.

The prediction model is the rigid body (5.1)/(7.1) of :func:`omnispin.symbolic.omav.rigid_body`
with the body wrench ``W = (F^B, M^B)`` as the input, held over each of the ``N`` shooting
intervals of length ``h`` and integrated with classical RK4 (unit quaternion after each step).
Optionally the learned mismatch of Part B1 (5.10) is added: the wrench the vehicle produces for
the command ``W`` is ``W + E mu(W)`` with ``mu`` the GP posterior mean (5.12)
(:func:`omnispin.symbolic.gp.posterior_mean`) and ``E`` placing its outputs (the torques) in
the wrench.

Multiple shooting, decision variables ``w = (x_0, W_0, x_1, W_1, ..., W_{N-1}, x_N)``::

    minimize   sum_{k<N} |r(x_k, d_k)|_Q^2 + |W_k + E m_k - W_ff(d_k)|_R^2 + |r(x_N, d_N)|_QN^2
    subject to x_0 = x_hat,   x_{k+1} = RK4(x_k, W_k + E m_k, h),   m_k = mu(W_k),
               W_min <= W_k <= W_max

with the reference samples ``d_k`` (layout :data:`omnispin.symbolic.omav_loop.REFERENCE`) at
``t + k h`` as parameters. The tracking residual ``r = (p - p_D, v - v_D, e_R, e_omega)`` uses
the attitude and rate errors (5.4)-(5.5) of the geometric controller, and ``W_ff`` is the
feedforward wrench that flies the reference exactly, ``F_ff = m R_D^T (a_D + ||g|| e_z)``,
``M_ff = I omega_D_dot + omega_D x I omega_D``. The initial state enters as an equality
constraint, so a warm-started SQP step embeds the new measurement (the initial-value embedding
of the real-time iteration).

With a GP model, the learned mismatch ``m_k`` of each stage is a decision variable too
(``w = (x_0, W_0, m_0, x_1, ...)``), lifted so that the GP and its Jacobian are evaluated once
per stage rather than inside the RK4 step's and the cost's derivatives; without one, ``m_k``
is absent (``E m_k = 0``).

Two solvers of the same NLP (:func:`nmpc_problem`):

* :func:`ipopt_solver` -- interior point to convergence, the reference;
* :func:`rti_solver` -- the real-time iteration (:class:`RealTimeIteration`): one Gauss-Newton
  SQP step per call, one QP solved by ``qrqp``, the Hessian ``2 J_r^T diag(weights) J_r`` of
  the least-squares cost (positive semi-definite, no Lagrangian curvature), warm-started at the
  previous solution. Its work is bounded: one QP, whose active-set iterations are capped at
  ``settings.qp_max_iter``, and a QP not solved is reported. It is code-generated to C by
  :mod:`omnispin.solvers.omav_nmpc_codegen`.

:class:`NMPCSolver` runs either from Python, keeping the warm start.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.gp import GPModel, posterior_mean
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.omav import (
    N_ROTORS,
    N_STATES,
    PARAMETER,
    STATE,
    WRENCH,
    Params,
    parameter_vector,
    rk4,
)
from omnispin.symbolic.omav_loop import REFERENCE
from omnispin.symbolic.rotations import quaternion_to_rotation, skew, vee

__all__ = [
    "QRQP_OPTIONS",
    "RESIDUAL",
    "NMPCProblem",
    "NMPCSettings",
    "NMPCSolution",
    "NMPCSolver",
    "RTIStep",
    "RealTimeIteration",
    "default_wrench_bounds",
    "ipopt_solver",
    "nmpc_problem",
    "rti_solver",
]

#: The tracking residual ``r(x, d)``: position, velocity, attitude (5.4) and rate (5.5) errors.
RESIDUAL = Layout(("e_p", 3), ("e_v", 3), ("e_R", 3), ("e_omega", 3))
N_WRENCH = WRENCH.size


def _positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(name, "must be a number")
    if not (math.isfinite(float(value)) and float(value) > 0.0):
        raise ParameterError(name, f"must be finite and > 0 (got {value})")
    return float(value)


def _weights(value: Any, name: str, size: int) -> tuple[float, ...]:
    values = np.asarray(value, dtype=float).ravel()
    if values.size != size:
        raise ParameterError(name, f"must have {size} entries (got {values.size})")
    if not np.all(np.isfinite(values) & (values >= 0.0)):
        raise ParameterError(name, "must be finite and >= 0")
    return tuple(float(v) for v in values)


@dataclass(frozen=True)
class NMPCSettings:
    """Horizon, weights and input bounds of the Omav NMPC.

    The defaults are chosen for the toolbox's reference Omav on the figure-8 (the thesis has no
    MPC): a 0.6 s horizon of 15 intervals of 40 ms covers about two time constants of the
    geometric controller's attitude loop (``1 / 3.5 = 0.29 s``); the weights make 1 cm of
    position error cost as much as 0.3 degrees of attitude error, and penalise the wrench's
    deviation from the feedforward lightly (1 N costs as much as 1.4 cm).

    Parameters
    ----------
    horizon_steps
        Number of shooting intervals ``N`` (1-100).
    step_s
        Interval length ``h`` [s].
    position_weight, velocity_weight, attitude_weight, rate_weight
        Diagonal of ``Q`` per axis for ``e_p`` [1/m^2], ``e_v`` [s^2/m^2], ``e_R`` [1/rad^2],
        ``e_omega`` [s^2/rad^2].
    force_weight, torque_weight
        Diagonal of ``R`` per axis [1/N^2], [1/(N m)^2].
    terminal_factor
        ``Q_N = terminal_factor * Q``.
    wrench_min, wrench_max
        Box on the commanded wrench (6 values each, [N], [N m]); ``None``: the box of
        :func:`default_wrench_bounds`.
    rk4_substeps
        RK4 steps per interval (1-10).
    qp_max_iter
        Cap on qrqp's active-set iterations on the QP of one real-time iteration (1-100000;
        qrqp's own default, 1000). A QP stopped at the cap is not a solution: the step is
        discarded and the solve reports ``"qp_failure"`` (:class:`NMPCSolver`, the generated C);
        the next call goes on from the QP's last active-set guess.
    expand_gp
        With a GP model: ``True`` expands the posterior mean (5.12) into scalar operations
        (every data point's kernel written out in the generated C: the fastest code), ``False``
        keeps it a matrix expression on the model's data arrays (the generated C loops over
        them: a fraction of the code size for a somewhat slower step; ``docs/omav.md`` has the
        figures).

    Examples
    --------
    >>> settings = NMPCSettings()
    >>> settings.horizon_steps, round(settings.horizon_s, 3)  # 15 intervals of 40 ms
    (15, 0.6)
    >>> settings.residual_weights().shape, settings.wrench_weights().tolist()
    ((12,), [0.1, 0.1, 0.1, 1.0, 1.0, 1.0])
    >>> NMPCSettings(horizon_steps=0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: horizon_steps: must be within 1-100 (got 0)
    """

    horizon_steps: int = 15
    step_s: float = 0.04
    position_weight: tuple[float, float, float] = (500.0, 500.0, 500.0)
    velocity_weight: tuple[float, float, float] = (20.0, 20.0, 20.0)
    attitude_weight: tuple[float, float, float] = (2000.0, 2000.0, 2000.0)
    rate_weight: tuple[float, float, float] = (20.0, 20.0, 20.0)
    force_weight: tuple[float, float, float] = (0.1, 0.1, 0.1)
    torque_weight: tuple[float, float, float] = (1.0, 1.0, 1.0)
    terminal_factor: float = 2.0
    wrench_min: tuple[float, ...] | None = None
    wrench_max: tuple[float, ...] | None = None
    rk4_substeps: int = 1
    qp_max_iter: int = 1000
    expand_gp: bool = True

    def __post_init__(self) -> None:
        for name, low, high in (("horizon_steps", 1, 100), ("rk4_substeps", 1, 10),
                                ("qp_max_iter", 1, 100_000)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ParameterError(name, "must be an integer")
            if not low <= value <= high:
                raise ParameterError(name, f"must be within {low}-{high} (got {value})")
        if not isinstance(self.expand_gp, (bool, np.bool_)):
            raise ParameterError("expand_gp", f"must be true or false (got {self.expand_gp!r})")
        _positive(self.step_s, "step_s")
        _positive(self.terminal_factor, "terminal_factor")
        for name in ("position_weight", "velocity_weight", "attitude_weight", "rate_weight",
                     "force_weight", "torque_weight"):
            object.__setattr__(self, name, _weights(getattr(self, name), name, 3))
        if (self.wrench_min is None) != (self.wrench_max is None):
            raise ParameterError("wrench_min", "give both wrench_min and wrench_max, or neither")
        if self.wrench_min is not None:
            low = np.asarray(self.wrench_min, dtype=float).ravel()
            high = np.asarray(self.wrench_max, dtype=float).ravel()
            for name, values in (("wrench_min", low), ("wrench_max", high)):
                if values.size != N_WRENCH or not np.all(np.isfinite(values)):
                    raise ParameterError(name, f"must be {N_WRENCH} finite values")
            if not np.all(low < high):
                raise ParameterError("wrench_max", "must be > wrench_min in every component")
            object.__setattr__(self, "wrench_min", tuple(low.tolist()))
            object.__setattr__(self, "wrench_max", tuple(high.tolist()))

    @property
    def horizon_s(self) -> float:
        """The prediction horizon ``N h`` [s]."""
        return self.horizon_steps * self.step_s

    def residual_weights(self) -> np.ndarray:
        """Diagonal of ``Q`` in the layout :data:`RESIDUAL`."""
        return np.r_[self.position_weight, self.velocity_weight, self.attitude_weight,
                     self.rate_weight]  # fmt: skip

    def wrench_weights(self) -> np.ndarray:
        """Diagonal of ``R`` (forces, torques)."""
        return np.r_[self.force_weight, self.torque_weight]

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain values (JSON)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def default_wrench_bounds(params: Any) -> tuple[np.ndarray, np.ndarray]:
    """A box of wrench commands the twelve rotors can produce with margin.

    With ``T = 12 f_max`` the total thrust: ``|F_x|, |F_y| <= 0.45 T`` (the tilted arms'
    lateral thrust), ``0 <= F_z <= 0.9 T``, ``|M| <= 0.45 T l / 4`` about every axis (``l`` the
    arm length). The box keeps the NMPC's commands where the allocation (5.8) is close to
    exact; it is not the exact set of feasible wrenches, which is not a box.

    Examples
    --------
    The reference Omav's twelve rotors of 8 N give ``T = 96 N`` (arm length 0.3 m):

    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> low, high = default_wrench_bounds(omav)
    >>> high.round(2), low.round(2)
    (array([43.2 , 43.2 , 86.4 ,  3.24,  3.24,  3.24]),
     array([-43.2 , -43.2 ,   0.  ,  -3.24,  -3.24,  -3.24]))
    >>> bool(low[2] < omav.mass * omav.gravity < high[2])  # the hover weight, 39.24 N, inside
    True
    """
    p = parameter_vector(params)
    total = N_ROTORS * p[PARAMETER.index("thrust_max")]
    torque = 0.45 * total * p[PARAMETER.index("arm_length")] / 4.0
    high = np.array([0.45 * total, 0.45 * total, 0.9 * total, torque, torque, torque])
    low = np.array([-0.45 * total, -0.45 * total, 0.0, -torque, -torque, -torque])
    return low, high


def _residual(x: ca.SX, d: ca.SX) -> ca.SX:
    """Tracking residual ``r(x, d)`` (layout :data:`RESIDUAL`), errors (5.4)-(5.5)."""
    ref = REFERENCE.split(d)
    rot = quaternion_to_rotation(x[STATE["q"]])
    rot_d = ca.reshape(ref["R"], 3, 3)
    err = ca.mtimes(rot_d.T, rot)
    e_r = 0.5 * vee(err - err.T)
    e_omega = x[STATE["omega"]] - ca.mtimes(ca.mtimes(rot.T, rot_d), ref["omega"])
    return RESIDUAL.vertcat({"e_p": x[STATE["p"]] - ref["p"], "e_v": x[STATE["v"]] - ref["v"],
                             "e_R": e_r, "e_omega": e_omega})  # fmt: skip


def _feedforward(d: ca.SX, par: Params) -> ca.SX:
    """``W_ff(d)``: the wrench that flies the reference exactly (rigid body (7.1))."""
    ref = REFERENCE.split(d)
    rot_d = ca.reshape(ref["R"], 3, 3)
    force = par.mass * ca.mtimes(rot_d.T, ref["a"] + ca.vertcat(0.0, 0.0, par.gravity))
    omega = ref["omega"]
    torque = ca.mtimes(par.inertia, ref["omega_dot"]) + ca.mtimes(
        skew(omega), ca.mtimes(par.inertia, omega))
    return ca.vertcat(force, torque)


@dataclass(frozen=True)
class NMPCProblem:
    """The multiple-shooting NLP of one vehicle, settings and (optional) GP model.

    ``variables`` is the layout of ``w`` (``x0, W0[, m0], x1, ..., xN``); ``parameters`` the layout
    of the NLP parameter (``x_hat``, then the reference samples ``d0..dN``). ``nlp`` is the
    CasADi NLP dict (MX calling SX Functions per node) with the Gauss-Newton Hessian Function
    ``hessian``
    ``(x, p, lam_f, lam_g) -> lam_f 2 J_r^T J_r`` (``r`` the weighted residuals).

    Examples
    --------
    At rest under a hover reference the cold start keeps every predicted state at ``x0``
    with the weight as the command, and one interval of the prediction model under that
    command leaves the state at rest:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> problem = nmpc_problem(OmavParams.reference(), NMPCSettings(horizon_steps=5))
    >>> hover = np.r_[np.zeros(9), np.eye(3).ravel(), np.zeros(6)]  # p, v, a, R, omega, ...
    >>> refs = np.tile(hover, (6, 1))
    >>> x0 = np.r_[np.zeros(6), 1, 0, 0, 0, np.zeros(3)]  # p, v, q (w, x, y, z), omega
    >>> w = problem.initial_guess(x0, refs)
    >>> problem.states(w).shape, bool(np.all(problem.states(w) == x0))
    ((6, 13), True)
    >>> bool(np.array_equal(problem.wrench(w, 4), problem.hover_wrench))
    True
    >>> np.asarray(problem.feedforward(hover)).ravel().round(2)  # m g = 39.24 N upward
    array([ 0.  ,  0.  , 39.24,  0.  ,  0.  ,  0.  ])
    >>> bool(np.allclose(np.asarray(problem.interval(x0, problem.hover_wrench)).ravel(), x0))
    True
    """

    settings: NMPCSettings
    vehicle: np.ndarray
    gp_model: GPModel | None
    nlp: dict[str, ca.MX]
    hessian: ca.Function
    variables: Layout
    parameters: Layout
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    wrench_min: np.ndarray
    wrench_max: np.ndarray
    #: ``(x, W) -> x_next`` over one interval, the prediction model with the GP term
    interval: ca.Function
    #: ``d -> W_ff``
    feedforward: ca.Function
    #: ``p -> w``, the cold start of :meth:`initial_guess` (code-generated with the solver)
    cold_start: ca.Function

    @property
    def n_variables(self) -> int:
        """Size of ``w``."""
        return self.variables.size

    @property
    def hover_wrench(self) -> np.ndarray:
        """``[0, 0, m g, 0, 0, 0]`` inside the box: the fallback command before any other."""
        weight = self.vehicle[PARAMETER.index("mass")] * self.vehicle[PARAMETER.index("gravity")]
        return np.clip([0.0, 0.0, weight, 0.0, 0.0, 0.0], self.wrench_min, self.wrench_max)

    def parameter_vector(self, x0: ArrayLike, references: ArrayLike) -> np.ndarray:
        """The NLP parameter: ``x0`` (13,) and ``references`` (N+1, 24) in REFERENCE layout."""
        x0 = np.asarray(x0, dtype=float).ravel()
        refs = np.asarray(references, dtype=float)
        n = self.settings.horizon_steps
        if x0.size != N_STATES:
            raise ParameterError("x0", f"must have {N_STATES} entries (got {x0.size})")
        if refs.shape != (n + 1, REFERENCE.size):
            raise ParameterError(
                "references", f"must have shape ({n + 1}, {REFERENCE.size}) (got {refs.shape})"
            )
        return np.r_[x0, refs.ravel()]

    def wrench(self, w: ArrayLike, k: int = 0) -> np.ndarray:
        """The wrench command ``W_k`` of a solution ``w``."""
        return np.asarray(w, dtype=float).ravel()[self.variables[f"W{k}"]]

    def states(self, w: ArrayLike) -> np.ndarray:
        """The predicted states ``x_0..x_N`` of ``w``, shape (N+1, 13)."""
        w = np.asarray(w, dtype=float).ravel()
        return np.array([w[self.variables[f"x{k}"]]
                         for k in range(self.settings.horizon_steps + 1)])  # fmt: skip

    def initial_guess(self, x0: ArrayLike, references: ArrayLike) -> np.ndarray:
        """A cold start: ``x_k = x0``, ``W_k`` the feedforward (clipped), ``m_k = mu(W_k)``.

        It is :attr:`cold_start` of the parameter vector, the Function the generated C calls
        on its cold start, so both start from the same point.
        """
        return np.asarray(self.cold_start(self.parameter_vector(x0, references))).ravel()


def nmpc_problem(
    params: Any, settings: NMPCSettings | None = None, gp_model: GPModel | None = None
) -> NMPCProblem:
    """Build the NLP of the module docstring for the vehicle ``params``.

    Parameters
    ----------
    params
        The vehicle (an object with ``vector()`` or the parameter vector).
    settings
        Horizon, weights and bounds.
    gp_model
        The learned mismatch ``W_cmd -> W_meas - W_cmd``, added to the prediction model, or
        ``None`` for the nominal model.

    Examples
    --------
    >>> from omnispin.toolbox.omav import OmavParams
    >>> problem = nmpc_problem(OmavParams.reference(), NMPCSettings(horizon_steps=5))
    >>> problem.n_variables  # 5 x (13 states + 6 wrench) + 13 terminal states
    108
    >>> problem.lbg.size, problem.parameters.size  # 13 (N + 1); 13 + 24 (N + 1)
    (78, 157)
    >>> problem.variables.names[:3], problem.hover_wrench.round(2)
    (('x0', 'W0', 'x1'), array([ 0.  ,  0.  , 39.24,  0.  ,  0.  ,  0.  ]))
    """
    settings = settings if settings is not None else NMPCSettings()
    vehicle = parameter_vector(params)
    p_dm = ca.DM(vehicle)
    par = Params(ca.SX(p_dm))
    n = settings.horizon_steps
    if settings.wrench_min is None:
        w_min, w_max = default_wrench_bounds(vehicle)
    else:
        w_min, w_max = np.array(settings.wrench_min), np.array(settings.wrench_max)

    x = ca.SX.sym("x", N_STATES)
    u = ca.SX.sym("W", N_WRENCH)
    d = ca.SX.sym("d", REFERENCE.size)
    n_m = 0 if gp_model is None else gp_model.n_outputs
    m = ca.SX.sym("m", n_m)  # the learned mismatch of the stage, a decision variable
    placement = np.zeros((N_WRENCH, n_m))
    if gp_model is not None:
        placement[np.asarray(gp_model.output_index), np.arange(n_m)] = 1.0
        gp_mean = posterior_mean(gp_model).expand()  # SX: inlined into the RK4 step
        # the Function of the NLP and the cold start: inlined too, or kept on its data arrays
        nlp_gp_mean = gp_mean if settings.expand_gp else posterior_mean(gp_model)
    produced = u + ca.mtimes(ca.DM(placement), m) if n_m else u
    h = settings.step_s / settings.rk4_substeps
    x_next = x
    no_dist = ca.DM.zeros(N_WRENCH)
    for _ in range(settings.rk4_substeps):
        x_next = rk4(x_next, produced, no_dist, p_dm, h)
    shoot = ca.Function("omav_nmpc_shoot", [x, u, m], [x_next])
    mean = gp_mean(u) if n_m else ca.SX(0, 1)
    interval = ca.Function("omav_nmpc_interval", [x, u], [shoot(x, u, mean)], ["x", "W"],
                           ["x_next"])  # fmt: skip
    feedforward = ca.Function("omav_nmpc_feedforward", [d], [_feedforward(d, par)], ["d"],
                              ["W_ff"])  # fmt: skip
    wq = np.sqrt(settings.residual_weights())
    wr = np.sqrt(settings.wrench_weights())
    # Weighted residuals of one stage (x_k, W_k, m_k) and of the terminal node, as SX Functions
    # the MX NLP calls once per node: the generated C holds each derivative once, not N times.
    stage_r = ca.vertcat(ca.DM(wq) * _residual(x, d),
                         ca.DM(wr) * (produced - _feedforward(d, par)))  # fmt: skip
    xum = ca.vertcat(x, u, m)
    jac_stage = ca.jacobian(stage_r, xum)
    stage = ca.Function("omav_nmpc_stage", [x, u, m, d],
                        [ca.sumsqr(stage_r), 2.0 * ca.mtimes(jac_stage.T, jac_stage)])
    terminal_r = math.sqrt(settings.terminal_factor) * ca.DM(wq) * _residual(x, d)
    jac_terminal = ca.jacobian(terminal_r, x)
    terminal = ca.Function("omav_nmpc_terminal", [x, d],
                           [ca.sumsqr(terminal_r), 2.0 * ca.mtimes(jac_terminal.T, jac_terminal)])

    entries: list[tuple[str, int]] = []
    for k in range(n):
        entries += [(f"x{k}", N_STATES), (f"W{k}", N_WRENCH)]
        if n_m:
            entries.append((f"m{k}", n_m))
    entries.append((f"x{n}", N_STATES))
    variables = Layout(*entries)
    parameters = Layout(("x_hat", N_STATES), *((f"d{k}", REFERENCE.size) for k in range(n + 1)))
    w = ca.MX.sym("w", variables.size)
    p = ca.MX.sym("p", parameters.size)
    wv, pv = variables.split(w), parameters.split(p)

    costs, blocks, constraints = [], [], [wv["x0"] - pv["x_hat"]]
    for k in range(n):
        xk, uk, dk = wv[f"x{k}"], wv[f"W{k}"], pv[f"d{k}"]
        mk = wv[f"m{k}"] if n_m else ca.MX(0, 1)
        cost_k, hess_k = stage(xk, uk, mk, dk)
        costs.append(cost_k)
        blocks.append(hess_k)
        constraints.append(wv[f"x{k + 1}"] - shoot(xk, uk, mk))
        if n_m:
            constraints.append(mk - nlp_gp_mean(uk))
    cost_n, hess_n = terminal(wv[f"x{n}"], pv[f"d{n}"])
    costs.append(cost_n)
    blocks.append(hess_n)
    g = ca.vertcat(*constraints)
    objective = ca.sum1(ca.vertcat(*costs))

    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", g.numel())
    hessian = ca.Function("omav_nmpc_hess_gn", [w, p, lam_f, lam_g],
                          [lam_f * ca.diagcat(*blocks)],
                          ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])  # fmt: skip

    lbx = np.full(variables.size, -np.inf)
    ubx = np.full(variables.size, np.inf)
    for k in range(n):
        lbx[variables[f"W{k}"]] = w_min
        ubx[variables[f"W{k}"]] = w_max
    zeros = np.zeros(g.numel())
    cold_start = _cold_start(variables, parameters, feedforward, w_min, w_max,
                             nlp_gp_mean if n_m else None)  # fmt: skip
    return NMPCProblem(
        settings=settings, vehicle=vehicle, gp_model=gp_model,
        nlp={"x": w, "p": p, "f": objective, "g": g}, hessian=hessian,
        variables=variables, parameters=parameters, lbx=lbx, ubx=ubx, lbg=zeros, ubg=zeros,
        wrench_min=w_min, wrench_max=w_max, interval=interval, feedforward=feedforward,
        cold_start=cold_start,
    )  # fmt: skip


def _cold_start(variables: Layout, parameters: Layout, feedforward: ca.Function,
                w_min: np.ndarray, w_max: np.ndarray,
                gp_mean: ca.Function | None) -> ca.Function:  # fmt: skip
    """The cold start ``p -> w``: at ``x_hat``, ``W_k = clip(W_ff(d_k))``, ``m_k = mu(W_k)``."""
    p = ca.MX.sym("p", parameters.size)
    pv = parameters.split(p)
    nodes: dict[str, ca.MX] = {}
    for name in variables.names:
        kind, k = name[0], name[1:]
        if kind == "x":
            nodes[name] = pv["x_hat"]
        elif kind == "W":
            nodes[name] = ca.fmin(ca.fmax(feedforward(pv[f"d{k}"]), ca.DM(w_min)), ca.DM(w_max))
        else:  # m_k, after W_k in the layout
            nodes[name] = gp_mean(nodes[f"W{k}"])
    return ca.Function("omav_nmpc_cold_start", [p], [variables.vertcat(nodes)], ["p"], ["w"])


#: Options of the QP solver of the real-time iteration (qrqp, silent). A QP qrqp does not solve
#: is reported by its status (``error_on_fail`` off), not raised.
QRQP_OPTIONS: dict[str, Any] = {"print_iter": False, "print_header": False, "print_info": False,
                                "error_on_fail": False}  # fmt: skip


#: :attr:`RTIStep.status` of a step whose QP data (Hessian, gradient, Jacobian, constraint
#: bounds) are not finite: no QP is solved (the generated C's ``numerical_failure``).
NONFINITE_QP_DATA = "nonfinite QP data"


@dataclass(frozen=True)
class RTIStep:
    """One real-time iteration: the new iterate and multipliers, and the QP's verdict.

    Examples
    --------
    From 10 cm beside a hover reference, the cost at the cold start is that of the position
    error at the five stages and, doubled, the terminal node: ``7 * 500 * 0.1^2 = 35``; the
    step's command pushes back. An iterate that is not finite solves no QP:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> problem = nmpc_problem(OmavParams.reference(), NMPCSettings(horizon_steps=5))
    >>> refs = np.tile(np.r_[np.zeros(9), np.eye(3).ravel(), np.zeros(6)], (6, 1))
    >>> x0 = np.r_[0.1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0]  # p, v, q (w, x, y, z), omega
    >>> p, w = problem.parameter_vector(x0, refs), problem.initial_guess(x0, refs)
    >>> rti = rti_solver(problem)
    >>> step = rti.step(w, p, np.zeros(w.size), np.zeros(problem.lbg.size))
    >>> step.success, step.status, round(step.cost, 9), bool(problem.wrench(step.w)[0] < 0)
    (True, 'success', 35.0, True)
    >>> bad = rti.step(np.full(w.size, np.nan), p, np.zeros(w.size), np.zeros(problem.lbg.size))
    >>> bad.success, bad.status == NONFINITE_QP_DATA, bad.iterations
    (False, True, 0)
    """

    w: np.ndarray  #: the new iterate ``w + dw``
    lam_x: np.ndarray  #: bound multipliers (the QP's: a full step)
    lam_g: np.ndarray  #: constraint multipliers (the QP's)
    cost: float  #: the objective at the linearisation point ``w``
    success: bool  #: qrqp solved the QP
    status: str  #: qrqp's return status (``"success"``, ``"Maximum number of iterations reached"``)
    iterations: int  #: qrqp's active-set iterations


class RealTimeIteration:
    """The real-time iteration: one Gauss-Newton SQP step of the NLP, one QP solved by qrqp.

    At the iterate ``w`` (parameter ``p``) the step ``dw`` solves the QP::

        minimize   1/2 dw^T H dw + grad f(w)^T dw
        subject to lbg - g(w) <= J_g(w) dw <= ubg - g(w),   lbx - w <= dw <= ubx - w

    with ``H`` the Gauss-Newton Hessian ``2 J_r^T J_r`` of the least-squares cost
    (:attr:`NMPCProblem.hessian`, positive semi-definite), and the new iterate is ``w + dw``
    with the QP's multipliers (a full step, no line search): CasADi's ``sqpmethod`` with
    ``max_iter = 1`` computes the same step (the tests compare them), but it drops the QP's
    return code and evaluates the constraint Jacobian a second time at the new point, unused.
    Here the step is two CasADi Functions, both code-generated to C
    (:mod:`omnispin.solvers.omav_nmpc_codegen`):

    * :attr:`qp_data` -- ``(w, p) -> (h, g, a, lba, uba, lbx, ubx, f)``: the QP's matrices and
      bounds at ``w`` and the objective ``f(w)`` (AD of the NLP);
    * :attr:`qp` -- the qrqp QP solver (a ``conic`` Function), at most ``settings.qp_max_iter``
      active-set iterations, warm-started with the previous multipliers (the active set).

    Parameters
    ----------
    problem
        The NLP (:func:`nmpc_problem`).
    name
        Prefix of the Functions' names (their C symbols): ``NAME_qp_data``, ``NAME_qp``.

    Examples
    --------
    Repeated steps from one state converge (the Newton-type contraction of the SQP): from
    10 cm beside the figure-8's start, the second step moves the iterate by less than a tenth
    of the first.

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> problem = nmpc_problem(OmavParams.reference(), NMPCSettings(horizon_steps=5))
    >>> eight = trajectory("figure8")
    >>> refs = np.array([eight.sample(0.04 * k).vector() for k in range(6)])
    >>> x0 = np.r_[0.1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0]  # p, v, q (w, x, y, z), omega
    >>> p = problem.parameter_vector(x0, refs)
    >>> w = problem.initial_guess(x0, refs)
    >>> rti = rti_solver(problem)
    >>> first = rti.step(w, p, np.zeros(w.size), np.zeros(problem.lbg.size))
    >>> second = rti.step(first.w, p, first.lam_x, first.lam_g)
    >>> first.success, second.success
    (True, True)
    >>> bool(np.abs(second.w - first.w).max() < 0.1 * np.abs(first.w - w).max())
    True
    """

    def __init__(self, problem: NMPCProblem, name: str = "omav_nmpc") -> None:
        self.problem = problem
        w, p = problem.nlp["x"], problem.nlp["p"]
        f, g = problem.nlp["f"], problem.nlp["g"]
        h = problem.hessian(w, p, 1.0, ca.MX.zeros(g.numel()))
        a = ca.jacobian(g, w)
        self.qp_data = ca.Function(
            f"{name}_qp_data", [w, p],
            [h, ca.gradient(f, w), a, problem.lbg - g, problem.ubg - g, problem.lbx - w,
             problem.ubx - w, f],
            ["w", "p"], ["h", "g", "a", "lba", "uba", "lbx", "ubx", "f"],
        )  # fmt: skip
        options = {**QRQP_OPTIONS, "max_iter": problem.settings.qp_max_iter}
        self.qp = ca.conic(f"{name}_qp", "qrqp", {"h": h.sparsity(), "a": a.sparsity()}, options)

    def step(self, w: ArrayLike, p: ArrayLike, lam_x: ArrayLike, lam_g: ArrayLike) -> RTIStep:
        """One step from ``w`` with the multipliers ``lam_x``, ``lam_g`` (the warm start)."""
        w = np.asarray(w, dtype=float).ravel()
        data = self.qp_data(w, p)
        if not all(np.all(np.isfinite(np.asarray(d.nonzeros()))) for d in data[:5]):
            # the generated C's numerical_failure: no QP of non-finite data (qrqp raises)
            nan = np.full(w.size, np.nan)
            return RTIStep(w=w.copy(), lam_x=nan, lam_g=np.full(self.problem.lbg.size, np.nan),
                           cost=float("nan"), success=False, status=NONFINITE_QP_DATA,
                           iterations=0)  # fmt: skip
        solution = self.qp(h=data[0], g=data[1], a=data[2], lba=data[3], uba=data[4],
                           lbx=data[5], ubx=data[6], lam_x0=lam_x, lam_a0=lam_g)  # fmt: skip
        stats = self.qp.stats()
        return RTIStep(
            w=w + np.asarray(solution["x"]).ravel(),
            lam_x=np.asarray(solution["lam_x"]).ravel(),
            lam_g=np.asarray(solution["lam_a"]).ravel(), cost=float(data[7]),
            success=bool(stats["success"]), status=str(stats["return_status"]),
            iterations=int(stats["iter_count"]),
        )  # fmt: skip


def rti_solver(problem: NMPCProblem, *, name: str = "omav_nmpc") -> RealTimeIteration:
    """The real-time iteration of ``problem`` (:class:`RealTimeIteration`).

    Examples
    --------
    A converged solution of the NLP (ipopt's) is a fixed point of the step:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> problem = nmpc_problem(OmavParams.reference(), NMPCSettings(horizon_steps=5))
    >>> eight = trajectory("figure8")
    >>> refs = np.array([eight.sample(0.04 * k).vector() for k in range(6)])
    >>> x0 = np.r_[0.1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0]  # p, v, q (w, x, y, z), omega
    >>> best = NMPCSolver(problem, ipopt_solver(problem)).solve(x0, refs)
    >>> p = problem.parameter_vector(x0, refs)
    >>> step = rti_solver(problem).step(best.w, p, best.lam_x, best.lam_g)
    >>> step.success, bool(np.abs(step.w - best.w).max() < 1e-9)
    (True, True)
    """
    return RealTimeIteration(problem, name)


def ipopt_solver(problem: NMPCProblem, *, tolerance: float = 1e-10,
                 max_iter: int = 500) -> ca.Function:
    """The interior-point solver ipopt on the same NLP (exact Hessian): the reference.

    The bounds are not relaxed (``bound_relax_factor = 0``), so its iterates stay in the box.

    Examples
    --------
    At rest at the origin with a hover reference, the optimum costs nothing and its command
    is the weight, ``m g = 39.24 N`` upward:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> problem = nmpc_problem(OmavParams.reference(), NMPCSettings(horizon_steps=5))
    >>> hover = np.r_[np.zeros(9), np.eye(3).ravel(), np.zeros(6)]  # p, v, a, R, omega, ...
    >>> refs = np.tile(hover, (6, 1))
    >>> x0 = np.r_[np.zeros(6), 1, 0, 0, 0, np.zeros(3)]  # p, v, q (w, x, y, z), omega
    >>> solver = ipopt_solver(problem)
    >>> out = solver(x0=problem.initial_guess(x0, refs), p=problem.parameter_vector(x0, refs),
    ...              lbx=problem.lbx, ubx=problem.ubx, lbg=problem.lbg, ubg=problem.ubg)
    >>> solver.stats()["success"], float(out["f"]) < 1e-12
    (True, True)
    >>> bool(np.allclose(problem.wrench(out["x"]), problem.hover_wrench))
    True
    """
    options = {
        "ipopt.print_level": 0,
        "ipopt.tol": tolerance,
        "ipopt.max_iter": max_iter,
        "ipopt.sb": "yes",
        "ipopt.bound_relax_factor": 0.0,  # the box exactly, not relaxed by 1e-8
        "print_time": False,
        "error_on_fail": False,
    }
    return ca.nlpsol("omav_nmpc_ipopt", "ipopt", problem.nlp, options)


@dataclass(frozen=True)
class NMPCSolution:
    """One solve: the first wrench command, the whole solution and the solver's status.

    Examples
    --------
    The real-time iteration at rest under a hover reference commands the weight; a NaN
    state is reported and keeps that command:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> problem = nmpc_problem(OmavParams.reference(), NMPCSettings(horizon_steps=5))
    >>> refs = np.tile(np.r_[np.zeros(9), np.eye(3).ravel(), np.zeros(6)], (6, 1))
    >>> x0 = np.r_[np.zeros(6), 1, 0, 0, 0, np.zeros(3)]  # p, v, q (w, x, y, z), omega
    >>> solver = NMPCSolver(problem, rti_solver(problem))
    >>> solution = solver.solve(x0, refs)
    >>> solution.status, solution.success, solution.w.shape, solution.wrench.round(2)
    ('ok', True, (108,), array([ 0.  ,  0.  , 39.24,  0.  ,  0.  ,  0.  ]))
    >>> bool(np.array_equal(solution.wrench, problem.wrench(solution.w)))  # W_0 of w
    True
    >>> failed = solver.solve(np.full(13, np.nan), refs)
    >>> failed.status, failed.success, bool(np.array_equal(failed.wrench, solution.wrench))
    ('nonfinite_input', False, True)
    """

    wrench: np.ndarray  #: W_0, the command to apply [N, N m]
    w: np.ndarray  #: every decision variable
    lam_g: np.ndarray  #: multipliers of the constraints (the next warm start)
    lam_x: np.ndarray  #: multipliers of the bounds
    cost: float  #: objective at ``w`` (ipopt) or at the point the RTI step started from
    success: bool  #: ipopt converged / the RTI's QP was solved
    status: str  #: ipopt's return status, or ``"ok"`` / ``"qp_failure"`` (the RTI)
    iterations: int  #: ipopt's iterations, or qrqp's active-set iterations on the RTI's QP


class NMPCSolver:
    """An NMPC solver (:func:`rti_solver` or :func:`ipopt_solver`) with its warm start.

    ``solve(x0, references)`` starts from the previous solution (the first call, or the first
    after :meth:`reset`, from :meth:`NMPCProblem.initial_guess`). With the real-time iteration
    the status is ``"ok"`` when qrqp solved the step's QP; a QP it does not solve (it stops at
    ``settings.qp_max_iter`` or finds no search direction) discards the step, as the generated
    C does: the command is the start point's ``W_0`` inside the box, the status is
    ``"qp_failure"``, and the next call cold-starts the iterate (:meth:`NMPCProblem.initial_guess`)
    but keeps the unfinished QP's multipliers, if finite, as its active-set guess. The search
    for the active set thus goes on across calls: with a cap below what a cold start needs,
    dropping the multipliers too would fail every call from then on. As in the C, a NaN or
    infinite state or reference gives ``"nonfinite_input"``, a non-finite cold start
    ``"solver_failure"`` and a non-finite step ``"numerical_failure"``: the command is the
    previous one inside the box (before any, :attr:`NMPCProblem.hover_wrench`) and the warm
    start is dropped. The real-time iteration's command is always inside the box. With ipopt
    the status is ipopt's.

    Examples
    --------
    Warm-started calls of the real-time iteration from one state converge to ipopt's
    solution; a NaN state keeps the previous command:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> problem = nmpc_problem(OmavParams.reference(), NMPCSettings(horizon_steps=5))
    >>> eight = trajectory("figure8")
    >>> refs = np.array([eight.sample(0.04 * k).vector() for k in range(6)])
    >>> x0 = np.r_[0.1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0]  # p, v, q (w, x, y, z), omega
    >>> best = NMPCSolver(problem, ipopt_solver(problem)).solve(x0, refs)
    >>> rti = NMPCSolver(problem, rti_solver(problem))
    >>> steps = [rti.solve(x0, refs) for _ in range(4)]  # one SQP step per call
    >>> best.status, [step.status for step in steps]
    ('Solve_Succeeded', ['ok', 'ok', 'ok', 'ok'])
    >>> bool(np.allclose(steps[-1].wrench, best.wrench, atol=1e-6))
    True
    >>> failed = rti.solve(np.full(13, np.nan), refs)
    >>> failed.status, bool(np.array_equal(failed.wrench, steps[-1].wrench))
    ('nonfinite_input', True)
    """

    def __init__(self, problem: NMPCProblem, solver: RealTimeIteration | ca.Function) -> None:
        self.problem = problem
        self.solver = solver
        self.reset()

    def reset(self) -> None:
        """Forget the warm start (the fallback command is the hover wrench again)."""
        self.w: np.ndarray | None = None
        self.lam_g = np.zeros(self.problem.lbg.size)
        self.lam_x = np.zeros(self.problem.n_variables)
        self._previous = self.problem.hover_wrench

    def solve(self, x0: ArrayLike, references: ArrayLike) -> NMPCSolution:
        """Solve from the state ``x0`` along ``references`` ((N+1, 24), REFERENCE layout)."""
        prob = self.problem
        p = prob.parameter_vector(x0, references)
        rti = isinstance(self.solver, RealTimeIteration)
        if rti and not np.all(np.isfinite(p)):
            return self._fail("nonfinite_input")
        if self.w is None:
            start = prob.initial_guess(x0, references)
            if rti and not np.all(np.isfinite(start)):  # kept out of the warm start, as in C
                return self._fail("solver_failure")
            self.w = start
        if rti:
            step = self.solver.step(self.w, p, self.lam_x, self.lam_g)
            if step.status == NONFINITE_QP_DATA:
                return self._fail("numerical_failure")
            if not step.success:
                return self._qp_failure(step)
            if not all(np.all(np.isfinite(v)) for v in (step.w, step.lam_x, step.lam_g)):
                return self._fail("numerical_failure", step.iterations)
            w, lam_x, lam_g, cost = step.w, step.lam_x, step.lam_g, step.cost
            success, status, iterations = True, "ok", step.iterations
        else:
            out = self.solver(x0=self.w, p=p, lbx=prob.lbx, ubx=prob.ubx, lbg=prob.lbg,
                              ubg=prob.ubg, lam_x0=self.lam_x, lam_g0=self.lam_g)  # fmt: skip
            stats = self.solver.stats()
            w, lam_x, lam_g = (np.asarray(out[key]).ravel() for key in ("x", "lam_x", "lam_g"))
            cost = float(out["f"])
            success = bool(stats.get("success", False))
            status = str(stats.get("return_status", ""))
            iterations = int(stats.get("iter_count", 0))
        self.w, self.lam_x, self.lam_g = w, lam_x, lam_g
        wrench = prob.wrench(w)
        if rti:  # the generated C's command is inside the box; the Python RTI's too
            wrench = np.clip(wrench, prob.wrench_min, prob.wrench_max)
        self._previous = wrench
        return NMPCSolution(wrench=wrench, w=w.copy(), lam_g=lam_g.copy(),
                            lam_x=lam_x.copy(), cost=cost, success=success, status=status,
                            iterations=iterations)  # fmt: skip

    def _fail(self, status: str, iterations: int = 0) -> NMPCSolution:
        """The fallback: the start point's ``W_0`` (or the previous command) inside the box.

        Entries of ``W_0`` that are not finite are the hover wrench's; the warm start is
        dropped, and the command becomes the next fallback (the C's ``fail``).
        """
        prob = self.problem
        start = self.w.copy() if self.w is not None else None
        previous = self._previous if start is None else prob.wrench(start)
        previous = np.where(np.isfinite(previous), previous, prob.hover_wrench)
        wrench = np.clip(previous, prob.wrench_min, prob.wrench_max)
        self.reset()
        self._previous = wrench
        w = start if start is not None else np.full(prob.n_variables, np.nan)
        return NMPCSolution(wrench=wrench, w=w, lam_g=self.lam_g.copy(), lam_x=self.lam_x.copy(),
                            cost=float("nan"), success=False, status=status,
                            iterations=iterations)  # fmt: skip

    def _qp_failure(self, step: RTIStep) -> NMPCSolution:
        """Discard the step (:meth:`_fail`), keeping the QP's multipliers if finite.

        The next call cold-starts the iterate; the unfinished QP's multipliers, when finite,
        are its active-set guess.
        """
        solution = self._fail("qp_failure", step.iterations)
        if np.all(np.isfinite(step.lam_x)) and np.all(np.isfinite(step.lam_g)):
            self.lam_x, self.lam_g = step.lam_x.copy(), step.lam_g.copy()
            solution = dataclasses.replace(solution, lam_x=self.lam_x.copy(),
                                           lam_g=self.lam_g.copy())  # fmt: skip
        return solution

