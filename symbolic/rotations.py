"""Rotation and rigid-body helpers shared by the models, for CasADi SX/MX.

The elementary rotations follow the thesis's passive (coordinate-transformation) convention
(4.18)-(4.20): ``R_x(phi)`` maps coordinates in the rotated frame's parent into the rotated
frame.
"""

from __future__ import annotations

import casadi as ca

__all__ = [
    "euler_rate_matrix",
    "euler_ypr_matrix",
    "inertia_matrix",
    "quaternion_rate",
    "quaternion_to_rotation",
    "rot_x",
    "rot_y",
    "rot_z",
    "rotation_exp",
    "skew",
    "vee",
]


def skew(a: ca.SX | ca.MX | ca.DM) -> ca.SX | ca.MX | ca.DM:
    """Return the cross-product matrix [[a x]] with [[a x]] b = a x b."""
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]),
        ca.horzcat(a[2], 0, -a[0]),
        ca.horzcat(-a[1], a[0], 0),
    )


def rot_x(phi: float | ca.SX | ca.MX) -> ca.SX | ca.MX | ca.DM:
    """Elementary rotation (4.18)."""
    c, s = ca.cos(phi), ca.sin(phi)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, s), ca.horzcat(0, -s, c))


def rot_y(theta: float | ca.SX | ca.MX) -> ca.SX | ca.MX | ca.DM:
    """Elementary rotation (4.19)."""
    c, s = ca.cos(theta), ca.sin(theta)
    return ca.vertcat(ca.horzcat(c, 0, -s), ca.horzcat(0, 1, 0), ca.horzcat(s, 0, c))


def rot_z(psi: float | ca.SX | ca.MX) -> ca.SX | ca.MX | ca.DM:
    """Elementary rotation (4.20)."""
    c, s = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(ca.horzcat(c, s, 0), ca.horzcat(-s, c, 0), ca.horzcat(0, 0, 1))


def euler_ypr_matrix(
    phi: float | ca.SX | ca.MX, theta: float | ca.SX | ca.MX, psi: float | ca.SX | ca.MX
) -> ca.SX | ca.MX | ca.DM:
    """Yaw-pitch-roll rotation R = R_x(phi) R_y(theta) R_z(psi) of (4.17)."""
    return ca.mtimes([rot_x(phi), rot_y(theta), rot_z(psi)])


def euler_rate_matrix(
    phi: float | ca.SX | ca.MX, theta: float | ca.SX | ca.MX
) -> ca.SX | ca.MX | ca.DM:
    """Map from body rates to yaw-pitch-roll Euler-angle rates, the matrix of (4.29)."""
    sp, cp = ca.sin(phi), ca.cos(phi)
    tt, ct = ca.tan(theta), ca.cos(theta)
    return ca.vertcat(
        ca.horzcat(1, sp * tt, cp * tt),
        ca.horzcat(0, cp, -sp),
        ca.horzcat(0, sp / ct, cp / ct),
    )


def inertia_matrix(entries: ca.SX | ca.MX | ca.DM) -> ca.SX | ca.MX | ca.DM:
    """Symmetric inertia tensor from ``(I_xx, I_yy, I_zz, I_xy, I_xz, I_yz)``."""
    i = entries
    return ca.vertcat(
        ca.horzcat(i[0], i[3], i[4]),
        ca.horzcat(i[3], i[1], i[5]),
        ca.horzcat(i[4], i[5], i[2]),
    )


def quaternion_to_rotation(q: ca.SX | ca.MX | ca.DM) -> ca.SX | ca.MX | ca.DM:
    """Rotation matrix ``R^EB`` (B-coordinates to E-coordinates) of a unit quaternion (w,x,y,z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def quaternion_rate(
    q: ca.SX | ca.MX | ca.DM, omega_B: ca.SX | ca.MX | ca.DM
) -> ca.SX | ca.MX | ca.DM:
    """Quaternion kinematics ``q_dot = 1/2 q (x) (0, omega_BE^B)`` (Hamilton product)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    big_omega = ca.vertcat(
        ca.horzcat(-x, -y, -z),
        ca.horzcat(w, -z, y),
        ca.horzcat(z, w, -x),
        ca.horzcat(-y, x, w),
    )
    return 0.5 * ca.mtimes(big_omega, omega_B)


def vee(m: ca.SX | ca.MX | ca.DM) -> ca.SX | ca.MX | ca.DM:
    """Inverse of :func:`skew` for a skew-symmetric matrix (the ``vee`` map of (5.4))."""
    return ca.vertcat(m[2, 1], m[0, 2], m[1, 0])


def rotation_exp(phi: ca.SX | ca.MX | ca.DM) -> ca.SX | ca.MX | ca.DM:
    """Rotation matrix ``exp([phi x])`` of a rotation vector (Rodrigues' formula).

    Written with ``sin(theta)/theta`` and ``(1 - cos theta)/theta^2 = (sin(theta/2)/(theta/2))^2
    / 2`` on ``theta = sqrt(|phi|^2 + 1e-300)``, which is exact to rounding at every angle,
    zero included, without a branch.
    """
    theta = ca.sqrt(ca.dot(phi, phi) + 1e-300)
    a = ca.sin(theta) / theta
    half = ca.sin(0.5 * theta) / (0.5 * theta)
    b = 0.5 * half * half
    k = skew(phi)
    return ca.DM.eye(3) + a * k + b * ca.mtimes(k, k)
