"""Closed-loop simulation of the Omav, block by block (thesis Part B1, Fig. 5.2).

:func:`simulate` flies one vehicle along a trajectory with the loop of
:mod:`omnispin.toolbox.loop`: estimator, controller, compensator, allocator, true plant and an
external-wrench (contact) input, each replaceable. The rigid body (5.1)/(7.1) is integrated
with classical RK4 at a fixed step, the plant's wrench held over each step; the controller,
compensator and allocation run at the controller rate (100-500 Hz, an integer number of RK4
steps). The sensors:

* motion capture at 100 Hz (position and attitude with Gaussian noise), a sample taken after
  every ``mocap_every``-th RK4 step and delivered to the estimator at the next control step;
* an IMU at the controller rate: body rates, and the specific force of the last RK4 step
  ``(F + f_dist) / m`` (at ``t = 0`` the reference's, ``R_D^T (a_D + ||g|| e_z)``).

The noise comes from counters (:mod:`omnispin.solvers.batch`): flight ``seed`` draws the same
samples here and in the compiled batched simulator (:mod:`omnispin.toolbox.omav.batch`),
which flies the same loop, step for step.

A flight that leaves the reference by more than ``divergence_distance_m`` or turns faster
than ``divergence_rate_rad_s`` is stopped and marked diverged: a failure, not an exception.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.solvers.allocation import ALLOCATORS, status_name
from omnispin.solvers.batch import NoiseGroup, flight_keys, normals
from omnispin.solvers.omav_flight_codegen import CompiledOmavFlight
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.omav import ACTUATORS, N_ARMS, STATE, WRENCH, rk4_step
from omnispin.symbolic.omav_loop import (
    CONTROLLER_PARAMETERS,
    ESTIMATE,
    ESTIMATOR_PARAMETERS,
    LoopTiming,
    mocap_sample,
)
from omnispin.toolbox.flight_log import AXES, entry_columns, read_columns, write_columns
from omnispin.toolbox.omav.blocks import ROLES, loop_blocks
from omnispin.toolbox.omav.control import Estimate, matrix_to_quaternion
from omnispin.toolbox.omav.estimation import Measurement
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import CommandHistory
from omnispin.toolbox.omav.trajectories import Trajectory
from scipy.spatial.transform import Rotation

__all__ = [
    "LOG_COLUMNS",
    "SimulationConfig",
    "SimulationLog",
    "flown_vehicle",
    "initial_specific_force",
    "initial_state",
    "quaternion_matrices",
    "simulate",
    "tracking_errors",
]

#: Salt of the motion-capture noise group (separates it from the IMU's).
MOCAP_SALT = 0x5BD1E9955BD1E995


@dataclass(frozen=True)
class SimulationConfig:
    """Settings of :func:`simulate` and the batched simulator (noise levels are std devs).

    Attributes
    ----------
    dt_s
        RK4 step of the rigid body (5.1) [s].
    controller_rate_hz
        Controller and allocation rate, 100-500 Hz.
    mocap_rate_hz
        Motion-capture rate (Part B1 section 6) [Hz].
    position_noise_m
        Motion-capture position noise [m].
    attitude_noise_rad
        Motion-capture attitude noise, per axis [rad].
    gyro_noise_rad_s
        Measured body-rate noise [rad/s].
    accel_noise_m_s2
        Measured specific-force noise [m/s^2].
    filter_alpha
        Position correction gain of the alpha-beta filter.
    filter_beta
        Velocity correction gain of the alpha-beta filter. The two must lie in the filter's
        stability region, ``0 < alpha < 2`` and ``0 < beta < 4 - 2 alpha`` (Jury's test of
        its error dynamics ``z^2 - (2 - alpha - beta) z + (1 - alpha)``).
    history_length
        Commands kept in a Python plant's :class:`~omnispin.toolbox.omav.plant.CommandHistory`.
    allocation
        The allocation (5.8) when no allocator is passed: ``"pinv"``, ``"qp"`` or ``"nlp"``.
    tilt_rate_limit
        Whether the default allocation limits each tilt change to the servo rate (pinv, nlp).
    seed
        Seed of the sensor noise.
    plant_seed
        Seed of a named mismatched plant's random draw.
    divergence_distance_m
        A flight this far from the reference has failed [m].
    divergence_rate_rad_s
        A flight turning this fast has failed [rad/s].

    Raises
    ------
    ValueError
        If ``dt_s`` is not > 0, the controller rate is outside 100-500 Hz, a rate is not a
        whole number of RK4 steps, the motion capture is faster than the controller, a noise
        level is negative, the filter gains are outside the stability region, the allocation
        is not one of :data:`~omnispin.solvers.allocation.ALLOCATORS`, ``history_length < 1``
        or a divergence limit is not > 0; the message names the setting.

    Examples
    --------
    The defaults: RK4 at 1 kHz, control at 250 Hz (4 steps), motion capture at 100 Hz (every
    10 steps):

    >>> config = SimulationConfig()
    >>> config.timing
    LoopTiming(dt=0.001, substeps=4, mocap_every=10)
    >>> config.dt_control, config.control_steps(1.0)
    (0.004, 250)
    >>> config.replace(controller_rate_hz=1000.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: controller_rate_hz: must be within 100-500 Hz
    >>> SimulationConfig(dt_s=0.003)  # 250 Hz is not a whole number of 3 ms steps
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: dt_s: 1 / (controller rate * dt_s) must be ...
    """

    dt_s: float = 0.001
    controller_rate_hz: float = 250.0
    mocap_rate_hz: float = 100.0
    position_noise_m: float = 0.0005
    attitude_noise_rad: float = 0.001
    gyro_noise_rad_s: float = 0.005
    accel_noise_m_s2: float = 0.05
    filter_alpha: float = 0.4
    filter_beta: float = 0.1
    history_length: int = 20
    allocation: str = "pinv"
    tilt_rate_limit: bool = True
    seed: int = 0
    plant_seed: int = 0
    divergence_distance_m: float = 10.0
    divergence_rate_rad_s: float = 100.0

    def __post_init__(self) -> None:
        if not self.dt_s > 0.0:
            raise ParameterError("dt_s", "must be > 0")
        if not 100.0 <= self.controller_rate_hz <= 500.0:
            raise ParameterError("controller_rate_hz", "must be within 100-500 Hz")
        for name, rate in (("controller", self.controller_rate_hz), ("mocap", self.mocap_rate_hz)):
            steps = 1.0 / (rate * self.dt_s)
            if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
                raise ParameterError("dt_s", f"1 / ({name} rate * dt_s) must be a positive integer")
        if self.mocap_rate_hz > self.controller_rate_hz:
            raise ParameterError("mocap_rate_hz", "must not exceed controller_rate_hz")
        for name in ("position_noise_m", "attitude_noise_rad", "gyro_noise_rad_s",
                     "accel_noise_m_s2"):  # fmt: skip
            if not getattr(self, name) >= 0.0:
                raise ParameterError(name, "must be >= 0")
        if not 0.0 < self.filter_alpha < 2.0:
            raise ParameterError("filter_alpha", f"must be in (0, 2), the alpha-beta filter's "
                                 f"stability region (got {self.filter_alpha!r})")  # fmt: skip
        if not 0.0 < self.filter_beta < 4.0 - 2.0 * self.filter_alpha:
            raise ParameterError("filter_beta", f"must be in (0, 4 - 2 filter_alpha) = (0, "
                                 f"{4.0 - 2.0 * self.filter_alpha:g}), the alpha-beta filter's "
                                 f"stability region (got {self.filter_beta!r})")  # fmt: skip
        if self.allocation not in ALLOCATORS:
            raise ParameterError("allocation", f"must be one of {', '.join(ALLOCATORS)} (got "
                                 f"{self.allocation!r})")  # fmt: skip
        if self.history_length < 1:
            raise ParameterError("history_length", "must be >= 1")
        for name in ("seed", "plant_seed"):  # NumPy's seeds, passed as 64-bit integers
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or not 0 <= value < 2**63:
                raise ParameterError(name, f"must be an integer in [0, 2**63) (got {value!r})")
        for name in ("divergence_distance_m", "divergence_rate_rad_s"):
            if not getattr(self, name) > 0.0:
                raise ParameterError(name, "must be > 0")

    def replace(self, **changes: Any) -> SimulationConfig:
        """A copy with some settings changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def timing(self) -> LoopTiming:
        """RK4 steps per control step and per motion-capture sample."""
        return LoopTiming(
            dt=self.dt_s,
            substeps=round(1.0 / (self.controller_rate_hz * self.dt_s)),
            mocap_every=round(1.0 / (self.mocap_rate_hz * self.dt_s)),
        )

    @property
    def dt_control(self) -> float:
        """The control period [s]."""
        return self.timing.substeps * self.dt_s

    def control_steps(self, duration_s: float) -> int:
        """The number of control periods of a flight of ``duration_s`` seconds.

        Raises
        ------
        ParameterError
            If the flight rounds to less than one control period (or is not finite): a
            duration is rounded to whole control periods; or to more than ``2**53`` of them.
        """
        duration = float(duration_s)
        if not np.isfinite(duration):
            raise ParameterError("duration_s", f"must be finite (got {duration:g})")
        periods = duration / self.dt_control
        if periods > 2.0**53:
            raise ParameterError("duration_s", f"must be at most {2.0**53 * self.dt_control:.3g}"
                                 f" s at this control period (got {duration:g})")  # fmt: skip
        if not round(periods) >= 1:
            raise ParameterError("duration_s", f"must be at least one control period "
                                 f"({self.dt_control:g} s; got {duration:g})")  # fmt: skip
        return int(round(periods))

    def noise_groups(self) -> tuple[NoiseGroup, NoiseGroup]:
        """The IMU's normals per control step and the motion capture's per sample.

        The motion-capture sample taken during control step ``k`` (after RK4 step
        ``k * substeps + j + 1``, a multiple of ``mocap_every``) has the index
        ``(k * substeps + substeps) // mocap_every``; index 0 is the sample at ``t = 0``.
        """
        timing = self.timing
        imu = NoiseGroup("imu", 6)
        mocap = NoiseGroup(
            "mocap", 6, timing.substeps, timing.substeps, timing.mocap_every, salt=MOCAP_SALT
        )
        return imu, mocap

    def noise_vector(self) -> np.ndarray:
        """The standard deviations in the loop's layout ``NOISE``."""
        return np.array(
            [self.position_noise_m, self.attitude_noise_rad, self.gyro_noise_rad_s,
             self.accel_noise_m_s2]
        )  # fmt: skip


@dataclass(frozen=True)
class SimulationLog:
    """Time series of one simulation, sampled at the controller rate.

    Attributes
    ----------
    t
        Time [s], shape (N,).
    state
        True state (p, v, q, omega) at t, shape (N, 13).
    position_ref
        ``p_des^E``, shape (N, 3).
    rotation_ref
        ``R_D``, shape (N, 3, 3).
    estimate
        The estimator's output (layout ``ESTIMATE``), shape (N, 18).
    wrench_des
        ``W_des^B`` of the controller (5.4)-(5.7), shape (N, 6).
    wrench_cmd
        ``W_cmd^B`` after the compensator, ``W_des^B + Delta W`` (5.15), shape (N, 6).
    u_cmd
        Actuator commands of the allocation (5.8): 12 rotor thrusts, 6 tilts, shape (N, 18).
    wrench_true
        The plant's ``W^B`` (5.3) averaged over the control period, shape (N, 6).
    status
        Allocation status per sample.
    omega_meas
        Measured body rates, shape (N, 3).
    accel_meas
        Measured specific force (body), shape (N, 3).
    compute_time
        Wall-clock seconds per control step spent in each block, shape (N,) per block.
    diverged
        Whether the flight left the divergence limits.
    diverged_at
        Time of the control step that ended it [s], or ``None``.

    Examples
    --------
    A tenth of a second of the ``pitch`` trajectory, sampled at the 250 Hz controller rate:
    the nominal plant produces the commanded wrench, the allocation is exact throughout, and
    the tracking errors stay below a millimetre and a milliradian:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams, simulate, trajectory
    >>> log = simulate(OmavParams.reference(), trajectory("pitch"), duration_s=0.1)
    >>> log.t.shape, log.state.shape, log.rotation_ref.shape, log.u_cmd.shape
    ((25,), (25, 13), (25, 3, 3), (25, 18))
    >>> set(log.status), log.diverged, log.diverged_at
    ({'exact'}, False, None)
    >>> bool(np.allclose(log.wrench_true, log.wrench_cmd))
    True
    >>> float(np.abs(log.position_error()).max()) < 1e-3  # [m]
    True
    >>> float(np.abs(log.attitude_error()).max()) < 1e-3  # [rad]
    True
    """

    t: np.ndarray
    state: np.ndarray
    position_ref: np.ndarray
    rotation_ref: np.ndarray
    estimate: np.ndarray
    wrench_des: np.ndarray
    wrench_cmd: np.ndarray
    u_cmd: np.ndarray
    wrench_true: np.ndarray
    status: tuple[str, ...]
    omega_meas: np.ndarray
    accel_meas: np.ndarray
    compute_time: dict[str, np.ndarray] = field(default_factory=dict)
    diverged: bool = False
    diverged_at: float | None = None

    def attitude_error(self) -> np.ndarray:
        """Rotation vector of ``R_D^T R`` per sample [rad] (about the body axes)."""
        rot = quaternion_matrices(self.state[:, STATE["q"]])
        err = np.einsum("nji,njk->nik", self.rotation_ref, rot)
        return Rotation.from_matrix(err).as_rotvec()

    def position_error(self) -> np.ndarray:
        """``p - p_des`` per sample, inertial axes [m]."""
        return self.state[:, STATE["p"]] - self.position_ref

    def write_csv(self, path: str | Path) -> Path:
        """Write the flight as a CSV flight log (:mod:`omnispin.toolbox.flight_log`).

        A row per sample; the columns :data:`LOG_COLUMNS` names (time, state, references,
        estimate, wrenches, actuator commands, measurements, allocation status), rotation
        matrices column-major (``R_xy`` is row x, column y). Whether and when the flight
        diverged is in the first line's facts; the blocks' compute times are not written
        (they are the computer's, not the flight's). Returns ``path``.

        Examples
        --------
        Written and read back, the log is the same:

        >>> import tempfile, numpy as np
        >>> from omnispin.toolbox.omav import OmavParams, simulate, trajectory
        >>> log = simulate(OmavParams.reference(), trajectory("pitch"), duration_s=0.1)
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     again = SimulationLog.read_csv(log.write_csv(f"{folder}/flight.csv"))
        >>> bool(np.array_equal(again.u_cmd, log.u_cmd)), again.status == log.status
        (True, True)
        >>> LOG_COLUMNS["u_cmd"][:2], LOG_COLUMNS["u_cmd"][-1], LOG_COLUMNS["rotation_ref"][1]
        (['f_1u_N', 'f_1l_N'], 'alpha_6_rad', 'R_ref_yx')
        """
        columns: dict[str, Any] = {"t_s": self.t}
        for name, labels in LOG_COLUMNS.items():
            values = getattr(self, name)
            if name == "rotation_ref":
                values = np.reshape(values, (-1, 3, 3)).transpose(0, 2, 1)  # column-major
            columns.update(zip(labels, np.reshape(values, (self.t.size, len(labels))).T,
                               strict=True))  # fmt: skip
        columns["status"] = list(self.status)
        facts = {"vehicle_type": "omav", "format": LOG_FORMAT, "diverged": self.diverged,
                 "diverged_at": self.diverged_at}  # fmt: skip
        return write_columns(path, columns, facts)

    @classmethod
    def read_csv(cls, path: str | Path) -> SimulationLog:
        """The flight of a log :meth:`write_csv` wrote (without compute times).

        Raises
        ------
        ParameterError
            Naming the file, when it is not an Omav flight log or lacks a column.
        """
        columns, facts = read_columns(path, log_format=(LOG_FORMAT, "an Omav flight log"),
                                      required=("t_s", "status", *sum(LOG_COLUMNS.values(), [])))
        t = np.asarray(columns["t_s"], dtype=float)
        fields = {name: np.column_stack([columns[c] for c in labels]).astype(float)
                  for name, labels in LOG_COLUMNS.items()}  # fmt: skip
        fields["rotation_ref"] = fields["rotation_ref"].reshape(-1, 3, 3).transpose(0, 2, 1)
        return cls(t=t, status=tuple(columns["status"]) if t.size else (),
                   diverged=bool(facts["diverged"]), diverged_at=facts["diverged_at"],
                   **fields)  # fmt: skip


#: Format of an Omav flight log's facts (:meth:`SimulationLog.write_csv`).
LOG_FORMAT = "omnispin-omav-flight-1"
_ROTATION = tuple(f"{r}{c}" for c in AXES for r in AXES)  # column-major
#: The columns of an Omav flight log, by :class:`SimulationLog` field (besides ``t_s`` and
#: ``status``): the entries of each vector with their units.
LOG_COLUMNS: dict[str, list[str]] = {
    "state": entry_columns(STATE, units={"p": "m", "v": "m_s", "omega": "rad_s"}),
    "position_ref": entry_columns(Layout(("p_ref", 3)), units={"p_ref": "m"}),
    "rotation_ref": entry_columns(Layout(("R_ref", 9)), components={"R_ref": _ROTATION}),
    "estimate": entry_columns(ESTIMATE, "est_", components={"R": _ROTATION},
                              units={"p": "m", "v": "m_s", "omega": "rad_s"}),
    **{f"wrench_{kind}": entry_columns(WRENCH, f"wrench_{kind}_", units={"F": "N", "M": "N_m"})
       for kind in ("des", "cmd", "true")},
    "u_cmd": entry_columns(ACTUATORS, units={"f": "N", "alpha": "rad"}, components={
        "f": tuple(f"{arm + 1}{rotor}" for arm in range(N_ARMS) for rotor in "ul")}),
    "omega_meas": entry_columns(Layout(("omega_meas", 3)), units={"omega_meas": "rad_s"}),
    "accel_meas": entry_columns(Layout(("accel_meas", 3)), units={"accel_meas": "m_s2"}),
}  # fmt: skip


def quaternion_matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of an array of quaternions (w, x, y, z), shape (N, 3, 3).

    Examples
    --------
    The identity and a quarter turn about z; random unit quaternions give rotations (and
    :func:`~omnispin.toolbox.omav.control.matrix_to_quaternion` returns them, up to sign):

    >>> import numpy as np
    >>> from omnispin.toolbox.omav.control import matrix_to_quaternion
    >>> q = np.array([[1.0, 0.0, 0.0, 0.0], [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]])
    >>> R = quaternion_matrices(q)
    >>> R.shape, (R[1].round(12) + 0.0).tolist()
    ((2, 3, 3), [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    >>> q = np.random.default_rng(0).standard_normal((5, 4))
    >>> q /= np.linalg.norm(q, axis=1, keepdims=True)
    >>> R = quaternion_matrices(q)
    >>> orthonormal = np.allclose(R @ R.transpose(0, 2, 1), np.eye(3))
    >>> bool(orthonormal), bool(np.allclose(np.linalg.det(R), 1.0))
    (True, True)
    >>> back = np.array([matrix_to_quaternion(r) for r in R])
    >>> bool(np.allclose(back, np.sign(q[:, :1]) * q))
    True
    """
    return Rotation.from_quat(np.column_stack([q[:, 1:4], q[:, 0]])).as_matrix()


def flown_vehicle(params: OmavParams, true_params: OmavParams | None) -> OmavParams:
    """The vehicle flown: ``true_params``, or ``params`` (the blocks' vehicle) if ``None``.

    Examples
    --------
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> flown_vehicle(omav, None) is omav, flown_vehicle(omav, omav.replace(mass=4.5)).mass
    (True, 4.5)
    >>> flown_vehicle(omav, "heavy")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: true_params: must be OmavParams (got str)
    """
    if true_params is None:
        return params
    if not isinstance(true_params, OmavParams):
        name = type(true_params).__name__
        raise ParameterError("true_params", f"must be OmavParams (got {name})")
    return true_params


def initial_state(trajectory: Trajectory) -> np.ndarray:
    """The rigid-body state on the reference at ``t = 0``.

    Examples
    --------
    The figure-8 starts level at the origin, moving at ``(2 pi / 12 s) (1, 2 x 0.5) m``:

    >>> from omnispin.symbolic.omav import STATE
    >>> from omnispin.toolbox.omav import trajectory
    >>> x0 = STATE.split(initial_state(trajectory("figure8")))
    >>> x0["p"].tolist(), x0["v"].round(4).tolist(), x0["q"].tolist()
    ([0.0, 0.0, 0.0], [0.5236, 0.5236, 0.0], [1.0, 0.0, 0.0, 0.0])
    """
    ref = trajectory.sample(0.0)
    return STATE.pack(
        p=ref.position, v=ref.velocity, q=matrix_to_quaternion(ref.rotation), omega=ref.omega
    )


def initial_specific_force(trajectory: Trajectory, params: OmavParams) -> np.ndarray:
    """The specific force of the reference at ``t = 0``, ``R_D^T (a_D + ||g|| e_z)``.

    Examples
    --------
    Every shipped trajectory starts level and at rest, where the accelerometer reads ``g``
    along body z; a reference held at 30 degrees of roll reads ``g (0, sin 30, cos 30)``:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> omav = OmavParams.reference()
    >>> initial_specific_force(trajectory("pitch"), omav).tolist()
    [0.0, 0.0, 9.81]
    >>> R_D = Rotation.from_euler("x", 30, degrees=True).as_matrix()
    >>> zero = ca.DM.zeros(3)
    >>> held = ca.Function("held", [ca.SX.sym("t")],
    ...                    [zero, zero, zero, ca.DM(R_D.ravel(order="F")), zero, zero])
    >>> initial_specific_force(Trajectory("held", 1.0, held), omav).round(4).tolist()
    [0.0, 4.905, 8.4957]
    """
    ref = trajectory.sample(0.0)
    return ref.rotation.T @ (ref.acceleration + np.array([0.0, 0.0, params.gravity]))


def simulate(
    params: OmavParams,
    trajectory: Trajectory,
    *,
    plant: Any = "nominal",
    controller: Any = None,
    compensator: Any = None,
    allocator: Any = None,
    estimator: Any = None,
    disturbance: Any = None,
    config: SimulationConfig | None = None,
    duration_s: float | None = None,
    flight_code: CompiledOmavFlight | None = None,
    true_params: OmavParams | None = None,
) -> SimulationLog:
    """Fly the closed loop along ``trajectory``; every block may be replaced.

    The vehicle starts on the reference (pose, velocity and rates at ``t = 0``).

    Parameters
    ----------
    params
        Vehicle parameters (the default blocks and the rigid body use them).
    trajectory
        Reference trajectory.
    plant
        True actuation: ``"nominal"``, ``"default"`` or anything
        :func:`omnispin.toolbox.omav.plant.as_plant` accepts.
    controller, compensator, allocator, estimator, disturbance
        The loop's blocks (:mod:`omnispin.toolbox.omav.blocks`); ``None`` gives the default:
        the geometric controller (5.4)-(5.7) with the thesis's gains, no compensation
        (``W_cmd = W_des``), the allocation ``config.allocation`` (5.8), the motion-capture
        and IMU estimator, no external wrench.
    config
        Simulation settings.
    duration_s
        Simulated time [s]; the trajectory's duration by default.
    flight_code
        The compiled C of the flight code
        (:meth:`~omnispin.toolbox.omav.OmavFlightCode.compiled`): it replaces the estimator,
        the controller and the allocator, fed the measurement and the reference of each
        control period, a software-in-the-loop flight of the very code a flight computer
        runs; a ``compensator`` goes between its two halves (``control``, timed as the
        ``controller``, and ``allocate``, timed as the ``allocator``). It is reset first; the
        log's estimate and ``W_des`` are the C's. Its control period and motion-capture period
        must be ``config``'s.
    true_params
        The vehicle flown, when it is not the one the flight computer's blocks were made for
        (``params``): its mass, inertia and geometry drive the rigid body (5.1) and a named
        ``plant`` (``"nominal"``, ``"default"``, ...), e.g. a vehicle heavier than its model.
        ``None``: ``params``.

    Returns
    -------
    SimulationLog
        The flight at the controller rate, up to its divergence if it diverged.

    Raises
    ------
    ParameterError
        If ``duration_s`` is shorter than one control period (``duration_s``), or the flight
        code comes with an estimator, controller or allocator or was built for other periods
        (``flight_code``).
    ValueError
        If a block specification is not understood (:func:`~omnispin.toolbox.omav.plant.
        as_plant`, :mod:`omnispin.toolbox.omav.blocks`).

    Examples
    --------
    A compensator that adds a constant torque shows up in the log as ``W_cmd - W_des``:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams, simulate, trajectory
    >>> offset = np.array([0, 0, 0, 0.0, 0.0, 0.2])
    >>> log = simulate(OmavParams.reference(), trajectory("pitch"),
    ...                compensator=lambda w: w + offset, duration_s=0.1)
    >>> np.allclose(log.wrench_cmd - log.wrench_des, offset)
    True

    The compiled C of the flight code flown in place of the default blocks (the pitching
    trajectory starts at rest, level, at the origin, where the flight code's estimator starts
    by default) flies their flight:

    >>> from omnispin.toolbox.omav import OmavFlightCode
    >>> omav = OmavParams.reference()
    >>> c = simulate(omav, trajectory("pitch"), plant="default", duration_s=0.5,
    ...              flight_code=OmavFlightCode.geometric(omav).compiled())
    >>> blocks = simulate(omav, trajectory("pitch"), plant="default", duration_s=0.5)
    >>> bool(np.allclose(c.state, blocks.state, rtol=0, atol=1e-9)), c.t.size
    (True, 125)
    """
    config = config or SimulationConfig()
    timing = config.timing
    dt, substeps, every = timing.dt, timing.substeps, timing.mocap_every
    dt_control = config.dt_control
    if flight_code is not None:
        _check_flight_code(flight_code, config, controller=controller, allocator=allocator,
                           estimator=estimator)  # fmt: skip
        flight_code.reset()
    x = initial_state(trajectory)
    blocks = loop_blocks(
        params, trajectory, config, plant=plant, controller=controller,
        compensator=compensator, allocator=allocator, estimator=estimator,
        disturbance=disturbance, true_params=true_params,
    )  # fmt: skip
    blocks.reset()
    step = rk4_step()
    sample = mocap_sample()
    vehicle = flown_vehicle(params, true_params)
    p_vec = vehicle.vector()
    no_disturbance = np.zeros(6)
    duration = trajectory.duration_s if duration_s is None else float(duration_s)
    n_control = config.control_steps(duration)
    keys = flight_keys(config.seed, np.array([0]))
    imu_group, mocap_group = config.noise_groups()
    mocap_std = np.array([config.position_noise_m, config.attitude_noise_rad])

    def take_mocap(state: np.ndarray, index: int) -> tuple[np.ndarray, np.ndarray]:
        p_m, r_m = sample(state, normals(keys, mocap_group, index)[:, 0], mocap_std)
        return np.asarray(p_m).ravel(), np.asarray(r_m).reshape(3, 3, order="F")

    mocap_p, mocap_r = take_mocap(x, 0)
    mocap_new = True
    accel_true = initial_specific_force(trajectory, vehicle)
    times: deque[float] = deque(maxlen=config.history_length)
    commands: deque[np.ndarray] = deque(maxlen=config.history_length)
    logs: dict[str, list] = {
        key: []
        for key in SimulationLog.__dataclass_fields__
        if key not in ("compute_time", "diverged", "diverged_at")
    }
    clock = {role: [] for role in ROLES}
    diverged_at = None

    def timed(role: str, function: Any, *args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        out = function(*args, **kwargs)
        clock[role][-1] += time.perf_counter() - start
        return out

    for k in range(n_control):
        t = k * dt_control
        for role in ROLES:
            clock[role].append(0.0)
        w_gyro, w_accel = np.split(normals(keys, imu_group, k)[:, 0], 2)
        gyro = x[STATE["omega"]] + config.gyro_noise_rad_s * w_gyro
        accel = accel_true + config.accel_noise_m_s2 * w_accel
        measurement = Measurement(gyro, accel, mocap_p, mocap_r, mocap_new, t)
        reference = trajectory.sample(t)
        if flight_code is None:
            estimate = timed("estimator", blocks.estimator, measurement)
            wrench_des = np.asarray(
                timed("controller", blocks.controller, reference, estimate, dt_control),
                dtype=float,
            ).ravel()
            wrench_cmd = timed("compensator", blocks.compensate, wrench_des, estimate, t)
            result = timed("allocator", blocks.allocator, wrench_cmd)
            u, status = np.asarray(result.u, dtype=float).ravel(), result.status
        else:  # the C's two halves, the compensator between them
            code, wrench_des = timed("controller", flight_code.control, measurement.vector(),
                                     reference.vector())  # fmt: skip
            estimate = Estimate.from_vector(flight_code.estimate)
            wrench_cmd = (timed("compensator", blocks.compensate, wrench_des, estimate, t)
                          if code == "ok" else wrench_des)  # fmt: skip
            allocated, u, bits = timed("allocator", flight_code.allocate, wrench_cmd)
            status = code if code != "ok" else (
                status_name(bits) if allocated == "ok" else allocated)
        times.append(t)
        commands.append(u)
        history_times, history_commands = np.array(times), np.array(commands)
        x_k = x
        wrench_sum = np.zeros(6)
        mocap_new = False
        for j in range(substeps):
            history = CommandHistory(t + j * dt, dt, history_times, history_commands)
            wrench = timed("plant", blocks.plant, u, history, x)
            w_dist = (
                no_disturbance
                if blocks.disturbance is None
                else np.asarray(timed("disturbance", blocks.disturbance, t + j * dt, x)).ravel()
            )
            x = np.asarray(step(x, wrench, w_dist, p_vec, dt)).ravel()
            wrench_sum += wrench
            accel_true = (wrench[WRENCH["F"]] + w_dist[WRENCH["F"]]) / vehicle.mass
            if (k * substeps + j + 1) % every == 0:
                mocap_p, mocap_r = take_mocap(x, (k * substeps + j + 1) // every)
                mocap_new = True
        with np.errstate(over="ignore", invalid="ignore"):  # a state blown up: diverged
            distance = np.linalg.norm(x[STATE["p"]] - reference.position)
            rate = np.linalg.norm(x[STATE["omega"]])
        if not (
            np.all(np.isfinite(x))
            and distance < config.divergence_distance_m
            and rate < config.divergence_rate_rad_s
        ):
            diverged_at = t
            for role in ROLES:
                clock[role].pop()
            break
        logs["t"].append(t)
        logs["state"].append(x_k)
        logs["position_ref"].append(reference.position)
        logs["rotation_ref"].append(reference.rotation)
        logs["estimate"].append(estimate.vector())
        logs["wrench_des"].append(wrench_des)
        logs["wrench_cmd"].append(wrench_cmd)
        logs["u_cmd"].append(u)
        logs["wrench_true"].append(wrench_sum / substeps)
        logs["status"].append(status)
        logs["omega_meas"].append(gyro)
        logs["accel_meas"].append(accel)

    arrays = {key: np.array(value) for key, value in logs.items() if key != "status"}
    return SimulationLog(
        status=tuple(logs["status"]),
        compute_time={role: np.array(v) for role, v in clock.items()},
        diverged=diverged_at is not None,
        diverged_at=diverged_at,
        **arrays,
    )


def _check_flight_code(flight_code: CompiledOmavFlight, config: SimulationConfig,
                       **blocks: Any) -> None:  # fmt: skip
    """The flight code replaces those blocks and runs at ``config``'s periods."""
    given = sorted(role for role, block in blocks.items() if block is not None)
    if given:
        raise ParameterError("flight_code", "replaces the estimator, controller and "
                             f"allocator: pass none of them (got {', '.join(given)})")
    parts = flight_code.flight.params.split(flight_code.parameters)
    periods = {
        "control period": (float(parts["controller"][CONTROLLER_PARAMETERS["dt"]][0]),
                           config.dt_control),
        "motion-capture period": (float(parts["estimator"][ESTIMATOR_PARAMETERS["dt_mocap"]][0]),
                                  config.timing.mocap_every * config.timing.dt),
    }  # fmt: skip
    for name, (built, flown) in periods.items():
        if not np.isclose(built, flown, rtol=1e-9, atol=0.0):
            raise ParameterError("flight_code", f"was built for a {name} of {built:g} s; the "
                                 f"simulation's is {flown:g} s")  # fmt: skip


def tracking_errors(log: SimulationLog) -> dict[str, list[float] | float | int | bool]:
    """RMS and maximum tracking errors per axis, and allocation-status counts.

    Attitude errors are the components of the rotation vector of ``R_D^T R`` (body axes)
    [deg]; position errors are per inertial axis [m]. ``rate_limited_samples`` counts the
    control steps at which the allocation limited a tilt change to the servo rate;
    ``tilt_rate_max_rad_s`` is the largest tilt rate the commands asked for. To first order
    the attitude error is ``e_R`` of (5.4).

    Parameters
    ----------
    log
        A flight (:func:`simulate`, or :meth:`~omnispin.toolbox.omav.batch.BatchLog.flight`
        of a batch).

    Returns
    -------
    dict
        ``attitude_rms_deg``, ``attitude_max_deg`` (3 each), ``position_rms_m``,
        ``position_max_m`` (3 each), ``samples``, ``saturated_samples`` (the allocation
        (5.8) saturated or infeasible), ``rate_limited_samples``, ``tilt_rate_max_rad_s``
        and ``diverged``. A flight that diverged before its first sample has ``samples`` 0
        and ``None`` for every error.

    Examples
    --------
    The nominal plant is what the allocation assumes; the default mismatch (5.3) degrades
    the tracking of the figure-8 by two orders of magnitude:

    >>> from omnispin.toolbox.omav import OmavParams, simulate, trajectory
    >>> omav, figure8 = OmavParams.reference(), trajectory("figure8")
    >>> nominal = tracking_errors(simulate(omav, figure8, duration_s=0.5))
    >>> default = tracking_errors(simulate(omav, figure8, plant="default", duration_s=0.5))
    >>> nominal["samples"], max(nominal["attitude_rms_deg"]) < 0.05, nominal["diverged"]
    (125, True, False)
    >>> bool(max(default["attitude_rms_deg"]) > 100 * max(nominal["attitude_rms_deg"]))
    True
    """
    if log.t.size == 0:
        errors = ("attitude_rms_deg", "attitude_max_deg", "position_rms_m", "position_max_m",
                  "tilt_rate_max_rad_s")  # fmt: skip
        return {**dict.fromkeys(errors), "samples": 0, "saturated_samples": 0,
                "rate_limited_samples": 0, "diverged": bool(log.diverged)}  # fmt: skip
    att = np.rad2deg(log.attitude_error())
    pos = log.position_error()
    tilts = log.u_cmd[:, ACTUATORS["alpha"]]
    dt = float(np.median(np.diff(log.t))) if log.t.size > 1 else 1.0
    rates = np.abs(np.diff(tilts, axis=0)) / dt if log.t.size > 1 else np.zeros((1, 6))
    return {
        "attitude_rms_deg": np.sqrt(np.mean(att**2, axis=0)).tolist(),
        "attitude_max_deg": np.max(np.abs(att), axis=0).tolist(),
        "position_rms_m": np.sqrt(np.mean(pos**2, axis=0)).tolist(),
        "position_max_m": np.max(np.abs(pos), axis=0).tolist(),
        "samples": int(log.t.size),
        "saturated_samples": int(sum(s in ("saturated", "infeasible") for s in log.status)),
        "rate_limited_samples": int(sum(s == "rate_limited" for s in log.status)),
        "tilt_rate_max_rad_s": float(np.max(rates)),
        "diverged": bool(log.diverged),
    }
