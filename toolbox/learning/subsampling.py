"""Subsampling flight data to the ``N`` training points of the GPs (thesis section 6.1).

The thesis picks the GP training points from the flight log with k-medoids on the squared
Euclidean distance between the inputs (wrench commands), using PyClustering. PyClustering is no
longer maintained (last release 2020, no wheels for current Python versions), so this module uses
the ``kmedoids`` package instead: the FasterPAM algorithm of Schubert and Rousseeuw (2021), a
maintained Rust implementation with the O(k) swap improvement, which returns the same kind of
solution (a local optimum of the PAM objective) much faster.
"""

from __future__ import annotations

import kmedoids
import numpy as np
import scipy.spatial.distance
from numpy.typing import ArrayLike
from omnispin.toolbox.params import ParameterError

__all__ = ["subsample_kmedoids"]


def subsample_kmedoids(
    inputs: ArrayLike,
    n_points: int = 100,
    *,
    scale: ArrayLike | None = None,
    max_candidates: int = 5000,
    seed: int = 0,
) -> np.ndarray:
    """Indices of ``n_points`` medoids of ``inputs`` (k-medoids, squared Euclidean distance).

    Parameters
    ----------
    inputs
        ``(n, d)`` samples, e.g. the wrench commands ``W_cmd`` of a flight.
    n_points
        Number of medoids ``N`` (the thesis found 100 sufficient for its trajectory).
    scale
        Optional ``(d,)`` positive divisors applied to the columns before the distances are
        computed; ``None`` uses the raw inputs as the thesis does (forces in N and torques in
        N m, so the forces dominate the distance).
    max_candidates
        At most this many samples enter the ``n x n`` dissimilarity matrix; longer logs are first
        thinned to evenly spaced samples (a flight log is ordered in time), which bounds the
        memory to ``8 max_candidates^2`` bytes.
    seed
        Seed of FasterPAM's random initialisation.

    Returns
    -------
    numpy.ndarray
        Sorted indices into ``inputs`` of the medoids (all indices when ``n <= n_points``):
        the training inputs ``X`` of the GP posterior (5.12)-(5.13). The indices are distinct,
        the rows they point to need not be: with fewer distinct rows than ``n_points`` some
        medoids repeat a row (as a GP's training set may).

    Raises
    ------
    ParameterError
        If ``inputs`` is not a finite ``(n, d)`` array with ``n >= 1``, ``n_points`` not an
        integer >= 1, ``max_candidates < n_points`` or ``scale`` not ``d`` finite numbers > 0;
        the error names the argument.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> centres = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    >>> samples = np.vstack([c + 0.1 * rng.normal(size=(50, 2)) for c in centres])
    >>> idx = subsample_kmedoids(samples, 3)
    >>> (np.round(samples[idx]) + 0.0).tolist()
    [[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]]
    """
    data = np.asarray(inputs, dtype=float)
    if data.ndim != 2 or data.shape[0] < 1:
        raise ParameterError("inputs", f"must have shape (n, d) with n >= 1 (got {data.shape})")
    if not np.all(np.isfinite(data)):
        raise ParameterError("inputs", "must be finite")
    if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 1:
        raise ParameterError("n_points", f"must be an integer >= 1 (got {n_points!r})")
    if max_candidates < n_points:
        raise ParameterError("max_candidates", f"must be >= n_points = {n_points}")
    if scale is not None:
        divisor = np.asarray(scale, dtype=float)
        if divisor.shape != (data.shape[1],) or not np.all(np.isfinite(divisor) & (divisor > 0)):
            raise ParameterError("scale", f"must be {data.shape[1]} finite numbers > 0")
        data = data / divisor
    n = data.shape[0]
    if n <= n_points:
        return np.arange(n)
    candidates = np.arange(n)
    if n > max_candidates:
        candidates = np.unique(np.linspace(0, n - 1, max_candidates).round().astype(int))
    dissimilarity = scipy.spatial.distance.cdist(
        data[candidates], data[candidates], "sqeuclidean"
    )
    result = kmedoids.fasterpam(dissimilarity, int(n_points), random_state=seed, n_cpu=1)
    return np.sort(candidates[np.asarray(result.medoids, dtype=int)])
