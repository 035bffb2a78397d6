"""Closed-loop simulation of the Omav: controller, allocation, true plant, rigid body.

The rigid body (5.1)/(7.1) is integrated with classical RK4 at a fixed step, the plant's wrench
held over each step. The nominal controller (5.4)-(5.7) and the allocation (5.8) run at the
controller rate (100-500 Hz, an integer number of steps). The controller sees:

* motion-capture-like pose measurements at 100 Hz (position and attitude with Gaussian noise),
* IMU-like body rates and specific forces at the controller rate (Gaussian noise),

fused by a simple estimator: the attitude is the latest motion-capture attitude propagated with
the measured rates; position and velocity come from a fixed-gain (alpha-beta) filter driven by
the measured acceleration and corrected by each motion-capture position.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from omnispin.solvers.allocation import NLPAllocator, PinvAllocator, QPAllocator
from omnispin.symbolic.omav import N_ACTUATORS, rk4_step
from omnispin.toolbox.omav.control import (
    ControllerGains,
    GeometricController,
    matrix_to_quaternion,
    quaternion_to_matrix,
)
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import CommandHistory, Plant, as_plant
from omnispin.toolbox.omav.trajectories import Trajectory
from scipy.spatial.transform import Rotation

ALLOCATIONS = ("pinv", "qp", "nlp")


@dataclass(frozen=True)
class SimulationConfig:
    """Settings of :func:`simulate` (noise levels are standard deviations)."""

    dt_s: float = 0.001  #: RK4 step [s]
    controller_rate_hz: float = 250.0  #: controller and allocation rate, 100-500 Hz
    mocap_rate_hz: float = 100.0  #: motion-capture rate (Part B1 section 6)
    position_noise_m: float = 0.0005  #: motion-capture position noise
    attitude_noise_rad: float = 0.001  #: motion-capture attitude noise (per axis)
    gyro_noise_rad_s: float = 0.005  #: measured body-rate noise
    accel_noise_m_s2: float = 0.05  #: measured specific-force noise
    filter_alpha: float = 0.4  #: position correction gain of the alpha-beta filter
    filter_beta: float = 0.1  #: velocity correction gain of the alpha-beta filter
    history_length: int = 20  #: commands kept in the plant's CommandHistory
    allocation: str = "pinv"  #: "pinv", "qp" or "nlp"
    seed: int = 0  #: seed of the measurement noise

    def __post_init__(self) -> None:
        if not self.dt_s > 0.0:
            raise ValueError("dt_s must be > 0")
        if not 100.0 <= self.controller_rate_hz <= 500.0:
            raise ValueError("controller_rate_hz must be within 100-500 Hz")
        for name, rate in (("controller", self.controller_rate_hz), ("mocap", self.mocap_rate_hz)):
            steps = 1.0 / (rate * self.dt_s)
            if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
                raise ValueError(f"1 / ({name} rate * dt_s) must be a positive integer")
        if self.allocation not in ALLOCATIONS:
            raise ValueError(f"allocation must be one of {ALLOCATIONS}")
        noises = (
            self.position_noise_m,
            self.attitude_noise_rad,
            self.gyro_noise_rad_s,
            self.accel_noise_m_s2,
        )
        if min(noises) < 0.0:
            raise ValueError("noise levels must be >= 0")
        if self.history_length < 1:
            raise ValueError("history_length must be >= 1")


@dataclass(frozen=True)
class SimulationLog:
    """Time series of one simulation, sampled at the controller rate."""

    t: np.ndarray  #: time [s], shape (N,)
    state: np.ndarray  #: true state (p, v, q, omega), shape (N, 13)
    position_ref: np.ndarray  #: p_des^E, shape (N, 3)
    rotation_ref: np.ndarray  #: R_D, shape (N, 3, 3)
    wrench_des: np.ndarray  #: W_des^B of the controller, shape (N, 6)
    wrench_true: np.ndarray  #: W^B = h*(u) applied over the first step, shape (N, 6)
    u_cmd: np.ndarray  #: actuator commands, shape (N, 18)
    status: tuple[str, ...]  #: allocation status per sample
    omega_meas: np.ndarray  #: measured body rates, shape (N, 3)
    accel_meas: np.ndarray  #: measured specific force (body), shape (N, 3)

    def attitude_error(self) -> np.ndarray:
        """Rotation vector of ``R_D^T R`` per sample [rad] (about the body axes)."""
        rot = quaternion_matrices(self.state[:, 6:10])
        err = np.einsum("nji,njk->nik", self.rotation_ref, rot)
        return Rotation.from_matrix(err).as_rotvec()

    def position_error(self) -> np.ndarray:
        """``p - p_des`` per sample, inertial axes [m]."""
        return self.state[:, 0:3] - self.position_ref


def quaternion_matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of an array of quaternions (w, x, y, z), shape (N, 3, 3)."""
    return Rotation.from_quat(np.column_stack([q[:, 1:4], q[:, 0]])).as_matrix()


def _allocator(params: OmavParams, config: SimulationConfig):
    if config.allocation == "qp":
        return QPAllocator(params)
    if config.allocation == "nlp":
        return NLPAllocator(params, dt=1.0 / config.controller_rate_hz)
    return PinvAllocator(params)


def _noisy_rotation(rot: np.ndarray, std: float, rng: np.random.Generator) -> np.ndarray:
    return rot @ Rotation.from_rotvec(std * rng.standard_normal(3)).as_matrix()


def simulate(
    params: OmavParams,
    trajectory: Trajectory,
    plant: Plant | str = "nominal",
    *,
    gains: ControllerGains | None = None,
    config: SimulationConfig | None = None,
    duration_s: float | None = None,
) -> SimulationLog:
    """Fly the nominal controller along ``trajectory`` against the true ``plant``.

    The vehicle starts on the reference (pose, velocity and rates at ``t = 0``).

    Parameters
    ----------
    params
        Vehicle parameters (the controller, allocation and rigid body all use them).
    trajectory
        Reference trajectory.
    plant
        True actuation: ``"nominal"``, ``"default"`` or anything :func:`as_plant` accepts.
    gains
        Controller gains; the thesis's by default.
    config
        Simulation settings.
    duration_s
        Simulated time [s]; the trajectory's duration by default.
    """
    config = config or SimulationConfig()
    plant = as_plant(plant, params)
    reset = getattr(plant, "reset", None)
    if callable(reset):
        reset()
    rng = np.random.default_rng(config.seed)
    controller = GeometricController(params, gains)
    allocator = _allocator(params, config)
    step = rk4_step()
    p_vec = params.vector()
    no_disturbance = np.zeros(6)
    dt = config.dt_s
    control_every = round(1.0 / (config.controller_rate_hz * dt))
    mocap_every = round(1.0 / (config.mocap_rate_hz * dt))
    dt_control = control_every * dt
    duration = trajectory.duration_s if duration_s is None else float(duration_s)
    n_steps = int(round(duration / dt))

    ref0 = trajectory.sample(0.0)
    omega0 = ref0.omega
    x = np.concatenate([ref0.position, ref0.velocity, matrix_to_quaternion(ref0.rotation), omega0])
    p_hat, v_hat = ref0.position.copy(), ref0.velocity.copy()
    rot_hat = ref0.rotation.copy()
    times: deque[float] = deque(maxlen=config.history_length)
    commands: deque[np.ndarray] = deque(maxlen=config.history_length)
    wrench_true = np.zeros(6)
    history = None
    u = np.zeros(N_ACTUATORS)
    logs: dict[str, list] = {key: [] for key in SimulationLog.__dataclass_fields__}
    gravity = np.array([0.0, 0.0, params.gravity])

    for k in range(n_steps):
        t = k * dt
        rot_true = quaternion_to_matrix(x[6:10])
        if k % mocap_every == 0:
            rot_hat = _noisy_rotation(rot_true, config.attitude_noise_rad, rng)
            residual = x[0:3] + config.position_noise_m * rng.standard_normal(3) - p_hat
            if k > 0:
                p_hat = p_hat + config.filter_alpha * residual
                v_hat = v_hat + config.filter_beta * residual / (mocap_every * dt)
        if k % control_every == 0:
            omega_meas = x[10:13] + config.gyro_noise_rad_s * rng.standard_normal(3)
            accel_meas = wrench_true[0:3] / params.mass
            accel_meas = accel_meas + config.accel_noise_m_s2 * rng.standard_normal(3)
            reference = trajectory.sample(t)
            wrench_des = controller(reference, p_hat, v_hat, rot_hat, omega_meas, dt_control)
            result = allocator(wrench_des)
            u = result.u
            times.append(t)
            commands.append(u)
            history_times = np.array(times)
            history_commands = np.array(commands)
        history = CommandHistory(t, dt, history_times, history_commands)
        wrench_true = np.asarray(plant(u, history, x), dtype=float).ravel()
        if k % control_every == 0:
            logs["t"].append(t)
            logs["state"].append(x.copy())
            logs["position_ref"].append(reference.position)
            logs["rotation_ref"].append(reference.rotation)
            logs["wrench_des"].append(wrench_des)
            logs["wrench_true"].append(wrench_true)
            logs["u_cmd"].append(u)
            logs["status"].append(result.status)
            logs["omega_meas"].append(omega_meas)
            logs["accel_meas"].append(accel_meas)
            # Dead reckoning of the estimator until the next control step.
            accel_e = rot_hat @ accel_meas - gravity
            p_hat = p_hat + v_hat * dt_control + 0.5 * accel_e * dt_control**2
            v_hat = v_hat + accel_e * dt_control
            rot_hat = rot_hat @ Rotation.from_rotvec(omega_meas * dt_control).as_matrix()
        x = np.asarray(step(x, wrench_true, no_disturbance, p_vec, dt)).ravel()
        if not np.all(np.isfinite(x)):
            raise FloatingPointError(f"the simulation diverged at t = {t:.3f} s")

    arrays = {key: np.array(value) for key, value in logs.items() if key != "status"}
    return SimulationLog(status=tuple(logs["status"]), **arrays)


def tracking_errors(log: SimulationLog) -> dict[str, list[float] | float | int]:
    """RMS and maximum tracking errors per axis, and allocation-status counts.

    Attitude errors are the components of the rotation vector of ``R_D^T R`` (body axes)
    [deg]; position errors are per inertial axis [m].
    """
    att = np.rad2deg(log.attitude_error())
    pos = log.position_error()
    return {
        "attitude_rms_deg": np.sqrt(np.mean(att**2, axis=0)).tolist(),
        "attitude_max_deg": np.max(np.abs(att), axis=0).tolist(),
        "position_rms_m": np.sqrt(np.mean(pos**2, axis=0)).tolist(),
        "position_max_m": np.max(np.abs(pos), axis=0).tolist(),
        "samples": int(log.t.size),
        "saturated_samples": int(sum(s != "exact" for s in log.status)),
    }
