"""The Omav's Kalman-filter wrench observer as a compensator block, and wind gusts to test it.

:class:`WrenchObserver` estimates the external wrench acting on the vehicle (a wind gust, a
push) and cancels it, with the learned actuation mismatch in its process model and the GP's
predictive variance as process noise, as the thesis proposes for future work (the model is in
:func:`omnispin.symbolic.omav_observer.wrench_observer`; ``docs/omav.md``, "Wrench
observer"). With a GP it can run in front of the GP compensation (5.15)-(5.18), one
compensator block of the loop; without one it is the classical disturbance observer, whose
external wrench lumps the actuation mismatch in. :func:`wind_gust` is a disturbance block of
the loop: a "1 - cosine" gust force.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from omnispin.solvers.omav_observer_codegen import CompiledWrenchObserver, write_sources
from omnispin.symbolic.gp import GPModel, posterior_mean, posterior_variance
from omnispin.symbolic.omav import STATE
from omnispin.symbolic.omav_observer import (
    FILTER_STATE,
    OBSERVER_PARAMETERS,
    OBSERVER_STATE,
    gust_disturbance,
    wrench_observer,
)
from omnispin.toolbox.loop import BlockRunner, CasadiBlock
from omnispin.toolbox.omav.control import Estimate
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.params import ParameterError

__all__ = ["BACKENDS", "NMPC_ACTUATOR_TIME_CONSTANT_S", "ObserverSettings", "WrenchObserver",
           "estimate_errors", "gust_force", "wind_gust"]

#: Where :class:`WrenchObserver` runs its filter: CasADi (the block of the loop), or the
#: generated C a flight computer runs (:mod:`omnispin.solvers.omav_observer_codegen`).
BACKENDS: tuple[str, ...] = ("casadi", "c")
#: The actuators' time constant [s] the observer's prediction takes in front of the NMPC
#: (``ObserverSettings.actuator_time_constant_s``). A filter that ignores the actuators' lag
#: closes a loop through them that the NMPC's tight tracking drives unstable on the default
#: plant (it diverges after 2.7 s of the figure-8; the geometric controller flies best without
#: the lag); 0.02 s is the order of a multirotor motor's time constant (the default plant's
#: motors; its servos take 0.04 s). ``omnispin omav fly --controller nmpc --observer`` takes it.
NMPC_ACTUATOR_TIME_CONSTANT_S = 0.02


@dataclass(frozen=True)
class ObserverSettings:
    """Noise levels of the wrench observer (standard deviations; the thesis gives none).

    And how the GP's predictive variance (5.13) in its process noise is computed.

    Attributes
    ----------
    velocity_std_m_s
        Noise of the state estimator's velocity, the filter's measurement [m/s]. The default
        is about the velocity error of the default estimator (alpha-beta filter on the
        0.5 mm motion capture, 100 Hz, with the accelerometer in between) in flight.
    rate_std_rad_s
        Noise of the estimate's body rates [rad/s]: the gyro's (``SimulationConfig``
        default).
    velocity_walk, rate_walk
        Process noise of velocity and rates beyond the modelled wrench [m/s/sqrt(s)],
        [rad/s/sqrt(s)].
    force_walk_N, torque_walk_N_m
        Random-walk densities of the external force and torque [N/sqrt(s)], [N m/sqrt(s)]:
        how fast the external wrench may change. 5 N/sqrt(s) lets a force of several newtons
        (a wind gust on a 0.8 m vehicle) build up within a second.
    force_initial_N, torque_initial_N_m
        Standard deviations of the external force and torque at the start.
    reject
        Cancel the estimated external wrench (``True``) or only estimate it (``False``).
    actuator_time_constant_s
        Time constant [s] of a first-order lag between the command and the actuators' wrench
        in the filter's prediction; 0 (the default): none, the nominal actuation of the thesis
        (static). The loop the observer closes through the actuators stays stable behind a
        fast controller (the NMPC: :data:`NMPC_ACTUATOR_TIME_CONSTANT_S`) or with slow
        actuators when their lag is in its model.
    variance
        ``"exact"``: (5.13) with the ``N x N`` factor of each GP as a constant; ``"local"``:
        conditioned on the ``local_points`` nearest training points only (an upper bound of
        it, :func:`omnispin.symbolic.gp.posterior_variance`), whose generated C holds the
        training inputs only: about 1 MB of flash less for 200 points and three GPs.
    local_points
        ``M`` of the local variance (8, as the GP compensation's C,
        :class:`~omnispin.solvers.compensation.CompensatorSettings`).

    Raises
    ------
    ParameterError
        If a level is not a positive finite number, the variance not ``"exact"`` or
        ``"local"`` or ``local_points`` not a positive integer, naming it.

    Examples
    --------
    >>> ObserverSettings().force_walk_N
    5.0
    >>> ObserverSettings(rate_std_rad_s=0.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: rate_std_rad_s: must be a positive finite number
    """

    velocity_std_m_s: float = 0.01
    rate_std_rad_s: float = 0.005
    velocity_walk: float = 0.05
    rate_walk: float = 0.05
    force_walk_N: float = 5.0
    torque_walk_N_m: float = 0.5
    force_initial_N: float = 2.0
    torque_initial_N_m: float = 0.2
    reject: bool = True
    actuator_time_constant_s: float = 0.0
    variance: str = "exact"
    local_points: int = 8

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if name in ("reject", "variance", "local_points", "actuator_time_constant_s"):
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ParameterError(name, "must be a positive finite number")
        lag = self.actuator_time_constant_s
        if not (isinstance(lag, (int, float)) and math.isfinite(lag) and lag >= 0):
            raise ParameterError("actuator_time_constant_s", "must be a finite number >= 0 [s]")
        if self.variance not in ("exact", "local"):
            raise ParameterError("variance", f"must be 'exact' or 'local' (got {self.variance!r})")
        if (isinstance(self.local_points, bool) or not isinstance(self.local_points, int)
                or self.local_points < 1):
            raise ParameterError("local_points", "must be a positive integer")


class WrenchObserver:
    """Kalman-filter observer of the external wrench, a compensator block of the Omav's loop.

    Each control period it predicts the velocity, the body rates and the external wrench with
    the command it sent last (and the learned mismatch of ``model``), corrects them with the
    state estimate, and sends ``W_cmd = compensator(W_des - (R^T d_F, d_M))``
    (:func:`omnispin.symbolic.omav_observer.wrench_observer`).

    Parameters
    ----------
    params
        The vehicle.
    dt
        The control period [s] (``SimulationConfig.dt_control``).
    model
        The GP of the actuation mismatch (5.10) in the process model, its variance (5.13) as
        process noise; ``None``: no model (the observer lumps the mismatch in).
    compensator
        A compensator run after the rejection, normally the
        :class:`~omnispin.solvers.compensation.GPCompensator` of ``model``; ``None``: none.
        With ``backend="casadi"`` its CasADi block (``casadi_block()``) runs inside the
        observer's; with ``"c"`` it is called as a compensator,
        ``compensator(W, estimate=..., t=...)`` (a ``GPCompensator`` with ``backend="c"``:
        the flight computer's C), and the command it returns is what the filter is told was
        sent.
    settings
        Noise levels (:class:`ObserverSettings`).
    backend
        ``"casadi"`` (the loop's block) or ``"c"``: the filter in its generated C, compiled
        for this host (cached) and called through ctypes, the code a flight computer runs
        (:class:`omnispin.solvers.omav_observer_codegen.CompiledWrenchObserver`).

    Attributes
    ----------
    function
        The filter alone, :func:`~omnispin.symbolic.omav_observer.wrench_observer` with this
        observer's model and no inner compensator (what :meth:`write_c` generates).
    parameters
        Its parameter vector (:data:`~omnispin.symbolic.omav_observer.OBSERVER_PARAMETERS`).
    estimates : list of numpy.ndarray
        The external wrench after each call from Python, ``(d_F^E, d_M^B)``.
    statuses : collections.Counter
        With ``backend="c"``: the C's status names over the calls (``"ok"`` normally).

    Examples
    --------
    On the nominal plant in a steady 4 N wind along x (no sensor noise), the observer finds
    the force within 3 s of the pitching trajectory, and with it cancelled the vehicle ends
    2 mm from the reference instead of 83 mm:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams, SimulationConfig, simulate, trajectory
    >>> omav, config = OmavParams.reference(), SimulationConfig(
    ...     position_noise_m=0.0, attitude_noise_rad=0.0, gyro_noise_rad_s=0.0,
    ...     accel_noise_m_s2=0.0)
    >>> wind = wind_gust(steady_N=[4.0, 0.0, 0.0])
    >>> observer = WrenchObserver(omav, config.dt_control)
    >>> flights = [simulate(omav, trajectory("pitch"), plant="nominal", config=config,
    ...                     duration_s=3.0, compensator=c, disturbance=wind)
    ...            for c in (None, observer)]
    >>> (np.round(observer.estimates[-1][:3], 1) + 0.0).tolist()
    [4.0, 0.0, 0.0]
    >>> [round(float(np.abs(log.position_error()[-1]).max()), 3) for log in flights]
    [0.083, 0.002]
    """

    def __init__(
        self,
        params: OmavParams,
        dt: float,
        *,
        model: GPModel | None = None,
        compensator: Any = None,
        settings: ObserverSettings | None = None,
        backend: str = "casadi",
    ) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ParameterError("dt", "must be a positive finite number [s]")
        if backend not in BACKENDS:
            raise ParameterError("backend", f"must be one of {BACKENDS} (got {backend!r})")
        self.params, self.dt, self.model = params, float(dt), model
        self.compensator, self.backend = compensator, backend
        self.settings = settings if settings is not None else ObserverSettings()
        local = self.settings.local_points if self.settings.variance == "local" else None
        gp = () if model is None else (posterior_mean(model), posterior_variance(model, local),
                                       tuple(int(i) for i in model.output_index))  # fmt: skip
        self._gp = gp
        self.function = wrench_observer(*gp)
        s = self.settings
        self.parameters = OBSERVER_PARAMETERS.pack(
            vehicle=params.vector(), dt=self.dt, q_velocity=s.velocity_walk**2,
            q_rate=s.rate_walk**2, q_force=s.force_walk_N**2, q_torque=s.torque_walk_N_m**2,
            r_velocity=s.velocity_std_m_s**2, r_rate=s.rate_std_rad_s**2,
            p_force=s.force_initial_N**2, p_torque=s.torque_initial_N_m**2,
            reject=float(s.reject), actuator_time_constant=s.actuator_time_constant_s,
        )  # fmt: skip
        self._block: CasadiBlock | None = None
        self._runner: BlockRunner | None = None
        self._compiled: CompiledWrenchObserver | None = None
        if backend == "c":
            self._compiled = CompiledWrenchObserver(self.function, self.parameters)
        else:
            self._runner = BlockRunner(self.casadi_block())
        self.estimates: list[np.ndarray] = []
        self.statuses: Counter[str] = Counter()

    def casadi_block(self) -> CasadiBlock:
        """The observer (with its inner compensator) as a block of the compiled loop."""
        if self._block is None:
            inner = None if self.compensator is None else self.compensator.casadi_block()
            function = (self.function if inner is None
                        else wrench_observer(*self._gp, inner=inner.function))  # fmt: skip
            own, state0 = self.parameters, np.zeros(OBSERVER_STATE.size)
            if inner is not None:
                own, state0 = np.r_[own, inner.params], np.r_[state0, inner.state0]
            self._block = CasadiBlock(function, state0, own)
        return self._block

    def compiled(self) -> CompiledWrenchObserver:
        """The generated C of the observer (without the compensator), compiled for this host.

        The one this observer runs with ``backend="c"``; else a new one (built, or loaded
        from the cache).
        """
        return self._compiled or CompiledWrenchObserver(self.function, self.parameters)

    def write_c(
        self, directory: str | Path, *, target: str = "host",
        example: tuple[ArrayLike, ArrayLike, ArrayLike] | None = None,
    ) -> list[Path]:  # fmt: skip
        """Write the observer's C package for a flight computer; return the files.

        :func:`omnispin.solvers.omav_observer_codegen.write_sources` with this observer's
        filter (and model) and parameters; a compensator after it has its own C
        (:func:`omnispin.solvers.compensation_codegen.write_sources`).
        """
        return write_sources(self.function, self.parameters, directory,
                             with_model=self.model is not None, target=target,
                             example=example)  # fmt: skip

    def replay(self, wrenches_des: ArrayLike, estimates: ArrayLike,
               wrenches_sent: ArrayLike) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """The filter alone (CasADi) along a recorded sequence, from its start.

        What the C example program does (``omnispin_observer_example.c``): each period
        :attr:`function` of ``W_des`` and the estimate, then the command sent that period in
        place of its own output (``omnispin_observer_sent``), as when a compensation follows.
        This observer's own state is not touched.

        Returns
        -------
        tuple
            The filter's wrench ``W_des - (R^T d_F, d_M)`` (K, 6) and the external wrench
            after each period (K, 6).
        """
        w = np.asarray(wrenches_des, dtype=float).reshape(-1, 6)
        e = np.asarray(estimates, dtype=float).reshape(w.shape[0], -1)
        sent = np.asarray(wrenches_sent, dtype=float).reshape(w.shape[0], 6)
        state = np.zeros(OBSERVER_STATE.size)
        out, external = np.zeros_like(w), np.zeros_like(w)
        for k in range(w.shape[0]):
            wrench, state = (np.asarray(v).ravel()
                             for v in self.function(w[k], e[k], 0.0, state, self.parameters))
            z = FILTER_STATE.split(OBSERVER_STATE.split(state)["z"])
            out[k], external[k] = wrench, np.r_[z["d_F"], z["d_M"]]
            state[OBSERVER_STATE["W_prev"]] = sent[k]
        return out, external

    def reset(self) -> None:
        """Restart the filter (and the compensator) and forget the estimates."""
        if self._compiled is not None:
            self._compiled.reset()
            if hasattr(self.compensator, "reset"):
                self.compensator.reset()
        else:
            self._runner.reset()
        self.estimates = []
        self.statuses = Counter()

    @property
    def external_wrench(self) -> np.ndarray:
        """The current estimate of the external wrench ``(d_F^E, d_M^B)`` [N, N m]."""
        if self._compiled is not None:
            return self._compiled.external_wrench
        z = FILTER_STATE.split(OBSERVER_STATE.split(self._runner.state[: OBSERVER_STATE.size])["z"])
        return np.r_[z["d_F"], z["d_M"]]

    def __call__(
        self, wrench_des: ArrayLike, *, estimate: Estimate | None = None, t: float = 0.0
    ) -> np.ndarray:
        """The wrench command of this control period; ``estimate`` is required."""
        if estimate is None:
            raise ParameterError("estimate", "the wrench observer needs the state estimate")
        wrench = np.asarray(wrench_des, dtype=float).ravel()
        if wrench.size != 6:
            raise ParameterError("wrench_des", f"must have the 6 entries of a wrench "
                                 f"(got {wrench.size})")  # fmt: skip
        if self._compiled is None:
            (w_cmd,) = self._runner(wrench, estimate.vector(), t)
        else:
            status, w_cmd = self._compiled.step(wrench, estimate.vector())
            self.statuses[status] += 1
            if self.compensator is not None:
                w_cmd = np.asarray(self.compensator(w_cmd, estimate=estimate, t=t),
                                   dtype=float).ravel()
                self._compiled.sent(w_cmd)
        self.estimates.append(self.external_wrench)
        return w_cmd


def wind_gust(
    gust_N: ArrayLike = (0.0, 0.0, 0.0),
    *,
    start_s: float = 0.0,
    duration_s: float = 1.0,
    steady_N: ArrayLike = (0.0, 0.0, 0.0),
) -> CasadiBlock:
    """A wind gust as the loop's disturbance block: a "1 - cosine" force in E plus a steady one.

    ``f^E(t) = steady + gust (1 - cos(2 pi (t - start) / duration)) / 2`` during the gust,
    ``steady`` outside it, at the centre of mass
    (:func:`omnispin.symbolic.omav_observer.gust_disturbance`).

    Raises
    ------
    ParameterError
        If a force is not three finite numbers or ``duration_s`` is not positive.

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.toolbox.loop import BlockRunner
    >>> from omnispin.symbolic.omav import STATE
    >>> gust = BlockRunner(wind_gust([0.0, 6.0, 0.0], start_s=1.0, duration_s=2.0))
    >>> level = STATE.pack(p=np.zeros(3), v=np.zeros(3), q=[1, 0, 0, 0], omega=np.zeros(3))
    >>> [round(float(gust(t, level)[0][1]), 6) for t in (0.5, 1.5, 2.0, 3.5)]
    [0.0, 3.0, 6.0, 0.0]
    """
    forces = {}
    for name, value in (("gust_N", gust_N), ("steady_N", steady_N)):
        v = np.asarray(value, dtype=float).ravel()
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ParameterError(name, "must be three finite numbers [N]")
        forces[name] = v
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ParameterError("duration_s", "must be a positive finite number [s]")
    if not math.isfinite(start_s):
        raise ParameterError("start_s", "must be finite [s]")
    params = np.r_[forces["steady_N"], forces["gust_N"], start_s, duration_s]
    return CasadiBlock(gust_disturbance(), params=params)


def gust_force(gust: CasadiBlock, t: ArrayLike) -> np.ndarray:
    """The force ``f^E(t)`` [N] of a :func:`wind_gust` block at the times ``t``, shape (n, 3).

    Examples
    --------
    >>> gust_force(wind_gust([2.0, 0.0, 0.0], start_s=1.0, duration_s=2.0), [0.0, 2.0]).tolist()
    [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]]
    """
    level = STATE.pack(p=np.zeros(3), v=np.zeros(3), q=[1.0, 0.0, 0.0, 0.0], omega=np.zeros(3))
    times = np.atleast_1d(np.asarray(t, dtype=float))
    runner = BlockRunner(gust)
    return np.array([runner(time, level)[0][:3] for time in times]).reshape(times.size, 3)


def estimate_errors(observer: WrenchObserver, gust: CasadiBlock | None) -> dict[str, list[float]]:
    """RMS errors of the observer's external wrench over a flight, against a gust's truth.

    The estimates of ``WrenchObserver.estimates`` (one per control period from ``t = 0``)
    against the gust's force (zero without one) and zero external torque.

    Returns
    -------
    dict
        ``{"force_N": [3], "torque_N_m": [3]}``: the RMS error per axis (force in E, torque
        in B).
    """
    estimates = np.asarray(observer.estimates, dtype=float).reshape(-1, 6)
    times = np.arange(estimates.shape[0]) * observer.dt
    truth = np.zeros_like(estimates)
    if gust is not None and times.size:
        truth[:, :3] = gust_force(gust, times)
    with np.errstate(over="ignore", invalid="ignore"):  # an estimate blown up: inf
        rms = np.sqrt(np.mean((estimates - truth) ** 2, axis=0)) if times.size else np.zeros(6)
    return {"force_N": rms[:3].tolist(), "torque_N_m": rms[3:].tolist()}
