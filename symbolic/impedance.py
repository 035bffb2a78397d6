"""Impedance control of the Omav in contact (thesis Part C (7.4)-(7.10)) as CasADi Functions.

With the desired inertia equal to the vehicle's (``M_des = M``, section 3.2) the impedance
controller (7.4) becomes (7.8):

    w_act = M nu_dot_ref - D_des e_v - K_des e_s + C nu + g,

which shapes the closed loop to the second-order system (7.9),
``M e_v_dot + D_des e_v + K_des e_s = w_dist``. Here the stiffness is **mass-normalised**:
``K_des = M diag(k)`` and ``D_des = 2 zeta M diag(sqrt(k))``, so each axis of (7.9) has the
natural frequency ``sqrt(k)`` and the damping ratio ``zeta`` whatever the vehicle's mass and
inertia; with unit mass this is (7.7) ``D_des = 2 zeta sqrt(K_des)``. The variable stiffness
(7.6) is ``k = k_min + (k_max - k_min) pi(z)`` on the adapted axes.

Errors: translational ``e_p = p - p_ref`` and ``e_v = v - v_ref`` in E (gains per world axis);
attitude ``e_R = 1/2 (R_ref^T R - R^T R_ref)^vee`` and ``e_omega = omega - R^T R_ref
omega_ref`` in B, as in the Omav's geometric controller (5.4)-(5.5).
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np
from omnispin.symbolic.omav import N_STATES, STATE
from omnispin.symbolic.rotations import quaternion_to_rotation, vee

__all__ = ["adaptive_stiffness", "impedance_wrench"]


@cache
def impedance_wrench() -> ca.Function:
    """The impedance control law (7.8): desired wrench ``w_act`` in B.

    Inputs: state ``x`` (13, ``(p^E, v^E, q, omega_BE^B)``), reference ``p_ref``, ``v_ref``,
    ``a_ref`` (3 each, E), ``R_ref`` (3x3, reference frame to E; its rate is zero on the
    thesis's straight sliding lines), stiffness ``k`` (6: world x, y, z, body roll, pitch, yaw
    [1/s^2]), ``zeta`` and the controller's model ``model = (m, I_xx, I_yy, I_zz, g)``.
    Outputs ``w`` (6, ``(F^B, M^B)``), ``e_p`` (3), ``e_R`` (3).

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.symbolic.impedance import impedance_wrench
    >>> x = np.r_[np.zeros(6), 1.0, np.zeros(6)]
    >>> model = [4.5, 0.1, 0.1, 0.2, 9.81]
    >>> w, e_p, e_R = impedance_wrench()(x, [0.0, 0.0, 0.1], np.zeros(3), np.zeros(3),
    ...                                  np.eye(3), 10 * np.ones(6), 0.8, model)
    >>> np.round(np.asarray(w).ravel(), 3).tolist()  # hover plus the stiffness pull 4.5*10*0.1
    [0.0, 0.0, 48.645, 0.0, 0.0, 0.0]
    """
    x = ca.SX.sym("x", N_STATES)
    p_ref = ca.SX.sym("p_ref", 3)
    v_ref = ca.SX.sym("v_ref", 3)
    a_ref = ca.SX.sym("a_ref", 3)
    r_ref = ca.SX.sym("R_ref", 3, 3)
    k = ca.SX.sym("k", 6)
    zeta = ca.SX.sym("zeta")
    model = ca.SX.sym("model", 5)
    mass, inertia, gravity = model[0], ca.diag(model[1:4]), model[4]
    rot = quaternion_to_rotation(x[STATE["q"]])
    omega = x[STATE["omega"]]
    e_p = x[STATE["p"]] - p_ref
    e_v = x[STATE["v"]] - v_ref
    k_p, k_r = k[0:3], k[3:6]
    force_e = mass * (
        a_ref - 2.0 * zeta * ca.sqrt(k_p) * e_v - k_p * e_p + ca.vertcat(0.0, 0.0, gravity)
    )
    err = ca.mtimes(r_ref.T, rot)
    e_r = 0.5 * vee(err - err.T)
    e_w = omega  # omega_ref = 0 on the straight lines
    torque = ca.mtimes(inertia, -2.0 * zeta * ca.sqrt(k_r) * e_w - k_r * e_r) + ca.cross(
        omega, ca.mtimes(inertia, omega)
    )
    w = ca.vertcat(ca.mtimes(rot.T, force_e), torque)
    return ca.Function(
        "impedance_wrench",
        [x, p_ref, v_ref, a_ref, r_ref, k, zeta, model],
        [w, e_p, e_r],
        ["x", "p_ref", "v_ref", "a_ref", "R_ref", "k", "zeta", "model"],
        ["w", "e_p", "e_R"],
    )


def adaptive_stiffness(
    pi: float | np.ndarray | ca.SX,
    k_min: float | np.ndarray | ca.SX,
    k_max: float | np.ndarray | ca.SX,
) -> float | np.ndarray | ca.SX:
    """The variable stiffness (7.6) per adapted axis: ``k_min + (k_max - k_min) pi``."""
    return k_min + (k_max - k_min) * pi
