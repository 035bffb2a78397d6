"""Monte Carlo robustness test of Monospinner designs (Part A, section 5.2).

Perturbed vehicles (:func:`perturbed_vehicles`: mass, inertia and drag each scaled by an
independent uniform factor) start at the hover equilibrium of the unperturbed system, fly
under the nominal design's Kalman filter and LQR with noise in the compiled closed loop
(:mod:`omnispin.toolbox.monospinner.closed_loop`), and fail when they end farther than
``failure_distance`` from the reference or diverge. :func:`monte_carlo_many` flies many
designs in one batched kernel call.

Examples
--------
>>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
>>> vehicle = MonospinnerParams.reference()
>>> result = monte_carlo(design_controller(vehicle), vehicle, n_vehicles=16, duration=1.0)
>>> result.n_vehicles, result.failures
(16, 0)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from omnispin.symbolic.monospinner import (
    INERTIAL_BLOCKS,
    PARAMETER_BLOCKS,
    PARAMETER_LAYOUT,
    PARAMETERS,
)
from omnispin.toolbox.monospinner.blocks import (
    controller_parameters,
    kalman_parameters,
)
from omnispin.toolbox.monospinner.closed_loop import (
    DIVERGENCE_DISTANCE,
    DIVERGENCE_RATE,
    SimulationConfig,
    compiled_loop,
)
from omnispin.toolbox.monospinner.control import N_STATES, ControllerDesign
from omnispin.toolbox.monospinner.frames import hover_state
from omnispin.toolbox.monospinner.noise import mocap_divider, vehicle_keys
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.params import ParameterError
from tqdm import tqdm

__all__ = [
    "PERTURBED",
    "MonteCarloResult",
    "monte_carlo",
    "monte_carlo_many",
    "perturbed_vehicles",
]


@dataclass(frozen=True)
class MonteCarloResult:
    """Outcome of the Monte Carlo robustness test of one design (section 5.2).

    The vehicles fly the nominal closed loop (4.44)-(4.50) with the noise of (4.47), (4.50).

    Attributes
    ----------
    failures
        Vehicles farther than ``failure_distance`` from the reference at the end, or diverged.
    final_distance
        Distance from the reference at the end [m] (N,); ``inf`` for diverged vehicles.
    finite
        Whether each trajectory stayed finite and within the divergence limits (N,).
    vehicles_p
        The perturbed parameter vectors (N_PARAMETERS, N).
    duration, perturbation, failure_distance
        The test's settings.

    Examples
    --------
    Three vehicles, one of which diverged (its distance is ``inf``, it counts as a failure):

    >>> import numpy as np
    >>> result = MonteCarloResult(
    ...     failures=1, final_distance=np.array([0.02, 0.05, np.inf]),
    ...     finite=np.array([True, True, False]), vehicles_p=np.zeros((18, 3)),
    ...     duration=10.0, perturbation=0.1, failure_distance=5.0)
    >>> result.n_vehicles, round(result.failure_rate, 4)
    (3, 0.3333)
    """

    failures: int
    final_distance: np.ndarray
    finite: np.ndarray
    vehicles_p: np.ndarray
    duration: float
    perturbation: float
    failure_distance: float

    @property
    def n_vehicles(self) -> int:
        """Number of simulated vehicles."""
        return int(self.final_distance.size)

    @property
    def failure_rate(self) -> float:
        """``failures / n_vehicles``."""
        return self.failures / self.n_vehicles


#: Parameters perturbed in the Monte Carlo: mass, the six inertia entries, K_d (section 5.2).
PERTURBED: tuple[str, ...] = ("mass", "inertia", "K_d")


_INERTIA = PARAMETERS[PARAMETER_BLOCKS["inertia"]]


def _perturbed_rows() -> np.ndarray:
    return np.concatenate([np.arange(PARAMETER_BLOCKS.size)[PARAMETER_BLOCKS[name]]
                           for name in PERTURBED])  # fmt: skip


def perturbed_vehicles(
    params: MonospinnerParams, n: int, perturbation: float, rng: np.random.Generator
) -> np.ndarray:
    """Parameter vectors (N_PARAMETERS, n) with mass, inertia and drag perturbed (section 5.2).

    The perturbed parameters are ``m`` of (4.1), ``I_B^B`` of (4.2) and ``K_d^B`` of (4.8).

    Each of the mass, the six independent entries of ``I_B^B`` and the three drag coefficients
    is multiplied by an independent factor uniform in ``[1 - perturbation, 1 + perturbation]``.
    A draw whose inertia matrix is not that of a physical body (positive definite, principal
    moments satisfying the triangle inequality ``I1 + I2 >= I3``) is drawn again. The
    reference vehicle is nearly planar (``I_xx + I_yy`` only 2.5 % above ``I_zz``), so without
    this a perturbation of a few percent would already make many vehicles unphysical.

    Parameters
    ----------
    params
        The nominal vehicle, the centre of the perturbation.
    n
        Number of vehicles.
    perturbation
        Half-width of the relative perturbation (0.1: +-10 %).
    rng
        The random generator drawn from.

    Returns
    -------
    numpy.ndarray
        Parameter vectors (N_PARAMETERS, n), layout of :meth:`MonospinnerParams.vector`.

    Examples
    --------
    A thousand vehicles at +-10 %: mass, inertia and drag within the band, everything else
    nominal, and every inertia physical. The redraws show on ``I_zz``, which never reaches
    the band's top (the reference is nearly planar):

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import PARAMETER_BLOCKS
    >>> vehicle = MonospinnerParams.reference()
    >>> p = perturbed_vehicles(vehicle, 1000, 0.1, np.random.default_rng(0))
    >>> blocks, nominal = PARAMETER_BLOCKS.split(p.T), PARAMETER_BLOCKS.split(vehicle.vector())
    >>> p.shape, [bool(np.all(np.abs(blocks[k] / nominal[k] - 1) <= 0.1)) for k in PERTURBED]
    ((18, 1000), [True, True, True])
    >>> bool(all(np.all(blocks[k] == nominal[k]) for k in blocks if k not in PERTURBED))
    True
    >>> I = blocks["inertia"]  # I_xx, I_yy, I_zz, I_xy, I_xz, I_yz
    >>> moments = np.linalg.eigvalsh(I[:, [0, 3, 4, 3, 1, 5, 4, 5, 2]].reshape(-1, 3, 3))
    >>> bool(np.all(moments[:, 0] > 0) and np.all(moments[:, 0] + moments[:, 1] >= moments[:, 2]))
    True
    >>> (I.max(axis=0) / nominal["inertia"]).round(3).tolist()
    [1.1, 1.1, 1.094, 1.1, 1.1, 1.1]
    """
    nominal = params.vector()
    out = np.repeat(nominal[:, None], n, axis=1)
    idx = _perturbed_rows()
    todo = np.arange(n)
    while todo.size:
        factors = rng.uniform(1 - perturbation, 1 + perturbation, size=(idx.size, todo.size))
        out[np.ix_(idx, todo)] = nominal[idx, None] * factors
        i = {name: out[PARAMETER_LAYOUT.index(name), todo] for name in _INERTIA}
        inertia = np.array(
            [
                [i["I_xx"], i["I_xy"], i["I_xz"]],
                [i["I_xy"], i["I_yy"], i["I_yz"]],
                [i["I_xz"], i["I_yz"], i["I_zz"]],
            ]
        ).transpose(2, 0, 1)
        moments = np.linalg.eigvalsh(inertia)
        physical = (moments[:, 0] > 0.0) & (moments[:, 0] + moments[:, 1] >= moments[:, 2])
        todo = todo[~physical]
    return out


def _seed_parts(seed: int | np.random.SeedSequence) -> tuple[np.random.Generator, int]:
    """Parameter generator and 64-bit noise seed derived deterministically from ``seed``."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    params_ss = np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, 0))
    noise_ss = np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, 1))
    return np.random.default_rng(params_ss), int(noise_ss.generate_state(1, np.uint64)[0])


def monte_carlo_many(
    designs: Sequence[ControllerDesign],
    params: Sequence[MonospinnerParams],
    n_vehicles: int = 200,
    perturbation: float = 0.1,
    duration: float = 10.0,
    seeds: Sequence[int | np.random.SeedSequence] | None = None,
    failure_distance: float = 5.0,
    mocap: str = "hold",
    chunk_s: float = 0.5,
    progress: bool = False,
) -> list[MonteCarloResult]:
    """:func:`monte_carlo` of many designs in one batched kernel run.

    Every design's vehicles fly its closed loop (4.44)-(4.50) with the noise of (4.47), (4.50).

    ``seeds[k]`` seeds design ``k`` (default ``k``). The flight is advanced in chunks of
    ``chunk_s`` simulated seconds, only to report progress; the result does not depend on it.

    Parameters
    ----------
    designs, params
        The nominal controllers and their nominal vehicles, one pair per test (equal length,
        one drag law and one control period for all).
    n_vehicles, perturbation, duration, failure_distance, mocap
        Test settings of each design, as in :func:`monte_carlo` (section 5.2).
    seeds
        One seed per design (default ``0..len(designs)-1``).
    chunk_s
        Simulated seconds between progress updates [s].
    progress
        Show a progress bar.

    Returns
    -------
    list of MonteCarloResult
        One result per design, in order.

    Raises
    ------
    ValueError
        If ``designs`` and ``params`` differ in length, the vehicles mix drag laws or the
        designs mix control periods.
    ParameterError
        If ``n_vehicles`` is not an integer >= 1, ``perturbation`` not in ``[0, 1)`` or
        ``failure_distance`` not > 0.
    """
    if (isinstance(n_vehicles, bool) or not isinstance(n_vehicles, (int, np.integer))
            or n_vehicles < 1):  # fmt: skip
        raise ParameterError("n_vehicles", f"must be an integer >= 1 (got {n_vehicles!r})")
    if not (np.isfinite(perturbation) and 0.0 <= perturbation < 1.0):
        raise ParameterError("perturbation", f"must be in [0, 1) (got {perturbation!r})")
    if not (np.isfinite(failure_distance) and failure_distance > 0.0):
        raise ParameterError("failure_distance", f"must be > 0 (got {failure_distance!r})")
    if len(designs) != len(params):
        raise ValueError("designs and params must have the same length")
    seeds = list(range(len(designs))) if seeds is None else list(seeds)
    drag_laws = {par.drag_law for par in params}
    if len(drag_laws) != 1:
        raise ValueError("all vehicles of a Monte Carlo batch must share one drag law")
    dt = designs[0].dt
    if any(abs(d.dt - dt) > 1e-15 for d in designs):
        raise ValueError("all designs of a batch must share one control period")
    config = SimulationConfig(duration_s=duration, mocap=mocap, record_every_s=None,
                              divergence_distance_m=DIVERGENCE_DISTANCE,
                              divergence_rate_rad_s=DIVERGENCE_RATE)  # fmt: skip
    loop = compiled_loop(drag_laws.pop(), mocap_divider(mocap, designs[0].noise.rate_ratio))
    p_all, state_all, par_all, keys_all = [], [], [], []
    for design, par, seed in zip(designs, params, seeds, strict=True):
        rng, noise_seed = _seed_parts(seed)
        p = perturbed_vehicles(par, n_vehicles, perturbation, rng)
        p_all.append(p)
        state_all.append(loop.initial_state(hover_state(design), np.zeros(N_STATES),
                                            np.zeros(1), n_vehicles))  # fmt: skip
        par_all.append(loop.flight_parameters(
            design, p.T, kalman_parameters(design), controller_parameters(design), config
        ))  # fmt: skip
        keys_all.append(vehicle_keys(noise_seed, np.arange(n_vehicles)))
    state = np.vstack(state_all)
    flight_p = np.ascontiguousarray(np.vstack(par_all))
    keys = np.ascontiguousarray(np.concatenate(keys_all))
    alive = np.ones(state.shape[0], dtype=bool)
    n_ticks = config.ticks(dt)
    chunk = max(1, int(round(chunk_s / dt)))
    done = 0
    with tqdm(total=n_ticks * dt, unit="s", desc="Monte Carlo", disable=not progress) as bar:
        while done < n_ticks:
            length = min(chunk, n_ticks - done)
            run = loop.batch.run(state, flight_p, keys, length, tick0=done, stride=0,
                                 alive=alive)  # fmt: skip
            state, alive = run.state, run.alive
            done += length
            bar.update(length * dt)
    position = state[:, loop.step.state["plant"]][:, INERTIAL_BLOCKS["s"]]
    s_ref = flight_p[:, loop.step.params["s_ref"]]
    distance = np.where(alive, np.linalg.norm(position - s_ref, axis=1), np.inf)
    results = []
    for k in range(len(designs)):
        sl = slice(k * n_vehicles, (k + 1) * n_vehicles)
        d = distance[sl]
        results.append(
            MonteCarloResult(
                failures=int(np.sum(~(d <= failure_distance))),
                final_distance=d,
                finite=alive[sl],
                vehicles_p=p_all[k],
                duration=n_ticks * dt,
                perturbation=perturbation,
                failure_distance=failure_distance,
            )
        )
    return results


def monte_carlo(
    design: ControllerDesign,
    params: MonospinnerParams,
    n_vehicles: int = 200,
    perturbation: float = 0.1,
    duration: float = 10.0,
    seed: int | np.random.SeedSequence = 0,
    failure_distance: float = 5.0,
    mocap: str = "hold",
) -> MonteCarloResult:
    """Monte Carlo robustness test of one design (section 5.2).

    ``n_vehicles`` perturbed vehicles (:func:`perturbed_vehicles`) start at the hover
    equilibrium of the unperturbed system (:func:`~omnispin.toolbox.monospinner.frames.
    hover_state`), are controlled by the nominal controller ``design`` with actuator and
    measurement noise (4.47), (4.50) and flown for ``duration`` seconds. A vehicle farther
    than ``failure_distance`` from the reference at the end, or whose trajectory diverged or
    became non-finite, is a failure.

    Parameters
    ----------
    design
        The nominal controller (:func:`omnispin.toolbox.monospinner.control.design_controller`).
    params
        The nominal vehicle (the perturbation centre and the plant's drag law).
    n_vehicles, perturbation, duration, failure_distance
        Test settings; the thesis uses 200 vehicles, 10 s and 5 m.
    seed
        Seeds both the parameter perturbations and the noise; equal seeds give equal results.
    mocap
        Motion-capture noise model (:class:`~omnispin.toolbox.monospinner.closed_loop.
        SimulationConfig`).

    Returns
    -------
    MonteCarloResult
        The number of failures and each vehicle's final distance from the reference.

    Examples
    --------
    Eight vehicles perturbed by +-10 % all stay near the reference; at +-50 % some are lost:

    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> result = monte_carlo(design, vehicle, n_vehicles=8, duration=2.0)
    >>> result.n_vehicles, result.failures, bool(result.finite.all())
    (8, 0, True)
    >>> monte_carlo(design, vehicle, n_vehicles=8, duration=2.0, perturbation=0.5).failures > 0
    True
    """
    return monte_carlo_many(
        [design], [params], n_vehicles, perturbation, duration, [seed], failure_distance, mocap
    )[0]
