"""The noise of the Monospinner's closed loop as the simulators draw it ((4.47), (4.50)).

Each control step takes ten standard normal samples
(:data:`omnispin.symbolic.monospinner_loop.NOISE_CHANNELS`) in two counter-based groups of
:mod:`omnispin.solvers.batch`:

* ``mocap`` -- position (3) and roll/pitch (2) of the motion capture, a new sample every
  ``mocap_div`` control steps (20 for a 50 Hz system at 1 kHz, held in between), drawn with
  the key salted by :data:`MOCAP_SALT`;
* ``step`` -- gyro (3), motor-force estimate (1) and actuator (1), a new sample every step.

With ``mocap="white"`` the motion capture is drawn at every step (``mocap_div = 1``) and its
standard deviation is inflated by ``sqrt(control_rate / mocap_rate)``, exactly the per-step
model (4.47) of the filter design; ``mocap="hold"`` keeps the 50 Hz sample-and-hold, which has
the same low-frequency spectral density (``docs/monospinner-simulation.md``).

Sample ``j`` of a vehicle depends only on its key, the group and the sample counter, so a
vehicle's noise -- and so its trajectory -- does not depend on how vehicles are batched or how
a flight is split into calls, and the Python loop draws exactly the kernel's samples.

Examples
--------
>>> import numpy as np
>>> keys = vehicle_keys(0, np.arange(3))
>>> w = noise_samples(keys, tick=41, mocap_div=20)
>>> w.shape
(10, 3)
>>> bool(np.all(w[:5] == noise_samples(keys, tick=40, mocap_div=20)[:5]))  # held mocap sample
True
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
from omnispin.solvers.batch import NoiseGroup, flight_keys, group_keys, normals
from omnispin.symbolic.monospinner_loop import NOISE_BLOCKS

__all__ = [
    "MOCAP_MODES",
    "MOCAP_SALT",
    "mocap_divider",
    "noise_groups",
    "noise_samples",
    "noise_sequence",
    "vehicle_keys",
]

#: Salt separating the motion-capture noise group from the per-step group.
MOCAP_SALT = 0x5BD1E9955BD1E995
#: Motion-capture noise models: a held 50 Hz sample, or per-step white noise.
MOCAP_MODES: tuple[str, ...] = ("hold", "white")

#: The motion-capture channels, which open the noise vector; the rest is drawn every step.
_MOCAP_COUNT = NOISE_BLOCKS["attitude"].stop


def vehicle_keys(seed: int, vehicle_ids: np.ndarray) -> np.ndarray:
    """Per-vehicle noise keys ``mix(seed ^ mix(id))``.

    The flight keys of :func:`omnispin.solvers.batch.flight_keys`, one per vehicle identity.

    Examples
    --------
    A vehicle's key depends on the seed and its identity only, not on the batch it is in:

    >>> import numpy as np
    >>> keys = vehicle_keys(0, np.arange(3))
    >>> keys.dtype, len(set(keys.tolist()))
    (dtype('uint64'), 3)
    >>> bool(vehicle_keys(0, [2])[0] == keys[2]), bool(vehicle_keys(1, [0])[0] != keys[0])
    (True, True)
    """
    return flight_keys(seed, vehicle_ids)


def mocap_divider(mocap: str, rate_ratio: float) -> int:
    """Control steps per motion-capture sample: ``round(rate_ratio)`` (hold) or 1 (white).

    Examples
    --------
    The default 50 Hz motion capture in a 1 kHz loop holds each sample for 20 steps:

    >>> from omnispin.toolbox.monospinner.control import NoiseModel
    >>> ratio = NoiseModel().rate_ratio
    >>> ratio, mocap_divider("hold", ratio), mocap_divider("white", ratio)
    (20.0, 20, 1)
    >>> mocap_divider("gauss", ratio)
    Traceback (most recent call last):
    ...
    ValueError: mocap must be one of ('hold', 'white'), got 'gauss'
    """
    if mocap not in MOCAP_MODES:
        raise ValueError(f"mocap must be one of {MOCAP_MODES}, got {mocap!r}")
    return 1 if mocap == "white" else int(round(rate_ratio))


@cache
def noise_groups(mocap_div: int) -> tuple[NoiseGroup, NoiseGroup]:
    """The ``mocap`` and ``step`` groups, in the order of the noise vector.

    Examples
    --------
    Five motion-capture channels held for ``mocap_div`` ticks and salted apart, then five
    drawn every tick; together the ten channels of the noise vector, in its order:

    >>> from omnispin.symbolic.monospinner_loop import NOISE_CHANNELS
    >>> mocap, step = noise_groups(20)
    >>> (mocap.name, mocap.count, mocap.denominator), (step.name, step.count, step.denominator)
    (('mocap', 5, 20), ('step', 5, 1))
    >>> mocap.salt == MOCAP_SALT, step.salt, mocap.count + step.count == len(NOISE_CHANNELS)
    (True, 0, True)
    >>> NOISE_CHANNELS[mocap.count:]
    ('gyro_p', 'gyro_q', 'gyro_r', 'motor_force', 'actuator')
    >>> [int(mocap.sample_index(tick)) for tick in (0, 19, 20, 39, 40)]
    [0, 0, 1, 1, 2]
    >>> noise_groups(20) is noise_groups(20)  # cached
    True
    """
    mocap = NoiseGroup("mocap", _MOCAP_COUNT, denominator=mocap_div, salt=MOCAP_SALT)
    step = NoiseGroup("step", NOISE_BLOCKS.size - _MOCAP_COUNT)
    return mocap, step


def noise_samples(keys: np.ndarray, tick: int, mocap_div: int) -> np.ndarray:
    """The standard normals ``w`` (10, N) of control step ``tick`` for N vehicles.

    Rows follow :data:`omnispin.symbolic.monospinner_loop.NOISE_CHANNELS`; a NumPy mirror of
    what the compiled kernel draws.

    Examples
    --------
    Over 10,000 vehicles every channel is standard normal, and a vehicle draws the same
    samples alone as in a batch:

    >>> import numpy as np
    >>> w = noise_samples(vehicle_keys(0, np.arange(10_000)), tick=0, mocap_div=20)
    >>> w.shape, bool(np.abs(w.mean(axis=1)).max() < 0.05), w.std(axis=1).round(1).tolist()
    ((10, 10000), True, [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    >>> keys = vehicle_keys(0, np.arange(3))
    >>> bool(np.array_equal(noise_samples(keys[1:], 7, 20), noise_samples(keys, 7, 20)[:, 1:]))
    True
    """
    keys = np.asarray(keys, dtype=np.uint64).ravel()
    return np.vstack([normals(keys, g, int(g.sample_index(tick))) for g in noise_groups(mocap_div)])



def noise_sequence(key: int, tick0: int, n_ticks: int, mocap_div: int) -> np.ndarray:
    """The noise ``w`` of ticks ``tick0 .. tick0 + n_ticks - 1`` of one vehicle, (n_ticks, 10).

    The same samples as :func:`noise_samples` tick by tick, drawn at once: sample ``s`` of a
    group with group key ``g`` is sample 0 of the key ``g + 2 pairs s`` (the counter of
    :func:`omnispin.solvers.batch.normals` enters only through that sum, modulo 2^64).

    Examples
    --------
    Ticks 35-44 drawn at once equal :func:`noise_samples` tick by tick; the motion-capture
    sample (first five channels) is held until tick 40, where the next 20-step sample starts:

    >>> import numpy as np
    >>> key = int(vehicle_keys(0, np.arange(1))[0])
    >>> w = noise_sequence(key, tick0=35, n_ticks=10, mocap_div=20)
    >>> by_tick = np.array([noise_samples([key], tick, 20)[:, 0] for tick in range(35, 45)])
    >>> w.shape, bool(np.array_equal(w, by_tick))
    ((10, 10), True)
    >>> (w[:, :5] == w[0, :5]).all(axis=1).tolist()
    [True, True, True, True, True, False, False, False, False, False]
    """
    ticks = np.arange(tick0, tick0 + n_ticks)
    parts = []
    for group in noise_groups(mocap_div):
        index = group.sample_index(ticks)
        first, last = int(index[0]), int(index[-1])
        pairs = np.uint64((group.count + 1) // 2)
        base = group_keys(np.array([key], dtype=np.uint64), group)[0]
        with np.errstate(over="ignore"):
            shifted = base + np.uint64(2) * pairs * np.arange(first, last + 1, dtype=np.uint64)
        samples = normals(shifted, replace(group, salt=0), 0)  # (count, samples)
        parts.append(samples[:, index - first])
    return np.vstack(parts).T
