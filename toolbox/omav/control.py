"""Nominal geometric full-pose controller of the Omav (thesis Part B1 (5.4)-(5.7)).

The controller computes the desired wrench ``W_des^B = (F_des^B, M_des^B)`` such that, if it
is produced exactly, the position error obeys (5.6) and the attitude error obeys (5.7): both
behave like damped second-order systems with a damping ratio and a natural frequency per axis.

Conventions: ``R`` maps body (B) coordinates to inertial (E) coordinates and ``R_D`` does the
same for the reference frame D. The attitude error (5.4) is
``e_R = 1/2 (R_D^T R - R^T R_D)^vee``: the thesis's ``R^DB`` is ``R_D^T R``, the matrix taking
B-coordinates to D-coordinates. This is the sign for which, to first order, ``e_omega`` of
(5.5) is the time derivative of ``e_R``, as the thesis states (with the opposite sign (5.7)
would be unstable). ``e_omega = omega_BD^B = omega - R^T R_D omega_D``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from omnispin.toolbox.omav.params import OmavParams
from scipy.spatial.transform import Rotation


def hat(a: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[a x]``."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def vee(m: np.ndarray) -> np.ndarray:
    """Inverse of :func:`hat` for a skew-symmetric matrix (the ``vee`` map of (5.4))."""
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (body to inertial) of the unit quaternion ``(w, x, y, z)``."""
    return Rotation.from_quat(np.r_[q[1:4], q[0]]).as_matrix()


def matrix_to_quaternion(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix."""
    x, y, z, w = Rotation.from_matrix(rot).as_quat()
    q = np.array([w, x, y, z])
    return q if q[0] >= 0.0 else -q


def attitude_error(rot: np.ndarray, rot_ref: np.ndarray) -> np.ndarray:
    """Attitude error ``e_R = 1/2 (R_D^T R - R^T R_D)^vee`` of (5.4), in B."""
    err = rot_ref.T @ rot
    return 0.5 * vee(err - err.T)


def rate_error(
    rot: np.ndarray, omega: np.ndarray, rot_ref: np.ndarray, omega_ref: np.ndarray
) -> np.ndarray:
    """Rate error ``e_omega = omega_BD^B = omega - R^T R_D omega_D`` of (5.5), in B."""
    return omega - rot.T @ rot_ref @ omega_ref


@dataclass(frozen=True)
class Reference:
    """One sample of a full-pose reference trajectory."""

    position: np.ndarray  #: p_des^E [m]
    velocity: np.ndarray  #: p_des_dot^E [m/s]
    acceleration: np.ndarray  #: p_des_ddot^E [m/s^2]
    rotation: np.ndarray  #: R_D, reference frame D to E
    omega: np.ndarray  #: omega_DE^D [rad/s]
    omega_dot: np.ndarray  #: time derivative of omega_DE^D [rad/s^2]


@dataclass(frozen=True)
class ControllerGains:
    """Gains of (5.6)-(5.7); the defaults are the thesis's (Part B1 section 6.2)."""

    position_damping: float = 0.707  #: zeta_p
    position_frequency_rad_s: float = 3.5  #: omega_n,p
    #: zeta_a per body axis: (1.3, 3.5) for roll and pitch, (0.74, 3.5) for yaw
    attitude_damping: tuple[float, float, float] = (1.3, 1.3, 0.74)
    attitude_frequency_rad_s: tuple[float, float, float] = (3.5, 3.5, 3.5)  #: omega_n,a
    #: k_I of the attitude integral term ``-omega_n,a^2 k_I int(e_R) dt`` [1/s]
    attitude_integral_gain: float = 0.3
    #: k_I of the position integral term ``-omega_n,p^2 k_I int(e_p) dt`` [1/s]
    position_integral_gain: float = 0.0
    #: anti-windup bound on each component of the integrated errors [rad s] or [m s]
    integral_limit: float = 0.5

    def __post_init__(self) -> None:
        values = (
            self.position_damping,
            self.position_frequency_rad_s,
            *self.attitude_damping,
            *self.attitude_frequency_rad_s,
        )
        if not all(np.isfinite(v) and v > 0.0 for v in values):
            raise ValueError("damping ratios and natural frequencies must be finite and > 0")
        if not (self.attitude_integral_gain >= 0.0 and self.position_integral_gain >= 0.0):
            raise ValueError("integral gains must be >= 0")
        if not self.integral_limit > 0.0:
            raise ValueError("integral_limit must be > 0")


class GeometricController:
    """The nominal full-pose controller (5.4)-(5.7); outputs the desired wrench ``W_des^B``.

    Translation (5.6) with feedforward of the reference acceleration::

        a_cmd = a_des - 2 zeta_p omega_p e_p_dot - omega_p^2 (e_p + k_I,p int e_p)
        F_des^E = m (a_cmd + ||g|| e_z),   F_des^B = R^T F_des^E

    Attitude (5.7), per body axis, with feedforward of the reference angular acceleration::

        omega_dot_cmd = R^T R_D omega_D_dot - omega x (R^T R_D omega_D)
                        - 2 zeta_a omega_a e_omega - omega_a^2 (e_R + k_I,a int e_R)
        M_des^B = I omega_dot_cmd + omega x I omega
    """

    def __init__(self, params: OmavParams, gains: ControllerGains | None = None) -> None:
        self.params = params
        self.gains = gains or ControllerGains()
        self.reset()

    def reset(self) -> None:
        """Zero the integrators."""
        self.position_integral = np.zeros(3)
        self.attitude_integral = np.zeros(3)

    def __call__(
        self,
        reference: Reference,
        position: np.ndarray,
        velocity: np.ndarray,
        rotation: np.ndarray,
        omega: np.ndarray,
        dt: float,
    ) -> np.ndarray:
        """Desired wrench ``W_des^B`` (force [N], torque [N m]) for the estimated state.

        Parameters
        ----------
        reference
            Reference sample (position, attitude and their derivatives).
        position, velocity
            Estimated ``p^E`` [m] and ``p_dot^E`` [m/s].
        rotation
            Estimated ``R`` (body to inertial).
        omega
            Measured body rates ``omega_BE^B`` [rad/s].
        dt
            Controller period [s], used by the integrators.
        """
        g = self.gains
        par = self.params
        e_p = position - reference.position
        e_v = velocity - reference.velocity
        limit = g.integral_limit
        self.position_integral = np.clip(self.position_integral + e_p * dt, -limit, limit)
        wp = g.position_frequency_rad_s
        a_cmd = (
            reference.acceleration
            - 2.0 * g.position_damping * wp * e_v
            - wp**2 * (e_p + g.position_integral_gain * self.position_integral)
        )
        force_e = par.mass * (a_cmd + np.array([0.0, 0.0, par.gravity]))
        force_b = rotation.T @ force_e

        e_r = attitude_error(rotation, reference.rotation)
        relative = rotation.T @ reference.rotation
        omega_ref_b = relative @ reference.omega
        e_w = omega - omega_ref_b
        self.attitude_integral = np.clip(self.attitude_integral + e_r * dt, -limit, limit)
        zeta = np.asarray(g.attitude_damping)
        wa = np.asarray(g.attitude_frequency_rad_s)
        omega_dot_cmd = (
            relative @ reference.omega_dot
            - np.cross(omega, omega_ref_b)
            - 2.0 * zeta * wa * e_w
            - wa**2 * (e_r + g.attitude_integral_gain * self.attitude_integral)
        )
        inertia = par.inertia
        torque_b = inertia @ omega_dot_cmd + np.cross(omega, inertia @ omega)
        return np.concatenate([force_b, torque_b])
