"""The Monospinner's closed loop as CasADi blocks and one control step (Part A, (4.42)-(4.50)).

Builders of CasADi Functions, each cached per drag law:

* :func:`c_frame_state` -- inertial state to the C/L-frame state (4.32), with ``f_P``;
* :func:`plant_step` -- one RK4 step of the nonlinear model (4.1)-(4.8), (4.42);
* :func:`platform_rhs` -- the vehicle on the rotating platform of the take-off (section 7.1);
* the loop's blocks, in the explicit-state form ``(signals..., state, params) -> (outputs...,
  state_next)`` of :mod:`omnispin.toolbox.loop`: :func:`measurement` (4.47)-(4.48),
  :func:`kalman_filter` (4.49), :func:`extended_kalman_filter` (the same gain with the
  nonlinear prediction), :func:`lqr_control` (4.44) with the optional height
  integral, :func:`thrust_plant` (command noise and saturation (4.45), (4.50), motor lag and
  rigid body);
* :func:`flight_step` -- what the flight computer runs each control period: the estimator,
  the controller and the thrust limit composed, ``(z, state, params) -> (f_com, ...)``;
* :func:`closed_loop_step` -- the sensor, that flight step and the plant composed into the step
  ``(x, p, w, k) -> (x_next, y, ok)`` of :class:`omnispin.solvers.batch.BatchStep`.

Every vector is laid out by name (:class:`omnispin.symbolic.layout.Layout`); the signals of the
loop are documented in ``docs/monospinner-simulation.md``.

Examples
--------
>>> step = closed_loop_step()
>>> step.state
Layout(plant:14, estimator:12, u_prev:1, controller:1)
>>> step.function.name()
'monospinner_closed_loop_step'
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import casadi as ca
from omnispin.symbolic.layout import Layout, grouped_layout
from omnispin.symbolic.monospinner import (
    C_FRAME_BLOCKS,
    C_FRAME_LAYOUT,
    INERTIAL_BLOCKS,
    N_INERTIAL,
    N_PARAMETERS,
    REDUCED_LAYOUT,
    REDUCED_STATES,
    Params,
    drag_torque,
    inertial_dynamics,
    reduced_dynamics,
)
from omnispin.symbolic.rotations import quaternion_to_rotation

__all__ = [
    "ClosedLoopStep",
    "FlightStep",
    "CONTROLLER_PARAMETERS",
    "DIVERGENCE_LIMITS",
    "EKF_PARAMETERS",
    "ESTIMATOR_PARAMETERS",
    "INTEGRAL_CLIP",
    "MEASURED_STATES",
    "MEASUREMENT_BLOCKS",
    "NOISE_BLOCKS",
    "NOISE_CHANNELS",
    "PLANT_PARAMETERS",
    "SENSOR_NOISE",
    "SENSOR_NOISE_STD",
    "SENSOR_PARAMETERS",
    "c_frame_state",
    "closed_loop_step",
    "extended_kalman_filter",
    "flight_step",
    "health",
    "kalman_filter",
    "lqr_control",
    "measurement",
    "plant_step",
    "platform_rhs",
    "rk4",
    "thrust_plant",
]

#: Measured states (4.48): every state of (4.58) but the velocities.
MEASURED_STATES: tuple[str, ...] = tuple(n for n in REDUCED_STATES if not n.startswith("v_"))
#: The estimator's input: the measurement ``z`` (deviations from the equilibrium, order
#: (4.48)) and the thrust command deviation ``u_prev`` the controller sent at the step before.
MEASUREMENT_BLOCKS = grouped_layout((*MEASURED_STATES, "u_prev"), z=MEASURED_STATES)
#: Standard normal samples of one control step: motion capture (position, roll/pitch of
#: ``R^CL``), gyro, motor-force estimate and actuator, in the order the loop draws them.
NOISE_CHANNELS: tuple[str, ...] = (
    "position_x", "position_y", "position_z", "roll", "pitch",
    "gyro_p", "gyro_q", "gyro_r", "motor_force", "actuator",
)  # fmt: skip
NOISE_BLOCKS = grouped_layout(
    NOISE_CHANNELS,
    position=("position_x", "position_y", "position_z"),
    attitude=("roll", "pitch"),
    gyro=("gyro_p", "gyro_q", "gyro_r"),
)
#: The sensor channels of :data:`NOISE_BLOCKS` (all but the actuator), input of
#: :func:`measurement`, and their standard deviations per sample.
SENSOR_NOISE = grouped_layout(
    NOISE_CHANNELS[: NOISE_BLOCKS["actuator"].start],
    position=("position_x", "position_y", "position_z"),
    attitude=("roll", "pitch"),
    gyro=("gyro_p", "gyro_q", "gyro_r"),
)
SENSOR_NOISE_STD = Layout.from_names(SENSOR_NOISE.names)
#: Parameters of :func:`measurement`: ``R^CB`` (column-major), the equilibrium measurement
#: ``C_d x_bar`` and the standard deviations (:data:`SENSOR_NOISE_STD`) per sample.
SENSOR_PARAMETERS = Layout(
    ("R_CB", 9), ("z_bar", len(MEASURED_STATES)), ("std", SENSOR_NOISE_STD.size)
)
#: Parameters of :func:`kalman_filter`: ``M = (I - K_f C_d) A_d`` and ``K_f`` column-major,
#: ``N = (I - K_f C_d) B_d``.
ESTIMATOR_PARAMETERS = Layout(
    ("M", len(REDUCED_STATES) ** 2),
    ("N", len(REDUCED_STATES)),
    ("K_f", len(REDUCED_STATES) * len(MEASURED_STATES)),
)
#: Parameters of :func:`extended_kalman_filter`: the model vehicle
#: (:data:`~omnispin.symbolic.monospinner.PARAMETERS`), its hover body rates ``omega_bar_B``
#: (which fix the C-frame and the equilibrium), the gain ``K_f`` column-major and the control
#: period.
EKF_PARAMETERS = Layout(
    ("vehicle", N_PARAMETERS),
    ("omega_bar_B", 3),
    ("K_f", len(REDUCED_STATES) * len(MEASURED_STATES)),
    "dt",
)
#: Parameters of :func:`lqr_control`: the state-feedback gain and the integral gain.
CONTROLLER_PARAMETERS = Layout(("K", len(REDUCED_STATES)), ("k_i", 1))
#: Parameters of :func:`thrust_plant`: the vehicle (:data:`~omnispin.symbolic.monospinner.
#: PARAMETERS`), the thrust limit, the actuator noise per step and the control period.
PLANT_PARAMETERS = Layout(("vehicle", N_PARAMETERS), "f_max", "actuator_std", "dt")
#: The divergence limits of :func:`health`: distance from the reference [m], body-rate norm
#: [rad/s].
DIVERGENCE_LIMITS = Layout("distance", "rate")

#: Height error [m] beyond which the optional integral state stops growing (anti-wind-up).
INTEGRAL_CLIP = 0.05

_N_REDUCED = len(REDUCED_STATES)


@cache
def c_frame_state() -> ca.Function:
    """Inertial state to the C/L-frame state (4.32), with the motor force appended.

    Inputs ``x`` (14, inertial), ``R_CB`` (3x3), ``psi_L`` (yaw of the L-frame relative to E,
    ``omega_bar t + psi_0``) and ``s_ref`` (3); output ``y``
    (:data:`~omnispin.symbolic.monospinner.C_FRAME_STATES`) with ``R^CE = R^CB R^BE``,
    ``s^C = R^CE (s^E - s_ref)``, ``v^C = R^CE v^E``, ``(p, q, r) = R^CB omega_BE^B`` and the
    Euler angles of ``R^CL = R^CE (R^LE)^T`` decomposed as ``R_x(phi) R_y(theta) R_z(psi)``
    (4.17).

    Examples
    --------
    With ``R^CB = I``, the body level and ``psi_L = 0`` the state is the inertial one, the
    position taken from the reference; the hover state of a design, flown at the L-frame yaw
    ``psi_L``, is the equilibrium (4.27) with the thrust ``f_bar``:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.frames import hover_state
    >>> x = INERTIAL_BLOCKS.pack(s=[1.0, 2.0, 3.0], v=[0.1, 0.2, 0.3], q=[1.0, 0.0, 0.0, 0.0],
    ...                          omega=[0.0, 0.0, 5.0], f_P=2.0)
    >>> y = c_frame_state()(x, np.eye(3), 0.0, [1.0, 0.0, 0.0]).full().ravel()
    >>> (y + 0.0).tolist()  # s - s_ref, v, (phi, theta, psi), (p, q, r), f_P
    [0.0, 2.0, 3.0, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 5.0, 2.0]
    >>> design = design_controller(MonospinnerParams.reference())
    >>> x = hover_state(design, psi_L=0.3)
    >>> y = c_frame_state()(x, design.lin.R_CB, 0.3, np.zeros(3)).full().ravel()
    >>> bool(np.allclose(y[:12], design.lin.x_bar)), bool(np.isclose(y[12], design.f_bar))
    (True, True)
    """
    x = ca.SX.sym("x", N_INERTIAL)
    R_CB = ca.SX.sym("R_CB", 3, 3)
    psi_L = ca.SX.sym("psi_L")
    s_ref = ca.SX.sym("s_ref", 3)
    blocks = INERTIAL_BLOCKS.split(x)
    q = blocks["q"] / ca.norm_2(blocks["q"])
    R_CE = ca.mtimes(R_CB, quaternion_to_rotation(q).T)
    s_C = ca.mtimes(R_CE, blocks["s"] - s_ref)
    v_C = ca.mtimes(R_CE, blocks["v"])
    phi = ca.atan2(R_CE[1, 2], R_CE[2, 2])
    theta = -ca.asin(ca.fmin(ca.fmax(R_CE[0, 2], -1.0), 1.0))
    # R^CL[0, 0:2] = R^CE[0, :] R_z(psi_L)^T[:, 0:2] = (cos theta cos psi, cos theta sin psi)
    c, s = ca.cos(psi_L), ca.sin(psi_L)
    psi = ca.atan2(R_CE[0, 1] * c - R_CE[0, 0] * s, R_CE[0, 0] * c + R_CE[0, 1] * s)
    w_C = ca.mtimes(R_CB, blocks["omega"])
    out = C_FRAME_BLOCKS.vertcat(
        {"s": s_C, "v": v_C, "phi": phi, "theta": theta, "psi": psi, "omega": w_C,
         "f_P": blocks["f_P"]}
    )  # fmt: skip
    return ca.Function(
        "c_frame_state", [x, R_CB, psi_L, s_ref], [out], ["x", "R_CB", "psi_L", "s_ref"], ["y"]
    )


def rk4(f: ca.Function, x: ca.SX, u: ca.SX, p: ca.SX, dt: ca.SX | float) -> ca.SX:
    """One classical Runge-Kutta step of ``x' = f(x, u, p)`` with ``u`` held.

    Examples
    --------
    On ``x' = -x`` one step is the Taylor series of ``exp(-h)`` to fourth order, within
    ``h^5 / 120`` of the exact solution:

    >>> import math
    >>> x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p")
    >>> decay = ca.Function("decay", [x, u, p], [-x])
    >>> h = 0.1
    >>> x1 = float(rk4(decay, 1.0, 0.0, 0.0, h))
    >>> math.isclose(x1, 1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24)
    True
    >>> abs(x1 - math.exp(-h)) < h**5 / 120
    True
    """
    k1 = f(x, u, p)
    k2 = f(x + 0.5 * dt * k1, u, p)
    k3 = f(x + 0.5 * dt * k2, u, p)
    k4 = f(x + dt * k3, u, p)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@cache
def plant_step(drag_law: str = "norm") -> ca.Function:
    """Open-loop RK4 step of the plant (4.1)-(4.8), (4.42): ``(x, f_com, p, dt) -> x_next``.

    Examples
    --------
    One second at 1 kHz from the hover state with the hover thrust: the vehicle is still at
    the equilibrium (4.27), seen from the L-frame turned by ``omega_bar t`` (4.16):

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.frames import hover_state, to_c_frame
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> flight = plant_step(vehicle.drag_law).mapaccum(1000)  # 1000 steps chained
    >>> xs = flight(hover_state(design), design.f_bar, vehicle.vector(), 1e-3)
    >>> xs.shape
    (14, 1000)
    >>> y = to_c_frame(xs[:, -1].full(), design, psi_L=design.lin.omega_bar * 1.0).ravel()
    >>> bool(np.abs(y[:12] - design.lin.x_bar).max() < 1e-7), float(y[12]) == design.f_bar
    (True, True)
    """
    f = inertial_dynamics(drag_law)
    x = ca.SX.sym("x", N_INERTIAL)
    u = ca.SX.sym("f_com")
    p = ca.SX.sym("p", N_PARAMETERS)
    dt = ca.SX.sym("dt")
    return ca.Function(
        "plant_rk4", [x, u, p, dt], [rk4(f, x, u, p, dt)], ["x", "f_com", "p", "dt"], ["x_next"]
    )


@cache
def platform_rhs(drag_law: str = "norm") -> ca.Function:
    """The vehicle on the rotating platform: ``(Omega, f_P, f_com, p, n_a^B) -> x_dot``.

    The bearing holds the axis ``n_a`` fixed; the vehicle turns about it at ``Omega``, driven
    by the propeller torque ``kappa f_P`` (4.6) and the thrust moment and braked by the
    airframe drag (4.7): ``Omega_dot = n_a . tau / (n_a^T I n_a)`` (the gyroscopic terms of
    (4.2) have no component along ``n_a`` when ``omega`` is parallel to it), with the motor
    lag ``f_P_dot = (f_com - f_P) / tau_mot`` (4.42). Output ``(Omega_dot, f_P_dot)``.

    Examples
    --------
    On a bearing along the hover axis ``n_a`` (4.9), at the hover speed and thrust, the
    torques about the axis balance; at half the speed the drag is smaller and the vehicle
    spins up, and a zero command lets the thrust fall at ``f_P / tau_mot``:

    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> p = vehicle.vector()
    >>> hover = solve_hover(p, vehicle.drag_law, vehicle.max_thrust)
    >>> speed = np.linalg.norm(hover.omega_body)
    >>> n_a = hover.omega_body / speed
    >>> f = platform_rhs(vehicle.drag_law)
    >>> bool(np.abs(f(speed, hover.thrust, hover.thrust, p, n_a).full()).max() < 1e-9)
    True
    >>> Omega_dot, f_P_dot = f(0.5 * speed, hover.thrust, 0.0, p, n_a).full().ravel()
    >>> bool(Omega_dot > 0), bool(np.isclose(f_P_dot, -hover.thrust / vehicle.motor_time_constant))
    (True, True)
    """
    omega = ca.SX.sym("Omega")
    f_P = ca.SX.sym("f_P")
    f_com = ca.SX.sym("f_com")
    p = ca.SX.sym("p", N_PARAMETERS)
    n_a = ca.SX.sym("n_a", 3)
    par = Params(p)
    e_z = ca.DM([0.0, 0.0, 1.0])
    w_B = omega * n_a
    torque = ca.cross(par.r_P, e_z) * f_P + e_z * par.kappa * f_P + drag_torque(w_B, par, drag_law)
    inertia_a = ca.mtimes([n_a.T, par.inertia, n_a])
    rhs = ca.vertcat(ca.dot(n_a, torque) / inertia_a, (f_com - f_P) / par.tau_mot)
    return ca.Function(
        "platform_rhs", [omega, f_P, f_com, p, n_a], [rhs],
        ["Omega", "f_P", "f_com", "p", "n_a"], ["x_dot"],
    )  # fmt: skip


@cache
def measurement() -> ca.Function:
    """Sensor model (4.47)-(4.48): ``(x, s_ref, w, params) -> z``.

    The inertial state ``x`` is mapped to the C-frame (:func:`c_frame_state` with
    ``psi_L = 0``: roll and pitch of ``R^CL`` do not depend on the L-frame's yaw); the
    measured states (:data:`MEASURED_STATES`) minus their equilibrium ``z_bar`` plus the
    noise ``std * w`` give ``z``. ``w`` holds the sensor channels (:data:`SENSOR_NOISE`);
    ``params`` is laid out as :data:`SENSOR_PARAMETERS`.

    Examples
    --------
    At the hover equilibrium with the reference 10 cm below, the noiseless measurement is
    the height deviation alone; a velocity error is not measured (4.48):

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.blocks import sensor_parameters
    >>> from omnispin.toolbox.monospinner.frames import hover_state
    >>> design = design_controller(MonospinnerParams.reference())
    >>> params, x = sensor_parameters(design, noise=False), hover_state(design)
    >>> w = np.zeros(SENSOR_NOISE.size)
    >>> MEASURED_STATES
    ('s_x', 's_y', 's_z', 'phi', 'theta', 'p', 'q', 'r', 'f_P')
    >>> z = measurement()(x, [0.0, 0.0, -0.1], w, params).full().ravel()
    >>> (z.round(9) + 0.0).tolist()
    [0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    >>> x[INERTIAL_BLOCKS["v"]] += [0.3, -0.2, 0.5]
    >>> bool(np.abs(measurement()(x, np.zeros(3), w, params).full()).max() < 1e-12)
    True
    """
    x = ca.SX.sym("x", N_INERTIAL)
    s_ref = ca.SX.sym("s_ref", 3)
    w = ca.SX.sym("w", SENSOR_NOISE.size)
    params = ca.SX.sym("params", SENSOR_PARAMETERS.size)
    k = SENSOR_PARAMETERS.split(params)
    y = c_frame_state()(x, ca.reshape(k["R_CB"], 3, 3), 0.0, s_ref)
    std = SENSOR_NOISE_STD.split(k["std"])
    sample = ca.vertcat(*(std[name] * w[SENSOR_NOISE[name]] for name in SENSOR_NOISE.names))
    measured = [C_FRAME_LAYOUT.index(name) for name in MEASURED_STATES]
    z = y[measured] - k["z_bar"] + sample
    return ca.Function(
        "monospinner_measurement", [x, s_ref, w, params], [z], ["x", "s_ref", "w", "params"],
        ["z"],
    )  # fmt: skip


@cache
def kalman_filter() -> ca.Function:
    """Steady-state Kalman filter (4.49) as a block: ``(measurement, state, params)``.

    ``x_hat[k] = M x_hat[k-1] + N u[k-1] + K_f z[k]`` with ``M = (I - K_f C_d) A_d`` and
    ``N = (I - K_f C_d) B_d``; the measurement is laid out as :data:`MEASUREMENT_BLOCKS`
    (``z[k]`` and the command ``u[k-1]`` sent), the state is ``x_hat`` (order (4.58)), the
    params :data:`ESTIMATOR_PARAMETERS`. Outputs ``(estimate, state_next)``, both ``x_hat[k]``.

    Examples
    --------
    An exact estimate stays exact: if ``x_hat[k-1]`` is the true deviation and ``z[k]``
    measures the next state ``A_d x_hat[k-1] + B_d u[k-1]`` without error, the innovation is
    zero and the estimate is that state (at hover, zero stays zero):

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.blocks import kalman_parameters
    >>> design = design_controller(MonospinnerParams.reference())
    >>> params = kalman_parameters(design)
    >>> rng = np.random.default_rng(0)
    >>> x_prev, u = 0.01 * rng.standard_normal(12), 0.05
    >>> x_true = design.A_d @ x_prev + design.B_d.ravel() * u
    >>> z = design.C_d @ x_true
    >>> out = kalman_filter()(np.append(z, u), x_prev, params)
    >>> estimate, state_next = (v.full().ravel() for v in out)
    >>> bool(np.abs(estimate - x_true).max() < 1e-12), bool(np.array_equal(estimate, state_next))
    (True, True)
    >>> bool(np.all(kalman_filter()(np.zeros(10), np.zeros(12), params)[0].full() == 0))
    True
    """
    meas = ca.SX.sym("measurement", MEASUREMENT_BLOCKS.size)
    x_hat = ca.SX.sym("state", _N_REDUCED)
    params = ca.SX.sym("params", ESTIMATOR_PARAMETERS.size)
    k = ESTIMATOR_PARAMETERS.split(params)
    m = MEASUREMENT_BLOCKS.split(meas)
    M = ca.reshape(k["M"], _N_REDUCED, _N_REDUCED)
    K_f = ca.reshape(k["K_f"], _N_REDUCED, len(MEASURED_STATES))
    x_new = ca.mtimes(M, x_hat) + k["N"] * m["u_prev"] + ca.mtimes(K_f, m["z"])  # (4.49)
    return ca.Function(
        "monospinner_kalman_filter", [meas, x_hat, params], [x_new, x_new],
        ["measurement", "state", "params"], ["estimate", "state_next"],
    )  # fmt: skip


@cache
def extended_kalman_filter(drag_law: str = "norm") -> ca.Function:
    """The Kalman filter (4.49) with the nonlinear model's prediction, as a block.

    ``x_pred = RK4 step of`` :func:`~omnispin.symbolic.monospinner.reduced_dynamics` ``from
    x_hat[k-1] with u[k-1] held``, then ``x_hat[k] = x_pred + K_f (z[k] - C_d x_pred)``: the
    steady-state gain of (4.49) (a constant-gain extended Kalman filter). About the
    equilibrium it is (4.49) to first order; away from it the prediction keeps what
    ``A_d`` drops -- in the rotating C-frame the position rate ``v - omega x s`` uses the
    actual body rates, so the unmeasured velocity is not corrupted when a throw spins the
    vehicle faster or slower than in hover. Same signature as :func:`kalman_filter`; the
    params are laid out as :data:`EKF_PARAMETERS`.

    Examples
    --------
    At hover with no measurement error the estimate stays at the equilibrium; near hover it
    is the Kalman filter (4.49) to first order, the gap shrinking with the square of the
    deviation:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.blocks import ekf_parameters, kalman_parameters
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> ekf, p_ekf = extended_kalman_filter(vehicle.drag_law), ekf_parameters(design, vehicle)
    >>> kf, p_kf = kalman_filter(), kalman_parameters(design)
    >>> bool(np.abs(ekf(np.zeros(10), np.zeros(12), p_ekf)[0].full()).max() < 1e-15)
    True
    >>> rng = np.random.default_rng(0)
    >>> x_hat, meas = rng.standard_normal(12), np.append(rng.standard_normal(9), 1.0)
    >>> def gap(eps):
    ...     a = ekf(eps * meas, eps * x_hat, p_ekf)[0].full()
    ...     return np.abs(a - kf(eps * meas, eps * x_hat, p_kf)[0].full()).max()
    >>> bool(gap(1e-3) < 1e-7), round(gap(1e-2) / gap(1e-3))
    (True, 100)
    """
    meas = ca.SX.sym("measurement", MEASUREMENT_BLOCKS.size)
    x_hat = ca.SX.sym("state", _N_REDUCED)
    params = ca.SX.sym("params", EKF_PARAMETERS.size)
    k = EKF_PARAMETERS.split(params)
    m = MEASUREMENT_BLOCKS.split(meas)
    f = reduced_dynamics(drag_law)
    x, u, q = ca.SX.sym("x", _N_REDUCED), ca.SX.sym("u"), ca.SX.sym("q", N_PARAMETERS + 3)
    model = ca.Function("model", [x, u, q], [f(x, u, q[:N_PARAMETERS], q[N_PARAMETERS:])])
    x_pred = rk4(model, x_hat, m["u_prev"], ca.vertcat(k["vehicle"], k["omega_bar_B"]),
                 k["dt"])  # fmt: skip
    measured = [REDUCED_LAYOUT.index(name) for name in MEASURED_STATES]
    K_f = ca.reshape(k["K_f"], _N_REDUCED, len(MEASURED_STATES))
    x_new = x_pred + ca.mtimes(K_f, m["z"] - x_pred[measured])
    return ca.Function(
        "monospinner_extended_kalman_filter", [meas, x_hat, params], [x_new, x_new],
        ["measurement", "state", "params"], ["estimate", "state_next"],
    )  # fmt: skip


@cache
def lqr_control() -> ca.Function:
    """LQR (4.44) with an optional height integral: ``(reference, estimate, dt, state, params)``.

    ``e = x_hat - x_ref`` (order (4.58); the reference is the target deviation, zero for
    hover at the reference position); the state ``xi`` integrates the height error
    ``e_{s_z}`` clipped to :data:`INTEGRAL_CLIP` (anti-wind-up), and
    ``u[k] = -K e[k] - k_i xi[k]`` is the thrust command deviation ``f_com - f_bar`` (4.45),
    then ``xi[k+1] = xi[k] + dt clip(e_{s_z}[k])``: the timing of the augmented model for
    which :func:`omnispin.toolbox.monospinner.control.integral_gains` solves the LQR.
    ``params``: :data:`CONTROLLER_PARAMETERS`. Outputs ``(u, state_next)``.

    Examples
    --------
    Without the integral the command is ``-K e``; the integral state grows by ``dt`` times
    the height error clipped to :data:`INTEGRAL_CLIP` and its gain adds ``-k_i xi``:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import REDUCED_LAYOUT
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.blocks import controller_parameters
    >>> design = design_controller(MonospinnerParams.reference())
    >>> lqr = lqr_control()
    >>> rng = np.random.default_rng(0)
    >>> estimate, reference = 0.01 * rng.standard_normal((2, 12))
    >>> u, xi = lqr(reference, estimate, design.dt, 0.0, controller_parameters(design))
    >>> bool(np.isclose(float(u), (-design.K_d @ (estimate - reference)).item()))
    True
    >>> above = 0.2 * np.eye(12)[REDUCED_LAYOUT.index("s_z")]  # 20 cm above the reference
    >>> params = controller_parameters(design, integral_gain=2.0)
    >>> u, xi = lqr(np.zeros(12), above, design.dt, 0.01, params)
    >>> round(float(xi), 9), round(0.01 + design.dt * INTEGRAL_CLIP, 9)
    (0.01005, 0.01005)
    >>> bool(np.isclose(float(u), (-design.K_d @ above).item() - 2.0 * 0.01))
    True
    """
    reference = ca.SX.sym("reference", _N_REDUCED)
    estimate = ca.SX.sym("estimate", _N_REDUCED)
    dt = ca.SX.sym("dt")
    integral = ca.SX.sym("state", 1)
    params = ca.SX.sym("params", CONTROLLER_PARAMETERS.size)
    k = CONTROLLER_PARAMETERS.split(params)
    error = estimate - reference
    height = error[REDUCED_LAYOUT.index("s_z")]
    integral_new = integral + dt * ca.fmin(ca.fmax(height, -INTEGRAL_CLIP), INTEGRAL_CLIP)
    u = -ca.dot(k["K"], error) - k["k_i"] * integral  # (4.44)
    return ca.Function(
        "monospinner_lqr", [reference, estimate, dt, integral, params], [u, integral_new],
        ["reference", "estimate", "dt", "state", "params"], ["u", "state_next"],
    )  # fmt: skip


@cache
def thrust_plant(drag_law: str = "norm") -> ca.Function:
    """The true vehicle over one control step: ``(f_cmd, w_act, state, params)``.

    The thrust command ``f_cmd = f_bar + u`` gets the actuator noise
    ``actuator_std * w_act`` of (4.50) and the thrust limits ``[0, f_max]``,
    ``f_com = clip(f_cmd + actuator_std w_act, 0, f_max)`` (4.45), held over one RK4 step of
    (4.1)-(4.8), (4.42) (:func:`plant_step`). The state is the inertial state, ``params``
    :data:`PLANT_PARAMETERS`. Outputs ``(f_com, state_next)``.

    Examples
    --------
    The command gets the actuator noise (here ``0.1 N`` per unit sample) and is clipped to
    ``[0, f_max]``; noiseless and within the limits the step is :func:`plant_step`:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.blocks import plant_parameters
    >>> from omnispin.toolbox.monospinner.frames import hover_state
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> params, x = plant_parameters(vehicle.vector(), design), hover_state(design)
    >>> plant = thrust_plant(vehicle.drag_law)
    >>> commands = [(2.0, 0.0), (2.0, 1.0), (5.0, 0.0), (-1.0, 0.0)]  # (f_cmd, w_act)
    >>> [round(float(plant(f, w, x, params)[0]), 4) for f, w in commands]  # f_max = 2.8267 N
    [2.0, 2.1, 2.8267, 0.0]
    >>> f_com, x_next = plant(design.f_bar, 0.0, x, params)
    >>> expected = plant_step(vehicle.drag_law)(x, design.f_bar, vehicle.vector(), design.dt)
    >>> bool(np.allclose(x_next.full(), expected.full(), rtol=0, atol=1e-12))
    True
    """
    f_cmd = ca.SX.sym("f_cmd")
    w_act = ca.SX.sym("w_act")
    x = ca.SX.sym("state", N_INERTIAL)
    params = ca.SX.sym("params", PLANT_PARAMETERS.size)
    k = PLANT_PARAMETERS.split(params)
    f_com = ca.fmin(ca.fmax(f_cmd + k["actuator_std"] * w_act, 0.0), k["f_max"])  # (4.50)
    x_next = rk4(inertial_dynamics(drag_law), x, f_com, k["vehicle"], k["dt"])
    return ca.Function(
        "monospinner_plant", [f_cmd, w_act, x, params], [f_com, x_next],
        ["f_cmd", "w_act", "state", "params"], ["f_com", "state_next"],
    )  # fmt: skip


@cache
def health() -> ca.Function:
    """``(x, s_ref, limits) -> ok``: 1 while the flight is within its divergence limits.

    ``limits`` (layout :data:`DIVERGENCE_LIMITS`): the distance of the centre of mass from the
    reference [m] and the norm of the body rates [rad/s] beyond which a flight counts as
    diverged.

    Examples
    --------
    Within 1 m of the reference and below 100 rad/s the flight is healthy; 2.5 m away, or
    spinning at 113 rad/s, it has diverged:

    >>> x = INERTIAL_BLOCKS.pack(s=[0.0, 0.0, 1.0], v=0.0, q=[1.0, 0.0, 0.0, 0.0],
    ...                          omega=[0.0, 0.0, 25.0], f_P=2.0)
    >>> limits = DIVERGENCE_LIMITS.pack(distance=1.0, rate=100.0)
    >>> ok = health()
    >>> float(ok(x, [0.0, 0.0, 1.0], limits)), float(ok(x, [0.0, 0.0, -1.5], limits))  # 2.5 m
    (1.0, 0.0)
    >>> x[INERTIAL_BLOCKS["omega"]] = [80.0, 0.0, 80.0]  # |omega| = 113 rad/s
    >>> float(ok(x, [0.0, 0.0, 1.0], limits))
    0.0
    """
    x = ca.SX.sym("x", N_INERTIAL)
    s_ref = ca.SX.sym("s_ref", 3)
    limits = ca.SX.sym("limits", DIVERGENCE_LIMITS.size)
    blocks, bound = INERTIAL_BLOCKS.split(x), DIVERGENCE_LIMITS.split(limits)
    d = blocks["s"] - s_ref
    w = blocks["omega"]
    ok = ca.logic_and(ca.dot(d, d) <= bound["distance"] ** 2, ca.dot(w, w) <= bound["rate"] ** 2)
    return ca.Function("monospinner_health", [x, s_ref, limits], [ok], ["x", "s_ref", "limits"],
                       ["ok"])  # fmt: skip


@dataclass(frozen=True)
class ClosedLoopStep:
    """The composed control step and the layouts of its vectors.

    Attributes
    ----------
    function
        SX Function ``(x, p, w, k) -> (x_next, y, ok)`` of
        :class:`omnispin.solvers.batch.BatchStep`.
    state
        Layout of ``x``: ``plant`` (inertial state), ``estimator`` and ``controller`` (the
        blocks' states) and ``u_prev`` (the thrust command deviation sent at the step before).
    params
        Layout of ``p``: ``vehicle``, ``sensor`` (:data:`SENSOR_PARAMETERS`), ``f_bar``,
        ``f_max``, ``dt``, ``actuator_std``, ``estimator`` and ``controller`` (the blocks'
        params), ``s_ref`` and the divergence limits ``limits`` (distance, rate).
    record
        Layout of ``y``: the applied thrust ``f_com`` and the ``estimate`` (order (4.58)).

    Examples
    --------
    The layouts give the sizes of the step Function's vectors, and follow the blocks: an
    open-loop controller without state or parameters leaves ``controller`` empty:

    >>> step = closed_loop_step()
    >>> f = step.function
    >>> (f.numel_in(0), f.numel_in(1), f.numel_out(1)) == (step.state.size, step.params.size,
    ...                                                    step.record.size)
    True
    >>> step.record, step.state.width("controller")  # the height integral
    (Layout(f_com:1, estimate:12), 1)
    >>> ref, est, dt = ca.SX.sym("reference", 12), ca.SX.sym("estimate", 12), ca.SX.sym("dt")
    >>> s, c = ca.SX.sym("state", 0), ca.SX.sym("params", 0)
    >>> off = ca.Function("off", [ref, est, dt, s, c], [ca.SX(0.0), s])  # u = 0: f_com = f_bar
    >>> other = closed_loop_step(controller=off)
    >>> other.state.width("controller"), other.params.width("controller")
    (0, 0)
    """

    function: ca.Function
    state: Layout
    params: Layout
    record: Layout


def _block_function(f: ca.Function, n_signals: int, what: str) -> ca.Function:
    """An SX form of a block Function with ``n_signals`` signals, state and params."""
    if f.n_in() != n_signals + 2 or f.n_out() != 2:
        raise ValueError(
            f"the {what} block {f.name()!r} must take {n_signals} signals, state and params "
            "and return its output and state_next"
        )
    if not f.is_a("SXFunction"):
        try:
            f = f.expand()
        except RuntimeError as exc:
            raise ValueError(
                f"the {what} block {f.name()!r} cannot be expanded to an SX Function, so it "
                "cannot be compiled into the batched step"
            ) from exc
    return f


@dataclass(frozen=True)
class FlightStep:
    """The flight computer's part of the control step and the layouts of its vectors.

    Attributes
    ----------
    function
        SX Function ``(z, state, params) -> (f_com, state_next, estimate, u)``
        (:func:`flight_step`).
    state
        Layout of ``state``: ``estimator`` (the estimator's state), ``u_prev`` (the thrust
        command deviation sent at the step before) and ``controller`` (the controller's state).
    params
        Layout of ``params``: ``f_bar``, ``f_max``, ``dt``, ``estimator`` and ``controller``
        (the blocks' parameters).

    Examples
    --------
    >>> flight = flight_step()
    >>> flight.state, flight.params.names
    (Layout(estimator:12, u_prev:1, controller:1), ('f_bar', 'f_max', 'dt', 'estimator', \
'controller'))
    """

    function: ca.Function
    state: Layout
    params: Layout


@cache
def flight_step(
    estimator: ca.Function | None = None, controller: ca.Function | None = None
) -> FlightStep:
    """What the flight computer computes in one control period (4.47)-(4.50), from ``z`` on.

    The estimator (default :func:`kalman_filter`) is fed the measurement ``z`` (order (4.48))
    and the command deviation ``u_prev`` sent at the step before; the controller (default
    :func:`lqr_control`) is given the estimate and the reference ``x_ref = 0`` (hover at
    ``s_ref``); the command ``f_com = clip(f_bar + u, 0, f_max)`` (4.45) is sent, and
    ``u_prev = f_com - f_bar`` is what the estimator is told at the next step. Outputs
    ``(f_com, state_next, estimate, u)``, ``u`` the controller's unsaturated deviation.
    :func:`closed_loop_step` composes it with the sensor and the plant, and
    :mod:`omnispin.solvers.monospinner_flight_codegen` writes it as C.

    Parameters
    ----------
    estimator
        A block ``(measurement, state, params) -> (estimate, state_next)`` (SX, or MX that
        expands to SX), or ``None`` for the Kalman filter.
    controller
        A block ``(reference, estimate, dt, state, params) -> (u, state_next)``, or ``None``
        for the LQR.

    Examples
    --------
    From a zero estimate a measured height 10 cm above the reference takes thrust off; from an
    estimate 1 m below it the command is beyond the thrust limit, sent saturated, and the
    estimator is told so:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.blocks import controller_parameters, kalman_parameters
    >>> design = design_controller(MonospinnerParams.reference())
    >>> flight = flight_step()
    >>> p = flight.params.pack(f_bar=design.f_bar, f_max=design.max_thrust, dt=design.dt,
    ...                        estimator=kalman_parameters(design),
    ...                        controller=controller_parameters(design))
    >>> z = np.zeros(len(MEASURED_STATES))
    >>> z[MEASURED_STATES.index("s_z")] = 0.1
    >>> f_com, state_next, estimate, u = flight.function(z, np.zeros(flight.state.size), p)
    >>> bool(0.0 <= float(f_com) < design.f_bar), bool(np.isclose(float(u), float(f_com) -
    ...                                                            design.f_bar))
    (True, True)
    >>> state = np.zeros(flight.state.size)
    >>> state[flight.state["estimator"].start + 2] = -1.0  # estimated 1 m below: s_z = -1
    >>> f_com, state_next, _, u = flight.function(np.zeros(len(MEASURED_STATES)), state, p)
    >>> float(f_com) == design.max_thrust, bool(float(u) > design.max_thrust - design.f_bar)
    (True, True)
    >>> u_prev = float(flight.state.split(state_next.full().ravel())["u_prev"][0])
    >>> bool(np.isclose(u_prev, design.max_thrust - design.f_bar))
    True
    """
    estimator = _block_function(estimator or kalman_filter(), 1, "estimator")
    controller = _block_function(controller or lqr_control(), 3, "controller")
    if estimator.numel_in(0) != MEASUREMENT_BLOCKS.size or estimator.numel_out(0) != _N_REDUCED:
        raise ValueError(
            f"the estimator block {estimator.name()!r} must map a measurement of "
            f"{MEASUREMENT_BLOCKS.size} entries to an estimate of {_N_REDUCED}"
        )
    if (controller.numel_in(0), controller.numel_in(1), controller.numel_in(2)) != (
        _N_REDUCED, _N_REDUCED, 1
    ) or controller.numel_out(0) != 1:
        raise ValueError(
            f"the controller block {controller.name()!r} must map a reference and an estimate "
            f"of {_N_REDUCED} entries and dt to one thrust command deviation"
        )
    state = Layout(
        ("estimator", estimator.numel_in(1)), ("u_prev", 1), ("controller", controller.numel_in(3))
    )
    params = Layout(
        "f_bar", "f_max", "dt", ("estimator", estimator.numel_in(2)),
        ("controller", controller.numel_in(4)),
    )  # fmt: skip
    z = ca.SX.sym("z", len(MEASURED_STATES))
    x = ca.SX.sym("state", state.size)
    p = ca.SX.sym("params", params.size)
    xs, ps = state.split(x), params.split(p)
    x_hat, estimator_next = estimator(ca.vertcat(z, xs["u_prev"]), xs["estimator"],
                                      ps["estimator"])  # fmt: skip
    reference = ca.DM.zeros(_N_REDUCED)
    u, controller_next = controller(reference, x_hat, ps["dt"], xs["controller"],
                                    ps["controller"])  # fmt: skip
    f_com = ca.fmin(ca.fmax(ps["f_bar"] + u, 0.0), ps["f_max"])  # (4.45)
    state_next = state.vertcat(
        {"estimator": estimator_next, "u_prev": f_com - ps["f_bar"], "controller": controller_next}
    )
    function = ca.Function(
        "monospinner_flight_step", [z, x, p], [f_com, state_next, x_hat, u],
        ["z", "state", "params"], ["f_com", "state_next", "estimate", "u"],
    )  # fmt: skip
    return FlightStep(function, state, params)


@cache
def closed_loop_step(
    drag_law: str = "norm",
    estimator: ca.Function | None = None,
    controller: ca.Function | None = None,
) -> ClosedLoopStep:
    """One control step of the closed loop (4.47)-(4.50) with one RK4 step of the plant.

    In order: the measurement (:func:`measurement`) of the plant state, the estimator
    (default :func:`kalman_filter`) fed ``z`` and the command sent before, the controller
    (default :func:`lqr_control`) with the reference ``x_ref = 0`` (hover at ``s_ref``), the
    command limit ``u_sent = clip(f_bar + u, 0, f_max) - f_bar`` the estimator is told at the
    next step, and the plant (:func:`thrust_plant`) with the actuator noise. ``ok`` is
    :func:`health` of the next plant state.

    Parameters
    ----------
    drag_law
        The plant's drag law.
    estimator
        A block ``(measurement, state, params) -> (estimate, state_next)`` (SX, or MX that
        expands to SX), or ``None`` for the Kalman filter.
    controller
        A block ``(reference, estimate, dt, state, params) -> (u, state_next)``, or ``None``
        for the LQR.

    Examples
    --------
    One noiseless step from the hover equilibrium with a zero estimate sends the hover
    thrust, keeps the estimate at zero and is healthy; with the reference 10 cm lower, the
    filter sees the vehicle above it and the LQR lowers the thrust:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import REDUCED_LAYOUT
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.blocks import (
    ...     controller_parameters, kalman_parameters, sensor_parameters)
    >>> from omnispin.toolbox.monospinner.frames import hover_state
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> step = closed_loop_step(vehicle.drag_law)
    >>> p = step.params.pack(
    ...     vehicle=vehicle.vector(), sensor=sensor_parameters(design, noise=False),
    ...     f_bar=design.f_bar, f_max=design.max_thrust, dt=design.dt, actuator_std=0.0,
    ...     estimator=kalman_parameters(design), controller=controller_parameters(design),
    ...     s_ref=np.zeros(3), limits=DIVERGENCE_LIMITS.pack(distance=1.0, rate=100.0))
    >>> x = step.state.pack(plant=hover_state(design), estimator=np.zeros(12), u_prev=0.0,
    ...                     controller=0.0)
    >>> w = np.zeros(NOISE_BLOCKS.size)
    >>> x_next, y, ok = (v.full().ravel() for v in step.function(x, p, w, 0))
    >>> record = step.record.split(y)
    >>> bool(np.isclose(record["f_com"][0], design.f_bar)), ok.tolist()
    (True, [1.0])
    >>> bool(np.abs(record["estimate"]).max() < 1e-12)
    True
    >>> p[step.params["s_ref"]] = [0.0, 0.0, -0.1]
    >>> record = step.record.split(step.function(x, p, w, 0)[1].full().ravel())
    >>> bool(record["estimate"][REDUCED_LAYOUT.index("s_z")] > 0)
    True
    >>> bool(record["f_com"][0] < design.f_bar)
    True
    """
    flight = flight_step(estimator, controller)
    state = Layout(("plant", N_INERTIAL),
                   *((name, flight.state.width(name)) for name in flight.state.names))
    params = Layout(
        ("vehicle", N_PARAMETERS),
        ("sensor", SENSOR_PARAMETERS.size),
        "f_bar",
        "f_max",
        "dt",
        "actuator_std",
        ("estimator", flight.params.width("estimator")),
        ("controller", flight.params.width("controller")),
        ("s_ref", 3),
        ("limits", DIVERGENCE_LIMITS.size),
    )
    record = Layout("f_com", ("estimate", _N_REDUCED))
    x = ca.SX.sym("x", state.size)
    p = ca.SX.sym("p", params.size)
    w = ca.SX.sym("w", NOISE_BLOCKS.size)
    tick = ca.SX.sym("k")
    xs, ps = state.split(x), params.split(p)
    w_sensor = ca.vertcat(*(w[NOISE_BLOCKS[name]] for name in SENSOR_NOISE.names))
    z = measurement()(xs["plant"], ps["s_ref"], w_sensor, ps["sensor"])
    # the flight computer's part of the step: its state follows the plant's in x
    flight_x = x[state["plant"].stop :]
    flight_p = flight.params.vertcat({name: ps[name] for name in flight.params.names})
    _, flight_next, x_hat, u = flight.function(z, flight_x, flight_p)
    plant_params = PLANT_PARAMETERS.vertcat({name: ps[name] for name in PLANT_PARAMETERS.names})
    # the plant adds the actuator noise to the unsaturated command, then saturates (4.45)
    f_com, plant_next = thrust_plant(drag_law)(
        ps["f_bar"] + u, w[NOISE_BLOCKS["actuator"]], xs["plant"], plant_params
    )
    ok = health()(plant_next, ps["s_ref"], ps["limits"])
    function = ca.Function(
        "monospinner_closed_loop_step",
        [x, p, w, tick],
        [ca.vertcat(plant_next, flight_next), record.vertcat({"f_com": f_com, "estimate": x_hat}),
         ok],
        ["x", "p", "w", "k"],
        ["x_next", "y", "ok"],
        {"cse": True, "live_variables": False},
    )
    return ClosedLoopStep(function, state, params, record)
