"""Region of attraction of the closed-loop hover (conclusions, future work 3.1).

Initial deviations from the hover equilibrium (4.27) are sampled -- body-rate deviation
magnitude (a fraction of ``|omega_bar|``) and a direction uniform on the sphere, roll and pitch
of ``R^CL`` (4.17) -- and each throw is flown in one batched nonlinear closed-loop simulation
(:func:`omnispin.toolbox.monospinner.closed_loop.simulate_batch`) with noise. A throw
recovers by the criteria of :func:`omnispin.toolbox.monospinner.flight.assess`. Binning the
outcomes over the body-rate deviation and the tilt ``arccos(cos(roll) cos(pitch))`` gives the
recovery probability map a user reads to predict whether a throw will succeed.

Any CasADi controller and estimator block can be flown (the LQR (4.44) and the Kalman filter
(4.49) by default); :func:`compare_roa` flies the same throws with the LQR and with the
constrained MPC (:mod:`omnispin.toolbox.monospinner.mpc`), both with the same estimator (by
default the constant-gain extended Kalman filter, which the MPC needs: ``docs/mpc.md``), and
returns the fraction each recovers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from omnispin.symbolic.monospinner import C_FRAME_BLOCKS, REDUCED_BLOCKS, REDUCED_LAYOUT
from omnispin.toolbox.loop import CasadiBlock
from omnispin.toolbox.monospinner.blocks import ConstantGainEKF, ControllerBlock, EstimatorBlock
from omnispin.toolbox.monospinner.closed_loop import SimulationConfig, simulate_batch
from omnispin.toolbox.monospinner.control import ControllerDesign, LQRCosts, design_controller
from omnispin.toolbox.monospinner.flight import (
    RECOVERY_POSITION_M,
    RECOVERY_RATE_FRACTION,
    RECOVERY_TILT_RAD,
)
from omnispin.toolbox.monospinner.frames import from_c_frame, reduced_deviation, to_c_frame
from omnispin.toolbox.monospinner.mpc import MPCController, MPCSettings
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.params import ParameterError

__all__ = [
    "RETURNING_DISTANCE_M",
    "ROA_ESTIMATORS",
    "RegionOfAttraction",
    "compare_roa",
    "region_of_attraction",
    "roa_maps",
    "saturated_fractions",
]

#: Estimators :func:`roa_maps` can give both controllers: the constant-gain extended Kalman
#: filter (:class:`~omnispin.toolbox.monospinner.ConstantGainEKF`) and the thesis's Kalman
#: filter (4.49).
ROA_ESTIMATORS: tuple[str, ...] = ("ekf", "kalman")

#: A missed throw whose hover centre ends closer to the reference than this [m] (four times
#: the recovery criterion :data:`~omnispin.toolbox.monospinner.flight.RECOVERY_POSITION_M`)
#: is still returning (:attr:`RegionOfAttraction.returning`).
RETURNING_DISTANCE_M = 1.0


@dataclass(frozen=True)
class RegionOfAttraction:
    """Sampled throws and their outcomes.

    Attributes
    ----------
    rate_fraction
        ``|omega_0 - omega_bar| / |omega_bar|`` of each sample (N,).
    rate_direction
        Unit direction of the body-rate deviation in the C-frame (3, N).
    roll, pitch
        Initial roll and pitch of ``R^CL`` [rad] (N,).
    recovered
        Outcome of each throw (N,).
    saturated_at_release
        Whether the design's LQR command at the throw, ``f_bar - K_d x_0`` (4.50) on the true
        initial deviation, lies outside ``[0, f_max]`` (N,): the throws past the LQR's linear
        region, where the thrust constraint is active from the first step.
    rate_edges, tilt_edges
        Bin edges of the probability map (rate fraction, tilt in degrees).
    probability, counts
        Recovery probability and number of samples per bin (rate bins x tilt bins); NaN
        where a bin is empty.
    recovery_time
        Time after release from which the throw stays inside the recovery criteria to the end
        of the flight [s], on the records (every 0.1 s) (N,); NaN where it is outside them at
        the end or diverged. A throw recovers when it is inside at every record after
        ``duration - 1`` s, so when this is at most ``duration - 0.9`` s.
    final_distance
        Distance of the hover circle's centre from the reference at the end of the flight [m]
        (N,); NaN for a diverged throw. It tells a throw that misses the criteria on its way
        back (within a metre, :attr:`returning`) from one that has flown off.

    Examples
    --------
    Four throws without pitch (so the tilt is the roll) on a 2 x 2 map: the two gentle ones
    recovered, the two hard ones did not; of these one ends 0.6 m away (returning), the other
    diverged:

    >>> import numpy as np
    >>> roa = RegionOfAttraction(
    ...     rate_fraction=np.array([0.05, 0.15, 0.25, 0.35]),
    ...     rate_direction=np.tile([[0.0], [0.0], [1.0]], 4),
    ...     roll=np.radians([0.0, 10.0, 20.0, 30.0]), pitch=np.zeros(4),
    ...     recovered=np.array([True, True, False, False]),
    ...     saturated_at_release=np.array([False, False, True, True]),
    ...     rate_edges=np.array([0.0, 0.2, 0.4]), tilt_edges=np.array([0.0, 20.0, 40.0]),
    ...     probability=np.array([[1.0, np.nan], [np.nan, 0.0]]),
    ...     counts=np.array([[2, 0], [0, 2]]),
    ...     recovery_time=np.array([0.3, 0.5, np.nan, np.nan]),
    ...     final_distance=np.array([0.01, 0.02, 0.6, np.nan]))
    >>> np.degrees(roa.tilt).round(6).tolist(), roa.returning.tolist()
    ([0.0, 10.0, 20.0, 30.0], [False, False, True, False])
    >>> roa.predict(0.1, 5.0), roa.predict(0.3, 25.0)
    (1.0, 0.0)
    >>> roa.predict(0.1, 25.0), roa.predict(0.5, 5.0)  # an empty bin, outside the map
    (nan, nan)
    """

    rate_fraction: np.ndarray
    rate_direction: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    recovered: np.ndarray
    saturated_at_release: np.ndarray
    rate_edges: np.ndarray
    tilt_edges: np.ndarray
    probability: np.ndarray
    counts: np.ndarray
    recovery_time: np.ndarray
    final_distance: np.ndarray

    @property
    def returning(self) -> np.ndarray:
        """Misses whose hover centre ends within :data:`RETURNING_DISTANCE_M` of the reference.

        They fail the criteria on their way back, where the other misses have flown off.
        """
        return ~self.recovered & (self.final_distance < RETURNING_DISTANCE_M)

    @property
    def tilt(self) -> np.ndarray:
        """Tilt of ``n_a`` from the vertical, ``arccos(cos(roll) cos(pitch))`` [rad]."""
        return np.arccos(np.cos(self.roll) * np.cos(self.pitch))

    def predict(self, rate_fraction: float, tilt_deg: float) -> float:
        """Recovery probability of the bin containing a throw (NaN outside the sampled range)."""
        i = np.searchsorted(self.rate_edges, rate_fraction, side="right") - 1
        j = np.searchsorted(self.tilt_edges, tilt_deg, side="right") - 1
        if not (0 <= i < self.probability.shape[0] and 0 <= j < self.probability.shape[1]):
            return float("nan")
        return float(self.probability[i, j])


def _check_throws(n_samples: int, max_rate_fraction: float, max_angle_deg: float,
                  bins: tuple[int, int]) -> None:  # fmt: skip
    """Raise a :class:`ParameterError` naming the first argument of the throws out of range."""
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise ParameterError("n_samples", f"must be an integer >= 1 (got {n_samples!r})")
    if not (np.isfinite(max_rate_fraction) and max_rate_fraction >= 0.0):
        raise ParameterError("max_rate_fraction", f"must be finite and >= 0 (got "
                             f"{max_rate_fraction!r})")  # fmt: skip
    if not (np.isfinite(max_angle_deg) and 0.0 <= max_angle_deg < 90.0):
        raise ParameterError("max_angle_deg", f"must be in [0, 90) (got {max_angle_deg!r})")
    if len(bins) != 2 or any(isinstance(b, bool) or not isinstance(b, (int, np.integer)) or b < 1
                             for b in bins):  # fmt: skip
        raise ParameterError("bins", f"must be two integers >= 1 (got {bins!r})")


def region_of_attraction(
    design: ControllerDesign,
    plant: MonospinnerParams,
    n_samples: int = 2000,
    seed: int = 0,
    max_rate_fraction: float = 0.6,
    max_angle_deg: float = 30.0,
    duration: float = 8.0,
    bins: tuple[int, int] = (6, 6),
    noise: bool = True,
    controller: ControllerBlock | CasadiBlock | None = None,
    estimator: EstimatorBlock | CasadiBlock | None = None,
    progress: bool = False,
) -> RegionOfAttraction:
    """Sample throws and map the recovery probability of the closed loop.

    Parameters
    ----------
    design, plant
        Controller and flown vehicle.
    n_samples, seed
        Number of throws; seed of the sampling and of the noise.
    max_rate_fraction
        Body-rate deviations are uniform in ``[0, max_rate_fraction] |omega_bar|``.
    max_angle_deg
        Roll and pitch are uniform in ``[-max_angle_deg, max_angle_deg]``.
    duration
        Flight time after release [s]; recovery is judged over its last second.
    bins
        Number of rate and tilt bins of the map.
    noise
        Measurement and actuator noise (4.47), (4.50).
    controller
        The controller block flown (a CasADi block, as :func:`simulate_batch` needs); the
        design's LQR (4.44) by default. The throws, the noise and the thrust clipping are the
        same whatever the controller.
    estimator
        The estimator block flown (a CasADi block); the design's Kalman filter (4.49) by
        default. It starts from the true deviation of the throw.
    progress
        Show a progress bar over the simulated time of the throws' flights.

    Returns
    -------
    RegionOfAttraction
        The sampled throws, their outcomes and the binned recovery probability.

    Examples
    --------
    Small throws (up to 10 % of the hover rate, 5 deg) all recover under the LQR (4.44):

    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> roa = region_of_attraction(design, vehicle, n_samples=16, max_rate_fraction=0.1,
    ...                            max_angle_deg=5.0, duration=2.0, bins=(1, 1))
    >>> bool(roa.recovered.all()), roa.counts.tolist(), roa.predict(0.05, 2.0)
    (True, [[16]], 1.0)
    >>> region_of_attraction(design, vehicle, n_samples=0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: n_samples: must be an integer >= 1 (got 0)
    """
    _check_throws(n_samples, max_rate_fraction, max_angle_deg, bins)
    rng = np.random.default_rng(seed)
    lin = design.lin
    frac = rng.uniform(0.0, max_rate_fraction, n_samples)
    direction = rng.normal(size=(3, n_samples))
    direction /= np.linalg.norm(direction, axis=0)
    roll, pitch = np.radians(rng.uniform(-max_angle_deg, max_angle_deg, (2, n_samples)))
    s_ref = np.array([0.0, 0.0, 1.5])
    y = np.repeat(np.append(lin.x_bar, design.f_bar)[:, None], n_samples, axis=1)
    y[C_FRAME_BLOCKS["phi"]], y[C_FRAME_BLOCKS["theta"]], y[C_FRAME_BLOCKS["psi"]] = roll, pitch, 0
    y[C_FRAME_BLOCKS["omega"]] += frac * lin.omega_bar * direction
    x0 = from_c_frame(y, lin.R_CB, 0.0, s_ref)
    x_hat0 = reduced_deviation(to_c_frame(x0, design, 0.0, s_ref), design)
    thrust0 = design.f_bar - (design.K_d @ x_hat0).ravel()
    saturated = (thrust0 < 0.0) | (thrust0 > design.max_thrust)
    config = SimulationConfig(duration_s=duration, seed=seed, noise=noise, record_every_s=0.1)
    flight = simulate_batch(
        design, plant, x0, config, x_hat0=x_hat0, reference=[(0.0, s_ref)],
        controller=controller, estimator=estimator, progress=progress,
    )
    # whether each record lies inside the recovery criteria (flight.assess)
    tilt = [REDUCED_LAYOUT.index("phi"), REDUCED_LAYOUT.index("theta")]
    inside = np.zeros((flight.t.size, n_samples), dtype=bool)
    for k in range(flight.t.size):
        dev = reduced_deviation(to_c_frame(flight.plant[k].T, design, 0.0, s_ref), design)
        distance = np.linalg.norm(dev[REDUCED_BLOCKS["s"]], axis=0)
        inside[k] = ((distance < RECOVERY_POSITION_M)
                     & (np.max(np.abs(dev[tilt]), axis=0) < RECOVERY_TILT_RAD)
                     & (np.linalg.norm(dev[REDUCED_BLOCKS["omega"]], axis=0)
                        < RECOVERY_RATE_FRACTION * lin.omega_bar))  # fmt: skip
    inside &= flight.alive
    # first record from which every later record is inside
    outside_after = np.flip(np.cumsum(np.flip(~inside, axis=0), axis=0), axis=0)
    stays = outside_after == 0
    first = np.argmax(stays, axis=0)
    recovery_time = np.where(stays[-1], flight.t[first] - flight.t[0], np.nan)
    last = flight.t >= flight.t[-1] - 1.0 + 1e-9
    ok = stays[np.argmax(last)]
    final_distance = np.where(flight.alive, distance, np.nan)
    tilt_deg = np.degrees(np.arccos(np.cos(roll) * np.cos(pitch)))
    rate_edges = np.linspace(0.0, max_rate_fraction, bins[0] + 1)
    tilt_edges = np.linspace(0.0, float(np.degrees(np.arccos(np.cos(np.radians(max_angle_deg))
                                                             ** 2))), bins[1] + 1)
    counts, _, _ = np.histogram2d(frac, tilt_deg, [rate_edges, tilt_edges])
    hits, _, _ = np.histogram2d(frac[ok], tilt_deg[ok], [rate_edges, tilt_edges])
    with np.errstate(invalid="ignore", divide="ignore"):
        probability = np.where(counts > 0, hits / counts, np.nan)
    return RegionOfAttraction(frac, direction, roll, pitch, ok, saturated, rate_edges,
                              tilt_edges, probability, counts.astype(int), recovery_time,
                              final_distance)  # fmt: skip


def roa_maps(
    params: MonospinnerParams | None = None,
    n_samples: int = 2000,
    seed: int = 0,
    settings: MPCSettings | None = None,
    max_rate_fraction: float = 0.6,
    max_angle_deg: float = 30.0,
    duration: float = 8.0,
    noise: bool = True,
    costs: LQRCosts | None = None,
    estimator: str = "ekf",
    progress: bool = False,
) -> dict[str, RegionOfAttraction]:
    """The regions of attraction of the LQR and of the MPC on the same throws.

    Both controllers fly the same throws with the same noise, estimator and thrust clipping
    ``[0, f_max]`` (:func:`region_of_attraction`); the MPC is
    :class:`~omnispin.toolbox.monospinner.mpc.MPCController` of the same design (same ``Q``,
    ``R``), in its compiled fast-gradient form.

    Parameters
    ----------
    params
        The vehicle, designed for and flown; :meth:`MonospinnerParams.reference` by default,
        whose hover thrust is 75 % of its maximum thrust (2.119 N of 2.827 N), so a throw
        saturates the upper bound.
    n_samples, seed
        Number of throws; seed of the sampling and of the noise.
    settings
        The MPC's settings (default :class:`~omnispin.toolbox.monospinner.mpc.MPCSettings`).
    max_rate_fraction, max_angle_deg, duration, noise
        The throws and the flight, as in :func:`region_of_attraction`.
    costs
        The weights ``Q``, ``R`` of both controllers (thesis defaults, :class:`LQRCosts`).
    estimator
        The estimator of both controllers, one of :data:`ROA_ESTIMATORS`: ``"ekf"`` (the
        default, :class:`~omnispin.toolbox.monospinner.ConstantGainEKF`) or ``"kalman"`` (the
        thesis's filter (4.49), whose linear prediction corrupts the velocity estimate on a
        throw that spins the vehicle off its hover rates, which misleads the MPC's plan).
    progress
        Show a progress bar over the simulated time of each controller's flights.

    Returns
    -------
    dict
        ``{"lqr": RegionOfAttraction, "mpc": RegionOfAttraction}``.

    Raises
    ------
    ParameterError
        If ``estimator`` is not one of :data:`ROA_ESTIMATORS`.

    Examples
    --------
    Both controllers fly the same throws, so the LQR command at release, and which throws
    saturate it, are the same in both maps:

    >>> import numpy as np
    >>> maps = roa_maps(n_samples=4, max_rate_fraction=0.1, max_angle_deg=5.0, duration=0.5)
    >>> sorted(maps), maps["mpc"].rate_fraction.size
    (['lqr', 'mpc'], 4)
    >>> lqr, mpc = maps["lqr"], maps["mpc"]
    >>> bool(np.array_equal(lqr.rate_fraction, mpc.rate_fraction)
    ...      and np.array_equal(lqr.roll, mpc.roll) and np.array_equal(lqr.pitch, mpc.pitch))
    True
    >>> bool(np.array_equal(lqr.saturated_at_release, mpc.saturated_at_release))
    True
    >>> roa_maps(n_samples=4, estimator="ukf")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: estimator: must be one of ('ekf', 'kalman') (got 'ukf')
    """
    if estimator not in ROA_ESTIMATORS:
        raise ParameterError("estimator", f"must be one of {ROA_ESTIMATORS} (got {estimator!r})")
    vehicle = params if params is not None else MonospinnerParams.reference()
    design = design_controller(vehicle, costs or LQRCosts())
    kwargs = dict(n_samples=n_samples, seed=seed, max_rate_fraction=max_rate_fraction,
                  max_angle_deg=max_angle_deg, duration=duration, noise=noise,
                  progress=progress)  # fmt: skip

    def filter_block() -> ConstantGainEKF | None:
        return ConstantGainEKF(design, vehicle) if estimator == "ekf" else None

    return {
        "lqr": region_of_attraction(design, vehicle, estimator=filter_block(), **kwargs),
        "mpc": region_of_attraction(design, vehicle, controller=MPCController(design, settings),
                                    estimator=filter_block(), **kwargs),
    }  # fmt: skip


def compare_roa(
    params: MonospinnerParams | None = None,
    n_samples: int = 2000,
    seed: int = 0,
    settings: MPCSettings | None = None,
    max_rate_fraction: float = 0.6,
    max_angle_deg: float = 30.0,
    duration: float = 8.0,
    noise: bool = True,
    costs: LQRCosts | None = None,
    estimator: str = "ekf",
    progress: bool = False,
) -> dict[str, Any]:
    """Fraction of sampled throws the LQR and the MPC each recover, at the saturation limit.

    The throws and both controllers are those of :func:`roa_maps`, whose arguments these are:
    the LQR (4.44) and the MPC of its weights under the thrust bounds of (4.45), both with
    the same estimator, clipping and noise (4.47), (4.50).

    Parameters
    ----------
    params
        The vehicle, designed for and flown (:meth:`MonospinnerParams.reference` by default).
    n_samples, seed
        Number of throws; seed of the sampling and of the noise.
    settings
        The MPC's settings (default :class:`~omnispin.toolbox.monospinner.mpc.MPCSettings`).
    max_rate_fraction, max_angle_deg, duration, noise
        The throws and the flight, as in :func:`region_of_attraction`.
    costs
        The weights ``Q``, ``R`` of both controllers (thesis defaults, :class:`LQRCosts`).
    estimator
        ``"ekf"`` or ``"kalman"``, one of :data:`ROA_ESTIMATORS` (see :func:`roa_maps`).
    progress
        Show a progress bar over the simulated time of each controller's flights.

    Returns
    -------
    dict
        ``{"lqr": fraction, "mpc": fraction, "samples": n_samples, "saturated_at_release":
        {"lqr": fraction, "mpc": fraction, "samples": n}}``, the last over the throws whose
        LQR command at release lies outside ``[0, f_max]``
        (:attr:`RegionOfAttraction.saturated_at_release`; fractions ``None`` if there are none).

    Raises
    ------
    ParameterError
        If ``estimator`` is not one of :data:`ROA_ESTIMATORS`.

    Examples
    --------
    On small throws, far from the thrust limit, both controllers recover every one:

    >>> fractions = compare_roa(n_samples=8, max_rate_fraction=0.1, max_angle_deg=5.0,
    ...                         duration=1.5)
    >>> fractions["lqr"], fractions["mpc"], fractions["saturated_at_release"]["samples"]
    (1.0, 1.0, 0)
    """
    maps = roa_maps(params, n_samples, seed, settings, max_rate_fraction, max_angle_deg,
                    duration, noise, costs, estimator, progress)  # fmt: skip
    return {
        "lqr": float(maps["lqr"].recovered.mean()),
        "mpc": float(maps["mpc"].recovered.mean()),
        "samples": int(n_samples),
        "saturated_at_release": saturated_fractions(maps),
    }


def saturated_fractions(maps: dict[str, RegionOfAttraction]) -> dict[str, float | int | None]:
    """Fraction of the throws saturated at release that each controller of ``maps`` recovers.

    Parameters
    ----------
    maps
        :func:`roa_maps`'s result (both controllers on the same throws).

    Returns
    -------
    dict
        ``{"lqr": f, "mpc": f, "samples": n}``: ``n`` throws whose LQR command at release,
        ``f_bar - K_d x_0`` (4.50), lies outside ``[0, f_max]``; the fractions are ``None``
        when ``n = 0``.

    Examples
    --------
    Of four throws the last two saturate at release; the LQR recovers neither of them, the
    MPC one. Without saturated throws there is no fraction:

    >>> import numpy as np
    >>> from dataclasses import replace
    >>> zeros = np.zeros(4)
    >>> lqr = RegionOfAttraction(
    ...     rate_fraction=zeros, rate_direction=np.zeros((3, 4)), roll=zeros, pitch=zeros,
    ...     recovered=np.array([True, True, False, False]),
    ...     saturated_at_release=np.array([False, False, True, True]),
    ...     rate_edges=np.array([0.0, 1.0]), tilt_edges=np.array([0.0, 1.0]),
    ...     probability=np.array([[0.5]]), counts=np.array([[4]]),
    ...     recovery_time=zeros, final_distance=zeros)
    >>> mpc = replace(lqr, recovered=np.array([True, True, True, False]))
    >>> saturated_fractions({"lqr": lqr, "mpc": mpc})
    {'lqr': 0.0, 'mpc': 0.5, 'samples': 2}
    >>> unsaturated = replace(lqr, saturated_at_release=np.zeros(4, dtype=bool))
    >>> saturated_fractions({"lqr": unsaturated, "mpc": unsaturated})
    {'lqr': None, 'mpc': None, 'samples': 0}
    """
    saturated = maps["lqr"].saturated_at_release
    n = int(saturated.sum())
    out: dict[str, float | int | None] = {
        name: float(roa.recovered[saturated].mean()) if n else None
        for name, roa in maps.items()
    }
    out["samples"] = n
    return out
