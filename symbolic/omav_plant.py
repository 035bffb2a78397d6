"""The Omav's true actuation ``h*(u) = h(u) + eta(u)`` (5.3) as CasADi blocks.

Plant blocks follow the loop's block convention (:mod:`omnispin.toolbox.loop`):

    ``(u, x, dt, state, params) -> (W, state_next)``

with the actuator command ``u`` (layout :data:`omnispin.symbolic.omav.ACTUATORS`), the rigid-body
state ``x``, the integration step ``dt`` over which the returned body wrench ``W`` is held,
and the plant's own state (actuator positions) and parameters.

* :func:`nominal_plant` -- ``h*(u) = h(u)``, what the allocation assumes (5.2).
* :func:`mismatch_plant` -- the mismatch model built from the causes the thesis names
  (conclusions; Part B1 sections 4.2 and 6.1; Part B2 section 4): per-rotor thrust factors,
  tilt-dependent interference between neighbouring rotor pairs, servo zero offsets and
  backlash, first-order servo (rate limited) and motor dynamics. Its numeric parameters
  (layout :data:`MISMATCH_PARAMETERS`) hold one random draw of a vehicle's imperfections.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.omav import (
    ACTUATORS,
    ARM_AZIMUTHS,
    N_ACTUATORS,
    N_ARMS,
    N_PARAMETERS,
    N_ROTORS,
    N_STATES,
    Params,
    actuation_map,
    arm_tangent,
    rotor_position,
    thrust_direction,
)

__all__ = [
    "MISMATCH_PARAMETERS",
    "MISMATCH_STATE",
    "mismatch_plant",
    "nominal_plant",
    "true_actuation_map",
]

#: Parameters of :func:`mismatch_plant`: one vehicle's imperfections and its parameter vector.
MISMATCH_PARAMETERS = Layout(
    ("thrust_factors", N_ROTORS),  # relative thrust of each rotor (spread x coaxial ratio)
    ("servo_offsets", N_ARMS),  # zero offset of each tilt servo [rad]
    "interference_gain",  # thrust loss for a neighbour's wake aimed at a pair
    "servo_backlash",  # total play of each tilt mechanism [rad]
    "servo_time_constant",  # first-order servo lag [s]
    "motor_time_constant",  # first-order motor (thrust) lag [s]
    ("vehicle", N_PARAMETERS),  # the vehicle's parameter vector (geometry, tilt rate limit)
)
#: State of :func:`mismatch_plant`: actual rotor thrusts, servo horn and arm tilts, and
#: whether a command has been received (the actuators start at the first command).
MISMATCH_STATE = Layout(("thrust", N_ROTORS), ("servo", N_ARMS), ("arm", N_ARMS), "started")


@cache
def true_actuation_map() -> ca.Function:
    """Static part of the mismatch: ``W = h*(f, alpha; c, k_int)``.

    Inputs: actual rotor thrusts ``f`` (12) and actual arm tilts ``alpha`` (6), the
    per-rotor thrust factors ``c`` (12), the interference gain ``k_int`` and ``p``. Each
    rotor produces ``c_k f_k (1 - loss_i)`` along ``n_i`` with the drag torque ``kappa``
    times that thrust (its ratio is unchanged). The interference loss of pair ``i`` is
    ``k_int sum_j max(0, -n_j . d_ji)^2`` over its two neighbours ``j``, with ``d_ji`` the
    unit vector from pair ``j`` to pair ``i``: a neighbour's wake (along ``-n_j``) aimed at
    the pair costs ``k_int`` of its thrust.

    Examples
    --------
    With unit thrust factors and no interference it is the actuation map ``h`` (5.2). Lower
    rotors at 80 % of their thrust cost lift and leave a net drag torque
    ``6 kappa (3 - 2.4)`` about body z:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> p = OmavParams.reference().vector()
    >>> f, alpha = np.full(N_ROTORS, 3.0), np.full(N_ARMS, 0.2)
    >>> W = true_actuation_map()(f, alpha, np.ones(N_ROTORS), 0.0, p)
    >>> bool(np.allclose(np.asarray(W), np.asarray(actuation_map()(np.r_[f, alpha], p))))
    True
    >>> coaxial = np.tile([1.0, 0.8], N_ARMS)
    >>> W = true_actuation_map()(f, np.zeros(N_ARMS), coaxial, 0.0, p)
    >>> (np.asarray(W).ravel().round(6) + 0.0).tolist()
    [0.0, 0.0, 32.4, 0.0, 0.0, 0.0576]

    Arm 1 tilted by 90 deg aims its wake at pair 0 (``-n_1 . d_10 = cos 30 deg``): with
    ``k_int = 0.2`` pair 0 loses ``0.2 * 0.75 = 15 %`` of its 6 N, 0.9 N of lift:

    >>> tilt = np.zeros(N_ARMS)
    >>> tilt[1] = np.pi / 2
    >>> W = np.asarray(true_actuation_map()(f, tilt, np.ones(N_ROTORS), 0.2, p)).ravel()
    >>> W_h = np.asarray(actuation_map()(np.r_[f, tilt], p)).ravel()
    >>> round(float(W_h[2] - W[2]), 9)
    0.9
    """
    thrust = ca.SX.sym("f", N_ROTORS)
    tilt = ca.SX.sym("alpha", N_ARMS)
    factors = ca.SX.sym("c", N_ROTORS)
    gain = ca.SX.sym("k_int")
    p = ca.SX.sym("p", N_PARAMETERS)
    par = Params(p)
    force = ca.SX.zeros(3)
    torque = ca.SX.zeros(3)
    for i in range(N_ARMS):
        loss = 0
        for j in ((i - 1) % N_ARMS, (i + 1) % N_ARMS):
            chord = np.array(
                [np.cos(ARM_AZIMUTHS[i]) - np.cos(ARM_AZIMUTHS[j]),
                 np.sin(ARM_AZIMUTHS[i]) - np.sin(ARM_AZIMUTHS[j]), 0.0]
            )  # fmt: skip
            chord /= np.linalg.norm(chord)
            # -n_j . d_ji = -sin(alpha_j) t_j . d_ji (the vertical part is orthogonal).
            aim = -ca.sin(tilt[j]) * float(np.dot(np.asarray(arm_tangent(j)).ravel(), chord))
            loss += ca.fmax(aim, 0) ** 2
        n_i = thrust_direction(i, tilt[i])
        upper = factors[2 * i] * thrust[2 * i] * (1 - gain * loss)
        lower = factors[2 * i + 1] * thrust[2 * i + 1] * (1 - gain * loss)
        force += (upper + lower) * n_i
        torque += ca.cross(rotor_position(i, par), n_i) * (upper + lower)
        torque += par.kappa * (upper - lower) * n_i
    return ca.Function(
        "omav_true_actuation_map",
        [thrust, tilt, factors, gain, p],
        [ca.vertcat(force, torque)],
        ["f", "alpha", "c", "k_int", "p"],
        ["W"],
    )


def _plant_symbols(n_state: int, n_params: int) -> tuple[ca.SX, ...]:
    return (
        ca.SX.sym("u", N_ACTUATORS),
        ca.SX.sym("x", N_STATES),
        ca.SX.sym("dt"),
        ca.SX.sym("state", n_state),
        ca.SX.sym("params", n_params),
    )


@cache
def nominal_plant() -> ca.Function:
    """The plant without mismatch, ``W = h(u)`` (5.2); ``params`` is the vehicle's vector.

    Examples
    --------
    The wrench is the actuation map's whatever the state and step; the plant has no state:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> p = OmavParams.reference().vector()
    >>> u = np.r_[np.full(N_ROTORS, 3.0), np.full(N_ARMS, 0.2)]
    >>> W, state_next = nominal_plant()(u, np.zeros(N_STATES), 0.001, [], p)
    >>> bool(np.allclose(np.asarray(W), np.asarray(actuation_map()(u, p)))), state_next.shape
    (True, (0, 1))
    """
    u, x, dt, state, params = _plant_symbols(0, N_PARAMETERS)
    return ca.Function(
        "omav_nominal_plant",
        [u, x, dt, state, params],
        [actuation_map()(u, params), state],
        ["u", "x", "dt", "state", "params"],
        ["W", "state_next"],
    )


def _first_order(value: ca.SX, target: ca.SX, dt: ca.SX, tau: ca.SX) -> ca.SX:
    """Exact step of ``tau y' = target - y`` over ``dt`` (``tau = 0``: no lag)."""
    return value + (1.0 - ca.exp(-dt / ca.fmax(tau, 1e-12))) * (target - value)


@cache
def mismatch_plant() -> ca.Function:
    """The true actuation with actuator dynamics, one random draw of imperfections (5.3).

    Per call (one integration step ``dt``, the command held):

    1. the motors follow their thrust commands with a first-order lag;
    2. the servo horns follow their tilt commands with a first-order lag, their speed limited
       by ``tilt_rate_max``; each arm follows its horn only once the backlash play (total
       ``servo_backlash``) is taken up;
    3. the wrench is :func:`true_actuation_map` of the actual thrusts and the arm tilts plus
       the servo zero offsets.

    The actuator states start at the first command received (``started = 0``). State layout
    :data:`MISMATCH_STATE`, parameters :data:`MISMATCH_PARAMETERS`.

    Examples
    --------
    A draw without imperfections is the nominal plant; the first command starts the
    actuators at it:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> p = OmavParams.reference().vector()
    >>> ideal = MISMATCH_PARAMETERS.pack(
    ...     thrust_factors=1.0, servo_offsets=0.0, interference_gain=0.0, servo_backlash=0.0,
    ...     servo_time_constant=0.0, motor_time_constant=0.0, vehicle=p)
    >>> u, x = np.r_[np.full(N_ROTORS, 3.0), np.full(N_ARMS, 0.2)], np.zeros(N_STATES)
    >>> W, state = mismatch_plant()(u, x, 0.001, np.zeros(MISMATCH_STATE.size), ideal)
    >>> bool(np.allclose(np.asarray(W), np.asarray(actuation_map()(u, p))))
    True
    >>> s = MISMATCH_STATE.split(np.asarray(state).ravel())
    >>> float(s["thrust"][0]), float(s["arm"][0]), float(s["started"][0])
    (3.0, 0.2, 1.0)

    With a motor time constant of 20 ms, a step of the thrust command from 3 N to 4 N is
    ``1 - 1/e`` covered after 20 ms:

    >>> lag = ideal.copy()
    >>> lag[MISMATCH_PARAMETERS["motor_time_constant"]] = 0.02
    >>> u_step = np.r_[np.full(N_ROTORS, 4.0), np.full(N_ARMS, 0.2)]
    >>> _, state = mismatch_plant()(u_step, x, 0.02, state, lag)
    >>> thrust = MISMATCH_STATE.split(np.asarray(state).ravel())["thrust"]
    >>> bool(np.allclose(thrust, 3.0 + (1.0 - np.exp(-1.0))))
    True
    """
    u, x, dt, state, params = _plant_symbols(MISMATCH_STATE.size, MISMATCH_PARAMETERS.size)
    s = MISMATCH_STATE.split(state)
    c = MISMATCH_PARAMETERS.split(params)
    vehicle = Params(c["vehicle"])
    f_cmd, tilt_cmd = u[ACTUATORS["f"]], u[ACTUATORS["alpha"]]
    started = s["started"]
    thrust0 = ca.if_else(started, s["thrust"], f_cmd)
    servo0 = ca.if_else(started, s["servo"], tilt_cmd)
    arm0 = ca.if_else(started, s["arm"], tilt_cmd)
    thrust = ca.if_else(started, _first_order(thrust0, f_cmd, dt, c["motor_time_constant"]), f_cmd)
    step = _first_order(servo0, tilt_cmd, dt, c["servo_time_constant"]) - servo0
    reach = vehicle.tilt_rate_max * dt
    servo = ca.if_else(started, servo0 + ca.fmin(ca.fmax(step, -reach), reach), tilt_cmd)
    half = 0.5 * c["servo_backlash"]
    arm = ca.fmin(ca.fmax(arm0, servo - half), servo + half)
    wrench = true_actuation_map()(
        thrust, arm + c["servo_offsets"], c["thrust_factors"], c["interference_gain"], c["vehicle"]
    )
    state_next = MISMATCH_STATE.vertcat(
        {"thrust": thrust, "servo": servo, "arm": arm, "started": 1}
    )
    return ca.Function(
        "omav_mismatch_plant",
        [u, x, dt, state, params],
        [wrench, state_next],
        ["u", "x", "dt", "state", "params"],
        ["W", "state_next"],
    )
