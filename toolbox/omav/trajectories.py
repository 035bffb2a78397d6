"""Reference trajectories of the Omav experiments (thesis Part B1 section 6, Part B2 section 5).

Each trajectory is a smooth function of time written as a CasADi expression; its velocity,
acceleration, angular velocity ``omega_D = (R_D^T R_D_dot)^vee`` and angular acceleration are
exact derivatives obtained by algorithmic differentiation. The attitude is given by roll
``phi``, pitch ``theta`` and yaw ``psi`` with ``R_D = (R_x(phi) R_y(theta) R_z(psi))^T`` (the
transpose of (4.17): ``R_D`` maps D-coordinates to E-coordinates).

A user's trajectory comes from samples (:func:`sampled_trajectory`, a CSV file:
:func:`read_trajectory_file`) or from a module (:func:`load_trajectory` of ``MODULE:FUNCTION``).

* ``pitch`` -- 0 -> 60 -> 0 degrees in pitch, zero roll and yaw, constant position: two
  minimum-jerk segments (up, then down), whose peak angular acceleration is 1 rad/s^2 (Part
  B1 section 6: "a smooth feasible reference pitching trajectory"). Angle, rate and
  angular acceleration are continuous (C^2), also at the start, the peak and the end.
* ``figure8`` -- a figure-8 in position (1 m x 0.5 m) with the attitude tracing a figure-8 in
  roll and pitch, scaled so that the tilt (angle between body and inertial z) reaches 63
  degrees (Part B1 section 6.2, simulation).
* ``attitude8`` -- constant position, roll and pitch tracing a figure-8 up to 26 degrees each
  (Part B2 section 5.2); ``attitude8-wide`` -- the modified one up to 43 degrees (section 5.3).

The thesis gives neither periods nor the position path of the figure-8; the periods here are
chosen so that the peak angular accelerations are of the order of the pitching trajectory's
1 rad/s^2.
"""

from __future__ import annotations

import csv
import inspect
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.omav import WRENCH
from omnispin.symbolic.rotations import euler_ypr_matrix, rotation_exp, vee
from omnispin.toolbox.flight_log import numbers, read_columns
from omnispin.toolbox.loop import import_attribute
from omnispin.toolbox.omav.control import Reference
from scipy.interpolate import make_smoothing_spline
from scipy.optimize import brentq

if TYPE_CHECKING:
    from omnispin.toolbox.omav.params import OmavParams

__all__ = [
    "ATTITUDE8_PERIOD_S",
    "TRAJECTORIES",
    "Trajectory",
    "excited",
    "figure8_amplitude",
    "minimum_jerk",
    "pitch_period",
    "load_trajectory",
    "read_trajectory_file",
    "reference_function",
    "sampled_trajectory",
    "trajectory",
    "write_trajectory_file",
]

TRAJECTORIES: tuple[str, ...] = (
    "pitch", "figure8", "attitude8", "attitude8-wide", "tilt-sweep", "roll-step",
)  # fmt: skip

#: Maximum tilt of the simulated figure-8 (Part B1 section 6.2) [deg].
FIGURE8_TILT_DEG = 63.0
#: Period of the figure-8 trajectories [s] (not given in the thesis).
FIGURE8_PERIOD_S = 12.0
#: Period of the attitude-only figure-8 trajectories (hover in place) [s] (not given in the
#: thesis).
ATTITUDE8_PERIOD_S = 10.0
#: Rest before and after the pitching manoeuvre [s].
PITCH_HOLD_S = 1.0
#: Largest tilt of the training sweep of the simulation study (Part B1 section 6.2) [deg].
SWEEP_TILT_DEG = 70.0
#: Azimuths of the sweep's tilt axes in the horizontal plane [deg]: "various body axes".
SWEEP_AZIMUTHS_DEG: tuple[float, ...] = (0.0, 60.0, 120.0, 180.0, 240.0, 300.0)
#: The roll step from hover (Part B1 section 6.3, Fig. 5.6): size [deg] and time [s].
ROLL_STEP_DEG, ROLL_STEP_S = 40.0, 1.0


@dataclass(frozen=True)
class Trajectory:
    """A reference trajectory: a CasADi Function of time and its duration.

    ``function`` may take trajectory coefficients ``theta`` as a second input (e.g. the
    deviations of an informative trajectory (6.15)-(6.16)); ``theta`` are their values for
    this trajectory. Its samples are the :class:`Reference` of the controller (5.4)-(5.7).

    Attributes
    ----------
    name
        The trajectory's name.
    duration_s
        Its duration [s].
    function
        ``t`` or ``(t, theta)`` -> (p, v, a, R_D (column-major 9), omega_D, omega_D_dot).
    theta
        The coefficients passed as the second input (empty when there is none).

    Examples
    --------
    A sample is a :class:`Reference`; at a quarter period the attitude figure-8 is at its
    largest roll, 26 degrees, and zero pitch:

    >>> import numpy as np
    >>> eight = trajectory("attitude8")
    >>> ref = eight.sample(eight.duration_s / 4)
    >>> bool(np.allclose(ref.rotation.T @ ref.rotation, np.eye(3)))
    True
    >>> round(float(np.degrees(np.arccos(ref.rotation[2, 2]))), 6)  # tilt
    26.0
    >>> eight.function.n_in(), eight.loop_function().n_in()  # t -> (t, theta)
    (1, 2)
    """

    name: str
    duration_s: float
    function: ca.Function
    theta: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def sample(self, t: float) -> Reference:
        """Reference at time ``t`` [s]."""
        out = self.function(t) if self.function.n_in() == 1 else self.function(t, self.theta)
        p, v, a, rot, w, w_dot = (np.asarray(o).ravel() for o in out)
        return Reference(p, v, a, rot.reshape(3, 3, order="F"), w, w_dot)

    def feedforward_wrench(self, params: OmavParams, t: np.ndarray) -> np.ndarray:
        """The body wrench that flies the reference exactly, at the times ``t``.

        The rigid body (5.1) inverted along the reference: ``F^B = m R_D^T (a + g e_z)`` and
        ``M^B = I omega_D_dot + omega_D x I omega_D``, what the controller (5.4)-(5.7)
        commands with zero tracking error.

        Returns
        -------
        numpy.ndarray
            ``(len(t), 6)`` wrenches ``(F_x, F_y, F_z, M_x, M_y, M_z)`` [N, N m].

        Examples
        --------
        Turning in place, the vehicle carries its weight along the body's vertical: the force
        is ``m g`` throughout, and at the attitude figure-8's largest roll, 26 degrees, its
        lift along body z is ``m g cos 26 deg``:

        >>> import numpy as np
        >>> from omnispin.toolbox.omav import OmavParams
        >>> omav = OmavParams.reference()
        >>> eight = trajectory("attitude8")
        >>> t = np.linspace(0.0, eight.duration_s, 7)
        >>> wrench = eight.feedforward_wrench(omav, t)
        >>> wrench.shape, bool(np.allclose(np.linalg.norm(wrench[:, :3], axis=1), 39.24))
        ((7, 6), True)
        >>> lift = eight.feedforward_wrench(omav, np.array([eight.duration_s / 4]))[0, 2]
        >>> round(float(lift), 3), round(39.24 * float(np.cos(np.radians(26.0))), 3)
        (35.269, 35.269)
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        mapped = self.loop_function().map(t.size)
        out = [np.asarray(o) for o in mapped(t[None, :], np.tile(self.theta[:, None], t.size))]
        _, _, acc, rot, omega, omega_dot = out
        rot = rot.T.reshape(t.size, 3, 3).transpose(0, 2, 1)  # column-major R_D per sample
        inertia = np.asarray(params.inertia)
        gravity = np.array([0.0, 0.0, params.gravity])
        force = params.mass * np.einsum("kji,jk->ki", rot, acc + gravity[:, None])
        w = omega.T
        torque = omega_dot.T @ inertia.T + np.cross(w, w @ inertia.T)
        wrench = np.empty((t.size, WRENCH.size))
        wrench[:, WRENCH["F"]], wrench[:, WRENCH["M"]] = force, torque
        return wrench

    def loop_function(self) -> ca.Function:
        """The reference as ``(t, theta) -> (...)``, the form the loop step composes."""
        if self.function.n_in() == 2:
            return self.function
        t, theta = ca.SX.sym("t"), ca.SX.sym("theta", 0)
        return ca.Function(f"{self.function.name()}_loop", [t, theta], self.function(t))


def _build(name: str, t: ca.SX, position: ca.SX, roll: ca.SX, pitch: ca.SX) -> ca.Function:
    return reference_function(name, t, position, euler_ypr_matrix(roll, pitch, 0.0).T)


def reference_function(
    name: str, t: ca.SX, position: ca.SX, rot: ca.SX, theta: ca.SX | None = None
) -> ca.Function:
    """The reference Function of a position ``p_D(t)`` and an attitude ``R_D(t)``.

    Parameters
    ----------
    name
        The Function is named ``omav_trajectory_NAME``.
    t
        The time symbol.
    position, rot
        ``p_D`` (3) and ``R_D`` (3x3) as expressions of ``t`` (and of ``theta``).
    theta
        Optional parameters of the trajectory, a second input.

    Returns
    -------
    casadi.Function
        ``(t[, theta]) -> (p, v, a, R, omega, omega_dot)``: the derivatives by AD, ``omega``
        from ``(R_D^T R_D_dot)^vee``, ``R`` column-major.

    Examples
    --------
    A point moving along x at 1 m/s and accelerating upwards at 2 m/s^2 while yawing at
    2 rad/s; the derivatives come by AD:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.symbolic.rotations import rotation_exp
    >>> t = ca.SX.sym("t")
    >>> yaw = rotation_exp(ca.vertcat(0.0, 0.0, 2.0 * t))
    >>> spin = reference_function("spin", t, ca.vertcat(t, 0.0 * t, t**2), yaw)
    >>> spin.name()
    'omav_trajectory_spin'
    >>> p, v, a, R, omega, omega_dot = (np.asarray(o).ravel() for o in spin(0.3))
    >>> v.tolist(), a.tolist(), omega.round(9).tolist(), omega_dot.round(9).tolist()
    ([1.0, 0.0, 0.6], [0.0, 0.0, 2.0], [0.0, 0.0, 2.0], [0.0, 0.0, 0.0])
    """
    velocity = ca.jacobian(position, t)
    acceleration = ca.jacobian(velocity, t)
    rot_dot = ca.reshape(ca.jacobian(ca.vec(rot), t), 3, 3)
    omega_hat = ca.mtimes(rot.T, rot_dot)
    omega = vee(omega_hat)
    omega_dot = ca.jacobian(omega, t)
    inputs, names = ([t], ["t"]) if theta is None else ([t, theta], ["t", "theta"])
    return ca.Function(
        f"omav_trajectory_{name}",
        inputs,
        [position, velocity, acceleration, ca.vec(rot), omega, omega_dot],
        names,
        ["p", "v", "a", "R", "omega", "omega_dot"],
    )


#: Peak second derivative of the minimum-jerk profile ``10 x^3 - 15 x^4 + 6 x^5`` on [0, 1].
MINIMUM_JERK_PEAK_ACCELERATION = 10.0 * np.sqrt(3.0) / 3.0


def minimum_jerk(x: ca.SX) -> ca.SX:
    """The rest-to-rest minimum-jerk profile ``10 x^3 - 15 x^4 + 6 x^5`` (0 -> 1 on [0, 1]).

    Examples
    --------
    The profile and its first two derivatives: at rest at both ends, the second derivative
    peaking at :data:`MINIMUM_JERK_PEAK_ACCELERATION` at ``x = 1/2 - sqrt(3)/6``:

    >>> import casadi as ca
    >>> x = ca.SX.sym("x")
    >>> s = minimum_jerk(x)
    >>> ds = ca.jacobian(s, x)
    >>> profile = ca.Function("profile", [x], [s, ds, ca.jacobian(ds, x)])
    >>> [[float(v) for v in profile(end)] for end in (0.0, 1.0)]
    [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
    >>> peak = float(profile(0.5 - 3**0.5 / 6)[2])
    >>> round(peak, 6), round(float(MINIMUM_JERK_PEAK_ACCELERATION), 6)
    (5.773503, 5.773503)
    """
    return x**3 * (10.0 - 15.0 * x + 6.0 * x**2)


def pitch_period(amplitude_rad: float, max_acceleration: float) -> float:
    """Duration of the 0 -> A -> 0 manoeuvre of two minimum-jerk segments with peak ``a_max``.

    A segment of amplitude ``A`` and duration ``D`` peaks at ``MINIMUM_JERK_PEAK_ACCELERATION
    A / D^2``.

    Examples
    --------
    The pitching trajectory (60 degrees, 1 rad/s^2) lasts this long between its rests, and
    its angular acceleration indeed peaks at 1 rad/s^2:

    >>> import numpy as np
    >>> period, pitch = pitch_period(np.deg2rad(60.0), 1.0), trajectory("pitch")
    >>> rest = pitch.duration_s - period  # 1 s before, 1 s after
    >>> round(float(period), 4), round(float(rest), 6)
    (4.9177, 2.0)
    >>> ts = np.linspace(0.0, pitch.duration_s, 2001)
    >>> alpha = np.asarray(pitch.function.map(ts.size)(ts[None, :])[5])  # omega_dot
    >>> round(float(np.abs(alpha).max()), 3)
    1.0
    """
    return 2.0 * np.sqrt(MINIMUM_JERK_PEAK_ACCELERATION * amplitude_rad / max_acceleration)


def figure8_amplitude(tilt_deg: float) -> float:
    """Roll/pitch amplitude ``a`` whose figure-8 ``(a sin s, a sin 2s)`` peaks at ``tilt_deg``.

    The tilt of roll ``phi`` and pitch ``theta`` is ``arccos(cos(phi) cos(theta))``.

    Examples
    --------
    The simulated figure-8 tilts up to 63 degrees with roll and pitch amplitudes of 53.7:

    >>> import numpy as np
    >>> a = figure8_amplitude(63.0)
    >>> s = np.linspace(0.0, 2.0 * np.pi, 4001)
    >>> tilt = np.arccos(np.cos(a * np.sin(s)) * np.cos(a * np.sin(2 * s)))
    >>> round(float(np.degrees(a)), 1), round(float(np.degrees(tilt.max())), 6)
    (53.7, 63.0)
    """
    s = np.linspace(0.0, 2.0 * np.pi, 4001)

    def excess(a: float) -> float:
        tilt = np.arccos(np.cos(a * np.sin(s)) * np.cos(a * np.sin(2 * s)))
        return float(np.max(tilt)) - np.deg2rad(tilt_deg)

    return brentq(excess, 1e-3, np.deg2rad(tilt_deg), xtol=1e-12)


@cache
def trajectory(name: str) -> Trajectory:
    """The reference trajectory ``name`` (one of :data:`TRAJECTORIES`).

    The trajectories of the module docstring: the pitching trajectory and the figure-8 of Part
    B1 section 6, the attitude figure-8s of Part B2 section 5, the training sweep and a roll
    step. Cached: equal names give the same object.

    Parameters
    ----------
    name
        One of :data:`TRAJECTORIES`.

    Returns
    -------
    Trajectory
        The reference as a CasADi Function of time, with its duration.

    Raises
    ------
    ValueError
        If ``name`` is not one of :data:`TRAJECTORIES`.

    Examples
    --------
    The pitching trajectory rests, reaches 60 degrees at half time and returns; its angular
    velocity is the exact derivative of its attitude:

    >>> import numpy as np
    >>> pitch = trajectory("pitch")
    >>> top = pitch.sample(pitch.duration_s / 2)
    >>> round(float(np.degrees(np.arcsin(-top.rotation[2, 0]))), 6)
    60.0
    >>> h, t = 1e-6, pitch.duration_s / 4
    >>> R0, R1 = pitch.sample(t).rotation, pitch.sample(t + h).rotation
    >>> W = R0.T @ (R1 - R0) / h  # R_D^T dR_D/dt = [omega_D x]
    >>> bool(np.allclose([W[2, 1], W[0, 2], W[1, 0]], pitch.sample(t).omega, atol=1e-4))
    True
    """
    t = ca.SX.sym("t")
    zero = ca.SX.zeros(3)
    if name == "pitch":
        amplitude = np.deg2rad(60.0)
        period = pitch_period(amplitude, 1.0)
        half = 0.5 * period
        tau = t - PITCH_HOLD_S
        x_up = ca.fmin(ca.fmax(tau / half, 0.0), 1.0)
        x_down = ca.fmin(ca.fmax((tau - half) / half, 0.0), 1.0)
        pitch = amplitude * (minimum_jerk(x_up) - minimum_jerk(x_down))
        function = _build(name, t, zero + 0.0 * t, 0.0 * t, pitch)
        return Trajectory(name, period + 2 * PITCH_HOLD_S, function)
    if name == "figure8":
        a = figure8_amplitude(FIGURE8_TILT_DEG)
        w = 2.0 * np.pi / FIGURE8_PERIOD_S
        position = ca.vertcat(1.0 * ca.sin(w * t), 0.5 * ca.sin(2 * w * t), 0.0 * t)
        function = _build(name, t, position, a * ca.sin(w * t), a * ca.sin(2 * w * t))
        return Trajectory(name, FIGURE8_PERIOD_S, function)
    if name in ("attitude8", "attitude8-wide"):
        a = np.deg2rad(26.0 if name == "attitude8" else 43.0)
        w = 2.0 * np.pi / ATTITUDE8_PERIOD_S
        function = _build(
            name.replace("-", "_"), t, zero + 0.0 * t, a * ca.sin(w * t), a * ca.sin(2 * w * t)
        )
        return Trajectory(name, ATTITUDE8_PERIOD_S, function)
    if name == "tilt-sweep":
        return _tilt_sweep(t)
    if name == "roll-step":
        roll = ca.if_else(t >= ROLL_STEP_S, np.deg2rad(ROLL_STEP_DEG), 0.0)
        function = _build("roll_step", t, zero + 0.0 * t, roll, 0.0 * t)
        return Trajectory(name, ROLL_STEP_S + 6.0, function)
    raise ValueError(f"unknown trajectory {name!r} (known: {', '.join(TRAJECTORIES)})")


def _bump(t: ca.SX, start: float, amplitude: float, max_acceleration: float) -> tuple[ca.SX, float]:
    """0 -> amplitude -> 0 of two minimum-jerk segments from ``start``; returns its duration."""
    period = pitch_period(amplitude, max_acceleration)
    half = 0.5 * period
    x_up = ca.fmin(ca.fmax((t - start) / half, 0.0), 1.0)
    x_down = ca.fmin(ca.fmax((t - start - half) / half, 0.0), 1.0)
    return amplitude * (minimum_jerk(x_up) - minimum_jerk(x_down)), period


def _tilt_sweep(t: ca.SX) -> Trajectory:
    """Tilts to 70 degrees about horizontal axes at several azimuths, one after the other.

    The training flight of the simulation study (Part B1 section 6.2: "tilting the flying
    vehicle along various body axes up to 70 degrees"): each tilt is a minimum-jerk bump of
    peak angular acceleration 1 rad/s^2 about the axis ``(cos b, sin b, 0)``, with 0.5 s of
    rest between, at constant position. Add excitation with :func:`excited`.
    """
    rot = ca.SX.eye(3)
    start = 0.5
    for azimuth in np.deg2rad(SWEEP_AZIMUTHS_DEG):
        angle, period = _bump(t, start, np.deg2rad(SWEEP_TILT_DEG), 1.0)
        axis = ca.DM([np.cos(azimuth), np.sin(azimuth), 0.0])
        rot = ca.mtimes(rot, rotation_exp(axis * angle))
        start += period + 0.5
    hover = ca.SX.zeros(3) + 0 * t
    return Trajectory("tilt-sweep", start, reference_function("tilt_sweep", t, hover, rot))


def excited(
    base: Trajectory,
    amplitudes_rad: tuple[float, float, float] = (0.06, 0.06, 0.06),
    frequencies_hz: tuple[float, float, float] = (0.5, 0.7, 0.9),
) -> Trajectory:
    """``base`` with sinusoidal attitude excitation about all three body axes (section 6.1).

    The reference attitude becomes ``R_D exp([e(t) x])`` with ``e_i(t) = a_i sin(2 pi f_i t)``
    about the reference frame's axes; the rates follow by AD. The thesis adds excitation "to
    collect diverse training data"; it gives neither amplitudes nor frequencies: the defaults
    (3.4 degrees at 0.5, 0.7 and 0.9 Hz, incommensurate, peak angular accelerations up to
    1.9 rad/s^2) are of the order of the manoeuvres' own.

    Examples
    --------
    The position is the base's; the attitude differs from it by the rotation ``exp([e x])``,
    whose angle is ``|e(t)|``:

    >>> import numpy as np
    >>> pitch = trajectory("pitch")
    >>> shaken = excited(pitch)
    >>> shaken.name, bool(shaken.duration_s == pitch.duration_s)
    ('pitch-excited', True)
    >>> t = 0.5
    >>> bool(np.allclose(shaken.sample(t).position, pitch.sample(t).position))
    True
    >>> R = pitch.sample(t).rotation.T @ shaken.sample(t).rotation
    >>> e = 0.06 * np.sin(2 * np.pi * np.array([0.5, 0.7, 0.9]) * t)
    >>> bool(np.isclose(np.arccos((np.trace(R) - 1) / 2), np.linalg.norm(e)))
    True
    """
    t = ca.SX.sym("t")
    p, _, _, rot, _, _ = base.function(t)
    e = ca.vertcat(*(a * ca.sin(2 * np.pi * f * t)
                     for a, f in zip(amplitudes_rad, frequencies_hz, strict=True)))  # fmt: skip
    rot_excited = ca.mtimes(ca.reshape(rot, 3, 3), rotation_exp(e))
    name = f"{base.name}-excited"
    function = reference_function(name.replace("-", "_"), t, p, rot_excited)
    return Trajectory(name, base.duration_s, function)


#: Columns of a trajectory file (:func:`read_trajectory_file`): time [s], position [m] and the
#: attitude as roll, pitch and yaw, each ``_deg`` or ``_rad``.
TRAJECTORY_FILE_COLUMNS: tuple[str, ...] = ("t_s", "x_m", "y_m", "z_m", "roll", "pitch", "yaw")
#: Fewest samples of a sampled trajectory: a cubic spline's four coefficients.
MIN_TRAJECTORY_SAMPLES = 4


def sampled_trajectory(
    name: str, t: ArrayLike, position: ArrayLike, euler: ArrayLike,
    smoothing: str | float | None = None,
) -> Trajectory:
    """A trajectory through samples: cubic splines of the position and of the Euler angles.

    Each coordinate of ``p_D`` and each of roll ``phi``, pitch ``theta`` and yaw ``psi``
    (``R_D = (R_x(phi) R_y(theta) R_z(psi))^T``, the module's convention) is CasADi's
    interpolating cubic B-spline of its samples (``interpolant(..., "bspline")``, not-a-knot
    ends; it evaluates in SX, so the trajectory composes into the loops and their C as the
    analytic ones do). Velocity, acceleration, ``omega_D`` and ``omega_D_dot`` are its
    derivatives by AD (:func:`reference_function`): continuous, the second derivatives
    piecewise linear. A cubic spline is chosen over a smoothing fit so the reference passes
    through the samples a user planned. Recorded samples (motion capture) carry noise, which
    the splines' second derivatives amplify: ``smoothing`` first replaces each coordinate and
    angle by SciPy's cubic smoothing spline (``make_smoothing_spline``) at the sample times,
    ``"gcv"`` with its smoothing parameter chosen by generalised cross-validation, a number
    with that parameter (``lam``), ``None`` (the default) not at all.

    The trajectory's time starts at the first sample (``t - t[0]``) and lasts until the last;
    outside, the reference holds the end pose at rest (the spline's time is clamped, so the
    derivatives are zero there). Yaw is unwrapped (a jump of 2 pi between samples is a turn of
    less than pi).

    Parameters
    ----------
    name
        The trajectory's name.
    t
        ``(N,)`` sample times [s], strictly increasing, ``N >= 4``.
    position
        ``(N, 3)`` positions ``p_D`` [m].
    euler
        ``(N, 3)`` roll, pitch, yaw [rad].
    smoothing
        ``None``, ``"gcv"`` or a smoothing parameter ``>= 0`` (see above).

    Raises
    ------
    omnispin.toolbox.params.ParameterError
        Naming ``t``, ``position`` or ``euler`` and what it violates.

    Examples
    --------
    A cubic is its own not-a-knot spline: its derivatives come out exact.

    >>> import numpy as np
    >>> t = np.linspace(0.0, 2.0, 9)
    >>> x = 0.5 * t**3 - t
    >>> rise = sampled_trajectory("rise", t, np.column_stack([x, 0 * t, 0 * t]), np.zeros((9, 3)))
    >>> ref = rise.sample(1.3)
    >>> round(float(ref.velocity[0]), 9), round(float(ref.acceleration[0]), 9)  # 1.5 t^2 - 1, 3 t
    (1.535, 3.9)
    >>> rise.duration_s, rise.sample(5.0).velocity.tolist()  # held at rest after the end
    (2.0, [0.0, 0.0, 0.0])
    """
    times = np.asarray(t, dtype=float)
    if times.ndim != 1 or times.size < MIN_TRAJECTORY_SAMPLES:
        raise ParameterError("t", f"must be a vector of at least {MIN_TRAJECTORY_SAMPLES} "
                                  f"sample times (got shape {times.shape})")  # fmt: skip
    values = {}
    for field_name, array in (("position", position), ("euler", euler)):
        values[field_name] = np.asarray(array, dtype=float)
        if values[field_name].shape != (times.size, 3):
            raise ParameterError(field_name, f"must be ({times.size}, 3), a row per sample time "
                                             f"(got {values[field_name].shape})")  # fmt: skip
    for field_name, array in (("t", times), *values.items()):
        bad = np.flatnonzero(~np.all(np.isfinite(array.reshape(times.size, -1)), axis=1))
        if bad.size:
            raise ParameterError(field_name, f"must be finite (sample {bad[0]})")
    steps = np.flatnonzero(np.diff(times) <= 0.0)
    if steps.size:
        k = steps[0] + 1
        raise ParameterError("t", f"must be strictly increasing (sample {k}: "
                                  f"{times[k]:g} s after {times[k - 1]:g} s)")  # fmt: skip
    angles = values["euler"].copy()
    angles[:, 2] = np.unwrap(angles[:, 2])
    if smoothing is not None:
        values["position"], angles = (_smoothed(times, v, smoothing)
                                      for v in (values["position"], angles))  # fmt: skip
    grid = [(times - times[0]).tolist()]
    label = "".join(c if c.isalnum() else "_" for c in name)  # a C identifier's characters
    tau = ca.SX.sym("t")
    # clamped by if_else, not fmin/fmax, whose derivative at the ends would be one half
    clamped = ca.if_else(tau < 0.0, 0.0, ca.if_else(tau > grid[0][-1], grid[0][-1], tau))

    def spline(column: np.ndarray, axis: str) -> ca.SX:
        return ca.interpolant(f"{label}_{axis}", "bspline", grid, column.tolist())(clamped)

    p = ca.vertcat(*(spline(values["position"][:, i], axis) for i, axis in enumerate("xyz")))
    roll, pitch, yaw = (spline(angles[:, i], axis)
                        for i, axis in enumerate(("roll", "pitch", "yaw")))  # fmt: skip
    function = reference_function(label, tau, p, euler_ypr_matrix(roll, pitch, yaw).T)
    return Trajectory(name, float(grid[0][-1]), function)


def _smoothed(t: np.ndarray, columns: np.ndarray, smoothing: str | float) -> np.ndarray:
    """Each column replaced by its cubic smoothing spline's values at ``t`` (SciPy)."""
    if isinstance(smoothing, str):
        if smoothing != "gcv":
            raise ParameterError("smoothing", f"must be None, 'gcv' or a number >= 0 (got "
                                              f"{smoothing!r})")  # fmt: skip
        lam = None
    else:
        lam = float(smoothing)
        if not (np.isfinite(lam) and lam >= 0.0):
            raise ParameterError("smoothing", f"must be None, 'gcv' or a number >= 0 (got "
                                              f"{smoothing!r})")  # fmt: skip
    return np.column_stack([make_smoothing_spline(t, column, lam=lam)(t) for column in columns.T])


def read_trajectory_file(path: str | Path, smoothing: str | float | None = None) -> Trajectory:
    """The trajectory of a CSV file of samples (:func:`sampled_trajectory`, with ``smoothing``).

    The header names the columns of :data:`TRAJECTORY_FILE_COLUMNS`, in any order: ``t_s``,
    ``x_m``, ``y_m``, ``z_m`` and ``roll``, ``pitch``, ``yaw`` each with its unit, ``_deg`` or
    ``_rad`` (``roll_deg``); further columns are ignored. A row per sample; lines starting
    with ``#`` are comments. The trajectory is named after the file's stem.

    Raises
    ------
    omnispin.toolbox.params.ParameterError
        Naming the file and the column or row that is wrong.

    Examples
    --------
    :func:`write_trajectory_file` writes such a file; read back, the samples are the
    reference's:

    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> eight = trajectory("figure8")
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = write_trajectory_file(Path(folder) / "eight.csv", eight, rate_hz=50.0)
    ...     again = read_trajectory_file(path)
    >>> again.name, again.duration_s
    ('eight', 12.0)
    >>> bool(np.allclose(again.sample(3.0).rotation, eight.sample(3.0).rotation, atol=1e-9))
    True
    """
    path = Path(path)
    columns, _ = read_columns(path, require_facts=False)
    data = []
    for key in TRAJECTORY_FILE_COLUMNS:
        names = [key] if key.endswith(("_s", "_m")) else [f"{key}_deg", f"{key}_rad"]
        found = [n for n in names if n in columns]
        if len(found) != 1:
            raise ParameterError(f"{path}: header", f"must have one column {' or '.join(names)} "
                                                    f"(got {', '.join(columns)})")  # fmt: skip
        scale = np.pi / 180.0 if found[0].endswith("_deg") else 1.0
        data.append(scale * numbers(columns, found[0], path))
    data = np.column_stack(data)
    try:
        return sampled_trajectory(path.stem, data[:, 0], data[:, 1:4], data[:, 4:7],
                                  smoothing=smoothing)  # fmt: skip
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc.field}", exc.constraint) from None


def write_trajectory_file(path: str | Path, reference: Trajectory, rate_hz: float = 100.0) -> Path:
    """Write ``reference`` sampled at ``rate_hz`` as a trajectory file (degrees); returns ``path``.

    The file :func:`read_trajectory_file` reads: a start for a user's own trajectory. The
    angles are roll, pitch and yaw of ``R_D`` (yaw unwrapped along the samples).
    """
    if not (np.isfinite(rate_hz) and rate_hz > 0.0):
        raise ParameterError("rate_hz", "must be > 0")
    n = max(int(round(reference.duration_s * rate_hz)), MIN_TRAJECTORY_SAMPLES - 1) + 1
    t = np.linspace(0.0, reference.duration_s, n)
    rows = []
    for tk in t:
        ref = reference.sample(float(tk))
        r = ref.rotation.T  # R_x(phi) R_y(theta) R_z(psi) of the passive rotations (4.17)
        pitch = np.arcsin(np.clip(-r[0, 2], -1.0, 1.0))
        roll, yaw = np.arctan2(r[1, 2], r[2, 2]), np.arctan2(r[0, 1], r[0, 0])
        rows.append([tk, *ref.position, roll, pitch, yaw])
    data = np.asarray(rows)
    data[:, 6] = np.unwrap(data[:, 6])
    data[:, 4:7] = np.degrees(data[:, 4:7])
    path = Path(path)
    with path.open("w", newline="") as stream:
        stream.write(f"# {reference.name}, sampled at {rate_hz:g} Hz; roll, pitch, yaw of "
                     "R_D = (R_x R_y R_z)^T\n")  # fmt: skip
        writer = csv.writer(stream)
        writer.writerow(["t_s", "x_m", "y_m", "z_m", "roll_deg", "pitch_deg", "yaw_deg"])
        writer.writerows([[repr(float(v)) for v in row] for row in data])
    return path


def load_trajectory(spec: str, smoothing: str | float | None = None) -> Trajectory:
    """The trajectory a command line names.

    One of :data:`TRAJECTORIES`, a ``.csv`` file of samples (:func:`read_trajectory_file`) or
    ``MODULE:FUNCTION``, which imports ``MODULE``: its attribute ``FUNCTION`` is a
    :class:`Trajectory`, or a callable without parameters that returns one. ``smoothing``
    applies to a file (:func:`read_trajectory_file`); for another trajectory it is refused.

    Raises
    ------
    ValueError
        Saying what is wrong with ``spec`` (a :class:`~omnispin.toolbox.params.ParameterError`
        for a file).

    Examples
    --------
    >>> load_trajectory("pitch") is trajectory("pitch")
    True
    >>> load_trajectory("omnispin.toolbox.omav.trajectories:trajectory")
    Traceback (most recent call last):
    ...
    ValueError: omnispin.toolbox.omav.trajectories:trajectory: must be a Trajectory or ...
    >>> load_trajectory("loop")
    Traceback (most recent call last):
    ...
    ValueError: must be one of pitch, figure8, ..., FILE.csv or MODULE:FUNCTION (got 'loop')
    """
    if spec.lower().endswith(".csv"):
        return read_trajectory_file(spec, smoothing)
    if smoothing is not None:
        raise ParameterError("smoothing", "applies to a file of samples (FILE.csv) only")
    if spec in TRAJECTORIES:
        return trajectory(spec)
    obj = import_attribute(spec, f"one of {', '.join(TRAJECTORIES)}, FILE.csv or "
                                 "MODULE:FUNCTION")  # fmt: skip
    if callable(obj) and not isinstance(obj, Trajectory):
        try:
            inspect.signature(obj).bind()
        except TypeError:  # it needs arguments
            obj = None
        except ValueError:  # no signature to inspect (a builtin): try the call
            pass
        if obj is not None:
            obj = obj()
    if not isinstance(obj, Trajectory):
        raise ValueError(f"{spec}: must be a Trajectory or return one when called without "
                         "arguments")  # fmt: skip
    return obj
