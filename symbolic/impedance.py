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

The deployed gain adaptation of section 3.6 is :func:`gain_schedule`: the first-order low-pass
filters on the noisy measurements (:func:`low_pass`), the policy, the low-pass filter and the
slew-rate limit on its output (:func:`filtered_action`), then (7.6) and (7.7). The simplified
simulator, the Omav loop's controller block and the generated flight code
(:mod:`omnispin.solvers.sliding_codegen`) all build on these expressions.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import casadi as ca
import numpy as np
from omnispin.symbolic.layout import Layout, grouped_layout
from omnispin.symbolic.omav import N_STATES, STATE
from omnispin.symbolic.rotations import quaternion_to_rotation, vee

__all__ = [
    "ADAPTED_AXES",
    "ADAPTED_GAINS",
    "FILTERED_MEASUREMENTS",
    "IMPEDANCE_MODEL",
    "SCHEDULED_GAINS",
    "SCHEDULE_MEASUREMENT",
    "SCHEDULE_PARAMETERS",
    "SCHEDULE_STATE",
    "STIFFNESS",
    "STIFFNESS_AXES",
    "adapted_stiffness",
    "adaptive_stiffness",
    "filtered_action",
    "gain_schedule",
    "held_gains",
    "impedance_law",
    "impedance_wrench",
    "low_pass",
    "schedule_expressions",
    "scheduled_gains",
    "variable_stiffness",
]

#: The mass-normalised stiffness ``k`` [1/s^2] per axis: world x, y, z, body roll, pitch, yaw.
STIFFNESS_AXES = Layout("x", "y", "z", "roll", "pitch", "yaw")
#: The same vector by block: ``translational`` (world axes), ``angular`` (body axes).
STIFFNESS = grouped_layout(
    STIFFNESS_AXES.names, translational=("x", "y", "z"), angular=("roll", "pitch", "yaw")
)
#: The axes whose stiffness the gain policy adapts (7.6), in the order of its output: the
#: translational one along the wall's normal (world x) and the pitch (body y).
ADAPTED_AXES: tuple[str, ...] = ("x", "pitch")
#: The policy's output ``pi(z)`` (and the action), one normalised gain per adapted axis.
ADAPTED_GAINS = Layout("normal", "pitch")
#: The controller's model of the vehicle: mass [kg], principal inertia [kg m^2], ``||g||``.
IMPEDANCE_MODEL = Layout("mass", ("inertia", 3), "gravity")

#: The six measurements of section 4.1 as the flight computer has them, before the input
#: filters, in the order of the policy's input: pitch rate [rad/s], pitch error (``e_R`` about
#: body y) [rad], position error and velocity along the sliding direction [m, m/s], friction
#: force opposing the slide and normal force [N].
SCHEDULE_MEASUREMENT = Layout(
    "pitch_rate", "pitch_error", "position_error_slide", "velocity_slide", "friction", "normal"
)
#: The noisy measurements the input filters smooth (section 3.6: the gyro and the
#: interaction wrench); the others enter the policy as measured.
FILTERED_MEASUREMENTS: tuple[str, ...] = ("pitch_rate", "friction", "normal")
#: State of the gain schedule: the input filters, then the filtered normalised gains.
SCHEDULE_STATE = Layout(
    *(f"{name}_f" for name in FILTERED_MEASUREMENTS), ("action_f", ADAPTED_GAINS.size)
)
#: Parameters of the gain schedule: the filters' gains and the slew limit per control period,
#: the stiffness range of each adapted axis (order of :data:`ADAPTED_GAINS`), ``zeta`` of (7.7).
SCHEDULE_PARAMETERS = Layout(
    "alpha_in", "alpha_out", "slew", ("k_min", ADAPTED_GAINS.size),
    ("k_max", ADAPTED_GAINS.size), "zeta",
)  # fmt: skip
#: Output of the gain schedule: the stiffness ``k`` [1/s^2] (7.6) and damping ``d = 2 zeta
#: sqrt(k)`` [1/s] (7.7) of the adapted axes (mass-normalised, order of :data:`ADAPTED_GAINS`).
SCHEDULED_GAINS = Layout(("k", ADAPTED_GAINS.size), ("d", ADAPTED_GAINS.size))


def impedance_law(
    rot: ca.SX, omega: ca.SX, e_p: ca.SX, e_v: ca.SX, e_r: ca.SX, e_w: ca.SX, a_ref: ca.SX,
    k: ca.SX, zeta: ca.SX, model: ca.SX,
) -> tuple[ca.SX, ca.SX]:
    """The impedance law (7.8) with ``M_des = M`` and mass-normalised stiffness, as expressions.

    Parameters
    ----------
    rot, omega
        Attitude ``R`` (B to E) and body rates ``omega_BE^B``.
    e_p, e_v
        Position and velocity errors in E.
    e_r, e_w
        Attitude and rate errors in B.
    a_ref
        Reference acceleration in E.
    k, zeta
        Stiffness (layout :data:`STIFFNESS`) and damping ratio.
    model
        The controller's model (layout :data:`IMPEDANCE_MODEL`).

    Returns
    -------
    w : casadi.SX
        The wrench ``(F^B, M^B)``.
    force_e : casadi.SX
        Its force in E, ``m (a_ref - 2 zeta sqrt(k_p) e_v - k_p e_p + ||g|| e_z)``.

    Examples
    --------
    Numeric inputs evaluate the law. A position and velocity error along x, level attitude:

    >>> import casadi as ca
    >>> import numpy as np
    >>> model = ca.DM([4.5, 0.1, 0.1, 0.2, 9.81])  # m, I_xx, I_yy, I_zz, ||g||
    >>> k, zero = 10 * ca.DM.ones(6), ca.DM.zeros(3)
    >>> w, force_e = impedance_law(ca.DM.eye(3), zero, ca.DM([0.1, 0, 0]), ca.DM([0.2, 0, 0]),
    ...                            zero, zero, zero, k, 0.8, model)
    >>> np.asarray(w).ravel().round(4).tolist()
    [-9.0537, 0.0, 44.145, 0.0, 0.0, 0.0]
    >>> round(-4.5 * (2 * 0.8 * 10**0.5 * 0.2 + 10 * 0.1), 4)  # m (-2 zeta sqrt(k) e_v - k e_p)
    -9.0537

    Without errors the torque is the gyroscopic term ``omega x I omega``:

    >>> omega = [1.0, 0.0, 2.0]
    >>> w, _ = impedance_law(ca.DM.eye(3), ca.DM(omega), zero, zero, zero, zero, zero, k, 0.8,
    ...                      model)
    >>> I_omega = np.multiply([0.1, 0.1, 0.2], omega)
    >>> bool(np.allclose(np.asarray(w)[3:, 0], np.cross(omega, I_omega)))
    True
    """
    m = IMPEDANCE_MODEL.split(model)
    mass, inertia, gravity = m["mass"], ca.diag(m["inertia"]), m["gravity"]
    gains = STIFFNESS.split(k)
    k_p, k_r = gains["translational"], gains["angular"]
    force_e = mass * (
        a_ref - 2.0 * zeta * ca.sqrt(k_p) * e_v - k_p * e_p + ca.vertcat(0.0, 0.0, gravity)
    )
    torque = ca.mtimes(inertia, -2.0 * zeta * ca.sqrt(k_r) * e_w - k_r * e_r) + ca.cross(
        omega, ca.mtimes(inertia, omega)
    )
    return ca.vertcat(ca.mtimes(rot.T, force_e), torque), force_e


@cache
def impedance_wrench() -> ca.Function:
    """The impedance control law (7.8): desired wrench ``w_act`` in B.

    Inputs: state ``x`` (13, ``(p^E, v^E, q, omega_BE^B)``), reference ``p_ref``, ``v_ref``,
    ``a_ref`` (3 each, E), ``R_ref`` (3x3, reference frame to E; its rate is zero on the
    thesis's straight sliding lines), stiffness ``k`` (:data:`STIFFNESS`: world x, y, z, body
    roll, pitch, yaw [1/s^2]), ``zeta`` and the controller's model ``model``
    (:data:`IMPEDANCE_MODEL`: ``m, I_xx, I_yy, I_zz, g``).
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
    k = ca.SX.sym("k", STIFFNESS.size)
    zeta = ca.SX.sym("zeta")
    model = ca.SX.sym("model", IMPEDANCE_MODEL.size)
    rot = quaternion_to_rotation(x[STATE["q"]])
    omega = x[STATE["omega"]]
    e_p = x[STATE["p"]] - p_ref
    e_v = x[STATE["v"]] - v_ref
    err = ca.mtimes(r_ref.T, rot)
    e_r = 0.5 * vee(err - err.T)
    # omega_ref = 0 on the straight lines: e_omega = omega
    w, _ = impedance_law(rot, omega, e_p, e_v, e_r, omega, a_ref, k, zeta, model)
    return ca.Function(
        "impedance_wrench",
        [x, p_ref, v_ref, a_ref, r_ref, k, zeta, model],
        [w, e_p, e_r],
        ["x", "p_ref", "v_ref", "a_ref", "R_ref", "k", "zeta", "model"],
        ["w", "e_p", "e_R"],
    )


def variable_stiffness(k: ca.SX, action: ca.SX, k_min: ca.SX, k_max: ca.SX) -> ca.SX:
    """The stiffness (7.6): ``k`` with the entries of :data:`ADAPTED_AXES` set by ``action``.

    Parameters
    ----------
    k
        The constant stiffness (layout :data:`STIFFNESS_AXES`), kept on the other axes.
    action
        The normalised gains in [0, 1] (layout :data:`ADAPTED_GAINS`).
    k_min, k_max
        The range of each adapted axis, in the same order.

    Examples
    --------
    Half-way on the wall's normal (world x), the top of the range on the pitch, the constant
    stiffness elsewhere:

    >>> import casadi as ca
    >>> import numpy as np
    >>> k = variable_stiffness(ca.DM([10.0] * 6), ca.DM([0.5, 1.0]), ca.DM([5.0, 25.0]),
    ...                        ca.DM([20.0, 100.0]))
    >>> np.asarray(k).ravel().tolist()  # x, y, z, roll, pitch, yaw
    [12.5, 10.0, 10.0, 10.0, 100.0, 10.0]
    """
    return adapted_stiffness(k, adaptive_stiffness(action, k_min, k_max))


def low_pass(filtered: ca.SX, measured: ca.SX, alpha: ca.SX) -> ca.SX:
    """One step of the first-order low-pass filter: ``y + alpha (u - y)``.

    With ``alpha = dt / (tau + dt)`` this is the backward-Euler discretisation of
    ``tau y' = u - y`` (section 3.6's filters on the policy's inputs and outputs).

    Examples
    --------
    The step response after ``n`` periods is ``1 - (1 - alpha)^n``:

    >>> y = 0.0
    >>> for _ in range(10):
    ...     y = low_pass(y, 1.0, 0.1)
    >>> round(y, 12) == round(1 - 0.9**10, 12)
    True
    >>> low_pass(2.0, 2.0, 0.3)  # at rest on its input
    2.0
    """
    return filtered + alpha * (measured - filtered)


def filtered_action(action: ca.SX, action_f: ca.SX, alpha_out: ca.SX, slew: ca.SX) -> ca.SX:
    """The normalised gains after the output filter and the slew-rate limit (section 3.6).

    The action is clipped to [0, 1] (the range (7.6) needs); the filtered gains ``action_f``
    take the low-pass filter's step towards it (:func:`low_pass`), limited to ``slew`` per
    control period (a large ``slew``: training, where the thesis does not limit it).

    Examples
    --------
    The action 1.7 is clipped to 1; the filter steps half-way from 0.2, unless the slew limit
    0.01 caps the step:

    >>> round(float(filtered_action(1.7, 0.2, 0.5, 1.0)), 12)
    0.6
    >>> round(float(filtered_action(1.7, 0.2, 0.5, 0.01)), 12)
    0.21
    >>> round(float(filtered_action(-3.0, 0.2, 0.5, 1.0)), 12)  # clipped to 0
    0.1
    """
    target = ca.fmin(ca.fmax(action, 0.0), 1.0)
    step = ca.fmin(ca.fmax(alpha_out * (target - action_f), -slew), slew)
    return action_f + step


def scheduled_gains(action_f: ca.SX, params: ca.SX) -> ca.SX:
    """The stiffness (7.6) and damping (7.7) of the adapted axes (layout :data:`SCHEDULED_GAINS`).

    ``action_f`` are the filtered normalised gains, ``params`` the schedule's parameters
    (:data:`SCHEDULE_PARAMETERS`).

    Examples
    --------
    >>> import numpy as np
    >>> params = SCHEDULE_PARAMETERS.pack(alpha_in=0.1, alpha_out=0.05, slew=0.01,
    ...                                   k_min=[5.0, 25.0], k_max=[20.0, 100.0], zeta=0.8)
    >>> gains = SCHEDULED_GAINS.split(np.asarray(scheduled_gains([0.0, 1.0], params)).ravel())
    >>> gains["k"].tolist(), gains["d"].round(3).tolist()  # k_min, k_max; d = 2 zeta sqrt(k)
    ([5.0, 100.0], [3.578, 16.0])
    """
    c = SCHEDULE_PARAMETERS.split(params)
    k = adaptive_stiffness(action_f, c["k_min"], c["k_max"])  # (7.6)
    return SCHEDULED_GAINS.vertcat({"k": k, "d": 2.0 * c["zeta"] * ca.sqrt(k)})  # (7.7)


def held_gains(name: str = "sliding_held_gains") -> ca.Function:
    """The gains of a schedule state without a new measurement: ``(state, params) -> gains``.

    What the flight code commands when a measurement cannot be used: the filtered gains it
    holds, through (7.6)-(7.7) (:func:`scheduled_gains`).

    Examples
    --------
    The gains follow the held normalised gains only, whatever the input filters hold:

    >>> import numpy as np
    >>> params = SCHEDULE_PARAMETERS.pack(alpha_in=0.1, alpha_out=0.05, slew=0.01,
    ...                                   k_min=[5.0, 25.0], k_max=[20.0, 100.0], zeta=0.8)
    >>> f = held_gains()
    >>> f.name_in(), f.name_out()
    (['state', 'params'], ['gains'])
    >>> np.asarray(f([0, 0, 0, 0.5, 0.5], params)).ravel().round(3).tolist()  # k, then d
    [12.5, 62.5, 5.657, 12.649]
    >>> np.asarray(f([3.0, -1.0, 7.0, 0.5, 0.5], params)).ravel().round(3).tolist()
    [12.5, 62.5, 5.657, 12.649]
    """
    state = ca.SX.sym("state", SCHEDULE_STATE.size)
    params = ca.SX.sym("params", SCHEDULE_PARAMETERS.size)
    gains = scheduled_gains(SCHEDULE_STATE.split(state)["action_f"], params)
    return ca.Function(name, [state, params], [gains], ["state", "params"], ["gains"])


def schedule_expressions(
    measurement: ca.SX, state: ca.SX, params: ca.SX, policy: Callable[[ca.SX], ca.SX]
) -> tuple[ca.SX, ca.SX, ca.SX]:
    """One control period of the gain schedule as expressions (the body of :func:`gain_schedule`).

    ``policy`` maps the filtered measurement vector to the normalised gains (a Function, or a
    callable returning constant gains). Returns ``(gains, state_next, pi)``.

    Examples
    --------
    Numeric inputs evaluate one period. The policy sees the filtered channels one filter step
    (``alpha_in = 0.1``) from zero and the others as measured; its action ``(1, 0)`` moves
    the held gains 0.5 by the slew limit 0.01 only:

    >>> import casadi as ca
    >>> import numpy as np
    >>> params = SCHEDULE_PARAMETERS.pack(alpha_in=0.1, alpha_out=0.05, slew=0.01,
    ...                                   k_min=[5.0, 25.0], k_max=[20.0, 100.0], zeta=0.8)
    >>> measured = SCHEDULE_MEASUREMENT.pack(pitch_rate=1.0, pitch_error=0.02,
    ...     position_error_slide=0.01, velocity_slide=0.2, friction=2.0, normal=4.0)
    >>> state = SCHEDULE_STATE.pack(pitch_rate_f=0, friction_f=0, normal_f=0, action_f=[0.5, 0.5])
    >>> seen = []
    >>> def policy(z):
    ...     seen.append(z)
    ...     return ca.DM([1.0, 0.0])
    >>> gains, state_next, pi = schedule_expressions(ca.DM(measured), ca.DM(state),
    ...                                              ca.DM(params), policy)
    >>> np.asarray(seen[0]).ravel().round(6).tolist()
    [0.1, 0.02, 0.01, 0.2, 0.2, 0.4]
    >>> np.asarray(state_next).ravel().round(6).tolist()  # three filters, then action_f
    [0.1, 0.2, 0.4, 0.51, 0.49]
    >>> np.asarray(gains).ravel().round(3).tolist()[:2]  # k = 5 + 15 * 0.51, 25 + 75 * 0.49
    [12.65, 61.75]
    """
    m, s = SCHEDULE_MEASUREMENT.split(measurement), SCHEDULE_STATE.split(state)
    c = SCHEDULE_PARAMETERS.split(params)
    filtered = {name: low_pass(s[f"{name}_f"], m[name], c["alpha_in"])
                for name in FILTERED_MEASUREMENTS}  # fmt: skip
    pi = policy(SCHEDULE_MEASUREMENT.vertcat({**m, **filtered}))
    action_f = filtered_action(pi, s["action_f"], c["alpha_out"], c["slew"])
    state_next = SCHEDULE_STATE.vertcat(
        {**{f"{name}_f": value for name, value in filtered.items()}, "action_f": action_f}
    )
    return scheduled_gains(action_f, params), state_next, pi


def gain_schedule(policy: ca.Function, name: str = "sliding_gain_schedule") -> ca.Function:
    """The deployed gain adaptation of one control period (sections 3.3 and 3.6, (7.6)-(7.7)).

    Filters the noisy measurements (:data:`FILTERED_MEASUREMENTS`, :func:`low_pass`), evaluates
    the policy ``pi(z)`` on the filtered measurement vector, filters and slew-limits its output
    (:func:`filtered_action`) and maps it to the stiffness (7.6) and damping (7.7) of the
    adapted axes (:func:`schedule_expressions`).

    Parameters
    ----------
    policy
        The gain policy ``z -> pi`` (6 inputs in the order of :data:`SCHEDULE_MEASUREMENT` with
        the filtered channels filtered, 2 outputs in (0, 1)).
    name
        The Function's name (its C symbol).

    Returns
    -------
    casadi.Function
        ``(measurement, state, params) -> (gains, state_next, pi)`` (SX) with the layouts
        :data:`SCHEDULE_MEASUREMENT`, :data:`SCHEDULE_STATE`, :data:`SCHEDULE_PARAMETERS` and
        :data:`SCHEDULED_GAINS`; ``pi`` is the policy's unfiltered output.

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.symbolic.impedance import SCHEDULE_PARAMETERS, gain_schedule
    >>> z = ca.SX.sym("z", 6)
    >>> half = ca.Function("half", [z], [ca.DM([0.5, 0.5]) + 0 * z[:2]])
    >>> params = SCHEDULE_PARAMETERS.pack(alpha_in=0.1, alpha_out=0.05, slew=0.01,
    ...                                   k_min=[5.0, 25.0], k_max=[20.0, 100.0], zeta=0.8)
    >>> gains, state, pi = gain_schedule(half)(np.zeros(6), [0, 0, 0, 0.5, 0.5], params)
    >>> np.round(np.asarray(gains).ravel(), 3).tolist()  # mid-range k; d = 2 zeta sqrt(k)
    [12.5, 62.5, 5.657, 12.649]
    """
    measurement = ca.SX.sym("measurement", SCHEDULE_MEASUREMENT.size)
    state = ca.SX.sym("state", SCHEDULE_STATE.size)
    params = ca.SX.sym("params", SCHEDULE_PARAMETERS.size)
    gains, state_next, pi = schedule_expressions(measurement, state, params, policy)
    return ca.Function(
        name, [measurement, state, params], [gains, state_next, pi],
        ["measurement", "state", "params"], ["gains", "state_next", "pi"],
    )  # fmt: skip


def adapted_stiffness(k: ca.SX, adapted: ca.SX) -> ca.SX:
    """The stiffness ``k`` (layout :data:`STIFFNESS_AXES`) with its adapted axes set.

    ``adapted`` is the stiffness of :data:`ADAPTED_AXES`, in the order of :data:`ADAPTED_GAINS`.

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> ADAPTED_AXES
    ('x', 'pitch')
    >>> np.asarray(adapted_stiffness(ca.DM.ones(6), ca.DM([7.0, 8.0]))).ravel().tolist()
    [7.0, 1.0, 1.0, 1.0, 8.0, 1.0]
    """
    entries = STIFFNESS_AXES.split(k)
    for j, axis in enumerate(ADAPTED_AXES):
        entries[axis] = adapted[j]
    return STIFFNESS_AXES.vertcat(entries)


def adaptive_stiffness(
    pi: float | np.ndarray | ca.SX,
    k_min: float | np.ndarray | ca.SX,
    k_max: float | np.ndarray | ca.SX,
) -> float | np.ndarray | ca.SX:
    """The variable stiffness (7.6) per adapted axis: ``k_min + (k_max - k_min) pi``.

    Examples
    --------
    >>> import numpy as np
    >>> adaptive_stiffness(0.0, 5.0, 20.0), adaptive_stiffness(1.0, 5.0, 20.0)
    (5.0, 20.0)
    >>> adaptive_stiffness(np.array([0.5, 0.25]), np.array([5.0, 25.0]), np.array([20.0, 100.0]))
    array([12.5 , 43.75])
    """
    return k_min + (k_max - k_min) * pi
