"""Flight scenarios of the Monospinner's experiments (Part A, section 7; Figs. 4.8, 4.9).

* :func:`takeoff` -- take-off from the rotating platform (section 7.1). On the platform the
  vehicle can only turn about its axis ``n_a``, which the bearing holds vertical; the thrust
  command is ramped from zero to the hover thrust and the propeller torque spins the vehicle
  up against the airframe drag (:func:`platform_phase`). Once the spin rate is close to the
  hover rate ``omega_bar`` the full control is switched on and the vehicle takes off to the
  reference; the reference steps by 1 m in y at 15 s.
* :func:`hand_launch` -- the vehicle is thrown with its body rates and roll/pitch off the
  hover equilibrium (section 7.2) and the controller is switched on at release.

The plant may differ from the vehicle the controller was designed for (``plant=``); the
thesis's Fig. 4.8 shows a steady height offset caused by such a discrepancy between the
expected and the true hover solution, which an integral term on the height removes
(:meth:`omnispin.toolbox.monospinner.blocks.LQRController.with_integral`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from omnispin.solvers.monospinner_flight_codegen import CompiledFlightStep
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.monospinner import (
    C_FRAME_BLOCKS,
    C_FRAME_LAYOUT,
    INERTIAL_BLOCKS,
    INERTIAL_LAYOUT,
    N_INERTIAL,
    REDUCED_BLOCKS,
)
from omnispin.symbolic.monospinner_loop import platform_rhs
from omnispin.toolbox.flight_log import numbers, read_columns
from omnispin.toolbox.loop import CasadiBlock, NumericFunction
from omnispin.toolbox.monospinner.blocks import ControllerBlock, EstimatorBlock, LQRController
from omnispin.toolbox.monospinner.closed_loop import (
    SimulationConfig,
    Trajectories,
    simulate,
    simulate_batch,
)
from omnispin.toolbox.monospinner.control import ControllerDesign
from omnispin.toolbox.monospinner.frames import (
    from_c_frame,
    hover_state,
    reduced_deviation,
    to_c_frame,
)
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.params import ParameterError
from scipy.spatial.transform import Rotation

__all__ = [
    "RECOVERY_POSITION_M",
    "RECOVERY_RATE_FRACTION",
    "RECOVERY_TILT_RAD",
    "STEP_TIME",
    "FlightResult",
    "PlatformPhase",
    "assess",
    "euler_123",
    "flight_summary",
    "hand_launch",
    "hand_launch_state",
    "platform_phase",
    "read_waypoints",
    "takeoff",
]

#: State of the platform phase: spin rate about ``n_a``, thrust and the angle turned.
_PLATFORM = Layout("Omega", "f_P", "angle")
#: Thesis's Fig. 4.8 timing: the reference steps in y at 15 s.
STEP_TIME = 15.0
#: Recovery criteria over the last second of a flight: position error, roll/pitch of
#: ``R^CL`` and body-rate deviation relative to ``omega_bar``.
RECOVERY_POSITION_M = 0.25
RECOVERY_TILT_RAD = 0.1
RECOVERY_RATE_FRACTION = 0.1
#: Columns of a waypoint file (:func:`read_waypoints`).
WAYPOINT_COLUMNS: tuple[str, ...] = ("t_s", "x_m", "y_m", "z_m")


@dataclass(frozen=True)
class PlatformPhase:
    """The spin-up on the platform: time, spin rate about ``n_a``, thrust and attitude.

    Examples
    --------
    One second of spin-up, the thrust command ramped to ``f_bar`` over the first half and
    recorded every 10 ms: every attitude is a unit quaternion, the body rates lie along
    ``n_a``, the motor lags the command (4.42), and the spin rate rises all along:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import INERTIAL_BLOCKS
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> phase = platform_phase(design, vehicle, ramp=(0.0, 0.5), max_time=1.0)
    >>> phase.t.shape, phase.plant.shape, phase.release_time
    ((101,), (101, 14), 1.0)
    >>> bool(np.allclose(np.linalg.norm(phase.plant[:, INERTIAL_BLOCKS["q"]], axis=1), 1.0))
    True
    >>> n_a = design.lin.R_CB[2]
    >>> bool(np.allclose(np.cross(phase.plant[:, INERTIAL_BLOCKS["omega"]], n_a), 0.0))
    True
    >>> bool(np.isclose(phase.f_com[-1], design.f_bar)), bool(phase.thrust[-1] < design.f_bar)
    (True, True)
    >>> bool(np.all(np.diff(phase.spin_rate) > 0))
    True
    """

    t: np.ndarray  #: [s]
    spin_rate: np.ndarray  #: Omega about n_a [rad/s]
    thrust: np.ndarray  #: f_P [N]
    f_com: np.ndarray  #: thrust command [N]
    plant: np.ndarray  #: inertial states (T, 14)
    release_time: float  #: when the full control was switched on [s]


def platform_phase(
    design: ControllerDesign,
    plant: MonospinnerParams,
    ramp: tuple[float, float] = (1.0, 8.0),
    tolerance: float = 0.01,
    max_time: float = 14.0,
    record_every: float = 0.01,
) -> PlatformPhase:
    """Spin-up on the rotating platform, (4.2) constrained to the bearing axis, (4.42).

    The bearing holds the controller's ``n_a`` (4.9) vertical and the centre of mass at the
    origin; the vehicle turns about ``n_a`` at ``Omega`` driven by the propeller torque
    ``kappa f_P`` and the thrust moment and braked by the airframe drag (4.7). The thrust
    command rises linearly from 0 to ``f_bar`` over ``ramp``. The full control is switched on
    at the first record time after the ramp at which ``|Omega - omega_bar| < tolerance
    omega_bar`` (at ``max_time`` at the latest). Integrated with RK4 at the control period.

    Examples
    --------
    A quick spin-up (ramp over 0.5 s) with a loose tolerance of 80 %: the vehicle is released
    at the first record with ``Omega > 0.2 omega_bar``, and the phase ends there:

    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> phase = platform_phase(design, vehicle, ramp=(0.0, 0.5), tolerance=0.8, max_time=2.0)
    >>> phase.release_time, float(phase.t[-1])
    (0.8, 0.8)
    >>> (phase.spin_rate[-2:] / design.lin.omega_bar).round(4).tolist()  # the last two records
    [0.1998, 0.204]
    """
    lin = design.lin
    dt = design.dt
    n_a = lin.R_CB[2]  # the C-frame's z-axis in B (4.13)
    p = plant.vector()
    rhs = NumericFunction(platform_rhs(plant.drag_law))
    x0 = hover_state(design)
    q0 = x0[INERTIAL_BLOCKS["q"]]
    R0 = Rotation.from_quat(np.r_[q0[1:], q0[0]])  # (w, x, y, z) -> (x, y, z, w)
    stride = int(round(record_every / dt))

    def command(t: float) -> float:
        return design.f_bar * float(np.clip((t - ramp[0]) / (ramp[1] - ramp[0]), 0.0, 1.0))

    spin, thrust, angle = (_PLATFORM.index(name) for name in _PLATFORM.names)

    def f(state: np.ndarray, u: float) -> np.ndarray:
        (x_dot,) = rhs(state[spin], state[thrust], u, p, n_a)
        return np.append(x_dot, state[spin])  # (Omega_dot, f_P_dot, angle_dot = Omega)

    state = np.zeros(_PLATFORM.size)
    rows = [(0.0, 0.0, 0.0, 0.0, 0.0)]
    k = 0
    release = max_time
    while k * dt < max_time - 1e-12:
        u = command(k * dt)
        k1 = f(state, u)
        k2 = f(state + 0.5 * dt * k1, u)
        k3 = f(state + 0.5 * dt * k2, u)
        k4 = f(state + dt * k3, u)
        state = state + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        k += 1
        if k % stride == 0:
            rows.append((k * dt, state[spin], state[thrust], u, state[angle]))
            close = abs(state[spin] - lin.omega_bar) < tolerance * lin.omega_bar
            if k * dt >= ramp[1] and close:
                release = k * dt
                break
    t, spin_rate, f_P, f_com, angles = np.array(rows).T
    attitude = Rotation.from_euler("z", angles[:, None]) * R0
    quat = attitude.as_quat()[:, [3, 0, 1, 2]]
    quat *= np.where(quat[:, :1] < 0, -1.0, 1.0)
    states = np.zeros((t.size, N_INERTIAL))
    states[:, INERTIAL_BLOCKS["q"]] = quat
    states[:, INERTIAL_BLOCKS["omega"]] = spin_rate[:, None] * n_a[None, :]
    states[:, INERTIAL_BLOCKS["f_P"]] = f_P[:, None]
    return PlatformPhase(t, spin_rate, f_P, f_com, states, float(release))


@dataclass(frozen=True)
class FlightResult:
    """One scenario: the closed-loop trajectory and its verdict.

    The flight is the closed loop of the scenario's blocks (by default the LQR (4.44) and the
    Kalman filter (4.49)) with the noise of (4.47), (4.50); the verdict compares it with the
    equilibrium (4.27).

    Attributes
    ----------
    flight
        Closed-loop trajectory after the controller was switched on.
    recovered
        Alive, and over the last second within :data:`RECOVERY_POSITION_M` of the
        reference, roll/pitch of ``R^CL`` within :data:`RECOVERY_TILT_RAD` and body rates
        within :data:`RECOVERY_RATE_FRACTION` of ``omega_bar``.
    final_position_error
        Mean distance of the hover circle's centre from the reference over the last second [m].
    height_offset
        Mean height error ``s_z - z_ref`` over the last second [m].
    platform
        The platform phase (take-off only).

    Examples
    --------
    The verdicts of half a second of noise-free hover (recovered, exactly at the reference)
    and of the first half second after the throw of Fig. 4.9 (30 % too slow, 20 deg off):
    alive, but not yet back:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, SimulationConfig
    >>> from omnispin.toolbox.monospinner import design_controller, simulate
    >>> from omnispin.toolbox.monospinner.frames import reduced_deviation, to_c_frame
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> config = SimulationConfig(duration_s=0.5, noise=False)
    >>> hover = assess(simulate(vehicle, design, config=config), design, window=0.5)
    >>> hover.recovered, bool(hover.final_position_error < 1e-6), hover.platform
    (True, True, None)
    >>> omega_bar_B = design.lin.R_CB.T @ np.array([0.0, 0.0, design.lin.omega_bar])
    >>> x0 = hand_launch_state(design, -0.3 * omega_bar_B, np.radians(20), np.radians(20))
    >>> x_hat0 = reduced_deviation(to_c_frame(x0, design), design)
    >>> flight = simulate(vehicle, design, config=config, x0=x0, x_hat0=x_hat0)
    >>> throw = assess(flight, design, window=0.5)
    >>> throw.flight is flight, bool(flight.alive[0]), throw.recovered
    (True, True, False)
    """

    flight: Trajectories
    recovered: bool
    final_position_error: float
    height_offset: float
    platform: PlatformPhase | None = None


def assess(flight: Trajectories, design: ControllerDesign, window: float = 1.0) -> FlightResult:
    """Recovery verdict of vehicle 0 of ``flight`` over its last ``window`` seconds.

    Examples
    --------
    Noise-free hover is recovered exactly; a flight started 1 m below the reference is
    still far below it half a second later:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, SimulationConfig
    >>> from omnispin.toolbox.monospinner import design_controller, hover_state, simulate
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> config = SimulationConfig(duration_s=0.5, noise=False)
    >>> result = assess(simulate(vehicle, design, config=config), design, window=0.5)
    >>> result.recovered, bool(result.final_position_error < 1e-6)
    (True, True)
    >>> low = hover_state(design, s_ref=np.array([0.0, 0.0, -1.0]))
    >>> result = assess(simulate(vehicle, design, config=config, x0=low), design, window=0.1)
    >>> result.recovered, round(result.height_offset, 1)
    (False, -0.8)
    """
    last = flight.t >= flight.t[-1] - window + 1e-9
    x = flight.plant[last, 0].T
    s_ref = flight.s_ref[last, 0].T
    psi_L = design.lin.omega_bar * flight.t[last]
    y = to_c_frame(x, design, psi_L, s_ref)
    dev = reduced_deviation(y, design)
    # The centre of the hover circle: the reference plus the C-frame offset s_bar^C.
    centre_error = np.linalg.norm(dev[REDUCED_BLOCKS["s"]], axis=0)
    tilt = max(np.max(np.abs(dev[REDUCED_BLOCKS[name]])) for name in ("phi", "theta"))
    rates = np.max(np.linalg.norm(dev[REDUCED_BLOCKS["omega"]], axis=0)) / design.lin.omega_bar
    error = float(np.mean(centre_error))
    recovered = bool(
        flight.alive[0]
        and np.all(np.isfinite(dev))
        and np.max(centre_error) < RECOVERY_POSITION_M
        and tilt < RECOVERY_TILT_RAD
        and rates < RECOVERY_RATE_FRACTION
    )
    z = INERTIAL_LAYOUT.index("s_z")
    height = float(np.mean(x[z] - s_ref[2]))
    return FlightResult(flight, recovered, error, height)


def takeoff(
    design: ControllerDesign,
    plant: MonospinnerParams,
    height: float = 1.0,
    step: float = 1.0,
    end_time: float = 25.0,
    integral_weight: float | None = None,
    seed: int = 0,
    noise: bool = True,
    controller: ControllerBlock | CasadiBlock | None = None,
    estimator: EstimatorBlock | CasadiBlock | None = None,
    flight_code: CompiledFlightStep | None = None,
) -> FlightResult:
    """Take-off from the rotating platform and a 1 m step in y at 15 s (Fig. 4.8).

    Parameters
    ----------
    design
        The controller (designed for the nominal vehicle).
    plant
        The flown vehicle (may differ from the nominal one).
    height
        Reference height above the platform after take-off [m].
    step
        Size of the reference step in y at :data:`STEP_TIME` [m].
    end_time
        End of the simulation [s].
    integral_weight
        ``None`` for the LQR (4.44); otherwise the weight of the height integral
        (:func:`omnispin.toolbox.monospinner.control.integral_gains`).
    seed, noise
        Noise of (4.47), (4.50).
    controller, estimator
        The blocks flown after the switch-on (CasADi blocks, as :func:`simulate_batch` flies
        them, e.g. :class:`~omnispin.toolbox.monospinner.mpc.MPCController` and
        :class:`~omnispin.toolbox.monospinner.blocks.ConstantGainEKF`); the LQR (4.44) and
        the Kalman filter (4.49) by default. The estimator starts from the true deviation.
    flight_code
        The compiled C of a flight code (:meth:`~omnispin.toolbox.monospinner.FlightCode.
        compiled`) flown instead of the blocks (software in the loop, :func:`simulate`; its
        estimator starts from the true deviation).

    Returns
    -------
    FlightResult
        The flight after the controller is switched on, its recovery verdict over the last
        second (with the reference after the step) and the platform phase.

    Raises
    ------
    ParameterError
        If ``height`` is not finite, ``end_time`` does not leave 2 s after the step at
        :data:`STEP_TIME`, or both ``controller`` and ``integral_weight`` are given.

    Examples
    --------
    A vehicle 3 % heavier than the controller's model spins up on the platform, is released
    from it at 11.16 s, lifts off and follows the step to ``(0, 1, 1) m``, but settles about
    0.16 m low (the offset of Fig. 4.8); the height integral removes most of the offset:

    >>> from omnispin.symbolic.monospinner import INERTIAL_LAYOUT
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> heavy = vehicle.replace(mass=1.03 * vehicle.mass)
    >>> plain = takeoff(design, heavy)
    >>> plain.platform.release_time, float(plain.flight.t[0])  # the flight starts at release
    (11.16, 11.16)
    >>> z = plain.flight.plant[:, 0, INERTIAL_LAYOUT.index("s_z")]
    >>> float(z[0]), bool(z[-1] > 0.8), plain.flight.s_ref[-1, 0].tolist()
    (0.0, True, [0.0, 1.0, 1.0])
    >>> plain.recovered, round(plain.height_offset, 2)
    (True, -0.16)
    >>> held = takeoff(design, heavy, integral_weight=0.3)
    >>> held.recovered, bool(abs(held.height_offset) < 0.02)
    (True, True)
    >>> takeoff(design, vehicle, end_time=16.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: end_time: must be at least 17 s (2 s past the step ...
    """
    if not np.isfinite(height):
        raise ParameterError("height", "must be finite")
    if not end_time >= STEP_TIME + 2.0:
        raise ParameterError("end_time", f"must be at least {STEP_TIME + 2.0:g} s (2 s past the "
                             f"step at {STEP_TIME:g} s; got {end_time!r})")  # fmt: skip
    if controller is not None and integral_weight is not None:
        raise ParameterError("integral_weight", "is the LQR's: give it or a controller, not both")
    phase = platform_phase(design, plant)
    t_on = phase.release_time
    x0 = phase.plant[-1]
    psi0 = design.lin.omega_bar * t_on
    s_ref0 = np.array([0.0, 0.0, height])
    x_hat0 = reduced_deviation(to_c_frame(x0, design, psi0, s_ref0), design)
    if flight_code is not None and integral_weight is not None:
        raise ParameterError("integral_weight", "is the LQR's: give it or a flight code, not "
                             "both")  # fmt: skip
    if controller is None and flight_code is None:
        controller = (
            LQRController(design)
            if integral_weight is None
            else LQRController.with_integral(design, integral_weight)
        )
    config = SimulationConfig(
        duration_s=end_time - t_on, seed=seed, noise=noise, tick0=int(round(t_on / design.dt))
    )
    reference = [(t_on, s_ref0), (STEP_TIME, s_ref0 + np.array([0.0, step, 0.0]))]
    flight = (
        simulate_batch(design, plant, x0, config, x_hat0=x_hat0, controller=controller,
                       estimator=estimator, reference=reference)
        if flight_code is None
        else simulate(plant, design, config=config, x0=x0, x_hat0=x_hat0, reference=reference,
                      controller=controller, estimator=estimator, flight_code=flight_code)
    )  # fmt: skip
    result = assess(flight, design)
    return FlightResult(
        flight, result.recovered, result.final_position_error, result.height_offset, phase
    )


def hand_launch_state(
    design: ControllerDesign,
    rate_deviation: np.ndarray,
    roll: float,
    pitch: float,
    s_ref: np.ndarray | None = None,
) -> np.ndarray:
    """Inertial state of a throw: hover equilibrium (4.27) with deviations.

    ``rate_deviation`` is added to the hover body rates ``omega_bar_BE^B`` [rad/s];
    ``roll``, ``pitch`` are the Euler angles of ``R^CL`` (4.17) [rad]; the thrust is the
    hover thrust and the velocity the hover velocity (4.25).

    Examples
    --------
    Without deviations it is the hover state (4.27); otherwise the body rates are the hover
    rates plus ``rate_deviation``, and the C-frame state has the given roll and pitch:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import C_FRAME_LAYOUT, INERTIAL_BLOCKS
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.frames import hover_state, to_c_frame
    >>> design = design_controller(MonospinnerParams.reference())
    >>> s_ref = np.array([0.0, 0.0, 1.5])
    >>> x = hand_launch_state(design, np.zeros(3), 0.0, 0.0, s_ref)
    >>> x.shape, bool(np.allclose(x, hover_state(design, s_ref=s_ref)))
    ((14,), True)
    >>> deviation = np.array([1.0, -0.5, -3.0])
    >>> x = hand_launch_state(design, deviation, 0.2, -0.1, s_ref)
    >>> omega_bar_B = design.lin.R_CB.T @ np.array([0.0, 0.0, design.lin.omega_bar])
    >>> bool(np.allclose(x[INERTIAL_BLOCKS["omega"]], omega_bar_B + deviation))
    True
    >>> y = to_c_frame(x, design, 0.0, s_ref)[:, 0]
    >>> (y[[C_FRAME_LAYOUT.index(name) for name in ("phi", "theta", "psi")]].round(9) + 0).tolist()
    [0.2, -0.1, 0.0]
    """
    lin = design.lin
    y = np.append(lin.x_bar, design.f_bar)
    y[C_FRAME_LAYOUT["phi"]], y[C_FRAME_LAYOUT["theta"]], y[C_FRAME_LAYOUT["psi"]] = roll, pitch, 0
    y[C_FRAME_BLOCKS["omega"]] += lin.R_CB @ np.asarray(rate_deviation, dtype=float)
    return from_c_frame(y, lin.R_CB, 0.0, s_ref)[:, 0]


def hand_launch(
    design: ControllerDesign,
    plant: MonospinnerParams,
    rate_fraction: float = 0.3,
    tilt_deg: float = 20.0,
    duration: float = 10.0,
    seed: int = 0,
    noise: bool = True,
    height: float = 1.5,
    controller: ControllerBlock | CasadiBlock | None = None,
    estimator: EstimatorBlock | CasadiBlock | None = None,
    flight_code: CompiledFlightStep | None = None,
    waypoints: Sequence[tuple[float, np.ndarray]] = (),
) -> FlightResult:
    """Hand launch (Fig. 4.9): body rates ``rate_fraction`` off, roll and pitch ``tilt_deg`` off.

    The throw spins the vehicle about ``n_a`` at ``(1 - rate_fraction) omega_bar`` (a throw
    that is too slow), with roll and pitch of ``R^CL`` both ``tilt_deg``; the controller is
    switched on at release (t = 0) with the filter initialised at the true state, and the
    reference is the release point.

    Parameters
    ----------
    design
        The controller (designed for the nominal vehicle).
    plant
        The flown vehicle (may differ from the nominal one).
    rate_fraction
        Fraction of ``omega_bar`` the throw's spin falls short of the hover rate (Fig. 4.9:
        about 0.3).
    tilt_deg
        Roll and pitch of ``R^CL`` (4.17) at release [deg] (Fig. 4.9: about 20).
    duration
        Flight time after release [s]; recovery is judged over its last second.
    seed, noise
        Noise of (4.47), (4.50).
    height
        Height of the release point, the reference [m].
    controller, estimator
        The blocks flown (CasADi blocks, as :func:`simulate_batch` flies them); the LQR
        (4.44) and the Kalman filter (4.49) by default. The estimator starts from the true
        deviation.
    flight_code
        The compiled C of a flight code flown instead of the blocks, as for :func:`takeoff`.
    waypoints
        ``(t, s_ref)`` pairs after the release: from time ``t`` [s] the reference position is
        ``s_ref`` (E [m]), the steps of Fig. 4.8's kind (:func:`read_waypoints` reads them
        from a file); the recovery is judged against the reference of the last second.

    Returns
    -------
    FlightResult
        The flight and its recovery verdict (``platform`` is ``None``).

    Raises
    ------
    ParameterError
        If ``rate_fraction`` is not in ``(-1, 1)`` (a throw spinning the right way, at most
        twice the hover rate), ``tilt_deg`` not in ``[0, 90)``, ``duration`` not longer than
        the one second the verdict looks at, ``height`` not finite, or the ``waypoints``' times
        not increasing within ``(0, duration)`` or a position not three finite numbers.

    Examples
    --------
    The throw of Fig. 4.9 (30 % too slow, 20 deg off) is caught by the LQR (4.44), and a
    vehicle 5 % heavier than designed for settles visibly below the reference, the height
    offset of Fig. 4.8:

    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> caught = hand_launch(design, vehicle)
    >>> caught.recovered, bool(caught.final_position_error < 0.05)
    (True, True)
    >>> heavy = hand_launch(design, vehicle.replace(mass=1.05 * vehicle.mass))
    >>> bool(heavy.height_offset < -0.1), bool(abs(caught.height_offset) < 0.05)
    (True, True)

    Caught, it flies on to a waypoint 1 m aside (at 4 s) and hovers there:

    >>> moved = hand_launch(design, vehicle, waypoints=[(4.0, [1.0, 0.0, 1.5])])
    >>> moved.recovered, bool(moved.final_position_error < 0.05)
    (True, True)
    """
    if not -1.0 < rate_fraction < 1.0:
        raise ParameterError("rate_fraction", f"must be in (-1, 1) (got {rate_fraction!r})")
    if not 0.0 <= tilt_deg < 90.0:
        raise ParameterError("tilt_deg", f"must be in [0, 90) degrees (got {tilt_deg!r})")
    if not duration > 1.0:
        raise ParameterError("duration", f"must be more than the 1 s the verdict looks at "
                             f"(got {duration!r})")  # fmt: skip
    if not np.isfinite(height):
        raise ParameterError("height", "must be finite")
    lin = design.lin
    omega_bar_B = lin.R_CB.T @ np.array([0.0, 0.0, lin.omega_bar])
    s_ref = np.array([0.0, 0.0, height])
    reference = [(0.0, s_ref), *_checked_waypoints(waypoints, duration)]
    tilt = np.radians(tilt_deg)
    x0 = hand_launch_state(design, -rate_fraction * omega_bar_B, tilt, tilt, s_ref)
    x_hat0 = reduced_deviation(to_c_frame(x0, design, 0.0, s_ref), design)
    config = SimulationConfig(duration_s=duration, seed=seed, noise=noise)
    flight = (
        simulate_batch(design, plant, x0, config, x_hat0=x_hat0, reference=reference,
                       controller=controller, estimator=estimator)
        if flight_code is None
        else simulate(plant, design, config=config, x0=x0, x_hat0=x_hat0,
                      reference=reference, controller=controller, estimator=estimator,
                      flight_code=flight_code)
    )  # fmt: skip
    return assess(flight, design)


def _checked_waypoints(
    waypoints: Sequence[tuple[float, ArrayLike]], duration: float
) -> list[tuple[float, np.ndarray]]:
    """The waypoints as ``(t, s_ref)`` with float arrays; :func:`hand_launch`'s constraints."""
    checked, last = [], 0.0
    for k, (t, position) in enumerate(waypoints):
        s_ref = np.asarray(position, dtype=float).ravel()
        if s_ref.shape != (3,) or not np.all(np.isfinite(s_ref)):
            raise ParameterError(f"waypoints[{k}]", "the position must be three finite numbers")
        if not (np.isfinite(t) and last < t < duration):
            raise ParameterError(f"waypoints[{k}]", f"the time must be after the previous one "
                                 f"({last:g} s) and before the end ({duration:g} s); got {t!r}")
        checked.append((float(t), s_ref))
        last = float(t)
    return checked


def read_waypoints(path: str | Path) -> list[tuple[float, np.ndarray]]:
    r"""Waypoints of a CSV file: columns ``t_s``, ``x_m``, ``y_m``, ``z_m``, a row each.

    The reference position steps to ``(x, y, z)`` (E, z up) at ``t`` seconds after release;
    further columns are ignored, ``#`` lines skipped (:func:`hand_launch`'s ``waypoints``).

    Raises
    ------
    ParameterError
        Naming the file and the column it lacks or that holds something else than numbers.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = Path(folder) / "steps.csv"
    ...     _ = path.write_text("t_s,x_m,y_m,z_m\n3,1,0,1.5\n6,1,1,1.5\n")
    ...     [(t, p.tolist()) for t, p in read_waypoints(path)]
    [(3.0, [1.0, 0.0, 1.5]), (6.0, [1.0, 1.0, 1.5])]
    """
    columns, _ = read_columns(path, require_facts=False, required=WAYPOINT_COLUMNS)
    t, *position = (numbers(columns, name, path) for name in WAYPOINT_COLUMNS)
    return [(float(tk), p) for tk, p in zip(t, np.column_stack(position), strict=True)]



def flight_summary(result: FlightResult, design: ControllerDesign) -> dict[str, Any]:
    """The JSON summary of a scenario, as ``omnispin monospinner fly`` prints it.

    The ``monospinner-flight`` study writes the same keys (``docs/cli.md``).

    Returns
    -------
    dict
        ``recovered`` and ``final_position_error_m``, ``height_offset_m`` of
        :class:`FlightResult`; ``max_distance_m``, the largest distance from the reference;
        ``thrust_saturated_fraction``, the fraction of the records after the first (every
        ``record_every_s`` of the flight's configuration, 10 ms by default) whose command
        ``f_com`` lay on a bound ``0`` or ``f_max`` of (4.45); ``duration_s``, the flight
        after the switch-on.

    Examples
    --------
    The throw of Fig. 4.9 is caught within the 10 s, after the vehicle has moved 1.5 m
    away; the clipped LQR's command lies on a thrust bound in about a fifth of the records:

    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> summary = flight_summary(hand_launch(design, vehicle), design)
    >>> summary["recovered"], summary["duration_s"], round(summary["max_distance_m"], 1)
    (True, 10.0, 1.5)
    >>> bool(0.1 < summary["thrust_saturated_fraction"] < 0.3)
    True
    """
    flight = result.flight
    f_com = flight.f_com[1:, 0]
    return {
        "recovered": result.recovered,
        "final_position_error_m": result.final_position_error,
        "height_offset_m": result.height_offset,
        "max_distance_m": float(np.nanmax(flight.distance()[:, 0])),
        "thrust_saturated_fraction": float(
            np.nanmean((f_com <= 0.0) | (f_com >= design.max_thrust))
        ),
        "duration_s": float(flight.t[-1] - flight.t[0]),
    }


def euler_123(plant_states: np.ndarray) -> np.ndarray:
    """Roll and pitch (and yaw) of the Euler sequence (1, 2, 3) from E to B, (..., 3) [rad].

    ``R^EB = R_x(roll) R_y(pitch) R_z(yaw)`` with active elementary rotations, the angles
    Figs. 4.8 and 4.9 plot.

    Examples
    --------
    The angles of an attitude built as ``R_x(0.1) R_y(-0.2) R_z(0.3)``; stacked states keep
    their leading axes:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import INERTIAL_BLOCKS
    >>> from scipy.spatial.transform import Rotation
    >>> def rot(axis, angle):  # active elementary rotation
    ...     return Rotation.from_rotvec(angle * np.eye(3)[axis]).as_matrix()
    >>> R_EB = rot(0, 0.1) @ rot(1, -0.2) @ rot(2, 0.3)
    >>> x = np.zeros(14)
    >>> x[INERTIAL_BLOCKS["q"]] = np.roll(Rotation.from_matrix(R_EB).as_quat(), 1)  # (w, x, y, z)
    >>> euler_123(x).round(6).tolist()
    [0.1, -0.2, 0.3]
    >>> euler_123(np.tile(x, (5, 2, 1))).shape  # (T, N, 14) -> (T, N, 3)
    (5, 2, 3)
    """
    q = np.asarray(plant_states)[..., INERTIAL_BLOCKS["q"]]
    shape = q.shape[:-1]
    quat = q.reshape(-1, 4)[:, [1, 2, 3, 0]]  # (w, x, y, z) -> (x, y, z, w)
    return Rotation.from_quat(quat).as_euler("XYZ").reshape(*shape, 3)
