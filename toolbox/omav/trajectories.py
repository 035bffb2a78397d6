"""Reference trajectories of the Omav experiments (thesis Part B1 section 6, Part B2 section 5).

Each trajectory is a smooth function of time written as a CasADi expression; its velocity,
acceleration, angular velocity ``omega_D = (R_D^T R_D_dot)^vee`` and angular acceleration are
exact derivatives obtained by algorithmic differentiation. The attitude is given by roll
``phi``, pitch ``theta`` and yaw ``psi`` with ``R_D = (R_x(phi) R_y(theta) R_z(psi))^T`` (the
transpose of (4.17): ``R_D`` maps D-coordinates to E-coordinates).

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

from dataclasses import dataclass, field
from functools import cache

import casadi as ca
import numpy as np
from omnispin.symbolic.rotations import euler_ypr_matrix
from omnispin.toolbox.omav.control import Reference
from scipy.optimize import brentq

__all__ = [
    "TRAJECTORIES",
    "Trajectory",
    "figure8_amplitude",
    "minimum_jerk",
    "pitch_period",
    "trajectory",
]

TRAJECTORIES: tuple[str, ...] = ("pitch", "figure8", "attitude8", "attitude8-wide")

#: Maximum tilt of the simulated figure-8 (Part B1 section 6.2) [deg].
FIGURE8_TILT_DEG = 63.0
#: Period of the figure-8 trajectories [s] (not given in the thesis).
FIGURE8_PERIOD_S = 12.0
ATTITUDE8_PERIOD_S = 10.0
#: Rest before and after the pitching manoeuvre [s].
PITCH_HOLD_S = 1.0


@dataclass(frozen=True)
class Trajectory:
    """A reference trajectory: a CasADi Function of time and its duration.

    ``function`` may take trajectory coefficients ``theta`` as a second input (e.g. the
    deviations of an informative trajectory); ``theta`` are their values for this trajectory.
    """

    name: str
    duration_s: float
    #: ``t`` or ``(t, theta)`` -> (p, v, a, R_D (column-major 9), omega_D, omega_D_dot)
    function: ca.Function
    theta: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def sample(self, t: float) -> Reference:
        """Reference at time ``t`` [s]."""
        out = self.function(t) if self.function.n_in() == 1 else self.function(t, self.theta)
        p, v, a, rot, w, w_dot = (np.asarray(o).ravel() for o in out)
        return Reference(p, v, a, rot.reshape(3, 3, order="F"), w, w_dot)

    def loop_function(self) -> ca.Function:
        """The reference as ``(t, theta) -> (...)``, the form the loop step composes."""
        if self.function.n_in() == 2:
            return self.function
        t, theta = ca.SX.sym("t"), ca.SX.sym("theta", 0)
        return ca.Function(f"{self.function.name()}_loop", [t, theta], self.function(t))


def _build(name: str, t: ca.SX, position: ca.SX, roll: ca.SX, pitch: ca.SX) -> ca.Function:
    rot = euler_ypr_matrix(roll, pitch, 0.0).T
    velocity = ca.jacobian(position, t)
    acceleration = ca.jacobian(velocity, t)
    rot_dot = ca.reshape(ca.jacobian(ca.vec(rot), t), 3, 3)
    omega_hat = ca.mtimes(rot.T, rot_dot)
    omega = ca.vertcat(omega_hat[2, 1], omega_hat[0, 2], omega_hat[1, 0])
    omega_dot = ca.jacobian(omega, t)
    return ca.Function(
        f"omav_trajectory_{name}",
        [t],
        [position, velocity, acceleration, ca.vec(rot), omega, omega_dot],
        ["t"],
        ["p", "v", "a", "R", "omega", "omega_dot"],
    )


#: Peak second derivative of the minimum-jerk profile ``10 x^3 - 15 x^4 + 6 x^5`` on [0, 1].
MINIMUM_JERK_PEAK_ACCELERATION = 10.0 * np.sqrt(3.0) / 3.0


def minimum_jerk(x: ca.SX) -> ca.SX:
    """The rest-to-rest minimum-jerk profile ``10 x^3 - 15 x^4 + 6 x^5`` (0 -> 1 on [0, 1])."""
    return x**3 * (10.0 - 15.0 * x + 6.0 * x**2)


def pitch_period(amplitude_rad: float, max_acceleration: float) -> float:
    """Duration of the 0 -> A -> 0 manoeuvre of two minimum-jerk segments with peak ``a_max``.

    A segment of amplitude ``A`` and duration ``D`` peaks at ``MINIMUM_JERK_PEAK_ACCELERATION
    A / D^2``.
    """
    return 2.0 * np.sqrt(MINIMUM_JERK_PEAK_ACCELERATION * amplitude_rad / max_acceleration)


def figure8_amplitude(tilt_deg: float) -> float:
    """Roll/pitch amplitude ``a`` whose figure-8 ``(a sin s, a sin 2s)`` peaks at ``tilt_deg``.

    The tilt of roll ``phi`` and pitch ``theta`` is ``arccos(cos(phi) cos(theta))``.
    """
    s = np.linspace(0.0, 2.0 * np.pi, 4001)

    def excess(a: float) -> float:
        tilt = np.arccos(np.cos(a * np.sin(s)) * np.cos(a * np.sin(2 * s)))
        return float(np.max(tilt)) - np.deg2rad(tilt_deg)

    return brentq(excess, 1e-3, np.deg2rad(tilt_deg), xtol=1e-12)


@cache
def trajectory(name: str) -> Trajectory:
    """The reference trajectory ``name`` (one of :data:`TRAJECTORIES`)."""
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
    raise ValueError(f"unknown trajectory {name!r} (known: {', '.join(TRAJECTORIES)})")
