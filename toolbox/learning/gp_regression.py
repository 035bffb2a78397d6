"""Maximum-likelihood GP regression of the actuation mismatch with GPy (thesis (5.11)-(5.14)).

:func:`fit_mismatch_gp` trains one GPy regression per modelled wrench component on the
subsampled flight data and returns an :class:`omnispin.symbolic.gp.GPModel`. Only the
hyperparameters come from GPy; the Cholesky factor and the weights of the model file are
recomputed from them with SciPy (:meth:`GPModel.from_data`), so the file describes exactly the
model that :mod:`omnispin.symbolic.gp`, the compensation solver and its generated C evaluate.
GPy runs its exact inference without its default diagonal jitter (1e-8 added to the noise
variance), so its predictions equal the model file's; a lower bound on the noise variance keeps
``K + s^2 I`` well conditioned instead. The fit runs on one BLAS thread, so a model (and
every flight with it) is the same whatever the BLAS's thread count.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import GPy
import numpy as np
from GPy.inference.latent_function_inference.exact_gaussian_inference import (
    ExactGaussianInference,
)
from numpy.typing import ArrayLike
from omnispin.symbolic.gp import TORQUE_OUTPUTS, WRENCH_NAMES, GPModel
from omnispin.toolbox.learning.subsampling import subsample_kmedoids
from omnispin.toolbox.params import ParameterError
from threadpoolctl import threadpool_limits

__all__ = ["fit_mismatch_gp", "gpy_regression", "output_indices"]


def output_indices(outputs: Sequence[str | int] | str) -> tuple[int, ...]:
    """Indices into :data:`WRENCH_NAMES` of ``outputs``.

    ``outputs`` is ``"torques"``, ``"forces"``, ``"wrench"`` or a sequence of names
    (``"M_x"``) or indices.

    Examples
    --------
    >>> output_indices("torques"), output_indices(["F_z", "M_z"])
    ((3, 4, 5), (2, 5))
    """
    groups = {"torques": TORQUE_OUTPUTS, "forces": (0, 1, 2), "wrench": tuple(range(6))}
    if isinstance(outputs, str):
        if outputs not in groups:
            raise ParameterError("outputs", f"must be one of {', '.join(groups)} or a list")
        return groups[outputs]
    indices = []
    for item in outputs:
        if isinstance(item, str) and item in WRENCH_NAMES:
            indices.append(WRENCH_NAMES.index(item))
        elif isinstance(item, (int, np.integer)) and not isinstance(item, bool) and 0 <= item < 6:
            indices.append(int(item))
        else:
            raise ParameterError("outputs", f"{item!r} is not one of {' '.join(WRENCH_NAMES)}")
    if not indices or len(set(indices)) != len(indices):
        raise ParameterError("outputs", "must name at least one component, each once")
    return tuple(indices)


def gpy_regression(
    inputs: np.ndarray,
    targets: np.ndarray,
    *,
    lengthscale: np.ndarray,
    signal_variance: float,
    noise_variance: float,
) -> GPy.core.GP:
    """A GPy regression (RBF ARD kernel, Gaussian likelihood, exact inference without jitter).

    This is GPy's ``GPRegression`` model built from its parts so that the inference can be
    given ``jitter=0``; ``targets`` must already have the prior mean removed. The kernel is the
    squared exponential (5.14) with ``Sigma = diag(lengthscale)^-2``; the posterior is
    (5.12)-(5.13).

    Parameters
    ----------
    inputs
        ``(n, d)`` training inputs ``X``.
    targets
        ``(n,)`` or ``(n, 1)`` training targets ``Z`` minus the prior mean.
    lengthscale
        ``(d,)`` lengthscales of the ARD kernel.
    signal_variance
        ``sigma_f^2`` of (5.14).
    noise_variance
        ``sigma^2`` of (5.11)-(5.13).

    Returns
    -------
    GPy.core.GP
        The model, its hyperparameters free for GPy's optimiser.

    Examples
    --------
    A fit on fifteen points whose target depends on the first input only: the
    maximum-likelihood ARD lengthscales switch the other five inputs off, and the model file
    built from GPy's hyperparameters predicts what GPy does (no jitter on either side):

    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(15, 6))
    >>> Z = 0.1 * np.sin(X[:, 0]) + 0.01 * rng.normal(size=15)
    >>> gp = gpy_regression(X, Z, lengthscale=np.ones(6), signal_variance=0.01,
    ...                     noise_variance=1e-4)
    >>> _ = gp.optimize()
    >>> ell = gp.kern.lengthscale.values
    >>> bool(ell[0] < 3.0), bool(ell[1:].min() > 100.0)
    (True, True)
    >>> model = GPModel.from_data(X, Z, output_index=[3], lengthscale=[ell],
    ...                           signal_variance=gp.kern.variance.values,
    ...                           noise_variance=gp.likelihood.variance.values, mean=[0.0])
    >>> mean, variance = gp.predict(X[:5] + 0.1)  # noise included, as in GPModel.predict
    >>> ours = model.predict(X[:5] + 0.1)
    >>> [bool(np.allclose(a, b, rtol=0, atol=1e-12)) for a, b in zip((mean, variance), ours)]
    [True, True]
    """
    kernel = GPy.kern.RBF(
        inputs.shape[1], ARD=True, lengthscale=np.array(lengthscale, dtype=float),
        variance=float(signal_variance),
    )
    return GPy.core.GP(
        inputs,
        targets.reshape(-1, 1),
        kernel,
        GPy.likelihoods.Gaussian(variance=noise_variance),
        inference_method=ExactGaussianInference(jitter=0.0),
        name="mismatch_gp",
    )


def fit_mismatch_gp(
    wrench_cmd: ArrayLike,
    mismatch: ArrayLike,
    *,
    outputs: Sequence[str | int] | str = "torques",
    n_points: int = 100,
    restarts: int = 5,
    noise_variance_min: float = 1e-6,
    signal_variance_ratio_max: float | None = None,
    lengthscale_min: ArrayLike | None = None,
    scale: ArrayLike | None = None,
    seed: int = 0,
) -> GPModel:
    """Fit the mismatch GPs ``g_l(W_cmd)`` of (5.10)-(5.11) by maximum likelihood.

    Parameters
    ----------
    wrench_cmd
        ``(n, 6)`` wrench commands ``W_cmd`` (the GP inputs ``xi``) [N, N m].
    mismatch
        ``(n, 6)`` targets ``W_meas - W_cmd``; only the columns of ``outputs`` are used.
    outputs
        Modelled components (:func:`output_indices`): the torques by default, as in the
        thesis's experiments; ``"forces"`` or ``"wrench"`` or a list of names for others.
    n_points
        Training points per GP, chosen by :func:`subsample_kmedoids` (default 100, section 6.1).
    restarts
        Maximum-likelihood optimisations per output (L-BFGS-B in GPy): the first from
        lengthscales of three times the inputs' standard deviations (a smooth start), signal
        variance equal to the target variance and noise variance a hundredth of it, the
        others from GPy's random perturbations; the best likelihood is kept.
    noise_variance_min
        Lower bound on the noise variance ``s^2`` [(N or N m)^2]; it bounds the condition
        number of ``K + s^2 I`` by about ``1 + N sf^2 / s^2``.
    signal_variance_ratio_max
        Upper bound on each output's signal variance ``sf^2`` of (5.14) as a multiple of the
        variance of its centred training targets (at least ``10 noise_variance_min``;
        ``None``: unbounded, GPy's positivity only). Far from the data the posterior mean of
        an SE kernel may swing by a few ``sf``; a maximum-likelihood fit to data on one
        curve of the six-dimensional input space can choose ``sf^2`` orders of magnitude
        above the targets' variance (short lengthscales, large amplitude) and extrapolate
        wildly a short way off the curve. The bound is the prior belief that the residual off
        the data is of the size seen on them.
    lengthscale_min
        Lower bounds on the lengthscales, one per input (6 values [N or N m]; ``None``: no
        bound). With the signal variance bounded too, this limits how steeply the learned
        mismatch can vary with an input (the slope of a prior sample is of the order of
        ``sf / ell``), e.g. the belief that the actuation's torque gain is not far from the
        model's.
    scale
        Column divisors for the k-medoids distance (``None``: raw inputs, as the thesis).
    seed
        Seed of the subsampling and of the restarts (NumPy's global generator, which GPy
        uses, is restored afterwards).

    Returns
    -------
    GPModel
        Constant prior mean = the mean of each output's training targets, hyperparameters
        from GPy, ``L`` and ``alpha`` from SciPy.

    Raises
    ------
    ParameterError
        If ``outputs`` names no or unknown components, ``wrench_cmd`` is not ``(n, 6)`` with
        ``n >= 2``, ``mismatch`` has another shape, the data are not finite, ``restarts < 1``,
        ``noise_variance_min`` is not > 0, ``signal_variance_ratio_max < 1`` or
        ``lengthscale_min`` is not 6 finite values >= 0; the error names the argument.

    Examples
    --------
    Lateral force commands at hover; a torque mismatch that depends on F_x:

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> w = np.zeros((400, 6)); w[:, :2] = rng.uniform(-10, 10, (400, 2)); w[:, 2] = 39.2
    >>> g = np.zeros_like(w); g[:, 3:] = [0.2, -0.2, 0.4] + 0.05 * np.sin(w[:, [0]] / 4)
    >>> model = fit_mismatch_gp(w, g + 0.01 * rng.normal(size=w.shape), n_points=40, restarts=1)
    >>> model.output_names, model.n_points
    (('M_x', 'M_y', 'M_z'), 40)
    >>> error = np.abs(model.predict(w)[0] - g[:, 3:]).mean(axis=0)
    >>> bool(np.all(error < 0.01))
    True
    """
    X_all = np.asarray(wrench_cmd, dtype=float)
    Z_all = np.asarray(mismatch, dtype=float)
    if X_all.ndim != 2 or X_all.shape[1] != 6 or X_all.shape[0] < 2:
        raise ParameterError("wrench_cmd", f"must have shape (n, 6), n >= 2 (got {X_all.shape})")
    if Z_all.shape != X_all.shape:
        raise ParameterError("mismatch", f"must have the shape of wrench_cmd {X_all.shape}")
    for name, value in (("wrench_cmd", X_all), ("mismatch", Z_all)):
        if not np.all(np.isfinite(value)):
            raise ParameterError(name, "must be finite")
    if isinstance(restarts, bool) or not isinstance(restarts, (int, np.integer)) or restarts < 1:
        raise ParameterError("restarts", f"must be an integer >= 1 (got {restarts!r})")
    if not (np.isfinite(noise_variance_min) and noise_variance_min > 0):
        raise ParameterError("noise_variance_min", "must be > 0")
    if signal_variance_ratio_max is not None and not (
        np.isfinite(signal_variance_ratio_max) and signal_variance_ratio_max >= 1
    ):
        raise ParameterError("signal_variance_ratio_max", "must be >= 1 (or None: unbounded)")
    floor = None
    if lengthscale_min is not None:
        floor = np.asarray(lengthscale_min, dtype=float).ravel()
        if floor.shape != (6,) or not np.all(np.isfinite(floor)) or np.any(floor < 0):
            raise ParameterError("lengthscale_min", "must be 6 finite values >= 0 (or None)")
    index = output_indices(outputs)
    # One BLAS thread: a threaded BLAS sums in another order, and the maximum-likelihood
    # optimum (and everything flown with the model) would depend on the thread count.
    with threadpool_limits(1):
        chosen = subsample_kmedoids(X_all, n_points, scale=scale, seed=seed)
        X = X_all[chosen]
        Z = Z_all[chosen][:, index]
        # a constant input (hover's F_z) starts at 3 N or N m: its std is a rounding error,
        # not zero, and a lengthscale started there stays there (the likelihood is flat in it)
        spread = np.where(np.ptp(X, axis=0) > 0, X.std(axis=0), 1.0)
        lengthscale0 = 3.0 * spread
        if floor is not None:
            lengthscale0 = np.maximum(lengthscale0, 2.0 * floor)

        lengthscale = np.empty((len(index), 6))
        signal_variance = np.empty(len(index))
        noise_variance = np.empty(len(index))
        mean = Z.mean(axis=0)
        # GPy's restarts draw from NumPy's global generator: seed it, then restore it.
        state = np.random.get_state()  # noqa: NPY002
        np.random.seed(seed)  # noqa: NPY002
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for out in range(len(index)):
                    fit = _maximum_likelihood(
                        X, Z[:, out] - mean[out], lengthscale0, restarts=int(restarts),
                        noise_variance_min=noise_variance_min, floor=floor,
                        signal_variance_ratio_max=signal_variance_ratio_max,
                    )  # fmt: skip
                    lengthscale[out], signal_variance[out], noise_variance[out] = fit
        finally:
            np.random.set_state(state)  # noqa: NPY002
        return GPModel.from_data(
            X,
            Z,
            output_index=np.asarray(index),
            lengthscale=lengthscale,
            signal_variance=signal_variance,
            noise_variance=noise_variance,
            mean=mean,
        )


def _maximum_likelihood(
    X: np.ndarray,
    centred: np.ndarray,
    lengthscale0: np.ndarray,
    *,
    restarts: int,
    noise_variance_min: float,
    floor: np.ndarray | None,
    signal_variance_ratio_max: float | None,
) -> tuple[np.ndarray, float, float]:
    """One output's GPy fit with the bounds of :func:`fit_mismatch_gp`: ``ell, sf^2, s^2``."""
    variance0 = max(float(np.var(centred)), 10 * noise_variance_min)
    gp = gpy_regression(
        X,
        centred,
        lengthscale=lengthscale0,
        signal_variance=variance0,
        noise_variance=max(0.01 * variance0, noise_variance_min),
    )
    gp.likelihood.variance.constrain_bounded(
        noise_variance_min, 10 * variance0 + noise_variance_min, warning=False
    )
    if floor is not None:
        for i in np.flatnonzero(floor > 0):
            gp.kern.lengthscale[[int(i)]].constrain_bounded(
                float(floor[i]), 1e8 * float(floor[i]), warning=False
            )
    if signal_variance_ratio_max is not None:
        gp.kern.variance.constrain_bounded(
            1e-3 * variance0, signal_variance_ratio_max * variance0, warning=False
        )
    gp.optimize_restarts(num_restarts=restarts, robust=True, verbose=False, messages=False)
    return (
        np.asarray(gp.kern.lengthscale.values, dtype=float),
        float(gp.kern.variance.values[0]),
        float(gp.likelihood.variance.values[0]),
    )
