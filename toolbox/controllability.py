"""Controllability and stabilizability of LTI pairs by the Popov-Belevitch-Hautus test.

The thesis (footnote 2 of Part A) calls a pair (A, B) *controllable* if every initial state
can be steered to zero in finite time and *stabilizable* if it can be made to converge to zero.
By the PBH test, (A, B) is controllable iff ``[lambda I - A, B]`` has full row rank for every
eigenvalue ``lambda`` of A, and stabilizable iff this holds for every eigenvalue with
``Re(lambda) >= 0``.

Numerical choices (both are arguments):

* **Rank.** The rank of a test matrix is the number of its singular values above
  ``rtol`` times the largest one (default :data:`RANK_RTOL`).
* **Eigenvalue clusters.** Eigenvalues of a defective matrix (a Jordan block of size k) are
  computed with errors of order ``eps**(1/k)``, which can make an uncontrollable mode look
  controllable. Computed eigenvalues closer than ``cluster_tol * max(1, |lambda|)`` (default
  :data:`CLUSTER_TOL`) *and* with nearly parallel eigenvectors (``|v_i^H v_j| >= 1 -``
  :data:`PARALLEL_TOL`), which is how a Jordan block shows up numerically, are merged and tested
  at their mean (accurate to rounding error, as the trace of a block is) and at each member;
  the smallest rank counts. Close but distinct eigenvalues have independent eigenvectors and
  are tested separately, so a distinct eigenvalue next to a multiple one does not pull the
  test point off either.
* **Imaginary axis.** A mode counts as stable when the cluster mean has
  ``Re(lambda) < -axis_tol * max(1, |lambda|)`` (default :data:`AXIS_TOL`); modes on the
  imaginary axis up to that tolerance (like the Monospinner's 0 and ``+-omega_bar i``) are
  not.

python-control does not offer a PBH test (only the controllability matrix, whose rank is
numerically unreliable for lightly damped, widely scaled systems), so it is written here; the
tests check it against ``control.ctrb`` on well-conditioned examples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "AXIS_TOL",
    "CLUSTER_TOL",
    "PARALLEL_TOL",
    "RANK_RTOL",
    "ModeTest",
    "PBHResult",
    "cluster_eigenvalues",
    "is_stable_eigenvalue",
    "numerical_rank",
    "pbh_test",
]

RANK_RTOL = 1e-10
CLUSTER_TOL = 1e-3
PARALLEL_TOL = 1e-3
AXIS_TOL = 1e-6


@dataclass(frozen=True)
class ModeTest:
    """PBH test at one (clustered) eigenvalue.

    Examples
    --------
    A double integrator pushed on its position only: its Jordan block at 0 is one mode of
    multiplicity 2 whose test matrix ``[0 I - A, B]`` has rank 1; pushed on its velocity, the
    test matrix has full rank:

    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [0.0, 0.0]])
    >>> (mode,) = pbh_test(A, [[1.0], [0.0]]).modes
    >>> mode.eigenvalue, mode.multiplicity, mode.rank, mode.size, mode.full_rank
    (0j, 2, 1, 2, False)
    >>> pbh_test(A, [[0.0], [1.0]]).modes[0].full_rank
    True
    """

    eigenvalue: complex
    multiplicity: int
    rank: int
    size: int  #: number of rows: full rank means ``rank == size``
    sigma_ratio: float  #: smallest over largest singular value of the test matrix

    @property
    def full_rank(self) -> bool:
        """Whether the test matrix has full row rank (the mode is controllable)."""
        return self.rank == self.size


@dataclass(frozen=True)
class PBHResult:
    """Outcome of the PBH test for every eigenvalue of A.

    Examples
    --------
    An undamped oscillator the input does not reach, beside a stable forced mode: its modes
    at ``+-i`` are uncontrollable and, on the imaginary axis, not stable, so the pair is not
    stabilizable; with damping the same modes are uncontrollable but stable:

    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    >>> B = np.array([[0.0], [0.0], [1.0]])
    >>> result = pbh_test(A, B)
    >>> len(result.modes), [m.eigenvalue for m in result.uncontrollable_modes]
    (3, [1j, -1j])
    >>> result.controllable, result.stabilizable
    (False, False)
    >>> A[1, 1] = -0.2
    >>> result = pbh_test(A, B)
    >>> result.controllable, result.stabilizable, len(result.uncontrollable_modes)
    (False, True, 2)
    """

    modes: tuple[ModeTest, ...]
    controllable: bool
    stabilizable: bool

    @property
    def uncontrollable_modes(self) -> tuple[ModeTest, ...]:
        """The modes whose test matrix is rank deficient."""
        return tuple(m for m in self.modes if not m.full_rank)


def numerical_rank(matrix: np.ndarray, rtol: float = RANK_RTOL) -> tuple[int, float]:
    """Rank by singular values above ``rtol * sigma_max``; also return ``sigma_min/sigma_max``.

    ``sigma_min`` is the ``min(rows, cols)``-th singular value, so the ratio measures the
    distance to rank deficiency.

    Examples
    --------
    >>> import numpy as np
    >>> numerical_rank(np.array([[1.0, 2.0], [2.0, 4.0]]))[0]  # second row = 2 x first
    1
    >>> numerical_rank(np.diag([1.0, 1e-12])), numerical_rank(np.diag([1.0, 1e-12]), rtol=1e-14)
    ((1, 1e-12), (2, 1e-12))
    >>> numerical_rank(np.zeros((2, 3)))
    (0, 0.0)
    """
    sigma = np.linalg.svd(np.asarray(matrix), compute_uv=False)
    if sigma.size == 0 or sigma[0] == 0.0:
        return 0, 0.0
    return int(np.sum(sigma > rtol * sigma[0])), float(sigma[-1] / sigma[0])


def cluster_eigenvalues(
    eigenvalues: np.ndarray,
    eigenvectors: np.ndarray,
    cluster_tol: float = CLUSTER_TOL,
    parallel_tol: float = PARALLEL_TOL,
) -> list[tuple[complex, list[complex]]]:
    """Merge the computed copies of defective eigenvalues; return ``(mean, members)`` pairs.

    Two computed eigenvalues belong together when they are within ``cluster_tol`` (relative)
    and their unit eigenvectors are parallel to within ``parallel_tol``; clusters are closed
    under this relation.

    Examples
    --------
    A 3x3 Jordan block at 2 perturbed by 1e-12 has computed eigenvalues 1e-4 apart
    (``eps**(1/3)``); they form one cluster whose mean is 2 to rounding error. Distinct
    eigenvalues just as close, with independent eigenvectors, stay apart:

    >>> import numpy as np
    >>> J = np.array([[2.0, 1.0, 0.0], [0.0, 2.0, 1.0], [1e-12, 0.0, 2.0]])
    >>> lam, vec = np.linalg.eig(J)
    >>> bool(np.abs(lam - 2.0).min() > 1e-5)
    True
    >>> [(round(mean.real, 9), len(members)) for mean, members in cluster_eigenvalues(lam, vec)]
    [(2.0, 3)]
    >>> lam, vec = np.linalg.eig(np.diag([2.0, 2.0001]))
    >>> len(cluster_eigenvalues(lam, vec))
    2
    """
    lam = np.asarray(eigenvalues, dtype=complex)
    vec = np.asarray(eigenvectors, dtype=complex)
    vec = vec / np.linalg.norm(vec, axis=0)
    n = lam.size
    close = np.abs(lam[:, None] - lam[None, :]) <= cluster_tol * np.maximum(1.0, np.abs(lam))
    parallel = np.abs(vec.conj().T @ vec) >= 1.0 - parallel_tol
    linked = close & parallel
    unassigned = set(range(n))
    clusters: list[tuple[complex, list[complex]]] = []
    while unassigned:
        frontier = [min(unassigned)]
        members = set(frontier)
        while frontier:
            i = frontier.pop()
            for j in np.flatnonzero(linked[i]):
                if j not in members:
                    members.add(int(j))
                    frontier.append(int(j))
        unassigned -= members
        values = [complex(lam[i]) for i in sorted(members)]
        mean = complex(np.mean(values))
        for k, (other, other_values) in enumerate(clusters):
            if abs(other - mean) <= 1e-12 * max(1.0, abs(mean)):  # same test point
                clusters[k] = (other, other_values + values)
                break
        else:
            clusters.append((mean, values))
    return clusters


def is_stable_eigenvalue(lam: complex, axis_tol: float = AXIS_TOL) -> bool:
    """Whether ``lam`` lies strictly in the open left half-plane (beyond the tolerance).

    Examples
    --------
    Rounding errors on the imaginary axis do not make a mode stable:

    >>> is_stable_eigenvalue(-1.0 + 0j), is_stable_eigenvalue(25.6j)
    (True, False)
    >>> is_stable_eigenvalue(-1e-9 + 25.6j), is_stable_eigenvalue(-1e-9 + 25.6j, axis_tol=1e-12)
    (False, True)
    """
    return lam.real < -axis_tol * max(1.0, abs(lam))


def pbh_test(
    A: np.ndarray,
    B: np.ndarray,
    rtol: float = RANK_RTOL,
    cluster_tol: float = CLUSTER_TOL,
    axis_tol: float = AXIS_TOL,
    parallel_tol: float = PARALLEL_TOL,
) -> PBHResult:
    """PBH controllability and stabilizability test of the pair (A, B).

    Parameters
    ----------
    A, B
        System and input matrices, shapes (n, n) and (n, m).
    rtol
        Relative singular-value tolerance of the rank decision.
    cluster_tol
        Relative tolerance for merging repeated eigenvalues.
    axis_tol
        Relative tolerance of the imaginary axis.
    parallel_tol
        Tolerance on ``1 - |cos(angle)|`` between eigenvectors of one cluster.

    Returns
    -------
    PBHResult
        Per-eigenvalue ranks and the controllable / stabilizable verdicts.

    Examples
    --------
    The verdicts agree with the rank of python-control's controllability matrix: the
    double integrator is controllable; with an input acting on the stable mode only, the
    unstable mode at 2 is uncontrollable and the pair not even stabilizable:

    >>> import control
    >>> import numpy as np
    >>> A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    >>> result = pbh_test(A, B)
    >>> result.controllable, int(np.linalg.matrix_rank(control.ctrb(A, B)))
    (True, 2)
    >>> A, B = np.diag([-1.0, 2.0]), np.array([[1.0], [0.0]])
    >>> result = pbh_test(A, B)
    >>> result.controllable, result.stabilizable, int(np.linalg.matrix_rank(control.ctrb(A, B)))
    (False, False, 1)
    >>> [(m.eigenvalue, m.rank, m.size) for m in result.uncontrollable_modes]
    [((2+0j), 1, 2)]
    >>> pbh_test(np.diag([2.0, -1.0]), np.array([[1.0], [0.0]])).stabilizable  # stable one lost
    True
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n = A.shape[0]
    eigenvalues, eigenvectors = np.linalg.eig(A)
    clusters = cluster_eigenvalues(eigenvalues, eigenvectors, cluster_tol, parallel_tol)
    # one batched SVD over every test point: each cluster's mean and its members
    points, owner = [], []
    for k, (lam, members) in enumerate(clusters):
        points += [lam, *members]
        owner += [k] * (1 + len(members))
    mu = np.array(points)[:, None, None]
    tests = np.concatenate(
        [mu * np.eye(n) - A, np.broadcast_to(B, (len(points), *B.shape))], axis=2
    )
    sigma = np.linalg.svd(tests, compute_uv=False)
    ranks = np.sum(sigma > rtol * sigma[:, :1], axis=1)
    ratios = sigma[:, -1] / sigma[:, 0]
    owner = np.array(owner)
    modes = []
    for k, (lam, members) in enumerate(clusters):
        if abs(lam.imag) <= axis_tol * max(1.0, abs(lam)):
            lam = complex(lam.real, 0.0)
        mine = np.flatnonzero(owner == k)
        worst = mine[np.lexsort((ratios[mine], ranks[mine]))[0]]
        modes.append(ModeTest(lam, len(members), int(ranks[worst]), n, float(ratios[worst])))
    controllable = all(m.full_rank for m in modes)
    stabilizable = all(m.full_rank or is_stable_eigenvalue(m.eigenvalue, axis_tol) for m in modes)
    return PBHResult(tuple(modes), controllable, stabilizable)
