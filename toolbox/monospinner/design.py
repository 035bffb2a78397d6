"""Evaluation of Monospinner designs for the design study (Part A, section 5.2).

A *design* is the electronics position ``(x, y)`` in the design frame D of
:mod:`omnispin.toolbox.monospinner.mass_model`. Its evaluation -- mechanical model (section 5.1),
hover solution (4.11)-(4.12), linearization (4.43), LQR (4.44), Kalman filter (4.49),
saturation probability (4.50)-(4.54) -- gives a flat *record* (:data:`RECORD_KEYS`); a design
without hover solution, an uncontrollable one or one whose Riccati equations fail is recorded
with its ``status`` and ``reason``, never raised.

Two paths compute the same records: :func:`evaluate_design`, one design through
:func:`~omnispin.toolbox.monospinner.analysis.analyze`,
:func:`~omnispin.toolbox.monospinner.control.design_controller` and
:func:`~omnispin.toolbox.monospinner.control.saturation_probability`; and
:func:`evaluate_saturation_batch`, many designs at once (mapped CasADi calls, stacked matrix
exponentials, a stacked PBH screen and the doubling solvers :func:`stacked_dare`,
:func:`stacked_dlyap`). ``docs/monospinner-design.md`` describes both; the tests compare them.
:data:`SATURATION_GRID` is the grid of Fig. 4.6 and :func:`saturation_task` one column of it
as a task of :func:`omnispin.toolbox.study_runner.run_tasks`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sl
from omnispin.solvers.hover import solve_hover_batch
from omnispin.symbolic.monospinner import PARAMETER_LAYOUT, linearization
from omnispin.toolbox.controllability import CLUSTER_TOL, pbh_test
from omnispin.toolbox.monospinner.analysis import analyze
from omnispin.toolbox.monospinner.control import (
    N_STATES,
    LQRCosts,
    NoiseModel,
    UncontrollableDesignError,
    design_controller,
    extended_matrices,
    filter_process_covariance,
    gaussian_saturation,
    measurement_matrix,
    saturation_probability,
    thrust_command_variance,
)
from omnispin.toolbox.monospinner.mass_model import MassModel, design_vehicle, parameter_vectors
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.study_runner import Task

__all__ = [
    "DOUBLING_MAX_ITER",
    "DOUBLING_RTOL",
    "PBH_SCREEN_RATIO",
    "QUICK_SATURATION_GRID",
    "RECORD_KEYS",
    "SATURATION_GRID",
    "STATUS_FAILED",
    "STATUS_NO_HOVER",
    "STATUS_OK",
    "STATUS_UNCONTROLLABLE",
    "DesignGrid",
    "DesignSettings",
    "evaluate_design",
    "evaluate_saturation_batch",
    "saturation_task",
    "saturation_tasks",
    "stacked_dare",
    "stacked_dlyap",
]

STATUS_OK = "ok"
STATUS_NO_HOVER = "no_hover"
STATUS_UNCONTROLLABLE = "uncontrollable"
STATUS_FAILED = "design_failed"

#: Keys of a design record (the columns of the study's table).
RECORD_KEYS: tuple[str, ...] = (
    "x", "y", "status", "reason", "mass", "r_P_x", "r_P_y",
    "I_xx", "I_yy", "I_zz", "I_xy",
    "omega_x", "omega_y", "omega_z", "f_bar", "max_thrust",
    "thrust_std", "saturation_probability", "saturation_probability_upper",
    "saturation_probability_lower", "log10_saturation_probability",
)  # fmt: skip

#: The PBH screen of the batch path accepts a design as controllable when every test matrix
#: keeps ``sigma_min`` above this fraction of ``sigma_max`` (far above the rank tolerance
#: :data:`omnispin.toolbox.controllability.RANK_RTOL`) with a margin for eigenvalue clustering.
PBH_SCREEN_RATIO = 1e-4


@dataclass(frozen=True)
class DesignGrid:
    """A square grid of electronics positions in the design frame D.

    Attributes
    ----------
    origin
        Position of the first design ``(x, y)`` [m].
    step
        Spacing of the designs [m].
    n
        Designs per axis (``n x n`` in all).

    Raises
    ------
    ParameterError
        If ``origin`` is not two finite numbers, ``step`` not finite and > 0 or ``n`` not an
        integer >= 1.

    Examples
    --------
    >>> xs, ys = QUICK_SATURATION_GRID.axes()
    >>> xs.size * ys.size, round(float(xs[1] - xs[0]), 6)
    (2500, 0.004)
    >>> DesignGrid(n=0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: grid.n: must be an integer >= 1 (got 0)
    """

    origin: tuple[float, float] = (-0.42, -0.12)
    step: float = 0.001
    n: int = 200

    def __post_init__(self) -> None:
        if np.size(self.origin) != 2 or not np.all(np.isfinite(self.origin)):
            raise ParameterError("grid.origin", f"must be two finite numbers (got {self.origin!r})")
        if not (np.isfinite(self.step) and self.step > 0.0):
            raise ParameterError("grid.step", f"must be finite and > 0 (got {self.step!r})")
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or self.n < 1:
            raise ParameterError("grid.n", f"must be an integer >= 1 (got {self.n!r})")

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Coordinates of the grid along x and y in D [m]."""
        i = np.arange(self.n)
        return self.origin[0] + self.step * i, self.origin[1] + self.step * i

    @property
    def size(self) -> int:
        """Number of designs."""
        return self.n * self.n


#: The saturation-probability map of Fig. 4.6: 200 x 200 designs 1 mm apart.
SATURATION_GRID = DesignGrid()
#: Its ``--quick`` version: 50 x 50 designs 4 mm apart over the same region.
QUICK_SATURATION_GRID = DesignGrid(step=0.004, n=50)


@dataclass(frozen=True)
class DesignSettings:
    """Everything besides the electronics position that defines a design's evaluation.

    The base vehicle (drag, rotor, motor, maximum thrust) is the reference vehicle unless
    another is passed to the evaluation functions.

    Examples
    --------
    Heavier electronics (60 g instead of 45 g) make the evaluated design 15 g heavier; the
    summary form is a plain nested dict:

    >>> heavier = DesignSettings(mass_model=MassModel(electronics_mass=0.06))
    >>> sorted(heavier.to_dict()), heavier.to_dict()["mass_model"]["electronics_mass"]
    (['costs', 'mass_model', 'noise'], 0.06)
    >>> mass = evaluate_design(-0.32, -0.03, heavier)["mass"]
    >>> round(mass - evaluate_design(-0.32, -0.03)["mass"], 6)
    0.015
    """

    mass_model: MassModel = field(default_factory=MassModel)
    costs: LQRCosts = field(default_factory=LQRCosts)
    noise: NoiseModel = field(default_factory=NoiseModel)

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form for the study's summary."""
        return asdict(self)


def _record(x: float, y: float, p: np.ndarray, max_thrust: float) -> dict[str, Any]:
    """A record with the geometry filled in and every result empty."""
    rec: dict[str, Any] = dict.fromkeys(RECORD_KEYS)
    rec.update(x=float(x), y=float(y), max_thrust=float(max_thrust))
    for name in ("mass", "r_P_x", "r_P_y", "I_xx", "I_yy", "I_zz", "I_xy"):
        rec[name] = float(p[PARAMETER_LAYOUT.index(name)])
    return rec


def _set_hover(rec: dict[str, Any], omega: np.ndarray, f_bar: float) -> None:
    omega_x, omega_y, omega_z = (float(w) for w in omega)
    rec.update(omega_x=omega_x, omega_y=omega_y, omega_z=omega_z, f_bar=float(f_bar))


def _set_saturation(rec: dict[str, Any], variance: float) -> None:
    std = float(np.sqrt(variance))
    upper, lower, log10_total = gaussian_saturation(rec["f_bar"], std, rec["max_thrust"])
    rec.update(
        status=STATUS_OK,
        reason="ok",
        thrust_std=std,
        saturation_probability=float(upper + lower),
        saturation_probability_upper=float(upper),
        saturation_probability_lower=float(lower),
        log10_saturation_probability=float(log10_total),
    )


def _base(base: MonospinnerParams | None) -> MonospinnerParams:
    base = MonospinnerParams.reference() if base is None else base
    if base.max_thrust is None:
        raise ValueError("the base vehicle of a design study needs a maximum thrust")
    return base


def evaluate_design(
    x: float,
    y: float,
    settings: DesignSettings = DesignSettings(),  # noqa: B008 (frozen dataclass)
    base: MonospinnerParams | None = None,
) -> dict[str, Any]:
    """Evaluate one design on the reference path (see the module docstring).

    Parameters
    ----------
    x, y
        Electronics position in the design frame D [m].
    settings
        Mass model, LQR costs and noise model.
    base
        Vehicle providing drag, rotor, motor and maximum thrust (default: the reference).

    Returns
    -------
    dict
        A record with the keys :data:`RECORD_KEYS`.

    Examples
    --------
    The thesis's chosen design (section 5.2) weighs 0.173 kg and saturates with a probability
    of about 1e-16 per step, the sum of both tails; with the electronics at ``(-0.24, 0) m``
    the motor cannot hold the vehicle up, which is recorded, not raised:

    >>> rec = evaluate_design(-0.32, -0.03)
    >>> rec["status"], round(rec["mass"], 3), round(rec["log10_saturation_probability"], 2)
    ('ok', 0.173, -16.06)
    >>> upper, lower = rec["saturation_probability_upper"], rec["saturation_probability_lower"]
    >>> rec["saturation_probability"] == upper + lower, list(rec) == list(RECORD_KEYS)
    (True, True)
    >>> rec = evaluate_design(-0.24, 0.0)
    >>> rec["status"], rec["reason"], rec["thrust_std"]
    ('no_hover', 'every physical root needs more than the maximum thrust 2.8267 N', None)
    """
    base = _base(base)
    vehicle = design_vehicle((x, y), settings.mass_model, base)
    rec = _record(x, y, vehicle.vector(), base.max_thrust)
    analysis = analyze(vehicle)
    if analysis.linearization is None:
        rec.update(status=STATUS_NO_HOVER, reason=analysis.hover.reason)
        return rec
    _set_hover(rec, analysis.hover.omega_body, analysis.linearization.f_bar)
    try:
        design = design_controller(vehicle, settings.costs, settings.noise, analysis)
        sat = saturation_probability(design)
    except UncontrollableDesignError as exc:
        rec.update(status=STATUS_UNCONTROLLABLE, reason=str(exc))
        return rec
    except (ValueError, np.linalg.LinAlgError) as exc:
        rec.update(status=STATUS_FAILED, reason=f"controller design failed: {exc}")
        return rec
    _set_saturation(rec, sat.variance)
    return rec


def _pbh_screen(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Stacked PBH screen: True where :func:`pbh_test` certainly finds ``(A, B)`` controllable.

    ``pbh_test`` evaluates ``[mu I - A, B]`` at the eigenvalues (evaluated here too) and at
    the means of clusters of eigenvalues, possibly snapped to the real axis. A cluster mean
    lies within the cluster's spread of each member (members are at most
    ``n * CLUSTER_TOL * max(1, |lambda|)`` apart), and the snap moves it by at most
    ``CLUSTER_TOL * max(1, |lambda|)``. Singular values move by at most ``|mu - lambda|``, so
    ``sigma_min(lambda) - 2 spread - CLUSTER_TOL max(1, |lambda|) > PBH_SCREEN_RATIO
    sigma_max`` at every eigenvalue guarantees full rank wherever ``pbh_test`` looks.
    """
    n_designs, n, _ = A.shape
    lam = np.linalg.eigvals(A)  # (N, n)
    test = np.concatenate(
        [
            lam[:, :, None, None] * np.eye(n) - A[:, None, :, :],
            np.broadcast_to(B[:, None, :, :], (n_designs, n, n, B.shape[2])).astype(complex),
        ],
        axis=3,
    )
    sigma = np.linalg.svd(test, compute_uv=False)  # (N, n, n)
    scale = np.maximum(1.0, np.abs(lam))
    dist = np.abs(lam[:, :, None] - lam[:, None, :])
    spread = np.max(np.where(dist <= n * CLUSTER_TOL * scale[:, :, None], dist, 0.0), axis=2)
    margin = sigma[..., -1] - 2.0 * spread - CLUSTER_TOL * scale
    return np.all(margin > PBH_SCREEN_RATIO * sigma[..., 0], axis=1)


def evaluate_saturation_batch(
    points: np.ndarray,
    settings: DesignSettings = DesignSettings(),  # noqa: B008 (frozen dataclass)
    base: MonospinnerParams | None = None,
) -> list[dict[str, Any]]:
    """Evaluate many designs on the fast path (see the module docstring).

    Parameters
    ----------
    points
        Electronics positions (N, 2) in D [m].
    settings, base
        As for :func:`evaluate_design`.

    Returns
    -------
    list of dict
        One record per design, in the order of ``points``.

    Examples
    --------
    The thesis's chosen design, one that cannot hover and a third one in one call; each record
    is the one :func:`evaluate_design` gives for that design:

    >>> import numpy as np
    >>> points = [(-0.32, -0.03), (-0.24, 0.0), (-0.30, -0.02)]
    >>> records = evaluate_saturation_batch(points)
    >>> [rec["status"] for rec in records]
    ['ok', 'no_hover', 'ok']
    >>> round(records[0]["log10_saturation_probability"], 2), records[1]["reason"]
    (-16.06, 'every physical root needs more than the maximum thrust 2.8267 N')
    >>> def same(a, b):
    ...     return all(np.isclose(a[k], b[k], rtol=1e-6, atol=0) if isinstance(a[k], float)
    ...                else a[k] == b[k] for k in RECORD_KEYS)
    >>> all(same(rec, evaluate_design(*point)) for rec, point in zip(records, points))
    True
    """
    base = _base(base)
    points = np.atleast_2d(np.asarray(points, dtype=float))
    P = parameter_vectors(points, settings.mass_model, base)
    records = [_record(x, y, pk, base.max_thrust) for (x, y), pk in zip(points, P, strict=True)]
    roots, reasons = solve_hover_batch(P, base.drag_law, base.max_thrust)
    hover = [k for k, r in enumerate(roots) if r is not None]
    for k, reason in enumerate(reasons):
        if roots[k] is None:
            records[k].update(status=STATUS_NO_HOVER, reason=reason)
    if not hover:
        return records
    omega = np.array([roots[k] for k in hover])
    out = linearization(base.drag_law).map(len(hover))(p=P[hover].T, omega_bar_B=omega.T)
    n = N_STATES
    f_bar = np.asarray(out["f_bar"]).ravel()
    A_c = np.asarray(out["A_c"]).reshape(n, len(hover), n).transpose(1, 0, 2)
    B_c = np.asarray(out["B_c"]).T[:, :, None]
    for j, k in enumerate(hover):
        _set_hover(records[k], omega[j], f_bar[j])

    dt = settings.noise.dt
    M = np.zeros((len(hover), n + 1, n + 1))
    M[:, :n, :n], M[:, :n, n:] = A_c * dt, B_c * dt
    E = sl.expm(M)
    A_d, B_d = np.ascontiguousarray(E[:, :n, :n]), np.ascontiguousarray(E[:, :n, n:])

    controllable = _pbh_screen(A_c, B_c)
    Q, R = settings.costs.Q() * dt, settings.costs.R() * dt
    todo = []
    for j, k in enumerate(hover):
        if not controllable[j]:
            pbh = pbh_test(A_c[j], B_c[j])
            if not pbh.controllable:
                records[k].update(
                    status=STATUS_UNCONTROLLABLE, reason=str(UncontrollableDesignError(pbh))
                )
                continue
        todo.append(j)
    if not todo:
        return records
    variance, solved = _stacked_thrust_variance(A_d[todo], B_d[todo], Q, R, settings.noise)
    for i, j in enumerate(todo):
        k = hover[j]
        if not solved[i]:  # doubling did not converge: one design at a time, with SciPy
            try:
                variance[i] = _thrust_variance(A_d[j], B_d[j], Q, R, settings.noise)
            except (ValueError, np.linalg.LinAlgError) as exc:
                records[k].update(status=STATUS_FAILED, reason=f"controller design failed: {exc}")
                continue
        _set_saturation(records[k], float(variance[i]))
    return records


#: Iteration limit and relative tolerance of the doubling algorithms.
DOUBLING_MAX_ITER = 60
DOUBLING_RTOL = 1e-14


def stacked_dare(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Stabilizing solutions of many discrete algebraic Riccati equations at once.

    ``X = A^T X A - A^T X B (R + B^T X B)^-1 B^T X A + Q`` for stacked ``A`` (N, n, n) and
    ``B`` (N, n, m), with ``Q`` (n, n) or (N, n, n) and ``R`` (m, m), by the
    structure-preserving doubling algorithm (SDA)::

        W_k = I + G_k H_k,   A_{k+1} = A_k W_k^-1 A_k,
        G_{k+1} = G_k + A_k W_k^-1 G_k A_k^T,   H_{k+1} = H_k + A_k^T H_k W_k^-1 A_k,

    from ``A_0 = A``, ``G_0 = B R^-1 B^T``, ``H_0 = Q``; ``H_k -> X`` quadratically. SciPy's
    and python-control's solvers take one equation per call (about 1 ms each here, the
    dominant cost of a 40,000-design grid); the doubling iteration is written here because it
    vectorises over designs with NumPy's stacked linear algebra. The tests compare it with
    :func:`scipy.linalg.solve_discrete_are`.

    Returns
    -------
    X : ndarray
        (N, n, n) solutions.
    converged : ndarray of bool
        (N,) whether the relative change fell below :data:`DOUBLING_RTOL`.

    Examples
    --------
    The discrete LQR (4.44) of the reference vehicle and of the thesis's chosen design in one
    call: each slice is SciPy's solution, and its gain is the design's ``K_d``:

    >>> import numpy as np
    >>> from scipy.linalg import solve_discrete_are
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.mass_model import design_vehicle
    >>> vehicles = [MonospinnerParams.reference(), design_vehicle((-0.32, -0.03))]
    >>> designs = [design_controller(vehicle) for vehicle in vehicles]
    >>> A, B = np.stack([d.A_d for d in designs]), np.stack([d.B_d for d in designs])
    >>> dt = designs[0].dt
    >>> Q, R = LQRCosts().Q() * dt, LQRCosts().R() * dt
    >>> X, converged = stacked_dare(A, B, Q, R)
    >>> X.shape, converged.tolist()
    ((2, 12, 12), [True, True])
    >>> [bool(np.allclose(X[k], solve_discrete_are(A[k], B[k], Q, R))) for k in range(2)]
    [True, True]
    >>> B_t = np.swapaxes(B, 1, 2)
    >>> K_d = np.linalg.solve(R + B_t @ X @ B, B_t @ X @ A)
    >>> [bool(np.allclose(K_d[k], d.K_d)) for k, d in enumerate(designs)]
    [True, True]
    """
    n = A.shape[-1]
    G = B @ np.linalg.solve(R, np.swapaxes(B, -1, -2))
    H = np.broadcast_to(Q, A.shape).copy()
    A_k = A.copy()
    converged = np.zeros(A.shape[0], dtype=bool)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging design: not converged
        for _ in range(DOUBLING_MAX_ITER):
            W = np.eye(n) + G @ H
            WA = np.linalg.solve(W, A_k)
            A_t = np.swapaxes(A_k, -1, -2)
            H_next = H + A_t @ H @ WA
            G = G + A_k @ np.linalg.solve(W, G) @ A_t
            A_k = A_k @ WA
            change = np.max(np.abs(H_next - H), axis=(1, 2))
            H = H_next
            converged = change <= DOUBLING_RTOL * np.max(np.abs(H), axis=(1, 2))
            if converged.all():
                break
    return 0.5 * (H + np.swapaxes(H, -1, -2)), converged & np.all(np.isfinite(H), axis=(1, 2))


def stacked_dlyap(A: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solutions of many discrete Lyapunov equations ``X = A X A^T + W`` by squaring.

    ``X = sum_k A^k W (A^k)^T`` summed by doubling (``X <- X + A X A^T``, ``A <- A A``),
    which converges exactly when ``A`` is asymptotically stable; the same reason as
    :func:`stacked_dare` for writing it here. Returns ``X`` and whether each converged.

    Examples
    --------
    ``A = I / 2`` gives ``X = sum_k 4^-k W = 4 W / 3``; ``A = 1.1 I`` has no solution and is
    reported as not converged:

    >>> import numpy as np
    >>> A = np.stack([0.5 * np.eye(2), 1.1 * np.eye(2)])
    >>> X, converged = stacked_dlyap(A, np.stack([np.eye(2), np.eye(2)]))
    >>> X[0].round(12).tolist(), converged.tolist()
    ([[1.333333333333, 0.0], [0.0, 1.333333333333]], [True, False])

    On the closed loops ``A_d - B_d K_d`` of the reference vehicle and the thesis's chosen
    design, each slice is SciPy's solution:

    >>> from scipy.linalg import solve_discrete_lyapunov
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.mass_model import design_vehicle
    >>> vehicles = [MonospinnerParams.reference(), design_vehicle((-0.32, -0.03))]
    >>> designs = [design_controller(vehicle) for vehicle in vehicles]
    >>> A = np.stack([d.A_d - d.B_d @ d.K_d for d in designs])
    >>> W = np.stack([d.B_d @ d.B_d.T for d in designs])
    >>> X, converged = stacked_dlyap(A, W)
    >>> converged.tolist(), [bool(np.allclose(X[k], solve_discrete_lyapunov(A[k], W[k])))
    ...                      for k in range(2)]
    ([True, True], [True, True])
    """
    X = W.copy()
    A_k = A.copy()
    converged = np.zeros(A.shape[0], dtype=bool)
    with np.errstate(over="ignore", invalid="ignore"):  # unstable designs overflow: not converged
        for _ in range(DOUBLING_MAX_ITER):
            step = A_k @ X @ np.swapaxes(A_k, -1, -2)
            X = X + step
            A_k = A_k @ A_k
            converged = np.max(np.abs(step), axis=(1, 2)) <= DOUBLING_RTOL * np.max(
                np.abs(X), axis=(1, 2)
            )
            if converged.all():
                break
    return 0.5 * (X + np.swapaxes(X, -1, -2)), converged & np.all(np.isfinite(X), axis=(1, 2))


def _stacked_thrust_variance(
    A_d: np.ndarray, B_d: np.ndarray, Q: np.ndarray, R: np.ndarray, noise: NoiseModel
) -> tuple[np.ndarray, np.ndarray]:
    """``P_u_true`` of (4.54b) for many designs: LQR, filter and extended loop, all stacked.

    The same equations as :func:`_thrust_variance`, with :func:`stacked_dare` and
    :func:`stacked_dlyap` in place of the one-design solvers. Returns the variances and
    whether every iteration converged for each design.
    """
    C = measurement_matrix()
    B_t = np.swapaxes(B_d, -1, -2)
    X, ok_lqr = stacked_dare(A_d, B_d, Q, R)
    K_d = np.linalg.solve(R + B_t @ X @ B_d, B_t @ X @ A_d)
    R_meas = noise.measurement_covariance()
    C_t = np.broadcast_to(C.T, (A_d.shape[0], *C.T.shape))
    P, ok_filter = stacked_dare(
        np.swapaxes(A_d, -1, -2), C_t, filter_process_covariance(B_d, noise), R_meas
    )
    K_f = np.swapaxes(np.linalg.solve(C @ P @ C.T + R_meas, C @ P), -1, -2)
    ext = extended_matrices(A_d, B_d, K_d, K_f, noise)
    P_x, ok_lyap = stacked_dlyap(ext.A, ext.B @ ext.P_w @ np.swapaxes(ext.B, -1, -2))
    C_x = ext.C
    variance = (C_x @ P_x @ np.swapaxes(C_x, -1, -2))[:, 0, 0] + (ext.D @ ext.P_w @ ext.D.T).item()
    return variance, ok_lqr & ok_filter & ok_lyap


def _thrust_variance(
    A_d: np.ndarray, B_d: np.ndarray, Q: np.ndarray, R: np.ndarray, noise: NoiseModel
) -> float:
    """``P_u_true`` of (4.54b) for the discrete LQR and the steady-state filter of one design.

    The same equations as :func:`omnispin.toolbox.monospinner.control.design_controller` and
    :func:`omnispin.toolbox.monospinner.control.saturation_probability`, with SciPy's Riccati
    solvers
    called directly (no python-control wrappers, no PBH test: the screen did it).
    """
    C = measurement_matrix()
    X = sl.solve_discrete_are(A_d, B_d, Q, R, balanced=False)
    K_d = np.linalg.solve(R + B_d.T @ X @ B_d, B_d.T @ X @ A_d)
    R_meas = noise.measurement_covariance()
    P = sl.solve_discrete_are(
        A_d.T, C.T, filter_process_covariance(B_d, noise), R_meas, balanced=False
    )
    K_f = np.linalg.solve(C @ P @ C.T + R_meas, C @ P).T
    variance, _ = thrust_command_variance(extended_matrices(A_d, B_d, K_d, K_f, noise))
    return variance


def saturation_task(payload: dict[str, Any], seed: np.random.SeedSequence) -> list[dict]:
    """One column of a saturation grid, a task of :func:`omnispin.toolbox.study_runner.run_tasks`.

    ``payload`` holds ``x`` (the column), ``ys`` and ``settings``; there is no randomness, so
    ``seed`` is unused.

    Examples
    --------
    Two designs of the column ``x = -0.32 m``, on the batch path; the thesis's chosen one
    agrees with :func:`evaluate_design`:

    >>> import numpy as np
    >>> payload = {"x": -0.32, "ys": [-0.03, 0.0], "settings": DesignSettings()}
    >>> records = saturation_task(payload, np.random.SeedSequence(0))
    >>> [(rec["x"], rec["y"], rec["status"]) for rec in records]
    [(-0.32, -0.03, 'ok'), (-0.32, 0.0, 'ok')]
    >>> one = evaluate_design(-0.32, -0.03)
    >>> key = "log10_saturation_probability"
    >>> bool(np.isclose(records[0][key], one[key])), round(records[0][key], 2)
    (True, -16.06)
    """
    ys = np.asarray(payload["ys"])
    points = np.column_stack([np.full(ys.size, payload["x"]), ys])
    return evaluate_saturation_batch(points, payload["settings"])


def saturation_tasks(grid: DesignGrid, settings: DesignSettings) -> list[Task]:
    """The tasks of :func:`saturation_task`, one per column of ``grid``.

    Examples
    --------
    The ``--quick`` grid: 50 columns 4 mm apart, each with the grid's 50 values of ``y``:

    >>> tasks = saturation_tasks(QUICK_SATURATION_GRID, DesignSettings())
    >>> len(tasks), tasks[0].id, tasks[-1].id
    (50, 'sat-x-0.42000', 'sat-x-0.22400')
    >>> sorted(tasks[0].payload), len(tasks[0].payload["ys"]), tasks[1].payload["x"]
    (['settings', 'x', 'ys'], 50, -0.416)
    """
    xs, ys = grid.axes()
    return [
        Task(f"sat-x{x:+.5f}", {"x": float(x), "ys": ys.tolist(), "settings": settings})
        for x in xs
    ]
