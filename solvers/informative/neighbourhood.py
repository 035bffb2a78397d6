"""The estimated task neighbourhood (6.13) and the Monte Carlo informative cost (6.14).

The informative cost (6.10) integrates the posterior variance over the neighbourhood
``Z_Delta`` (6.9) of the inputs of perfect task tracking. Those inputs are unknown, so the
neighbourhood is estimated from ``M`` simulated task runs with residuals sampled from the
model (6.12): every input ``z`` within ``epsilon`` of a simulated task input (6.13). For the
Omav the GP input is the wrench command (Part B2 section 4: the residual does not depend on
the state), so ``z = W_cmd`` in R^6.

**Norm.** Forces [N] and torques [N m] are not comparable, so the distance is the weighted
norm the thesis allows (footnote to (6.9)), ``||(z - z') / scale||``; :func:`kernel_scale`
gives the geometric mean over the outputs of the GP's lengthscales per input, so one unit
of distance is about one lengthscale, the distance over which data informs the model.
**Epsilon.** "heuristically tuned by simulation computing the average distance between the
commanded wrench and the achieved wrench" (section 5.1): :func:`epsilon_from_runs`.

**Monte Carlo points (6.14).** The thesis samples the state and input spaces uniformly and
keeps the points within epsilon. A six-dimensional box around a thin tube would reject almost
every point, so :meth:`TaskNeighbourhood.sample` samples the same uniform distribution on the
union of balls by importance sampling from a proposal that covers it. The simulated inputs
are spread very unevenly (a trajectory that dwells gives thousands of nearly equal inputs), so
the proposal draws its ball centres from a *net* of them, a subset no two of which are within
``rho = NET_SPACING epsilon`` of each other and within ``rho`` of which every input lies
(greedy, SciPy's k-d tree): a net centre uniformly, a point uniformly in its ball of radius
``epsilon + rho`` (these balls cover the neighbourhood), kept if it lies in the neighbourhood,
and the self-normalised weight ``1 / m(z)``, ``m(z)`` the number of enlarged balls containing
``z``. The weighted average is the average over the union with uniform density, ``(1/V)
integral sigma^2``, i.e. (6.14) up to the constant ``V`` that the thesis notes can be omitted.
Drawing the centres among all the inputs instead gives the same expectation, but the weights
then range over the inputs' multiplicities, and a few points carry most of the weight (their
effective number, :func:`effective_points`, is ``docs/informative.md``'s measure).

Examples
--------
>>> import numpy as np
>>> line = np.c_[np.linspace(0, 1, 50), np.zeros((50, 5))]
>>> hood = TaskNeighbourhood(line, scale=np.ones(6), epsilon=0.1)
>>> bool(hood.contains(line).all()), bool(hood.contains(np.full((1, 6), 0.5)).any())
(True, False)
>>> points, weights = hood.sample(200, seed=0)
>>> bool(hood.contains(points).all()), round(float(weights.sum()), 12)
(True, 1.0)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.spatial
from numpy.typing import ArrayLike
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.gp import GPModel
from omnispin.symbolic.gp_sample import N_INPUTS

__all__ = [
    "NET_SPACING",
    "TaskNeighbourhood",
    "effective_points",
    "epsilon_from_runs",
    "informative_cost",
    "kernel_scale",
]

#: Spacing of the sampling proposal's net of centres, relative to ``epsilon``: every proposal
#: ball (radius ``(1 + NET_SPACING) epsilon``) holds its centre's own ball, so at least
#: ``(1 + NET_SPACING)^-6`` (0.26) of the proposals are kept.
NET_SPACING = 0.25
#: Proposal rounds :meth:`TaskNeighbourhood.sample` draws at most (each ``4 n`` proposals;
#: with the acceptance bound above, the chance of needing more is below ``1e-50``).
MAX_PROPOSAL_ROUNDS = 100


def kernel_scale(model: GPModel) -> np.ndarray:
    """Per-input divisors of the neighbourhood's norm: the geometric mean of the lengthscales.

    Examples
    --------
    Two outputs with lengthscales 1 and 4 on every input: ``sqrt(1 * 4) = 2``.

    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> X = np.random.default_rng(0).normal(size=(10, 6))
    >>> model = GPModel.from_data(X, np.zeros((10, 2)), output_index=[3, 4],
    ...                           lengthscale=[np.ones(6), np.full(6, 4.0)],
    ...                           signal_variance=[1.0, 1.0], noise_variance=[1e-2, 1e-2],
    ...                           mean=[0.0, 0.0])
    >>> kernel_scale(model).round(12).tolist()
    [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]
    """
    return np.exp(np.mean(np.log(np.asarray(model.lengthscale)), axis=0))


def epsilon_from_runs(
    wrench_cmd: Sequence[np.ndarray], wrench_achieved: Sequence[np.ndarray], scale: ArrayLike
) -> float:
    """The mean weighted distance between commanded and achieved wrench over simulated runs.

    Examples
    --------
    Two runs whose achieved wrench is 0.3 N off in ``F_x`` at every sample:

    >>> import numpy as np
    >>> commanded = [np.zeros((4, 6)), np.ones((3, 6))]
    >>> achieved = [c + np.array([0.3, 0, 0, 0, 0, 0]) for c in commanded]
    >>> round(epsilon_from_runs(commanded, achieved, np.ones(6)), 12)
    0.3
    >>> round(epsilon_from_runs(commanded, achieved, np.full(6, 2.0)), 12)  # in units of 2 N
    0.15
    """
    scale = np.asarray(scale, dtype=float)
    distances = [
        np.linalg.norm((np.asarray(c) - np.asarray(a)) / scale, axis=1)
        for c, a in zip(wrench_cmd, wrench_achieved, strict=True)
    ]
    return float(np.mean(np.concatenate(distances)))


class TaskNeighbourhood:
    """The inputs within ``epsilon`` of simulated task inputs, in a weighted norm (6.13).

    Parameters
    ----------
    centres
        ``(n, 6)`` simulated task inputs ``W_cmd`` of the ``M`` runs (rows of all runs).
    scale
        ``(6,)`` positive divisors of the norm (:func:`kernel_scale`).
    epsilon
        The radius, in units of ``scale``.

    Examples
    --------
    With forces scaled by 10 N and torques by 1 N m, 0.9 N of force is within ``epsilon =
    0.1`` of the centre but 0.9 N m of torque is not:

    >>> import numpy as np
    >>> hood = TaskNeighbourhood(np.zeros((1, 6)), scale=[10, 10, 10, 1, 1, 1], epsilon=0.1)
    >>> hood.contains([[0.9, 0, 0, 0, 0, 0], [0, 0, 0, 0.9, 0, 0]]).tolist()
    [True, False]
    >>> pair = TaskNeighbourhood([[0, 0, 0, 0, 0, 0], [0.1, 0, 0, 0, 0, 0]], np.ones(6), 0.1)
    >>> pair.multiplicity([[0.05, 0, 0, 0, 0, 0], [0.15, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0]])
    array([2, 1, 0])
    >>> TaskNeighbourhood(np.zeros((1, 6)), np.ones(6), epsilon=0.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: epsilon: must be finite and > 0 (got 0.0)
    """

    def __init__(self, centres: ArrayLike, scale: ArrayLike, epsilon: float) -> None:
        centres = np.atleast_2d(np.asarray(centres, dtype=float))
        if centres.ndim != 2 or centres.shape[1] != N_INPUTS or centres.shape[0] < 1:
            raise ParameterError("centres", f"must have shape (n, 6), n >= 1 (got {centres.shape})")
        if not np.all(np.isfinite(centres)):
            raise ParameterError("centres", "must be finite")
        scale = np.asarray(scale, dtype=float)
        if scale.shape != (N_INPUTS,) or not np.all(np.isfinite(scale) & (scale > 0)):
            raise ParameterError("scale", "must be 6 finite numbers > 0")
        if not (isinstance(epsilon, (int, float, np.number)) and np.isfinite(epsilon)
                and epsilon > 0):  # fmt: skip
            raise ParameterError("epsilon", f"must be finite and > 0 (got {epsilon})")
        self.centres = centres
        self.scale = scale
        self.epsilon = float(epsilon)
        self._tree = scipy.spatial.cKDTree(centres / scale)
        self._net = scipy.spatial.cKDTree(self._net_centres(NET_SPACING * self.epsilon))

    def _net_centres(self, rho: float) -> np.ndarray:
        """Scaled centres, no two within ``rho``, every centre within ``rho`` of one (greedy)."""
        scaled = self._tree.data
        covered = np.zeros(scaled.shape[0], dtype=bool)
        net = []
        for i in range(scaled.shape[0]):
            if not covered[i]:
                net.append(i)
                covered[self._tree.query_ball_point(scaled[i], rho)] = True
        return scaled[net]

    def contains(self, z: ArrayLike) -> np.ndarray:
        """Whether each row of ``z`` is within ``epsilon`` of a centre, ``(n,)`` bool."""
        z = np.atleast_2d(np.asarray(z, dtype=float)) / self.scale
        distance, _ = self._tree.query(z, k=1)
        return distance <= self.epsilon * (1 + 1e-12)

    def multiplicity(self, z: ArrayLike) -> np.ndarray:
        """The number of centres within ``epsilon`` of each row of ``z``."""
        z = np.atleast_2d(np.asarray(z, dtype=float)) / self.scale
        return np.asarray(
            self._tree.query_ball_point(z, self.epsilon * (1 + 1e-12), return_length=True)
        )

    def sample(self, n: int, seed: int | None = 0) -> tuple[np.ndarray, np.ndarray]:
        """``n`` Monte Carlo points of the union of balls and their weights (summing to 1).

        Importance sampling (module docstring): a centre of the net drawn uniformly, a point
        drawn uniformly in its ball of radius ``(1 + NET_SPACING) epsilon``, kept if it lies in
        the neighbourhood; its weight ``1 / m(z)``, ``m(z)`` the number of those balls holding
        it, undoes the proposal's over-representation of regions covered by several, so
        weighted averages are averages with uniform density over the union.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ParameterError("n", f"must be an integer >= 1 (got {n!r})")
        rng = np.random.default_rng(seed)
        net = self._net.data
        radius = (1.0 + NET_SPACING) * self.epsilon
        kept: list[np.ndarray] = []
        count = 0
        for _ in range(MAX_PROPOSAL_ROUNDS):
            centre = net[rng.integers(0, net.shape[0], size=4 * n)]
            direction = rng.standard_normal((4 * n, N_INPUTS))
            direction /= np.linalg.norm(direction, axis=1, keepdims=True)
            z = centre + radius * rng.uniform(size=(4 * n, 1)) ** (1.0 / N_INPUTS) * direction
            distance, _ = self._tree.query(z, k=1)
            z = z[distance <= self.epsilon * (1 + 1e-12)]
            kept.append(z)
            count += z.shape[0]
            if count >= n:
                break
        else:  # pragma: no cover - the acceptance bound makes this practically impossible
            raise RuntimeError("the neighbourhood's proposal kept too few points")
        points = np.vstack(kept)[:n]
        multiplicity = self._net.query_ball_point(points, radius * (1 + 1e-12), return_length=True)
        weights = 1.0 / np.maximum(np.asarray(multiplicity), 1)
        return points * self.scale, weights / weights.sum()


def effective_points(weights: ArrayLike) -> float:
    """The effective number of Monte Carlo points of self-normalised weights, ``1 / sum w^2``.

    Kish's effective sample size ``(sum w)^2 / sum w^2``: the number of equally weighted
    points whose average has the same variance; ``len(weights)`` for equal weights.

    Examples
    --------
    >>> effective_points([0.25, 0.25, 0.25, 0.25])
    4.0
    >>> round(effective_points([0.7, 0.1, 0.1, 0.1]), 3)  # 1 / (0.49 + 3 * 0.01)
    1.923
    """
    w = np.asarray(weights, dtype=float)
    return float(w.sum() ** 2 / np.sum(w * w))


def informative_cost(variance: np.ndarray, weights: np.ndarray) -> float:
    """The Monte Carlo informative cost (6.14) from the posterior variance at the points.

    Parameters
    ----------
    variance
        ``(S, n_out)`` posterior variance of every modelled output at the Monte Carlo points.
    weights
        ``(S,)`` their weights (:meth:`TaskNeighbourhood.sample`, summing to 1).

    Returns
    -------
    float
        ``sum_j w_j sum_l sigma_l^2(z_j)``: the variance summed over the outputs, averaged
        over the neighbourhood (the thesis's ``V / S`` sum with ``V`` omitted).

    Examples
    --------
    A variance of 0.02 for each of three outputs at every point costs ``3 * 0.02``:

    >>> import numpy as np
    >>> round(informative_cost(np.full((5, 3), 0.02), np.full(5, 0.2)), 12)
    0.06
    """
    return float(np.asarray(weights) @ np.sum(np.asarray(variance), axis=1))
