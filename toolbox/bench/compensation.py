"""Benchmark of the GP compensation solver: the generated C against the thesis's stack.

``omnispin bench compensation`` (see ``docs/compensation.md`` and ``docs/cli.md``):

* a torque mismatch model like the thesis's: three GPs (M_x, M_y, M_z) with 100 k-medoid
  points each on the 6-D wrench command, hyperparameters by maximum likelihood with GPy, fitted
  to the feedforward wrench commands of the pitching and figure-8 trajectories with sinusoidal
  excitation (a stand-in for training flights) and a known synthetic mismatch
  (:func:`synthetic_mismatch`: a constant offset plus a tilt-dependent term);
* the command sequence: the pitching manoeuvre (0 -> 60 -> 0 degrees, 1 rad/s^2) at 250 Hz with
  a small excitation, repeated to at least 100,000 control steps, warm-started step to step;
* the generated C solver (:mod:`omnispin.solvers.compensation_codegen`, default settings),
  each call timed inside C;
* the baseline, the thesis's stack re-implemented and timed in the same run: GPy's predictions
  and predictive gradients of the same three GPs, (5.18) minimised by SciPy's L-BFGS-B
  warm-started at the previous solution, GPy's predictive variance at the solution, the
  acceptance rule and the filter, each call's time the minimum over 3 identical replays (2 in
  quick mode), as the C's is over its runs;
* how the C time grows with ``N`` (50 to 1000 points, local and exact variance), and what a
  sparse GP changes: its cost is a kernel sum over ``M`` inducing points (the C time at
  ``N = M``), and its accuracy is compared with the thesis's subset of data (a full GP on ``M``
  k-medoids) at equal ``M``.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any

import GPy
import numpy as np
import scipy.optimize
from omnispin.solvers.compensation import CompensatorSettings, sigmoid
from omnispin.solvers.compensation_codegen import CompiledCompensation
from omnispin.symbolic.gp import GPModel, posterior_mean_jacobian, posterior_variance
from omnispin.symbolic.omav import WRENCH
from omnispin.toolbox.learning import fit_mismatch_gp, gpy_regression, subsample_kmedoids
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.trajectories import trajectory
from threadpoolctl import threadpool_limits

__all__ = [
    "TARGET_MEDIAN_US",
    "TARGET_P999_US",
    "TARGET_SPEEDUP",
    "bench_compensation",
    "feedforward_wrench",
    "synthetic_mismatch",
    "thesis_baseline",
]

#: Issue targets.
TARGET_SPEEDUP = 1000.0
TARGET_MEDIAN_US = 10.0
TARGET_P999_US = 30.0

RATE_HZ = 250.0

#: Where the benchmark saves its fitted model (for ``omnispin omav compensation-codegen --model``).
MODEL_FILE = Path("omnispin-out") / "bench-compensation" / "model.npz"


def feedforward_wrench(
    name: str,
    params: OmavParams | None = None,
    *,
    rate_hz: float = RATE_HZ,
    excitation: float = 0.0,
    repeats: int = 1,
    seed: int = 0,
) -> np.ndarray:
    """Wrench commands that fly a reference trajectory exactly, plus sinusoidal excitation.

    ``F^B = m R_D^T (a + g e_z)`` and ``M^B = I omega_dot + omega x I omega`` along the
    trajectory ``name``
    (:meth:`omnispin.toolbox.omav.trajectories.Trajectory.feedforward_wrench`), sampled at
    ``rate_hz`` and repeated ``repeats`` times; ``excitation`` scales sinusoids on all six
    components (``excitation * 2 N`` on the forces, ``excitation * 0.2 N m`` on the torques,
    random incommensurate frequencies 0.2-2 Hz), the stand-in for the excitation the thesis
    adds to the reference when it collects training data (section 6.1).

    Returns
    -------
    numpy.ndarray
        ``(K, 6)`` wrench commands ``(F_x, F_y, F_z, M_x, M_y, M_z)`` [N, N m].
    """
    params = params if params is not None else OmavParams.reference()
    traj = trajectory(name)
    t = np.arange(int(round(traj.duration_s * rate_hz))) / rate_hz
    wrench = traj.feedforward_wrench(params, t)
    wrench = np.tile(wrench, (repeats, 1))
    if excitation > 0.0:
        rng = np.random.default_rng(seed)
        time_s = np.arange(wrench.shape[0])[:, None] / rate_hz
        frequency = rng.uniform(0.2, 2.0, size=(3, 6))
        phase = rng.uniform(0.0, 2 * np.pi, size=(3, 6))
        scale = excitation * np.array([2.0, 2.0, 2.0, 0.2, 0.2, 0.2])
        wave = np.sin(2 * np.pi * frequency[:, None, :] * time_s[None] + phase[:, None, :])
        wrench += scale * wave.sum(axis=0) / 3.0
    return wrench


def synthetic_mismatch(wrench_cmd: np.ndarray) -> np.ndarray:
    """A known torque mismatch ``g(W_cmd)``: constant offset plus a tilt-dependent term.

    With ``u = F / |F|`` the direction of the commanded force in the body frame (the tilt
    of the thrust),
    ``g_Mx = 0.15 + 0.12 u_y``, ``g_My = -0.18 + 0.10 u_x``, ``g_Mz = 0.45 + 0.10 (u_x^2 +
    u_y^2)`` [N m], forces exact: mostly a constant offset with z the largest, as the thesis
    measured (Table 5.1: mean |M_cmd - M_meas| 0.21, 0.23, 0.50 N m).

    Returns
    -------
    numpy.ndarray
        ``(n, 6)`` mismatch ``W - W_cmd``.

    Examples
    --------
    In hover the force points along body z (``u = e_z``): the mismatch is the offset alone.
    A force tilted towards x (``u = (0.6, 0, 0.8)``) and one along -y (``u = -e_y``) add
    their tilt terms; the forces are never affected:

    >>> synthetic_mismatch([0.0, 0.0, 39.24, 0.0, 0.0, 0.0]).tolist()
    [[0.0, 0.0, 0.0, 0.15, -0.18, 0.45]]
    >>> tilted = [[3.0, 0.0, 4.0, 0.0, 0.0, 0.0], [0.0, -39.24, 0.0, 1.0, 2.0, 3.0]]
    >>> synthetic_mismatch(tilted).round(6).tolist()
    [[0.0, 0.0, 0.0, 0.15, -0.12, 0.486], [0.0, 0.0, 0.0, 0.03, -0.18, 0.55]]
    """
    w = np.atleast_2d(wrench_cmd)
    force = w[:, WRENCH["F"]]
    u_x, u_y, _ = (force / np.linalg.norm(force, axis=1, keepdims=True)).T
    g = np.zeros_like(w)
    g[:, WRENCH["M"]] = np.column_stack([
        0.15 + 0.12 * u_y, -0.18 + 0.10 * u_x, 0.45 + 0.10 * (u_x**2 + u_y**2)
    ])
    return g


def _training_data(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    commands = np.vstack([
        feedforward_wrench("pitch", excitation=1.0, repeats=2, seed=seed),
        feedforward_wrench("figure8", excitation=1.0, seed=seed + 1),
    ])
    rng = np.random.default_rng(seed)
    targets = synthetic_mismatch(commands) + 0.02 * rng.normal(size=commands.shape)
    return commands, targets


class thesis_baseline:  # noqa: N801  (a callable named after what it reproduces)
    """The thesis's compensation stack: GPy predictions and gradients, L-BFGS, warm start.

    One call solves (5.18) with SciPy's L-BFGS-B from the previous solution, evaluating the
    three GPy models' ``predict`` and ``predictive_gradients`` per objective evaluation,
    applies the acceptance rule (another evaluation at ``dW = 0`` when needed) and the filter
    with GPy's predictive variance at the solution.

    Examples
    --------
    A model of a constant torque offset of 0.3 N m about x (as in
    :func:`~omnispin.solvers.compensation.compensation_step`): the baseline compensates it by
    -0.3 N m, as the toolbox's solver does, to 1e-5 N m; its next call starts from there:

    >>> import numpy as np
    >>> from omnispin.solvers.compensation import CompensatorSettings, compensation_step
    >>> X = np.random.default_rng(0).normal(size=(30, 6))
    >>> model = GPModel.from_data(X, np.full((30, 1), 0.3), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 3.0), signal_variance=[0.01],
    ...                           noise_variance=[1e-4], mean=[0.3])
    >>> settings = CompensatorSettings()
    >>> baseline = thesis_baseline(model, settings)
    >>> delta_w = baseline(np.zeros(6))
    >>> (delta_w.round(4) + 0.0).tolist()
    [0.0, 0.0, 0.0, -0.3, 0.0, 0.0]
    >>> step = compensation_step(model, settings, np.zeros(6), np.zeros(6))
    >>> bool(np.allclose(delta_w, step.delta_w, rtol=0, atol=1e-5))
    True
    >>> bool(np.array_equal(baseline.delta_w, delta_w))  # the warm start of the next call
    True
    """

    def __init__(self, model: GPModel, settings: CompensatorSettings) -> None:
        self.model = model
        self.settings = settings
        self.index = np.asarray(model.output_index)
        self.gps = []
        for out in range(model.n_outputs):
            gp = gpy_regression(
                np.asarray(model.X),
                np.zeros(model.n_points),
                lengthscale=np.asarray(model.lengthscale[out]),
                signal_variance=float(model.signal_variance[out]),
                noise_variance=float(model.noise_variance[out]),
            )
            # the same posterior as the model file: targets whose weights are alpha
            y = model.cholesky[out] @ (model.cholesky[out].T @ model.alpha[out])
            gp.set_Y(y[:, None])
            self.gps.append(gp)
        self.delta_w = np.zeros(6)

    def _cost(self, wdes: np.ndarray, d: np.ndarray) -> tuple[float, np.ndarray]:
        xi = wdes.copy()
        xi[self.index] += d
        r = np.empty(self.index.size)
        jac = np.empty((self.index.size, self.index.size))
        for out, gp in enumerate(self.gps):
            mu, _ = gp.predict(xi[None, :])
            dmu, _ = gp.predictive_gradients(xi[None, :])
            r[out] = mu[0, 0] + self.model.mean[out] + d[out]
            jac[out] = dmu[0, self.index, 0]
        jac += np.eye(self.index.size)
        return float(r @ r), 2.0 * jac.T @ r

    def __call__(self, wrench_des: np.ndarray) -> np.ndarray:
        """The filtered compensation ``dW`` for one desired wrench."""
        s = self.settings
        start = self.delta_w[self.index]
        result = scipy.optimize.minimize(
            lambda d: self._cost(wrench_des, d), start, jac=True, method="L-BFGS-B",
            options={"maxiter": 50},
        )
        d, cost = result.x, float(result.fun)
        if cost >= s.accept_cost:
            zero_cost, _ = self._cost(wrench_des, np.zeros_like(d))
            if zero_cost <= cost:
                d = np.zeros_like(d)
        xi = wrench_des.copy()
        xi[self.index] += d
        sigma = max(
            float(np.sqrt(gp.predict(xi[None, :], include_likelihood=True)[1][0, 0]))
            for gp in self.gps
        )
        beta = sigmoid(s.sigmoid_slope * (sigma - s.sigma_threshold))
        delta_w = np.zeros(6)
        delta_w[self.index] = s.filter_gain * beta * self.delta_w[self.index] + (1 - beta) * d
        self.delta_w = delta_w
        return delta_w


def _percentiles(seconds: np.ndarray) -> dict[str, float]:
    us = seconds * 1e6
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "p999_us": float(np.percentile(us, 99.9)),
        "max_us": float(np.max(us)),
    }


def _timed(compiled: CompiledCompensation, settings: CompensatorSettings, sequence: np.ndarray,
           repeats: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-call seconds: the minimum over ``repeats`` identical runs, and the first run's.

    Every run starts from the reset state, so call ``k`` does the same work in each run; the
    minimum removes what the operating system adds (preemption by other processes, a 4 ms
    time slice on a shared machine) and keeps each call's own cost.
    """
    runs = [compiled.time_sequence(settings, sequence) for _ in range(repeats)]
    seconds = np.min([r[0] for r in runs], axis=0)
    return seconds, runs[0][1], runs[0][0]


def _conditioned(model: GPModel, commands: np.ndarray, targets: np.ndarray, n: int) -> GPModel:
    """The model's hyperparameters conditioned on ``n`` k-medoid points of the data."""
    idx = subsample_kmedoids(commands, n, max_candidates=max(2000, n))
    return GPModel.from_data(
        commands[idx],
        targets[idx][:, model.output_index],
        output_index=model.output_index,
        lengthscale=model.lengthscale,
        signal_variance=model.signal_variance,
        noise_variance=model.noise_variance,
        mean=model.mean,
    )


def _sparse_comparison(commands: np.ndarray, targets: np.ndarray, sizes: tuple[int, ...],
                       validation: np.ndarray) -> dict[str, Any]:
    """Validation RMSE of subset-of-data GPs and of sparse (DTC) GPs with M inducing points."""
    truth = synthetic_mismatch(validation)[:, WRENCH["M"]]
    pool = subsample_kmedoids(commands, 2000, max_candidates=4000)
    X, Z = commands[pool], targets[pool][:, WRENCH["M"]]
    subset_rmse, sparse_rmse = [], []
    for m in sizes:
        subset = fit_mismatch_gp(commands, targets, n_points=m, restarts=2)
        subset_rmse.append(np.sqrt(np.mean((subset.predict(validation)[0] - truth) ** 2, 0)))
        inducing = X[subsample_kmedoids(X, m)]
        errors = []
        # one BLAS thread, as in fit_mismatch_gp: the fit must not depend on the thread count
        with warnings.catch_warnings(), threadpool_limits(1):
            warnings.simplefilter("ignore")
            for out in range(3):
                centred = Z[:, out] - Z[:, out].mean()
                kernel = GPy.kern.RBF(6, ARD=True, lengthscale=X.std(0),
                                      variance=max(float(np.var(centred)), 1e-6))
                sparse = GPy.models.SparseGPRegression(X, centred[:, None], kernel,
                                                       Z=inducing.copy())
                sparse.likelihood.variance = 0.1 * max(float(np.var(centred)), 1e-6)
                sparse.likelihood.variance.constrain_bounded(1e-6, 10.0, warning=False)
                sparse.optimize(max_iters=300, messages=False)
                mean = sparse.predict(validation)[0][:, 0] + Z[:, out].mean()
                errors.append(np.sqrt(np.mean((mean - truth[:, out]) ** 2)))
        sparse_rmse.append(np.array(errors))
    return {
        "sizes": list(sizes),
        "subset_of_data_rmse": [r.tolist() for r in subset_rmse],
        "sparse_dtc_rmse": [r.tolist() for r in sparse_rmse],
        "zero_model_rmse": np.sqrt(np.mean(truth**2, 0)).tolist(),
        "training_points": int(X.shape[0]),
    }


def bench_compensation(quick: bool = False) -> dict[str, Any]:
    """Time the generated C compensator and the thesis's stack on the same sequence.

    Parameters
    ----------
    quick
        20,000 C calls, 60 baseline calls, N in (50, 100, 200) and no sparse comparison,
        instead of 100,000+ calls, 300 baseline calls, N from 50 to 1000 and the sparse GP.

    Returns
    -------
    dict
        ``median_us``, ``p99_us``, ``p999_us``, ``max_us`` of the C solver per control step
        (each call's time the minimum over 5 identical runs, 3 in quick mode; the first run's
        raw percentiles are ``raw_median_us`` ... ``raw_max_us``),
        ``baseline_median_us`` of the thesis's stack (each call the minimum over 3 replays, 2
        in quick mode), ``speedup`` (ratio of the medians),
        ``n_points``, ``n_gps``, ``iterations`` (mean Levenberg-Marquardt iterations per call),
        plus ``iterations_max``, ``iteration_cap``, ``calls``, ``baseline_calls``,
        ``baseline_p99_us``, ``baseline_max_difference`` (largest difference between the C and
        baseline compensations), ``variance``, ``scaling`` (per N: local and exact medians),
        ``sigma_local_minus_exact_median``/``_max``/``_min`` (the local variance's standard
        deviation minus the exact one, N m), ``sparse`` (full mode), ``fit_s``, ``model_file``
        (the fitted model, saved to :data:`MODEL_FILE`) and the targets.
    """
    settings = CompensatorSettings()
    commands, targets = _training_data()
    start = time.perf_counter()
    model = fit_mismatch_gp(commands, targets, n_points=100, restarts=2,
                            seed=0) if not quick else fit_mismatch_gp(
        commands, targets, n_points=100, restarts=1, seed=0)
    fit_s = time.perf_counter() - start
    model_file = model.save(MODEL_FILE)

    period = feedforward_wrench("pitch").shape[0]
    calls = 20_000 if quick else 100_000
    sequence = feedforward_wrench("pitch", excitation=0.2, repeats=-(-calls // period), seed=7)
    compiled = CompiledCompensation.build(model, settings)
    compiled.time_sequence(settings, sequence[:2000])  # warm-up
    seconds, iterations, raw = _timed(compiled, settings, sequence, 3 if quick else 5)
    result: dict[str, Any] = _percentiles(seconds)
    result.update({f"raw_{key}": value for key, value in _percentiles(raw).items()})

    baseline = thesis_baseline(model, settings)
    reference = compiled.run(settings, sequence[:2000])["delta_w"]
    n_base = 60 if quick else 300
    blocks = np.linspace(0, min(2000, sequence.shape[0]) - n_base // 6, 6).astype(int)
    # timed as the C is: each call the minimum over identical replays (each block starts from
    # the C's warm start, so every replay makes the same calls)
    base_runs = []
    for _ in range(2 if quick else 3):
        base_times, differences = [], []
        for block in blocks:
            baseline.delta_w = reference[block - 1] if block > 0 else np.zeros(6)
            for k in range(block, block + n_base // 6):
                t0 = time.perf_counter()
                dw = baseline(sequence[k])
                base_times.append(time.perf_counter() - t0)
                differences.append(float(np.max(np.abs(dw - reference[k]))))
        base_runs.append(base_times)
    base = np.min(np.array(base_runs), axis=0)

    # the local variance's upper bound against the exact one, at the commands of the sequence
    # and far from the data
    points = np.vstack([sequence[:20_000:10], sequence[:2000:10] + [30, -30, 20, 2, -2, 1]])
    gap = np.array([
        np.sqrt(compiled.variance(xi, "local", settings.local_points).max())
        - np.sqrt(compiled.variance(xi, "exact").max())
        for xi in points
    ])
    scaling = []
    for n in (50, 100, 200) if quick else (50, 100, 200, 500, 1000):
        conditioned = model if n == model.n_points else _conditioned(model, commands, targets, n)
        row: dict[str, Any] = {"n_points": n}
        t0 = time.perf_counter()
        posterior_mean_jacobian(conditioned)
        posterior_variance(conditioned)
        row["casadi_build_s"] = time.perf_counter() - t0
        for variance in ("local", "exact"):
            s = settings.replace(variance=variance)
            lib = CompiledCompensation.build(conditioned, s)
            steps = sequence[: 5000 if quick else 20_000]
            lib.time_sequence(s, steps[:500])
            t, _, _ = _timed(lib, s, steps, 3)
            row[f"{variance}_median_us"] = float(np.median(t) * 1e6)
            row[f"{variance}_p999_us"] = float(np.percentile(t, 99.9) * 1e6)
            row[f"{variance}_max_us"] = float(np.max(t) * 1e6)
        scaling.append(row)

    result.update({
        "baseline_median_us": float(np.median(base) * 1e6),
        "baseline_p99_us": float(np.percentile(base, 99) * 1e6),
        "speedup": float(np.median(base) / np.median(seconds)),
        "n_points": model.n_points,
        "n_gps": model.n_outputs,
        "iterations": float(np.mean(iterations)),
        "iterations_max": int(np.max(iterations)),
        "iteration_cap": settings.max_iterations,
        "calls": int(seconds.size),
        "baseline_calls": int(base.size),
        "baseline_max_difference": float(np.max(differences)),
        "variance": settings.variance,
        "sigma_local_minus_exact_median": float(np.median(gap)),
        "sigma_local_minus_exact_max": float(np.max(gap)),
        "sigma_local_minus_exact_min": float(np.min(gap)),
        "scaling": scaling,
        "fit_s": fit_s,
        "model_file": str(model_file),
        "target_speedup": TARGET_SPEEDUP,
        "target_median_us": TARGET_MEDIAN_US,
        "target_p999_us": TARGET_P999_US,
        "meets_targets": bool(
            result["median_us"] <= TARGET_MEDIAN_US
            and result["p999_us"] <= TARGET_P999_US
            and np.median(base) / np.median(seconds) >= TARGET_SPEEDUP
        ),
    })
    if not quick:
        validation = feedforward_wrench("pitch", excitation=0.5, seed=11)
        result["sparse"] = _sparse_comparison(commands, targets, (25, 50, 100), validation)
    return result
