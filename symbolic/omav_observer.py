"""Kalman-filter wrench observer of the Omav, and an external wrench to test it on (wind gusts).

The thesis closes with it as future work ("Large scale computationally efficient model
learning with uncertainty"): "A Kalman filter disturbance observer can be designed where it
incorporates the learned model into the process model with predictive variance as process
noise. In addition, the external force disturbance can be modeled as a random walk process.
In this way, one can thus distinguish between internal model error (induced by the actuator)
and external model error (wind gust)."

:func:`wrench_observer` is that filter as a compensator block of the Omav's loop
(:mod:`omnispin.toolbox.loop`): it estimates the external wrench and subtracts it from the
desired wrench before an optional inner compensator (the GP compensation (5.15)-(5.18)). Its
filter state is ``z = (v^E, omega_BE^B, d_F^E, d_M^B)``: the velocity and body rates of
(5.1), the external force in E and the external torque in B, each a random walk. Over one
control period ``dt``, with the wrench command ``W`` sent at the previous call and the learned
mismatch ``g(W)`` of (5.10) (the GP posterior mean (5.12) on the components it models, zero
without a model), the process model is (5.1) with an explicit Euler step::

    v^+     = v + dt (R (F + g_F(W)) / m - ||g|| e_z + d_F / m)
    omega^+ = omega + dt I^-1 (M + g_M(W) - omega x I omega + d_M)
    d^+     = d

where ``(F, M)`` is the mean over the period of the actuators' wrench, the command ``W``
through a first-order lag of time constant ``tau`` (the thesis's nominal actuation is static,
``tau = 0``, the command itself; the lag is a parameter, because a disturbance observer that
ignores the actuators' lag closes a loop through them that a fast controller can drive
unstable), with process noise ``Q = dt diag(q_v, q_omega, q_F, q_M) + dt^2 G diag(sigma^2(W)) G^T``,
the GP's predictive variance (5.13) entering through ``G`` (``R / m`` for forces, ``I^-1``
for torques). The measurement is the state estimator's velocity and body rates,
``y = (v_hat, omega_hat) + noise`` with variances ``(r_v, r_omega)``. Prediction and update
are the extended Kalman filter's, with the Jacobian of the prediction by CasADi's AD (the
gyroscopic term is the only nonlinearity in ``z``).
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np
from omnispin.symbolic.block import all_finite
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.omav import N_PARAMETERS, N_STATES, STATE, WRENCH, Params
from omnispin.symbolic.omav_loop import ESTIMATE
from omnispin.symbolic.rotations import quaternion_to_rotation

__all__ = [
    "FILTER_STATE",
    "OBSERVER_PARAMETERS",
    "OBSERVER_STATE",
    "gust_disturbance",
    "wrench_observer",
]

#: The observer's filter state: velocity in E, body rates, external force in E, external
#: torque in B.
FILTER_STATE = Layout(("v", 3), ("omega", 3), ("d_F", 3), ("d_M", 3))
_NZ = FILTER_STATE.size
#: State of :func:`wrench_observer` (before the inner compensator's, which follows it): the
#: filter's mean and covariance (column-major), the wrench command of the previous call, the
#: actuators' wrench at the start of that call's period (the first-order lag's state) and
#: whether the filter has started (0 until the first call; 0 again after a non-finite result).
OBSERVER_STATE = Layout(("z", _NZ), ("P", _NZ * _NZ), ("W_prev", 6), ("W_lag", 6), "started")
#: Parameters of :func:`wrench_observer` (before the inner compensator's): the vehicle, the
#: control period, the process-noise densities ``q`` [unit^2/s], the measurement variances
#: ``r``, the initial variances of the external wrench, whether it is rejected (1) or only
#: estimated (0), and the time constant [s] of the actuators' first-order lag (0: none).
OBSERVER_PARAMETERS = Layout(
    ("vehicle", N_PARAMETERS), "dt", "q_velocity", "q_rate", "q_force", "q_torque",
    "r_velocity", "r_rate", "p_force", "p_torque", "reject", "actuator_time_constant",
)  # fmt: skip


def _mismatch(gp_mean: ca.Function | None, gp_variance: ca.Function | None,
              output_index: tuple[int, ...], wrench: ca.MX) -> tuple[ca.MX, ca.MX]:
    """The learned mismatch ``g(W)`` (5.12) and its variance (5.13) as 6-vectors."""
    mean, variance = ca.MX.zeros(6), ca.MX.zeros(6)
    if gp_mean is None:
        return mean, variance
    mu, var = gp_mean(wrench), gp_variance(wrench)
    for k, index in enumerate(output_index):
        mean[index] = mu[k]
        variance[index] = var[k]
    return mean, variance


def wrench_observer(
    gp_mean: ca.Function | None = None,
    gp_variance: ca.Function | None = None,
    output_index: tuple[int, ...] = (),
    inner: ca.Function | None = None,
) -> ca.Function:
    """The wrench observer as a compensator block of the Omav's loop.

    ``(W_des, estimate, t, state, params) -> (W_cmd, state_next)``.

    Each call predicts the filter over the last control period with the command it sent then,
    corrects it with the estimate's velocity and rates, and sends
    ``W_cmd = inner(W_des - reject * (R^T d_F, d_M))`` (``R`` the estimate's attitude, so the
    external force is cancelled in B where the wrench acts). On its first call the filter
    starts at the estimate with zero external wrench and covariance
    ``diag(r_v, r_omega, p_F, p_M)``; a non-finite input or filter result restarts it there
    (``started = 0``) and nothing is rejected in that period.

    Parameters
    ----------
    gp_mean, gp_variance
        The learned mismatch (5.10): the posterior mean (5.12) and variance (5.13) of the GP
        (:func:`omnispin.symbolic.gp.posterior_mean`, :func:`~omnispin.symbolic.gp.
        posterior_variance`), ``xi[6] -> (n_out,)``; ``None`` for an observer without a
        model, whose external wrench then lumps the actuation mismatch in.
    output_index
        The wrench component each GP output models (``GPModel.output_index``).
    inner
        A compensator block Function ``(W_des, estimate, t, state, params) -> (W_cmd,
        state_next)`` applied after the rejection (the GP compensation); ``None``: none.
        Its state and parameters follow the observer's (:data:`OBSERVER_STATE`,
        :data:`OBSERVER_PARAMETERS`).

    Returns
    -------
    casadi.Function
        ``omav_wrench_observer``, an MX Function.

    Examples
    --------
    At rest with the hover wrench the filter stays at zero external wrench, and the command is
    the desired wrench:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> f = wrench_observer()
    >>> params = OBSERVER_PARAMETERS.pack(
    ...     vehicle=omav.vector(), dt=0.004, q_velocity=1e-4, q_rate=1e-4, q_force=1.0,
    ...     q_torque=0.01, r_velocity=1e-4, r_rate=2.5e-5, p_force=1.0, p_torque=0.01, reject=1,
    ...     actuator_time_constant=0.0)
    >>> rest = ESTIMATE.pack(p=np.zeros(3), v=np.zeros(3), R=np.eye(3).ravel(), omega=np.zeros(3))
    >>> hover = np.array([0.0, 0.0, omav.mass * omav.gravity, 0.0, 0.0, 0.0])
    >>> state = np.zeros(OBSERVER_STATE.size)
    >>> for _ in range(3):
    ...     W_cmd, state = f(hover, rest, 0.0, state, params)
    >>> z = FILTER_STATE.split(OBSERVER_STATE.split(np.asarray(state).ravel())["z"])
    >>> bool(np.allclose(np.asarray(W_cmd).ravel(), hover)), bool(np.abs(z["d_F"]).max() < 1e-12)
    (True, True)
    """
    if (gp_mean is None) != (gp_variance is None):
        raise ValueError("give the GP's mean and variance together, or neither")
    w_des = ca.MX.sym("W_des", 6)
    est = ca.MX.sym("estimate", ESTIMATE.size)
    t = ca.MX.sym("t")
    n_inner_state = 0 if inner is None else inner.numel_in(3)
    n_inner_params = 0 if inner is None else inner.numel_in(4)
    state = ca.MX.sym("state", OBSERVER_STATE.size + n_inner_state)
    params = ca.MX.sym("params", OBSERVER_PARAMETERS.size + n_inner_params)
    own = OBSERVER_STATE.split(state[: OBSERVER_STATE.size])
    inner_state = state[OBSERVER_STATE.size:]
    par = OBSERVER_PARAMETERS.split(params[: OBSERVER_PARAMETERS.size])
    inner_params = params[OBSERVER_PARAMETERS.size:]
    vehicle = Params(par["vehicle"])
    dt = par["dt"]
    e = ESTIMATE.split(est)
    rot = ca.reshape(e["R"], 3, 3)
    inertia = vehicle.inertia
    y = ca.vertcat(e["v"], e["omega"])

    # prediction (5.1) over the last period with the previous command and its mismatch (5.10),
    # through the actuators' first-order lag: its exact mean over the period from W_lag
    w_prev = own["W_prev"]
    tau = par["actuator_time_constant"]
    lagged = tau > 0
    step = ca.if_else(lagged, 1 - ca.exp(-dt / ca.if_else(lagged, tau, 1)), 1)
    mean_weight = ca.if_else(lagged, tau / dt * step, 0)  # the lag's share of the period's mean
    w_lag_next = own["W_lag"] + step * (w_prev - own["W_lag"])
    g_mean, g_var = _mismatch(gp_mean, gp_variance, output_index, w_prev)
    applied = w_prev - mean_weight * (w_prev - own["W_lag"]) + g_mean
    z = ca.MX.sym("z", _NZ)
    zs = FILTER_STATE.split(z)
    gravity = ca.vertcat(0, 0, vehicle.gravity)
    v_dot = ca.mtimes(rot, applied[WRENCH["F"]]) / vehicle.mass - gravity + zs["d_F"] / vehicle.mass
    gyroscopic = ca.cross(zs["omega"], ca.mtimes(inertia, zs["omega"]))
    omega_dot = ca.solve(inertia, applied[WRENCH["M"]] - gyroscopic + zs["d_M"])
    z_next = z + dt * ca.vertcat(v_dot, omega_dot, ca.MX.zeros(6))
    z_prior, jac = ca.substitute([z_next, ca.jacobian(z_next, z)], [z], [own["z"]])
    g_noise = ca.MX.zeros(_NZ, 6)
    g_noise[0:3, 0:3] = rot / vehicle.mass
    g_noise[3:6, 3:6] = ca.inv(inertia)
    q = ca.vertcat(*(ca.repmat(par[k], 3, 1) for k in ("q_velocity", "q_rate", "q_force",
                                                       "q_torque")))  # fmt: skip
    p_post = ca.reshape(own["P"], _NZ, _NZ)
    p_prior = (ca.mtimes([jac, p_post, jac.T]) + dt * ca.diag(q)
               + dt**2 * ca.mtimes([g_noise, ca.diag(g_var), g_noise.T]))  # fmt: skip

    # update with the estimate's velocity and rates
    r = ca.diag(ca.vertcat(ca.repmat(par["r_velocity"], 3, 1), ca.repmat(par["r_rate"], 3, 1)))
    h = ca.horzcat(ca.MX.eye(6), ca.MX.zeros(6, 6))
    s = ca.mtimes([h, p_prior, h.T]) + r
    gain = ca.solve(s, ca.mtimes(h, p_prior)).T
    z_post = z_prior + ca.mtimes(gain, y - ca.mtimes(h, z_prior))
    p_new = ca.mtimes(ca.MX.eye(_NZ) - ca.mtimes(gain, h), p_prior)
    p_new = 0.5 * (p_new + p_new.T)

    # the first call (and a restart) starts the filter at the estimate
    initial = ("r_velocity", "r_rate", "p_force", "p_torque")
    p0 = ca.diag(ca.vertcat(*(ca.repmat(par[k], 3, 1) for k in initial)))
    z0 = ca.vertcat(y, ca.MX.zeros(6))
    started = own["started"] > 0.5
    z_new = ca.if_else(started, z_post, z0)
    p_new = ca.if_else(started, p_new, p0)
    ok = all_finite(ca.vertcat(w_des, est, ca.vec(p_new), z_new))
    z_new = ca.if_else(ok, z_new, ca.MX.zeros(_NZ))
    p_new = ca.if_else(ok, p_new, ca.MX.zeros(_NZ, _NZ))
    d_new = FILTER_STATE.split(z_new)
    rejected = par["reject"] * ca.vertcat(ca.mtimes(rot.T, d_new["d_F"]), d_new["d_M"])
    w_in = w_des - ca.if_else(ok, rejected, ca.MX.zeros(6))
    if inner is None:
        w_cmd, inner_next = w_in, inner_state
    else:
        w_cmd, inner_next = inner(w_in, est, t, inner_state, inner_params)
    running = ca.logic_and(ok, started)  # the lag starts at the first command, as the filter
    state_next = ca.vertcat(
        OBSERVER_STATE.vertcat({"z": z_new, "P": ca.vec(p_new), "W_prev": w_cmd,
                                "W_lag": ca.if_else(running, w_lag_next, w_cmd),
                                "started": ca.if_else(ok, 1, 0)}),
        inner_next,
    )  # fmt: skip
    return ca.Function(
        "omav_wrench_observer",
        [w_des, est, t, state, params],
        [w_cmd, state_next],
        ["W_des", "estimate", "t", "state", "params"],
        ["W_cmd", "state_next"],
    )


@cache
def gust_disturbance() -> ca.Function:
    """A wind gust: a force in E of the "1 - cosine" shape, plus a steady part.

    The disturbance block ``(t, x, state, params) -> (w_dist, state_next)``.

    ``f^E(t) = f_steady + f_gust (1 - cos(2 pi (t - t_0) / T)) / 2`` for ``t_0 <= t <= t_0 + T``
    (``f_steady`` outside), acting at the centre of mass, so ``w_dist = (R^T f^E, 0)`` in B as
    the rigid body (7.1) takes it. The shape is the discrete gust of flight-dynamics practice
    (e.g. MIL-F-8785C); the thesis gives no wind model. Parameters ``(f_steady[3], f_gust[3],
    t_0, T)``; no state.

    Examples
    --------
    Half-way through a 1 s gust of 8 N along x, the vehicle yawed by 90 degrees feels it along
    its body's -y:

    >>> import numpy as np
    >>> c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    >>> x = STATE.pack(p=np.zeros(3), v=np.zeros(3), q=[c, 0, 0, s], omega=np.zeros(3))
    >>> params = np.r_[np.zeros(3), 8.0, 0.0, 0.0, 2.0, 1.0]
    >>> w_dist, _ = gust_disturbance()(2.5, x, [], params)
    >>> (np.asarray(w_dist).ravel().round(12) + 0.0).tolist()
    [0.0, -8.0, 0.0, 0.0, 0.0, 0.0]
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", N_STATES)
    state = ca.SX.sym("state", 0)
    params = ca.SX.sym("params", 8)
    steady, gust, t0, duration = params[0:3], params[3:6], params[6], params[7]
    phase = (t - t0) / duration
    inside = ca.logic_and(phase >= 0, phase <= 1)
    shape = ca.if_else(inside, 0.5 * (1 - ca.cos(2 * np.pi * phase)), 0)
    rot = quaternion_to_rotation(x[STATE["q"]])
    force = ca.mtimes(rot.T, steady + shape * gust)
    return ca.Function(
        "omav_gust_disturbance",
        [t, x, state, params],
        [ca.vertcat(force, ca.SX.zeros(3)), state],
        ["t", "x", "state", "params"],
        ["w_dist", "state_next"],
    )
