"""Batched nonlinear closed-loop simulation of the Monospinner (Part A, (4.1)-(4.8), (4.42)-(4.50)).

The plant is the full nonlinear model :func:`omnispin.symbolic.monospinner.inertial_dynamics`
(position, velocity, attitude quaternion of B relative to E, body rates, motor state (4.42)),
integrated with a fixed-step classical Runge-Kutta (RK4) scheme at the control period. One
control step (1 kHz) is one CasADi SX Function, :func:`closed_loop_step`:

1. **Measurement (4.47)-(4.48).** The inertial state is mapped to the controller's C/L-frame
   state (:func:`c_frame_state`): ``s^C = R^CE (s^E - s_ref)``, roll and pitch of ``R^CL``
   (4.17), body rates ``R^CB omega_BE^B`` and the motor force; deviations from the hover
   equilibrium (4.27) plus noise give the nine measurements ``z``.
2. **Kalman filter (4.49)** with the steady-state gain ``K_f`` of the controller design.
3. **Control law (4.44)-(4.45), (4.50).** ``u = -K_d x_hat`` (plus an optional integral term
   on the C-frame height, see :mod:`omnispin.toolbox.monospinner.flight`); the true command
   ``f_com = f_bar + u + w_act`` is saturated to ``[0, max_thrust]``.
4. **Plant.** One RK4 step of (4.1)-(4.8), (4.42) with ``f_com`` held (zero-order hold).

Yaw is not controlled (the reduced system (4.36)); roll and pitch of ``R^CL`` do not depend on
the L-frame's yaw, so the step needs no clock.

**Noise.** Gyro, motor-force and actuator noise are drawn at every control step. The
motion-capture channels (position, roll, pitch) get a new sample every
``control_rate / mocap_rate`` (20) steps, held in between (``mocap="hold"``, the default): the
50 Hz pose is propagated on board between frames with the 1 kHz gyro, whose integration error
over 20 ms is negligible, so the signal is current and the noise is a 50 Hz
sample-and-hold. This has the low-frequency spectral density ``std^2 / mocap_rate`` for which
the Kalman gain was designed (see :mod:`omnispin.toolbox.monospinner.control`). ``mocap="white"``
instead draws white noise of standard deviation ``sqrt(20) std`` at every step, exactly the
per-step model (4.47) of the filter design. The filter is fed the thrust command it sent,
after saturation (which equals ``-K_d x_hat`` of (4.49) whenever the command is not
saturated); it cannot know ``w_act``.

The noise is generated from counters, not from a stream: sample ``j`` of vehicle ``i`` at step
``k`` is a Box-Muller transform of a SplitMix64 hash of ``(key_i, k, j)`` (:func:`normals`).
A vehicle's trajectory therefore does not depend on how vehicles are batched, nor on how the
flight is split into calls.

**Speed.** The step Function is translated into lane-parallel C
(:mod:`omnispin.toolbox.monospinner.kernel`)
that evaluates 8 vehicles per vector instruction, loops over the control steps in C and over
vehicle blocks with OpenMP, so a Monte Carlo of many designs and vehicles is one call. The
same step can be evaluated by CasADi's virtual machine (``backend="casadi"``), which the
tests use to check the compiled kernel.

**Failures.** A trajectory whose state becomes non-finite, whose distance from the reference
exceeds ``divergence_distance`` or whose body rates exceed ``divergence_rate`` is stopped and
flagged (``alive == False``); it is a failure case, never an exception.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np
from omnispin.solvers.codegen import LANES, compile_library, simd_body
from omnispin.symbolic.monospinner import N_PARAMETERS, inertial_dynamics
from omnispin.symbolic.rotations import quaternion_to_rotation
from omnispin.toolbox.monospinner.control import MEASURED_STATES, ControllerDesign
from omnispin.toolbox.monospinner.params import MonospinnerParams
from scipy.spatial.transform import Rotation
from tqdm import tqdm

#: Plant states (:data:`omnispin.symbolic.monospinner.INERTIAL_STATES`).
N_PLANT = 14
#: Closed-loop state per vehicle: plant (14), filter estimate (12, order (4.58)), previous
#: thrust command deviation ``u[k-1]`` (1), integral of the C-frame height estimate (1).
N_LOOP = N_PLANT + 12 + 1 + 1
#: Standard normal samples per vehicle and control step: motion capture (3 position,
#: 2 attitude), gyro (3), motor force (1), actuator (1).
N_NOISE = 10
#: Layout of the controller vector of :func:`controller_vector`.
CONTROLLER_LAYOUT: tuple[tuple[str, int], ...] = (
    ("M", 144),  # (I - K_f C_d) A_d, column-major
    ("N", 12),  # (I - K_f C_d) B_d
    ("K_f", 108),  # column-major
    ("K", 12),  # state-feedback gain u = -K x_hat
    ("k_i", 1),  # gain of the integral state
    ("z_bar", 9),  # equilibrium measurement C_d x_bar
    ("R_CB", 9),  # column-major
    ("f_bar", 1),
    ("f_max", 1),
    ("dt", 1),
    ("std", 5),  # position, attitude, gyro, motor force, actuator per sample
)
N_CONTROLLER = sum(n for _, n in CONTROLLER_LAYOUT)

#: Height error [m] beyond which the optional integral state stops growing (anti-wind-up).
INTEGRAL_CLIP = 0.05

#: Default divergence limits: distance from the reference [m] and body-rate norm [rad/s].
DIVERGENCE_DISTANCE = 1e3
DIVERGENCE_RATE = 1e3


def _unpack(c: ca.SX) -> dict[str, ca.SX]:
    out, i = {}, 0
    for name, n in CONTROLLER_LAYOUT:
        out[name] = c[i : i + n]
        i += n
    return out


@cache
def c_frame_state() -> ca.Function:
    """Inertial state to the C/L-frame state (4.32), with the motor force appended.

    Inputs ``x`` (14, inertial), ``R_CB`` (3x3), ``psi_L`` (yaw of the L-frame relative to E,
    ``omega_bar t + psi_0``) and ``s_ref`` (3); output ``(s^C, v^C, phi, theta, psi, p, q, r,
    f_P)`` with ``R^CE = R^CB R^BE``, ``s^C = R^CE (s^E - s_ref)``, ``v^C = R^CE v^E``,
    ``(p, q, r) = R^CB omega_BE^B`` and the Euler angles of ``R^CL = R^CE (R^LE)^T``
    decomposed as ``R_x(phi) R_y(theta) R_z(psi)`` (4.17).
    """
    x = ca.SX.sym("x", N_PLANT)
    R_CB = ca.SX.sym("R_CB", 3, 3)
    psi_L = ca.SX.sym("psi_L")
    s_ref = ca.SX.sym("s_ref", 3)
    q = x[6:10] / ca.norm_2(x[6:10])
    R_CE = ca.mtimes(R_CB, quaternion_to_rotation(q).T)
    s_C = ca.mtimes(R_CE, x[0:3] - s_ref)
    v_C = ca.mtimes(R_CE, x[3:6])
    phi = ca.atan2(R_CE[1, 2], R_CE[2, 2])
    theta = -ca.asin(ca.fmin(ca.fmax(R_CE[0, 2], -1.0), 1.0))
    # R^CL[0, 0:2] = R^CE[0, :] R_z(psi_L)^T[:, 0:2] = (cos theta cos psi, cos theta sin psi)
    c, s = ca.cos(psi_L), ca.sin(psi_L)
    psi = ca.atan2(R_CE[0, 1] * c - R_CE[0, 0] * s, R_CE[0, 0] * c + R_CE[0, 1] * s)
    w_C = ca.mtimes(R_CB, x[10:13])
    out = ca.vertcat(s_C, v_C, phi, theta, psi, w_C, x[13])
    return ca.Function(
        "c_frame_state", [x, R_CB, psi_L, s_ref], [out], ["x", "R_CB", "psi_L", "s_ref"], ["y"]
    )


def rk4(f: ca.Function, x: ca.SX, u: ca.SX, p: ca.SX, dt: ca.SX | float) -> ca.SX:
    """One classical Runge-Kutta step of ``x' = f(x, u, p)`` with ``u`` held."""
    k1 = f(x, u, p)
    k2 = f(x + 0.5 * dt * k1, u, p)
    k3 = f(x + 0.5 * dt * k2, u, p)
    k4 = f(x + dt * k3, u, p)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@cache
def plant_step(drag_law: str = "norm") -> ca.Function:
    """Open-loop RK4 step of the plant (4.1)-(4.8), (4.42): ``(x, f_com, p, dt) -> x_next``."""
    f = inertial_dynamics(drag_law)
    x = ca.SX.sym("x", N_PLANT)
    u = ca.SX.sym("f_com")
    p = ca.SX.sym("p", N_PARAMETERS)
    dt = ca.SX.sym("dt")
    return ca.Function(
        "plant_rk4", [x, u, p, dt], [rk4(f, x, u, p, dt)], ["x", "f_com", "p", "dt"], ["x_next"]
    )


@cache
def closed_loop_step(drag_law: str = "norm") -> ca.Function:
    """One control step of the closed loop (4.47)-(4.50) and one RK4 step of the plant.

    Inputs: ``x`` (:data:`N_LOOP`: plant, filter estimate, previous command, integral state),
    ``p`` (vehicle parameters), ``c`` (controller, :data:`CONTROLLER_LAYOUT`), ``s_ref``
    (reference position in E) and ``w`` (:data:`N_NOISE` standard normal samples).
    Outputs: ``x_next`` and the saturated thrust command ``f_com`` that was applied.
    """
    x = ca.SX.sym("x", N_LOOP)
    p = ca.SX.sym("p", N_PARAMETERS)
    c = ca.SX.sym("c", N_CONTROLLER)
    s_ref = ca.SX.sym("s_ref", 3)
    w = ca.SX.sym("w", N_NOISE)
    k = _unpack(c)
    plant, x_hat, u_prev, integral = x[0:14], x[14:26], x[26], x[27]
    R_CB = ca.reshape(k["R_CB"], 3, 3)
    y = c_frame_state()(plant, R_CB, 0.0, s_ref)
    std = k["std"]
    noise = ca.vertcat(
        std[0] * w[0:3], std[1] * w[3:5], std[2] * w[5:8], std[3] * w[8]
    )  # (4.47)
    z = y[[0, 1, 2, 6, 7, 9, 10, 11, 12]] - k["z_bar"] + noise
    M = ca.reshape(k["M"], 12, 12)
    K_f = ca.reshape(k["K_f"], 12, 9)
    x_hat_new = ca.mtimes(M, x_hat) + k["N"] * u_prev + ca.mtimes(K_f, z)  # (4.49)
    # Integral of the C-frame height estimate, with the error clipped against wind-up.
    height_error = ca.fmin(ca.fmax(x_hat_new[2], -INTEGRAL_CLIP), INTEGRAL_CLIP)
    integral_new = integral + k["dt"] * height_error
    u = -ca.dot(k["K"], x_hat_new) - k["k_i"] * integral_new  # (4.44)
    f_max = k["f_max"]
    f_sent = ca.fmin(ca.fmax(k["f_bar"] + u, 0.0), f_max)
    f_com = ca.fmin(ca.fmax(k["f_bar"] + u + std[4] * w[9], 0.0), f_max)  # (4.45), (4.50)
    plant_new = rk4(inertial_dynamics(drag_law), plant, f_com, p, k["dt"])
    x_next = ca.vertcat(plant_new, x_hat_new, f_sent - k["f_bar"], integral_new)
    return ca.Function(
        "monospinner_closed_loop_step",
        [x, p, c, s_ref, w],
        [x_next, f_com],
        ["x", "p", "c", "s_ref", "w"],
        ["x_next", "f_com"],
        {"cse": True, "live_variables": False},
    )


def controller_vector(
    design: ControllerDesign,
    noise: bool = True,
    mocap: str = "hold",
    gain: np.ndarray | None = None,
    integral_gain: float = 0.0,
) -> np.ndarray:
    """Pack a controller design into the vector ``c`` of :func:`closed_loop_step`.

    Parameters
    ----------
    design
        LQR, Kalman filter and noise model
        (:func:`omnispin.toolbox.monospinner.control.design_controller`).
    noise
        ``False`` sets every noise standard deviation to zero.
    mocap
        ``"hold"`` (50 Hz samples held) or ``"white"`` (per-step white noise of standard
        deviation ``sqrt(control_rate / mocap_rate)`` times the 50 Hz one), see the module
        docstring.
    gain, integral_gain
        State-feedback gain (default ``design.K_d``) and the gain of the integral of the
        C-frame height estimate (default 0: pure LQR (4.44)).
    """
    if mocap not in ("hold", "white"):
        raise ValueError(f"mocap must be 'hold' or 'white', got {mocap!r}")
    lin = design.lin
    C_d = design.C_d
    I_KC = np.eye(12) - design.K_f @ C_d
    x_bar = np.concatenate([np.delete(lin.x_bar, 8), [design.f_bar]])  # order (4.58)
    nm = design.noise
    inflate = np.sqrt(nm.rate_ratio) if mocap == "white" else 1.0
    std = np.array(
        [
            nm.position_std_m * inflate,
            nm.attitude_std_rad * inflate,
            nm.gyro_std_rad_s,
            nm.motor_force_std_N,
            nm.actuator_std_N,
        ]
    )
    parts = {
        "M": (I_KC @ design.A_d).ravel(order="F"),
        "N": (I_KC @ design.B_d).ravel(),
        "K_f": design.K_f.ravel(order="F"),
        "K": np.asarray(design.K_d if gain is None else gain, dtype=float).ravel(),
        "k_i": [integral_gain],
        "z_bar": x_bar[list(MEASURED_STATES)],
        "R_CB": lin.R_CB.ravel(order="F"),
        "f_bar": [design.f_bar],
        "f_max": [design.max_thrust],
        "dt": [design.dt],
        "std": std if noise else np.zeros(5),
    }
    return np.concatenate([np.asarray(parts[name], dtype=float) for name, _ in CONTROLLER_LAYOUT])


# --------------------------------------------------------------------------------------------
# Converters between the inertial state and the C/L-frame state


def to_c_frame(
    x: np.ndarray,
    design_or_R_CB: ControllerDesign | np.ndarray,
    psi_L: float | np.ndarray = 0.0,
    s_ref: np.ndarray | None = None,
) -> np.ndarray:
    """C/L-frame states (4.32) plus ``f_P`` of inertial states ``x`` (14 x N) -> (13 x N).

    ``psi_L`` is the L-frame yaw ``omega_bar t + psi_0`` (scalar or per column).
    """
    x = np.asarray(x, dtype=float).reshape(N_PLANT, -1)
    if isinstance(design_or_R_CB, ControllerDesign):
        design_or_R_CB = design_or_R_CB.lin.R_CB
    R_CB = design_or_R_CB
    n = x.shape[1]
    s_ref = np.zeros((3, n)) if s_ref is None else np.broadcast_to(
        np.asarray(s_ref, float).reshape(3, -1), (3, n)
    )
    psi = np.broadcast_to(np.asarray(psi_L, dtype=float).reshape(1, -1), (1, n))
    f = c_frame_state().map(n)
    return np.asarray(f(x, np.tile(R_CB, (1, n)), psi, s_ref))


def from_c_frame(
    y: np.ndarray,
    R_CB: np.ndarray,
    psi_L: float | np.ndarray = 0.0,
    s_ref: np.ndarray | None = None,
) -> np.ndarray:
    """Inverse of :func:`to_c_frame`: C/L-frame states (13 x N) -> inertial states (14 x N).

    ``R^CL = R_x(phi) R_y(theta) R_z(psi)`` (4.17), ``R^CE = R^CL R_z(psi_L)``,
    ``R^EB = (R^CE)^T R^CB``; positions and velocities are
    rotated back with ``R^EC``, body rates with ``R^BC``.
    """
    y = np.asarray(y, dtype=float).reshape(13, -1)
    n = y.shape[1]
    s_ref = np.zeros((3, n)) if s_ref is None else np.broadcast_to(
        np.asarray(s_ref, float).reshape(3, -1), (3, n)
    )
    psi_L = np.broadcast_to(np.asarray(psi_L, dtype=float).ravel(), (n,))
    phi, theta, psi = y[6], y[7], y[8]
    # Passive elementary rotations (4.18)-(4.20) equal the transposed active ones.
    R_LC = Rotation.from_euler("ZYX", np.column_stack([psi, theta, phi])).as_matrix()
    R_EL = Rotation.from_euler("Z", psi_L[:, None]).as_matrix()
    R_EC = R_EL @ R_LC
    R_EB = R_EC @ R_CB
    quat = Rotation.from_matrix(R_EB).as_quat()  # (x, y, z, w)
    quat = quat[:, [3, 0, 1, 2]]
    quat *= np.where(quat[:, :1] < 0, -1.0, 1.0)
    s_E = np.einsum("nij,jn->in", R_EC, y[0:3]) + s_ref
    v_E = np.einsum("nij,jn->in", R_EC, y[3:6])
    w_B = R_CB.T @ y[9:12]
    return np.vstack([s_E, v_E, quat.T, w_B, y[12:13]])


def hover_state(
    design: ControllerDesign, psi_L: float = 0.0, s_ref: np.ndarray | None = None
) -> np.ndarray:
    """Inertial state (14,) of the hover equilibrium (4.27) at the L-frame yaw ``psi_L``."""
    y = np.append(design.lin.x_bar, design.f_bar)
    y[8] = 0.0
    return from_c_frame(y, design.lin.R_CB, psi_L, s_ref)[:, 0]


def reduced_deviation(y: np.ndarray, design: ControllerDesign) -> np.ndarray:
    """Deviation from the equilibrium in the controller's state order (4.58) (yaw dropped)."""
    y = np.asarray(y, dtype=float).reshape(13, -1)
    x_bar = np.append(design.lin.x_bar, design.f_bar)
    return np.delete(y - x_bar[:, None], 8, axis=0)


# --------------------------------------------------------------------------------------------
# Counter-based noise


_MASK = np.uint64(0xFFFFFFFFFFFFFFFF)


def _mix64(z: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser (wrapping uint64 arithmetic), as in the C kernel."""
    with np.errstate(over="ignore"):
        z = (z + np.uint64(0x9E3779B97F4A7C15)) & _MASK
        z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _MASK
        z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _MASK
        return z ^ (z >> np.uint64(31))


#: Salt separating the motion-capture noise stream from the per-step stream.
_MOCAP_SALT = np.uint64(0x5BD1E9955BD1E995)


def vehicle_keys(seed: int, vehicle_ids: np.ndarray) -> np.ndarray:
    """Per-vehicle noise keys: ``mix(seed ^ mix(id))``."""
    ids = np.asarray(vehicle_ids, dtype=np.uint64)
    return _mix64(np.uint64(seed) ^ _mix64(ids))


def normals(keys: np.ndarray, counter: int, stream: str) -> np.ndarray:
    """The standard normal samples the kernel draws, (N_NOISE, N); zeros in unused rows.

    ``stream="step"`` gives rows 5-9 (gyro, motor, actuator) of control step ``counter``;
    ``stream="mocap"`` gives rows 0-4 of motion-capture sample ``counter``. Sample pair ``j``
    is the Box-Muller transform of ``mix(key + 2c)``, ``mix(key + 2c + 1)`` with
    ``c = 3 counter + j`` (the sine taken from the cosine, as in the kernel).
    """
    keys = np.asarray(keys, dtype=np.uint64)
    if stream == "mocap":
        keys = _mix64(keys ^ _MOCAP_SALT)
    out = np.zeros((N_NOISE, keys.size))
    values = []
    with np.errstate(over="ignore"):
        for j in range(3):
            c = np.uint64(2 * (3 * counter + j))
            h1 = _mix64((keys + c) & _MASK)
            h2 = _mix64((keys + c + np.uint64(1)) & _MASK)
            u1 = ((h1 >> np.uint64(11)).astype(float) + 0.5) * 2.0**-53
            u2 = ((h2 >> np.uint64(11)).astype(float) + 0.5) * 2.0**-53
            r = np.sqrt(-2.0 * np.log(u1))
            cos = np.cos(2 * np.pi * u2)
            sin = np.sqrt(np.maximum(1.0 - cos**2, 0.0)) * np.where(u2 < 0.5, 1.0, -1.0)
            values += [r * cos, r * sin]
    rows = slice(0, 5) if stream == "mocap" else slice(5, 10)
    out[rows] = np.array(values[:5])
    return out


# --------------------------------------------------------------------------------------------
# The compiled kernel


_HARNESS = r"""
#include <math.h>
#include <stdint.h>
#include <string.h>

#define LANES @LANES@
#define NS @NS@
#define NP @NP@
#define NC @NC@
#define NW @NW@
#define TWO_PI 6.283185307179586

static inline uint64_t mix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/* One Box-Muller pair per lane, rows a and b (lane-major). The sine is taken from the
   cosine so that the loop needs only the vector log and cos of libmvec. */
__attribute__((noinline)) static void pair(const uint64_t *restrict key, uint64_t c,
                                           double *restrict a, double *restrict b) {
#pragma omp simd simdlen(LANES)
  for (int l = 0; l < LANES; ++l) {
    uint64_t h1 = mix64(key[l] + c), h2 = mix64(key[l] + c + 1);
    double u1 = ((double)(int64_t)(h1 >> 11) + 0.5) * 0x1.0p-53;
    double u2 = ((double)(int64_t)(h2 >> 11) + 0.5) * 0x1.0p-53;
    double r = sqrt(-2.0 * log(u1));
    double cs = cos(TWO_PI * u2);
    double sn = sqrt(fmax(1.0 - cs * cs, 0.0));
    a[l] = r * cs;
    b[l] = r * (u2 < 0.5 ? sn : -sn);
  }
}

/* Fills rows first..first+4 of w (lane-major) with the normals of `counter`. */
static void draw(const uint64_t *restrict key, uint64_t counter, int first, double *restrict w) {
  double spare[LANES];
  uint64_t c = 6 * counter;
  pair(key, c, w + first * LANES, w + (first + 1) * LANES);
  pair(key, c + 2, w + (first + 2) * LANES, w + (first + 3) * LANES);
  pair(key, c + 4, w + (first + 4) * LANES, spare);
}

static void step(const double *restrict in0, const double *restrict in1,
                 const double *restrict in2, const double *restrict in3,
                 const double *restrict in4, double *restrict out0, double *restrict out1) {
@BODY@
}

static inline int64_t nonfinite(double v) {
  uint64_t b;
  memcpy(&b, &v, sizeof b);
  return (b & 0x7FF0000000000000ULL) == 0x7FF0000000000000ULL;
}

/* Runs n_ticks control steps of n vehicles. Arrays are row-major per vehicle. */
void omnispin_run(int64_t n, int64_t n_ticks, int64_t tick0, int64_t mocap_div, int64_t stride,
                  double *state, const double *par, const double *ctrl, const double *ref,
                  const uint64_t *keys, int32_t *alive, double *rec, double pos_bound,
                  double rate_bound) {
  int64_t nb = (n + LANES - 1) / LANES;
#pragma omp parallel for schedule(dynamic, 1)
  for (int64_t b = 0; b < nb; ++b) {
    double x[NS * LANES], xn[NS * LANES], p[NP * LANES], c[NC * LANES], r[3 * LANES];
    double w[NW * LANES], fc[LANES];
    uint64_t ka[LANES], kb[LANES];
    int64_t ok[LANES], idx[LANES];
    for (int l = 0; l < LANES; ++l) {
      int64_t i = b * LANES + l;
      if (i >= n) i = n - 1;
      idx[l] = i;
      for (int k = 0; k < NS; ++k) x[k * LANES + l] = state[i * NS + k];
      for (int k = 0; k < NP; ++k) p[k * LANES + l] = par[i * NP + k];
      for (int k = 0; k < NC; ++k) c[k * LANES + l] = ctrl[i * NC + k];
      for (int k = 0; k < 3; ++k) r[k * LANES + l] = ref[i * 3 + k];
      ka[l] = keys[i];
      kb[l] = mix64(keys[i] ^ 0x5BD1E9955BD1E995ULL);
      ok[l] = alive[i];
    }
    for (int64_t k = 0; k < n_ticks; ++k) {
      uint64_t t = (uint64_t)(tick0 + k);
      if (k == 0 || t % (uint64_t)mocap_div == 0) draw(kb, t / (uint64_t)mocap_div, 0, w);
      draw(ka, t, 5, w);
      step(x, p, c, r, w, xn, fc);
      int64_t bad[LANES];
#pragma omp simd
      for (int l = 0; l < LANES; ++l) {
        int64_t nf = 0;
        for (int j = 0; j < NS; ++j) nf |= nonfinite(xn[j * LANES + l]);
        double d0 = xn[0 * LANES + l] - r[0 * LANES + l];
        double d1 = xn[1 * LANES + l] - r[1 * LANES + l];
        double d2 = xn[2 * LANES + l] - r[2 * LANES + l];
        double w0 = xn[10 * LANES + l], w1 = xn[11 * LANES + l], w2 = xn[12 * LANES + l];
        int64_t out = (d0 * d0 + d1 * d1 + d2 * d2 > pos_bound * pos_bound) |
                      (w0 * w0 + w1 * w1 + w2 * w2 > rate_bound * rate_bound);
        bad[l] = nf | out;
        ok[l] = ok[l] & !bad[l];
      }
      for (int j = 0; j < NS; ++j) {
#pragma omp simd
        for (int l = 0; l < LANES; ++l)
          if (ok[l]) x[j * LANES + l] = xn[j * LANES + l];
      }
      if (stride > 0 && (k + 1) % stride == 0) {
        int64_t ri = (k + 1) / stride - 1;
        for (int l = 0; l < LANES; ++l) {
          int64_t i = b * LANES + l;
          if (i >= n) break;
          double *dst = rec + (ri * n + i) * (NS + 1);
          for (int j = 0; j < NS; ++j) dst[j] = x[j * LANES + l];
          dst[NS] = ok[l] ? fc[l] : NAN;
        }
      }
    }
    for (int l = 0; l < LANES; ++l) {
      int64_t i = b * LANES + l;
      if (i >= n) break;
      for (int k = 0; k < NS; ++k) state[i * NS + k] = x[k * LANES + l];
      alive[i] = (int32_t)ok[l];
    }
  }
}
"""


@cache
def _kernel(drag_law: str) -> ctypes._CFuncPtr:
    """Compile (once, cached on disk) the lane-parallel closed-loop kernel of a drag law."""
    f = closed_loop_step(drag_law)
    body = simd_body(f, ["in0", "in1", "in2", "in3", "in4"], ["out0", "out1"])
    source = (
        _HARNESS.replace("@LANES@", str(LANES))
        .replace("@NS@", str(N_LOOP))
        .replace("@NP@", str(N_PARAMETERS))
        .replace("@NC@", str(N_CONTROLLER))
        .replace("@NW@", str(N_NOISE))
        .replace("@BODY@", body)
    )
    lib = compile_library(source, f"monospinner_closed_loop_{drag_law}")
    run = lib.omnispin_run
    i64, dbl = ctypes.c_int64, ctypes.c_double
    ptr = ctypes.c_void_p
    run.argtypes = [i64, i64, i64, i64, i64, ptr, ptr, ptr, ptr, ptr, ptr, ptr, dbl, dbl]
    run.restype = None
    return run


# --------------------------------------------------------------------------------------------
# Simulation


@dataclass(frozen=True)
class Trajectories:
    """Recorded closed-loop trajectories of N vehicles.

    Attributes
    ----------
    t
        Record times [s], shape (T,); ``t[0]`` is the initial time.
    plant
        Inertial states (T, N, 14), :data:`omnispin.symbolic.monospinner.INERTIAL_STATES`.
    estimate
        Filter estimates (T, N, 12), deviations in the order (4.58).
    integral
        Integral of the C-frame height estimate (T, N).
    f_com
        Applied (noisy, saturated) thrust command over the step ending at ``t`` (T, N) [N];
        ``NaN`` at ``t[0]`` and after a failure.
    s_ref
        Reference position at each record (T, N, 3) [m].
    alive
        Whether each vehicle stayed finite and within the divergence limits (N,).
    final_state
        Full closed-loop state at the end (N, :data:`N_LOOP`), to continue a simulation.
    tick
        Control-step counter at the end.
    """

    t: np.ndarray
    plant: np.ndarray
    estimate: np.ndarray
    integral: np.ndarray
    f_com: np.ndarray
    s_ref: np.ndarray
    alive: np.ndarray
    final_state: np.ndarray
    tick: int

    def distance(self) -> np.ndarray:
        """Distance of the centre of mass from the reference (T, N) [m]."""
        return np.linalg.norm(self.plant[:, :, 0:3] - self.s_ref, axis=2)


def initial_loop_state(
    x0: np.ndarray, x_hat0: np.ndarray | None = None, u_prev0: np.ndarray | None = None
) -> np.ndarray:
    """Closed-loop state (N, :data:`N_LOOP`) from plant states (14 x N) and filter estimates."""
    x0 = np.asarray(x0, dtype=float).reshape(N_PLANT, -1)
    n = x0.shape[1]
    state = np.zeros((n, N_LOOP))
    state[:, :N_PLANT] = x0.T
    if x_hat0 is not None:
        state[:, 14:26] = np.broadcast_to(np.asarray(x_hat0, float).reshape(12, -1), (12, n)).T
    if u_prev0 is not None:
        state[:, 26] = np.broadcast_to(np.asarray(u_prev0, float).ravel(), (n,))
    return state


def simulate_closed_loop(
    controller: ControllerDesign | np.ndarray,
    vehicles_p: np.ndarray,
    x0: np.ndarray,
    duration: float,
    seed: int = 0,
    *,
    noise: bool = True,
    mocap: str = "hold",
    x_hat0: np.ndarray | None = None,
    u_prev0: np.ndarray | None = None,
    initial_state: np.ndarray | None = None,
    reference: Sequence[tuple[float, np.ndarray]] | None = None,
    record_every: float | None = 0.01,
    vehicle_ids: np.ndarray | None = None,
    tick0: int = 0,
    drag_law: str = "norm",
    dt: float | None = None,
    mocap_div: int | None = None,
    backend: str = "c",
    divergence_distance: float = DIVERGENCE_DISTANCE,
    divergence_rate: float = DIVERGENCE_RATE,
) -> Trajectories:
    """Simulate N vehicles under the discrete controller (4.44)-(4.50) at the control rate.

    Parameters
    ----------
    controller
        A controller design (packed with :func:`controller_vector` and its ``noise``, ``mocap``
        options), or controller vectors already packed, (N_CONTROLLER,) or (N, N_CONTROLLER).
    vehicles_p
        Plant parameter vectors, (N_PARAMETERS, N) or (N_PARAMETERS,) for one vehicle.
    x0
        Initial plant states, (14, N) or (14,).
    duration
        Simulated time [s], rounded to whole control steps.
    seed
        Noise seed (64-bit); with ``vehicle_ids`` it fixes every noise sample.
    noise, mocap
        See :func:`controller_vector` (only used when ``controller`` is a design).
    x_hat0, u_prev0
        Initial filter estimate (12 or 12 x N; default 0, the equilibrium) and previous
        command deviation (default 0).
    initial_state
        Full closed-loop state (N, N_LOOP) to continue from (overrides ``x0``, ``x_hat0``).
    reference
        Piecewise-constant reference position: ``[(t_start, s_ref), ...]`` with ``s_ref`` of
        shape (3,) or (3, N); default the origin.
    record_every
        Record period [s] (a multiple of the control period), or ``None`` for the final state
        only.
    vehicle_ids
        Noise identities of the vehicles (default ``0..N-1``).
    tick0
        Control-step counter at the start (noise index; the step itself is time-invariant).
    drag_law
        The plant's drag law.
    dt, mocap_div
        Control period and steps per motion-capture sample; taken from the design when
        ``controller`` is one.
    backend
        ``"c"`` (compiled lane-parallel kernel) or ``"casadi"`` (CasADi's virtual machine,
        one mapped call per step; slow, for verification).
    divergence_distance, divergence_rate
        Limits beyond which a trajectory is stopped and counted as diverged.
    """
    if isinstance(controller, ControllerDesign):
        c_vec = controller_vector(controller, noise=noise, mocap=mocap)
        dt = controller.dt
        if mocap_div is None:
            mocap_div = 1 if mocap == "white" else int(round(controller.noise.rate_ratio))
    else:
        c_vec = np.asarray(controller, dtype=float)
        if dt is None or mocap_div is None:
            raise ValueError("dt and mocap_div are needed with a packed controller vector")
    p = np.asarray(vehicles_p, dtype=float)
    p = p.reshape(N_PARAMETERS, -1)
    if initial_state is None:
        state = initial_loop_state(np.asarray(x0, float).reshape(N_PLANT, -1), x_hat0, u_prev0)
    else:
        state = np.array(initial_state, dtype=float)
    n = state.shape[0]
    if p.shape[1] == 1 and n > 1:
        p = np.repeat(p, n, axis=1)
    if state.shape[0] == 1 and p.shape[1] > 1:
        state = np.repeat(state, p.shape[1], axis=0)
        n = state.shape[0]
    ctrl = np.ascontiguousarray(np.broadcast_to(c_vec.reshape(-1, N_CONTROLLER), (n, N_CONTROLLER)))
    par = np.ascontiguousarray(p.T)
    ids = np.arange(n) if vehicle_ids is None else np.asarray(vehicle_ids)
    keys = np.ascontiguousarray(vehicle_keys(seed, ids))
    n_ticks = int(round(duration / dt))
    stride = 0 if record_every is None else max(1, int(round(record_every / dt)))
    schedule = list(reference) if reference is not None else [(0.0, np.zeros(3))]
    t0 = tick0 * dt
    # Split the flight at the reference changes (tick boundaries).
    segments: list[tuple[int, np.ndarray]] = []
    for k, (t_start, s) in enumerate(schedule):
        start = max(int(round(t_start / dt)) - tick0, 0) if k else 0
        segments.append((start, np.broadcast_to(np.asarray(s, float).reshape(3, -1), (3, n))))
    bounds = [s for s, _ in segments] + [n_ticks]
    alive = np.ones(n, dtype=np.int32)
    records = [(state.copy(), np.full(n, np.nan), segments[0][1].T.copy())]
    previous_ref = np.ascontiguousarray(segments[0][1].T)
    for (start, s_ref), end in zip(segments, bounds[1:], strict=False):
        end = min(end, n_ticks)
        if end <= start:
            continue
        ref = np.ascontiguousarray(s_ref.T)
        if start > 0:
            _shift_estimate(state, ctrl, previous_ref, ref)
        previous_ref = ref
        if stride and (start % stride or (end - start) % stride) and end != n_ticks:
            raise ValueError("reference changes must fall on record times")
        length = end - start
        n_rec = length // stride if stride else 0
        rec = np.full((max(n_rec, 1), n, N_LOOP + 1), np.nan)
        if backend == "c":
            _kernel(drag_law)(
                n, length, tick0 + start, mocap_div, stride,
                state.ctypes.data, par.ctypes.data, ctrl.ctypes.data, ref.ctypes.data,
                keys.ctypes.data, alive.ctypes.data, rec.ctypes.data,
                divergence_distance, divergence_rate,
            )  # fmt: skip
        elif backend == "casadi":
            _run_casadi(
                drag_law, state, par, ctrl, ref, keys, alive, rec, tick0 + start, length,
                mocap_div, stride, divergence_distance, divergence_rate,
            )  # fmt: skip
        else:
            raise ValueError(f"backend must be 'c' or 'casadi', got {backend!r}")
        for r in range(n_rec):
            records.append((rec[r, :, :N_LOOP], rec[r, :, N_LOOP], s_ref.T))
    states = np.array([r[0] for r in records])
    t = t0 + dt * stride * np.arange(len(records)) if stride else np.array([t0])
    if not stride:
        states, f_rec, refs = states[:1], np.array([records[0][1]]), np.array([records[0][2]])
        final_ref = segments[-1][1].T
        states = np.concatenate([states, state[None]], axis=0)
        f_rec = np.concatenate([f_rec, np.full((1, n), np.nan)], axis=0)
        refs = np.concatenate([refs, final_ref[None]], axis=0)
        t = np.array([t0, t0 + dt * n_ticks])
    else:
        f_rec = np.array([r[1] for r in records])
        refs = np.array([r[2] for r in records])
    return Trajectories(
        t=t,
        plant=states[:, :, :N_PLANT],
        estimate=states[:, :, 14:26],
        integral=states[:, :, 27],
        f_com=f_rec,
        s_ref=refs,
        alive=alive.astype(bool),
        final_state=state,
        tick=tick0 + n_ticks,
    )


def _shift_estimate(
    state: np.ndarray, ctrl: np.ndarray, old_ref: np.ndarray, new_ref: np.ndarray
) -> None:
    """Move the filter's position estimate with a reference change, in place.

    The filter estimates ``s^C = R^CE (s^E - s_ref)``; a reference step is a known jump of
    that state by ``R^CE (s_ref_old - s_ref_new)``, applied with the current attitude (which
    the vehicle knows from its attitude measurement), so the estimator does not mistake the
    step for a measurement error.
    """
    names = [name for name, _ in CONTROLLER_LAYOUT]
    offset = sum(n for _, n in CONTROLLER_LAYOUT[: names.index("R_CB")])
    n = state.shape[0]
    f = c_frame_state().map(n)
    R_CB = np.hstack(list(ctrl[:, offset : offset + 9].reshape(n, 3, 3).transpose(0, 2, 1)))
    y_old = np.asarray(f(state[:, :N_PLANT].T, R_CB, np.zeros((1, n)), old_ref.T))
    y_new = np.asarray(f(state[:, :N_PLANT].T, R_CB, np.zeros((1, n)), new_ref.T))
    state[:, 14:17] += (y_new[0:3] - y_old[0:3]).T


def _run_casadi(
    drag_law: str,
    state: np.ndarray,
    par: np.ndarray,
    ctrl: np.ndarray,
    ref: np.ndarray,
    keys: np.ndarray,
    alive: np.ndarray,
    rec: np.ndarray,
    tick0: int,
    n_ticks: int,
    mocap_div: int,
    stride: int,
    pos_bound: float,
    rate_bound: float,
) -> None:
    """Reference implementation of the kernel loop with CasADi's virtual machine."""
    n = state.shape[0]
    f = closed_loop_step(drag_law).map(n)
    w = np.zeros((N_NOISE, n))
    for k in range(n_ticks):
        t = tick0 + k
        if k == 0 or t % mocap_div == 0:
            w[0:5] = normals(keys, t // mocap_div, "mocap")[0:5]
        w[5:10] = normals(keys, t, "step")[5:10]
        x_next, f_com = (np.asarray(a) for a in f(state.T, par.T, ctrl.T, ref.T, w))
        d = np.linalg.norm(x_next[0:3] - ref.T, axis=0)
        rate = np.linalg.norm(x_next[10:13], axis=0)
        bad = ~np.all(np.isfinite(x_next), axis=0) | (d > pos_bound) | (rate > rate_bound)
        alive &= ~bad
        ok = alive.astype(bool)
        state[ok] = x_next[:, ok].T
        if stride and (k + 1) % stride == 0:
            ri = (k + 1) // stride - 1
            rec[ri, :, :N_LOOP] = state
            rec[ri, :, N_LOOP] = np.where(ok, f_com.ravel(), np.nan)


# --------------------------------------------------------------------------------------------
# Monte Carlo (section 5.2)


@dataclass(frozen=True)
class MonteCarloResult:
    """Outcome of the Monte Carlo robustness test of one design (section 5.2).

    Attributes
    ----------
    failures
        Vehicles farther than ``failure_distance`` from the reference at the end, or diverged.
    final_distance
        Distance from the reference at the end [m] (N,); ``inf`` for diverged vehicles.
    finite
        Whether each trajectory stayed finite and within the divergence limits (N,).
    vehicles_p
        The perturbed parameter vectors (N_PARAMETERS, N).
    duration, perturbation, failure_distance
        The test's settings.
    """

    failures: int
    final_distance: np.ndarray
    finite: np.ndarray
    vehicles_p: np.ndarray
    duration: float
    perturbation: float
    failure_distance: float

    @property
    def n_vehicles(self) -> int:
        """Number of simulated vehicles."""
        return int(self.final_distance.size)

    @property
    def failure_rate(self) -> float:
        """``failures / n_vehicles``."""
        return self.failures / self.n_vehicles


#: Parameters perturbed in the Monte Carlo: mass, the six inertia entries, K_d (section 5.2).
PERTURBED: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6, 10, 11, 12)


def perturbed_vehicles(
    params: MonospinnerParams, n: int, perturbation: float, rng: np.random.Generator
) -> np.ndarray:
    """Parameter vectors (N_PARAMETERS, n) with mass, inertia and drag perturbed (section 5.2).

    Each of the mass, the six independent entries of ``I_B^B`` and the three drag coefficients
    is multiplied by an independent factor uniform in ``[1 - perturbation, 1 + perturbation]``.
    A draw whose inertia matrix is not that of a physical body (positive definite, principal
    moments satisfying the triangle inequality ``I1 + I2 >= I3``) is drawn again. The
    reference vehicle is nearly planar (``I_xx + I_yy`` only 2.5 % above ``I_zz``), so without
    this a perturbation of a few percent would already make many vehicles unphysical.
    """
    nominal = params.vector()
    out = np.repeat(nominal[:, None], n, axis=1)
    idx = list(PERTURBED)
    todo = np.arange(n)
    while todo.size:
        factors = rng.uniform(1 - perturbation, 1 + perturbation, size=(len(idx), todo.size))
        out[np.ix_(idx, todo)] = nominal[idx, None] * factors
        ixx, iyy, izz, ixy, ixz, iyz = out[1:7, todo]
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]).transpose(2, 0, 1)
        moments = np.linalg.eigvalsh(inertia)
        physical = (moments[:, 0] > 0.0) & (moments[:, 0] + moments[:, 1] >= moments[:, 2])
        todo = todo[~physical]
    return out


def _seed_parts(seed: int | np.random.SeedSequence) -> tuple[np.random.Generator, int]:
    """Parameter generator and 64-bit noise seed derived deterministically from ``seed``."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    params_ss = np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, 0))
    noise_ss = np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, 1))
    return np.random.default_rng(params_ss), int(noise_ss.generate_state(1, np.uint64)[0])


def monte_carlo_many(
    designs: Sequence[ControllerDesign],
    params: Sequence[MonospinnerParams],
    n_vehicles: int = 200,
    perturbation: float = 0.1,
    duration: float = 10.0,
    seeds: Sequence[int | np.random.SeedSequence] | None = None,
    failure_distance: float = 5.0,
    mocap: str = "hold",
    chunk_s: float = 0.5,
    progress: bool = False,
) -> list[MonteCarloResult]:
    """:func:`monte_carlo` of many designs in one batched kernel run.

    ``seeds[k]`` seeds design ``k`` (default ``k``). The flight is advanced in chunks of
    ``chunk_s`` simulated seconds, only to report progress; the result does not depend on it.
    """
    if len(designs) != len(params):
        raise ValueError("designs and params must have the same length")
    seeds = list(range(len(designs))) if seeds is None else list(seeds)
    p_all, x0_all, c_all, keys_all = [], [], [], []
    for design, par, seed in zip(designs, params, seeds, strict=True):
        rng, noise_seed = _seed_parts(seed)
        p = perturbed_vehicles(par, n_vehicles, perturbation, rng)
        p_all.append(p)
        x0_all.append(np.repeat(hover_state(design)[:, None], n_vehicles, axis=1))
        c_all.append(np.repeat(controller_vector(design, mocap=mocap)[None], n_vehicles, axis=0))
        keys_all.append(vehicle_keys(noise_seed, np.arange(n_vehicles)))
    drag_laws = {par.drag_law for par in params}
    if len(drag_laws) != 1:
        raise ValueError("all vehicles of a Monte Carlo batch must share one drag law")
    drag_law = drag_laws.pop()
    dt = designs[0].dt
    if any(abs(d.dt - dt) > 1e-15 for d in designs):
        raise ValueError("all designs of a batch must share one control period")
    mocap_div = 1 if mocap == "white" else int(round(designs[0].noise.rate_ratio))
    p = np.hstack(p_all)
    state = initial_loop_state(np.hstack(x0_all))
    ctrl = np.ascontiguousarray(np.vstack(c_all))
    par = np.ascontiguousarray(p.T)
    keys = np.ascontiguousarray(np.concatenate(keys_all))
    n = state.shape[0]
    ref = np.zeros((n, 3))
    alive = np.ones(n, dtype=np.int32)
    rec = np.zeros((1, n, N_LOOP + 1))
    run = _kernel(drag_law)
    n_ticks = int(round(duration / dt))
    chunk = max(1, int(round(chunk_s / dt)))
    done = 0
    with tqdm(total=n_ticks * dt, unit="s", desc="Monte Carlo", disable=not progress) as bar:
        while done < n_ticks:
            length = min(chunk, n_ticks - done)
            run(
                n, length, done, mocap_div, 0, state.ctypes.data, par.ctypes.data,
                ctrl.ctypes.data, ref.ctypes.data, keys.ctypes.data, alive.ctypes.data,
                rec.ctypes.data, DIVERGENCE_DISTANCE, DIVERGENCE_RATE,
            )  # fmt: skip
            done += length
            bar.update(length * dt)
    finite = alive.astype(bool)
    distance = np.where(finite, np.linalg.norm(state[:, 0:3] - ref, axis=1), np.inf)
    results = []
    for k in range(len(designs)):
        sl = slice(k * n_vehicles, (k + 1) * n_vehicles)
        d = distance[sl]
        results.append(
            MonteCarloResult(
                failures=int(np.sum(~(d <= failure_distance))),
                final_distance=d,
                finite=finite[sl],
                vehicles_p=p_all[k],
                duration=n_ticks * dt,
                perturbation=perturbation,
                failure_distance=failure_distance,
            )
        )
    return results


def monte_carlo(
    design: ControllerDesign,
    params: MonospinnerParams,
    n_vehicles: int = 200,
    perturbation: float = 0.1,
    duration: float = 10.0,
    seed: int | np.random.SeedSequence = 0,
    failure_distance: float = 5.0,
    mocap: str = "hold",
) -> MonteCarloResult:
    """Monte Carlo robustness test of one design (section 5.2).

    ``n_vehicles`` perturbed vehicles (:func:`perturbed_vehicles`) start at the hover
    equilibrium of the unperturbed system (:func:`hover_state`), are controlled by the nominal
    controller ``design`` with actuator and measurement noise (4.47), (4.50) and flown for
    ``duration`` seconds. A vehicle farther than ``failure_distance`` from the reference at
    the end, or whose trajectory diverged or became non-finite, is a failure.

    Parameters
    ----------
    design
        The nominal controller (:func:`omnispin.toolbox.monospinner.control.design_controller`).
    params
        The nominal vehicle (the perturbation centre and the plant's drag law).
    n_vehicles, perturbation, duration, failure_distance
        Test settings; the thesis uses 200 vehicles, 10 s and 5 m.
    seed
        Seeds both the parameter perturbations and the noise; equal seeds give equal results.
    mocap
        Motion-capture noise model, see :func:`controller_vector`.
    """
    return monte_carlo_many(
        [design], [params], n_vehicles, perturbation, duration, [seed], failure_distance, mocap
    )[0]
