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
    "quaternion_product",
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
    """Return the cross-product matrix [[a x]] with [[a x]] b = a x b.

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> a, b = ca.DM([1.0, 2.0, 3.0]), ca.DM([4.0, 5.0, 6.0])
    >>> np.asarray(skew(a) @ b).ravel().tolist(), np.cross([1, 2, 3], [4, 5, 6]).tolist()
    ([-3.0, 6.0, -3.0], [-3, 6, -3])
    >>> S = np.asarray(skew(a))
    >>> bool(np.array_equal(S, -S.T))  # skew-symmetric
    True
    """
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]),
        ca.horzcat(a[2], 0, -a[0]),
        ca.horzcat(-a[1], a[0], 0),
    )


def rot_x(phi: float | ca.SX | ca.MX) -> ca.SX | ca.MX | ca.DM:
    """Elementary rotation (4.18).

    Examples
    --------
    The passive convention: ``R_z(pi/2)`` gives the coordinates of a vector in a frame turned
    by +90 deg about z, so the parent's x-axis has coordinates ``(0, -1, 0)`` in it.

    >>> import numpy as np
    >>> np.asarray(rot_z(np.pi / 2)).round(3)
    array([[ 0.,  1.,  0.],
           [-1.,  0.,  0.],
           [ 0.,  0.,  1.]])
    >>> [bool(np.allclose(np.asarray(r(0.3) @ r(-0.3)), np.eye(3))) for r in (rot_x, rot_y, rot_z)]
    [True, True, True]
    >>> np.asarray(rot_x(0.4) @ [0.0, 1.0, 0.0]).ravel().round(3)  # (0, cos 0.4, -sin 0.4)
    array([ 0.   ,  0.921, -0.389])
    """
    c, s = ca.cos(phi), ca.sin(phi)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, s), ca.horzcat(0, -s, c))


def rot_y(theta: float | ca.SX | ca.MX) -> ca.SX | ca.MX | ca.DM:
    """Elementary rotation (4.19).

    Examples
    --------
    The passive convention of :func:`rot_x`: the transpose of the active turn
    :func:`rotation_exp` about y, so the parent's z-axis has coordinates
    ``(-sin 0.4, 0, cos 0.4)`` in the turned frame:

    >>> import casadi as ca
    >>> import numpy as np
    >>> np.asarray(rot_y(0.4) @ [0.0, 0.0, 1.0]).ravel().round(3)
    array([-0.389,  0.   ,  0.921])
    >>> bool(np.allclose(np.asarray(rot_y(0.4)), np.asarray(rotation_exp(ca.DM([0, 0.4, 0]))).T))
    True
    """
    c, s = ca.cos(theta), ca.sin(theta)
    return ca.vertcat(ca.horzcat(c, 0, -s), ca.horzcat(0, 1, 0), ca.horzcat(s, 0, c))


def rot_z(psi: float | ca.SX | ca.MX) -> ca.SX | ca.MX | ca.DM:
    """Elementary rotation (4.20).

    Examples
    --------
    See :func:`rot_x` for the quarter turn about z. Turns about one axis add up:

    >>> import numpy as np
    >>> bool(np.allclose(np.asarray(rot_z(0.3) @ rot_z(0.4)), np.asarray(rot_z(0.7))))
    True
    """
    c, s = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(ca.horzcat(c, s, 0), ca.horzcat(-s, c, 0), ca.horzcat(0, 0, 1))


def euler_ypr_matrix(
    phi: float | ca.SX | ca.MX, theta: float | ca.SX | ca.MX, psi: float | ca.SX | ca.MX
) -> ca.SX | ca.MX | ca.DM:
    """Yaw-pitch-roll rotation R = R_x(phi) R_y(theta) R_z(psi) of (4.17).

    Examples
    --------
    >>> import numpy as np
    >>> R = np.asarray(euler_ypr_matrix(0.1, -0.2, 0.3))
    >>> bool(np.allclose(R @ R.T, np.eye(3))), round(float(np.linalg.det(R)), 12)
    (True, 1.0)
    >>> bool(np.allclose(np.asarray(euler_ypr_matrix(0.0, 0.0, 0.3)), np.asarray(rot_z(0.3))))
    True
    """
    return ca.mtimes([rot_x(phi), rot_y(theta), rot_z(psi)])


def euler_rate_matrix(
    phi: float | ca.SX | ca.MX, theta: float | ca.SX | ca.MX
) -> ca.SX | ca.MX | ca.DM:
    """Map from body rates to yaw-pitch-roll Euler-angle rates, the matrix of (4.29).

    Examples
    --------
    The Euler rates ``eta_dot = E(phi, theta) omega`` move the passive rotation
    ``R(eta)`` of :func:`euler_ypr_matrix` as ``R_dot = -[omega x] R`` (central difference):

    >>> import numpy as np
    >>> np.asarray(euler_rate_matrix(0.0, 0.0)).tolist() == np.eye(3).tolist()
    True
    >>> eta, omega = np.array([0.2, -0.4, 1.0]), np.array([0.3, -0.5, 2.0])
    >>> eta_dot = np.asarray(euler_rate_matrix(eta[0], eta[1]) @ omega).ravel()
    >>> R = lambda e: np.asarray(euler_ypr_matrix(*e))
    >>> h = 1e-6
    >>> R_dot = (R(eta + h * eta_dot) - R(eta - h * eta_dot)) / (2 * h)
    >>> bool(np.allclose(R_dot, -np.asarray(skew(omega)) @ R(eta), atol=1e-8))
    True
    >>> float(euler_rate_matrix(0.0, np.pi / 2)[2, 2]) > 1e15  # singular at theta = pi/2
    True
    """
    sp, cp = ca.sin(phi), ca.cos(phi)
    tt, ct = ca.tan(theta), ca.cos(theta)
    return ca.vertcat(
        ca.horzcat(1, sp * tt, cp * tt),
        ca.horzcat(0, cp, -sp),
        ca.horzcat(0, sp / ct, cp / ct),
    )


def inertia_matrix(entries: ca.SX | ca.MX | ca.DM) -> ca.SX | ca.MX | ca.DM:
    """Symmetric inertia tensor from ``(I_xx, I_yy, I_zz, I_xy, I_xz, I_yz)``.

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> I = np.asarray(inertia_matrix(vehicle.vector()[1:7]))  # the six entries of (4.55)
    >>> bool(np.array_equal(I, vehicle.inertia)), bool(np.array_equal(I, I.T))
    (True, True)
    >>> float(I[0, 1]), float(I[0, 2]), float(I[1, 2])  # I_xy, I_xz, I_yz
    (0.00015, 0.00013, 4e-05)
    """
    i = entries
    return ca.vertcat(
        ca.horzcat(i[0], i[3], i[4]),
        ca.horzcat(i[3], i[1], i[5]),
        ca.horzcat(i[4], i[5], i[2]),
    )


def quaternion_to_rotation(q: ca.SX | ca.MX | ca.DM) -> ca.SX | ca.MX | ca.DM:
    """Rotation matrix ``R^EB`` (B-coordinates to E-coordinates) of a unit quaternion (w,x,y,z).

    Examples
    --------
    A quarter turn about z maps the body x-axis onto the inertial y-axis:

    >>> import casadi as ca
    >>> import numpy as np
    >>> q = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]
    >>> R = np.asarray(quaternion_to_rotation(q))
    >>> (R @ [1.0, 0.0, 0.0]).round(6)
    array([0., 1., 0.])
    >>> bool(np.allclose(R, np.asarray(rotation_exp(ca.DM([0, 0, np.pi / 2])))))
    True
    """
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def quaternion_product(
    a: ca.SX | ca.MX | ca.DM, b: ca.SX | ca.MX | ca.DM
) -> ca.SX | ca.MX | ca.DM:
    """Hamilton product ``a (x) b`` of quaternions (w, x, y, z): the rotation ``b``, then ``a``.

    ``R(a (x) b) = R(a) R(b)`` (:func:`quaternion_to_rotation`).

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> a = ca.DM([np.cos(0.2), np.sin(0.2), 0.0, 0.0])  # 0.4 rad about x
    >>> b = ca.DM([np.cos(0.5), 0.0, 0.0, np.sin(0.5)])  # 1.0 rad about z
    >>> R = np.asarray(quaternion_to_rotation(quaternion_product(a, b)))
    >>> Ra, Rb = (np.asarray(quaternion_to_rotation(q)) for q in (a, b))
    >>> bool(np.allclose(R, Ra @ Rb))
    True
    """
    w, x, y, z = a[0], a[1], a[2], a[3]
    left = ca.vertcat(
        ca.horzcat(w, -x, -y, -z),
        ca.horzcat(x, w, -z, y),
        ca.horzcat(y, z, w, -x),
        ca.horzcat(z, -y, x, w),
    )
    return ca.mtimes(left, b)


def quaternion_rate(
    q: ca.SX | ca.MX | ca.DM, omega_B: ca.SX | ca.MX | ca.DM
) -> ca.SX | ca.MX | ca.DM:
    """Quaternion kinematics ``q_dot = 1/2 q (x) (0, omega_BE^B)`` (Hamilton product).

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> np.asarray(quaternion_rate(ca.DM([1, 0, 0, 0]), ca.DM([0, 0, 2.0]))).ravel().tolist()
    [0.0, 0.0, 0.0, 1.0]
    >>> q = ca.DM([0.5, 0.5, -0.5, 0.5])
    >>> q_dot = quaternion_rate(q, ca.DM([0.3, -0.1, 0.7]))
    >>> abs(float(ca.dot(q, q_dot))) < 1e-15  # tangent to the unit sphere: |q| is kept
    True
    """
    w, x, y, z = q[0], q[1], q[2], q[3]
    big_omega = ca.vertcat(
        ca.horzcat(-x, -y, -z),
        ca.horzcat(w, -z, y),
        ca.horzcat(z, w, -x),
        ca.horzcat(-y, x, w),
    )
    return 0.5 * ca.mtimes(big_omega, omega_B)


def vee(m: ca.SX | ca.MX | ca.DM) -> ca.SX | ca.MX | ca.DM:
    """Inverse of :func:`skew` for a skew-symmetric matrix (the ``vee`` map of (5.4)).

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> np.asarray(vee(skew(ca.DM([0.1, -0.2, 0.3])))).ravel().tolist()
    [0.1, -0.2, 0.3]
    """
    return ca.vertcat(m[2, 1], m[0, 2], m[1, 0])


def rotation_exp(phi: ca.SX | ca.MX | ca.DM) -> ca.SX | ca.MX | ca.DM:
    """Rotation matrix ``exp([phi x])`` of a rotation vector (Rodrigues' formula).

    Written with ``sin(theta)/theta`` and ``(1 - cos theta)/theta^2 = (sin(theta/2)/(theta/2))^2
    / 2`` on ``theta = sqrt(|phi|^2 + 1e-300)``, which is exact to rounding at every angle,
    zero included, without a branch.

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> R = np.asarray(rotation_exp(ca.DM([0.0, 0.0, np.pi / 2])))
    >>> R.round(3)  # active quarter turn about z: the transpose of the passive rot_z
    array([[ 0., -1.,  0.],
           [ 1.,  0.,  0.],
           [ 0.,  0.,  1.]])
    >>> bool(np.allclose(R, np.asarray(rot_z(np.pi / 2)).T))
    True
    >>> phi = [0.3, -1.2, 2.0]
    >>> R = np.asarray(rotation_exp(ca.DM(phi)))
    >>> bool(np.allclose(R.T @ R, np.eye(3))), round(float(np.linalg.det(R)), 12)
    (True, 1.0)
    >>> bool(np.allclose(R @ phi, phi))  # the rotation axis is fixed
    True
    >>> np.asarray(rotation_exp(ca.DM.zeros(3))).tolist() == np.eye(3).tolist()  # no 0/0
    True
    """
    theta = ca.sqrt(ca.dot(phi, phi) + 1e-300)
    a = ca.sin(theta) / theta
    half = ca.sin(0.5 * theta) / (0.5 * theta)
    b = 0.5 * half * half
    k = skew(phi)
    return ca.DM.eye(3) + a * k + b * ca.mtimes(k, k)
