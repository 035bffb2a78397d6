"""Batched closed-loop simulation of aerial sliding with simplified dynamics (Part C section 3.4).

One control period is one CasADi Function, :func:`closed_loop_step`, of the loop state of one
instance:

1. **Gain adaptation.** The action ``a`` (the policy output ``pi(z)`` in (0, 1)^2: normal
   translational gain, pitch gain) is low-pass filtered (section 3.5) and slew-rate limited
   (section 3.6; the limit is a parameter, effectively off in training) and mapped to the
   stiffness by (7.6).
2. **Impedance control** (7.8) (:func:`omnispin.symbolic.impedance.impedance_wrench`) on the
   reference of the sliding task: the tip a penetration ``delta`` behind the mapped (flat)
   surface (7.10), the pole normal to it.
3. **Actuators**: the wrench command saturated per body axis and delayed by a whole number of
   control periods (a delay line in the state): one process for all eighteen actuators.
4. **Plant**: ``substeps`` classical Runge-Kutta steps of the Omav's rigid body
   (:func:`omnispin.symbolic.omav.rigid_body`, (7.1)) with the contact wrench of
   :func:`omnispin.symbolic.contact.contact_wrench` as its disturbance input ``w_dist``.
5. **Sensing**: the force-torque sensor (contact force plus noise) and the gyro (plus noise)
   feed the first-order input filters of the policy's measurements.

The step Function is mapped over the batch (``Function.map``), exported to C and compiled
once (:func:`omnispin.solvers.codegen.compile_function`); :class:`SlidingBatch` drives it.
Noise is drawn per instance from its own seeded generator at reset, so an instance's
trajectory does not depend on the batch it runs in.

Observation ``z`` (section 4.1, :data:`OBSERVATION`): filtered pitch rate, pitch error,
position error along the sliding direction, velocity along it, filtered friction force and
filtered normal force (both from the sensor, in the wall's frame).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache

import casadi as ca
import numpy as np
from omnispin.solvers.codegen import compile_function
from omnispin.solvers.native import NativeFunction
from omnispin.symbolic.contact import (
    CONTACT,
    N_CONTACT,
    N_MAP,
    contact_wrench,
    plane_contact_wrench,
    tangent_plane,
)
from omnispin.symbolic.impedance import (
    ADAPTED_AXES,
    ADAPTED_GAINS,
    IMPEDANCE_MODEL,
    SCHEDULE_PARAMETERS,
    STIFFNESS_AXES,
    filtered_action,
    impedance_wrench,
    low_pass,
    variable_stiffness,
)
from omnispin.symbolic.layout import Layout, grouped_layout
from omnispin.symbolic.omav import N_PARAMETERS, N_STATES, WRENCH, rigid_body
from omnispin.symbolic.omav import PARAMETER as OMAV_PARAMETER
from omnispin.symbolic.omav import STATE as OMAV_STATE
from omnispin.symbolic.rotations import quaternion_to_rotation, vee
from omnispin.toolbox.sliding.params import SlidingParams

__all__ = [
    "ENV",
    "ENV_BLOCKS",
    "FILTERS",
    "LATERAL_AXIS",
    "LOG",
    "NOISE",
    "NORMAL_AXIS",
    "N_OBS",
    "OBSERVATION",
    "PITCH_AXIS",
    "PRIVILEGED",
    "RANDOMISATION_FACTORS",
    "SLIDE_AXIS",
    "STATE",
    "STATE_BLOCKS",
    "WALL_COORDINATES",
    "Rollout",
    "SlidingBatch",
    "Trajectory",
    "closed_loop_step",
    "env_vector",
    "policy_measurements",
    "randomisation_factors",
    "randomised_env",
    "schedule_parameters",
    "tip_reference",
    "unfiltered_measurements",
]

D_MAX = SlidingParams.MAX_DELAY_STEPS

#: World axis of the wall's normal (the wall is the plane ``x = 0``, the vehicle in front).
NORMAL_AXIS = 0
#: World axis along the wall, across the sliding lines.
LATERAL_AXIS = 1
#: Body axis of the pitch (the pole's tilt in the sliding plane).
PITCH_AXIS = 1
#: World axis of the sliding lines.
SLIDE_AXIS = 2
#: The wall coordinates ``(y, z)`` of a point in E, where the surface map is evaluated.
WALL_COORDINATES = slice(1, 3)

_VEHICLE_STATE = tuple(f"x_{i}" for i in range(N_STATES))  # Omav state (p^E, v^E, q, omega)
_DELAY_LINE = tuple(f"delay_{j}_{i}" for j in range(D_MAX) for i in range(WRENCH.size))
_FILTERS = ("pitch_rate_f", "friction_f", "normal_f")
_ACTION_F = ("action_f_0", "action_f_1")
_ACTION_PREV = ("action_prev_0", "action_prev_1")

#: Loop state of one instance.
STATE: tuple[str, ...] = (
    *_VEHICLE_STATE,
    *_DELAY_LINE,  # saturated commands, newest first
    *_FILTERS,  # input filters
    *_ACTION_F,  # filtered (and slew-limited) normalised gains
    *_ACTION_PREV,  # previous raw action, for (7.12)
    "t",
)  # fmt: skip
N_STATE = len(STATE)
#: :data:`STATE` by block: ``x`` (layout :data:`omnispin.symbolic.omav.STATE`), ``delay``,
#: ``filters`` (layout :data:`FILTERS`), ``action_f``, ``action_prev``, ``t``.
STATE_BLOCKS = grouped_layout(
    STATE, x=_VEHICLE_STATE, delay=_DELAY_LINE, filters=_FILTERS, action_f=_ACTION_F,
    action_prev=_ACTION_PREV,
)  # fmt: skip
#: The input filters: pitch rate [rad/s], friction and normal force [N].
FILTERS = Layout.from_names(_FILTERS)

_OMAV = tuple(f"omav_{i}" for i in range(N_PARAMETERS))
_LEVER = ("lever_x", "lever_y", "lever_z")
_LEVER_NOM = ("lever_nom_x", "lever_nom_y", "lever_nom_z")
_SAT_LO = tuple(f"sat_lo_{i}" for i in range(WRENCH.size))
_SAT_HI = tuple(f"sat_hi_{i}" for i in range(WRENCH.size))
_CONTACT = tuple(f"contact_{name}" for name in CONTACT)
_MODEL = ("model_mass", "model_Ixx", "model_Iyy", "model_Izz", "model_gravity")
_GAIN_RANGES = ("k_min_t", "k_min_a", "k_max_t", "k_max_a")
_GAINS = ("k_x", "k_y", "k_z", "k_roll", "k_pitch", "k_yaw")

#: Per-instance parameters of the step (vehicle, actuator, contact, controller, task).
ENV: tuple[str, ...] = (
    *_OMAV,  # true rigid body, layout omnispin.symbolic.omav.PARAMETER
    *_LEVER,  # true r_end - r_com in B
    *_LEVER_NOM,  # the controller's
    *_SAT_LO, *_SAT_HI,
    "delay_steps",
    *_CONTACT,  # layout omnispin.symbolic.contact.CONTACT
    "force_noise", "gyro_noise",
    *_MODEL,  # the controller's, layout omnispin.symbolic.impedance.IMPEDANCE_MODEL
    *_GAIN_RANGES,
    *_GAINS,  # layout omnispin.symbolic.impedance.STIFFNESS_AXES
    "zeta", "delta",
    "alpha_in", "alpha_out", "slew",  # filter gains per step, slew limit per step
    "tip_y0", "tip_z0", "direction", "speed", "approach_distance",
    "t_approach", "t_settle", "t_accel",
    "l_attitude", "l_position", "l_distance", "l_rate", "l_action",
)  # fmt: skip
N_ENV = len(ENV)
#: :data:`ENV` by block: ``omav``, ``lever``, ``lever_nom``, ``sat_lo``, ``sat_hi``,
#: ``contact``, ``model``, ``gains`` and the scalar entries by their names.
ENV_BLOCKS = grouped_layout(
    ENV, omav=_OMAV, lever=_LEVER, lever_nom=_LEVER_NOM, sat_lo=_SAT_LO, sat_hi=_SAT_HI,
    contact=_CONTACT, model=_MODEL, gains=_GAINS,
)  # fmt: skip

#: The policy's six measurements of section 4.1.
OBSERVATION: tuple[str, ...] = (
    "pitch_rate_f",  # filtered pitch rate [rad/s]
    "pitch_error",  # e_R about body y [rad]
    "position_error_slide",  # (p - p_ref) along the sliding direction [m]
    "velocity_slide",  # v along the sliding direction [m/s]
    "friction_f",  # filtered friction force, opposing the slide [N]
    "normal_f",  # filtered normal force [N]
)
N_OBS = len(OBSERVATION)
_OBSERVATION = Layout.from_names(OBSERVATION)

#: Privileged (ground-truth) information for the teacher (section 3.5).
PRIVILEGED: tuple[str, ...] = ("mu", "n_x", "n_y", "n_z", "penetration", "normal_force")
N_PRIV = len(PRIVILEGED)

#: Logged quantities per step.
LOG: tuple[str, ...] = (
    "pitch",  # pitch angle [rad] (tilt of the pole about body y)
    "pitch_error", "pitch_rate",
    "e_slide", "e_lateral", "e_normal",  # position error in the wall frame [m]
    "normal_force", "friction_force",  # true contact forces [N]
    "k_t", "k_a",  # adapted stiffness [1/s^2]
    "reward",  # (7.12)
    "penetration", "omega_norm",
    "tip_x", "tip_y", "tip_z",
    "t",
)  # fmt: skip
N_LOG = len(LOG)
_LOG = grouped_layout(LOG, tip=("tip_x", "tip_y", "tip_z"))

#: Standard-normal samples per instance and step: force-torque sensor (force, torque), gyro.
NOISE = Layout(("force", 3), ("torque", 3), ("gyro", 3))
N_NOISE = NOISE.size

#: The quantities of a loop state shared by the observation, the sensor and the log:
#: pitch angle, attitude and position errors, true contact forces, penetration, contact point.
_EXTRA = Layout(
    "pitch", ("e_r", 3), ("e_p", 3), "normal_force", "friction_force", "penetration", ("p_c", 3)
)


def _unpack(v, layout: tuple[str, ...]) -> dict[str, ca.SX]:
    return {name: v[i] for i, name in enumerate(layout)}


def _min_jerk(u):
    u = ca.fmin(ca.fmax(u, 0.0), 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def tip_reference(t: ca.SX, e: dict[str, ca.SX]) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Tip reference of the sliding task: approach, settle in contact, slide (section 4.1).

    ``e`` holds the task's entries of :data:`ENV` (``approach_distance``, ``delta``,
    ``t_approach``, ``t_settle``, ``t_accel``, ``speed``, ``tip_y0``, ``tip_z0``,
    ``direction``) as symbols or numbers.

    The tip approaches from ``approach_distance`` in front of the nominal wall to ``delta``
    behind it (7.10) with a minimum-jerk profile, waits ``t_settle``, then slides along
    ``direction * e_z`` with a minimum-jerk speed ramp of ``t_accel`` to ``speed``. Returns the
    tip position and its first two time derivatives (by CasADi AD).

    Examples
    --------
    With the reference task: 0.15 m in front of the wall at the start, 7 cm behind it at the
    end of the 2 s approach, sliding up at 0.2 m/s once the ramp is over:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> task = dict(zip(ENV, env_vector(SlidingParams.reference())))
    >>> t = ca.SX.sym("t")
    >>> tip = ca.Function("tip", [t], list(tip_reference(t, task)))
    >>> [np.asarray(tip(time)[0]).ravel().round(6).tolist() for time in (0.0, 2.0)]
    [[-0.15, 0.0, 1.0], [0.07, 0.0, 1.0]]
    >>> np.asarray(tip(5.0)[1]).ravel().round(6).tolist()  # velocity
    [0.0, 0.0, 0.2]
    """
    x_tip = -e["approach_distance"] + (e["approach_distance"] + e["delta"]) * _min_jerk(
        t / e["t_approach"]
    )
    t1 = e["t_approach"] + e["t_settle"]
    ta = e["t_accel"]
    u = ca.fmin(ca.fmax((t - t1) / ta, 0.0), 1.0)
    ramp = ta * u**4 * (2.5 - 3.0 * u + u**2)  # integral of the min-jerk ramp
    s = e["speed"] * (ramp + ca.fmax(t - t1 - ta, 0.0))
    tip = ca.vertcat(x_tip, e["tip_y0"], e["tip_z0"] + e["direction"] * s)
    d1 = ca.jacobian(tip, t)
    d2 = ca.jacobian(d1, t)
    return tip, d1, d2


def _observation(xs, es, ms):
    """Observation, privileged information and tracking errors of a loop state (SX)."""
    e, b = _unpack(es, ENV), ENV_BLOCKS.split(es)
    x = STATE_BLOCKS.split(xs)["x"]
    t = xs[STATE_BLOCKS["t"]]
    tip_ref, _, _ = tip_reference(t, e)
    p_ref = tip_ref - b["lever_nom"]
    rot = quaternion_to_rotation(x[OMAV_STATE["q"]])
    e_p = x[OMAV_STATE["p"]] - p_ref
    e_r = 0.5 * vee(rot - rot.T)  # the attitude error against R_ref = I
    w_dist, f_perp, f_par, pen, n, mu, p_c = contact_wrench()(x, b["lever"], ms, b["contact"])
    zf = FILTERS.split(STATE_BLOCKS.split(xs)["filters"])
    obs = policy_measurements(zf["pitch_rate_f"], e_r, e_p, x[OMAV_STATE["v"]], zf["friction_f"],
                        zf["normal_f"], e["direction"])  # fmt: skip
    priv = ca.vertcat(mu, n, pen, f_perp)
    pitch = ca.atan2(-rot[2, 0], ca.sqrt(rot[0, 0] ** 2 + rot[1, 0] ** 2))
    extra = _EXTRA.vertcat({
        "pitch": pitch, "e_r": e_r, "e_p": e_p, "normal_force": f_perp,
        "friction_force": ca.norm_2(f_par), "penetration": pen, "p_c": p_c,
    })  # fmt: skip
    return obs, priv, extra, w_dist, rot


def policy_measurements(
    pitch_rate_f: ca.SX, e_r: ca.SX, e_p: ca.SX, v: ca.SX, friction_f: ca.SX, normal_f: ca.SX,
    direction: ca.SX,
) -> ca.SX:
    """The policy's six measurements :data:`OBSERVATION` of section 4.1.

    Parameters
    ----------
    pitch_rate_f
        Filtered pitch rate [rad/s].
    e_r
        Attitude error in B (its pitch entry is used).
    e_p, v
        Position error and velocity in E (their entries along the sliding axis are used).
    friction_f, normal_f
        Filtered friction force (opposing the slide) and normal force [N].
    direction
        The sliding direction along :data:`SLIDE_AXIS`, +1 or -1.

    Examples
    --------
    Sliding down (``direction = -1``) at 0.2 m/s, 1 cm ahead of the reference: the sliding
    entries are positive:

    >>> import numpy as np
    >>> z = policy_measurements(
    ...     0.1, np.array([0.0, 0.02, 0.0]), np.array([0.0, 0.0, -0.01]),
    ...     np.array([0.0, 0.0, -0.2]), 1.5, 4.0, -1.0,
    ... )
    >>> OBSERVATION[2:4], np.asarray(z).ravel().tolist()
    (('position_error_slide', 'velocity_slide'), [0.1, 0.02, 0.01, 0.2, 1.5, 4.0])
    """
    return _OBSERVATION.vertcat({
        "pitch_rate_f": pitch_rate_f,
        "pitch_error": e_r[PITCH_AXIS],
        "position_error_slide": direction * e_p[SLIDE_AXIS],
        "velocity_slide": direction * v[SLIDE_AXIS],
        "friction_f": friction_f,
        "normal_f": normal_f,
    })  # fmt: skip


@cache
def _observe() -> ca.Function:
    """Observation :data:`OBSERVATION` and privileged information of a loop state."""
    xs = ca.SX.sym("X", N_STATE)
    es = ca.SX.sym("P", N_ENV)
    ms = ca.SX.sym("map", N_MAP)
    obs, priv, extra, _, _ = _observation(xs, es, ms)
    return ca.Function(
        "sliding_observe", [xs, es, ms], [obs, priv, extra], ["X", "P", "map"],
        ["z", "priv", "extra"],
    )


@cache
def _sense() -> ca.Function:
    """Force-torque sensor and gyro into the input filters, then observe the new state.

    Input the loop state after the plant update with the old filter values; outputs the
    updated filters and, for the updated state, :func:`_observe`'s outputs.
    """
    xs = ca.SX.sym("X", N_STATE)
    noise = ca.SX.sym("noise", N_NOISE)
    es = ca.SX.sym("P", N_ENV)
    ms = ca.SX.sym("map", N_MAP)
    e, w = _unpack(es, ENV), NOISE.split(noise)
    x = STATE_BLOCKS.split(xs)["x"]
    _, priv, extra, w_dist, rot = _observation(xs, es, ms)
    f_meas = ca.mtimes(rot, w_dist[WRENCH["F"]] + e["force_noise"] * w["force"])
    measured = FILTERS.vertcat({
        "pitch_rate_f": x[OMAV_STATE["omega"]][PITCH_AXIS]
        + e["gyro_noise"] * w["gyro"][PITCH_AXIS],
        "friction_f": -e["direction"] * f_meas[SLIDE_AXIS],
        "normal_f": -f_meas[NORMAL_AXIS],
    })  # fmt: skip
    zf = STATE_BLOCKS.split(xs)["filters"]
    zf_next = low_pass(zf, measured, e["alpha_in"])
    f, ex = FILTERS.split(zf_next), _EXTRA.split(extra)
    obs = policy_measurements(f["pitch_rate_f"], ex["e_r"], ex["e_p"], x[OMAV_STATE["v"]],
                        f["friction_f"], f["normal_f"], e["direction"])  # fmt: skip
    return ca.Function("sliding_sense", [xs, noise, es, ms], [zf_next, obs, priv, extra])


@cache
def _substep() -> ca.Function:
    """One RK4 step of the rigid body (7.1) with the contact wrench as ``w_dist``.

    The surface's tangent plane at the tip is evaluated once at the start of the step
    (:func:`omnispin.symbolic.contact.plane_contact_wrench`).
    """
    x = ca.SX.sym("x", N_STATES)
    w = ca.SX.sym("W", WRENCH.size)
    p = ca.SX.sym("p", N_PARAMETERS)
    lever = ca.SX.sym("r", 3)
    m = ca.SX.sym("map", N_MAP)
    c = ca.SX.sym("c", N_CONTACT)
    h = ca.SX.sym("h")
    body = rigid_body()
    wrench = plane_contact_wrench()
    p_c = x[OMAV_STATE["p"]] + ca.mtimes(quaternion_to_rotation(x[OMAV_STATE["q"]]), lever)
    plane = tangent_plane()(p_c[WALL_COORDINATES], m)

    def f(xx):
        return body(xx, w, wrench(xx, lever, plane, c), p)

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    xn = OMAV_STATE.split(x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4))
    xn["q"] = xn["q"] / ca.norm_2(xn["q"])
    return ca.Function("sliding_substep", [x, w, p, lever, m, c, h], [OMAV_STATE.vertcat(xn)])


@cache
def _control() -> ca.Function:
    """Gain adaptation, impedance control and the actuator model of one control period."""
    xs = ca.SX.sym("X", N_STATE)
    a = ca.SX.sym("a", ADAPTED_GAINS.size)
    noise = ca.SX.sym("noise", N_NOISE)
    es = ca.SX.sym("P", N_ENV)
    e, b, st = _unpack(es, ENV), ENV_BLOCKS.split(es), STATE_BLOCKS.split(xs)
    x = st["x"]
    a_f_next = filtered_action(a, st["action_f"], e["alpha_out"], e["slew"])  # section 3.6
    k = variable_stiffness(b["gains"], a_f_next, ca.vertcat(e["k_min_t"], e["k_min_a"]),
                           ca.vertcat(e["k_max_t"], e["k_max_a"]))  # (7.6); fmt: skip
    tip_ref, tip_v, tip_a = tip_reference(st["t"], e)
    x_meas = OMAV_STATE.split(x)
    x_meas["omega"] = x_meas["omega"] + e["gyro_noise"] * NOISE.split(noise)["gyro"]
    w_cmd, _, _ = impedance_wrench()(
        OMAV_STATE.vertcat(x_meas), tip_ref - b["lever_nom"], tip_v, tip_a, ca.DM.eye(3), k,
        e["zeta"], b["model"],
    )  # fmt: skip
    w_sat = ca.fmin(ca.fmax(w_cmd, b["sat_lo"]), b["sat_hi"])
    line = ca.vertcat(w_sat, st["delay"][: WRENCH.size * (D_MAX - 1)])
    applied = ca.SX.zeros(WRENCH.size)
    for j in range(D_MAX):
        applied += (ca.if_else(e["delay_steps"] == j, 1.0, 0.0)
                    * line[WRENCH.size * j : WRENCH.size * (j + 1)])  # fmt: skip
    adapted = STIFFNESS_AXES.split(k)
    k_t, k_a = (adapted[axis] for axis in ADAPTED_AXES)
    return ca.Function(
        "sliding_control", [xs, a, noise, es], [line, applied, a_f_next, k_t, k_a]
    )


def _step_expression(xs, a, noise, es, ms, n_sub: int, dt: float):
    """The closed-loop update of one control period (MX, calling the SX pieces)."""
    line, applied, a_f_next, k_t, k_a = _control()(xs, a, noise, es)
    st, b = STATE_BLOCKS.split(xs), ENV_BLOCKS.split(es)
    x = st["x"]
    sub = _substep()
    for _ in range(n_sub):
        x = sub(x, applied, b["omav"], b["lever"], ms, b["contact"], dt / n_sub)
    t_next = st["t"] + dt
    partial = STATE_BLOCKS.vertcat({
        "x": x, "delay": line, "filters": st["filters"], "action_f": a_f_next,
        "action_prev": a, "t": t_next,
    })  # fmt: skip
    zf_next, z, priv, extra = _sense()(partial, noise, es, ms)
    parts = STATE_BLOCKS.split(partial)
    parts["filters"] = zf_next
    x_next = STATE_BLOCKS.vertcat(parts)
    # reward (7.12) at the new state, with the tangential position error and d = -pen
    e, ex = _unpack(es, ENV), _EXTRA.split(extra)
    e_r, e_p_wall, pen = ex["e_r"], ex["e_p"], ex["penetration"]
    e_tan = ca.vertcat(e_p_wall[LATERAL_AXIS], e_p_wall[SLIDE_AXIS])
    omega = STATE_BLOCKS.split(x_next)["x"][OMAV_STATE["omega"]]
    a_prev = st["action_prev"]
    da = a / ca.norm_2(a + 1e-9) - a_prev / ca.norm_2(a_prev + 1e-9)
    reward = -(
        e["l_attitude"] * ca.sumsqr(e_r)
        + e["l_position"] * ca.sumsqr(e_tan)
        + e["l_distance"] * pen**2
        + e["l_rate"] * ca.sumsqr(omega)
        + e["l_action"] * ca.sumsqr(da)
    )
    log = _LOG.vertcat({
        "pitch": ex["pitch"], "pitch_error": e_r[PITCH_AXIS], "pitch_rate": omega[PITCH_AXIS],
        "e_slide": e_p_wall[SLIDE_AXIS] * e["direction"], "e_lateral": e_p_wall[LATERAL_AXIS],
        "e_normal": e_p_wall[NORMAL_AXIS], "normal_force": ex["normal_force"],
        "friction_force": ex["friction_force"], "k_t": k_t, "k_a": k_a, "reward": reward,
        "penetration": pen, "omega_norm": ca.norm_2(omega), "tip": ex["p_c"], "t": t_next,
    })  # fmt: skip
    return x_next, z, priv, log


def closed_loop_step(params: SlidingParams, policy: ca.Function | None = None) -> ca.Function:
    """One control period of one instance (the block-shaped step of the sliding loop).

    Without ``policy``: inputs ``(X, a, noise, P, map)`` with the action ``a`` (2) from outside
    (a Python policy, the gymnasium environment, a constant baseline). With a policy Function
    ``pi(z) -> a`` the action is computed inside from the observation of ``X``:
    inputs ``(X, noise, P, map)``. Outputs ``(X_next, z, priv, log)``: the next loop state
    (:data:`STATE`), the observation of the next state (:data:`OBSERVATION`), the privileged
    information (:data:`PRIVILEGED`) and the logged quantities (:data:`LOG`).

    Examples
    --------
    Building the Function compiles nothing (:class:`SlidingBatch` compiles its map). Its
    first control period from :func:`initial_state`, without noise, in hover at the start of
    the approach: the tip 0.15 m in front of the wall, no contact force, the mid-range gains
    (7.6) of the action ``(0.5, 0.5)``, one period of 5 ms later:

    >>> import numpy as np
    >>> from omnispin.symbolic.contact import flat_map
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> sliding = SlidingParams.reference()
    >>> step = closed_loop_step(sliding)
    >>> step.name_in(), step.name_out()
    (['X', 'a', 'noise', 'P', 'map'], ['X_next', 'z', 'priv', 'log'])
    >>> env = env_vector(sliding)
    >>> x0 = initial_state(sliding, env, np.full(2, 0.5))
    >>> x1, z, priv, log = step(x0, [0.5, 0.5], np.zeros(NOISE.size), env, flat_map(0.3))
    >>> log = dict(zip(LOG, np.asarray(log).ravel().round(6).tolist()))
    >>> [log[name] for name in ("tip_x", "penetration", "normal_force", "k_t", "k_a", "t")]
    [-0.15, -0.15, 0.0, 12.5, 62.5, 0.005]
    """
    n_sub = int(params.substeps)
    dt = float(params.control_period)
    xs = ca.MX.sym("X", N_STATE)
    noise = ca.MX.sym("noise", N_NOISE)
    es = ca.MX.sym("P", N_ENV)
    ms = ca.MX.sym("map", N_MAP)
    if policy is None:
        a = ca.MX.sym("a", 2)
        inputs, names = [xs, a, noise, es, ms], ["X", "a", "noise", "P", "map"]
    else:
        z0 = _observe()(xs, es, ms)[0]
        a = policy(z0)
        inputs, names = [xs, noise, es, ms], ["X", "noise", "P", "map"]
    outputs = _step_expression(xs, a, noise, es, ms, n_sub, dt)
    name = "sliding_step" if policy is None else f"sliding_step_{policy.name()}"
    return ca.Function(name, inputs, list(outputs), names, ["X_next", "z", "priv", "log"])


@dataclass(frozen=True)
class Trajectory:
    """A straight sliding line on the wall: start of the tip and direction along ``e_z``.

    Examples
    --------
    A line 0.2 m off the centre sliding down from 4 m: the tip reaches 7 cm behind the wall
    at the end of the approach there, and slides at 0.2 m/s downwards:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> down = Trajectory(tip_y0=0.2, tip_z0=4.0, direction=-1.0)
    >>> task = dict(zip(ENV, env_vector(SlidingParams.reference(), down)))
    >>> t = ca.SX.sym("t")
    >>> tip = ca.Function("tip", [t], list(tip_reference(t, task)))
    >>> np.asarray(tip(2.0)[0]).ravel().round(6).tolist()  # position at the end of the approach
    [0.07, 0.2, 4.0]
    >>> np.asarray(tip(5.0)[1]).ravel().round(6).tolist()  # velocity
    [0.0, 0.0, -0.2]
    >>> Trajectory() == Trajectory(tip_y0=0.0, tip_z0=1.0, direction=1.0)
    True
    """

    tip_y0: float = 0.0  #: lateral position of the line [m]
    tip_z0: float = 1.0  #: height where sliding starts [m]
    direction: float = 1.0  #: +1 slides up, -1 down


def env_vector(
    params: SlidingParams, trajectory: Trajectory = Trajectory(), training: bool = True
) -> np.ndarray:
    """The nominal (not randomised) parameter vector :data:`ENV` of one instance.

    ``training=False`` applies the deployment slew-rate limit of section 3.6.

    Examples
    --------
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> sliding = SlidingParams.reference()
    >>> env = env_vector(sliding)
    >>> env.shape == (len(ENV),), float(dict(zip(ENV, env))["slew"])  # no limit in training
    (True, 1000000000.0)
    >>> down = dict(zip(ENV, env_vector(sliding, Trajectory(direction=-1.0), training=False)))
    >>> float(down["direction"]), round(float(down["slew"]), 6)  # the limit per 5 ms period
    (-1.0, 0.01)
    """
    sp = params
    dt = sp.control_period
    omav = sp.omav()
    lever = sp.lever
    g_tip = 1.0 / sp.mass + float(lever @ lever) / float(min(sp.inertia[1, 1], sp.inertia[2, 2]))
    lo = np.r_[-sp.force_limit[0:2], sp.force_z_min, -sp.torque_limit]
    hi = np.r_[sp.force_limit, sp.torque_limit]
    alpha_in = dt / (sp.input_time_constant + dt)
    alpha_out = dt / (sp.output_time_constant + dt)
    contact = {
        "stiffness": sp.contact_stiffness, "damping": sp.contact_damping,
        "v_eps_min": sp.stick_speed, "inverse_mass_tip": g_tip, "dt": dt / sp.substeps,
        "beta": sp.stick_safety,
    }  # fmt: skip
    return ENV_BLOCKS.pack(
        omav=omav.vector(), lever=lever, lever_nom=lever, sat_lo=lo, sat_hi=hi,
        delay_steps=sp.delay_steps, contact=[contact[name] for name in CONTACT],
        force_noise=sp.force_noise, gyro_noise=sp.gyro_noise,
        model=IMPEDANCE_MODEL.pack(mass=sp.mass, inertia=np.diag(sp.inertia),
                                   gravity=omav.gravity),
        k_min_t=sp.translational_gain_range[0], k_max_t=sp.translational_gain_range[1],
        k_min_a=sp.angular_gain_range[0], k_max_a=sp.angular_gain_range[1],
        gains=np.r_[sp.translational_gains, sp.angular_gains],
        zeta=sp.damping_ratio, delta=sp.penetration, alpha_in=alpha_in, alpha_out=alpha_out,
        slew=1e9 if training else sp.slew_rate * dt,
        tip_y0=trajectory.tip_y0, tip_z0=trajectory.tip_z0, direction=trajectory.direction,
        speed=sp.slide_speed, approach_distance=sp.approach_distance,
        t_approach=sp.approach_time, t_settle=sp.settle_time, t_accel=sp.accel_time,
        l_attitude=sp.weight_attitude, l_position=sp.weight_position,
        l_distance=sp.weight_distance, l_rate=sp.weight_rate, l_action=sp.weight_action,
    )  # fmt: skip


def schedule_parameters(
    params: SlidingParams, training: bool = False, dt: float | None = None
) -> np.ndarray:
    """The parameters of the deployed gain schedule (:data:`SCHEDULE_PARAMETERS`) of a vehicle.

    The values the simulator flies (:func:`env_vector`): the filters' gains and the slew limit
    per control period (``training=False``: the deployment limit of section 3.6), the
    stiffness ranges of (7.6) and ``zeta`` of (7.7); the generated flight code
    (:mod:`omnispin.solvers.sliding_codegen`) takes them. ``dt``: another control period [s]
    than the parameters' (the Omav loop's), for which the filters' gains ``dt / (tau + dt)``
    and the slew limit per period are recomputed.

    Examples
    --------
    At half the control period, the slew limit per period halves:

    >>> from omnispin.symbolic.impedance import SCHEDULE_PARAMETERS
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> sliding = SlidingParams.reference()
    >>> deployed = SCHEDULE_PARAMETERS.split(schedule_parameters(sliding))
    >>> deployed["k_min"].tolist(), deployed["k_max"].tolist(), deployed["slew"].round(6).tolist()
    ([5.0, 25.0], [20.0, 100.0], [0.01])
    >>> faster = SCHEDULE_PARAMETERS.split(schedule_parameters(sliding, dt=0.0025))
    >>> faster["slew"].round(6).tolist()
    [0.005]
    """
    e = dict(zip(ENV, env_vector(params, training=training), strict=True))
    alpha_in, alpha_out, slew = e["alpha_in"], e["alpha_out"], e["slew"]
    if dt is not None:
        alpha_in = dt / (params.input_time_constant + dt)
        alpha_out = dt / (params.output_time_constant + dt)
        slew = slew / params.control_period * dt
    return SCHEDULE_PARAMETERS.pack(
        alpha_in=alpha_in, alpha_out=alpha_out, slew=slew,
        k_min=[e["k_min_t"], e["k_min_a"]], k_max=[e["k_max_t"], e["k_max_a"]], zeta=e["zeta"],
    )  # fmt: skip


def unfiltered_measurements(z: np.ndarray, alpha_in: float) -> np.ndarray:
    """The measurements before the input filters, from a rollout's observations.

    Inverts the filter :func:`~omnispin.symbolic.impedance.low_pass` on the filtered channels
    of ``z`` (steps, ..., :data:`OBSERVATION`) from its initial state, zero (the simulator's):
    ``u_k = y_(k-1) + (y_k - y_(k-1)) / alpha_in``; the other channels are as observed. The
    result, in the order of :data:`~omnispin.symbolic.impedance.SCHEDULE_MEASUREMENT`, is what
    a flight computer's gain schedule would be given along the same flight.

    Examples
    --------
    Fifty random measurements through the reference input filters (``alpha_in = 5 / 55``)
    from zero, as the simulator filters them: the inversion gives them back:

    >>> import numpy as np
    >>> from omnispin.symbolic.impedance import SCHEDULE_PARAMETERS, low_pass
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> schedule = SCHEDULE_PARAMETERS.split(schedule_parameters(SlidingParams.reference()))
    >>> alpha_in = float(schedule["alpha_in"][0])
    >>> raw = np.random.default_rng(0).normal(size=(50, N_OBS))
    >>> z, y = raw.copy(), np.zeros(FILTERS.size)
    >>> filtered = [OBSERVATION.index(name) for name in FILTERS.names]
    >>> for k in range(50):
    ...     y = low_pass(y, raw[k, filtered], alpha_in)
    ...     z[k, filtered] = y
    >>> round(alpha_in, 6), bool(np.allclose(unfiltered_measurements(z, alpha_in), raw))
    (0.090909, True)
    """
    z = np.asarray(z, dtype=float)
    raw = z.copy()
    for name in FILTERS.names:
        i = OBSERVATION.index(name)
        y = z[..., i]
        previous = np.concatenate([np.zeros_like(y[:1]), y[:-1]], axis=0)
        raw[..., i] = previous + (y - previous) / alpha_in
    return raw


def randomised_env(
    params: SlidingParams, rng: np.random.Generator, trajectory: Trajectory = Trajectory(),
    training: bool = True,
) -> np.ndarray:
    """An :func:`env_vector` with domain randomisation (section 4.1).

    The true vehicle (mass, inertia, lever), the actuators (saturation, delay), the contact
    stiffness and the sensor noise are perturbed uniformly within the ``[randomisation]``
    half-widths; the controller keeps the nominal model.

    Examples
    --------
    Twenty draws: the true mass stays within its half-width, the controller's model and the
    task are the nominal ones:

    >>> import numpy as np
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> sliding = SlidingParams.reference()
    >>> nominal = env_vector(sliding)
    >>> envs = np.column_stack([randomised_env(sliding, np.random.default_rng(s))
    ...                         for s in range(20)])
    >>> mass = np.array(randomisation_factors(sliding, envs)["mass"])
    >>> bool(np.all(np.abs(mass - 1.0) <= sliding.random_mass)), bool(np.ptp(mass) > 0)
    (True, True)
    >>> kept = np.r_[ENV_BLOCKS["model"], ENV_BLOCKS["lever_nom"], ENV.index("speed")]
    >>> bool(np.all(envs[kept] == nominal[kept, None]))
    True
    """
    sp = params
    v = env_vector(sp, trajectory, training)
    b = ENV_BLOCKS.split(v)  # views into v

    def factor(half: float) -> float:
        return float(rng.uniform(1.0 - half, 1.0 + half))

    b["omav"][OMAV_PARAMETER["mass"]] *= factor(sp.random_mass)
    for name in ("I_xx", "I_yy", "I_zz"):
        b["omav"][OMAV_PARAMETER[name]] *= factor(sp.random_inertia)
    for axis in range(3):
        b["lever"][axis] += rng.uniform(-sp.random_lever, sp.random_lever)
    s = factor(sp.random_saturation)
    for j in range(WRENCH.size):
        b["sat_lo"][j] *= s
        b["sat_hi"][j] *= s
    spread = int(sp.random_delay_steps)
    b["delay_steps"][:] = sp.delay_steps + int(rng.integers(-spread, spread + 1))
    b["contact"][CONTACT.index("stiffness")] *= factor(sp.random_stiffness)
    noise = factor(sp.random_noise)
    b["force_noise"] *= noise
    b["gyro_noise"] *= noise
    return v


#: The perturbations of :func:`randomised_env`, as :func:`randomisation_factors` reports them.
RANDOMISATION_FACTORS = ("mass", "I_xx", "I_yy", "I_zz", "lever_x", "lever_y", "lever_z",
                         "saturation", "delay_steps", "contact_stiffness", "noise")  # fmt: skip


def randomisation_factors(params: SlidingParams, envs: np.ndarray) -> dict[str, list[float]]:
    """What :func:`randomised_env` drew for each column of ``envs``, per instance.

    Relative factors against the nominal :func:`env_vector` (mass, inertias, saturation,
    contact stiffness, noise), the lever's offsets [m] and the delay [control periods];
    keys :data:`RANDOMISATION_FACTORS`. (The trajectory and the deployment slew limit, the
    rest of an instance's vector, are not randomised.)

    Examples
    --------
    The nominal vector has no perturbation; twenty randomised ones stay within the
    half-widths (the delay within one period of the nominal six):

    >>> import numpy as np
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> sliding = SlidingParams.reference()
    >>> nominal = randomisation_factors(sliding, env_vector(sliding)[:, None])
    >>> nominal["mass"], nominal["lever_x"], nominal["noise"], nominal["delay_steps"]
    ([1.0], [0.0], [1.0], [6.0])
    >>> envs = np.column_stack([randomised_env(sliding, np.random.default_rng(s))
    ...                         for s in range(20)])
    >>> drawn = randomisation_factors(sliding, envs)
    >>> tuple(drawn) == RANDOMISATION_FACTORS, len(drawn["mass"])
    (True, 20)
    >>> bool(np.all(np.abs(np.array(drawn["saturation"]) - 1) <= sliding.random_saturation))
    True
    >>> sorted(set(drawn["delay_steps"]))
    [5.0, 6.0, 7.0]
    """
    nominal = ENV_BLOCKS.split(env_vector(params))
    columns = [ENV_BLOCKS.split(np.asarray(envs, dtype=float)[:, j])
               for j in range(np.shape(envs)[1])]  # fmt: skip

    def ratio(b: dict, block: str, i: int | slice) -> float:
        return float(np.ravel(b[block][i])[0] / np.ravel(nominal[block][i])[0])

    out: dict[str, list[float]] = {name: [] for name in RANDOMISATION_FACTORS}
    for b in columns:
        for name in ("mass", "I_xx", "I_yy", "I_zz"):
            out[name].append(ratio(b, "omav", OMAV_PARAMETER[name]))
        for axis, name in enumerate(("lever_x", "lever_y", "lever_z")):
            out[name].append(float(b["lever"][axis] - nominal["lever"][axis]))
        out["saturation"].append(ratio(b, "sat_hi", 0))
        out["delay_steps"].append(float(b["delay_steps"][0]))
        out["contact_stiffness"].append(ratio(b, "contact", CONTACT.index("stiffness")))
        out["noise"].append(ratio(b, "force_noise", 0))
    return out


def initial_state(params: SlidingParams, env: np.ndarray, action: np.ndarray) -> np.ndarray:
    """Hover at the start of the approach with the delay line full of the hover wrench."""
    e, b = dict(zip(ENV, env, strict=True)), ENV_BLOCKS.split(env)
    model = IMPEDANCE_MODEL.split(b["model"])
    tip = np.array([-e["approach_distance"], e["tip_y0"], e["tip_z0"]])
    vehicle = OMAV_STATE.pack(p=tip - b["lever_nom"], v=np.zeros(3), q=[1.0, 0.0, 0.0, 0.0],
                              omega=np.zeros(3))  # fmt: skip
    hover = WRENCH.pack(F=[0.0, 0.0, float(model["mass"][0] * model["gravity"][0])],
                        M=np.zeros(3))  # fmt: skip
    return STATE_BLOCKS.pack(
        x=vehicle, delay=np.tile(hover, D_MAX), filters=np.zeros(FILTERS.size), action_f=action,
        action_prev=action, t=0.0,
    )


_COMPILED: dict[tuple, ca.Function] = {}


def compiled_step(
    params: SlidingParams, n: int, policy: ca.Function | None = None
) -> ca.Function:
    """:func:`closed_loop_step` mapped over ``n`` instances, compiled to C (cached)."""
    tag = None if policy is None else hashlib.sha256(policy.serialize().encode()).hexdigest()
    key = (float(params.control_period), int(params.substeps), n, tag)
    if key not in _COMPILED:
        step = closed_loop_step(params, policy)
        _COMPILED[key] = compile_function(step.map(n), f"{step.name()}_{n}")
    return _COMPILED[key]


@dataclass
class Rollout:
    """Recorded trajectories of a batch: arrays of shape (steps, instances, ...).

    Examples
    --------
    :meth:`SlidingBatch.rollout` returns it (from the compiled step, not run here). A record
    of three steps of two instances, read by name:

    >>> import numpy as np
    >>> steps, n = 3, 2
    >>> log = np.zeros((steps, n, len(LOG)))
    >>> log[:, :, LOG.index("t")] = 0.005 * np.arange(1, steps + 1)[:, None]
    >>> rollout = Rollout(z=np.zeros((steps, n, N_OBS)), priv=np.zeros((steps, n, N_PRIV)),
    ...                   action=np.full((steps, n, 2), 0.5), log=log, alive=np.ones(n, bool))
    >>> rollout.series("t").shape, rollout.series("t")[:, 0].tolist()
    ((3, 2), [0.005, 0.01, 0.015])
    """

    z: np.ndarray  #: observations (before each action)
    priv: np.ndarray  #: privileged information (before each action)
    action: np.ndarray  #: actions applied
    log: np.ndarray  #: logged quantities (:data:`LOG`) after each step
    alive: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def series(self, name: str) -> np.ndarray:
        """One logged quantity, shape (steps, instances)."""
        return self.log[:, :, LOG.index(name)]


class SlidingBatch:
    """A batch of sliding instances stepped together by one compiled Function.

    Parameters
    ----------
    params
        Sliding parameters (the control period and substeps fix the compiled step).
    n
        Number of instances.
    """

    def __init__(self, params: SlidingParams, n: int) -> None:
        self.params = params
        self.n = n
        compiled = compiled_step(params, n)
        self.step_function = NativeFunction(compiled, compiled.library)
        self._observe = _observe().map(n)  # built once: observe() runs every step of a gym
        self.X = np.zeros((N_STATE, n))
        self.P = np.zeros((N_ENV, n))
        self.M = np.zeros((N_MAP, n))
        self.k = np.zeros(n, dtype=int)
        self._noise = np.zeros((1, N_NOISE, n))

    def reset(
        self,
        envs: np.ndarray,
        maps: np.ndarray,
        seeds: np.ndarray,
        steps: int,
        initial_action: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Start every instance; return the first observation and privileged information.

        ``envs`` (``N_ENV`` x n) and ``maps`` (``N_MAP`` x n) are per-instance vectors,
        ``seeds`` one noise seed per instance, ``steps`` the number of steps to draw noise
        for, ``initial_action`` (2 x n or 2) the initial filtered gains (default 0.5).
        """
        envs = np.asarray(envs, dtype=float).reshape(N_ENV, self.n)
        maps = np.asarray(maps, dtype=float).reshape(N_MAP, self.n)
        a0 = np.full((2, self.n), 0.5)
        if initial_action is not None:
            a0[:] = np.asarray(initial_action, dtype=float).reshape(2, -1)
        self.P, self.M = envs.copy(), maps.copy()
        self.X = np.column_stack(
            [initial_state(self.params, envs[:, j], a0[:, j]) for j in range(self.n)]
        )
        self._noise = np.stack(
            [np.random.default_rng(int(s)).standard_normal((steps, N_NOISE)) for s in seeds],
            axis=2,
        )
        self.k = np.zeros(self.n, dtype=int)
        z, priv, _ = self._observe(self.X, self.P, self.M)
        return np.asarray(z), np.asarray(priv)

    def reset_instances(
        self, which: np.ndarray, envs: np.ndarray, maps: np.ndarray, seeds: np.ndarray,
        initial_action: np.ndarray | None = None,
    ) -> None:
        """Restart the instances ``which`` (indices) with new vectors and noise seeds."""
        which = np.asarray(which, dtype=int)
        steps = self._noise.shape[0]
        for col, j in enumerate(which):
            a0 = np.full(2, 0.5) if initial_action is None else np.asarray(initial_action)
            self.P[:, j] = envs[:, col]
            self.M[:, j] = maps[:, col]
            self.X[:, j] = initial_state(self.params, envs[:, col], a0)
            self._noise[:, :, j] = np.random.default_rng(int(seeds[col])).standard_normal(
                (steps, N_NOISE)
            )
            self.k[j] = 0

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """Observation and privileged information of the current states."""
        z, priv, _ = self._observe(self.X, self.P, self.M)
        return np.asarray(z), np.asarray(priv)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance every instance by one control period with ``action`` (2 x n)."""
        noise = self._noise[np.minimum(self.k, self._noise.shape[0] - 1), :, np.arange(self.n)].T
        self.X, z, priv, log = self.step_function(self.X, action, noise, self.P, self.M)
        self.k += 1
        return z, priv, log

    def rollout(
        self,
        envs: np.ndarray,
        maps: np.ndarray,
        seeds: np.ndarray,
        steps: int,
        policy: Callable[[np.ndarray, np.ndarray], np.ndarray],
        initial_action: np.ndarray | None = None,
    ) -> Rollout:
        """Run ``steps`` control periods with ``policy(z, priv) -> action`` (2 x n)."""
        z, priv = self.reset(envs, maps, seeds, steps, initial_action)
        zs = np.zeros((steps, N_OBS, self.n))
        ps = np.zeros((steps, N_PRIV, self.n))
        acts = np.zeros((steps, 2, self.n))
        logs = np.zeros((steps, N_LOG, self.n))
        for k in range(steps):
            a = np.asarray(policy(z, priv), dtype=float).reshape(2, self.n)
            zs[k], ps[k], acts[k] = z, priv, a
            z, priv, logs[k] = self.step(a)
        logs = np.transpose(logs, (0, 2, 1))
        alive = np.all(np.isfinite(logs), axis=(0, 2)) & (
            np.nanmax(np.abs(logs[:, :, LOG.index("pitch")]), axis=0) < np.radians(60.0)
        )
        return Rollout(
            np.transpose(zs, (0, 2, 1)), np.transpose(ps, (0, 2, 1)),
            np.transpose(acts, (0, 2, 1)), logs, alive,
        )
