"""GP-compensated wrench command: the compensation problem and the uncertainty filter.

Thesis Part B1 sections 5.3-5.4. Given the desired wrench ``W_des`` of the nominal controller
and the GP model ``mu`` of the actuation mismatch (:class:`omnispin.symbolic.gp.GPModel`), find
the compensation ``dW = W_cmd - W_des`` (5.15) such that the produced wrench equals the desired
one, ``dW + mu(W_des + dW) = 0`` (5.17), by solving (5.18)::

    minimize_dW  ||mu(W_des + dW) + dW||^2  (+ rho ||W_cmd||^2)   s.t.  W_min <= W_cmd <= W_max

over the modelled components of ``dW`` (the others are zero: their mismatch is not modelled).
The solver is a projected Levenberg-Marquardt iteration warm-started at the previous
compensation, with at most ``max_iterations`` model evaluations after the warm start, so its
worst case is bounded. Each iteration solves ``(J^T J + rho I + lambda I) s = -g`` (``J`` the
residual's Jacobian, ``g`` the gradient), clips ``dW + s`` to the box and accepts it if the
objective decreases (``lambda /= 10``; else ``lambda *= 10``); it stops early when the largest
entry of the projected gradient is at most ``gradient_tolerance``. Then the acceptance rule of
section 5.3: the solution is kept when its cost (5.18) is below ``accept_cost`` (1e-4);
otherwise whichever of the solution and ``dW = 0`` has the lower objective is kept.

The uncertainty filter (5.19)-(5.20) then blends towards the previous compensation where the
GP is uncertain::

    dW <- a beta dW_prev + (1 - beta) dW*,    beta = 1 / (1 + exp(-kappa (sigma - sigma_th)))

with ``sigma`` the largest posterior standard deviation (noise included) at ``W_des + dW*``,
either exact (5.13) or *local*: conditioned only on the ``M`` training points nearest in the
kernel's metric, an upper bound of the exact value (conditioning a Gaussian on less data never
lowers its variance) that needs no ``N x N`` data, which makes a 100-point model fit a
microcontroller. The filtered ``dW`` is clipped to the box and becomes the next warm start.

Bad inputs never give a non-finite output: a non-finite desired wrench or state gives
``dW = 0`` with the status ``"nonfinite_input"``, ``|W_des|`` above ``wrench_limit``
``"out_of_range"`` (the state is reset in both cases).

Three implementations of exactly this algorithm, tested against each other to 1e-12:

* :func:`compensation_step` -- NumPy, the reference;
* the generated C of :mod:`omnispin.solvers.compensation_codegen` (the flight code), which
  :class:`GPCompensator` runs with ``backend="c"``;
* :func:`compensation_function` -- a CasADi Function ``(W_des, state, params) -> (W_cmd,
  state_next)`` with the iterations unrolled (exact variance), for compiled simulators;
  :func:`compensation_block` is the same graph in SX with the GP model in its parameters, the
  loop block of the compiled batched simulator (one compiled kernel for every model of up to
  ``capacity`` points).

:class:`GPCompensator` is the compensator block of the closed loop (``W_des -> W_cmd``);
:meth:`GPCompensator.casadi_block` its form for the compiled batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from functools import cache
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike
from omnispin.symbolic.block import CasadiBlock, all_finite
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.gp import WRENCH_NAMES, GPModel
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.omav_loop import ESTIMATE

__all__ = [
    "FILTER_PARAMETERS",
    "STATUS_CODES",
    "CompensationStep",
    "CompensatorSettings",
    "GPCompensator",
    "compensation_block",
    "compensation_function",
    "compensation_parameter_layout",
    "compensation_parameters",
    "compensation_step",
    "local_variance",
    "sigmoid",
]

#: Status names by the C status code (``omnispin_gp.h``).
STATUS_CODES: dict[int, str] = {
    0: "accepted",  # cost (5.18) below accept_cost: dW solves (5.17)
    1: "best_effort",  # cost >= accept_cost but lower than with dW = 0
    2: "zero",  # dW = 0 costs less than the solution
    -1: "nonfinite_input",  # NaN or Inf in W_des or in the state: dW = 0
    -2: "out_of_range",  # |W_des| > wrench_limit: dW = 0
    -3: "invalid_settings",
    -4: "numerical_failure",  # a non-finite intermediate result: dW = 0
}
_CODE = {name: code for code, name in STATUS_CODES.items()}

#: Layout of the ``params`` input of :func:`compensation_function`: the filter constants.
FILTER_PARAMETERS: tuple[str, ...] = ("filter_gain", "sigmoid_slope", "sigma_threshold")
_FILTER = Layout.from_names(FILTER_PARAMETERS)

_N = len(WRENCH_NAMES)


def _real(value: Any, name: str, low: float, high: float, *, open_low: bool = False,
          open_high: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(name, "must be a number")
    value = float(value)
    ok = math.isfinite(value) and (value > low if open_low else value >= low) and (
        value < high if open_high else value <= high)
    if not ok:
        bounds = [f"{'>' if open_low else '>='} {low:g}"]
        if math.isfinite(high):
            bounds.append(f"{'<' if open_high else '<='} {high:g}")
        raise ParameterError(name, f"must be finite, {' and '.join(bounds)} (got {value:g})")
    return value


@dataclass(frozen=True)
class CompensatorSettings:
    """Constants of the compensation solver and of the uncertainty filter.

    The thesis gives none of the filter's values; the defaults are chosen for the toolbox's
    Omav (250 Hz control, attitude natural frequency 3.5 rad/s, torque GPs in N m):

    * ``filter_gain`` a = 0.98 of (5.19): under high uncertainty the compensation decays by
      ``a`` per call, a time constant of ``-1 / (250 ln 0.98) = 0.2 s`` at 250 Hz, below the
      attitude loop's ``1 / 3.5 = 0.29 s``: an untrustworthy compensation fades before it can
      destabilise the loop, without a step in the command.
    * ``sigma_threshold`` sigma_th = 0.2 N m of (5.20): about 1.5 times the largest mean
      torque prediction error of the learned model in Table 5.1 (0.13 N m about z), so
      predictions inside the training data (whose standard deviation is of the order of that
      error) pass, while far from the data the standard deviation tends to
      ``sqrt(sf^2 + s^2)``, of the order of the mismatch itself (0.2-0.5 N m in Table 5.1).
    * ``sigmoid_slope`` kappa = 50 / (N m): beta rises from 0.1 to 0.9 within
      ``sigma_th +- 0.044 N m``, so the filter acts over about a third of the threshold.
    * ``accept_cost`` = 1e-4 is the thesis's (section 5.3).
    * ``max_iterations`` = 10 bounds the work per call (11 model evaluations plus one at
      ``dW = 0`` at worst); warm-started along a smooth command sequence the iteration
      typically needs one or two.
    * ``gradient_tolerance`` = 1e-6 [N m]: far below any torque the vehicle resolves.
    * ``variance`` = ``"local"`` with ``local_points`` M = 8: sigma from the 8 nearest training
      points, an upper bound of the exact (5.13) (so the filter acts at least as early) that
      needs no ``N x N`` data, fits a 64 KB flight controller and halves the time per call
      for 100 points; for the benchmark's 100-point torque model its standard deviation
      exceeds the exact one by a median 0.001 N m (``omnispin bench compensation``).
      ``"exact"`` is the thesis's.

    Parameters
    ----------
    filter_gain, sigmoid_slope, sigma_threshold
        ``a`` in [0, 1), ``kappa > 0`` [1/(N m)] and ``sigma_th >= 0`` [N m] of (5.19)-(5.20).
        A huge ``sigma_threshold`` switches the filter off (beta = 0).
    max_iterations
        Cap on the Levenberg-Marquardt iterations (each one model evaluation), 0-100.
    accept_cost
        The acceptance threshold on (5.18) of section 5.3.
    gradient_tolerance
        Early stop on the largest entry of the projected gradient.
    damping
        Initial Levenberg-Marquardt damping ``lambda`` (the iteration is Gauss-Newton for
        ``lambda -> 0``).
    regularization
        Weight ``rho`` of the optional term ``||W_cmd||^2`` (over the modelled components) of
        the remark in section 5.3; 0 by default.
    wrench_min, wrench_max
        Optional box on the wrench command (6 values each, remark in 5.3); the box on ``dW``
        is widened to contain ``dW = 0`` when ``W_des`` is already outside.
    wrench_limit
        ``|W_des|`` above this [N, N m] is rejected as an input fault (``"out_of_range"``).
    variance
        ``"exact"`` (5.13) with the stored Cholesky factor, or ``"local"`` (an upper bound
        from the ``local_points`` nearest training points).
    local_points
        ``M`` of the local variance.

    Examples
    --------
    >>> CompensatorSettings().filter_gain
    0.98
    >>> CompensatorSettings(filter_gain=1.5)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: filter_gain: must be finite, >= 0 and < 1 (got 1.5)
    """

    filter_gain: float = 0.98
    sigmoid_slope: float = 50.0
    sigma_threshold: float = 0.2
    max_iterations: int = 10
    accept_cost: float = 1e-4
    gradient_tolerance: float = 1e-6
    damping: float = 1e-6
    regularization: float = 0.0
    wrench_min: tuple[float, ...] | None = None
    wrench_max: tuple[float, ...] | None = None
    wrench_limit: float = 1e6
    variance: str = "local"
    local_points: int = 8

    def __post_init__(self) -> None:
        _real(self.filter_gain, "filter_gain", 0.0, 1.0, open_high=True)
        _real(self.sigmoid_slope, "sigmoid_slope", 0.0, math.inf, open_low=True)
        _real(self.sigma_threshold, "sigma_threshold", 0.0, math.inf)
        _real(self.accept_cost, "accept_cost", 0.0, math.inf, open_low=True)
        _real(self.gradient_tolerance, "gradient_tolerance", 0.0, math.inf)
        _real(self.damping, "damping", 0.0, 1e6, open_low=True)
        _real(self.regularization, "regularization", 0.0, 1e6)
        _real(self.wrench_limit, "wrench_limit", 0.0, 1e150, open_low=True)
        for name, low, high in (("max_iterations", 0, 100), ("local_points", 1, 1000)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not (
                low <= value <= high
            ):
                raise ParameterError(name, f"must be an integer in {low}..{high} (got {value!r})")
        if self.variance not in ("exact", "local"):
            raise ParameterError("variance", f"must be 'exact' or 'local' (got {self.variance!r})")
        if (self.wrench_min is None) != (self.wrench_max is None):
            raise ParameterError("wrench_min", "wrench_min and wrench_max go together")
        if self.wrench_min is not None:
            bounds = []
            for name in ("wrench_min", "wrench_max"):
                values = np.asarray(getattr(self, name), dtype=float)
                if values.shape != (_N,) or not np.all(np.isfinite(values)):
                    raise ParameterError(name, "must be 6 finite numbers (F_x .. M_z)")
                object.__setattr__(self, name, tuple(float(v) for v in values))
                bounds.append(values)
            if np.any(bounds[0] > bounds[1]):
                raise ParameterError("wrench_max", "must be >= wrench_min componentwise")

    @property
    def use_bounds(self) -> bool:
        """Whether the wrench-command box is active."""
        return self.wrench_min is not None

    def replace(self, **changes: Any) -> CompensatorSettings:
        """A copy with some fields changed (validated)."""
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """The settings as a JSON-serialisable dict."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class CompensationStep:
    """Outcome of one compensation step (all arrays are 6-vectors over the wrench).

    Examples
    --------
    A constant torque offset compensated at once (one iteration, cost near 0), and a
    non-finite desired wrench rejected with ``dW = 0``:

    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(30, 6))
    >>> model = GPModel.from_data(X, np.full((30, 1), 0.3), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 3.0), signal_variance=[0.01],
    ...                           noise_variance=[1e-4], mean=[0.3])
    >>> step = compensation_step(model, CompensatorSettings(), np.zeros(6), np.zeros(6))
    >>> step.status, step.status_code, step.iterations, step.cost < 1e-12
    ('accepted', 0, 1, True)
    >>> fault = compensation_step(model, CompensatorSettings(), np.full(6, np.nan), np.zeros(6))
    >>> fault.status, fault.status_code, fault.delta_w.tolist()
    ('nonfinite_input', -1, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    """

    delta_w: np.ndarray  #: the filtered compensation dW of (5.19), sent as W_des + dW
    delta_w_star: np.ndarray  #: the optimiser's dW* after the acceptance rule
    status: str  #: a value of :data:`STATUS_CODES`
    iterations: int  #: Levenberg-Marquardt iterations (<= max_iterations)
    cost: float  #: (5.18) at dW*
    sigma: float  #: largest posterior standard deviation at W_des + dW*
    beta: float  #: filter weight (5.20)

    @property
    def status_code(self) -> int:
        """The C status code of :attr:`status`."""
        return _CODE[self.status]


def sigmoid(z: float) -> float:
    """The logistic function of (5.20), evaluated without overflow (as the C code does).

    Examples
    --------
    >>> sigmoid(0.0), sigmoid(1000.0), sigmoid(-1000.0)  # no OverflowError from exp(1000)
    (0.5, 1.0, 0.0)
    >>> round(sigmoid(2.0) + sigmoid(-2.0), 12)
    1.0
    """
    if z >= 0.0:
        return 1.0 / (1.0 + math.exp(-z))
    ez = math.exp(z)
    return ez / (1.0 + ez)


class _Data:
    """The model's arrays in the form the solver (and its C) uses them."""

    def __init__(self, model: GPModel) -> None:
        self.model = model
        self.X = np.asarray(model.X)
        self.inv_ls2 = 1.0 / np.asarray(model.lengthscale) ** 2
        self.sf2 = np.asarray(model.signal_variance)
        self.sn2 = np.asarray(model.noise_variance)
        self.mean = np.asarray(model.mean)
        self.alpha = np.asarray(model.alpha)
        self.index = np.asarray(model.output_index)
        self.n_out = model.n_outputs

    def evaluate(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mean (5.12), its Jacobian (n_out x 6) and the kernel vectors (n_out x N) at xi."""
        d = xi[None, :] - self.X
        k = self.sf2[:, None] * np.exp(-0.5 * (self.inv_ls2 @ (d * d).T))
        c = self.alpha * k
        return self.mean + c.sum(axis=1), -self.inv_ls2 * (c @ d), k

    def variance(self, k: np.ndarray, settings: CompensatorSettings) -> np.ndarray:
        """Variance (5.13) of every output from its kernel vector, exact or local."""
        out = np.empty(self.n_out)
        for j in range(self.n_out):
            if settings.variance == "local":
                out[j] = local_variance(self.model, j, k[j], settings.local_points, self.inv_ls2)
            else:
                v = scipy.linalg.solve_triangular(self.model.cholesky[j], k[j], lower=True)
                out[j] = self.sf2[j] + self.sn2[j] - v @ v
        return out


def local_variance(
    model: GPModel, output: int, k: np.ndarray, points: int, inv_ls2: np.ndarray | None = None
) -> float:
    """Posterior variance (5.13) conditioned on the ``points`` largest entries of ``k``.

    The ``M`` training points with the largest kernel value ``k_l(xi, x_i)`` (the nearest in
    the kernel's metric; ties go to the lower index) are the only conditioning data, so the
    result is an upper bound of the exact variance, equal to it for ``M >= N``.

    Parameters
    ----------
    model
        The GP model.
    output
        Which output ``l``.
    k
        ``(N,)`` kernel vector ``k_l(xi, X)`` at the query.
    points
        ``M``.
    inv_ls2
        ``1 / lengthscale^2`` (computed from the model when omitted).

    Returns
    -------
    float
        ``sf^2 + s^2 - k_S^T (K_SS + s^2 I)^-1 k_S``.

    Examples
    --------
    With all 30 points it is the exact variance (5.13); with fewer, an upper bound of it:

    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(30, 6))
    >>> model = GPModel.from_data(X, np.full((30, 1), 0.3), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 3.0), signal_variance=[0.01],
    ...                           noise_variance=[1e-4], mean=[0.3])
    >>> xi = np.array([0, 0, 0.5, 0.1, 0, 0])
    >>> k = model.kernel(0, xi, model.X)[0]
    >>> exact = model.predict(xi)[1][0, 0]
    >>> bool(np.isclose(local_variance(model, 0, k, 30), exact, rtol=1e-12))
    True
    >>> [bool(local_variance(model, 0, k, m) >= exact) for m in (1, 4, 8, 16)]
    [True, True, True, True]
    """
    if inv_ls2 is None:
        inv_ls2 = 1.0 / np.asarray(model.lengthscale) ** 2
    m = min(int(points), model.n_points)
    chosen = np.sort(np.argsort(-k, kind="stable")[:m])
    Xs = model.X[chosen]
    d = Xs[:, None, :] - Xs[None, :, :]
    sf2 = float(model.signal_variance[output])
    prior = sf2 + float(model.noise_variance[output])
    gram = sf2 * np.exp(-0.5 * np.einsum("ijk,k->ij", d * d, inv_ls2[output]))
    gram[np.diag_indices(m)] = prior
    try:
        chol = np.linalg.cholesky(gram)
    except np.linalg.LinAlgError:
        return prior
    v = scipy.linalg.solve_triangular(chol, k[chosen], lower=True)
    return prior - float(v @ v)


def _box(settings: CompensatorSettings, wdes: np.ndarray, index: np.ndarray):
    if not settings.use_bounds:
        n = index.size
        return np.full(n, -np.inf), np.full(n, np.inf)
    lo = np.asarray(settings.wrench_min)[index] - wdes[index]
    hi = np.asarray(settings.wrench_max)[index] - wdes[index]
    return np.minimum(lo, 0.0), np.maximum(hi, 0.0)


def compensation_step(
    model: GPModel | _Data,
    settings: CompensatorSettings,
    wrench_des: ArrayLike,
    delta_w_prev: ArrayLike,
) -> CompensationStep:
    """One control step: solve (5.18), apply the rule of 5.3 and the filter (5.19)-(5.20).

    Parameters
    ----------
    model
        The GP model of the mismatch.
    settings
        Solver and filter constants.
    wrench_des
        Desired wrench ``W_des`` (6,) of the nominal controller [N, N m].
    delta_w_prev
        The previous filtered compensation (the warm start and ``dW_prev`` of (5.19)).

    Returns
    -------
    CompensationStep
        ``delta_w`` is always finite; the next call takes it as ``delta_w_prev``.

    Examples
    --------
    A model of a constant torque offset of 0.3 N m about x is compensated by -0.3 N m:

    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(30, 6))
    >>> model = GPModel.from_data(X, np.full((30, 1), 0.3), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 3.0), signal_variance=[0.01],
    ...                           noise_variance=[1e-4], mean=[0.3])
    >>> step = compensation_step(model, CompensatorSettings(), np.zeros(6), np.zeros(6))
    >>> step.status, np.round(step.delta_w_star, 6).tolist()
    ('accepted', [0.0, 0.0, 0.0, -0.3, 0.0, 0.0])
    >>> round(step.sigma, 3), round(step.beta, 5), round(float(step.delta_w[3]), 5)
    (0.016, 0.0001, -0.29997)
    """
    data = model if isinstance(model, _Data) else _Data(model)
    index = data.index
    wdes = np.asarray(wrench_des, dtype=float).reshape(_N)
    prev = np.asarray(delta_w_prev, dtype=float).reshape(_N)
    zero = np.zeros(_N)

    def fault(status: str) -> CompensationStep:
        return CompensationStep(zero.copy(), zero.copy(), status, 0, 0.0, 0.0, 0.0)

    if not (np.all(np.isfinite(wdes)) and np.all(np.isfinite(prev))):
        return fault("nonfinite_input")
    if np.any(np.abs(wdes) > settings.wrench_limit) or np.any(
        np.abs(prev) > settings.wrench_limit
    ):
        return fault("out_of_range")
    lo, hi = _box(settings, wdes, index)
    rho = settings.regularization
    eye = np.eye(index.size)

    def point(d: np.ndarray) -> dict[str, Any]:
        xi = wdes.copy()
        xi[index] += d
        mu, jac, k = data.evaluate(xi)
        r = mu + d
        cost = float(r @ r)
        f = cost + rho * float(xi[index] @ xi[index])
        return {"d": d, "r": r, "jr": jac[:, index] + eye, "cost": cost,
                "f": f if math.isfinite(f) else math.inf, "k": k}

    cur = point(np.clip(prev[index], lo, hi))
    damping = settings.damping
    iterations = 0
    while iterations < settings.max_iterations:
        g = cur["jr"].T @ cur["r"] + rho * (wdes[index] + cur["d"])
        projected = np.where(
            ((cur["d"] <= lo) & (g > 0.0)) | ((cur["d"] >= hi) & (g < 0.0)), 0.0, g
        )
        if not np.max(np.abs(projected)) > settings.gradient_tolerance:
            break
        hessian = cur["jr"].T @ cur["jr"] + (rho + damping) * eye
        iterations += 1
        try:
            step = scipy.linalg.cho_solve(scipy.linalg.cho_factor(hessian, lower=True), -g)
        except (np.linalg.LinAlgError, ValueError):
            damping *= 10.0
            continue
        if not np.all(np.isfinite(step)):
            damping *= 10.0
            continue
        cand = point(np.clip(cur["d"] + step, lo, hi))
        if cand["f"] < cur["f"]:
            cur = cand
            damping *= 0.1
        else:
            damping *= 10.0

    if cur["cost"] < settings.accept_cost:
        status = "accepted"
    else:
        at_zero = point(np.zeros(index.size))
        if at_zero["f"] <= cur["f"]:
            cur, status = at_zero, "zero"
        else:
            status = "best_effort"
    dstar = zero.copy()
    dstar[index] = cur["d"]
    variance = data.variance(cur["k"], settings)
    sigma = float(np.max(np.sqrt(np.maximum(variance, 0.0))))
    beta = sigmoid(settings.sigmoid_slope * (sigma - settings.sigma_threshold))
    delta_w = zero.copy()
    filtered = settings.filter_gain * beta * prev[index] + (1.0 - beta) * cur["d"]
    delta_w[index] = np.clip(filtered, lo, hi)
    finite = np.all(np.isfinite(delta_w)) and np.all(np.isfinite(dstar))
    if not (finite and math.isfinite(sigma) and math.isfinite(beta)
            and math.isfinite(cur["cost"])):
        return CompensationStep(zero.copy(), zero.copy(), "numerical_failure", iterations,
                                0.0, 0.0, 0.0)
    return CompensationStep(delta_w, dstar, status, iterations, cur["cost"], sigma, beta)


class GPCompensator:
    """The compensator block ``W_des -> W_cmd = W_des + dW`` of the closed loop (5.15).

    Parameters
    ----------
    model
        GP model of the actuation mismatch.
    settings
        Solver and filter constants (default :class:`CompensatorSettings`).
    backend
        ``"python"`` (:func:`compensation_step`) or ``"c"``: the generated C solver, compiled
        for this host (cached) and called through ctypes, the same code the flight computer
        runs (:class:`omnispin.solvers.compensation_codegen.CompiledCompensation`).

    Attributes
    ----------
    delta_w, delta_w_star : numpy.ndarray
        The last filtered compensation and the optimiser's solution (6-vectors).
    status : str
        Last status (:data:`STATUS_CODES`); ``"reset"`` before the first call.
    iterations : int
    cost, sigma, beta : float
        Of the last call.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(30, 6))
    >>> model = GPModel.from_data(X, np.full((30, 1), 0.3), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 3.0), signal_variance=[0.01],
    ...                           noise_variance=[1e-4], mean=[0.3])
    >>> compensator = GPCompensator(model)
    >>> np.round(compensator(np.array([0.0, 0.0, 0.5, 0.1, 0.0, 0.0])), 3).tolist()
    [0.0, 0.0, 0.5, -0.2, 0.0, 0.0]
    >>> compensator.status, compensator.iterations, round(compensator.beta, 4)
    ('accepted', 1, 0.0001)
    """

    def __init__(
        self,
        model: GPModel,
        settings: CompensatorSettings | None = None,
        *,
        backend: str = "python",
    ) -> None:
        self.model = model
        self.settings = settings if settings is not None else CompensatorSettings()
        if backend not in ("python", "c"):
            raise ParameterError("backend", f"must be 'python' or 'c' (got {backend!r})")
        self.backend = backend
        self._data = _Data(model)
        self._compiled = None
        if backend == "c":
            from omnispin.solvers.compensation_codegen import CompiledCompensation

            self._compiled = CompiledCompensation.build(model, self.settings)
        self.reset()

    def reset(self) -> None:
        """Forget the previous compensation (warm start and ``dW_prev`` become zero)."""
        self.delta_w = np.zeros(_N)
        self.delta_w_star = np.zeros(_N)
        self.status = "reset"
        self.iterations = 0
        self.cost = 0.0
        self.sigma = 0.0
        self.beta = 0.0

    def step(self, wrench_des: ArrayLike) -> CompensationStep:
        """One compensation step from the stored state; updates it and returns the outcome."""
        if self._compiled is not None:
            result = self._compiled.step(self.settings, self.delta_w, wrench_des)
        else:
            result = compensation_step(self._data, self.settings, wrench_des, self.delta_w)
        self.delta_w = result.delta_w
        self.delta_w_star = result.delta_w_star
        self.status = result.status
        self.iterations = result.iterations
        self.cost = result.cost
        self.sigma = result.sigma
        self.beta = result.beta
        return result

    def __call__(
        self, wrench_des: ArrayLike, *, estimate: Any = None, t: float | None = None
    ) -> np.ndarray:
        """The wrench command ``W_des + dW`` (``estimate`` and ``t`` are not used)."""
        wrench = np.asarray(wrench_des, dtype=float).ravel()
        if wrench.size != _N:
            raise ParameterError("wrench_des", f"must have the {_N} entries of a wrench "
                                 f"(got {wrench.size})")  # fmt: skip
        return wrench + self.step(wrench).delta_w

    def casadi_function(self) -> ca.Function:
        """The compiled C solver as a CasADi external Function.

        ``omnispin_gp_step(wrench_des, state, params) -> (wrench_cmd, state_next)`` with
        ``state`` = ``dW_prev`` and ``params`` the filter constants (:data:`FILTER_PARAMETERS`);
        the other settings are this compensator's. It is built for the host if this compensator
        runs the Python backend. For a pure-CasADi graph (code generation of a whole loop) use
        :func:`compensation_function` (exact variance).
        """
        from omnispin.solvers.compensation_codegen import CompiledCompensation

        compiled = self._compiled or CompiledCompensation.build(self.model, self.settings)
        return compiled.casadi_function()

    def casadi_block(self, capacity: int | None = None) -> CasadiBlock:
        """The compensator as a loop block for the compiled batched simulator (exact variance).

        ``(W_des, estimate, t, state, params) -> (W_cmd, state_next)`` with ``state =
        dW_prev`` (zero at the start); ``estimate`` and ``t`` are not used.

        * ``capacity=None``: :func:`compensation_function` with this model's arrays as
          constants, an MX Function whose matrix operations stay matrix operations (the
          batch compiles it with CasADi's code generator); ``params`` are the filter
          constants (:data:`FILTER_PARAMETERS`).
        * ``capacity=n``: :func:`compensation_block` (SX) with this model padded to ``n``
          points in its parameters: compensators of different models with the same capacity,
          outputs and settings share one Function, so their flights compile once and fly in
          one batch.

        Raises
        ------
        ParameterError
            If the settings ask for the local variance (the block computes the exact one),
            or the model has more than ``capacity`` points.
        """
        if capacity is None:
            core = compensation_function(self.model, self.settings)
            wrench = ca.MX.sym("W_des", _N)
            estimate = ca.MX.sym("estimate", ESTIMATE.size)
            t = ca.MX.sym("t")
            state = ca.MX.sym("state", _N)
            params = ca.MX.sym("params", len(FILTER_PARAMETERS))
            wrench_cmd, state_next = core(wrench, state, params)
            block = ca.Function(
                "gp_compensator_block", [wrench, estimate, t, state, params],
                [wrench_cmd, state_next], ["W_des", "estimate", "t", "state", "params"],
                ["W_cmd", "state_next"],
            )  # fmt: skip
            constants = [getattr(self.settings, name) for name in FILTER_PARAMETERS]
            return CasadiBlock(block, np.zeros(_N), np.array(constants, dtype=float))
        function = compensation_block(
            int(capacity), tuple(int(i) for i in self.model.output_index), self.settings
        )
        return CasadiBlock(
            function, np.zeros(_N), compensation_parameters(self.model, self.settings, capacity)
        )


# -- CasADi form -------------------------------------------------------------------------------


def compensation_function(model: GPModel, settings: CompensatorSettings) -> ca.Function:
    """The compensator as a CasADi Function with explicit state (exact variance).

    ``gp_compensation(wrench_des[6], state[6], params[3]) -> (wrench_cmd[6], state_next[6])``
    where ``state`` is ``dW_prev`` (zero initially), ``params`` the filter constants
    (:data:`FILTER_PARAMETERS`: ``a``, ``kappa``, ``sigma_th``) and the other settings are
    built in. The ``max_iterations`` iterations are unrolled with ``if_else`` (an iteration
    after convergence changes nothing), so the graph has a fixed size whatever ``N``: its
    nodes are matrix operations on the training data (1046 MX nodes for one GP and 10
    iterations; tests check that it does not grow with N). It computes what
    :func:`compensation_step` computes (to rounding); do not ``expand()`` it to SX, which would
    write every training point out as scalar nodes. For the compiled batched simulator use
    :func:`compensation_block`, the same graph in SX with the model in its parameters.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(30, 6))
    >>> model = GPModel.from_data(X, np.full((30, 1), 0.3), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 3.0), signal_variance=[0.01],
    ...                           noise_variance=[1e-4], mean=[0.3])
    >>> settings = CompensatorSettings(variance="exact")
    >>> f = compensation_function(model, settings)
    >>> w_cmd, state = f([0, 0, 0.5, 0.1, 0, 0], np.zeros(6), [0.98, 50.0, 0.2])
    >>> step = compensation_step(model, settings, [0, 0, 0.5, 0.1, 0, 0], np.zeros(6))
    >>> bool(np.allclose(np.asarray(state).ravel(), step.delta_w, rtol=0, atol=1e-12))
    True
    >>> f.n_nodes()
    1046
    """
    if settings.variance != "exact":
        raise ParameterError("variance", "the CasADi form computes the exact variance only")
    n = model.n_points
    data = {
        "XT": ca.DM(model.X.T),
        "inv_ls2": ca.DM(1.0 / model.lengthscale**2),
        "sf2": ca.DM(model.signal_variance),
        "alpha": ca.DM(model.alpha),
        "mean": ca.DM(model.mean),
        "inverses": [
            ca.DM(scipy.linalg.solve_triangular(model.cholesky[j], np.eye(n), lower=True))
            for j in range(model.n_outputs)
        ],
        "prior": [float(model.signal_variance[j] + model.noise_variance[j])
                  for j in range(model.n_outputs)],
    }  # fmt: skip
    w_in = ca.MX.sym("wrench_des", _N)
    st_in = ca.MX.sym("state", _N)
    p = ca.MX.sym("params", len(FILTER_PARAMETERS))
    w_cmd, delta_w = _compensation_graph(
        w_in, st_in, p, data, settings, [int(i) for i in model.output_index], n
    )
    return ca.Function(
        "gp_compensation",
        [w_in, st_in, p],
        [w_cmd, delta_w],
        ["wrench_des", "state", "params"],
        ["wrench_cmd", "state_next"],
    )


def compensation_parameter_layout(capacity: int, n_outputs: int) -> Layout:
    """Layout of the ``params`` of :func:`compensation_block` (filter constants and the GP).

    Entries: ``filter`` (:data:`FILTER_PARAMETERS`), ``X`` (``capacity x 6``, row-major),
    ``inv_lengthscale2`` (``n_out x 6``, row-major), ``signal_variance``, ``prior_variance``
    (``sf^2 + s^2``), ``mean`` (``n_out`` each), ``alpha`` (``n_out x capacity``, row-major)
    and ``cholesky_inverse``: the lower triangle of ``L_l^-1`` of every output, column by column
    (CasADi's order of the nonzeros of a lower-triangular matrix).

    Examples
    --------
    One output on 40 points: 3 + 240 + 6 + 1 + 1 + 1 + 40 + 820 entries, the last the
    ``40 * 41 / 2`` entries of the triangle:

    >>> layout = compensation_parameter_layout(40, 1)
    >>> layout.names
    ('filter', 'X', 'inv_lengthscale2', 'signal_variance', 'prior_variance', 'mean', 'alpha',
     'cholesky_inverse')
    >>> layout.size, layout.width("X"), layout.width("cholesky_inverse")
    (1112, 240, 820)
    >>> compensation_parameter_layout(40, 2).width("cholesky_inverse")  # one triangle per output
    1640
    """
    tri = capacity * (capacity + 1) // 2
    return Layout(
        ("filter", len(FILTER_PARAMETERS)), ("X", capacity * _N),
        ("inv_lengthscale2", n_outputs * _N),
        ("signal_variance", n_outputs), ("prior_variance", n_outputs), ("mean", n_outputs),
        ("alpha", n_outputs * capacity), ("cholesky_inverse", n_outputs * tri),
    )  # fmt: skip


@cache
def compensation_block(
    capacity: int, output_index: tuple[int, ...], settings: CompensatorSettings
) -> ca.Function:
    """The compensator as an SX loop block with the GP model in its parameters.

    ``gp_compensation_block(W_des[6], estimate, t, state[6], params) -> (W_cmd[6],
    state_next[6])`` in the compensator convention of the Omav loop
    (:mod:`omnispin.symbolic.omav_loop`; ``estimate`` and ``t`` are not used). It is the graph
    of :func:`compensation_function` with the model's arrays as the symbolic parameters
    :func:`compensation_parameter_layout`, so every model of up to ``capacity`` points with
    these outputs and settings flies in one compiled batch (:func:`compensation_parameters`
    pads a smaller model with points whose weight and Cholesky rows are zero, which changes
    neither the mean, its Jacobian nor the variance). The graph is SX: about
    ``(12 * 25 + capacity / 2) * capacity * n_out`` scalar operations.

    Examples
    --------
    One block of capacity 40 flies models of 20 and 30 points (offsets of -0.2 and 0.3 N m
    about x) and computes what :func:`compensation_step` does for each:

    >>> import numpy as np
    >>> settings = CompensatorSettings(variance="exact")
    >>> block = compensation_block(40, (3,), settings)
    >>> block.n_in(), block.name_in()
    (5, ['W_des', 'estimate', 't', 'state', 'params'])
    >>> rng = np.random.default_rng(1)
    >>> w_des = np.array([0, 0, 0.5, 0.1, 0, 0])
    >>> for n, offset in ((20, -0.2), (30, 0.3)):
    ...     model = GPModel.from_data(rng.normal(size=(n, 6)), np.full((n, 1), offset),
    ...                               output_index=[3], lengthscale=np.full((1, 6), 3.0),
    ...                               signal_variance=[0.01], noise_variance=[1e-4],
    ...                               mean=[offset])
    ...     params = compensation_parameters(model, settings, capacity=40)
    ...     w_cmd, delta_w = block(w_des, np.zeros(ESTIMATE.size), 0.0, np.zeros(6), params)
    ...     step = compensation_step(model, settings, w_des, np.zeros(6))
    ...     same = np.allclose(np.asarray(delta_w).ravel(), step.delta_w, rtol=0, atol=1e-12)
    ...     print(n, bool(same), round(float(w_cmd[3]), 3))  # M_x: 0.1 - offset
    20 True 0.3
    30 True -0.2
    >>> compensation_block(40, (3,), settings) is block  # cached
    True
    >>> compensation_block(40, (3,), CompensatorSettings())
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: variance: ... computes the exact variance only
    """
    if settings.variance != "exact":
        raise ParameterError("variance", "the CasADi form computes the exact variance only")
    index = [int(i) for i in output_index]
    n_out, n = len(index), int(capacity)
    if n < 1:
        raise ParameterError("capacity", f"must be >= 1 (got {capacity})")
    layout = compensation_parameter_layout(n, n_out)
    w_in = ca.SX.sym("W_des", _N)
    est = ca.SX.sym("estimate", ESTIMATE.size)
    t = ca.SX.sym("t")
    st_in = ca.SX.sym("state", _N)
    params = ca.SX.sym("params", layout.size)
    part = layout.split(params)
    tri = ca.Sparsity.lower(n)
    size = n * (n + 1) // 2
    inverses = [
        ca.SX(tri, part["cholesky_inverse"][j * size : (j + 1) * size]) for j in range(n_out)
    ]
    data = {
        "XT": ca.reshape(part["X"], _N, n),
        "inv_ls2": ca.reshape(part["inv_lengthscale2"], _N, n_out).T,
        "sf2": part["signal_variance"],
        "alpha": ca.reshape(part["alpha"], n, n_out).T,
        "mean": part["mean"],
        "inverses": inverses,
        "prior": [part["prior_variance"][j] for j in range(n_out)],
    }
    w_cmd, delta_w = _compensation_graph(w_in, st_in, part["filter"], data, settings, index, n)
    return ca.Function(
        "gp_compensation_block",
        [w_in, est, t, st_in, params],
        [w_cmd, delta_w],
        ["W_des", "estimate", "t", "state", "params"],
        ["W_cmd", "state_next"],
    )


def compensation_parameters(
    model: GPModel, settings: CompensatorSettings, capacity: int | None = None
) -> np.ndarray:
    """The ``params`` of :func:`compensation_block` for ``model`` (padded to ``capacity``).

    Raises
    ------
    ParameterError
        If the model has more than ``capacity`` points.

    Examples
    --------
    A 30-point model padded to 40 points: the block computes what :func:`compensation_step`
    does, the compensation ``dW = -mu = -0.3 N m`` of a constant mismatch in ``M_x``.

    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(30, 6))
    >>> model = GPModel.from_data(X, np.full((30, 1), 0.3), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 3.0), signal_variance=[0.01],
    ...                           noise_variance=[1e-4], mean=[0.3])
    >>> settings = CompensatorSettings(variance="exact")
    >>> params = compensation_parameters(model, settings, capacity=40)
    >>> params.size == compensation_parameter_layout(40, 1).size
    True
    >>> block = compensation_block(40, (3,), settings)
    >>> w_des = np.array([0, 0, 0.5, 0.1, 0, 0])
    >>> _, delta_w = block(w_des, np.zeros(ESTIMATE.size), 0.0, np.zeros(6), params)  # t = 0
    >>> step = compensation_step(model, settings, w_des, np.zeros(6))
    >>> bool(np.allclose(np.asarray(delta_w).ravel(), step.delta_w, rtol=0, atol=1e-12))
    True
    >>> step.status, round(float(step.delta_w[3]), 3)
    ('accepted', -0.3)
    >>> compensation_parameters(model, settings, capacity=20)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: capacity: must be >= the model's 30 points
    """
    n = model.n_points if capacity is None else int(capacity)
    if model.n_points > n:
        raise ParameterError("capacity", f"must be >= the model's {model.n_points} points")
    m = model.n_outputs
    X = np.zeros((n, _N))
    X[: model.n_points] = model.X
    alpha = np.zeros((m, n))
    alpha[:, : model.n_points] = model.alpha
    upper = np.triu_indices(n)  # of L^-T row by row: L^-1's lower triangle column by column
    tri = []
    for j in range(m):
        inverse = np.zeros((n, n))
        inverse[: model.n_points, : model.n_points] = scipy.linalg.solve_triangular(
            model.cholesky[j], np.eye(model.n_points), lower=True
        )
        tri.append(inverse.T[upper])
    return compensation_parameter_layout(n, m).pack(
        filter=[getattr(settings, name) for name in FILTER_PARAMETERS],
        X=X,
        inv_lengthscale2=1.0 / np.asarray(model.lengthscale) ** 2,
        signal_variance=model.signal_variance,
        prior_variance=np.asarray(model.signal_variance) + np.asarray(model.noise_variance),
        mean=model.mean,
        alpha=alpha,
        cholesky_inverse=np.concatenate(tri),
    )


def _compensation_graph(
    w_in: Any, st_in: Any, p: Any, data: dict[str, Any], settings: CompensatorSettings,
    index: list[int], n: int,
) -> tuple[Any, Any]:
    """(5.18)-(5.20) as a CasADi graph over the model's arrays ``data`` (DM or symbols)."""
    n_out = len(index)
    XT, inv_ls2, sf2 = data["XT"], data["inv_ls2"], data["sf2"]
    alpha, mean, inverses = data["alpha"], data["mean"], data["inverses"]
    select = np.zeros((_N, n_out))
    select[index, range(n_out)] = 1.0
    E = ca.DM(select)
    eye = ca.DM.eye(n_out)
    rho = settings.regularization
    constants = _FILTER.split(p)
    a, kappa = constants["filter_gain"], constants["sigmoid_slope"]
    sigma_th = constants["sigma_threshold"]
    zero = type(w_in)(0)

    finite = ca.logic_and(all_finite(w_in), all_finite(st_in))
    limit = settings.wrench_limit
    in_range = ca.logic_and(ca.mmax(ca.fabs(w_in)) <= limit, ca.mmax(ca.fabs(st_in)) <= limit)
    valid = ca.logic_and(finite, in_range)
    w = ca.if_else(valid, w_in, ca.DM.zeros(_N))
    st = ca.if_else(valid, st_in, ca.DM.zeros(_N))
    wm = ca.mtimes(E.T, w)
    if settings.use_bounds:
        lo = ca.fmin(ca.DM(np.asarray(settings.wrench_min)[index]) - wm, 0.0)
        hi = ca.fmax(ca.DM(np.asarray(settings.wrench_max)[index]) - wm, 0.0)
    else:
        lo = ca.DM.ones(n_out) * -np.inf
        hi = ca.DM.ones(n_out) * np.inf

    def kernel(xi: Any) -> Any:
        diff = ca.repmat(xi, 1, n) - XT
        return ca.mtimes(ca.diag(sf2), ca.exp(-0.5 * ca.mtimes(inv_ls2, diff * diff)))

    def point(d: Any) -> dict[str, Any]:
        xi = w + ca.mtimes(E, d)
        diff = ca.repmat(xi, 1, n) - XT
        k = kernel(xi)
        c = alpha * k
        mu = mean + ca.sum2(c)
        jac = -inv_ls2 * ca.mtimes(c, diff.T)
        r = mu + d
        cost = ca.sumsqr(r)
        f = cost + rho * ca.sumsqr(ca.mtimes(E.T, xi))
        f = ca.if_else(ca.fabs(f) < np.inf, f, np.inf)
        return {"d": d, "r": r, "jr": ca.mtimes(jac, E) + eye, "cost": cost, "f": f, "k": k}

    cur = point(ca.fmin(ca.fmax(ca.mtimes(E.T, st), lo), hi))
    damping = zero + settings.damping
    done = zero
    for _ in range(settings.max_iterations):
        g = ca.mtimes(cur["jr"].T, cur["r"]) + rho * (wm + cur["d"])
        outward = ca.logic_or(
            ca.logic_and(cur["d"] <= lo, g > 0), ca.logic_and(cur["d"] >= hi, g < 0)
        )
        projected = ca.if_else(outward, ca.DM.zeros(n_out), g)
        converged = ca.logic_not(ca.mmax(ca.fabs(projected)) > settings.gradient_tolerance)
        done = ca.logic_or(done, converged)
        active = ca.logic_not(done)
        hessian = ca.mtimes(cur["jr"].T, cur["jr"]) + (rho + damping) * eye
        step = ca.solve(hessian, -g)
        ok = all_finite(step)
        cand = point(ca.fmin(ca.fmax(cur["d"] + step, lo), hi))
        accept = ca.logic_and(ca.logic_and(active, ok), cand["f"] < cur["f"])
        cur = {key: ca.if_else(accept, cand[key], cur[key]) for key in cur}
        damping = ca.if_else(active, ca.if_else(accept, damping * 0.1, damping * 10.0), damping)

    accepted = cur["cost"] < settings.accept_cost
    at_zero = point(ca.DM.zeros(n_out))
    use_zero = ca.logic_and(ca.logic_not(accepted), at_zero["f"] <= cur["f"])
    dstar = ca.if_else(use_zero, ca.DM.zeros(n_out), cur["d"])
    k = ca.if_else(use_zero, at_zero["k"], cur["k"])  # the kernel vectors at W_des + dW*
    sigma = zero
    for j in range(n_out):
        v = ca.mtimes(inverses[j], k[j, :].T)
        var = data["prior"][j] - ca.sumsqr(v)
        sigma = ca.fmax(sigma, ca.sqrt(ca.fmax(var, 0.0)))
    z = kappa * (sigma - sigma_th)
    beta = ca.if_else(z >= 0, 1.0 / (1.0 + ca.exp(-z)), ca.exp(z) / (1.0 + ca.exp(z)))
    filtered = a * beta * ca.mtimes(E.T, st) + (1.0 - beta) * dstar
    delta_w = ca.mtimes(E, ca.fmin(ca.fmax(filtered, lo), hi))
    good = ca.logic_and(valid, all_finite(delta_w))
    delta_w = ca.if_else(good, delta_w, ca.DM.zeros(_N))
    return w_in + delta_w, delta_w
