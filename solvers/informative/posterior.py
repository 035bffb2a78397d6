"""GP posterior algebra of the informative search: conditioning, rank-k variance updates, samples.

Scoring a candidate informative trajectory asks: *if the data of this flight were added, how
uncertain would the model be in the task's neighbourhood?* With the hyperparameters fixed,
the posterior variance depends only on the inputs, and adding ``k`` points to a model of
``N`` extends its Cholesky factor by a block (a rank-``k`` update of the factorisation)::

    L' = [[L, 0], [B^T, C]],   B = L^-1 K(X, X_new),   C = chol(K(X_new, X_new) + s^2 I - B^T B)

so at test points ``Z*`` with ``A = L^-1 K(X, Z*)`` (computed once per prior model)::

    sigma'^2(Z*) = sigma^2(Z*) - colsum(R^2),   R = C^-1 (K(X_new, Z*) - B^T A)

which costs ``O(N^2 k + N k S + k^2 S)`` per candidate instead of a new ``O((N + k)^3)``
factorisation and ``O((N + k)^2 S)`` solves. This is the Schur-complement form of the block
Cholesky factor; no library offers it for a fixed-hyperparameter GP (GPy refactorises on
``set_XY``), so it is written here with SciPy's triangular solves.

* :func:`condition` -- the model conditioned on new data without a hyperparameter refit
  (the extended factor and the new weights), a :class:`omnispin.symbolic.gp.GPModel`;
* :class:`VarianceUpdate` -- the latent posterior variance at fixed test points after adding
  inputs, by the update above;
* :func:`latent_covariance` -- the posterior covariance of the latent function (5.13 without
  the noise) between two sets of points, by a full solve (the reference for tests);
* :func:`draw_function_samples` -- posterior function samples by random Fourier features and
  pathwise conditioning (:mod:`omnispin.symbolic.gp_sample` explains the construction),
  returned as :class:`FunctionSamples`, evaluable with NumPy and as CasADi plant parameters.

Examples
--------
>>> import numpy as np
>>> from omnispin.symbolic.gp import GPModel
>>> rng = np.random.default_rng(0)
>>> X = rng.normal(size=(20, 6))
>>> model = GPModel.from_data(X, np.sin(X[:, :1]), output_index=[3],
...                           lengthscale=np.full((1, 6), 1.5), signal_variance=[1.0],
...                           noise_variance=[1e-2], mean=[0.0])
>>> test, new = rng.normal(size=(5, 6)), rng.normal(size=(4, 6))
>>> update = VarianceUpdate(model, test)
>>> full = GPModel.from_data(np.vstack([X, new]), np.zeros((24, 1)), output_index=[3],
...                          lengthscale=np.full((1, 6), 1.5), signal_variance=[1.0],
...                          noise_variance=[1e-2], mean=[0.0])
>>> reference = full.predict(test)[1] - 1e-2
>>> bool(np.allclose(update.variance_after(new), reference, rtol=0, atol=1e-10))
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.gp import GPModel
from omnispin.symbolic.gp_sample import N_INPUTS, sample_layout

__all__ = [
    "FunctionSamples",
    "VarianceUpdate",
    "condition",
    "draw_function_samples",
    "kernel_matrix",
    "latent_covariance",
    "zero_sample_parameters",
]


def kernel_matrix(model: GPModel, output: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``k_l(a, b)`` (5.14) of output ``l`` between the rows of ``a`` and ``b``.

    The kernel :class:`~omnispin.symbolic.gp.GPModel` conditions with (distances by SciPy's
    ``cdist``, exact for inputs far from the origin), so an update agrees with a refactorisation.

    Examples
    --------
    ``sf^2 exp(-|a - b|^2 / (2 ell^2))``: at distance ``sqrt(6) ell`` it is ``sf^2 exp(-3)``.

    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> X = np.random.default_rng(0).normal(size=(20, 6))
    >>> model = GPModel.from_data(X, np.sin(X[:, :1]), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 1.5), signal_variance=[1.0],
    ...                           noise_variance=[1e-2], mean=[0.0])
    >>> k = kernel_matrix(model, 0, np.zeros((1, 6)), np.full((2, 6), 1.5))
    >>> k.shape, bool(np.allclose(k, np.exp(-3.0)))
    ((1, 2), True)
    >>> K = kernel_matrix(model, 0, X[:3], X[:3])
    >>> bool(np.allclose(K, K.T)), np.diag(K).tolist()
    (True, [1.0, 1.0, 1.0])
    """
    return model.kernel(output, a, b)


def _inputs(value: ArrayLike, name: str) -> np.ndarray:
    array = np.atleast_2d(np.asarray(value, dtype=float))
    if array.ndim != 2 or array.shape[1] != N_INPUTS:
        raise ParameterError(name, f"must have shape (n, 6) (got {array.shape})")
    if not np.all(np.isfinite(array)):
        raise ParameterError(name, "must be finite")
    return array


def _extension(
    model: GPModel, output: int, X_new: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``B = L^-1 K(X, X_new)`` and ``C = chol(K_nn + s^2 I - B^T B)`` of the block update."""
    L = model.cholesky[output]
    B = scipy.linalg.solve_triangular(L, kernel_matrix(model, output, model.X, X_new), lower=True)
    schur = kernel_matrix(model, output, X_new, X_new) - B.T @ B
    schur[np.diag_indices_from(schur)] += model.noise_variance[output]
    C = scipy.linalg.cholesky(schur, lower=True)
    return B, C


def condition(model: GPModel, X_new: ArrayLike, Z_new: ArrayLike) -> GPModel:
    """The model conditioned on new data with the same hyperparameters (no refit).

    The Cholesky factor is extended by the block update of the module docstring (the
    ``N x N`` block is kept, not refactorised); the weights ``alpha`` are recomputed from the
    extended factor by two triangular solves. The old targets are recovered from the model
    itself, ``Z = m + L L^T alpha``.

    Parameters
    ----------
    model
        The prior model.
    X_new
        ``(k, 6)`` new inputs.
    Z_new
        ``(k, n_out)`` their targets (``W_meas - W_cmd`` of the modelled components).

    Returns
    -------
    GPModel
        Equal (to rounding) to :meth:`GPModel.from_data` on the stacked data.

    Raises
    ------
    ParameterError
        If ``X_new`` is not a finite ``(k, 6)`` array with ``k >= 1`` or ``Z_new`` not a
        finite ``(k, n_out)`` array.

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> rng = np.random.default_rng(0)
    >>> X, new, test = rng.normal(size=(20, 6)), rng.normal(size=(4, 6)), rng.normal(size=(5, 6))
    >>> hyper = dict(output_index=[3], lengthscale=np.full((1, 6), 1.5), signal_variance=[1.0],
    ...              noise_variance=[1e-2], mean=[0.0])
    >>> model = GPModel.from_data(X, np.sin(X[:, :1]), **hyper)
    >>> updated = condition(model, new, np.sin(new[:, :1]))
    >>> both = np.vstack([X, new])
    >>> full = GPModel.from_data(both, np.sin(both[:, :1]), **hyper)
    >>> updated.n_points, bool(np.allclose(updated.cholesky, full.cholesky))
    (24, True)
    >>> [bool(np.allclose(a, b)) for a, b in zip(updated.predict(test), full.predict(test))]
    [True, True]
    >>> condition(model, new, np.zeros((3, 1)))
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: Z_new: must have shape (4, 1): ... (got (3, 1))
    """
    X_new = _inputs(X_new, "X_new")
    if X_new.shape[0] == 0:
        raise ParameterError("X_new", "must hold at least one point")
    Z_new = np.asarray(Z_new, dtype=float)
    if Z_new.ndim == 1:
        Z_new = Z_new[:, None]
    if Z_new.shape != (X_new.shape[0], model.n_outputs):
        raise ParameterError("Z_new", f"must have shape {(X_new.shape[0], model.n_outputs)}: "
                             f"a row per point of X_new, a column per output (got "
                             f"{Z_new.shape})")  # fmt: skip
    if not np.all(np.isfinite(Z_new)):
        raise ParameterError("Z_new", "must be finite")
    n, k = model.n_points, X_new.shape[0]
    chol = np.zeros((model.n_outputs, n + k, n + k))
    alpha = np.empty((model.n_outputs, n + k))
    for out in range(model.n_outputs):
        L = model.cholesky[out]
        z_old = model.mean[out] + L @ (L.T @ model.alpha[out])
        B, C = _extension(model, out, X_new)
        chol[out, :n, :n] = L
        chol[out, n:, :n] = B.T
        chol[out, n:, n:] = C
        centred = np.concatenate([z_old, Z_new[:, out]]) - model.mean[out]
        alpha[out] = scipy.linalg.cho_solve((chol[out], True), centred)
    return GPModel(
        X=np.vstack([model.X, X_new]),
        output_index=np.asarray(model.output_index),
        lengthscale=model.lengthscale,
        signal_variance=model.signal_variance,
        noise_variance=model.noise_variance,
        mean=model.mean,
        alpha=alpha,
        cholesky=chol,
    )


def latent_covariance(model: GPModel, output: int, a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Posterior covariance of the latent ``g_l`` between the rows of ``a`` and ``b``.

    ``k(a, b) - k(a, X) (K + s^2 I)^-1 k(X, b)``: (5.13) without the observation noise.

    Examples
    --------
    Its diagonal is the predictive variance of :meth:`GPModel.predict` less the noise:

    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> rng = np.random.default_rng(0)
    >>> X, test = rng.normal(size=(20, 6)), rng.normal(size=(5, 6))
    >>> model = GPModel.from_data(X, np.sin(X[:, :1]), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 1.5), signal_variance=[1.0],
    ...                           noise_variance=[1e-2], mean=[0.0])
    >>> C = latent_covariance(model, 0, test, test)
    >>> C.shape, bool(np.allclose(np.diag(C), model.predict(test)[1][:, 0] - 1e-2))
    ((5, 5), True)
    >>> bool(np.allclose(C, C.T)), bool(np.linalg.eigvalsh(C).min() > -1e-12)
    (True, True)
    """
    a, b = _inputs(a, "a"), _inputs(b, "b")
    L = model.cholesky[output]
    va = scipy.linalg.solve_triangular(L, kernel_matrix(model, output, model.X, a), lower=True)
    vb = scipy.linalg.solve_triangular(L, kernel_matrix(model, output, model.X, b), lower=True)
    return kernel_matrix(model, output, a, b) - va.T @ vb


class VarianceUpdate:
    """Latent posterior variance at fixed test points, before and after adding inputs.

    Parameters
    ----------
    model
        The prior model (its hyperparameters are kept).
    points
        ``(S, 6)`` test points, e.g. the Monte Carlo points of the task neighbourhood (6.14).

    Attributes
    ----------
    prior_variance
        ``(S, n_out)`` latent variance at ``points`` under ``model``.

    Examples
    --------
    The update equals the variance of the model conditioned on the new inputs
    (:func:`condition`, the targets do not matter), and new data never raise the variance:

    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> rng = np.random.default_rng(0)
    >>> X, new, test = rng.normal(size=(20, 6)), rng.normal(size=(4, 6)), rng.normal(size=(5, 6))
    >>> model = GPModel.from_data(X, np.sin(X[:, :1]), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 1.5), signal_variance=[1.0],
    ...                           noise_variance=[1e-2], mean=[0.0])
    >>> update = VarianceUpdate(model, test)
    >>> after = update.variance_after(new)
    >>> refit = latent_covariance(condition(model, new, np.zeros((4, 1))), 0, test, test)
    >>> bool(np.allclose(after[:, 0], np.diag(refit), rtol=0, atol=1e-10))
    True
    >>> bool(np.all(after <= update.prior_variance))
    True
    """

    def __init__(self, model: GPModel, points: ArrayLike) -> None:
        self.model = model
        self.points = _inputs(points, "points")
        self._A = []
        prior = np.empty((self.points.shape[0], model.n_outputs))
        for out in range(model.n_outputs):
            A = scipy.linalg.solve_triangular(
                model.cholesky[out], kernel_matrix(model, out, model.X, self.points), lower=True
            )
            self._A.append(A)
            prior[:, out] = model.signal_variance[out] - np.sum(A * A, axis=0)
        self.prior_variance = np.maximum(prior, 0.0)

    def variance_after(self, X_new: ArrayLike) -> np.ndarray:
        """``(S, n_out)`` latent variance at the points once ``X_new`` is added (rank-k update)."""
        X_new = _inputs(X_new, "X_new")
        out = np.empty_like(self.prior_variance)
        for j in range(self.model.n_outputs):
            B, C = _extension(self.model, j, X_new)
            cross = kernel_matrix(self.model, j, X_new, self.points) - B.T @ self._A[j]
            R = scipy.linalg.solve_triangular(C, cross, lower=True)
            out[:, j] = self.prior_variance[:, j] - np.sum(R * R, axis=0)
        return np.maximum(out, 0.0)


@dataclass(frozen=True)
class FunctionSamples:
    """Posterior function samples ``g'`` of every output of a GP model (pathwise, RFF).

    Attributes (``G`` samples, ``D`` features, ``n_out`` outputs)
    ----------
    model
        The model they are drawn from.
    frequencies
        ``(G, n_out, D, 6)`` random frequencies ``omega`` (already divided by the lengthscales).
    phases
        ``(G, n_out, D)`` phases ``b``.
    weights
        ``(G, n_out, D)`` feature weights, ``N(0, 2 sf^2 / D)``.
    v
        ``(G, n_out, N)`` weights of the conditioning term ``k(xi, X) v``.

    Examples
    --------
    Three samples of a model of ``cos`` with little noise: at the training inputs every
    sample passes close to the data.

    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> X = np.random.default_rng(0).normal(size=(15, 6))
    >>> model = GPModel.from_data(X, np.cos(X[:, :1]), output_index=[5],
    ...                           lengthscale=np.full((1, 6), 2.0), signal_variance=[0.5],
    ...                           noise_variance=[1e-4], mean=[0.0])
    >>> samples = draw_function_samples(model, 3, seed=1)
    >>> samples.n_samples, samples.n_features, samples.evaluate(X[:4]).shape  # (G, n, n_out)
    (3, 256, (3, 4, 1))
    >>> bool(np.abs(samples.evaluate(X[:4])[:, :, 0] - np.cos(X[:4, 0])).max() < 0.05)
    True
    >>> from omnispin.symbolic.gp_sample import sample_layout
    >>> samples.parameters(0, capacity=20).size == sample_layout(20, 256, 1).size
    True
    """

    model: GPModel
    frequencies: np.ndarray
    phases: np.ndarray
    weights: np.ndarray
    v: np.ndarray

    @property
    def n_samples(self) -> int:
        """``G``."""
        return int(self.weights.shape[0])

    @property
    def n_features(self) -> int:
        """``D``."""
        return int(self.weights.shape[2])

    def prior_part(self, xi: ArrayLike) -> np.ndarray:
        """``f(xi)`` of every sample and output: ``(G, n, n_out)``."""
        xi = _inputs(xi, "xi")
        arg = np.einsum("gldk,nk->glnd", self.frequencies, xi) + self.phases[:, :, None, :]
        return np.einsum("gld,glnd->gnl", self.weights, np.cos(arg))

    def evaluate(self, xi: ArrayLike) -> np.ndarray:
        """``g'(xi)`` of every sample: ``(G, n, n_out)`` (the same input, the same value)."""
        xi = _inputs(xi, "xi")
        model = self.model
        k = np.stack([kernel_matrix(model, j, xi, model.X) for j in range(model.n_outputs)])
        update = np.einsum("lnN,glN->gnl", k, self.v)
        return model.mean[None, None, :] + self.prior_part(xi) + update

    def parameters(self, sample: int, capacity: int | None = None) -> np.ndarray:
        """The numbers of sample ``sample`` in the layout :func:`sample_layout` (padded)."""
        model = self.model
        n = model.n_points if capacity is None else int(capacity)
        if model.n_points > n:
            raise ParameterError("capacity", f"must be >= the model's {model.n_points} points")
        X = np.zeros((n, N_INPUTS))
        X[: model.n_points] = model.X
        v = np.zeros((model.n_outputs, n))
        v[:, : model.n_points] = self.v[sample]
        return sample_layout(n, self.n_features, model.n_outputs).pack(
            X=X, mean=model.mean, frequencies=self.frequencies[sample],
            phases=self.phases[sample], weights=self.weights[sample],
            inv_lengthscale2=1.0 / model.lengthscale**2, signal_variance=model.signal_variance,
            v=v,
        )  # fmt: skip


def zero_sample_parameters(
    n_points: int, n_features: int, n_outputs: int
) -> np.ndarray:
    """Parameters of the zero function (no residual) in the layout :func:`sample_layout`.

    Every entry is zero but the inverse squared lengthscales, which are one (a finite
    kernel), so the sample is zero at every input.

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.symbolic.gp_sample import gp_function_sample, sample_layout
    >>> p = zero_sample_parameters(n_points=20, n_features=16, n_outputs=2)
    >>> layout = sample_layout(20, 16, 2)
    >>> p.size == layout.size, bool(np.all(p[layout["inv_lengthscale2"]] == 1.0))
    (True, True)
    >>> xi = np.random.default_rng(0).normal(size=6)
    >>> np.asarray(gp_function_sample(20, 16, 2)(xi, p)).ravel().tolist()
    [0.0, 0.0]
    """
    layout = sample_layout(n_points, n_features, n_outputs)
    p = np.zeros(layout.size)
    p[layout["inv_lengthscale2"]] = 1.0
    return p


def draw_function_samples(
    model: GPModel, n_samples: int, *, n_features: int = 256, seed: int | None = 0
) -> FunctionSamples:
    """Draw ``n_samples`` posterior function samples of every output of ``model``.

    Random Fourier features of the SE kernel (5.14) give a prior sample ``f``; pathwise
    conditioning on the model's data (with a fresh draw of the observation noise) turns it
    into a posterior sample ``g' = m + f + k(., X) v`` (:mod:`omnispin.symbolic.gp_sample`).
    A sample is a deterministic function of its input, so a trajectory that revisits a
    wrench command meets the same residual, and its mean and covariance are those of the
    posterior up to the random-feature error of the prior part (``O(1/sqrt(D))``).

    Parameters
    ----------
    model
        The GP model (the training targets are recovered as ``m + L L^T alpha``).
    n_samples
        ``G``.
    n_features
        ``D`` random features per output.
    seed
        Seed of NumPy's generator.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(15, 6))
    >>> model = GPModel.from_data(X, np.cos(X[:, :1]), output_index=[5],
    ...                           lengthscale=np.full((1, 6), 2.0), signal_variance=[0.5],
    ...                           noise_variance=[1e-4], mean=[0.0])
    >>> samples = draw_function_samples(model, 3, seed=1)
    >>> xi = np.zeros((1, 6))
    >>> bool(np.array_equal(samples.evaluate(xi), samples.evaluate(xi)))
    True
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise ParameterError("n_samples", f"must be an integer >= 1 (got {n_samples!r})")
    if isinstance(n_features, bool) or not isinstance(n_features, (int, np.integer)) or (
        n_features < 1
    ):
        raise ParameterError("n_features", f"must be an integer >= 1 (got {n_features!r})")
    rng = np.random.default_rng(seed)
    g, m, d, n = int(n_samples), model.n_outputs, int(n_features), model.n_points
    frequencies = rng.standard_normal((g, m, d, N_INPUTS)) / model.lengthscale[None, :, None, :]
    phases = rng.uniform(0.0, 2.0 * np.pi, size=(g, m, d))
    scale = np.sqrt(2.0 * model.signal_variance / d)
    weights = rng.standard_normal((g, m, d)) * scale[None, :, None]
    noise = rng.standard_normal((g, m, n)) * np.sqrt(model.noise_variance)[None, :, None]
    partial = FunctionSamples(model, frequencies, phases, weights, np.zeros((g, m, n)))
    prior_at_data = partial.prior_part(model.X)  # (G, N, n_out)
    v = np.empty((g, m, n))
    for j in range(m):
        L = model.cholesky[j]
        z = model.mean[j] + L @ (L.T @ model.alpha[j])
        residual = (z - model.mean[j])[None, :] - prior_at_data[:, :, j] - noise[:, j, :]
        v[:, j, :] = scipy.linalg.cho_solve((L, True), residual.T).T
    return FunctionSamples(model, frequencies, phases, weights, v)
