"""Gaussian-process model of the actuation mismatch ``g(W_cmd)`` (thesis Part B1, (5.9)-(5.14)).

The mismatch between the wrench the vehicle produces and the wrench command,
``W - W_cmd = g(W_cmd)`` (5.10), is modelled by independent single-output GPs, one per modelled
wrench component (the thesis uses the three torques), each with the squared-exponential ARD
kernel (5.14) on the 6-D wrench command ``xi = W_cmd = (F_x, F_y, F_z, M_x, M_y, M_z)``::

    k_l(xi_p, xi_q) = sf_l^2 exp(-1/2 sum_j (xi_p,j - xi_q,j)^2 / ell_l,j^2)

so the lengthscale matrix of (5.14) is ``Sigma_l = diag(ell_l)^-2``. With the training inputs
``X`` (shared by every output), the constant prior mean ``m_l`` and the noise variance ``s_l^2``,
the posterior mean and variance are (5.12)-(5.13)::

    mu_l(xi)      = m_l + k_l(xi, X) alpha_l,         alpha_l = (K_l + s_l^2 I)^-1 (Z_l - m_l)
    sigma_l^2(xi) = sf_l^2 + s_l^2 - |L_l^-1 k_l(X, xi)|^2,     L_l L_l^T = K_l + s_l^2 I

(the variance of a new observation, noise included, as GPy's ``predict`` returns it).

:class:`GPModel` holds these quantities (frozen, validated) and reads and writes them as an NPZ
file in the format ``omnispin-gp-1`` (:data:`FORMAT`, fields in :data:`FILE_FIELDS`); the
numeric posterior is :meth:`GPModel.predict`. :func:`posterior_mean` and
:func:`posterior_variance` (and their Jacobians by CasADi's AD) are CasADi Functions of ``xi``
with the model's data as constants: matrix expressions over the training points whose size does
not grow with ``N`` (no expression per training point; the variance holds the ``N x N``
inverse factor ``L^-1`` of each output as a constant, the mean only ``alpha``). Training
(k-medoids subsampling, maximum likelihood with GPy) is in :mod:`omnispin.toolbox.learning`.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg
import scipy.spatial.distance
from numpy.typing import ArrayLike
from omnispin.symbolic.errors import ParameterError

__all__ = [
    "FILE_FIELDS",
    "FORMAT",
    "GPModel",
    "TORQUE_OUTPUTS",
    "WRENCH_NAMES",
    "posterior_mean",
    "posterior_mean_jacobian",
    "posterior_variance",
    "posterior_variance_jacobian",
]

#: Format tag of the model file (field ``format``).
FORMAT = "omnispin-gp-1"

#: Names of the GP input ``xi = W_cmd`` (body-frame wrench command) and of the outputs' rows.
WRENCH_NAMES: tuple[str, ...] = ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")

#: Indices (into :data:`WRENCH_NAMES`) of the three torques, the outputs the thesis models.
TORQUE_OUTPUTS: tuple[int, ...] = tuple(WRENCH_NAMES.index(n) for n in ("M_x", "M_y", "M_z"))

#: Fields of the NPZ file, in order, with their shapes (``N`` points, ``n_out`` outputs).
FILE_FIELDS: dict[str, str] = {
    "format": "str, the tag 'omnispin-gp-1'",
    "input_names": "(6,) str, F_x F_y F_z M_x M_y M_z",
    "output_index": "(n_out,) int, which wrench component each GP models",
    "X": "(N, 6) float, training inputs shared by all outputs",
    "lengthscale": "(n_out, 6) float > 0, ell of (5.14)",
    "signal_variance": "(n_out,) float > 0, sf^2 of (5.14)",
    "noise_variance": "(n_out,) float > 0, s^2 of (5.11)",
    "mean": "(n_out,) float, constant prior mean m",
    "alpha": "(n_out, N) float, (K + s^2 I)^-1 (Z - m)",
    "cholesky": "(n_out, N, N) float, lower-triangular L with L L^T = K + s^2 I",
}

#: Largest accepted deviation of ``L L^T`` from ``K + s^2 I``, relative to ``sf^2 + s^2``.
CHOLESKY_TOLERANCE = 1e-8

def _array(value: Any, field: str, *, dtype: type = float) -> np.ndarray:
    try:
        array = np.array(value, dtype=dtype)
    except (TypeError, ValueError):
        raise ParameterError(field, f"must be an array of {dtype.__name__}") from None
    return array


def _shape(array: np.ndarray, field: str, shape: tuple[int, ...], text: str) -> None:
    if array.shape != shape:
        raise ParameterError(field, f"must have shape {text} = {shape} (got {array.shape})")


def _finite(array: np.ndarray, field: str, *, positive: bool = False) -> None:
    if not np.all(np.isfinite(array)):
        raise ParameterError(field, "must be finite (contains NaN or Inf)")
    if positive and not np.all(array > 0.0):
        raise ParameterError(field, f"must be > 0 (smallest entry {array.min():g})")


def _one_input(xi: ArrayLike) -> np.ndarray:
    """One finite wrench command of 6 entries, or a ParameterError naming ``xi``."""
    xi = np.asarray(xi, dtype=float).ravel()
    if xi.shape != (len(WRENCH_NAMES),):
        raise ParameterError("xi", f"must be one wrench command of 6 entries (got {xi.size})")
    _finite(xi, "xi")
    return xi


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


def _kernel(x1: np.ndarray, x2: np.ndarray, lengthscale: np.ndarray, variance: float) -> np.ndarray:
    """Squared-exponential ARD kernel matrix (5.14) between the rows of ``x1`` and ``x2``."""
    squared = scipy.spatial.distance.cdist(x1 / lengthscale, x2 / lengthscale, "sqeuclidean")
    return variance * np.exp(-0.5 * squared)


@dataclass(frozen=True, eq=False)
class GPModel:
    """Independent single-output GPs on the wrench command, ready for prediction.

    Every field is validated on construction (shapes, finiteness, positive variances, ``L``
    lower-triangular with ``L L^T = K + s^2 I``); a violation raises
    :class:`omnispin.toolbox.params.ParameterError` naming the field. Arrays are stored
    read-only. Build one from data and hyperparameters with :meth:`from_data`, or read one
    with :meth:`load`.

    Attributes
    ----------
    X
        ``(N, 6)`` training inputs (wrench commands), shared by every output.
    output_index
        ``(n_out,)`` index into :data:`WRENCH_NAMES` of the component each GP models.
    lengthscale
        ``(n_out, 6)`` ARD lengthscales ``ell`` of (5.14).
    signal_variance
        ``(n_out,)`` signal variances ``sf^2``.
    noise_variance
        ``(n_out,)`` noise variances ``s^2`` (5.11).
    mean
        ``(n_out,)`` constant prior means ``m``.
    alpha
        ``(n_out, N)`` weights ``(K + s^2 I)^-1 (Z - m)`` of (5.12).
    cholesky
        ``(n_out, N, N)`` lower Cholesky factors ``L`` of ``K + s^2 I``.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(20, 6))
    >>> Z = 0.1 + 0.05 * X[:, [0]]
    >>> model = GPModel.from_data(X, Z, output_index=[3], lengthscale=np.full((1, 6), 2.0),
    ...                           signal_variance=[0.01], noise_variance=[1e-4], mean=[0.1])
    >>> model.n_points, model.n_outputs, model.output_names
    (20, 1, ('M_x',))
    >>> mean, variance = model.predict(X[:2])
    >>> bool(np.allclose(mean[:, 0], Z[:2, 0], atol=0.02)), bool(np.all(variance > 1e-4))
    (True, True)
    """

    X: np.ndarray
    output_index: np.ndarray
    lengthscale: np.ndarray
    signal_variance: np.ndarray
    noise_variance: np.ndarray
    mean: np.ndarray
    alpha: np.ndarray
    cholesky: np.ndarray

    def __post_init__(self) -> None:
        X = _array(self.X, "X")
        if X.ndim != 2 or X.shape[1] != len(WRENCH_NAMES) or X.shape[0] < 1:
            raise ParameterError("X", f"must have shape (N, 6) with N >= 1 (got {X.shape})")
        _finite(X, "X")
        n = X.shape[0]
        index = np.array(self.output_index)
        if index.ndim != 1 or index.size < 1:
            raise ParameterError("output_index", f"must have shape (n_out,) (got {index.shape})")
        if index.dtype.kind not in "iu":
            raise ParameterError("output_index", "must be integers (wrench component indices)")
        if np.any(index < 0) or np.any(index >= len(WRENCH_NAMES)):
            raise ParameterError("output_index", "must be in 0..5 (F_x F_y F_z M_x M_y M_z)")
        if np.unique(index).size != index.size:
            raise ParameterError("output_index", "must not repeat a component")
        index = index.astype(np.int64)
        m = index.size
        fields = {}
        for name, shape, text, positive in (
            ("lengthscale", (m, 6), "(n_out, 6)", True),
            ("signal_variance", (m,), "(n_out,)", True),
            ("noise_variance", (m,), "(n_out,)", True),
            ("mean", (m,), "(n_out,)", False),
            ("alpha", (m, n), "(n_out, N)", False),
            ("cholesky", (m, n, n), "(n_out, N, N)", False),
        ):
            value = _array(getattr(self, name), name)
            _shape(value, name, shape, text)
            _finite(value, name, positive=positive)
            fields[name] = value
        chol = fields["cholesky"]
        if np.any(np.triu(chol, k=1) != 0.0):
            raise ParameterError("cholesky", "must be lower-triangular (nonzero above diagonal)")
        if not np.all(np.diagonal(chol, axis1=1, axis2=2) > 0.0):
            raise ParameterError("cholesky", "must have a positive diagonal")
        for out in range(m):
            target = _kernel(X, X, fields["lengthscale"][out], fields["signal_variance"][out])
            target[np.diag_indices(n)] += fields["noise_variance"][out]
            deviation = float(np.max(np.abs(chol[out] @ chol[out].T - target)))
            scale = fields["signal_variance"][out] + fields["noise_variance"][out]
            if not deviation <= CHOLESKY_TOLERANCE * scale:
                raise ParameterError(
                    "cholesky",
                    f"output {out}: L L^T must equal K + s^2 I of X and the hyperparameters "
                    f"(max deviation {deviation:.3g}, allowed {CHOLESKY_TOLERANCE * scale:.3g})",
                )
        object.__setattr__(self, "X", _readonly(X))
        object.__setattr__(self, "output_index", _readonly(index))
        for name, value in fields.items():
            object.__setattr__(self, name, _readonly(value))

    # -- construction -----------------------------------------------------------------------

    @classmethod
    def from_data(
        cls,
        X: ArrayLike,
        Z: ArrayLike,
        *,
        output_index: ArrayLike,
        lengthscale: ArrayLike,
        signal_variance: ArrayLike,
        noise_variance: ArrayLike,
        mean: ArrayLike,
    ) -> GPModel:
        """Condition the GPs on training data: compute ``L`` and ``alpha`` of (5.12)-(5.13).

        Parameters
        ----------
        X
            ``(N, 6)`` training inputs (wrench commands).
        Z
            ``(N, n_out)`` observed targets, column ``l`` the component ``output_index[l]`` of
            ``W_meas - W_cmd`` (5.11).
        output_index, lengthscale, signal_variance, noise_variance, mean
            As the attributes of :class:`GPModel`.

        Returns
        -------
        GPModel
            ``L = chol(K + s^2 I)`` (SciPy) and ``alpha = L^-T L^-1 (Z - m)``.

        Raises
        ------
        ParameterError
            If an array has the wrong shape or is not finite, a hyperparameter is not > 0, or
            ``K + s^2 I`` is not positive definite in floating point (``noise_variance``).
        """
        X = _array(X, "X")
        Z = _array(Z, "Z")
        lengthscale = np.atleast_2d(_array(lengthscale, "lengthscale"))
        signal_variance = np.atleast_1d(_array(signal_variance, "signal_variance"))
        noise_variance = np.atleast_1d(_array(noise_variance, "noise_variance"))
        mean = np.atleast_1d(_array(mean, "mean"))
        if X.ndim != 2 or X.shape[1] != len(WRENCH_NAMES):
            raise ParameterError("X", f"must have shape (N, 6) (got {X.shape})")
        n_out = lengthscale.shape[0]
        if Z.ndim == 1:
            Z = Z[:, None]
        _shape(Z, "Z", (X.shape[0], n_out), "(N, n_out)")
        _finite(X, "X")
        _finite(Z, "Z")
        _shape(lengthscale, "lengthscale", (n_out, len(WRENCH_NAMES)), "(n_out, 6)")
        for name, value in (("signal_variance", signal_variance),
                            ("noise_variance", noise_variance), ("mean", mean)):
            _shape(value, name, (n_out,), "(n_out,)")
        for name, value in (("lengthscale", lengthscale), ("signal_variance", signal_variance),
                            ("noise_variance", noise_variance)):
            _finite(value, name, positive=True)
        n = X.shape[0]
        chol = np.empty((n_out, n, n))
        alpha = np.empty((n_out, n))
        for out in range(n_out):
            gram = _kernel(X, X, lengthscale[out], signal_variance[out])
            gram[np.diag_indices(n)] += noise_variance[out]
            try:
                chol[out] = scipy.linalg.cholesky(gram, lower=True)
            except np.linalg.LinAlgError:
                raise ParameterError(
                    "noise_variance", f"K + s^2 I of output {out} is not positive definite in "
                    "floating point (repeated inputs need a larger noise variance)"
                ) from None
            alpha[out] = scipy.linalg.cho_solve((chol[out], True), Z[:, out] - mean[out])
        return cls(
            X=X,
            output_index=np.asarray(output_index),
            lengthscale=lengthscale,
            signal_variance=signal_variance,
            noise_variance=noise_variance,
            mean=mean,
            alpha=alpha,
            cholesky=chol,
        )

    # -- sizes and names --------------------------------------------------------------------

    @property
    def n_points(self) -> int:
        """Number ``N`` of training points."""
        return int(self.X.shape[0])

    @property
    def n_outputs(self) -> int:
        """Number ``n_out`` of modelled wrench components (independent GPs)."""
        return int(self.output_index.size)

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the six inputs (:data:`WRENCH_NAMES`)."""
        return WRENCH_NAMES

    @property
    def output_names(self) -> tuple[str, ...]:
        """Names of the modelled components, e.g. ``("M_x", "M_y", "M_z")``."""
        return tuple(WRENCH_NAMES[i] for i in self.output_index)

    # -- numeric posterior --------------------------------------------------------------------

    def kernel(self, output: int, a: ArrayLike, b: ArrayLike) -> np.ndarray:
        """``k_l(a, b)`` (5.14) of output ``l = output`` between the rows of ``a`` and ``b``."""
        return _kernel(np.atleast_2d(np.asarray(a, dtype=float)),
                       np.atleast_2d(np.asarray(b, dtype=float)),
                       self.lengthscale[output], self.signal_variance[output])  # fmt: skip

    def kernel_vectors(self, xi: ArrayLike) -> np.ndarray:
        """``k_l(xi, X)`` of every output: an ``(n_out, N)`` array for one input ``xi``."""
        xi = _one_input(xi)
        diff = (xi[None, None, :] - self.X[None, :, :]) / self.lengthscale[:, None, :]
        return self.signal_variance[:, None] * np.exp(-0.5 * np.sum(diff * diff, axis=-1))

    def predict(self, xi: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean (5.12) and variance (5.13, noise included) at inputs ``xi``.

        Parameters
        ----------
        xi
            ``(6,)`` or ``(n, 6)`` wrench commands.

        Returns
        -------
        mean, variance
            ``(n, n_out)`` arrays (``n = 1`` for a single input).
        """
        xi = np.atleast_2d(np.asarray(xi, dtype=float))
        if xi.ndim != 2 or xi.shape[1] != len(WRENCH_NAMES):
            raise ParameterError("xi", f"must have shape (6,) or (n, 6) (got {xi.shape})")
        _finite(xi, "xi")
        mean = np.empty((xi.shape[0], self.n_outputs))
        variance = np.empty_like(mean)
        for out in range(self.n_outputs):
            k = _kernel(xi, self.X, self.lengthscale[out], self.signal_variance[out])
            mean[:, out] = self.mean[out] + k @ self.alpha[out]
            v = scipy.linalg.solve_triangular(self.cholesky[out], k.T, lower=True)
            prior = self.signal_variance[out] + self.noise_variance[out]
            variance[:, out] = prior - np.sum(v * v, axis=0)
        return mean, variance

    def mean_jacobian(self, xi: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean (5.12) at one input and its Jacobian ``d mu / d xi`` (analytic).

        Returns
        -------
        mean, jacobian
            ``(n_out,)`` and ``(n_out, 6)``.
        """
        xi = _one_input(xi)
        k = self.kernel_vectors(xi)
        weighted = self.alpha * k
        mean = self.mean + weighted.sum(axis=1)
        jacobian = -(weighted @ (xi[None, :] - self.X)) / self.lengthscale**2
        return mean, jacobian

    # -- file -------------------------------------------------------------------------------

    def save(self, path: str | Path) -> Path:
        """Write the model as an NPZ file in the format :data:`FORMAT` (:data:`FILE_FIELDS`).

        Returns
        -------
        Path
            ``path`` (NumPy appends ``.npz`` when the name has another suffix).
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(
            path,
            format=np.array(FORMAT),
            input_names=np.array(WRENCH_NAMES),
            output_index=self.output_index,
            X=self.X,
            lengthscale=self.lengthscale,
            signal_variance=self.signal_variance,
            noise_variance=self.noise_variance,
            mean=self.mean,
            alpha=self.alpha,
            cholesky=self.cholesky,
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> GPModel:
        """Read and validate a model file written by :meth:`save`.

        Raises
        ------
        ParameterError
            The file is missing, not an NPZ archive, truncated, has a wrong format tag, a
            missing or unknown field, or a field that violates its constraint; the error names
            ``PATH:FIELD``.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as archive:
                data = {key: archive[key] for key in archive.files}
        except FileNotFoundError:
            raise ParameterError(str(path), "file not found") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ParameterError(str(path), f"is not a readable NPZ model file ({exc})") from None
        for key in FILE_FIELDS:
            if key not in data:
                raise ParameterError(f"{path}:{key}", f"is required ({FILE_FIELDS[key]})")
        for key in data:
            if key not in FILE_FIELDS:
                raise ParameterError(f"{path}:{key}", f"is not a field of {FORMAT}")
        tag = data["format"]
        if tag.shape != () or tag.dtype.kind != "U" or str(tag) != FORMAT:
            raise ParameterError(f"{path}:format", f"must be {FORMAT!r} (got {tag!r})")
        names = data["input_names"]
        if names.dtype.kind != "U" or tuple(names.tolist()) != WRENCH_NAMES:
            raise ParameterError(f"{path}:input_names", f"must be {' '.join(WRENCH_NAMES)}")
        try:
            return cls(**{key: data[key] for key in FILE_FIELDS if key not in ("format",
                                                                                "input_names")})
        except ParameterError as exc:
            raise ParameterError(f"{path}:{exc.field}", exc.constraint) from None


# -- CasADi Functions --------------------------------------------------------------------------


def _kernel_rows(model: GPModel, xi: ca.MX) -> ca.MX:
    """``(n_out, N)`` MX of ``k_l(xi, X)``: one matrix expression for all points and outputs."""
    n = model.n_points
    diff = ca.repmat(xi, 1, n) - ca.DM(model.X.T)
    scaled = ca.mtimes(ca.DM(1.0 / model.lengthscale**2), diff * diff)
    return ca.mtimes(ca.diag(ca.DM(model.signal_variance)), ca.exp(-0.5 * scaled))


def _mean_expression(model: GPModel, xi: ca.MX) -> ca.MX:
    k = _kernel_rows(model, xi)
    return ca.DM(model.mean) + ca.sum2(k * ca.DM(model.alpha))


def _variance_expression(model: GPModel, xi: ca.MX) -> ca.MX:
    k = _kernel_rows(model, xi)
    rows = []
    identity = np.eye(model.n_points)
    for out in range(model.n_outputs):
        # L^-1 as a constant: one matrix-vector product per output instead of N^2 scalar nodes.
        inverse = scipy.linalg.solve_triangular(model.cholesky[out], identity, lower=True)
        v = ca.mtimes(ca.DM(inverse), k[out, :].T)
        prior = model.signal_variance[out] + model.noise_variance[out]
        rows.append(prior - ca.sumsqr(v))
    return ca.vertcat(*rows)


def _local_variance_expression(model: GPModel, xi: ca.MX, points: int) -> ca.MX:
    """(5.13) conditioned on the ``points`` training points of largest ``k_l(xi, x_i)``.

    The points are picked one at a time, the largest remaining kernel value each (ties to the
    lower index: the equal one of the highest rank ``N - i``), as one-hot vectors, so the
    expression holds the training inputs and no ``N x N`` constant; their kernel matrix is
    one matrix expression.
    """
    k = _kernel_rows(model, xi)
    m = min(int(points), model.n_points)
    inputs = ca.MX(ca.DM(model.X.T))  # one constant, however many points are picked
    rank = ca.MX(ca.DM(np.arange(model.n_points, 0, -1, dtype=float)))
    rows = []
    for out in range(model.n_outputs):
        row = k[out, :].T
        remaining, picked = row, []
        for _ in range(m):
            tied = (remaining >= ca.mmax(remaining)) * rank
            first = tied >= ca.mmax(tied)
            picked.append(first)
            remaining = remaining - first * (remaining + 1.0)  # kernel values are >= 0
        onehot = ca.horzcat(*picked)
        scaled = ca.mtimes(ca.diag(ca.DM(1.0 / model.lengthscale[out])), ca.mtimes(inputs, onehot))
        inner = ca.mtimes(scaled.T, scaled)
        norms = ca.diag(inner)
        squared = ca.repmat(norms, 1, m) + ca.repmat(norms.T, m, 1) - 2 * inner
        sf2 = float(model.signal_variance[out])
        gram = sf2 * ca.exp(-0.5 * squared) + float(model.noise_variance[out]) * ca.MX.eye(m)
        k_s = ca.mtimes(onehot.T, row)
        rows.append(sf2 + float(model.noise_variance[out]) - ca.dot(k_s, ca.solve(gram, k_s)))
    return ca.vertcat(*rows)


def posterior_mean(model: GPModel) -> ca.Function:
    """CasADi Function ``gp_mean(xi[6]) -> mu[n_out]``, the posterior mean (5.12).

    Examples
    --------
    >>> import numpy as np
    >>> X = np.random.default_rng(1).normal(size=(10, 6))
    >>> model = GPModel.from_data(X, X[:, :2], output_index=[3, 4],
    ...                           lengthscale=np.ones((2, 6)), signal_variance=[1.0, 1.0],
    ...                           noise_variance=[0.01, 0.01], mean=[0.0, 0.0])
    >>> mu = np.asarray(posterior_mean(model)(X[0])).ravel()
    >>> bool(np.allclose(mu, model.predict(X[0])[0][0], rtol=0, atol=1e-12))
    True
    """
    xi = ca.MX.sym("xi", len(WRENCH_NAMES))
    return ca.Function("gp_mean", [xi], [_mean_expression(model, xi)], ["xi"], ["mu"])


def posterior_variance(model: GPModel, local_points: int | None = None) -> ca.Function:
    """CasADi Function ``gp_variance(xi[6]) -> var[n_out]``, the variance (5.13), noise included.

    Parameters
    ----------
    model
        The GP model.
    local_points
        ``None``: the exact variance, with the ``N x N`` factor ``L^-1`` of each output as a
        constant. ``M``: the local variance, (5.13) conditioned on the ``M`` training points
        with the largest kernel value at ``xi`` (as
        :func:`omnispin.solvers.compensation.local_variance` computes it: an upper bound of the
        exact variance, equal to it for ``M >= N``), whose Function holds the training inputs
        only -- for flight computers, where ``N x N`` constants do not fit.

    Raises
    ------
    ParameterError
        If ``local_points`` is not a positive integer.

    Examples
    --------
    Small at a training point (noise ``s^2 = 0.01`` plus as much again), the prior
    ``sf^2 + s^2`` far from the data, and equal to :meth:`GPModel.predict`:

    >>> import numpy as np
    >>> X = np.random.default_rng(1).normal(size=(10, 6))
    >>> model = GPModel.from_data(X, X[:, :2], output_index=[3, 4],
    ...                           lengthscale=np.ones((2, 6)), signal_variance=[1.0, 1.0],
    ...                           noise_variance=[0.01, 0.01], mean=[0.0, 0.0])
    >>> var = posterior_variance(model)
    >>> np.asarray(var(X[0])).ravel().round(4).tolist()
    [0.0199, 0.0199]
    >>> np.asarray(var(100 * np.ones(6))).ravel().round(4).tolist()
    [1.01, 1.01]
    >>> bool(np.allclose(np.asarray(var(X[3])).ravel(), model.predict(X[3])[1][0], atol=1e-12))
    True

    The local variance with all ten points is the exact one; with three, an upper bound:

    >>> xi = 0.5 * np.ones(6)
    >>> exact = np.asarray(var(xi)).ravel()
    >>> bool(np.allclose(np.asarray(posterior_variance(model, 10)(xi)).ravel(), exact))
    True
    >>> bool(np.all(np.asarray(posterior_variance(model, 3)(xi)).ravel() >= exact))
    True
    """
    xi = ca.MX.sym("xi", len(WRENCH_NAMES))
    if local_points is None:
        return ca.Function("gp_variance", [xi], [_variance_expression(model, xi)], ["xi"],
                           ["var"])  # fmt: skip
    if isinstance(local_points, bool) or not isinstance(local_points, (int, np.integer)) or (
            local_points < 1):
        raise ParameterError("local_points", f"must be a positive integer (got {local_points!r})")
    return ca.Function("gp_variance_local", [xi],
                       [_local_variance_expression(model, xi, int(local_points))], ["xi"],
                       ["var"])  # fmt: skip


def posterior_mean_jacobian(model: GPModel) -> ca.Function:
    """CasADi Function ``gp_mean_jacobian(xi) -> (mu, jac_mu)``; ``jac_mu`` (n_out x 6) by AD.

    Examples
    --------
    The AD Jacobian equals the analytic :meth:`GPModel.mean_jacobian` and a central difference:

    >>> import numpy as np
    >>> X = np.random.default_rng(1).normal(size=(10, 6))
    >>> model = GPModel.from_data(X, X[:, :2], output_index=[3, 4],
    ...                           lengthscale=np.ones((2, 6)), signal_variance=[1.0, 1.0],
    ...                           noise_variance=[0.01, 0.01], mean=[0.0, 0.0])
    >>> mu, jac = posterior_mean_jacobian(model)(X[0])
    >>> jac = np.asarray(jac)
    >>> jac.shape, bool(np.allclose(jac, model.mean_jacobian(X[0])[1], rtol=0, atol=1e-12))
    ((2, 6), True)
    >>> h, e = 1e-6, np.eye(6)[2]
    >>> fd = (model.predict(X[0] + h * e)[0] - model.predict(X[0] - h * e)[0]).ravel() / (2 * h)
    >>> bool(np.allclose(jac[:, 2], fd, atol=1e-7))
    True
    """
    xi = ca.MX.sym("xi", len(WRENCH_NAMES))
    mu = _mean_expression(model, xi)
    return ca.Function(
        "gp_mean_jacobian", [xi], [mu, ca.jacobian(mu, xi)], ["xi"], ["mu", "jac_mu"]
    )


def posterior_variance_jacobian(model: GPModel) -> ca.Function:
    """CasADi Function ``gp_variance_jacobian(xi) -> (var, jac_var)``; ``jac_var`` by AD.

    Examples
    --------
    The AD Jacobian against central differences of :meth:`GPModel.predict`'s variance:

    >>> import numpy as np
    >>> X = np.random.default_rng(1).normal(size=(10, 6))
    >>> model = GPModel.from_data(X, X[:, :2], output_index=[3, 4],
    ...                           lengthscale=np.ones((2, 6)), signal_variance=[1.0, 1.0],
    ...                           noise_variance=[0.01, 0.01], mean=[0.0, 0.0])
    >>> xi, h = np.array([0.3, -0.2, 0.1, 0.5, 0.0, -0.4]), 1e-6
    >>> var, jac = posterior_variance_jacobian(model)(xi)
    >>> fd = np.column_stack([model.predict(xi + h * e)[1][0] - model.predict(xi - h * e)[1][0]
    ...                       for e in np.eye(6)]) / (2 * h)
    >>> np.asarray(jac).shape, bool(np.allclose(np.asarray(jac), fd, atol=1e-7))
    ((2, 6), True)
    """
    xi = ca.MX.sym("xi", len(WRENCH_NAMES))
    var = _variance_expression(model, xi)
    return ca.Function(
        "gp_variance_jacobian", [xi], [var, ca.jacobian(var, xi)], ["xi"], ["var", "jac_var"]
    )
