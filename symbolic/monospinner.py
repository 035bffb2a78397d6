"""Monospinner dynamics as CasADi Functions (thesis Part A, (4.1)-(4.31), (4.42)).

Sign conventions (see ``docs/monospinner.md``):

* The B-frame has its z-axis along the propeller axis, ``n_P^B = (0, 0, 1)``, and the motor
  arm along x.
* The propeller is left-handed and turns at ``omega_PB^B = (0, 0, -Omega)`` (4.3). Its speed
  relative to the air (the inertial frame) is ``w_P = -(omega_PE . n_P) = Omega - r_B``.
* Thrust acts along ``+n_P`` with ``f_P = kappa_f * w_P * |w_P|``. This is (4.5) with the sign
  slip of the printed text corrected: as printed, (4.5) is negative for the propeller of (4.3).
* The propeller's drag torque acts on the body along ``+n_P``, ``tau_P = kappa * f_P`` (4.6);
  in hover it is balanced by the airframe drag torque (4.7), so ``r_B > 0``.
* The propeller's spin-axis inertia ``I_P`` enters (4.2) through the angular momentum
  ``I_P omega_PE = -I_P w_P n_P`` and its gyroscopic term. Its spin acceleration
  ``I_P d(omega_PE . n_P)/dt`` is neglected, as in the thesis's (4.57), where the thrust
  command enters the augmented model only through the motor state.

Everything is parametrised by a numeric parameter vector (layout :data:`PARAMETERS`), so each
Function is built once per vehicle structure (drag law) and reused for every vehicle of a
design study. Jacobians are taken by CasADi's algorithmic differentiation.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.layout import Layout, grouped_layout
from omnispin.symbolic.rotations import (
    euler_rate_matrix,
    euler_ypr_matrix,
    inertia_matrix,
    quaternion_rate,
    quaternion_to_rotation,
)

__all__ = [
    "C_FRAME_BLOCKS",
    "C_FRAME_LAYOUT",
    "C_FRAME_STATES",
    "DRAG_LAWS",
    "HOVER_BLOCKS",
    "HOVER_LAYOUT",
    "HOVER_UNKNOWNS",
    "INERTIAL_BLOCKS",
    "INERTIAL_LAYOUT",
    "INERTIAL_STATES",
    "N_INERTIAL",
    "N_PARAMETERS",
    "PARAMETERS",
    "PARAMETER_BLOCKS",
    "PARAMETER_LAYOUT",
    "REDUCED_BLOCKS",
    "REDUCED_LAYOUT",
    "REDUCED_STATES",
    "STATES",
    "STATE_BLOCKS",
    "STATE_LAYOUT",
    "YAW_INDEX",
    "Params",
    "body_rate_derivative",
    "c_frame_dynamics",
    "c_frame_rotation",
    "drag_torque",
    "hover_residual",
    "inertial_dynamics",
    "linearization",
    "prop_air_speed",
    "reduced_dynamics",
]

#: Layout of the parameter vector ``p`` used by every Function of this module.
PARAMETERS: tuple[str, ...] = (
    "mass",  # m [kg]
    "I_xx", "I_yy", "I_zz", "I_xy", "I_xz", "I_yz",  # I_B^B [kg m^2]
    "r_P_x", "r_P_y", "r_P_z",  # r_P^B [m]
    "K_d_xx", "K_d_yy", "K_d_zz",  # K_d^B diagonal (4.8) [N m s^2]
    "kappa",  # torque-to-thrust ratio (4.6) [m]
    "kappa_f",  # thrust coefficient (4.5) [N s^2]
    "I_P",  # propeller inertia about its spin axis [kg m^2]
    "gravity",  # ||g|| [m s^-2]
    "tau_mot",  # motor time constant (4.42) [s]
)  # fmt: skip
N_PARAMETERS = len(PARAMETERS)


#: The parameter vector by name (scalar entries, e.g. ``PARAMETER_LAYOUT.index("kappa")``).
PARAMETER_LAYOUT = Layout.from_names(PARAMETERS)
#: The parameter vector by physical quantity: ``mass``, ``inertia`` (the six entries of
#: ``I_B^B``), ``r_P``, ``K_d``, ``kappa``, ``kappa_f``, ``I_P``, ``gravity``, ``tau_mot``.
PARAMETER_BLOCKS = grouped_layout(
    PARAMETERS,
    inertia=PARAMETERS[1:7],
    r_P=("r_P_x", "r_P_y", "r_P_z"),
    K_d=("K_d_xx", "K_d_yy", "K_d_zz"),
)

#: Airframe drag-torque laws: "norm" is (4.7), "yaw" is the yaw-only law (4.41) of case 1.
DRAG_LAWS: tuple[str, ...] = ("norm", "yaw")

#: Names of the twelve C/L-frame states (4.32).
STATES: tuple[str, ...] = (
    "s_x", "s_y", "s_z", "v_x", "v_y", "v_z", "phi", "theta", "psi", "p", "q", "r",
)  # fmt: skip
#: The C/L-frame state by name and by block (``s``, ``v``, ``phi``, ``theta``, ``psi``,
#: ``omega`` = (p, q, r)).
STATE_LAYOUT = Layout.from_names(STATES)
STATE_BLOCKS = grouped_layout(
    STATES, s=("s_x", "s_y", "s_z"), v=("v_x", "v_y", "v_z"), omega=("p", "q", "r")
)
#: Index of the yaw state, removed in the reduced system (4.36).
YAW_INDEX = STATE_LAYOUT.index("psi")
#: The reduced state with the motor state (4.43), the order (4.58) of the controller and
#: estimator: yaw removed, thrust ``f_P`` appended.
REDUCED_STATES: tuple[str, ...] = (*(n for n in STATES if n != "psi"), "f_P")
REDUCED_LAYOUT = Layout.from_names(REDUCED_STATES)
REDUCED_BLOCKS = grouped_layout(
    REDUCED_STATES, s=("s_x", "s_y", "s_z"), v=("v_x", "v_y", "v_z"), omega=("p", "q", "r")
)
#: The C/L-frame state (4.32) with the thrust appended (output of the frame converters).
C_FRAME_STATES: tuple[str, ...] = (*STATES, "f_P")
C_FRAME_LAYOUT = Layout.from_names(C_FRAME_STATES)
C_FRAME_BLOCKS = grouped_layout(
    C_FRAME_STATES, s=("s_x", "s_y", "s_z"), v=("v_x", "v_y", "v_z"), omega=("p", "q", "r")
)

E_Z = ca.DM([0.0, 0.0, 1.0])


class Params:
    """Named views into a symbolic parameter vector (layout :data:`PARAMETERS`).

    Examples
    --------
    The inertia view is the symmetric matrix of the six entries ``I_xx .. I_yz``; a numeric
    vector gives the vehicle's values:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> par = Params(ca.SX.sym("p", N_PARAMETERS))
    >>> str(par.inertia[0, 1]), str(par.inertia[1, 0]), PARAMETERS[4]
    ('p_4', 'p_4', 'I_xy')
    >>> par.inertia.shape, par.r_P.shape, par.K_d.shape, str(par.tau_mot)
    ((3, 3), (3, 1), (3, 1), 'p_17')
    >>> vehicle = MonospinnerParams.reference()
    >>> par = Params(ca.DM(vehicle.vector()))
    >>> float(par.mass) == vehicle.mass, bool(np.array_equal(par.inertia.full(), vehicle.inertia))
    (True, True)
    """

    def __init__(self, p: ca.SX) -> None:
        blocks = PARAMETER_BLOCKS.split(p)
        self.mass = blocks["mass"]
        self.inertia = inertia_matrix(blocks["inertia"])
        self.r_P = blocks["r_P"]
        self.K_d = blocks["K_d"]
        self.kappa = blocks["kappa"]
        self.kappa_f = blocks["kappa_f"]
        self.I_P = blocks["I_P"]
        self.gravity = blocks["gravity"]
        self.tau_mot = blocks["tau_mot"]


def _check_drag_law(drag_law: str) -> None:
    if drag_law not in DRAG_LAWS:
        raise ParameterError("drag_law", f"must be one of {DRAG_LAWS} (got {drag_law!r})")


def drag_torque(omega_B: ca.SX, par: Params, drag_law: str) -> ca.SX:
    """Airframe drag torque: (4.7)-(4.8) for ``"norm"``, (4.41) for ``"yaw"``.

    Examples
    --------
    ``Params`` also takes a numeric parameter vector, which evaluates the expression:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> par = Params(ca.DM(vehicle.vector()))
    >>> w = np.array([1.0, -2.0, 20.0])
    >>> tau = np.asarray(drag_torque(ca.DM(w), par, "norm")).ravel()
    >>> bool(np.allclose(tau, -np.linalg.norm(w) * vehicle.drag_coefficients * w))
    True
    >>> bool(tau @ w < 0)  # it dissipates
    True
    >>> np.asarray(drag_torque(ca.DM(w), par, "yaw")).ravel().round(6).tolist()  # -K_zz r |r|
    [0.0, 0.0, -0.025993]
    """
    if drag_law == "norm":
        return -ca.norm_2(omega_B) * (par.K_d * omega_B)
    r = omega_B[2]
    return ca.vertcat(0, 0, -par.K_d[2] * r * ca.fabs(r))


def prop_air_speed(f_P: ca.SX, par: Params) -> ca.SX:
    """Propeller speed relative to the air, ``w_P`` with ``f_P = kappa_f w_P |w_P|`` (4.5).

    Examples
    --------
    >>> import casadi as ca
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> par = Params(ca.DM(vehicle.vector()))
    >>> w_P = float(prop_air_speed(2.0, par))
    >>> round(w_P, 3), round(vehicle.thrust_coefficient * w_P * abs(w_P), 12)  # back to 2 N
    (621.236, 2.0)
    >>> float(prop_air_speed(-2.0, par)) == -w_P
    True
    """
    return ca.sign(f_P) * ca.sqrt(ca.fabs(f_P) / par.kappa_f)


def body_rate_derivative(
    omega_B: ca.SX, f_P: ca.SX, w_P: ca.SX, par: Params, drag_law: str
) -> ca.SX:
    """Angular acceleration from the Euler equation (4.2), expressed in B.

    Parameters
    ----------
    omega_B
        Body rates ``omega_BE^B``.
    f_P
        Propeller thrust.
    w_P
        Propeller speed relative to the air; its angular momentum is ``-I_P w_P n_P``.
    par
        Parameter views.
    drag_law
        One of :data:`DRAG_LAWS`.

    Examples
    --------
    At the hover solution (4.12) the body rates are constant; with less thrust they are not:

    >>> import casadi as ca
    >>> from omnispin.solvers.hover import solve_hover
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> par = Params(ca.DM(vehicle.vector()))
    >>> omega, f_P = ca.DM(hover.omega_body), hover.thrust
    >>> omega_dot = body_rate_derivative(omega, f_P, prop_air_speed(f_P, par), par, "norm")
    >>> float(ca.norm_inf(omega_dot)) < 1e-9
    True
    >>> f_low = 0.9 * f_P
    >>> omega_dot = body_rate_derivative(omega, f_low, prop_air_speed(f_low, par), par, "norm")
    >>> float(ca.norm_inf(omega_dot)) > 1.0
    True
    """
    momentum = ca.mtimes(par.inertia, omega_B) - par.I_P * w_P * E_Z
    torque = (
        ca.cross(par.r_P, E_Z) * f_P
        + E_Z * par.kappa * f_P
        + drag_torque(omega_B, par, drag_law)
    )
    return ca.solve(par.inertia, torque - ca.cross(omega_B, momentum))


#: Unknowns of the hover conditions: the propeller speed relative to the body and the body
#: rates omega_BE^B.
HOVER_UNKNOWNS: tuple[str, ...] = ("Omega", "p_B", "q_B", "r_B")
HOVER_LAYOUT = Layout.from_names(HOVER_UNKNOWNS)
HOVER_BLOCKS = grouped_layout(HOVER_UNKNOWNS, omega=("p_B", "q_B", "r_B"))


@cache
def hover_residual(drag_law: str = "norm") -> ca.Function:
    """Residual of the relaxed hover conditions (4.10)/(4.11) and (4.12).

    Inputs ``z = (Omega, omega_BE^B)`` (propeller speed relative to the body and body rates)
    and ``p``; output the four residuals: vertical force balance ``f_P n_P.n_a - m||g||`` [N]
    and the hover Euler equation (4.12) [N m]. The vertical balance uses ``n_a = omega/|omega|``
    (4.9), which excludes the trivial root ``omega = 0``.

    Examples
    --------
    The residual vanishes at the hover solution (4.12); a propeller 1 % faster gives more
    thrust than weight and unbalances the torques:

    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> z = np.r_[hover.prop_speed, hover.omega_body]  # (Omega, p_B, q_B, r_B)
    >>> res = hover_residual(vehicle.drag_law)
    >>> bool(np.abs(res(z, vehicle.vector()).full()).max() < 1e-9)
    True
    >>> z[0] *= 1.01
    >>> vertical, *euler = res(z, vehicle.vector()).full().ravel()
    >>> round(float(vertical), 4), bool(np.abs(euler).max() > 1e-4)  # [N], [N m]
    (0.0426, True)
    >>> hover_residual("cubic")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: drag_law: must be one of ('norm', 'yaw') (got 'cubic')
    """
    _check_drag_law(drag_law)
    z = ca.SX.sym("z", HOVER_LAYOUT.size)
    p = ca.SX.sym("p", N_PARAMETERS)
    par = Params(p)
    unknowns = HOVER_BLOCKS.split(z)
    omega_B = unknowns["omega"]
    w_P = unknowns["Omega"] - omega_B[2]
    f_P = par.kappa_f * w_P * ca.fabs(w_P)
    vertical = f_P * omega_B[2] / ca.norm_2(omega_B) - par.mass * par.gravity
    momentum = ca.mtimes(par.inertia, omega_B) - par.I_P * w_P * E_Z
    euler = (
        ca.cross(omega_B, momentum)
        - ca.cross(par.r_P, E_Z) * f_P
        - E_Z * par.kappa * f_P
        - drag_torque(omega_B, par, drag_law)
    )
    return ca.Function(
        "monospinner_hover_residual", [z, p], [ca.vertcat(vertical, euler)], ["z", "p"], ["res"]
    )


def c_frame_rotation(omega_bar_B: ca.SX) -> ca.SX:
    """Rotation ``R^CB`` of the C-frame, (4.13)-(4.14), with ``n_P,x^C < 0``.

    The C-frame's z-axis is ``n_a`` (4.9) and ``n_P^C`` has no y component (4.14). The sign of
    the x-axis, left free by (4.14), is fixed so that ``n_P,x^C < 0``, as the thesis's numbers
    (4.56), (4.59) imply. When ``n_P`` is parallel to ``n_a`` (thrust through the centre of
    mass, case 3) the x-axis is the projection of the B-frame's x-axis instead.

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> omega = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust).omega_body
    >>> R_CB = np.asarray(c_frame_rotation(ca.DM(omega)))
    >>> bool(np.allclose(R_CB @ R_CB.T, np.eye(3))), round(float(np.linalg.det(R_CB)), 12)
    (True, 1.0)
    >>> bool(np.allclose(R_CB[2], omega / np.linalg.norm(omega)))  # z^C = n_a (4.9)
    True
    >>> (R_CB @ [0.0, 0.0, 1.0]).round(3)  # n_P^C (4.14): no y component, x < 0
    array([-0.27 ,  0.   ,  0.963])
    >>> np.asarray(c_frame_rotation(ca.DM([0.0, 0.0, 5.0]))).tolist() == np.eye(3).tolist()
    True
    """
    n_a = omega_bar_B / ca.norm_2(omega_bar_B)
    tangential = E_Z - ca.dot(E_Z, n_a) * n_a
    norm_t = ca.norm_2(tangential)
    fallback = ca.DM([1.0, 0.0, 0.0]) - n_a[0] * n_a
    e_x = ca.if_else(
        norm_t > 1e-9,
        -tangential / ca.fmax(norm_t, 1e-300),
        fallback / ca.norm_2(fallback),
    )
    e_y = ca.cross(n_a, e_x)
    return ca.vertcat(e_x.T, e_y.T, n_a.T)


def _c_frame_rhs(
    x: ca.SX, f_P: ca.SX, par: Params, R_CB: ca.SX, omega_bar: ca.SX, drag_law: str
) -> ca.SX:
    """Twelve-state dynamics (4.21), (4.23), (4.31), (4.2) in the C- and L-frames."""
    blocks = STATE_BLOCKS.split(x)
    s, v, w = blocks["s"], blocks["v"], blocks["omega"]
    eul = ca.vertcat(blocks["phi"], blocks["theta"], blocks["psi"])
    R_CL = euler_ypr_matrix(eul[0], eul[1], eul[2])
    n_P_C = ca.mtimes(R_CB, E_Z)
    g_C = ca.mtimes(R_CL, ca.vertcat(0, 0, -par.gravity))
    s_dot = v - ca.cross(w, s)
    v_dot = n_P_C * f_P / par.mass + g_C - ca.cross(w, v)
    omega_CL = w - ca.mtimes(R_CL, ca.vertcat(0, 0, omega_bar))
    eul_dot = ca.mtimes(euler_rate_matrix(eul[0], eul[1]), omega_CL)
    w_B = ca.mtimes(R_CB.T, w)
    w_dot = ca.mtimes(
        R_CB, body_rate_derivative(w_B, f_P, prop_air_speed(f_P, par), par, drag_law)
    )
    return ca.vertcat(s_dot, v_dot, eul_dot, w_dot)


@cache
def c_frame_dynamics(drag_law: str = "norm") -> ca.Function:
    """Twelve-state model in the C/L-frames with the thrust as input.

    Inputs ``x`` (12, :data:`STATES`), ``f_P``, ``p`` and ``omega_bar_B`` (the hover body
    rates, which define the C-frame (4.13)-(4.14) and the L-frame rate (4.16)); output
    ``x_dot``.

    Examples
    --------
    The equilibrium (4.27) of :func:`linearization` is stationary, at any yaw (gravity is
    along the L-frame's z-axis); 10 % more thrust accelerates it upwards at ``0.1 ||g||``:

    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> p = vehicle.vector()
    >>> omega = solve_hover(p, vehicle.drag_law, vehicle.max_thrust).omega_body
    >>> eq = linearization(vehicle.drag_law)(p=p, omega_bar_B=omega)
    >>> x_bar, f_bar = eq["x_bar"].full().ravel(), float(eq["f_bar"])
    >>> f = c_frame_dynamics(vehicle.drag_law)
    >>> bool(np.abs(f(x_bar, f_bar, p, omega).full()).max() < 1e-9)
    True
    >>> x_bar[YAW_INDEX] = 0.7
    >>> bool(np.abs(f(x_bar, f_bar, p, omega).full()).max() < 1e-9)
    True
    >>> rates = STATE_LAYOUT.split(f(x_bar, 1.1 * f_bar, p, omega).full().ravel())
    >>> round(float(rates["v_z"][0]), 6), round(0.1 * vehicle.gravity, 6)
    (0.981, 0.981)
    """
    _check_drag_law(drag_law)
    x = ca.SX.sym("x", len(STATES))
    f_P = ca.SX.sym("f_P")
    p = ca.SX.sym("p", N_PARAMETERS)
    omega_bar_B = ca.SX.sym("omega_bar_B", 3)
    R_CB = c_frame_rotation(omega_bar_B)
    rhs = _c_frame_rhs(x, f_P, Params(p), R_CB, ca.norm_2(omega_bar_B), drag_law)
    return ca.Function(
        "monospinner_c_frame",
        [x, f_P, p, omega_bar_B],
        [rhs],
        ["x", "f_P", "p", "omega_bar_B"],
        ["x_dot"],
    )


#: Names of the states of the inertial-frame model :func:`inertial_dynamics`.
INERTIAL_STATES: tuple[str, ...] = (
    "s_x", "s_y", "s_z", "v_x", "v_y", "v_z", "q_w", "q_x", "q_y", "q_z", "p_B", "q_B", "r_B",
    "f_P",
)  # fmt: skip
#: The inertial state by name and by block (``s``, ``v``, ``q``, ``omega`` = omega_BE^B,
#: ``f_P``).
INERTIAL_LAYOUT = Layout.from_names(INERTIAL_STATES)
INERTIAL_BLOCKS = grouped_layout(
    INERTIAL_STATES,
    s=("s_x", "s_y", "s_z"),
    v=("v_x", "v_y", "v_z"),
    q=("q_w", "q_x", "q_y", "q_z"),
    omega=("p_B", "q_B", "r_B"),
)
N_INERTIAL = INERTIAL_LAYOUT.size


@cache
def inertial_dynamics(drag_law: str = "norm") -> ca.Function:
    """Full nonlinear model (4.1)-(4.8) with the motor state (4.42), for simulation.

    State (14, :data:`INERTIAL_STATES`): position and velocity in E, the attitude quaternion
    of B relative to E (no Euler-angle singularity), body rates ``omega_BE^B`` and the thrust
    ``f_P``. Input: the thrust command ``f_com``. The quaternion derivative carries a term
    that pulls its norm back to one, so integration drift does not accumulate.

    Examples
    --------
    At the hover solution, with the attitude that turns the body rates' axis ``n_a`` upright,
    the vertical acceleration, the body-rate derivative and the motor's rate vanish:

    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> n_a = hover.omega_body / np.linalg.norm(hover.omega_body)
    >>> axis, angle = np.cross(n_a, [0, 0, 1]), np.arccos(n_a[2])
    >>> q = np.r_[np.cos(angle / 2), np.sin(angle / 2) * axis / np.linalg.norm(axis)]
    >>> x = INERTIAL_BLOCKS.pack(s=np.zeros(3), v=np.zeros(3), q=q, omega=hover.omega_body,
    ...                          f_P=hover.thrust)
    >>> x_dot = inertial_dynamics("norm")(x, hover.thrust, vehicle.vector())
    >>> rates = INERTIAL_BLOCKS.split(np.asarray(x_dot).ravel())
    >>> bool(abs(rates["v"][2]) < 1e-9), bool(np.abs(rates["omega"]).max() < 1e-9)
    (True, True)
    >>> float(rates["f_P"][0])
    0.0
    """
    _check_drag_law(drag_law)
    x = ca.SX.sym("x", N_INERTIAL)
    f_com = ca.SX.sym("f_com")
    p = ca.SX.sym("p", N_PARAMETERS)
    par = Params(p)
    blocks = INERTIAL_BLOCKS.split(x)
    v, q, w_B, f_P = blocks["v"], blocks["q"], blocks["omega"], blocks["f_P"]
    R_EB = quaternion_to_rotation(q)
    a = ca.mtimes(R_EB, E_Z) * f_P / par.mass + ca.vertcat(0, 0, -par.gravity)
    q_dot = quaternion_rate(q, w_B) + (1 - ca.dot(q, q)) * q
    w_dot = body_rate_derivative(w_B, f_P, prop_air_speed(f_P, par), par, drag_law)
    f_dot = (f_com - f_P) / par.tau_mot
    return ca.Function(
        "monospinner_inertial",
        [x, f_com, p],
        [ca.vertcat(v, a, q_dot, w_dot, f_dot)],
        ["x", "f_com", "p"],
        ["x_dot"],
    )


@cache
def linearization(drag_law: str = "norm") -> ca.Function:
    """Equilibrium (4.25)-(4.27) and the linearizations (4.33)-(4.36), (4.43) about hover.

    Inputs ``p`` and ``omega_bar_B`` (a hover solution's body rates). Outputs:

    ``f_bar``
        Equilibrium thrust (4.11).
    ``x_bar``
        Twelve-state equilibrium (4.27).
    ``R_CB``, ``n_P_C``
        The C-frame (4.13)-(4.14) and the thrust direction in it.
    ``A``, ``B``
        Twelve-state linearization (4.33)-(4.34), input ``u = f_P - f_bar``.
    ``A11``, ``B1``
        Reduced system (4.36): yaw removed.
    ``A_c``, ``B_c``
        Reduced system augmented with the motor state (4.43), input ``u = f_com - f_bar``;
        state order (4.58).
    ``A_S``, ``B_S``
        Linearization of the Euler equation (4.2) in the C-frame (blocks of (4.34)).

    Examples
    --------
    The equilibrium thrust is the hover solution's; ``A_c`` has the spectrum listed after
    (4.58) (every listed value is an eigenvalue and every eigenvalue is listed), and the
    command enters only through the motor (4.42), at ``1 / tau_mot``:

    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> from omnispin.toolbox.monospinner.analysis import THESIS_SPECTRUM
    >>> vehicle = MonospinnerParams.reference()
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> out = linearization(vehicle.drag_law)(p=vehicle.vector(), omega_bar_B=hover.omega_body)
    >>> lin = {name: value.full() for name, value in out.items()}
    >>> bool(np.isclose(lin["f_bar"].item(), hover.thrust)), lin["A_c"].shape
    (True, (12, 12))
    >>> eig = np.linalg.eigvals(lin["A_c"])
    >>> bool(all(np.abs(eig - z).min() < 0.1 for z in THESIS_SPECTRUM))
    True
    >>> bool(all(np.abs(THESIS_SPECTRUM - z).min() < 0.1 for z in eig))
    True
    >>> B_c = lin["B_c"].ravel()
    >>> bool(np.all(B_c[:-1] == 0)), bool(np.isclose(B_c[-1], 1 / vehicle.motor_time_constant))
    (True, True)
    """
    _check_drag_law(drag_law)
    p = ca.SX.sym("p", N_PARAMETERS)
    omega_bar_B = ca.SX.sym("omega_bar_B", 3)
    par = Params(p)
    omega_bar = ca.norm_2(omega_bar_B)
    f_bar = par.mass * par.gravity * omega_bar / omega_bar_B[2]  # (4.11) with n_P^B = e_z
    R_CB = c_frame_rotation(omega_bar_B)
    n_P_C = ca.mtimes(R_CB, E_Z)
    v_y = -f_bar * n_P_C[0] / (omega_bar * par.mass)  # (4.25)
    s_x = v_y / omega_bar  # (4.26)
    equilibrium = {"s_x": s_x, "v_y": v_y, "r": omega_bar}  # (4.27), zero elsewhere
    x_bar = ca.vertcat(*(equilibrium.get(name, 0) for name in STATES))

    x = ca.SX.sym("x", len(STATES))
    f_P = ca.SX.sym("f_P")
    f_com = ca.SX.sym("f_com")
    rhs = _c_frame_rhs(x, f_P, par, R_CB, omega_bar, drag_law)
    rhs_motor = ca.vertcat(rhs, (f_com - f_P) / par.tau_mot)  # (4.42)
    point = (ca.vertcat(x, f_P, f_com), ca.vertcat(x_bar, f_bar, f_bar))
    A = ca.substitute(ca.jacobian(rhs, x), *point)
    B = ca.substitute(ca.jacobian(rhs, f_P), *point)
    keep = [i for i in range(len(STATES)) if i != YAW_INDEX]
    A11 = A[keep, keep]
    B1 = B[keep, 0]
    keep_c = [C_FRAME_LAYOUT.index(name) for name in REDUCED_STATES]  # order (4.58)
    A_c = ca.substitute(ca.jacobian(rhs_motor, ca.vertcat(x, f_P)), *point)[keep_c, keep_c]
    B_c = ca.substitute(ca.jacobian(rhs_motor, f_com), *point)[keep_c, 0]
    outputs = {
        "f_bar": f_bar,
        "x_bar": x_bar,
        "R_CB": R_CB,
        "n_P_C": n_P_C,
        "A": A,
        "B": B,
        "A11": A11,
        "B1": B1,
        "A_c": A_c,
        "B_c": B_c,
        "A_S": A[STATE_BLOCKS["omega"], STATE_BLOCKS["omega"]],
        "B_S": B[STATE_BLOCKS["omega"], 0],
    }
    return ca.Function(
        "monospinner_linearization",
        [p, omega_bar_B],
        list(outputs.values()),
        ["p", "omega_bar_B"],
        list(outputs.keys()),
    )


@cache
def reduced_dynamics(drag_law: str = "norm") -> ca.Function:
    """The nonlinear model of the state the controller and estimator use (4.43), (4.58).

    ``(x, u, p, omega_bar_B) -> x_dot``: ``x`` is the deviation from the hover equilibrium
    (4.27) in the order (4.58) (:data:`REDUCED_STATES`: the C/L-frame states (4.21)-(4.31)
    without the yaw, and the motor state), ``u = f_com - f_bar`` the thrust command deviation
    of (4.42). The yaw of ``R^CL`` is set to zero: gravity is along the L-frame's z-axis, so
    no other state's rate depends on it, which is what removes it in (4.36). Its Jacobians at
    ``x = 0``, ``u = 0`` are ``A_c`` and ``B_c`` of :func:`linearization`; away from the
    equilibrium it keeps what they drop, e.g. the transport term ``omega x s`` of the rotating
    C-frame with the actual body rates rather than the hover rates.

    Examples
    --------
    The equilibrium is at zero, and the Jacobians there (CasADi's algorithmic
    differentiation) are ``A_c`` and ``B_c`` of :func:`linearization`:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> p = vehicle.vector()
    >>> omega = solve_hover(p, vehicle.drag_law, vehicle.max_thrust).omega_body
    >>> f = reduced_dynamics(vehicle.drag_law)
    >>> bool(np.abs(f(np.zeros(12), 0.0, p, omega).full()).max() < 1e-9)
    True
    >>> x, u = ca.SX.sym("x", 12), ca.SX.sym("u")
    >>> x_dot = f(x, u, p, omega)
    >>> jacobians = ca.Function("jacobians", [x, u],
    ...                         [ca.jacobian(x_dot, x), ca.jacobian(x_dot, u)])
    >>> A, B = (m.full() for m in jacobians(np.zeros(12), 0.0))
    >>> lin = linearization(vehicle.drag_law)(p=p, omega_bar_B=omega)
    >>> A_c, B_c = lin["A_c"].full(), lin["B_c"].full()
    >>> bool(np.allclose(A, A_c, atol=1e-12)), bool(np.allclose(B, B_c, atol=1e-12))
    (True, True)
    """
    _check_drag_law(drag_law)
    x = ca.SX.sym("x", len(REDUCED_STATES))
    u = ca.SX.sym("u")
    p = ca.SX.sym("p", N_PARAMETERS)
    omega_bar_B = ca.SX.sym("omega_bar_B", 3)
    par = Params(p)
    equilibrium = linearization(drag_law)(p=p, omega_bar_B=omega_bar_B)
    f_bar, x_bar = equilibrium["f_bar"], equilibrium["x_bar"]
    deviation = REDUCED_LAYOUT.split(x)
    y = ca.vertcat(*(0 if name == "psi" else x_bar[i] + deviation[name]
                     for i, name in enumerate(STATES)))  # fmt: skip
    f_P = f_bar + deviation["f_P"]
    rhs = _c_frame_rhs(y, f_P, par, c_frame_rotation(omega_bar_B), ca.norm_2(omega_bar_B),
                       drag_law)  # fmt: skip
    rates = STATE_LAYOUT.split(rhs)
    rates["f_P"] = (f_bar + u - f_P) / par.tau_mot  # (4.42)
    return ca.Function(
        "monospinner_reduced_dynamics",
        [x, u, p, omega_bar_B],
        [ca.vertcat(*(rates[name] for name in REDUCED_STATES))],
        ["x", "u", "p", "omega_bar_B"],
        ["x_dot"],
    )
