"""LQR control, steady-state Kalman filter and saturation probability (Part A, (4.42)-(4.54)).

The controller and estimator act on the motor-augmented reduced system ``(A_c, B_c)`` of
(4.43), state order (4.58) (:data:`STATE_NAMES`; deviations from hover in the C/L-frames),
input ``u = f_com - f_bar`` (4.45):

* :func:`design_controller` -- continuous LQR (4.44) (:func:`control.lqr`), zero-order hold
  (4.46), discrete LQR with the per-step weights ``Q dt``, ``R dt`` (:func:`control.dlqr`) and
  the steady-state Kalman filter (4.49) (:func:`kalman_gain`, designed for the actuator noise
  plus model-error noise, :func:`filter_process_covariance`);
* :func:`saturation_probability` -- the extended closed loop (4.51)-(4.53)
  (:func:`extended_system`) and the thrust-command variance (4.54).

The conventions -- measurement rates, the filter's process noise, the extended loop and where
it departs from the printed (4.52) -- are set out in ``docs/monospinner-design.md``.

Examples
--------
>>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
>>> design = design_controller(MonospinnerParams.reference())
>>> result = saturation_probability(design)
>>> round(result.log10_probability, 1), round(result.f_bar, 2)  # per 1 ms control step
(-7.5, 2.12)
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import control
import numpy as np
from omnispin.symbolic.monospinner import REDUCED_BLOCKS, REDUCED_LAYOUT, REDUCED_STATES
from omnispin.symbolic.monospinner_loop import MEASURED_STATES as MEASURED_STATE_NAMES
from omnispin.toolbox.controllability import PBHResult, pbh_test
from omnispin.toolbox.monospinner.analysis import Analysis, Linearization, analyze
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.params import ParameterError, scalar
from scipy.signal import cont2discrete
from scipy.special import log_ndtr

__all__ = [
    "HOVER_THRUST_FRACTION",
    "MEASURED_STATES",
    "N_STATES",
    "STATE_NAMES",
    "ControllerDesign",
    "ExtendedSystem",
    "LQRCosts",
    "NoHoverSolutionError",
    "NoiseModel",
    "SaturationResult",
    "UncontrollableDesignError",
    "design_controller",
    "discretize",
    "extended_matrices",
    "extended_system",
    "filter_process_covariance",
    "gaussian_saturation",
    "integral_gains",
    "kalman_gain",
    "measurement_matrix",
    "saturation_probability",
    "thrust_command_variance",
]

#: Hover at about 75 % of the maximum thrust (section 5.2): default ``f_max = f_bar / 0.75``.
HOVER_THRUST_FRACTION = 0.75

#: Names of the states of the motor-augmented reduced system (4.43), order (4.58).
STATE_NAMES: tuple[str, ...] = REDUCED_STATES
#: Number of states of the motor-augmented reduced system (4.43).
N_STATES = len(STATE_NAMES)
#: Indices of the measured states (4.48): all but the velocities.
MEASURED_STATES: tuple[int, ...] = tuple(REDUCED_LAYOUT.index(n) for n in MEASURED_STATE_NAMES)


@dataclass(frozen=True)
class NoiseModel:
    """Measurement and actuator noise of the Monospinner's closed loop, SI units.

    The thesis's noise levels were "identified by dedicated experiments" and are not given;
    the defaults are documented choices (see ``docs/monospinner-design.md``):

    Attributes
    ----------
    position_std_m
        Motion-capture position noise per 50 Hz sample (default 1 mm, typical of an infrared
        motion-capture system in a small indoor space).
    attitude_std_rad
        Motion-capture roll/pitch noise per 50 Hz sample (default 0.01 rad, about 0.6 deg:
        markers on a 30 cm vehicle, attitude transmitted wirelessly).
    gyro_std_rad_s
        Rate-gyro noise per 1 kHz sample (default 0.05 rad/s: MEMS noise density of about
        0.01 deg/s/sqrt(Hz) plus propeller vibration, which dominates on a single-rotor
        vehicle).
    motor_force_std_N
        Noise of the motor-force estimate from the ESC's speed measurement via (4.5), per
        1 kHz sample (default 0.02 N: a speed resolution of about 3 rad/s at the hover speed
        of about 640 rad/s, ``2 kappa_f w dw``).
    actuator_std_N
        Actuator noise ``w_act`` of (4.50) on the thrust command, per control step (default
        0.1 N, about 5 % of the hover thrust: thrust fluctuations of a small propeller at a
        fixed command). With the defaults it dominates the thrust-command variance, because
        the filter, designed for this noise, smooths the measurement noise strongly.
    mocap_rate_hz
        Motion-capture rate (50 Hz, section 7).
    control_rate_hz
        Rate of the controller and estimator (1 kHz, section 7).
    model_error_attitude
        Filter design only: spectral density of the model error of the roll/pitch kinematics
        [rad s^-1 Hz^-1/2] (default 0.1). See the module docstring.
    model_error_rates
        Filter design only: spectral density of the model error of the body-rate dynamics
        (4.2) [rad s^-2 Hz^-1/2] (default 30: unmodelled angular accelerations of the order of
        the gyroscopic and thrust terms during a throw). See the module docstring.

    Raises
    ------
    ParameterError
        If a standard deviation or rate is not a finite number > 0, a model-error density is
        negative, or ``mocap_rate_hz > control_rate_hz``; the error names the field.

    Examples
    --------
    The filter runs at 1 kHz, 20 steps per 50 Hz motion-capture sample, so the per-step
    position and attitude noise (4.47) is ``sqrt(20)`` times the per-sample value:

    >>> import numpy as np
    >>> noise = NoiseModel()
    >>> noise.dt, noise.rate_ratio
    (0.001, 20.0)
    >>> noise.measurement_std().round(4).tolist()  # s (3), phi, theta, p, q, r, f_P
    [0.0045, 0.0045, 0.0045, 0.0447, 0.0447, 0.05, 0.05, 0.05, 0.02]
    >>> bool(np.isclose(noise.measurement_std()[0], np.sqrt(20) * noise.position_std_m))
    True
    >>> NoiseModel(mocap_rate_hz=2000.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: noise.mocap_rate_hz: must be <= ...
    """

    position_std_m: float = 1e-3
    attitude_std_rad: float = 0.01
    gyro_std_rad_s: float = 0.05
    motor_force_std_N: float = 0.02
    actuator_std_N: float = 0.1
    mocap_rate_hz: float = 50.0
    control_rate_hz: float = 1000.0
    model_error_attitude: float = 0.1
    model_error_rates: float = 30.0

    def __post_init__(self) -> None:
        for name in (
            "position_std_m",
            "attitude_std_rad",
            "gyro_std_rad_s",
            "motor_force_std_N",
            "actuator_std_N",
            "mocap_rate_hz",
            "control_rate_hz",
        ):
            scalar(getattr(self, name), f"noise.{name}", positive=True)
        for name in ("model_error_attitude", "model_error_rates"):
            scalar(getattr(self, name), f"noise.{name}", nonnegative=True)
        if self.mocap_rate_hz > self.control_rate_hz:
            raise ParameterError(
                "noise.mocap_rate_hz", "must be <= noise.control_rate_hz (the filter rate)"
            )

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.control_rate_hz

    @property
    def rate_ratio(self) -> float:
        """``control_rate_hz / mocap_rate_hz``: the variance inflation of the mocap channels."""
        return self.control_rate_hz / self.mocap_rate_hz

    def measurement_std(self) -> np.ndarray:
        """Per-control-step standard deviations of ``w_meas`` (4.47), order of (4.48).

        Position and attitude are inflated by ``sqrt(rate_ratio)`` (module docstring).
        """
        mocap = np.sqrt(self.rate_ratio)
        return np.array(
            [self.position_std_m * mocap] * 3
            + [self.attitude_std_rad * mocap] * 2
            + [self.gyro_std_rad_s] * 3
            + [self.motor_force_std_N]
        )

    def measurement_covariance(self) -> np.ndarray:
        """Covariance of ``w_meas`` (4.47) per control step, 9x9 diagonal."""
        return np.diag(self.measurement_std() ** 2)


@dataclass(frozen=True)
class LQRCosts:
    """Diagonal LQR weights of (4.44), thesis defaults (section 4).

    Attributes
    ----------
    position
        Weight of ``s_x, s_y, s_z`` [m^-2 s^-1] (thesis: 1).
    roll_pitch
        Weight of ``phi, theta`` [rad^-2 s^-1] (thesis: 10).
    input
        Weight of ``u`` [N^-2 s^-1] (thesis: 1).
    velocity, body_rates, motor_force
        Weights of the remaining states (thesis: 0).

    Raises
    ------
    ParameterError
        If a state weight is negative or the input weight is not > 0 (``R`` must be positive
        definite for (4.44)); the error names the field.

    Examples
    --------
    The thesis weights on the diagonal of ``Q``, in the state order (4.58):

    >>> import numpy as np
    >>> costs = LQRCosts()
    >>> np.diag(costs.Q()).tolist(), costs.R().tolist()  # s, v, phi, theta, omega, f_P
    ([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 10.0, 10.0, 0.0, 0.0, 0.0, 0.0], [[1.0]])
    >>> LQRCosts(input=0.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: costs.input: must be > 0 (got 0)
    """

    position: float = 1.0
    roll_pitch: float = 10.0
    input: float = 1.0
    velocity: float = 0.0
    body_rates: float = 0.0
    motor_force: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position", "roll_pitch", "velocity", "body_rates", "motor_force"):
            scalar(getattr(self, name), f"costs.{name}", nonnegative=True)
        scalar(self.input, "costs.input", positive=True)

    def Q(self) -> np.ndarray:
        """State weight (12x12), state order (4.58)."""
        return np.diag(
            [self.position] * 3
            + [self.velocity] * 3
            + [self.roll_pitch] * 2
            + [self.body_rates] * 3
            + [self.motor_force]
        )

    def R(self) -> np.ndarray:
        """Input weight (1x1)."""
        return np.array([[self.input]])


def measurement_matrix() -> np.ndarray:
    """``C_d`` of (4.48): 9x12, every state but the velocities.

    Examples
    --------
    >>> C_d = measurement_matrix()
    >>> C_d.shape, [STATE_NAMES[j] for j in C_d.argmax(axis=1)]
    ((9, 12), ['s_x', 's_y', 's_z', 'phi', 'theta', 'p', 'q', 'r', 'f_P'])
    >>> bool((C_d @ C_d.T == np.eye(9)).all())  # one distinct state per row
    True
    """
    C = np.zeros((len(MEASURED_STATES), N_STATES))
    C[np.arange(len(MEASURED_STATES)), MEASURED_STATES] = 1.0
    return C


@dataclass(frozen=True)
class ControllerDesign:
    """LQR controller and steady-state Kalman filter of one vehicle about its hover solution.

    Attributes
    ----------
    lin
        The linearization the design is based on (``A_c``, ``B_c``, equilibrium).
    K
        Continuous LQR gain (1x12), ``u = -K x`` (4.44).
    dt
        Control period [s].
    A_d, B_d
        Zero-order-hold discretization (4.46).
    K_d
        Discrete LQR gain (1x12), ``u[k] = -K_d x_hat[k]`` (4.50).
    C_d
        Measurement matrix (4.48), 9x12.
    K_f
        Steady-state Kalman filter gain (12x9) of (4.49).
    noise
        The noise model the filter and the saturation analysis assume.
    f_bar
        Hover thrust (4.11) [N].
    max_thrust
        Maximum thrust [N]: the vehicle's, or ``f_bar / 0.75`` if it has none.
    costs
        The LQR weights.

    Examples
    --------
    Both gains stabilise: the continuous loop ``A_c - B_c K`` has its eigenvalues in the
    left half-plane, the discrete loop ``A_d - B_d K_d`` inside the unit circle:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> lin = design.lin
    >>> bool(np.linalg.eigvals(lin.A_c - lin.B_c @ design.K).real.max() < 0)
    True
    >>> bool(np.abs(np.linalg.eigvals(design.A_d - design.B_d @ design.K_d)).max() < 1)
    True
    """

    lin: Linearization
    K: np.ndarray
    dt: float
    A_d: np.ndarray
    B_d: np.ndarray
    K_d: np.ndarray
    C_d: np.ndarray
    K_f: np.ndarray
    noise: NoiseModel
    f_bar: float
    max_thrust: float
    costs: LQRCosts


class UncontrollableDesignError(ValueError):
    """The pair ``(A_c, B_c)`` is not controllable, so no LQR (4.44) is designed.

    Attributes
    ----------
    pbh
        The PBH test result on ``(A_c, B_c)``; ``pbh.uncontrollable_modes`` lists the modes.

    Examples
    --------
    The reference vehicle with its thrust through the centre of mass and a diagonal inertia
    (case 3 of section 3.2) cannot be tilted: the modes at ``+-|omega_bar| i`` are
    uncontrollable, and no LQR is designed:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, analyze
    >>> vehicle = MonospinnerParams.reference().replace(
    ...     prop_position=np.zeros(3), inertia=np.diag([1e-3, 3e-3, 4e-3]))
    >>> design_controller(vehicle)
    Traceback (most recent call last):
    ...
    omnispin...UncontrollableDesignError: monospinner-reference: (A_c, B_c) of (4.43) is not ...
    >>> try:
    ...     design_controller(vehicle)
    ... except UncontrollableDesignError as error:
    ...     pbh = error.pbh
    >>> modes = [mode.eigenvalue for mode in pbh.uncontrollable_modes]
    >>> pbh.stabilizable, [(round(z.real, 9) + 0.0, round(z.imag, 3)) for z in modes[:2]]
    (False, [(0.0, 22.084), (0.0, -22.084)])
    >>> round(analyze(vehicle).linearization.omega_bar, 3)  # |omega_bar|
    22.084
    """

    def __init__(self, pbh: PBHResult, vehicle: str = "") -> None:
        self.pbh = pbh
        modes = ", ".join(
            f"{m.eigenvalue.real:.4g}{m.eigenvalue.imag:+.4g}j (PBH rank {m.rank} < {m.size})"
            for m in pbh.uncontrollable_modes
        )
        kind = "stabilizable" if pbh.stabilizable else "not even stabilizable"
        label = f"{vehicle}: " if vehicle else ""
        super().__init__(
            f"{label}(A_c, B_c) of (4.43) is not controllable ({kind}); "
            f"uncontrollable modes: {modes}"
        )


class NoHoverSolutionError(ValueError):
    """The vehicle has no hover solution (4.11)-(4.12), so there is nothing to linearize.

    Examples
    --------
    The reference vehicle needs 2.12 N to hover (4.61); with a 1 N motor it cannot:

    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> weak = MonospinnerParams.reference().replace(max_thrust=1.0)
    >>> design_controller(weak)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.monospinner.control.NoHoverSolutionError: monospinner-reference: no hover ...
    """


def discretize(A_c: np.ndarray, B_c: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization (4.46) of ``(A_c, B_c)`` with period ``dt``.

    Examples
    --------
    The double integrator has the exact ZOH model ``[[1, dt], [0, 1]]``, ``(dt^2/2, dt)``,
    and ``A_d`` is the matrix exponential ``exp(A_c dt)``:

    >>> import numpy as np
    >>> from scipy.linalg import expm
    >>> A_d, B_d = discretize(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([0.0, 1.0]), 0.1)
    >>> A_d.round(12).tolist(), B_d.ravel().round(12).tolist()
    ([[1.0, 0.1], [0.0, 1.0]], [0.005, 0.1])
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, analyze
    >>> lin = analyze(MonospinnerParams.reference()).linearization
    >>> A_d, B_d = discretize(lin.A_c, lin.B_c, 0.001)
    >>> bool(np.allclose(A_d, expm(lin.A_c * 0.001))), B_d.shape
    (True, (12, 1))
    """
    n = A_c.shape[0]
    A_d, B_d, *_ = cont2discrete(
        (A_c, B_c.reshape(n, 1), np.eye(n), np.zeros((n, 1))), dt, method="zoh"
    )
    return np.asarray(A_d), np.asarray(B_d)


def filter_process_covariance(B_d: np.ndarray, noise: NoiseModel) -> np.ndarray:
    """Per-step process covariance the Kalman filter is designed for (12x12, or stacked).

    ``B_d actuator_std**2 B_d^T`` plus the model-error terms ``density**2 dt`` on phi, theta
    (``model_error_attitude``) and p, q, r (``model_error_rates``); see the module docstring.
    ``B_d`` is (12, 1) or stacked (..., 12, 1).

    Examples
    --------
    Without model error it is the actuator noise through ``B_d`` alone (rank 1); the
    defaults add ``0.1^2 dt`` on phi, theta and ``30^2 dt`` on p, q, r:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> bare = NoiseModel(model_error_attitude=0.0, model_error_rates=0.0)
    >>> Q0 = filter_process_covariance(design.B_d, bare)
    >>> bool(np.allclose(Q0, 0.1**2 * design.B_d @ design.B_d.T)), int(np.linalg.matrix_rank(Q0))
    (True, 1)
    >>> Q = filter_process_covariance(design.B_d, NoiseModel())
    >>> np.diag(Q - Q0).round(6).tolist()  # s, v, phi, theta, p, q, r, f_P
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e-05, 1e-05, 0.9, 0.9, 0.9, 0.0]
    >>> filter_process_covariance(np.stack([design.B_d, design.B_d]), NoiseModel()).shape
    (2, 12, 12)
    """
    B_d = np.asarray(B_d)
    model = np.zeros(N_STATES)
    model[REDUCED_LAYOUT["phi"]] = model[REDUCED_LAYOUT["theta"]] = noise.model_error_attitude**2
    model[REDUCED_BLOCKS["omega"]] = noise.model_error_rates**2
    return noise.actuator_std_N**2 * (B_d @ np.swapaxes(B_d, -1, -2)) + np.diag(model) * noise.dt


def kalman_gain(A_d: np.ndarray, B_d: np.ndarray, noise: NoiseModel) -> np.ndarray:
    """Steady-state Kalman gain ``K_f`` (12x9) of the filter form (4.49).

    :func:`control.dlqe` solves the filter Riccati equation for the a-priori covariance ``P``
    with the process covariance of :func:`filter_process_covariance` and the measurement
    noise (4.47); the correction gain of (4.49) is ``K_f = P C_d^T (C_d P C_d^T + R)^-1``
    (dlqe's own gain is ``A_d K_f``, the one-step predictor form).

    Examples
    --------
    The estimation error of the filter (4.49) evolves with ``(I - K_f C_d) A_d``, which is
    stable:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> K_f = kalman_gain(design.A_d, design.B_d, design.noise)
    >>> K_f.shape, bool(np.allclose(K_f, design.K_f))
    ((12, 9), True)
    >>> error = (np.eye(12) - K_f @ measurement_matrix()) @ design.A_d
    >>> bool(np.abs(np.linalg.eigvals(error)).max() < 1)
    True
    """
    C_d = measurement_matrix()
    R = noise.measurement_covariance()
    Q = filter_process_covariance(B_d, noise)
    _, P, _ = control.dlqe(A_d, np.eye(N_STATES), C_d, Q, R)
    S = C_d @ P @ C_d.T + R
    return np.linalg.solve(S, C_d @ P).T


def design_controller(
    params: MonospinnerParams,
    costs: LQRCosts = LQRCosts(),  # noqa: B008 (frozen dataclass)
    noise: NoiseModel = NoiseModel(),  # noqa: B008 (frozen dataclass)
    analysis: Analysis | None = None,
) -> ControllerDesign:
    """LQR (4.44), its discrete version (4.46) and the steady-state Kalman filter (4.49).

    Parameters
    ----------
    params
        The vehicle.
    costs
        LQR weights; thesis defaults.
    noise
        Noise model of (4.47) and (4.50), which also sets the control rate.
    analysis
        A precomputed :func:`omnispin.toolbox.monospinner.analysis.analyze` of ``params``.

    Returns
    -------
    ControllerDesign

    Raises
    ------
    NoHoverSolutionError
        If the vehicle has no hover solution.
    UncontrollableDesignError
        If ``(A_c, B_c)`` fails the PBH test; it carries the PBH diagnosis.

    Examples
    --------
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> design.dt, design.K_d.shape, design.K_f.shape  # 1 kHz, u = -K_d x_hat, (4.49)
    (0.001, (1, 12), (12, 9))
    >>> round(design.f_bar, 3), round(design.max_thrust, 3)  # hover thrust (4.11), limit [N]
    (2.119, 2.827)
    """
    if analysis is None:
        analysis = analyze(params)
    lin = analysis.linearization
    if lin is None:
        raise NoHoverSolutionError(f"{params.name}: no hover solution ({analysis.hover.reason})")
    pbh = (
        analysis.controllability.augmented
        if analysis.controllability is not None
        else pbh_test(lin.A_c, lin.B_c)
    )
    if not pbh.controllable:
        raise UncontrollableDesignError(pbh, params.name)
    Q, R = costs.Q(), costs.R()
    K, _, _ = control.lqr(lin.A_c, lin.B_c, Q, R)
    dt = noise.dt
    A_d, B_d = discretize(lin.A_c, lin.B_c, dt)
    K_d, _, _ = control.dlqr(A_d, B_d, Q * dt, R * dt)
    max_thrust = (
        params.max_thrust if params.max_thrust is not None else lin.f_bar / HOVER_THRUST_FRACTION
    )
    return ControllerDesign(
        lin=lin,
        K=np.asarray(K),
        dt=dt,
        A_d=A_d,
        B_d=B_d,
        K_d=np.asarray(K_d),
        C_d=measurement_matrix(),
        K_f=kalman_gain(A_d, B_d, noise),
        noise=noise,
        f_bar=lin.f_bar,
        max_thrust=float(max_thrust),
        costs=costs,
    )


@dataclass(frozen=True)
class ExtendedSystem:
    """The extended closed loop (4.53) and the covariance of its noise.

    ``x_tilde[k+1] = A x_tilde[k] + B w_tilde[k]`` and ``u_true[k] = C x_tilde[k] +
    D w_tilde[k]``; ``P_w`` is the covariance of ``w_tilde``.

    Examples
    --------
    The true input is the command on the estimate, ``-K_d x_hat``, plus the actuator noise,
    the last entry of ``w_tilde``, whose covariance follows that of ``w_meas``:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> ext = extended_system(design)
    >>> bool((ext.C[:, :12] == 0).all()), bool(np.array_equal(ext.C[:, 12:], -design.K_d))
    (True, True)
    >>> ext.D.tolist()
    [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]]
    >>> bool(np.allclose(ext.P_w[:9, :9], design.noise.measurement_covariance()))
    True
    >>> round(float(ext.P_w[9, 9]), 12), design.noise.actuator_std_N  # w_act
    (0.01, 0.1)
    """

    A: np.ndarray  #: 24x24 (or stacked, ..., 24, 24)
    B: np.ndarray  #: 24x10 (or stacked)
    C: np.ndarray  #: 1x24 (or stacked)
    D: np.ndarray  #: 1x10
    P_w: np.ndarray  #: 10x10, covariance of w_tilde = (w_meas[k+1], w_act[k])


def extended_system(design: ControllerDesign) -> ExtendedSystem:
    """Matrices of the extended closed loop (4.51)-(4.53) (see the module docstring).

    Examples
    --------
    By the separation principle the eigenvalues of the extended loop are those of the
    controller, ``A_d - B_d K_d``, and of the filter, ``(I - K_f C_d) A_d``:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> ext = extended_system(design)
    >>> ext.A.shape, ext.B.shape, ext.C.shape, ext.P_w.shape
    ((24, 24), (24, 10), (1, 24), (10, 10))
    >>> control_poles = np.linalg.eigvals(design.A_d - design.B_d @ design.K_d)
    >>> I_KC = np.eye(12) - design.K_f @ design.C_d
    >>> both = np.concatenate([control_poles, np.linalg.eigvals(I_KC @ design.A_d)])
    >>> bool(all(np.abs(both - z).min() < 1e-6 for z in np.linalg.eigvals(ext.A)))
    True
    """
    return extended_matrices(design.A_d, design.B_d, design.K_d, design.K_f, design.noise)


def extended_matrices(
    A_d: np.ndarray, B_d: np.ndarray, K_d: np.ndarray, K_f: np.ndarray, noise: NoiseModel
) -> ExtendedSystem:
    """:func:`extended_system` from the bare matrices; they may be stacked (leading axes).

    Shapes: ``A_d`` (..., 12, 12), ``B_d`` (..., 12, 1), ``K_d`` (..., 1, 12), ``K_f``
    (..., 12, 9).

    Examples
    --------
    The reference vehicle and the thesis's chosen design stacked: each slice is the extended
    loop of that design alone:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.mass_model import design_vehicle
    >>> vehicles = [MonospinnerParams.reference(), design_vehicle((-0.32, -0.03))]
    >>> designs = [design_controller(vehicle) for vehicle in vehicles]
    >>> A_d, B_d, K_d, K_f = (np.stack([getattr(d, name) for d in designs])
    ...                       for name in ("A_d", "B_d", "K_d", "K_f"))
    >>> ext = extended_matrices(A_d, B_d, K_d, K_f, NoiseModel())
    >>> ext.A.shape, ext.B.shape, ext.C.shape, ext.D.shape, ext.P_w.shape
    ((2, 24, 24), (2, 24, 10), (2, 1, 24), (1, 10), (10, 10))
    >>> one = [extended_system(d) for d in designs]
    >>> [bool(np.array_equal(ext.A[k], one[k].A) and np.array_equal(ext.B[k], one[k].B))
    ...  for k in range(2)]
    [True, True]
    """
    A_d = np.asarray(A_d)
    n = A_d.shape[-1]
    lead = A_d.shape[:-2]
    C_d = measurement_matrix()
    m = C_d.shape[0]
    B_d = np.asarray(B_d).reshape(*lead, n, 1)
    K_d = np.asarray(K_d).reshape(*lead, 1, n)
    K_f = np.asarray(K_f)
    I_KC = np.eye(n) - K_f @ C_d
    BK = B_d @ K_d
    A = np.concatenate(
        [
            np.concatenate([A_d, -BK], axis=-1),
            np.concatenate([K_f @ C_d @ A_d, I_KC @ A_d - BK], axis=-1),
        ],
        axis=-2,
    )
    B = np.concatenate(
        [
            np.concatenate([np.zeros((*lead, n, m)), B_d], axis=-1),
            np.concatenate([K_f, K_f @ C_d @ B_d], axis=-1),
        ],
        axis=-2,
    )
    C = np.concatenate([np.zeros((*lead, 1, n)), -K_d], axis=-1)
    D = np.hstack([np.zeros((1, m)), np.ones((1, 1))])
    P_w = np.zeros((m + 1, m + 1))
    P_w[:m, :m] = noise.measurement_covariance()
    P_w[m, m] = noise.actuator_std_N**2
    return ExtendedSystem(A, B, C, D, P_w)


@dataclass(frozen=True)
class SaturationResult:
    """Steady-state thrust-command distribution and its saturation probability per step.

    Attributes
    ----------
    f_bar
        Mean of the thrust command, the hover thrust [N].
    max_thrust
        Upper thrust limit [N].
    variance
        ``P_u_true`` of (4.54b) [N^2].
    probability_upper
        ``P(f_bar + u_true > max_thrust)`` per control step.
    probability_lower
        ``P(f_bar + u_true < 0)`` per control step (the propeller cannot reverse).
    log10_probability
        ``log10`` of the total (upper + lower), accurate where the probability underflows.
    state_covariance
        ``P_x_tilde`` of (4.54a), 24x24.

    Examples
    --------
    The reference vehicle's thrust command varies by 0.13 N about its hover thrust; the
    probabilities are the Gaussian tails beyond ``[0, max_thrust]``:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> result = saturation_probability(design_controller(MonospinnerParams.reference()))
    >>> round(result.std, 4), round(result.f_bar, 3), round(result.max_thrust, 3)
    (0.1308, 2.119, 2.827)
    >>> upper, lower, _ = gaussian_saturation(result.f_bar, result.std, result.max_thrust)
    >>> bool(np.isclose(upper, result.probability_upper)), bool(np.isclose(lower,
    ...                                                               result.probability_lower))
    (True, True)
    >>> result.probability == result.probability_upper + result.probability_lower
    True
    >>> P = result.state_covariance
    >>> P.shape, bool(np.allclose(P, P.T)), bool(np.linalg.eigvalsh(P).min() > -1e-12)
    ((24, 24), True, True)
    """

    f_bar: float
    max_thrust: float
    variance: float
    probability_upper: float
    probability_lower: float
    log10_probability: float
    state_covariance: np.ndarray

    @property
    def std(self) -> float:
        """Standard deviation of the thrust command [N]."""
        return float(np.sqrt(self.variance))

    @property
    def probability(self) -> float:
        """Probability of saturating either limit in one control step."""
        return self.probability_upper + self.probability_lower


def gaussian_saturation(
    f_bar: np.ndarray | float, std: np.ndarray | float, max_thrust: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Saturation probabilities of a Gaussian thrust command ``f ~ N(f_bar, std^2)``.

    Returns ``(P(f > max_thrust), P(f < 0), log10 of their sum)``, elementwise; the logarithm
    is computed from ``log Phi`` (:func:`scipy.special.log_ndtr`), so it stays accurate where
    the probabilities underflow.

    Examples
    --------
    A command of 1 N with a 0.5 N deviation is two standard deviations from either limit of
    ``[0, 2] N`` (each tail 2.28 %); 71 standard deviations underflow, the logarithm does not:

    >>> upper, lower, log10 = gaussian_saturation(1.0, 0.5, 2.0)
    >>> round(float(upper), 4), round(float(lower), 4), round(float(log10), 3)
    (0.0228, 0.0228, -1.342)
    >>> upper, lower, log10 = gaussian_saturation(2.12, 0.01, 2.83)
    >>> float(upper), round(float(log10), 1)
    (0.0, -1096.9)
    """
    log_upper = log_ndtr(-(np.asarray(max_thrust) - f_bar) / std)
    log_lower = log_ndtr(-np.asarray(f_bar) / std)
    log_total = np.logaddexp(log_upper, log_lower)
    return np.exp(log_upper), np.exp(log_lower), log_total / np.log(10.0)


def thrust_command_variance(ext: ExtendedSystem) -> tuple[float, np.ndarray]:
    """``P_u_true`` (4.54b) and ``P_x_tilde`` (4.54a) of an extended closed loop.

    Raises
    ------
    ValueError
        If the extended closed loop is not asymptotically stable (no steady state).

    Examples
    --------
    ``P_x_tilde`` solves the Lyapunov equation (4.54a), and the command varies more than the
    actuator noise alone; with the feedback's sign reversed there is no steady state:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> ext = extended_system(design)
    >>> variance, P_x = thrust_command_variance(ext)
    >>> bool(np.allclose(ext.A @ P_x @ ext.A.T + ext.B @ ext.P_w @ ext.B.T, P_x))
    True
    >>> round(variance, 4), bool(variance > design.noise.actuator_std_N**2)
    (0.0171, True)
    >>> wrong = extended_matrices(design.A_d, design.B_d, -design.K_d, design.K_f, design.noise)
    >>> thrust_command_variance(wrong)
    Traceback (most recent call last):
    ...
    ValueError: extended closed loop (4.53a) is unstable (spectral radius ...)
    """
    radius = float(np.max(np.abs(np.linalg.eigvals(ext.A))))
    if radius >= 1.0:
        raise ValueError(f"extended closed loop (4.53a) is unstable (spectral radius {radius:g})")
    P_x = np.asarray(control.dlyap(ext.A, ext.B @ ext.P_w @ ext.B.T))
    P_x = 0.5 * (P_x + P_x.T)
    variance = float((ext.C @ P_x @ ext.C.T + ext.D @ ext.P_w @ ext.D.T).item())
    return variance, P_x


def saturation_probability(design: ControllerDesign) -> SaturationResult:
    """Probability of input saturation per control step, (4.50)-(4.54).

    Solves the discrete Lyapunov equation (4.54a) for the steady-state covariance of the
    extended state with :func:`control.dlyap`, maps it to the variance of ``u_true`` by
    (4.54b), and evaluates the Gaussian thrust command ``f_bar + u_true`` against the limits
    ``[0, max_thrust]``.

    Parameters
    ----------
    design
        The controller and filter design (:func:`design_controller`); its noise model gives
        ``w_act`` (4.50) and ``w_meas`` (4.47).

    Returns
    -------
    SaturationResult
        Mean, variance and saturation probabilities of the thrust command per control step.

    Raises
    ------
    ValueError
        If the extended closed loop is not asymptotically stable (no steady state).

    Examples
    --------
    The reference vehicle hovers at 75 % of its maximum thrust, so only the upper limit
    matters, and a noisier actuator saturates it more often:

    >>> from omnispin.toolbox.monospinner import MonospinnerParams, NoiseModel, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> result = saturation_probability(design_controller(vehicle))
    >>> bool(result.probability_upper > 1e6 * result.probability_lower)
    True
    >>> bool(np.isclose(10**result.log10_probability, result.probability))
    True
    >>> noisy = design_controller(vehicle, noise=NoiseModel(actuator_std_N=0.2))
    >>> bool(saturation_probability(noisy).probability > 100 * result.probability)
    True
    """
    variance, P_x = thrust_command_variance(extended_system(design))
    upper, lower, log10_total = gaussian_saturation(
        design.f_bar, np.sqrt(variance), design.max_thrust
    )
    return SaturationResult(
        f_bar=design.f_bar,
        max_thrust=design.max_thrust,
        variance=variance,
        probability_upper=float(upper),
        probability_lower=float(lower),
        log10_probability=float(log10_total),
        state_covariance=P_x,
    )


def integral_gains(design: ControllerDesign, weight: float = 1.0) -> tuple[np.ndarray, float]:
    """LQR with an integral of the C-frame height, for the height offset of Fig. 4.8.

    The motor-augmented model (4.46) is extended with ``xi[k+1] = xi[k] + dt s_z^C[k]`` and
    the discrete LQR is solved with the costs of the design plus ``weight`` [m^-2 s^-3] on
    ``xi``. At hover the C-frame's z-axis ``n_a`` is vertical, so ``xi`` integrates the height
    error.

    Parameters
    ----------
    design
        The design whose ``A_d``, ``B_d`` (4.46), ``dt`` and LQR weights (4.44) are extended.
    weight
        Weight of the height integral ``xi`` [m^-2 s^-3].

    Returns
    -------
    (gain, integral_gain)
        ``u = -gain x_hat - integral_gain xi`` (12 entries and a scalar).

    Raises
    ------
    ParameterError
        Naming ``integral_weight`` when the Riccati equation has no finite solution at
        ``weight``.

    Examples
    --------
    The gains stabilise the model extended with the height integral, and a vehicle above the
    reference (``xi > 0``) gets less thrust:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> gain, k_i = integral_gains(design)
    >>> gain.shape, bool(k_i > 0)
    ((12,), True)
    >>> s_z = STATE_NAMES.index("s_z")
    >>> A = np.block([[design.A_d, np.zeros((12, 1))], [design.dt * np.eye(1, 12, s_z), 1.0]])
    >>> B = np.vstack([design.B_d, [[0.0]]])
    >>> closed = A - B @ np.append(gain, k_i)[None, :]
    >>> bool(np.abs(np.linalg.eigvals(closed)).max() < 1)
    True
    """
    n, dt = N_STATES, design.dt
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = design.A_d
    A[n, REDUCED_LAYOUT.index("s_z")] = dt
    A[n, n] = 1.0
    B = np.vstack([design.B_d.reshape(n, 1), [[0.0]]])
    Q = np.zeros((n + 1, n + 1))
    Q[:n, :n] = design.costs.Q() * dt
    Q[n, n] = weight * dt
    try:
        with warnings.catch_warnings():  # the overflow that the error below reports
            warnings.simplefilter("ignore", RuntimeWarning)
            K, _, _ = control.dlqr(A, B, Q, design.costs.R() * dt)
    except np.linalg.LinAlgError:  # e.g. a weight so large that the Riccati solution overflows
        raise ParameterError("integral_weight", f"the LQR with the height integral has no "
                             f"finite solution at this weight (got {weight:g})") from None
    K = np.asarray(K)
    if not np.all(np.isfinite(K)):
        raise ParameterError("integral_weight", f"the LQR with the height integral has no "
                             f"finite gain at this weight (got {weight:g})")  # fmt: skip
    return K[0, :n], float(K[0, n])
