"""The Omav's closed loop as CasADi blocks, and the loop step that composes them.

Every block follows the convention of :mod:`omnispin.toolbox.loop`,
``(signals..., state, params) -> (outputs..., state_next)``. The Omav's blocks and signals:

=============  ====================================  =========================================
block          signals -> outputs                    default
=============  ====================================  =========================================
estimator      measurement -> estimate               :func:`mocap_imu_estimator`
controller     reference, estimate -> W_des          :func:`geometric_controller` (5.4)-(5.7)
compensator    W_des, estimate, t -> W_cmd           :func:`identity_compensator`
allocator      W_cmd -> u, status                    :func:`pinv_allocator` (5.8)
plant          u, x, dt -> W                         :mod:`omnispin.symbolic.omav_plant`
disturbance    t, x -> w_dist                        :func:`zero_disturbance`
=============  ====================================  =========================================

The signal layouts are :data:`REFERENCE`, :data:`ESTIMATE`, :data:`MEASUREMENT`,
:data:`omnispin.symbolic.omav.WRENCH`, :data:`omnispin.symbolic.omav.ACTUATORS` and
:data:`omnispin.symbolic.omav.STATE`. Rotation matrices travel column-major (``ca.vec``).

:func:`flight_step` composes the estimator, the controller and the allocator into what the
flight computer runs in each control period, measurement and reference in, actuator commands
out (the Omav's flight code, written as C by :mod:`omnispin.solvers.omav_flight_codegen`).

:func:`loop_step` composes the blocks, the sensors and the rigid body (7.1) into one step of
the control period (the controller and allocation once, then ``substeps`` RK4 steps with the
plant and the disturbance evaluated at each), the step Function that
:class:`omnispin.solvers.batch.BatchStep` compiles for batches of flights.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from typing import Any

import casadi as ca
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.omav import (
    N_ACTUATORS,
    N_ARMS,
    N_DECOMPOSED,
    N_PARAMETERS,
    N_STATES,
    STATE,
    WRENCH,
    Params,
    rk4,
)
from omnispin.symbolic.rotations import quaternion_to_rotation, rotation_exp, vee

__all__ = [
    "ALLOCATION_STATUS",
    "ALLOCATOR_PARAMETERS",
    "ALLOCATOR_STATE",
    "CONTROLLER_PARAMETERS",
    "CONTROLLER_STATE",
    "ESTIMATE",
    "ESTIMATOR_PARAMETERS",
    "ESTIMATOR_STATE",
    "FlightStep",
    "GAINS",
    "LoopTiming",
    "MEASUREMENT",
    "NOISE",
    "RECORD",
    "REFERENCE",
    "loop_layouts",
    "flight_step",
    "geometric_controller",
    "identity_compensator",
    "loop_step",
    "mocap_imu_estimator",
    "mocap_sample",
    "pinv_allocator",
    "zero_disturbance",
]

#: A reference sample: position, velocity and acceleration in E, the reference attitude
#: ``R_D`` (D to E, column-major), ``omega_D`` and its derivative (in D).
REFERENCE = Layout(("p", 3), ("v", 3), ("a", 3), ("R", 9), ("omega", 3), ("omega_dot", 3))
#: The state estimate: position and velocity in E, attitude ``R`` (B to E, column-major) and
#: the measured body rates.
ESTIMATE = Layout(("p", 3), ("v", 3), ("R", 9), ("omega", 3))
#: The sensor data of one control step: gyro and accelerometer (body frame, specific force),
#: the latest motion-capture pose and whether it is new since the previous control step.
MEASUREMENT = Layout(("gyro", 3), ("accel", 3), ("mocap_p", 3), ("mocap_R", 9), "mocap_new")
#: Gains of (5.6)-(5.7) and the integral terms.
GAINS = Layout(
    "zeta_p", "omega_p", ("zeta_a", 3), ("omega_a", 3), "k_i_attitude", "k_i_position",
    "integral_limit",
)  # fmt: skip
#: Parameters of :func:`geometric_controller`.
CONTROLLER_PARAMETERS = Layout(("vehicle", N_PARAMETERS), ("gains", GAINS.size), "dt")
#: State of :func:`geometric_controller`: the integrated position and attitude errors.
CONTROLLER_STATE = Layout(("position_integral", 3), ("attitude_integral", 3))
#: Parameters of :func:`mocap_imu_estimator`.
ESTIMATOR_PARAMETERS = Layout("alpha", "beta", "dt", "dt_mocap", "gravity")
#: State of :func:`mocap_imu_estimator`: position, velocity and attitude predicted to the
#: next control step.
ESTIMATOR_STATE = Layout(("p", 3), ("v", 3), ("R", 9))
#: Parameters of :func:`pinv_allocator`: the pseudo-inverse ``A^+`` (12 x 6, column-major)
#: and ``A`` (6 x 12) of the decomposed map, the bounds, the tilt change allowed per control
#: step and whether that rate limit is on (1) or off (0).
ALLOCATOR_PARAMETERS = Layout(
    ("pinv", N_DECOMPOSED * 6), ("matrix", 6 * N_DECOMPOSED), "thrust_min", "thrust_max",
    "tilt_min", "tilt_max", "tilt_reach", "rate_limit",
)  # fmt: skip
#: State of :func:`pinv_allocator`: the previous tilt command and whether there is one.
ALLOCATOR_STATE = Layout(("tilt", N_ARMS), "started")
#: Bits of an allocation status code.
ALLOCATION_STATUS = {"saturated": 1, "rate_limited": 2, "infeasible": 4}
#: Standard deviations of the sensors (motion-capture position and attitude, gyro, accel).
NOISE = Layout("position", "attitude", "gyro", "accel")
#: The standard normals ``w`` of one loop step: the IMU's (gyro, accel) and those of the
#: motion-capture sample taken in it (position, attitude; see :func:`mocap_sample`).
_STEP_NOISE = Layout(("gyro", 3), ("accel", 3), ("mocap", 6))
#: The standard normals and the standard deviations of one motion-capture sample.
_MOCAP_NORMALS = Layout(("position", 3), ("attitude", 3))
_MOCAP_STD = Layout("position", "attitude")
#: Relative tolerance on the wrench error for an exact allocation (as in
#: :data:`omnispin.solvers.allocation.EXACT_TOL`).
EXACT_TOL = 1e-6


def _rotation(vec9: ca.SX) -> ca.SX:
    return ca.reshape(vec9, 3, 3)


@cache
def geometric_controller() -> ca.Function:
    """The nominal full-pose controller (5.4)-(5.7): ``(reference, estimate) -> W_des^B``.

    Translation (5.6) with feedforward of the reference acceleration::

        a_cmd = a_des - 2 zeta_p omega_p e_p_dot - omega_p^2 (e_p + k_I,p int e_p)
        F_des^E = m (a_cmd + ||g|| e_z),   F_des^B = R^T F_des^E

    Attitude (5.7), per body axis, with feedforward of the reference angular acceleration::

        omega_dot_cmd = R^T R_D omega_D_dot - omega x (R^T R_D omega_D)
                        - 2 zeta_a omega_a e_omega - omega_a^2 (e_R + k_I,a int e_R)
        M_des^B = I omega_dot_cmd + omega x I omega

    with ``e_R = 1/2 (R_D^T R - R^T R_D)^vee`` (5.4) and ``e_omega = omega - R^T R_D omega_D``
    (5.5). The integrals (state :data:`CONTROLLER_STATE`) are clipped to
    ``+-integral_limit``. Parameters :data:`CONTROLLER_PARAMETERS`.

    Examples
    --------
    On the pitching trajectory at 2 s the reference rests at the origin, pitched by 0.34 rad
    and turning. An estimate on the reference gets the feedforward wrench: the weight
    ``m ||g||`` seen in the pitched body frame and ``M = I omega_dot_D + omega x I omega``:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import ControllerGains, OmavParams, trajectory
    >>> omav = OmavParams.reference()
    >>> params = CONTROLLER_PARAMETERS.pack(vehicle=omav.vector(),
    ...                                     gains=ControllerGains().vector(), dt=0.004)
    >>> ref = trajectory("pitch").sample(2.0)
    >>> est = ESTIMATE.pack(p=ref.position, v=ref.velocity, R=ref.rotation.ravel(order="F"),
    ...                     omega=ref.omega)
    >>> W, state = geometric_controller()(ref.vector(), est, np.zeros(6), params)
    >>> W = np.asarray(W).ravel()
    >>> (W.round(3) + 0.0).tolist(), round(float(np.linalg.norm(W[:3])), 6)
    ([-13.256, 0.0, 36.933, 0.0, 0.047, 0.0], 39.24)
    >>> I, w = omav.inertia, ref.omega
    >>> bool(np.allclose(W[3:], I @ ref.omega_dot + np.cross(w, I @ w)))
    True

    Level hover 0.1 m below the reference: (5.6) adds ``m omega_p^2 e_p`` to the lift
    (``4 * 3.5^2 * 0.1 = 4.9`` N) and the position error starts to integrate:

    >>> level = trajectory("pitch").sample(0.0)
    >>> est = ESTIMATE.pack(p=[0.0, 0.0, -0.1], v=np.zeros(3), R=np.eye(3), omega=np.zeros(3))
    >>> W, state = geometric_controller()(level.vector(), est, np.zeros(6), params)
    >>> (np.asarray(W).ravel().round(6) + 0.0).tolist()
    [0.0, 0.0, 44.14, 0.0, 0.0, 0.0]
    >>> CONTROLLER_STATE.split(np.asarray(state).ravel())["position_integral"].round(6).tolist()
    [0.0, 0.0, -0.0004]
    """
    ref = ca.SX.sym("reference", REFERENCE.size)
    est = ca.SX.sym("estimate", ESTIMATE.size)
    state = ca.SX.sym("state", CONTROLLER_STATE.size)
    params = ca.SX.sym("params", CONTROLLER_PARAMETERS.size)
    r, e = REFERENCE.split(ref), ESTIMATE.split(est)
    c = CONTROLLER_PARAMETERS.split(params)
    g = GAINS.split(c["gains"])
    s = CONTROLLER_STATE.split(state)
    par = Params(c["vehicle"])
    dt, limit = c["dt"], g["integral_limit"]

    def clip(v: ca.SX) -> ca.SX:
        return ca.fmin(ca.fmax(v, -limit), limit)

    e_p = e["p"] - r["p"]
    e_v = e["v"] - r["v"]
    position_integral = clip(s["position_integral"] + e_p * dt)
    wp = g["omega_p"]
    a_cmd = (
        r["a"]
        - 2.0 * g["zeta_p"] * wp * e_v
        - wp**2 * (e_p + g["k_i_position"] * position_integral)
    )
    rot, rot_ref = _rotation(e["R"]), _rotation(r["R"])
    force_e = par.mass * (a_cmd + ca.vertcat(0, 0, par.gravity))
    force_b = ca.mtimes(rot.T, force_e)
    err = ca.mtimes(rot_ref.T, rot)
    e_r = 0.5 * vee(err - err.T)
    relative = ca.mtimes(rot.T, rot_ref)
    omega = e["omega"]
    omega_ref_b = ca.mtimes(relative, r["omega"])
    e_w = omega - omega_ref_b
    attitude_integral = clip(s["attitude_integral"] + e_r * dt)
    wa = g["omega_a"]
    omega_dot_cmd = (
        ca.mtimes(relative, r["omega_dot"])
        - ca.cross(omega, omega_ref_b)
        - 2.0 * g["zeta_a"] * wa * e_w
        - wa**2 * (e_r + g["k_i_attitude"] * attitude_integral)
    )
    inertia = par.inertia
    torque_b = ca.mtimes(inertia, omega_dot_cmd) + ca.cross(omega, ca.mtimes(inertia, omega))
    return ca.Function(
        "omav_geometric_controller",
        [ref, est, state, params],
        [ca.vertcat(force_b, torque_b), ca.vertcat(position_integral, attitude_integral)],
        ["reference", "estimate", "state", "params"],
        ["W_des", "state_next"],
    )


@cache
def mocap_imu_estimator() -> ca.Function:
    """Pose from motion capture fused with the IMU: ``measurement -> estimate``.

    The state (:data:`ESTIMATOR_STATE`) holds the pose predicted to this control step. When a
    new motion-capture sample arrived, its attitude replaces the predicted one and the
    position and velocity are corrected by the fixed-gain (alpha-beta) filter
    ``p += alpha r``, ``v += beta r / dt_mocap`` with ``r = p_mocap - p``. The estimate is
    that pose with the measured body rates. The pose is then dead-reckoned to the next
    control step with the measured specific force ``a^E = R f - ||g|| e_z`` and the measured
    rates ``R <- R exp([omega dt x])``. Parameters :data:`ESTIMATOR_PARAMETERS`.

    Examples
    --------
    At rest at the origin, a new motion-capture sample 0.1 m along x: the position moves by
    ``alpha r = 0.04`` m, the velocity by ``beta r / dt_mocap = 1`` m/s, and the prediction
    to the next control step moves on at that velocity and yaws by ``omega_z dt``:

    >>> import numpy as np
    >>> params = ESTIMATOR_PARAMETERS.pack(alpha=0.4, beta=0.1, dt=0.004, dt_mocap=0.01,
    ...                                    gravity=9.81)
    >>> state = ESTIMATOR_STATE.pack(p=np.zeros(3), v=np.zeros(3), R=np.eye(3))
    >>> meas = MEASUREMENT.pack(gyro=[0.0, 0.0, 0.5], accel=[0.0, 0.0, 9.81],
    ...                         mocap_p=[0.1, 0.0, 0.0], mocap_R=np.eye(3), mocap_new=1)
    >>> estimate, state_next = mocap_imu_estimator()(meas, state, params)
    >>> e = ESTIMATE.split(np.asarray(estimate).ravel())
    >>> e["p"].round(12).tolist(), e["v"].round(12).tolist(), e["omega"].tolist()
    ([0.04, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.5])
    >>> n = ESTIMATOR_STATE.split(np.asarray(state_next).ravel())
    >>> R = n["R"].reshape(3, 3, order="F")
    >>> n["p"].round(12).tolist(), round(float(np.arctan2(R[1, 0], R[0, 0])), 12)
    ([0.044, 0.0, 0.0], 0.002)

    Without a new sample the estimate is the predicted state:

    >>> old = MEASUREMENT.pack(gyro=np.zeros(3), accel=[0.0, 0.0, 9.81],
    ...                        mocap_p=[0.1, 0.0, 0.0], mocap_R=np.eye(3), mocap_new=0)
    >>> estimate, _ = mocap_imu_estimator()(old, state_next, params)
    >>> bool(np.allclose(ESTIMATE.split(np.asarray(estimate).ravel())["p"], n["p"]))
    True
    """
    meas = ca.SX.sym("measurement", MEASUREMENT.size)
    state = ca.SX.sym("state", ESTIMATOR_STATE.size)
    params = ca.SX.sym("params", ESTIMATOR_PARAMETERS.size)
    m, s = MEASUREMENT.split(meas), ESTIMATOR_STATE.split(state)
    c = ESTIMATOR_PARAMETERS.split(params)
    new = m["mocap_new"]
    residual = m["mocap_p"] - s["p"]
    p = ca.if_else(new, s["p"] + c["alpha"] * residual, s["p"])
    v = ca.if_else(new, s["v"] + c["beta"] * residual / c["dt_mocap"], s["v"])
    rot_vec = ca.if_else(new, m["mocap_R"], s["R"])
    estimate = ESTIMATE.vertcat({"p": p, "v": v, "R": rot_vec, "omega": m["gyro"]})
    dt = c["dt"]
    rot = _rotation(rot_vec)
    accel_e = ca.mtimes(rot, m["accel"]) - ca.vertcat(0, 0, c["gravity"])
    p_next = p + v * dt + 0.5 * accel_e * dt**2
    v_next = v + accel_e * dt
    rot_next = ca.mtimes(rot, rotation_exp(m["gyro"] * dt))
    return ca.Function(
        "omav_mocap_imu_estimator",
        [meas, state, params],
        [estimate, ca.vertcat(p_next, v_next, ca.vec(rot_next))],
        ["measurement", "state", "params"],
        ["estimate", "state_next"],
    )


@cache
def pinv_allocator() -> ca.Function:
    """The allocation ``u_cmd = sat(n(W_cmd))`` of (5.8): ``W_cmd -> (u, status)``.

    ``v = A^+ W_cmd`` in the decomposed forces (two per arm); each arm's tilt is
    ``atan2(v_2i+1, v_2i)`` and its thrust ``||(v_2i, v_2i+1)||``, split equally between the
    coaxial pair; ``sat`` clips the thrusts and tilts to their bounds and, when the rate
    limit is on, the tilt change since the previous command to ``tilt_reach`` (the servo
    rate limit times the control period). The status code has the bits of
    :data:`ALLOCATION_STATUS`: ``saturated`` when the commanded wrench is not achieved (the
    decomposed map's error exceeds ``EXACT_TOL * max(1, ||W_cmd||)``), ``rate_limited``
    when the rate limit changed a tilt. Parameters :data:`ALLOCATOR_PARAMETERS`, state
    :data:`ALLOCATOR_STATE`.

    Examples
    --------
    The block of :class:`omnispin.solvers.allocation.PinvAllocator` reproduces a feasible
    wrench through the actuation map ``h(u)`` (5.2), with status 0; its state keeps the
    tilts:

    >>> import numpy as np
    >>> from omnispin.solvers.allocation import PinvAllocator
    >>> from omnispin.symbolic.omav import actuation_map
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> block = PinvAllocator(omav).casadi_block()
    >>> W = np.array([1.0, -0.5, 40.0, 0.1, 0.0, 0.05])
    >>> u, status, state_next = pinv_allocator()(W, block.state0, block.params)
    >>> bool(np.allclose(np.asarray(actuation_map()(u, omav.vector())).ravel(), W)), int(status)
    (True, 0)
    >>> bool(np.array_equal(np.asarray(state_next).ravel(), np.r_[np.asarray(u)[12:, 0], 1]))
    True

    200 N of lift is beyond the twelve 8 N rotors (``saturated``); with a control period of
    4 ms, a tilt may change by at most ``4.8 rad/s * 0.004 s`` once there is a previous
    command (``rate_limited`` as well):

    >>> u, status, _ = pinv_allocator()([0, 0, 200.0, 0, 0, 0], block.state0, block.params)
    >>> np.asarray(u).ravel()[:12].tolist() == [8.0] * 12, int(status)
    (True, 1)
    >>> limited = PinvAllocator(omav, dt=0.004).casadi_block()
    >>> previous = ALLOCATOR_STATE.pack(tilt=np.zeros(6), started=1)
    >>> u, status, _ = pinv_allocator()([10.0, 0, 40.0, 0, 0, 0], previous, limited.params)
    >>> round(float(np.abs(np.asarray(u)[12:]).max()), 9), int(status)  # saturated | rate_limited
    (0.0192, 3)
    """
    wrench = ca.SX.sym("W_cmd", 6)
    state = ca.SX.sym("state", ALLOCATOR_STATE.size)
    params = ca.SX.sym("params", ALLOCATOR_PARAMETERS.size)
    c = ALLOCATOR_PARAMETERS.split(params)
    s = ALLOCATOR_STATE.split(state)
    v = ca.mtimes(ca.reshape(c["pinv"], N_DECOMPOSED, 6), wrench)
    thrusts, tilts = [], []
    for i in range(N_ARMS):
        half = 0.5 * ca.norm_2(v[2 * i : 2 * i + 2])
        thrusts += [ca.fmin(ca.fmax(half, c["thrust_min"]), c["thrust_max"])] * 2
        tilt = ca.atan2(v[2 * i + 1], v[2 * i])
        tilts.append(ca.fmin(ca.fmax(tilt, c["tilt_min"]), c["tilt_max"]))
    tilt = ca.vertcat(*tilts)
    reach = c["tilt_reach"]
    limited = s["tilt"] + ca.fmin(ca.fmax(tilt - s["tilt"], -reach), reach)
    active = ca.logic_and(c["rate_limit"], s["started"])
    tilt_out = ca.if_else(active, limited, tilt)
    rate_limited = ca.logic_and(active, ca.mmax(ca.fabs(limited - tilt)) > 1e-12)
    thrust = ca.vertcat(*thrusts)
    arm_thrust = thrust[0::2] + thrust[1::2]
    v_out = ca.vertcat(
        *(ca.vertcat(arm_thrust[i] * ca.cos(tilt_out[i]), arm_thrust[i] * ca.sin(tilt_out[i]))
          for i in range(N_ARMS))
    )  # fmt: skip
    error = ca.norm_2(ca.mtimes(ca.reshape(c["matrix"], 6, N_DECOMPOSED), v_out) - wrench)
    saturated = error > EXACT_TOL * ca.fmax(1.0, ca.norm_2(wrench))
    status = ALLOCATION_STATUS["saturated"] * saturated
    status += ALLOCATION_STATUS["rate_limited"] * rate_limited
    u = ca.vertcat(thrust, tilt_out)
    return ca.Function(
        "omav_pinv_allocator",
        [wrench, state, params],
        [u, status, ca.vertcat(tilt_out, 1)],
        ["W_cmd", "state", "params"],
        ["u", "status", "state_next"],
    )


@cache
def identity_compensator() -> ca.Function:
    """The compensator that passes the desired wrench on, ``W_cmd = W_des``.

    Examples
    --------
    Any estimate and time; no state and no parameters:

    >>> import numpy as np
    >>> W_des = [1.0, -2.0, 40.0, 0.1, 0.2, -0.3]
    >>> W_cmd, state_next = identity_compensator()(W_des, np.ones(ESTIMATE.size), 0.5, [], [])
    >>> np.asarray(W_cmd).ravel().tolist() == W_des, state_next.shape
    (True, (0, 1))
    """
    wrench = ca.SX.sym("W_des", 6)
    est = ca.SX.sym("estimate", ESTIMATE.size)
    t = ca.SX.sym("t")
    state = ca.SX.sym("state", 0)
    params = ca.SX.sym("params", 0)
    return ca.Function(
        "omav_identity_compensator",
        [wrench, est, t, state, params],
        [wrench, state],
        ["W_des", "estimate", "t", "state", "params"],
        ["W_cmd", "state_next"],
    )


@cache
def zero_disturbance() -> ca.Function:
    """No external wrench, ``w_dist = 0``.

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.symbolic.omav import STATE
    >>> x = STATE.pack(p=np.ones(3), v=np.ones(3), q=[1, 0, 0, 0], omega=np.ones(3))
    >>> w_dist, state_next = zero_disturbance()(3.0, x, [], [])
    >>> np.asarray(w_dist).ravel().tolist(), state_next.shape
    ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], (0, 1))
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", N_STATES)
    state = ca.SX.sym("state", 0)
    params = ca.SX.sym("params", 0)
    return ca.Function(
        "omav_zero_disturbance",
        [t, x, state, params],
        [ca.SX.zeros(6), state],
        ["t", "x", "state", "params"],
        ["w_dist", "state_next"],
    )


@cache
def mocap_sample() -> ca.Function:
    """A motion-capture pose of ``x``: ``(p + s_p n_p, R exp([s_R n_R x]))``.

    Inputs ``x``, the standard normals ``n`` (layout :data:`_MOCAP_NORMALS`: position,
    attitude) and the standard deviations ``s`` (layout :data:`_MOCAP_STD`: position [m],
    attitude [rad]); outputs ``p`` and ``R`` (column-major).

    Examples
    --------
    Without noise the sample is the true pose ``(p, R(q))``; with noise the position moves
    by ``s_p n_p``, and the attitude by the rotation ``s_R n_R`` (here 0.01 rad about body z),
    so ``R`` stays a rotation matrix:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.symbolic.rotations import quaternion_to_rotation
    >>> q = [np.cos(0.2), 0.0, np.sin(0.2), 0.0]  # pitched by 0.4 rad
    >>> x = STATE.pack(p=[1.0, 2.0, 3.0], v=np.zeros(3), q=q, omega=np.zeros(3))
    >>> R_q = np.asarray(quaternion_to_rotation(ca.DM(q)))
    >>> p, R = mocap_sample()(x, np.ones(6), [0.0, 0.0])
    >>> R = np.asarray(R).reshape(3, 3, order="F")  # column-major
    >>> np.asarray(p).ravel().tolist(), bool(np.allclose(R, R_q))
    ([1.0, 2.0, 3.0], True)
    >>> p, R = mocap_sample()(x, [1.0, -1.0, 0.0, 0.0, 0.0, 1.0], [0.002, 0.01])
    >>> R = np.asarray(R).reshape(3, 3, order="F")
    >>> dR = R_q.T @ R  # the attitude noise, in the body frame
    >>> np.asarray(p).ravel().round(12).tolist(), round(float(np.arctan2(dR[1, 0], dR[0, 0])), 12)
    ([1.002, 1.998, 3.0], 0.01)
    >>> bool(np.allclose(R.T @ R, np.eye(3)))
    True
    """
    x = ca.SX.sym("x", N_STATES)
    n = ca.SX.sym("n", _MOCAP_NORMALS.size)
    s = ca.SX.sym("s", _MOCAP_STD.size)
    normals, std = _MOCAP_NORMALS.split(n), _MOCAP_STD.split(s)
    p = x[STATE["p"]] + std["position"] * normals["position"]
    rot = ca.mtimes(quaternion_to_rotation(x[STATE["q"]]),
                    rotation_exp(std["attitude"] * normals["attitude"]))  # fmt: skip
    return ca.Function("omav_mocap_sample", [x, n, s], [p, ca.vec(rot)], ["x", "n", "s"],
                       ["p", "R"])  # fmt: skip


#: The blocks of one control period, in the order they are called.
_PERIOD_ROLES = ("estimator", "controller", "compensator", "allocator")


def _estimate_and_control(
    blocks: Mapping[str, ca.Function], meas: ca.SX | ca.MX, ref: ca.SX | ca.MX,
    states: Mapping[str, Any], params: Mapping[str, Any],
) -> dict[str, Any]:  # fmt: skip
    """The first half of a control period: the estimator, then the controller.

    The measurement to the estimator, the reference and the estimate to the controller;
    returns ``estimate``, ``W_des`` and the two blocks' next states by role.
    """
    estimate, est_state = blocks["estimator"](meas, states["estimator"], params["estimator"])
    wrench_des, ctrl_state = blocks["controller"](ref, estimate, states["controller"],
                                                  params["controller"])  # fmt: skip
    return {"estimate": estimate, "W_des": wrench_des, "estimator": est_state,
            "controller": ctrl_state}  # fmt: skip


def _allocate(
    blocks: Mapping[str, ca.Function], wrench_cmd: ca.SX | ca.MX, states: Mapping[str, Any],
    params: Mapping[str, Any],
) -> dict[str, Any]:  # fmt: skip
    """The second half: the wrench command to the allocator; ``u``, ``status``, its state."""
    u, status, alloc_state = blocks["allocator"](wrench_cmd, states["allocator"],
                                                 params["allocator"])  # fmt: skip
    return {"u": u, "status": status, "allocator": alloc_state}


def _control_period(
    blocks: Mapping[str, ca.Function], meas: ca.SX | ca.MX, ref: ca.SX | ca.MX,
    t: ca.SX | ca.MX | float, states: Mapping[str, Any], params: Mapping[str, Any],
) -> dict[str, Any]:  # fmt: skip
    """The blocks of one control period, as :func:`loop_step` calls them.

    The halves :func:`flight_step` generates as C, with the compensator between them: its
    ``W_des`` through the compensator to the allocator. Returns the expressions
    ``estimate``, ``W_des``, ``W_cmd``, ``u``, ``status`` and each block's next state by its
    role.
    """
    first = _estimate_and_control(blocks, meas, ref, states, params)
    wrench_cmd, comp_state = blocks["compensator"](first["W_des"], first["estimate"], t,
                                                   states["compensator"],
                                                   params["compensator"])  # fmt: skip
    return {**first, "W_cmd": wrench_cmd, "compensator": comp_state,
            **_allocate(blocks, wrench_cmd, states, params)}


@dataclass(frozen=True)
class FlightStep:
    """The flight computer's part of the Omav's control step and the layouts of its vectors.

    Attributes
    ----------
    function
        SX Function ``(measurement, reference, state, params) -> (u, status, W_des,
        state_next, estimate)`` (:func:`flight_step`).
    control
        Its first half, ``(measurement, reference, state, params) -> (W_des, estimate,
        state_next)``: the estimator and the controller (``state_next`` has their next states,
        the rest of ``state`` as it was).
    allocate
        Its second half, ``(W_cmd, state, params) -> (u, status, state_next)``: the allocator
        of a wrench command (``W_des`` or a compensated one, (5.15)), its next state and the
        commands in ``state_next``.
    state
        Layout of ``state``: the ``estimator``'s, ``controller``'s and ``allocator``'s states
        and ``u``, the actuator commands sent last.
    params
        Layout of ``params``: the ``estimator``'s, ``controller``'s and ``allocator``'s
        parameters.

    Examples
    --------
    >>> flight = flight_step()
    >>> flight.state
    Layout(estimator:15, controller:6, allocator:7, u:18)
    >>> flight.params
    Layout(estimator:5, controller:28, allocator:150)
    """

    function: ca.Function
    control: ca.Function
    allocate: ca.Function
    state: Layout
    params: Layout


@cache
def flight_step(
    estimator: ca.Function | None = None,
    controller: ca.Function | None = None,
    allocator: ca.Function | None = None,
) -> FlightStep:
    """What the Omav's flight computer computes in one control period.

    The estimator (default :func:`mocap_imu_estimator`) is fed the measurement
    (:data:`MEASUREMENT`), the controller (default :func:`geometric_controller`, (5.4)-(5.7))
    the reference (:data:`REFERENCE`) and the estimate, and the allocator (default
    :func:`pinv_allocator`, (5.8)) its desired wrench ``W_des``: the halves of
    :func:`loop_step`'s control period without the compensator. The halves are Functions of
    their own (:attr:`FlightStep.control`, :attr:`FlightStep.allocate`), so that a
    compensation (5.15) fits between them (the GP compensation has its own generated solver,
    :mod:`omnispin.solvers.compensation_codegen`).
    Outputs ``(u, status, W_des, state_next, estimate)`` (the estimate of this period,
    :data:`ESTIMATE`); the state keeps the commands ``u`` sent, which the C holds when an input
    is not finite.

    Parameters
    ----------
    estimator, controller, allocator
        SX Functions of the blocks (the signals of the module's table, then ``state`` and
        ``params``), or ``None`` for the defaults.

    Examples
    --------
    At rest at the reference with the vehicle level, the controller asks for the weight and
    the allocation sends it exactly (status 0), the same thrust on every rotor:

    >>> import numpy as np
    >>> from omnispin.symbolic.omav import PARAMETERS, parameter_vector
    >>> from omnispin.toolbox.omav import OmavParams
    >>> from omnispin.toolbox.omav.blocks import resolve_blocks
    >>> from omnispin.toolbox.omav.control import Estimate
    >>> omav = OmavParams.reference()
    >>> rest = Estimate(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
    >>> blocks = resolve_blocks(omav, rest, dt_control=0.004, dt_mocap=0.01, allocation="pinv",
    ...                         rate_limit=True, filter_alpha=0.4, filter_beta=0.1,
    ...                         plant="nominal", plant_seed=0).casadi_blocks()
    >>> flight = flight_step()
    >>> state = flight.state.pack({r: blocks[r].state0 for r in ("estimator", "controller",
    ...                                                          "allocator")}, u=np.zeros(18))
    >>> params = flight.params.pack({r: blocks[r].params for r in ("estimator", "controller",
    ...                                                            "allocator")})
    >>> m = MEASUREMENT.pack(gyro=np.zeros(3), accel=[0, 0, omav.gravity], mocap_p=np.zeros(3),
    ...                      mocap_R=np.eye(3).ravel(), mocap_new=1)
    >>> r = REFERENCE.pack(p=np.zeros(3), v=np.zeros(3), a=np.zeros(3), R=np.eye(3).ravel(),
    ...                    omega=np.zeros(3), omega_dot=np.zeros(3))
    >>> u, status, w_des, state_next, estimate = (np.asarray(v).ravel()
    ...                                           for v in flight.function(m, r, state, params))
    >>> w_des.round(6).tolist(), int(status[0]), round(float(u[0]), 4)
    ([0.0, 0.0, 39.24, 0.0, 0.0, 0.0], 0, 3.27)
    >>> bool(np.array_equal(flight.state.split(state_next)["u"], u))
    True
    """
    blocks = {"estimator": estimator or mocap_imu_estimator(),
              "controller": controller or geometric_controller(),
              "allocator": allocator or pinv_allocator()}  # fmt: skip
    for role, f in blocks.items():
        if not f.is_a("SXFunction"):
            raise ValueError(f"the {role} block {f.name()!r} must be an SX Function")
    state = Layout(*((role, f.numel_in(f.n_in() - 2)) for role, f in blocks.items()),
                   ("u", N_ACTUATORS))  # fmt: skip
    params = Layout(*((role, f.numel_in(f.n_in() - 1)) for role, f in blocks.items()))
    meas = ca.SX.sym("measurement", MEASUREMENT.size)
    ref = ca.SX.sym("reference", REFERENCE.size)
    wrench_cmd = ca.SX.sym("W_cmd", WRENCH.size)
    x = ca.SX.sym("state", state.size)
    p = ca.SX.sym("params", params.size)
    xs, ps = state.split(x), params.split(p)
    first = _estimate_and_control(blocks, meas, ref, xs, ps)
    control = ca.Function(
        "omav_flight_control", [meas, ref, x, p],
        [first["W_des"], first["estimate"],
         state.vertcat({**xs, "estimator": first["estimator"],
                        "controller": first["controller"]})],
        ["measurement", "reference", "state", "params"], ["W_des", "estimate", "state_next"],
    )  # fmt: skip
    second = _allocate(blocks, wrench_cmd, xs, ps)
    allocate = ca.Function(
        "omav_flight_allocate", [wrench_cmd, x, p],
        [second["u"], second["status"],
         state.vertcat({**xs, "allocator": second["allocator"], "u": second["u"]})],
        ["W_cmd", "state", "params"], ["u", "status", "state_next"],
    )  # fmt: skip
    # the two halves composed without compensation, W_cmd = W_des
    w_des, estimate, x_half = control(meas, ref, x, p)
    u, status, x_next = allocate(w_des, x_half, p)
    function = ca.Function(
        "omav_flight_step", [meas, ref, x, p], [u, status, w_des, x_next, estimate],
        ["measurement", "reference", "state", "params"],
        ["u", "status", "W_des", "state_next", "estimate"],
    )  # fmt: skip
    return FlightStep(function, control, allocate, state, params)


@dataclass(frozen=True)
class LoopTiming:
    """Rates of the loop step.

    ``substeps`` RK4 steps of ``dt`` per control step, and one motion-capture sample every
    ``mocap_every`` RK4 steps.

    Examples
    --------
    RK4 at 1 kHz, the controller at 250 Hz and motion capture at 100 Hz; the simulation
    settings make the timing from their rates:

    >>> from omnispin.toolbox.omav import SimulationConfig
    >>> timing = LoopTiming(dt=0.001, substeps=4, mocap_every=10)
    >>> round(1 / (timing.substeps * timing.dt)), round(1 / (timing.mocap_every * timing.dt))
    (250, 100)
    >>> SimulationConfig(controller_rate_hz=500.0).timing
    LoopTiming(dt=0.001, substeps=2, mocap_every=10)
    """

    dt: float
    substeps: int
    mocap_every: int


#: The record ``y`` of one loop step (see :func:`loop_step`).
RECORD = Layout(
    ("x", N_STATES), ("p_ref", 3), ("R_ref", 9), ("W_des", 6), ("W_cmd", 6), ("u", N_ACTUATORS),
    ("W_true", 6), ("gyro", 3), ("accel", 3), "status",
)  # fmt: skip


def loop_layouts(blocks: Mapping[str, ca.Function], n_trajectory: int) -> tuple[Layout, Layout]:
    """The loop-state and flight-parameter layouts of a set of blocks (see :func:`loop_step`).

    Examples
    --------
    The default blocks' states and parameters take the widths of their layouts (the nominal
    plant has no state, the vehicle's parameter vector):

    >>> from omnispin.symbolic.omav_plant import nominal_plant
    >>> blocks = {"estimator": mocap_imu_estimator(), "controller": geometric_controller(),
    ...           "compensator": identity_compensator(), "allocator": pinv_allocator(),
    ...           "plant": nominal_plant(), "disturbance": zero_disturbance()}
    >>> loop, flight = loop_layouts(blocks, n_trajectory=0)
    >>> loop
    Layout(x:13, estimator:15, controller:6, compensator:0, allocator:7, plant:0,
    disturbance:0, mocap_p:3, mocap_R:9, mocap_new:1, accel_true:3)
    >>> [flight.width(n) for n in ("estimator", "controller", "allocator", "plant")]
    [5, 28, 150, 16]
    >>> (ESTIMATOR_PARAMETERS.size, CONTROLLER_PARAMETERS.size, ALLOCATOR_PARAMETERS.size)
    (5, 28, 150)
    """
    def state(name: str) -> int:
        f = blocks[name]
        return f.numel_in(f.n_in() - 2)

    def params(name: str) -> int:
        f = blocks[name]
        return f.numel_in(f.n_in() - 1)

    names = ("estimator", "controller", "compensator", "allocator", "plant", "disturbance")
    loop = Layout(
        ("x", N_STATES), *((n, state(n)) for n in names), ("mocap_p", 3), ("mocap_R", 9),
        "mocap_new", ("accel_true", 3),
    )  # fmt: skip
    flight = Layout(
        *((n, params(n)) for n in names), ("vehicle", N_PARAMETERS), ("noise", NOISE.size),
        ("trajectory", n_trajectory), "divergence_distance", "divergence_rate",
    )  # fmt: skip
    return loop, flight


def loop_step(
    blocks: Mapping[str, ca.Function], trajectory: ca.Function, timing: LoopTiming
) -> tuple[ca.Function, Layout, Layout]:
    """One control step of the Omav's closed loop: ``(x, p, w, k) -> (x_next, y, ok)``.

    Parameters
    ----------
    blocks
        The six blocks' Functions by name (``estimator``, ``controller``, ``compensator``,
        ``allocator``, ``plant``, ``disturbance``), with the signals of the module table.
        The controller's and plant's control period and step are in their parameters.
    trajectory
        ``(t, theta) -> (p, v, a, R_D, omega_D, omega_D_dot)``, the reference at time ``t``
        for the trajectory coefficients ``theta``.
    timing
        The RK4 step, the RK4 steps per control step and per motion-capture sample.

    Returns
    -------
    step, loop, flight
        The step Function (SX, or MX when a block is an MX Function) and the layouts of its
        state ``x`` and parameters ``p``. The
        noise ``w`` is the IMU's 6 normals (gyro, accel) of the control step followed by the
        6 normals (position, attitude) of the motion-capture sample taken in it, if any.
        The record ``y`` has the layout :data:`RECORD` (the rigid-body state and reference at
        the control step, the commands, the true wrench averaged over the control period,
        the measurements and the allocation status); ``ok`` is 0 once the vehicle is farther
        than ``divergence_distance`` from the reference or turns faster than
        ``divergence_rate``.

    The control step at tick ``k`` (time ``k * substeps * dt``): the measurement (gyro and
    accelerometer with noise, the latest motion-capture sample) goes to the estimator, the
    reference and the estimate to the controller, its ``W_des`` through the compensator to
    the allocator. Then ``substeps`` RK4 steps of (7.1) with the plant's wrench and the
    disturbance evaluated at the start of each; a motion-capture sample is taken after
    every ``mocap_every``-th RK4 step. The accelerometer reads the specific force of the
    last RK4 step, ``(F + f_dist) / m``.

    Examples
    --------
    The step of the default blocks of a flight along the pitching trajectory, which rests at
    the origin at first: hovering there without noise, the controller asks for the weight
    ``m g``, the allocation is exact and the vehicle stays where it was:

    >>> import numpy as np
    >>> from omnispin.symbolic.omav import STATE
    >>> from omnispin.toolbox.omav import OmavParams, SimulationConfig, trajectory
    >>> from omnispin.toolbox.omav.blocks import loop_blocks
    >>> omav, config, pitch = OmavParams.reference(), SimulationConfig(), trajectory("pitch")
    >>> blocks = loop_blocks(omav, pitch, config, plant="nominal").casadi_blocks()
    >>> step, loop, flight = loop_step({role: b.function for role, b in blocks.items()},
    ...                                pitch.loop_function(), config.timing)
    >>> step.name_in(), step.name_out()
    (['x', 'p', 'w', 'k'], ['x_next', 'y', 'ok'])
    >>> hover = STATE.pack(p=np.zeros(3), v=np.zeros(3), q=[1, 0, 0, 0], omega=np.zeros(3))
    >>> x = loop.pack({role: b.state0 for role, b in blocks.items()}, x=hover,
    ...               mocap_p=np.zeros(3), mocap_R=np.eye(3), mocap_new=1,
    ...               accel_true=[0, 0, omav.gravity])
    >>> p = flight.pack({role: b.params for role, b in blocks.items()}, vehicle=omav.vector(),
    ...                 noise=np.zeros(4), trajectory=pitch.theta, divergence_distance=10.0,
    ...                 divergence_rate=100.0)
    >>> x_next, y, ok = (np.asarray(v).ravel() for v in step(x, p, np.zeros(12), 0))
    >>> record = RECORD.split(y)
    >>> record["W_des"].round(6).tolist(), int(record["status"][0]), int(ok[0])  # m g = 39.24 N
    ([0.0, 0.0, 39.24, 0.0, 0.0, 0.0], 0, 1)
    >>> bool(np.allclose(loop.split(x_next)["x"], hover, atol=1e-12))
    True
    """
    loop, flight = loop_layouts(blocks, trajectory.numel_in(1))
    # SX (scalar expressions, for the lane-parallel kernel) unless a block is an MX Function,
    # whose matrix operations should stay matrix operations (e.g. a GP's training data).
    mx = any(not f.is_a("SXFunction") for f in blocks.values())
    sym = ca.MX if mx else ca.SX
    xl = sym.sym("x", loop.size)
    pf = sym.sym("p", flight.size)
    w = sym.sym("w", _STEP_NOISE.size)
    k = sym.sym("k")
    s, c = loop.split(xl), flight.split(pf)
    noise = NOISE.split(c["noise"])
    normals = _STEP_NOISE.split(w)
    dt, substeps, every = timing.dt, timing.substeps, timing.mocap_every
    t = k * (substeps * dt)
    x = s["x"]
    meas = MEASUREMENT.vertcat({
        "gyro": x[STATE["omega"]] + noise["gyro"] * normals["gyro"],
        "accel": s["accel_true"] + noise["accel"] * normals["accel"],
        "mocap_p": s["mocap_p"],
        "mocap_R": s["mocap_R"],
        "mocap_new": s["mocap_new"],
    })  # fmt: skip
    measured = MEASUREMENT.split(meas)
    ref = ca.vertcat(*trajectory(t, c["trajectory"]))
    period = _control_period(blocks, meas, ref, t, s, c)
    wrench_des, wrench_cmd, u = period["W_des"], period["W_cmd"], period["u"]
    plant_state, dist_state = s["plant"], s["disturbance"]
    mocap_p, mocap_r, mocap_new = s["mocap_p"], s["mocap_R"], 0
    wrench_sum = sym.zeros(6)
    accel_true = s["accel_true"]
    x_k = x
    par = Params(c["vehicle"])
    for j in range(substeps):
        wrench, plant_state = blocks["plant"](u, x, dt, plant_state, c["plant"])
        w_dist, dist_state = blocks["disturbance"](t + j * dt, x, dist_state, c["disturbance"])
        x = rk4(x, wrench, w_dist, c["vehicle"], dt)
        wrench_sum += wrench
        accel_true = (wrench[WRENCH["F"]] + w_dist[WRENCH["F"]]) / par.mass
        taken = ca.fmod(k * substeps + (j + 1), every) == 0
        p_m, r_m = mocap_sample()(
            x, normals["mocap"], _MOCAP_STD.vertcat(noise)
        )
        mocap_p = ca.if_else(taken, p_m, mocap_p)
        mocap_r = ca.if_else(taken, r_m, mocap_r)
        mocap_new = ca.if_else(taken, 1, mocap_new)
    ref_parts = REFERENCE.split(ref)
    distance = ca.norm_2(x[STATE["p"]] - ref_parts["p"])
    ok = ca.logic_and(
        distance < c["divergence_distance"], ca.norm_2(x[STATE["omega"]]) < c["divergence_rate"]
    )
    x_next = loop.vertcat({
        **{role: period[role] for role in _PERIOD_ROLES}, "x": x, "plant": plant_state,
        "disturbance": dist_state,
        "mocap_p": mocap_p, "mocap_R": mocap_r, "mocap_new": mocap_new,
        "accel_true": accel_true,
    })  # fmt: skip
    y = RECORD.vertcat({
        "x": x_k, "p_ref": ref_parts["p"], "R_ref": ref_parts["R"], "W_des": wrench_des,
        "W_cmd": wrench_cmd, "u": u, "W_true": wrench_sum / substeps, "gyro": measured["gyro"],
        "accel": measured["accel"], "status": period["status"],
    })  # fmt: skip
    options = {} if mx else {"cse": True, "live_variables": False}
    step = ca.Function(
        "omav_loop_step", [xl, pf, w, k], [x_next, y, ok], ["x", "p", "w", "k"],
        ["x_next", "y", "ok"], options,
    )  # fmt: skip
    return step, loop, flight

