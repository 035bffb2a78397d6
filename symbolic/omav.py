"""Omav dynamics and actuation as CasADi Functions (thesis Part B1 (5.1)-(5.3), Part C (7.1)).

Geometry and sign conventions (see ``docs/omav.md``):

* The body frame B has its origin at the centre of mass, z up through the hexagon's centre,
  x along arm 0. The inertial frame E has z up; gravity is ``-gravity * e_z^E``.
* Arm ``i`` (``i = 0..5``) points along ``a_i = (cos g_i, sin g_i, 0)`` with azimuth
  ``g_i = i * 60 deg``. Its rotor pair sits at ``r_i = arm_length * a_i + arm_offset_z * e_z``.
  The tangential direction is ``t_i = e_z x a_i = (-sin g_i, cos g_i, 0)``.
* The servo of arm ``i`` tilts the arm about ``a_i`` by the tilt angle ``alpha_i``; the rotor
  disks' normal (the thrust direction of both rotors of the pair) is
  ``n_i = cos(alpha_i) e_z + sin(alpha_i) t_i``: a positive tilt turns the thrust from ``e_z``
  towards ``t_i`` (a right-hand rotation by ``-alpha_i`` about ``a_i``).
* The actuator vector (the ``u_cmd`` of (5.2)) is ``u = (f_0u, f_0l, f_1u, f_1l, ..., f_5l,
  alpha_0, ..., alpha_5)``: twelve rotor thrusts [N] (upper, lower rotor of each arm) and six
  tilt angles [rad].
* Under the five assumptions of Part B section 4.2, each rotor pushes along ``n_i`` and, being
  counter-rotating, the upper rotor's drag torque on the body is ``+kappa f_iu n_i`` and the
  lower rotor's is ``-kappa f_il n_i``: the pair's drag torque is ``kappa (f_iu - f_il) n_i``.
* Attitude is a unit quaternion ``q = (w, x, y, z)`` whose rotation matrix ``R(q)`` maps
  body coordinates to inertial coordinates (no Euler-angle singularity at large tilts).

Every Function takes the numeric parameter vector ``p`` (layout :data:`PARAMETERS`) as an
input, so each is built once and reused for every vehicle.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import casadi as ca
import numpy as np
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.rotations import (
    inertia_matrix,
    quaternion_product,
    quaternion_rate,
    quaternion_to_rotation,
    skew,
)

__all__ = [
    "ACTUATORS",
    "ARM_AZIMUTHS",
    "ERROR_STATE",
    "GENERALIZED_VELOCITY",
    "N_ACTUATORS",
    "N_ARMS",
    "N_DECOMPOSED",
    "N_PARAMETERS",
    "N_ROTORS",
    "N_STATES",
    "PARAMETER",
    "PARAMETERS",
    "STATE",
    "WRENCH",
    "Params",
    "actuation_map",
    "actuation_wrench",
    "arm_axis",
    "arm_tangent",
    "decomposed_matrix",
    "generalized_terms",
    "hover_linearization",
    "normalized_quaternion",
    "parameter_vector",
    "rigid_body",
    "rk4",
    "rk4_step",
    "rotor_position",
    "thrust_direction",
]

#: Layout of the parameter vector ``p`` used by every Function of this module.
PARAMETERS: tuple[str, ...] = (
    "mass",  # m [kg]
    "I_xx", "I_yy", "I_zz", "I_xy", "I_xz", "I_yz",  # I_B^B [kg m^2]
    "arm_length",  # distance from the z-axis to each rotor pair [m]
    "arm_offset_z",  # height of the rotor plane above the centre of mass [m]
    "kappa",  # drag-torque-to-thrust ratio of every rotor [m]
    "gravity",  # ||g|| [m s^-2]
    "thrust_min", "thrust_max",  # bounds on each rotor thrust [N]
    "tilt_min", "tilt_max",  # bounds on each tilt angle [rad]
    "tilt_rate_max",  # servo rate limit [rad/s]
)  # fmt: skip
N_PARAMETERS = len(PARAMETERS)
#: Named entries of the parameter vector.
PARAMETER = Layout.from_names(PARAMETERS)

N_ARMS = 6
N_ROTORS = 2 * N_ARMS
N_ACTUATORS = N_ROTORS + N_ARMS
#: Number of decomposed allocation variables: vertical and lateral force of each arm.
N_DECOMPOSED = 2 * N_ARMS

#: The rigid-body state ``x = (p^E, v^E, q, omega_BE^B)``.
STATE = Layout(("p", 3), ("v", 3), ("q", 4), ("omega", 3))
N_STATES = STATE.size
#: The twelve states of a linearisation about an attitude ``q_bar``: position, velocity, the
#: attitude deviation ``phi`` (``R = R(q_bar) (I + [phi x]) + O(phi^2)``) and the body rates.
ERROR_STATE = Layout(("p", 3), ("v", 3), ("phi", 3), ("omega", 3))
#: The generalized velocity ``nu = (v^E, omega_BE^B)`` of (7.1).
GENERALIZED_VELOCITY = Layout(("v", 3), ("omega", 3))
#: A body wrench ``W^B = (F^B, M^B)``.
WRENCH = Layout(("F", 3), ("M", 3))
#: The actuator command ``u``: twelve rotor thrusts (upper, lower rotor of each arm), six tilts.
ACTUATORS = Layout(("f", N_ROTORS), ("alpha", N_ARMS))

#: Azimuth of each arm in the body xy-plane [rad].
ARM_AZIMUTHS: np.ndarray = np.arange(N_ARMS) * (np.pi / 3.0)

E_Z = ca.DM([0.0, 0.0, 1.0])


class Params:
    """Named views into a symbolic parameter vector (layout :data:`PARAMETERS`).

    Examples
    --------
    The views are expressions of ``p``: a Function of them, evaluated on the reference
    vehicle's vector, gives back its values (the weight ``m ||g||``, the inertia matrix):

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> p = ca.SX.sym("p", N_PARAMETERS)
    >>> par = Params(p)
    >>> views = ca.Function("views", [p], [par.mass * par.gravity, par.inertia, par.kappa])
    >>> weight, inertia, kappa = views(omav.vector())
    >>> round(float(weight), 6), float(kappa) == omav.torque_coefficient
    (39.24, True)
    >>> bool(np.array_equal(np.asarray(inertia), omav.inertia))
    True
    """

    def __init__(self, p: ca.SX) -> None:
        named = PARAMETER.split(p)
        self.mass = named["mass"]
        self.inertia = inertia_matrix(
            ca.vertcat(*(named[k] for k in ("I_xx", "I_yy", "I_zz", "I_xy", "I_xz", "I_yz")))
        )
        self.arm_length = named["arm_length"]
        self.arm_offset_z = named["arm_offset_z"]
        self.kappa = named["kappa"]
        self.gravity = named["gravity"]
        self.thrust_min = named["thrust_min"]
        self.thrust_max = named["thrust_max"]
        self.tilt_min = named["tilt_min"]
        self.tilt_max = named["tilt_max"]
        self.tilt_rate_max = named["tilt_rate_max"]


def parameter_vector(params: Any) -> np.ndarray:
    """The numeric parameter vector of ``params``: an object with ``vector()`` or an array.

    Solvers take the vehicle either way, so they need not know the toolbox's parameter type.

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> parameter_vector(omav).shape
    (16,)
    >>> bool(np.array_equal(parameter_vector(omav.vector().tolist()), omav.vector()))
    True
    >>> parameter_vector([1.0, 2.0])
    Traceback (most recent call last):
    ...
    ValueError: an Omav parameter vector has 16 entries, got 2
    """
    vector = params.vector() if hasattr(params, "vector") else params
    out = np.asarray(vector, dtype=float).ravel()
    if out.size != N_PARAMETERS:
        raise ValueError(f"an Omav parameter vector has {N_PARAMETERS} entries, got {out.size}")
    return out


def arm_axis(i: int) -> ca.DM:
    """Unit vector ``a_i`` along arm ``i`` (the servo's tilt axis), in B.

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> np.asarray(arm_axis(0)).ravel().tolist(), np.asarray(arm_axis(2)).ravel().round(4).tolist()
    ([1.0, 0.0, 0.0], [-0.5, 0.866, 0.0])
    >>> t_2 = np.asarray(ca.cross(ca.DM([0, 0, 1]), arm_axis(2)))  # t_i = e_z x a_i
    >>> bool(np.allclose(t_2, np.asarray(arm_tangent(2))))
    True
    >>> float(ca.norm_2(sum(arm_axis(i) for i in range(N_ARMS)))) < 1e-15  # a symmetric star
    True
    """
    g = ARM_AZIMUTHS[i]
    return ca.DM([np.cos(g), np.sin(g), 0.0])


def arm_tangent(i: int) -> ca.DM:
    """Unit tangential vector ``t_i = e_z x a_i`` of arm ``i``, in B.

    Examples
    --------
    The tangent leads the arm by 90 deg in the xy-plane; ``(a_i, t_i, e_z)`` is a right-handed
    frame for every arm:

    >>> import casadi as ca
    >>> import numpy as np
    >>> np.asarray(arm_tangent(1)).ravel().round(4).tolist()  # arm 1 at 60 deg: t_1 at 150 deg
    [-0.866, 0.5, 0.0]
    >>> [bool(np.allclose(np.asarray(ca.cross(arm_axis(i), arm_tangent(i))).ravel(), [0, 0, 1]))
    ...  for i in range(N_ARMS)]
    [True, True, True, True, True, True]
    """
    g = ARM_AZIMUTHS[i]
    return ca.DM([-np.sin(g), np.cos(g), 0.0])


def rotor_position(i: int, par: Params) -> ca.SX:
    """Position ``r_i`` of the rotor pair of arm ``i`` relative to the centre of mass, in B.

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> p = ca.SX.sym("p", N_PARAMETERS)
    >>> r_1 = ca.Function("r_1", [p], [rotor_position(1, Params(p))])
    >>> np.asarray(r_1(omav.vector())).ravel().round(4).tolist()  # 0.3 m at 60 deg
    [0.15, 0.2598, 0.0]
    """
    return par.arm_length * arm_axis(i) + par.arm_offset_z * E_Z


def thrust_direction(i: int, alpha: ca.SX) -> ca.SX:
    """Rotor-disk normal ``n_i = cos(alpha_i) e_z + sin(alpha_i) t_i`` of arm ``i``.

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> np.asarray(thrust_direction(0, 0.0)).ravel().tolist()  # untilted: e_z
    [0.0, 0.0, 1.0]
    >>> np.asarray(thrust_direction(0, np.pi / 2)).ravel().round(12).tolist()  # t_0
    [0.0, 1.0, 0.0]
    >>> n = thrust_direction(2, 0.7)
    >>> round(float(ca.norm_2(n)), 12), abs(float(ca.dot(n, arm_axis(2)))) < 1e-15  # _|_ a_i
    (1.0, True)
    """
    return ca.cos(alpha) * E_Z + ca.sin(alpha) * arm_tangent(i)


def actuation_wrench(u: ca.SX, par: Params) -> ca.SX:
    """Expression of the approximate actuation map ``h(u)`` (5.2), ``W^B = (F^B, M^B)``.

    Each arm contributes the force ``(f_iu + f_il) n_i`` and the torque
    ``r_i x (f_iu + f_il) n_i + kappa (f_iu - f_il) n_i`` (thrust moment plus the pair's
    net drag torque), under the assumptions of Part B section 4.2.

    Examples
    --------
    Equal thrusts at zero tilt lift the weight with no torque; more thrust in the upper
    rotors than the lower ones leaves the yaw torque ``6 kappa (f_u - f_l) = 6 * 0.016 * 2``:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> u, p = ca.SX.sym("u", N_ACTUATORS), ca.SX.sym("p", N_PARAMETERS)
    >>> h = ca.Function("h", [u, p], [actuation_wrench(u, Params(p))])
    >>> weight = omav.mass * omav.gravity
    >>> hover = np.r_[np.full(N_ROTORS, weight / N_ROTORS), np.zeros(N_ARMS)]
    >>> np.asarray(h(hover, omav.vector())).ravel().round(6).tolist()
    [0.0, 0.0, 39.24, 0.0, 0.0, 0.0]
    >>> spin = np.r_[[4.0, 2.0] * N_ARMS, np.zeros(N_ARMS)]
    >>> np.asarray(h(spin, omav.vector())).ravel().round(6).tolist()
    [0.0, 0.0, 36.0, 0.0, 0.0, 0.192]
    """
    force = ca.SX.zeros(3)
    torque = ca.SX.zeros(3)
    thrust, tilt = u[ACTUATORS["f"]], u[ACTUATORS["alpha"]]
    for i in range(N_ARMS):
        f_up, f_low, alpha = thrust[2 * i], thrust[2 * i + 1], tilt[i]
        n_i = thrust_direction(i, alpha)
        force += (f_up + f_low) * n_i
        torque += ca.cross(rotor_position(i, par), n_i) * (f_up + f_low)
        torque += par.kappa * (f_up - f_low) * n_i
    return ca.vertcat(force, torque)


@cache
def actuation_map() -> ca.Function:
    """The approximate actuation map ``h: R^18 -> R^6`` of (5.2).

    Inputs ``u`` (twelve rotor thrusts [N], six tilt angles [rad]) and ``p``; output the body
    wrench ``W = (F^B [N], M^B [N m])``.

    Examples
    --------
    At the hover allocation (3.27 N per rotor, no tilt) the wrench balances gravity: a lift
    of ``m ||g||`` and no torque. Tilting every arm by the same angle turns the lateral
    forces about the hexagon (they cancel) into a pure yaw torque ``6 T l sin(alpha)``:

    >>> import numpy as np
    >>> from omnispin.solvers.allocation import allocate_pinv
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> weight = omav.mass * omav.gravity
    >>> u = allocate_pinv(np.array([0.0, 0.0, weight, 0.0, 0.0, 0.0]), omav).u
    >>> W = np.asarray(actuation_map()(u, omav.vector())).ravel()
    >>> bool(np.allclose(W, [0.0, 0.0, weight, 0.0, 0.0, 0.0])), round(weight, 2)
    (True, 39.24)
    >>> tilted = np.r_[np.full(N_ROTORS, 3.0), np.full(N_ARMS, 0.1)]  # arm thrust T = 6 N
    >>> W = np.asarray(actuation_map()(tilted, omav.vector())).ravel()
    >>> (W.round(6) + 0.0).tolist()  # F_z = 36 cos(0.1), M_z = 6 * 6 * 0.3 * sin(0.1)
    [0.0, 0.0, 35.82015, 0.0, 0.0, 1.078201]
    """
    u = ca.SX.sym("u", N_ACTUATORS)
    p = ca.SX.sym("p", N_PARAMETERS)
    return ca.Function(
        "omav_actuation_map", [u, p], [actuation_wrench(u, Params(p))], ["u", "p"], ["W"]
    )


@cache
def decomposed_matrix() -> ca.Function:
    """Static linear form of the actuation map, ``W = A v`` (the decomposition behind (5.8)).

    Each arm's total thrust ``T_i = f_iu + f_il`` is split into a vertical component
    ``v_2i = T_i cos(alpha_i)`` (along ``e_z``) and a lateral component
    ``v_2i+1 = T_i sin(alpha_i)`` (along ``t_i``). With equal thrust in both rotors of a pair
    (no differential thrust, so the drag torques cancel) the wrench is linear in
    ``v in R^12``: column ``2i`` of ``A`` is ``(e_z, r_i x e_z)``, column ``2i+1`` is
    ``(t_i, r_i x t_i)``. Input ``p``; output ``A`` (6 x 12).

    Examples
    --------
    ``A`` has full rank 6 (any wrench is reachable), and for actuators with equal thrusts in
    each pair, ``A`` times their decomposed vector ``v`` is the actuation map ``h(u)`` (5.2):

    >>> import numpy as np
    >>> from omnispin.solvers.allocation import decomposed_from_actuators
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> A = np.asarray(decomposed_matrix()(omav.vector()))
    >>> A.shape, int(np.linalg.matrix_rank(A))
    ((6, 12), 6)
    >>> thrust = np.repeat([3.0, 2.5, 3.5, 2.0, 4.0, 3.2], 2)  # equal in each coaxial pair
    >>> u = np.r_[thrust, [0.3, -0.2, 0.5, 0.1, -0.4, 0.25]]
    >>> h_u = np.asarray(actuation_map()(u, omav.vector())).ravel()
    >>> bool(np.allclose(A @ decomposed_from_actuators(u), h_u))
    True
    """
    p = ca.SX.sym("p", N_PARAMETERS)
    par = Params(p)
    columns = []
    for i in range(N_ARMS):
        r_i = rotor_position(i, par)
        for direction in (E_Z, arm_tangent(i)):
            columns.append(ca.vertcat(direction, ca.cross(r_i, direction)))
    return ca.Function("omav_decomposed_matrix", [p], [ca.horzcat(*columns)], ["p"], ["A"])


def generalized_terms(x: ca.SX, par: Params) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Inertia matrix ``M``, Coriolis matrix ``C`` and gravity vector ``g`` of (7.1).

    The generalized velocity is ``(v^E, omega_BE^B)`` (centre-of-mass velocity in E, body
    rates in B) and the generalized forces are ``(F^E, M^B)``:
    ``M = blkdiag(m I_3, I_B^B)``, ``C = blkdiag(0, [omega x] I_B^B)``, ``g = (m ||g|| e_z, 0)``.

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> x, p = ca.SX.sym("x", N_STATES), ca.SX.sym("p", N_PARAMETERS)
    >>> terms = ca.Function("terms", [x, p], list(generalized_terms(x, Params(p))))
    >>> omega = [1.0, 0.0, 2.0]
    >>> state = STATE.pack(p=np.zeros(3), v=np.zeros(3), q=[1, 0, 0, 0], omega=omega)
    >>> M, C, g = (np.asarray(a) for a in terms(state, omav.vector()))
    >>> np.diag(M).round(3).tolist(), g.ravel().round(2).tolist()
    ([4.0, 4.0, 4.0, 0.101, 0.101, 0.199], [0.0, 0.0, 39.24, 0.0, 0.0, 0.0])
    >>> C_nu = C @ np.r_[np.zeros(3), omega]  # the gyroscopic torque omega x I omega
    >>> bool(np.allclose(C_nu[3:], np.cross(omega, omav.inertia @ omega)))
    True
    >>> round(float(C_nu[4]), 3)  # omega_x omega_z (I_xx - I_zz) = 2 (0.101 - 0.199)
    -0.196
    """
    omega_B = x[STATE["omega"]]
    big_m = ca.diagcat(par.mass * ca.DM.eye(3), par.inertia)
    big_c = ca.diagcat(ca.DM.zeros(3, 3), ca.mtimes(skew(omega_B), par.inertia))
    big_g = ca.vertcat(par.mass * par.gravity * E_Z, ca.DM.zeros(3))
    return big_m, big_c, big_g


@cache
def rigid_body() -> ca.Function:
    """Rigid-body dynamics of (5.1), written in the Newton-Euler form (7.1).

    Inputs: state ``x = (p^E [m], v^E [m/s], q (w, x, y, z), omega_BE^B [rad/s])``, actuation
    wrench ``W = (F^B, M^B)`` (from ``h`` or ``h*``), disturbance wrench
    ``w_dist = (f_dist^B, tau_dist^B)`` (both in B), and ``p``. Output ``x_dot``:
    ``M nu_dot + C nu + g = w_act + w_dist`` with ``w_act = (R F^B, M^B)``; translational and
    rotational drag are neglected as in (5.1).

    Examples
    --------
    In free fall (no wrench) the vehicle accelerates at ``-||g|| e_z`` whatever its attitude,
    its position changes at its velocity and, not rotating, its attitude is constant:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> q = [np.cos(0.3), np.sin(0.3), 0.0, 0.0]  # rolled by 0.6 rad
    >>> x = STATE.pack(p=np.zeros(3), v=[1.0, 0.0, 0.0], q=q, omega=np.zeros(3))
    >>> x_dot = rigid_body()(x, np.zeros(6), np.zeros(6), omav.vector())
    >>> d = STATE.split(np.asarray(x_dot).ravel())
    >>> d["p"].tolist(), d["v"].tolist(), bool(np.all(d["q"] == 0.0))
    ([1.0, 0.0, 0.0], [0.0, 0.0, -9.81], True)

    A disturbance wrench adds to the actuation: a body torque about x alone accelerates the
    rates by ``I^-1 M``:

    >>> w_dist = [0.0, 0.0, 0.0, 0.202, 0.0, 0.0]  # 0.202 N m = 2 I_xx
    >>> x = STATE.pack(p=np.zeros(3), v=np.zeros(3), q=[1, 0, 0, 0], omega=np.zeros(3))
    >>> x_dot = rigid_body()(x, np.zeros(6), w_dist, omav.vector())
    >>> STATE.split(np.asarray(x_dot).ravel())["omega"].round(12).tolist()
    [2.0, 0.0, 0.0]
    """
    x = ca.SX.sym("x", N_STATES)
    wrench = ca.SX.sym("W", 6)
    w_dist = ca.SX.sym("w_dist", 6)
    p = ca.SX.sym("p", N_PARAMETERS)
    par = Params(p)
    q, v, omega = x[STATE["q"]], x[STATE["v"]], x[STATE["omega"]]
    rot = quaternion_to_rotation(q)
    nu = GENERALIZED_VELOCITY.vertcat({"v": v, "omega": omega})
    total = wrench + w_dist
    w_act = ca.vertcat(ca.mtimes(rot, total[WRENCH["F"]]), total[WRENCH["M"]])
    big_m, big_c, big_g = generalized_terms(x, par)
    nu_dot = GENERALIZED_VELOCITY.split(ca.solve(big_m, w_act - ca.mtimes(big_c, nu) - big_g))
    x_dot = STATE.vertcat({"p": v, "v": nu_dot["v"], "q": quaternion_rate(q, omega),
                           "omega": nu_dot["omega"]})  # fmt: skip
    return ca.Function(
        "omav_rigid_body",
        [x, wrench, w_dist, p],
        [x_dot],
        ["x", "W", "w_dist", "p"],
        ["x_dot"],
    )


@cache
def hover_linearization() -> ca.Function:
    """Linearisation of the rigid body (5.1) about hover at the attitude ``q_bar``.

    Hover holds the vehicle still at any attitude (the Omav's omnidirectionality) with the
    body wrench ``W_bar = (m ||g|| R(q_bar)^T e_z, 0)``. The state is :data:`ERROR_STATE`; the
    attitude deviation enters the rigid body as ``q = q_bar (x) (1, phi/2) / |(1, phi/2)|``,
    whose rotation is ``R(q_bar) (I + [phi x])`` to first order. At hover ``omega = 0``, so the
    deviation's kinematics linearise to ``phi_dot = omega`` whatever the chart's higher-order
    terms. Jacobians by CasADi's AD of :func:`rigid_body` and :func:`actuation_map`.

    Inputs ``q_bar`` (unit quaternion), ``u_bar`` (an actuator command achieving ``W_bar``,
    e.g. an allocation of it) and ``p``. Outputs ``W_bar``; ``A`` (12 x 12) and ``B``
    (12 x 6), the linearisation with the body wrench deviation as input; ``H = dh/du`` at
    ``u_bar`` (6 x 18), the actuation map's Jacobian (5.2); ``B_u = B H`` (12 x 18), the
    linearisation with the actuator deviation as input.

    Examples
    --------
    Level hover: the position and velocity are a double integrator, a small roll ``phi_x``
    tilts the thrust ``m g e_z`` into ``-g phi_x`` of lateral acceleration along ``y``, and a
    torque about x accelerates the roll rate by ``1 / I_xx``:

    >>> import numpy as np
    >>> from omnispin.solvers.allocation import allocate_pinv
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> level = [1.0, 0.0, 0.0, 0.0]
    >>> hover = allocate_pinv(np.array([0.0, 0.0, omav.mass * omav.gravity, 0, 0, 0]), omav)
    >>> out = hover_linearization()(q_bar=level, u_bar=hover.u, p=omav.vector())
    >>> A, B = out["A"].full(), out["B"].full()
    >>> v, phi, omega = (ERROR_STATE[k] for k in ("v", "phi", "omega"))
    >>> A[v, phi].round(6) + 0.0
    array([[ 0.  ,  9.81,  0.  ],
           [-9.81,  0.  ,  0.  ],
           [ 0.  ,  0.  ,  0.  ]])
    >>> round(float(B[omega, 3:][0, 0]), 6), round(float(1 / omav.inertia[0, 0]), 6)
    (9.90099, 9.90099)
    >>> int(np.linalg.matrix_rank(out["H"].full()))  # every wrench deviation is reachable
    6
    """
    q_bar = ca.SX.sym("q_bar", 4)
    u_bar = ca.SX.sym("u_bar", N_ACTUATORS)
    p = ca.SX.sym("p", N_PARAMETERS)
    par = Params(p)
    e = ca.SX.sym("e", ERROR_STATE.size)
    dw = ca.SX.sym("dW", 6)
    parts = ERROR_STATE.split(e)
    rot_bar = quaternion_to_rotation(q_bar)
    w_bar = ca.vertcat(par.mass * par.gravity * ca.mtimes(rot_bar.T, E_Z), ca.SX.zeros(3))
    deviation = ca.vertcat(1.0, 0.5 * parts["phi"])
    q = quaternion_product(q_bar, deviation / ca.norm_2(deviation))
    x = STATE.vertcat({"p": parts["p"], "v": parts["v"], "q": q, "omega": parts["omega"]})
    x_dot = STATE.split(rigid_body()(x, w_bar + dw, ca.SX.zeros(6), p))
    e_dot = ERROR_STATE.vertcat(
        {"p": x_dot["p"], "v": x_dot["v"], "phi": parts["omega"], "omega": x_dot["omega"]}
    )
    deviations = ca.vertcat(e, dw)
    at_hover = ca.DM.zeros(deviations.numel())
    a_matrix = ca.substitute(ca.jacobian(e_dot, e), deviations, at_hover)
    b_matrix = ca.substitute(ca.jacobian(e_dot, dw), deviations, at_hover)
    h_matrix = ca.jacobian(actuation_wrench(u_bar, par), u_bar)
    return ca.Function(
        "omav_hover_linearization",
        [q_bar, u_bar, p],
        [w_bar, a_matrix, b_matrix, h_matrix, ca.mtimes(b_matrix, h_matrix)],
        ["q_bar", "u_bar", "p"],
        ["W_bar", "A", "B", "H", "B_u"],
    )


def normalized_quaternion(x: ca.SX) -> ca.SX:
    """The state ``x`` with its quaternion scaled to unit norm.

    Examples
    --------
    Only the quaternion changes:

    >>> import casadi as ca
    >>> import numpy as np
    >>> x = STATE.pack(p=[1.0, 2.0, 3.0], v=[0.5, 0, 0], q=[1.0, 1.0, 1.0, 1.0], omega=[0.1, 0, 0])
    >>> y = STATE.split(np.asarray(normalized_quaternion(ca.DM(x))).ravel())
    >>> y["q"].tolist()  # (1, 1, 1, 1) / 2
    [0.5, 0.5, 0.5, 0.5]
    >>> all(np.array_equal(y[name], STATE.split(x)[name]) for name in ("p", "v", "omega"))
    True
    """
    q = x[STATE["q"]]
    parts = STATE.split(x)
    parts["q"] = q / ca.norm_2(q)
    return STATE.vertcat(parts)


def rk4(x: ca.SX, wrench: ca.SX, w_dist: ca.SX, p: ca.SX, dt: ca.SX | float) -> ca.SX:
    """Expression of one classical RK4 step of (7.1) with the wrenches held, unit quaternion.

    Examples
    --------
    Free fall for 0.1 s (RK4 is exact on the quadratic), hover, and a tumble that keeps the
    quaternion on the unit sphere:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> p, zero = ca.DM(omav.vector()), ca.DM.zeros(6)
    >>> x0 = STATE.pack(p=np.zeros(3), v=np.zeros(3), q=[1, 0, 0, 0], omega=np.zeros(3))
    >>> x1 = STATE.split(np.asarray(rk4(ca.DM(x0), zero, zero, p, 0.1)).ravel())
    >>> x1["p"].round(6).tolist(), x1["v"].round(6).tolist()  # -g t^2 / 2, -g t
    ([0.0, 0.0, -0.04905], [0.0, 0.0, -0.981])
    >>> hover = ca.DM([0, 0, omav.mass * omav.gravity, 0, 0, 0])  # W^B balancing the weight
    >>> bool(np.allclose(np.asarray(rk4(ca.DM(x0), hover, zero, p, 0.1)).ravel(), x0))
    True
    >>> x0 = STATE.pack(p=np.zeros(3), v=np.zeros(3), q=[1, 0, 0, 0], omega=[1.0, -2.0, 3.0])
    >>> x1 = rk4(ca.DM(x0), zero, zero, p, 0.1)
    >>> round(float(ca.norm_2(x1[STATE["q"]])), 15)
    1.0
    """
    f = rigid_body()
    k1 = f(x, wrench, w_dist, p)
    k2 = f(x + 0.5 * dt * k1, wrench, w_dist, p)
    k3 = f(x + 0.5 * dt * k2, wrench, w_dist, p)
    k4 = f(x + dt * k3, wrench, w_dist, p)
    return normalized_quaternion(x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4))


@cache
def rk4_step() -> ca.Function:
    """One classical Runge-Kutta step of :func:`rigid_body` with the wrenches held constant.

    Inputs ``x``, ``W``, ``w_dist``, ``p`` and the step ``dt`` [s]; output the next state with
    its quaternion renormalised.

    Examples
    --------
    A torque-free tumble in free fall for one second (100 steps of 10 ms): the quaternion
    stays a unit quaternion and the angular momentum in E, ``R I omega``, is conserved:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.symbolic.rotations import quaternion_to_rotation
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> step = rk4_step()
    >>> step.name_in(), step.name_out()
    (['x', 'W', 'w_dist', 'p', 'dt'], ['x_next'])
    >>> def momentum(x):
    ...     parts = STATE.split(np.asarray(x).ravel())
    ...     rot = np.asarray(quaternion_to_rotation(ca.DM(parts["q"])))
    ...     return rot @ omav.inertia @ parts["omega"]
    >>> x0 = STATE.pack(p=np.zeros(3), v=np.zeros(3), q=[1, 0, 0, 0], omega=[1.0, -2.0, 3.0])
    >>> x = x0
    >>> for _ in range(100):
    ...     x = step(x, np.zeros(6), np.zeros(6), omav.vector(), 0.01)
    >>> round(float(ca.norm_2(x[STATE["q"]])), 12)
    1.0
    >>> bool(np.allclose(momentum(x), momentum(x0), atol=1e-6)), momentum(x0).round(3).tolist()
    (True, [0.101, -0.202, 0.597])
    """
    x = ca.SX.sym("x", N_STATES)
    wrench = ca.SX.sym("W", 6)
    w_dist = ca.SX.sym("w_dist", 6)
    p = ca.SX.sym("p", N_PARAMETERS)
    dt = ca.SX.sym("dt")
    x_next = rk4(x, wrench, w_dist, p, dt)
    return ca.Function(
        "omav_rk4_step",
        [x, wrench, w_dist, p, dt],
        [x_next],
        ["x", "W", "w_dist", "p", "dt"],
        ["x_next"],
    )
