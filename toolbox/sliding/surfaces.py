"""Surface maps for aerial sliding (thesis Part C sections 3.4, 4.3-4.5).

Each builder returns a map vector (layout :data:`omnispin.symbolic.contact.MAP`): patches
concatenated along ``z^E`` with their own friction coefficient and height, and a rock-like
terrain. Training and evaluation surfaces come from different builders, as in the thesis:

* flat heterogeneous: training patches draw their friction from :data:`FLAT_TRAINING_MU`;
  the evaluation is whiteboard / sandpaper / whiteboard (:func:`heterogeneous_evaluation`);
* steps: training patches differ in height by 1 cm or 2 cm (:func:`step_training`); the
  evaluation is a 2 cm foam step on a slippery whiteboard (:func:`step_evaluation`);
* rock: training terrain is a random sum of plane waves with friction redrawn from
  :data:`ROCK_TRAINING_MU` every 0.8 m (4 s at 0.2 m/s) (:func:`rock_training`); the
  evaluation rock is a field of Gaussian lumps (papier-mache) with bands of high-friction tape
  and lubricated plastic (:func:`rock_evaluation`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from omnispin.symbolic.contact import MAP, N_BUMPS, N_PATCHES, N_WAVES, flat_map, index

__all__ = [
    "FLAT_TRAINING_MU",
    "ROCK_TRAINING_MU",
    "SANDPAPER_MU",
    "WHITEBOARD_MU",
    "flat_training",
    "heterogeneous_evaluation",
    "patches",
    "rock_evaluation",
    "rock_training",
    "step_evaluation",
    "step_training",
]

#: Training friction coefficients of the flat surfaces (thesis section 4.3).
FLAT_TRAINING_MU: tuple[float, ...] = (0.05, 0.15, 0.25, 0.45, 0.55, 0.62)
#: Training friction coefficients of the rock, redrawn every four seconds (section 4.5).
ROCK_TRAINING_MU: tuple[float, ...] = (0.1, 0.15, 0.45, 0.6, 0.75, 0.9)

#: Evaluation friction of the whiteboard and the sandpaper. Not given in the thesis
#: ("empirically estimated"); plastic on a whiteboard and on fine sandpaper, chosen outside the
#: training set.
WHITEBOARD_MU = 0.12
SANDPAPER_MU = 0.35


def patches(
    boundaries: Sequence[float],
    mus: Sequence[float],
    heights: Sequence[float] | None = None,
    step_width: float = 0.02,
    base: np.ndarray | None = None,
) -> np.ndarray:
    """Map of patches along ``z^E``: patch ``i`` spans ``[boundaries[i-1], boundaries[i])``.

    Parameters
    ----------
    boundaries
        Increasing patch boundaries [m] (at most ``N_PATCHES - 1``).
    mus
        Friction coefficient of each patch (one more than ``boundaries``).
    heights
        Height of each patch towards the vehicle [m] (default flat).
    step_width
        Width of the smoothstep between patch heights [m].
    base
        A map whose terrain (waves, bumps) to keep; default flat.

    Examples
    --------
    >>> from omnispin.toolbox.sliding.surfaces import patches
    >>> from omnispin.symbolic.contact import surface
    >>> m = patches([1.0], [0.1, 0.6], [0.0, 0.02])
    >>> [round(float(v), 3) for v in surface()([0.0, 2.0], m)[::2]]
    [0.02, 0.6]
    """
    b = np.asarray(boundaries, dtype=float)
    mu = np.asarray(mus, dtype=float)
    h = np.zeros(mu.size) if heights is None else np.asarray(heights, dtype=float)
    if b.size > N_PATCHES - 1 or mu.size != b.size + 1 or h.size != mu.size:
        raise ValueError(f"need at most {N_PATCHES} patches and one more mu/height than bounds")
    if np.any(np.diff(b) <= 0.0):
        raise ValueError("patch boundaries must increase")
    m = flat_map(float(mu[-1]), step_width) if base is None else base.copy()
    i_b, i_h, i_mu = index(MAP, "boundary_1"), index(MAP, "height_0"), index(MAP, "mu_0")
    m[i_b : i_b + N_PATCHES - 1] = 1e6
    m[i_b : i_b + b.size] = b
    m[i_h : i_h + N_PATCHES] = h[-1]
    m[i_h : i_h + h.size] = h
    m[i_mu : i_mu + N_PATCHES] = mu[-1]
    m[i_mu : i_mu + mu.size] = mu
    m[index(MAP, "step_width")] = step_width
    return m


def _random_patches(
    rng: np.random.Generator, z0: float, mus: Sequence[float], length: tuple[float, float],
    count: int = N_PATCHES - 1,
) -> tuple[np.ndarray, np.ndarray]:
    lengths = rng.uniform(*length, count)
    bounds = z0 + np.cumsum(lengths) - lengths[0] * rng.uniform(0.3, 1.0)
    return bounds, rng.choice(np.asarray(mus), count + 1)


def flat_training(rng: np.random.Generator, z0: float, direction: float = 1.0) -> np.ndarray:
    """Flat patches 0.4-1.0 m long with friction drawn from :data:`FLAT_TRAINING_MU`.

    Examples
    --------
    Along a sliding line the wall is flat and every friction coefficient is a training one:

    >>> import numpy as np
    >>> from omnispin.symbolic.contact import surface
    >>> m = flat_training(np.random.default_rng(0), z0=1.0)
    >>> zs = np.linspace(0.0, 8.0, 801)
    >>> h, n, mu = (np.asarray(o) for o in surface().map(zs.size)(np.vstack([0 * zs, zs]), m))
    >>> float(np.abs(h).max()), bool(np.isin(mu.round(6), FLAT_TRAINING_MU).all())
    (0.0, True)
    """
    bounds, mus = _random_patches(rng, 0.0, FLAT_TRAINING_MU, (0.4, 1.0))
    return patches(z0 + direction * bounds if direction > 0 else np.sort(z0 - bounds), mus)


def heterogeneous_evaluation(z0: float, start: float = 0.8, length: float = 0.6) -> np.ndarray:
    """Whiteboard, sandpaper from ``z0 + start`` for ``length`` (3 s at 0.2 m/s), whiteboard.

    Examples
    --------
    >>> from omnispin.symbolic.contact import surface
    >>> m = heterogeneous_evaluation(z0=1.0)
    >>> [round(float(surface()([0.0, z], m)[2]), 3) for z in (1.5, 2.0, 2.6)]
    [0.12, 0.35, 0.12]
    """
    return patches(
        [z0 + start, z0 + start + length], [WHITEBOARD_MU, SANDPAPER_MU, WHITEBOARD_MU]
    )


def step_training(
    rng: np.random.Generator, z0: float, step: float, direction: float = 1.0
) -> np.ndarray:
    """Patches 0.4-1.0 m long whose neighbours differ in height by ``step`` (1 or 2 cm).

    Heights go up or down at random at each boundary (never below the nominal wall); friction
    is drawn from :data:`FLAT_TRAINING_MU`.

    Examples
    --------
    The patch heights of the map differ by exactly one step and are never negative:

    >>> import numpy as np
    >>> from omnispin.symbolic.contact import MAP, N_PATCHES, index
    >>> m = step_training(np.random.default_rng(0), z0=1.0, step=0.02)
    >>> heights = m[index(MAP, "height_0") :][:N_PATCHES]
    >>> np.unique(np.abs(np.diff(heights)).round(9)).tolist(), bool(heights.min() >= 0.0)
    ([0.02], True)
    """
    bounds, mus = _random_patches(rng, 0.0, FLAT_TRAINING_MU, (0.4, 1.0))
    signs = rng.choice([-1.0, 1.0], bounds.size)
    heights = np.zeros(bounds.size + 1)
    for i, s in enumerate(signs):
        heights[i + 1] = heights[i] + step * (s if heights[i] + s * step >= 0.0 else -s)
    if direction < 0:
        return patches(np.sort(z0 - bounds), mus[::-1], heights[::-1])
    return patches(z0 + bounds, mus, heights)


def step_evaluation(
    z0: float, start: float = 0.6, step: float = 0.02, length: float = 0.4
) -> np.ndarray:
    """A foam step of ``step`` (2 cm) on a slippery whiteboard, ``start`` past ``z0``.

    The foam block is ``length`` (0.4 m) long (friction 0.3, not in the training set); then
    whiteboard again, ``step`` lower (the block's far edge).

    Examples
    --------
    Height and friction before, on and after the foam block:

    >>> from omnispin.symbolic.contact import surface
    >>> m = step_evaluation(z0=1.0)
    >>> samples = [surface()([0.0, z], m) for z in (1.3, 1.8, 2.2)]
    >>> [(round(float(h), 6), float(mu)) for h, _, mu in samples]
    [(0.0, 0.1), (0.02, 0.3), (0.0, 0.1)]
    """
    return patches(
        [z0 + start, z0 + start + length], [0.1, 0.3, 0.1], [0.0, step, 0.0]
    )


def _waves(
    m: np.ndarray, rng: np.random.Generator, rms: float, wavelengths: tuple[float, float],
    count: int = N_WAVES,
) -> None:
    """Fill the plane waves: amplitude proportional to wavelength, random directions."""
    lam = np.exp(rng.uniform(np.log(wavelengths[0]), np.log(wavelengths[1]), count))
    amp = lam / np.sqrt(np.sum(lam**2) / 2.0) * rms
    angle = rng.uniform(0.0, np.pi, count)
    k = 2.0 * np.pi / lam
    w0 = index(MAP, "wave_0_amp")
    for j in range(count):
        m[w0 + 4 * j : w0 + 4 * j + 4] = (
            amp[j], k[j] * np.cos(angle[j]), k[j] * np.sin(angle[j]), rng.uniform(0, 2 * np.pi)
        )


def rock_training(
    rng: np.random.Generator, z0: float, direction: float = 1.0, rms: float = 0.008
) -> np.ndarray:
    """Procedural rock: plane waves and friction bands drawn from :data:`ROCK_TRAINING_MU`.

    Wavelengths 0.15-1.2 m with an ``rms`` height; bands 0.8 m long (4 s of sliding).

    Examples
    --------
    The friction bands are 0.8 m long, and the plane waves' amplitudes ``a_j`` give the RMS
    height ``sqrt(sum(a_j^2) / 2)`` asked for:

    >>> import numpy as np
    >>> from omnispin.symbolic.contact import MAP, N_PATCHES, N_WAVES, index
    >>> m = rock_training(np.random.default_rng(0), z0=1.0, rms=0.008)
    >>> bounds = m[index(MAP, "boundary_1") :][: N_PATCHES - 1]
    >>> np.unique(np.diff(bounds).round(9)).tolist()
    [0.8]
    >>> amplitudes = m[index(MAP, "wave_0_amp") :][: 4 * N_WAVES : 4]
    >>> round(float(np.sqrt(np.sum(amplitudes**2) / 2)), 9)
    0.008
    """
    count = N_PATCHES - 1
    bounds = 0.8 * np.arange(1, count + 1) - rng.uniform(0.0, 0.8)
    mus = rng.choice(np.asarray(ROCK_TRAINING_MU), count + 1)
    zb = z0 + bounds if direction > 0 else np.sort(z0 - bounds)
    m = patches(zb, mus if direction > 0 else mus[::-1])
    _waves(m, rng, rms, (0.15, 1.2))
    return m


def rock_evaluation(seed: int = 7) -> np.ndarray:
    """The evaluation rock: Gaussian lumps and long waves, tape and lubricant bands.

    A fixed surface (``seed``) around ``y = 0``, ``z`` in [0.5, 4.5] m: ``N_BUMPS`` lumps of
    1-2.5 cm height and 6-15 cm width, two long waves of 4 mm, and friction bands of the base
    papier-mache (0.35), double-sided tape (0.8) and lubricated plastic (0.08).

    Examples
    --------
    The same rock every time; papier-mache, tape, papier-mache, lubricant along ``y = 0``:

    >>> import numpy as np
    >>> from omnispin.symbolic.contact import surface
    >>> bool(np.array_equal(rock_evaluation(), rock_evaluation(7)))
    True
    >>> [round(float(surface()([0.0, z], rock_evaluation())[2]), 3) for z in (0.7, 1.2, 1.6, 2.1)]
    [0.35, 0.8, 0.35, 0.08]
    """
    rng = np.random.default_rng(seed)
    bounds = np.array([1.0, 1.4, 1.9, 2.3, 2.9, 3.3, 3.8])
    mus = np.array([0.35, 0.8, 0.35, 0.08, 0.35, 0.8, 0.08, 0.35])
    m = patches(bounds, mus)
    _waves(m, rng, 0.004, (1.0, 2.0), count=2)
    b0 = index(MAP, "bump_0_amp")
    for j in range(N_BUMPS):
        m[b0 + 4 * j : b0 + 4 * j + 4] = (
            rng.uniform(0.01, 0.025) * rng.choice([-1.0, 1.0]),
            rng.uniform(-0.35, 0.35),
            rng.uniform(0.8, 4.2),
            rng.uniform(0.06, 0.15),
        )
    return m
