"""Active model learning with informative trajectories (thesis Part B2, (6.1)-(6.19)).

A user with a freshly learned residual model asks which trajectory to fly next so that one
more flight improves the controller the most. The answer of Part B2:

1. **Candidates** (6.15)-(6.16): deviations of the task trajectory, a DFT of ``P``
   frequencies per body axis on the angular-acceleration level below 2 Hz
   (:func:`informative_trajectory`, :func:`sample_deviations`).
2. **Neighbourhood** (6.12)-(6.13): ``M`` simulated task runs with residuals ``g'`` sampled
   from the GP posterior give the inputs the task visits, and an epsilon-neighbourhood of them.
3. **Score** (6.11), (6.14): every candidate is simulated (with a sampled residual), its data
   subsampled as a real flight's would be, the posterior variance updated by a rank-k
   update of the Cholesky factor at the neighbourhood's Monte Carlo points, and the variance
   averaged: the informative cost. The minimum is the informative trajectory (6.17).
4. **Outer loop**: the chosen trajectory flies on the true plant, its data (k-medoids
   subsample) are added, the hyperparameters re-optimised, and the search repeats
   (:class:`ActiveLearner`).

Evaluation as in section 5.1 and checks of the cost's premise: the models' error on test data
(:func:`acceleration_prediction_error`), their calibration on it (:func:`torque_calibration`)
and the correlation the premise itself predicts, on residuals drawn from the model's own
posterior (:func:`premise_errors`, :func:`premise_correlation`).

The controller of Assumption 1 / (6.19) is the geometric controller (feedback linearisation
with PID action) with the learned residual compensated by the GP compensation (5.18)-(5.20)
(:class:`omnispin.solvers.compensation.GPCompensator`). Every multi-flight step flies in one
call of the compiled batched simulator (:class:`InformativeLoop`): the compensator carries
its GP model and the plant its residual sample in their parameters, so the candidates, the
task runs, the true flights and the evaluations of different models all share one compiled
kernel per task trajectory.

Examples
--------
>>> import numpy as np
>>> from omnispin.toolbox.omav.trajectories import trajectory
>>> task = trajectory("attitude8")
>>> family = informative_trajectory(task)
>>> theta = sample_deviations(1, seed=0)[0]
>>> deviated = family.with_theta(theta)
>>> bool(np.allclose(family.with_theta(task_theta()).sample(3.0).rotation,
...                  task.sample(3.0).rotation))
True
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
from omnispin.solvers.compensation import (
    CompensatorSettings,
    compensation_block,
    compensation_parameter_layout,
    compensation_parameters,
)
from omnispin.solvers.informative import (
    TaskNeighbourhood,
    VarianceUpdate,
    draw_function_samples,
    effective_points,
    epsilon_from_runs,
    informative_cost,
    kernel_scale,
    latent_covariance,
    zero_sample_parameters,
)
from omnispin.symbolic.deviation import deviation_layout, dft_deviation
from omnispin.symbolic.gp import TORQUE_OUTPUTS, GPModel
from omnispin.symbolic.gp_sample import sampled_plant, sampled_plant_layout
from omnispin.symbolic.omav import WRENCH
from omnispin.symbolic.omav_plant import MISMATCH_STATE
from omnispin.symbolic.rotations import euler_ypr_matrix, rotation_exp
from omnispin.toolbox.learning.gp_regression import fit_mismatch_gp
from omnispin.toolbox.learning.subsampling import subsample_kmedoids
from omnispin.toolbox.loop import CasadiBlock
from omnispin.toolbox.omav.batch import BatchLog, CompiledLoop
from omnispin.toolbox.omav.measured_wrench import measured_wrench
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import DefaultMismatch
from omnispin.toolbox.omav.simulation import SimulationConfig
from omnispin.toolbox.omav.trajectories import (
    ATTITUDE8_PERIOD_S,
    Trajectory,
    reference_function,
)
from omnispin.toolbox.params import ParameterError
from scipy.stats import spearmanr
from threadpoolctl import threadpool_limits

__all__ = [
    "ActiveLearner",
    "DeviationBounds",
    "Flight",
    "InformativeLoop",
    "InformativeSettings",
    "InformativeTrajectory",
    "SearchResult",
    "acceleration_prediction_error",
    "angular_acceleration_error",
    "attitude_figure8",
    "flight_data",
    "informative_trajectory",
    "learned_torque_gain",
    "premise_correlation",
    "premise_errors",
    "sample_deviations",
    "search_informative",
    "task_theta",
    "torque_calibration",
]


# -- informative trajectories (6.15)-(6.16) ------------------------------------------------------


@dataclass(frozen=True)
class InformativeTrajectory:
    """A task trajectory and its family of deviated trajectories ``(t, theta)`` (6.15).

    Attributes
    ----------
    task
        The task trajectory ``x_t^r`` (with its own coefficients ``task.theta``, if any).
    trajectory
        The deviated reference as a :class:`Trajectory` of ``(t, theta)`` with ``theta =
        (task coefficients, deviation coefficients)``; with the deviation's magnitudes zero
        it is the task itself.
    n_frequencies
        ``P`` of (6.16).

    Examples
    --------
    The family of the figure-8 whose amplitude is the task's coefficient: no deviation, with
    that coefficient set to 43 degrees, is the wide figure-8 of section 5.3:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav.trajectories import trajectory
    >>> family = informative_trajectory(attitude_figure8())
    >>> family.n_frequencies, family.trajectory.theta.size  # A, then 12 deviation coefficients
    (2, 13)
    >>> wide = family.with_theta(task_theta(), task=np.deg2rad([43.0]))
    >>> bool(np.allclose(wide.sample(1.3).rotation,
    ...                  trajectory("attitude8-wide").sample(1.3).rotation))
    True
    >>> family.with_theta(np.zeros(12))
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: theta: frequencies must be > 0
    """

    task: Trajectory
    trajectory: Trajectory
    n_frequencies: int

    def with_theta(self, theta: ArrayLike, task: ArrayLike | None = None) -> Trajectory:
        """The informative trajectory of the deviation ``theta`` (:func:`deviation_layout`).

        ``task`` replaces the task's own coefficients (e.g. the figure-8's amplitude of
        :func:`attitude_figure8`); by default they are ``self.task.theta``.
        """
        layout = deviation_layout(self.n_frequencies)
        theta = np.asarray(theta, dtype=float).ravel()
        if theta.shape != (layout.size,) or not np.all(np.isfinite(theta)):
            raise ParameterError("theta", f"must be {layout.size} finite coefficients")
        if np.any(layout.split(theta)["frequency"] <= 0):
            raise ParameterError("theta", "frequencies must be > 0")
        base = self.task.theta if task is None else np.asarray(task, dtype=float).ravel()
        if base.shape != self.task.theta.shape:
            raise ParameterError("task", f"must have {self.task.theta.size} coefficients")
        return replace(self.trajectory, theta=np.concatenate([base, theta]),
                       name=self.trajectory.name)  # fmt: skip


def informative_trajectory(task: Trajectory, n_frequencies: int = 2) -> InformativeTrajectory:
    """The family ``x_i^r = x_t^r + delta_x(theta)`` of (6.15) around ``task``.

    The attitude becomes ``R_D(t) exp([delta_eta(t) x])``, with the DFT deviation
    ``delta_eta`` of :func:`omnispin.symbolic.deviation.dft_deviation` about the reference
    frame's axes (zero angle and rate at ``t = 0``, angular-acceleration deviation
    ``delta_alpha`` to first order); the position is the task's. Velocities, rates and
    accelerations follow by algorithmic differentiation. A task of ``(t, theta)`` keeps its
    coefficients as the first entries of the family's ``theta``.

    Examples
    --------
    A deviated trajectory starts on the task; later its attitude differs from the task's by
    the rotation ``exp([delta_eta x])``, whose angle is ``|delta_eta(t)|``:

    >>> import numpy as np
    >>> from omnispin.symbolic.deviation import dft_deviation_numeric
    >>> from omnispin.toolbox.omav.trajectories import trajectory
    >>> task = trajectory("attitude8")
    >>> family = informative_trajectory(task)
    >>> family.trajectory.name, family.trajectory.theta.shape  # 3 axes x P = 2 terms
    ('attitude8-informative', (12,))
    >>> theta = sample_deviations(1, seed=0)[0]
    >>> deviated = family.with_theta(theta)
    >>> bool(np.allclose(deviated.sample(0.0).rotation, task.sample(0.0).rotation))
    True
    >>> R = task.sample(3.0).rotation.T @ deviated.sample(3.0).rotation
    >>> angle, _, _ = dft_deviation_numeric(3.0, theta)
    >>> bool(np.isclose(np.arccos((np.trace(R) - 1) / 2), np.linalg.norm(angle)))
    True
    """
    t = ca.SX.sym("t")
    n_task = task.theta.size if task.function.n_in() == 2 else 0
    theta = ca.SX.sym("theta", n_task + deviation_layout(n_frequencies).size)
    outputs = task.function(t, theta[:n_task]) if n_task else task.function(t)
    p, rot = outputs[0], outputs[3]
    angle, _, _ = dft_deviation(t, theta[n_task:], n_frequencies)
    rot_i = ca.mtimes(ca.reshape(rot, 3, 3), rotation_exp(angle))
    name = f"{task.name}-informative"
    function = reference_function(name.replace("-", "_"), t, p, rot_i, theta)
    default = np.concatenate([task.theta if n_task else np.zeros(0), task_theta(n_frequencies)])
    family = Trajectory(name, task.duration_s, function, default)
    return InformativeTrajectory(task, family, int(n_frequencies))


def attitude_figure8(amplitude_deg: float = 26.0) -> Trajectory:
    """The attitude figure-8 of Part B2 section 5 with its amplitude as a coefficient.

    Roll ``A sin(w t)``, pitch ``A sin(2 w t)``, constant position, the period of
    ``trajectory("attitude8")``: ``theta = (A [rad],)``, so the 26-degree task and the
    43-degree modification of section 5.3 (``attitude8`` and ``attitude8-wide``) are one
    Function and fly in one compiled kernel.

    Examples
    --------
    >>> import dataclasses
    >>> import numpy as np
    >>> from omnispin.toolbox.omav.trajectories import trajectory
    >>> eight = attitude_figure8()
    >>> wide = dataclasses.replace(eight, theta=np.deg2rad([43.0]))  # the same Function
    >>> [bool(np.allclose(ours.sample(1.3).rotation, trajectory(name).sample(1.3).rotation))
    ...  for ours, name in ((eight, "attitude8"), (wide, "attitude8-wide"))]
    [True, True]
    """
    t, theta = ca.SX.sym("t"), ca.SX.sym("theta", 1)
    w = 2.0 * np.pi / ATTITUDE8_PERIOD_S
    rot = euler_ypr_matrix(theta[0] * ca.sin(w * t), theta[0] * ca.sin(2 * w * t), 0.0).T
    function = reference_function("attitude_figure8", t, ca.SX.zeros(3) + 0.0 * t, rot, theta)
    return Trajectory("attitude-figure8", ATTITUDE8_PERIOD_S, function,
                      np.array([np.deg2rad(amplitude_deg)]))  # fmt: skip


def task_theta(n_frequencies: int = 2) -> np.ndarray:
    """Coefficients of no deviation (zero magnitudes; the frequencies are 1 Hz).

    Examples
    --------
    >>> from omnispin.symbolic.deviation import deviation_layout
    >>> theta = deviation_layout(2).split(task_theta(2))
    >>> theta["frequency"].tolist(), theta["magnitude"].tolist()
    ([1.0, 1.0, 1.0, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    """
    layout = deviation_layout(n_frequencies)
    theta = np.zeros(layout.size)
    theta[layout["frequency"]] = 1.0
    return theta


@dataclass(frozen=True)
class DeviationBounds:
    """The sampling set ``O_x`` of the DFT coefficients (6.16).

    The thesis gives "below 2 Hz" and ``P = 2`` with frequencies and magnitudes sampled; the
    rest is chosen here. Frequencies are uniform in ``[frequency_min_hz, frequency_max_hz]``;
    magnitudes uniform in ``[-c_max, c_max]`` with ``c_max = min(acceleration_max, P
    angle_max (2 pi f)^2 / 2)``, so each term's angular-acceleration deviation stays below
    ``acceleration_max / P`` and its angle deviation below ``angle_max_rad``.

    Attributes
    ----------
    frequency_min_hz
        0.2 Hz: two periods within the 10 s figure-8 (a slower term is a near-constant tilt).
    frequency_max_hz
        2 Hz (the thesis).
    acceleration_max
        2 rad/s^2, of the order of the excitation of the training flights
        (:func:`omnispin.toolbox.omav.trajectories.excited`, up to 1.9 rad/s^2).
    angle_max_rad
        0.15 rad (8.6 deg) per term, a third of the task's 26 degrees.

    Examples
    --------
    >>> DeviationBounds().frequency_max_hz
    2.0
    >>> DeviationBounds(frequency_min_hz=3.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: frequency_min_hz: must be > 0 and < frequency_max_hz
    """

    frequency_min_hz: float = 0.2
    frequency_max_hz: float = 2.0
    acceleration_max: float = 2.0
    angle_max_rad: float = 0.15

    def __post_init__(self) -> None:
        if not 0 < self.frequency_min_hz < self.frequency_max_hz:
            raise ParameterError("frequency_min_hz", "must be > 0 and < frequency_max_hz")
        for name in ("acceleration_max", "angle_max_rad"):
            if not getattr(self, name) > 0:
                raise ParameterError(name, "must be > 0")


def sample_deviations(
    n: int,
    bounds: DeviationBounds | None = None,
    *,
    n_frequencies: int = 2,
    seed: int | np.random.Generator | None = 0,
) -> np.ndarray:
    """``n`` coefficient vectors ``theta`` drawn uniformly from ``bounds`` (step 1 of (6.17)).

    Raises
    ------
    ParameterError
        If ``n`` is not an integer >= 0 or ``n_frequencies`` not an integer >= 1.

    Examples
    --------
    A thousand draws: frequencies within 0.2-2 Hz, and each term ``c / P`` of (6.16) keeps
    its angular acceleration below ``acceleration_max / P`` (``|c| <= acceleration_max``) and
    its peak angle ``2 |c| / (P (2 pi f)^2)`` below ``angle_max_rad``:

    >>> import numpy as np
    >>> from omnispin.symbolic.deviation import deviation_layout
    >>> layout, bounds = deviation_layout(2), DeviationBounds()
    >>> theta = sample_deviations(1000, bounds, seed=0)
    >>> theta.shape
    (1000, 12)
    >>> f, c = theta[:, layout["frequency"]], theta[:, layout["magnitude"]]
    >>> bool(f.min() >= 0.2 and f.max() <= 2.0)
    True
    >>> bool(np.all(np.abs(c) <= bounds.acceleration_max))
    True
    >>> bool(np.all(2 * np.abs(c) / (2 * (2 * np.pi * f) ** 2) <= bounds.angle_max_rad))
    True
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ParameterError("n", f"must be an integer >= 0 (got {n!r})")
    bounds = bounds or DeviationBounds()
    rng = np.random.default_rng(seed)
    layout = deviation_layout(n_frequencies)
    size = layout.width("frequency")
    f = rng.uniform(bounds.frequency_min_hz, bounds.frequency_max_hz, size=(n, size))
    c_max = np.minimum(
        bounds.acceleration_max,
        n_frequencies * bounds.angle_max_rad * (2 * np.pi * f) ** 2 / 2,
    )
    c = rng.uniform(-1.0, 1.0, size=(n, size)) * c_max
    out = np.empty((n, layout.size))
    out[:, layout["frequency"]] = f
    out[:, layout["magnitude"]] = c
    return out


# -- the compiled loop of a task family --------------------------------------------------------


@dataclass(frozen=True)
class Flight:
    """One flight of an :class:`InformativeLoop` batch.

    Attributes
    ----------
    theta
        Trajectory coefficients (:func:`task_theta` for the task).
    compensator
        Parameters of the compensator block (:meth:`InformativeLoop.compensator`).
    plant
        Parameters of the plant block (:meth:`InformativeLoop.true_plant`,
        :meth:`InformativeLoop.model_plant`).
    seed
        Sensor-noise seed.

    Examples
    --------
    The task flown on the true vehicle without compensation; the flight's parameter vectors
    are those of its compensator and plant blocks (:meth:`InformativeLoop.fly` flies a list
    of flights in one call of the compiled kernel; it compiles, so it is not run here):

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> from omnispin.toolbox.omav.plant import DefaultMismatch
    >>> omav = OmavParams.reference()
    >>> loop = InformativeLoop(omav, trajectory("attitude8"), capacity=16, n_features=8)
    >>> flight = Flight(task_theta(), loop.compensator(None),
    ...                 loop.true_plant(DefaultMismatch(omav, seed=0)), seed=3)
    >>> blocks = loop.flight_blocks(flight)
    >>> sorted(blocks)
    ['allocator', 'compensator', 'controller', 'disturbance', 'estimator', 'plant']
    >>> [bool(np.array_equal(blocks[name].params, getattr(flight, name)))
    ...  for name in ("compensator", "plant")]
    [True, True]
    """

    theta: np.ndarray
    compensator: np.ndarray
    plant: np.ndarray
    seed: int = 0
    task: np.ndarray | None = None  #: the task's own coefficients (default: the family's)


class InformativeLoop:
    """The Omav loop of one task family, compiled once for every flight of the method.

    The compensator block is :func:`omnispin.solvers.compensation.compensation_block` (the
    GP compensation (5.18)-(5.20) of :class:`~omnispin.solvers.compensation.GPCompensator`,
    with the model in its parameters, up to ``capacity`` points); the plant block is
    :func:`omnispin.symbolic.gp_sample.sampled_plant` (the default mismatch draw for true
    flights, or the nominal actuation plus a posterior function sample for simulations).
    The other blocks are the defaults (geometric controller, pseudo-inverse allocation,
    motion-capture/IMU estimator).

    Parameters
    ----------
    params
        The vehicle.
    task
        The task trajectory (of time alone).
    capacity
        Largest number of GP training points of any model flown.
    n_features
        Random features ``D`` of the residual samples.
    settings
        Compensator settings (the exact variance is used: the block computes it).
    config
        Simulation settings.
    n_frequencies
        ``P`` of (6.16).

    Examples
    --------
    Building the loop compiles nothing (:meth:`compile` or the first :meth:`fly` does). Every
    torque model of up to ``capacity`` points flies in the same kernel: its compensator
    parameters have one size, that of no compensation too:

    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> loop = InformativeLoop(OmavParams.reference(), trajectory("attitude8"), capacity=16,
    ...                        n_features=8)
    >>> loop.family.trajectory.name, loop.output_index
    ('attitude8-informative', (3, 4, 5))
    >>> X = np.random.default_rng(0).normal(size=(10, 6))
    >>> def model(outputs):
    ...     return GPModel.from_data(X, np.zeros((10, 3)), output_index=outputs,
    ...                              lengthscale=np.ones((3, 6)), signal_variance=[0.01] * 3,
    ...                              noise_variance=[1e-4] * 3, mean=[0.0] * 3)
    >>> loop.compensator(model([3, 4, 5])).size == loop.compensator(None).size
    True
    >>> loop.compensator(model([0, 1, 2]))
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: model: must model the three torques
    """

    def __init__(
        self,
        params: OmavParams,
        task: Trajectory,
        *,
        capacity: int,
        n_features: int = 256,
        settings: CompensatorSettings | None = None,
        config: SimulationConfig | None = None,
        n_frequencies: int = 2,
    ) -> None:
        self.params = params
        self.family = informative_trajectory(task, n_frequencies)
        self.capacity = int(capacity)
        self.n_features = int(n_features)
        self.output_index = TORQUE_OUTPUTS
        base = settings or CompensatorSettings()
        self.settings = base.replace(variance="exact")
        self.config = config or SimulationConfig()
        n_out = len(self.output_index)
        self._compensation = compensation_block(self.capacity, self.output_index, self.settings)
        self._plant = sampled_plant(self.capacity, self.n_features, self.output_index)
        self._plant_layout = sampled_plant_layout(self.capacity, self.n_features, n_out)
        self._null_sample = zero_sample_parameters(self.capacity, self.n_features, n_out)
        comp = CasadiBlock(self._compensation, np.zeros(6), self.compensator(None))
        plant = CasadiBlock(self._plant, np.zeros(MISMATCH_STATE.size),
                            self.true_plant(DefaultMismatch(params, seed=0)))  # fmt: skip
        self._template = CompiledLoop(
            params, self.family.trajectory, plant=plant, compensator=comp, config=self.config
        )

    def compile(self) -> None:
        """Compile the kernel now (otherwise on the first :meth:`fly`; cached on disk)."""
        self._template.compile()

    @property
    def instructions(self) -> int:
        """Scalar operations of one control step of one flight (the kernel's size)."""
        return int(self._template.step.n_instructions())

    def compensator(self, model: GPModel | None) -> np.ndarray:
        """Compensator parameters of ``model``; ``None``: no compensation (no learning)."""
        if model is not None:
            if tuple(int(i) for i in model.output_index) != self.output_index:
                raise ParameterError("model", "must model the three torques")
            return compensation_parameters(model, self.settings, self.capacity)
        n_out = len(self.output_index)
        layout = compensation_parameter_layout(self.capacity, n_out)
        p = np.zeros(layout.size)
        s = self.settings
        p[layout["filter"]] = [s.filter_gain, s.sigmoid_slope, s.sigma_threshold]
        p[layout["inv_lengthscale2"]] = 1.0
        p[layout["signal_variance"]] = 1.0
        p[layout["prior_variance"]] = 1.0
        return p  # a zero mean: dW = 0, the nominal controller

    def true_plant(self, draw: DefaultMismatch) -> np.ndarray:
        """Plant parameters of the true vehicle: the mismatch draw, no sampled residual."""
        return self._plant_layout.pack(
            mismatch=draw.casadi_block().params, true_plant=1.0, sample=self._null_sample
        )

    def model_plant(self, samples: Any, index: int) -> np.ndarray:
        """Plant parameters of the model ``h + g'`` with function sample ``index`` (6.11)."""
        draw = DefaultMismatch(self.params, seed=0)
        return self._plant_layout.pack(
            mismatch=draw.casadi_block().params, true_plant=0.0,
            sample=samples.parameters(index, self.capacity),
        )  # fmt: skip

    def flight_blocks(self, flight: Flight) -> dict[str, CasadiBlock]:
        """The six CasADi blocks of ``flight`` (e.g. to fly it with ``simulate``)."""
        template = self._template.blocks[0]
        return {**template, "compensator": template["compensator"].with_params(flight.compensator),
                "plant": template["plant"].with_params(flight.plant)}  # fmt: skip

    def fly(self, flights: Sequence[Flight], *, duration_s: float | None = None) -> BatchLog:
        """Fly ``flights`` in one call of the compiled kernel."""
        if not flights:
            raise ParameterError("flights", "must hold at least one flight")
        # the compiled loop of the first flight, given every flight's numbers
        loop = copy.copy(self._template)
        loop.n_flights = len(flights)
        loop.trajectories = [self.family.with_theta(f.theta, f.task) for f in flights]
        loop.vehicles = [self.params] * len(flights)
        loop.blocks = [self.flight_blocks(f) for f in flights]
        return loop.run([int(f.seed) for f in flights], duration_s=duration_s)


# -- measurements ------------------------------------------------------------------------------


def angular_acceleration_error(log: BatchLog, params: OmavParams) -> np.ndarray:
    """Mean absolute angular-acceleration tracking error per body axis, ``(B, 3)`` [rad/s^2].

    The controller demands ``omega_dot_des = I^-1 (M_des - omega x I omega)``; the vehicle
    achieves ``I^-1 (M - omega x I omega)``, so the error is ``I^-1 (M_des - M)`` with ``M``
    the plant's torque over each control period (Part B2 footnote 4: the angular-acceleration
    error is the error between commanded and actual torque). Non-finite samples are left
    out; a diverged flight's row is ``inf`` (a failed flight, whatever its error before).

    Examples
    --------
    Two flights of three control steps whose plant produced no torque while the controller
    asked for the angular acceleration ``(0.1, 0, -0.2)`` rad/s^2; the second one diverged:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> from omnispin.toolbox.omav.batch import BatchLog
    >>> omav = OmavParams.reference()
    >>> zeros = [np.zeros((2, 3, k)) for k in (13, 3, 6, 18, 3)]
    >>> wrench_des = np.zeros((2, 3, 6))
    >>> wrench_des[..., 3:] = omav.inertia @ [0.1, 0.0, -0.2]  # M = I alpha at rest
    >>> log = BatchLog(
    ...     t=np.arange(3) * 0.004, state=zeros[0], position_ref=zeros[1],
    ...     rotation_ref=np.zeros((2, 3, 3, 3)), wrench_des=wrench_des, wrench_cmd=wrench_des,
    ...     u_cmd=zeros[3], wrench_true=zeros[2], omega_meas=zeros[4], accel_meas=zeros[1],
    ...     status_code=np.zeros((2, 3), dtype=int), alive=np.array([True, False]),
    ... )
    >>> angular_acceleration_error(log, omav).round(6).tolist()
    [[0.1, 0.0, 0.2], [inf, inf, inf]]
    """
    torque_error = log.wrench_des[..., WRENCH["M"]] - log.wrench_true[..., WRENCH["M"]]
    error = np.abs(torque_error @ np.linalg.inv(params.inertia).T)
    out = np.full((error.shape[0], 3), np.inf)
    for i in range(error.shape[0]):
        good = np.all(np.isfinite(error[i]), axis=1)
        if log.alive[i] and good.any():
            out[i] = error[i, good].mean(axis=0)
    return out


def acceleration_prediction_error(
    model: GPModel | None, wrench_cmd: ArrayLike, torque: ArrayLike, params: OmavParams
) -> np.ndarray:
    """Mean absolute angular-acceleration error of a model's torque prediction, ``(3,)``.

    Section 5.1 evaluates its six learned models "on the test data generated by the prior
    model", a flight of the task with the prior model in the controller, rather than by flying
    each of them. At the test data's wrench commands ``W_cmd`` the model predicts the torque
    ``M_cmd + mu_M(W_cmd)``; with ``M`` the torque the vehicle produced, the error is the mean
    over the samples of ``|I^-1 (M_cmd + mu_M(W_cmd) - M)|`` per body axis [rad/s^2], the
    angular-acceleration error the model's compensation would leave at those commands
    (footnote 4). ``model=None`` is the nominal model (``mu = 0``).

    Parameters
    ----------
    model
        A torque model (:data:`~omnispin.symbolic.gp.TORQUE_OUTPUTS`) or ``None``.
    wrench_cmd
        ``(n, 6)`` wrench commands of the test data.
    torque
        ``(n, 3)`` torques the vehicle produced at them [N m].
    params
        The vehicle (its inertia).

    Examples
    --------
    Test data of a vehicle producing a constant extra torque ``(0.05, -0.05, 0.1)`` N m: the
    nominal model misses it by ``I^-1`` times that (inertia 0.101, 0.101, 0.199 kg m^2); a
    model that learned it from the data leaves almost no error:

    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> rng = np.random.default_rng(0)
    >>> W = np.c_[rng.normal(0, 3, (30, 2)), np.full(30, 39.2), rng.normal(0, 0.1, (30, 3))]
    >>> offset = np.array([0.05, -0.05, 0.1])
    >>> torque = W[:, 3:] + offset
    >>> acceleration_prediction_error(None, W, torque, omav).round(3).tolist()
    [0.495, 0.495, 0.503]
    >>> model = GPModel.from_data(W, np.tile(offset, (30, 1)), output_index=[3, 4, 5],
    ...                           lengthscale=np.full((3, 6), 10.0), signal_variance=[0.01] * 3,
    ...                           noise_variance=[1e-6] * 3, mean=[0.0] * 3)
    >>> bool(np.all(acceleration_prediction_error(model, W, torque, omav) < 1e-3))
    True
    """
    commands, produced = _torque_test_data(model, wrench_cmd, torque)
    predicted = commands[:, WRENCH["M"]].copy()
    if model is not None:
        predicted += model.predict(commands)[0]
    return np.abs((predicted - produced) @ np.linalg.inv(params.inertia).T).mean(axis=0)


def torque_calibration(
    model: GPModel, wrench_cmd: ArrayLike, torque: ArrayLike, noisy: bool = False
) -> np.ndarray:
    """Squared torque-prediction error over the predicted variance on test data, ``(3,)``.

    Per torque axis, ``mean((M - M_cmd - mu_M(W_cmd))^2) / mean(sigma^2(W_cmd))`` with the
    posterior variance (5.13): about 1 where the GP's variance is what its mean's error is
    (the premise of the informative cost (6.10)), far above 1 where the model is overconfident
    (its error set by something its variance does not see), below 1 where it is
    underconfident.

    Parameters
    ----------
    model
        A torque model (:data:`~omnispin.symbolic.gp.TORQUE_OUTPUTS`).
    wrench_cmd, torque
        The test data, as for :func:`acceleration_prediction_error`.
    noisy
        Whether ``torque`` carries the measurement noise the GP's noise variance models (then
        the variance includes it); ``False`` (default) for the torque the vehicle produced, for
        which the variance is that of the latent function, the variance the cost integrates.

    Examples
    --------
    Far from its data a GP predicts its prior: mean 0 and the signal variance ``sf^2 =
    0.01``. Test torques off the prediction by ``+-0.1 = sf`` N m are what it expects (1);
    with the noise variance ``1e-4`` counted, slightly less:

    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> rng = np.random.default_rng(0)
    >>> X = np.c_[rng.normal(0, 3, (10, 2)), np.full(10, 39.2), rng.normal(0, 0.1, (10, 3))]
    >>> model = GPModel.from_data(X, np.zeros((10, 3)), output_index=[3, 4, 5],
    ...                           lengthscale=np.tile([30, 30, 30, 1.0, 1, 1], (3, 1)),
    ...                           signal_variance=[0.01] * 3, noise_variance=[1e-4] * 3,
    ...                           mean=[0.0] * 3)
    >>> far = X[:4] + [0, 0, 0, 5.0, 5.0, 5.0]
    >>> torque = far[:, 3:] + 0.1 * np.array([[1, -1, 1], [1, -1, 1], [-1, 1, -1], [-1, 1, -1]])
    >>> torque_calibration(model, far, torque).round(6).tolist()
    [1.0, 1.0, 1.0]
    >>> torque_calibration(model, far, torque, noisy=True).round(3).tolist()  # 0.01 / 0.0101
    [0.99, 0.99, 0.99]
    """
    commands, produced = _torque_test_data(model, wrench_cmd, torque)
    mean, variance = model.predict(commands)
    if not noisy:
        variance = variance - model.noise_variance
    error = produced - commands[:, WRENCH["M"]] - mean
    return np.mean(error**2, axis=0) / np.mean(variance, axis=0)


def premise_errors(
    model: GPModel, new_inputs: Sequence[ArrayLike], test_inputs: ArrayLike, samples: int = 200,
    seed: int = 0,
) -> np.ndarray:
    """Torque errors of models conditioned on data from a residual the model itself believes.

    The residual is drawn from ``model``'s posterior (the latent function, jointly over every
    set's inputs and the test inputs), each set ``new_inputs[i]`` is observed with the model's
    noise variance, the model is conditioned on it (the posterior mean (5.12), no refit) and
    its error taken at ``test_inputs``. Under this premise the mean squared error of set
    ``i`` at a test input is the latent posterior variance after adding its inputs.

    Parameters
    ----------
    model
        A torque model (:data:`~omnispin.symbolic.gp.TORQUE_OUTPUTS`).
    new_inputs
        Each data set's ``(k_i, 6)`` wrench commands.
    test_inputs
        ``(n, 6)`` test wrench commands.
    samples, seed
        Number of residual samples; the generator's seed.

    Returns
    -------
    numpy.ndarray
        ``(sets, samples, n, 3)``: predicted minus true torque residual [N m].

    Examples
    --------
    Two data sets, one at the test inputs and one far off in torque: over 2000 residual
    samples each set's mean squared error is the latent posterior variance its inputs leave
    at the test inputs (the model conditioned on them by :meth:`GPModel.from_data`):

    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> rng = np.random.default_rng(0)
    >>> X = np.c_[rng.normal(0, 3, (10, 2)), np.full(10, 39.2), rng.normal(0, 0.1, (10, 3))]
    >>> hyper = dict(output_index=[3, 4, 5], lengthscale=np.tile([3, 3, 3, 0.3, 0.3, 0.3], (3, 1)),
    ...              signal_variance=[0.01] * 3, noise_variance=[1e-4] * 3, mean=[0.0] * 3)
    >>> model = GPModel.from_data(X, np.zeros((10, 3)), **hyper)
    >>> test = X[:5] + [0, 0, 0, 0.5, 0.5, 0.5]
    >>> sets = [test + 0.01 * rng.normal(size=test.shape), test + [0, 0, 0, 1.0, 1.0, 1.0]]
    >>> errors = premise_errors(model, sets, test, samples=2000)
    >>> errors.shape
    (2, 2000, 5, 3)
    >>> ratios = []
    >>> for new, error in zip(sets, errors):
    ...     after = GPModel.from_data(np.vstack([X, new]), np.zeros((15, 3)), **hyper)
    ...     latent = after.predict(test)[1] - after.noise_variance
    ...     ratios.append(round(float(np.mean(error**2) / np.mean(latent)), 1))
    >>> ratios
    [1.0, 1.0]
    >>> bool(np.mean(errors[0] ** 2) < 0.1 * np.mean(errors[1] ** 2))  # the near set: smaller
    True
    """
    if tuple(int(i) for i in model.output_index) != TORQUE_OUTPUTS:
        raise ParameterError("model", "must model the three torques")
    sets = [np.atleast_2d(np.asarray(X, dtype=float)) for X in new_inputs]
    test = np.atleast_2d(np.asarray(test_inputs, dtype=float))
    points = np.vstack([*sets, test])
    bounds = np.cumsum([0] + [len(X) for X in sets])
    rows = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    at_test = slice(bounds[-1], len(points))
    rng = np.random.default_rng(seed)
    mean = model.predict(points)[0]
    errors = np.zeros((len(sets), samples, len(test), 3))
    for out in range(3):
        C = latent_covariance(model, out, points, points)
        jitter = 1e-10 * float(np.mean(np.diag(C)))
        f = mean[:, out, None] + np.linalg.cholesky(C + jitter * np.eye(len(C))) @ (
            rng.standard_normal((len(points), samples)))  # fmt: skip
        noise = model.noise_variance[out]
        for i, r in enumerate(rows):
            y = f[r] + np.sqrt(noise) * rng.standard_normal(f[r].shape)
            # the conditioned mean (5.12): the prior's plus the posterior-covariance gain, for
            # all samples in one solve (condition() would build a model per sample)
            gain = np.linalg.solve(C[r, r] + noise * np.eye(r.stop - r.start), C[r, at_test]).T
            predicted = mean[at_test, out, None] + gain @ (y - mean[r, out, None])
            errors[i, :, :, out] = (predicted - f[at_test]).T
    return errors


def premise_correlation(
    model: GPModel,
    new_inputs: Sequence[ArrayLike],
    costs: ArrayLike,
    test_inputs: ArrayLike,
    params: OmavParams,
    samples: int = 200,
    seed: int = 0,
    max_test_points: int = 300,
) -> np.ndarray:
    """Spearman correlations of ``costs`` with the test errors the cost's premise predicts.

    The informative cost (6.10) ranks data sets by the posterior variance they leave around
    the task; the premise is that less variance means a smaller error there. On residuals
    drawn from ``model``'s own posterior (:func:`premise_errors`: a vehicle whose mismatch is
    exactly what the model believes) each set's error at ``test_inputs`` is measured as
    :func:`acceleration_prediction_error` does (mean absolute angular-acceleration error, mean
    over the axes); this returns, per residual sample, the Spearman correlation between
    ``costs`` and those errors: the correlation of section 5.1 to expect if the GP were right.

    Parameters
    ----------
    model
        The prior torque model (:data:`~omnispin.symbolic.gp.TORQUE_OUTPUTS`).
    new_inputs
        Each data set's ``(k_i, 6)`` wrench commands.
    costs
        Each set's informative cost (6.14), with ``model``'s hyperparameters.
    test_inputs
        ``(n, 6)`` test wrench commands.
    params
        The vehicle (its inertia).
    samples, seed
        Number of residual samples; the generator's seed.
    max_test_points
        At most this many test inputs are used, evenly spaced in ``test_inputs`` (the joint
        Gaussian is over all sets' and test inputs).

    Returns
    -------
    numpy.ndarray
        ``(samples,)`` Spearman correlations.

    Examples
    --------
    Three data sets at the test inputs, 0.2 N m and 1 N m off in torque: costs ranking them in
    that order correlate with the errors in every residual sample (1, or 0.5 where the two
    nearer sets swap), costs in the reverse order anti-correlate:

    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> from omnispin.toolbox.omav import OmavParams
    >>> rng = np.random.default_rng(0)
    >>> X = np.c_[rng.normal(0, 3, (10, 2)), np.full(10, 39.2), rng.normal(0, 0.1, (10, 3))]
    >>> model = GPModel.from_data(X, np.zeros((10, 3)), output_index=[3, 4, 5],
    ...                           lengthscale=np.tile([3, 3, 3, 0.3, 0.3, 0.3], (3, 1)),
    ...                           signal_variance=[0.01] * 3, noise_variance=[1e-4] * 3,
    ...                           mean=[0.0] * 3)
    >>> test = X[:5] + [0, 0, 0, 0.5, 0.5, 0.5]
    >>> sets = [test + [0, 0, 0, d, d, d] for d in (0.0, 0.2, 1.0)]
    >>> omav = OmavParams.reference()
    >>> rho = premise_correlation(model, sets, [0.1, 0.5, 1.0], test, omav, samples=50)
    >>> rho.shape, round(float(np.median(rho)), 6), bool(rho.min() > 0)
    ((50,), 1.0, True)
    >>> reverse = premise_correlation(model, sets, [1.0, 0.5, 0.1], test, omav, samples=50)
    >>> round(float(np.median(reverse)), 6)
    -1.0
    """
    costs = np.asarray(costs, dtype=float)
    if len(new_inputs) < 2 or costs.shape != (len(new_inputs),):
        raise ParameterError("costs", "must hold one cost per data set, at least two sets")
    test = np.atleast_2d(np.asarray(test_inputs, dtype=float))
    test = test[np.linspace(0, len(test) - 1, min(len(test), max_test_points)).astype(int)]
    errors = premise_errors(model, new_inputs, test, samples, seed)
    acceleration = np.abs(errors @ np.linalg.inv(params.inertia).T).mean(axis=(2, 3))
    return np.array([spearmanr(costs, acceleration[:, k]).statistic for k in range(samples)])


def _torque_test_data(
    model: GPModel | None, wrench_cmd: ArrayLike, torque: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """The test data as ``(n, 6)`` commands and ``(n, 3)`` torques, checked with the model."""
    commands = np.atleast_2d(np.asarray(wrench_cmd, dtype=float))
    produced = np.atleast_2d(np.asarray(torque, dtype=float))
    if commands.ndim != 2 or commands.shape[1] != len(WRENCH) or commands.shape[0] == 0:
        raise ParameterError("wrench_cmd", "must have shape (n, 6) with n >= 1")
    if produced.shape != (commands.shape[0], 3):
        raise ParameterError("torque", f"must have shape ({commands.shape[0]}, 3)")
    if not (np.all(np.isfinite(commands)) and np.all(np.isfinite(produced))):
        raise ParameterError("wrench_cmd", "test data must be finite")
    if model is not None and tuple(int(i) for i in model.output_index) != TORQUE_OUTPUTS:
        raise ParameterError("model", "must model the three torques")
    return commands, produced


def learned_torque_gain(model: GPModel, inputs: ArrayLike) -> np.ndarray:
    """Smallest singular value of the learned torque gain ``I + d mu_M / d M_cmd`` per input.

    With the torque model ``mu`` the compensation (5.18) / (6.19) inverts the map ``M_cmd ->
    M_cmd + mu(W_cmd)``; its Jacobian in the torque command is ``I + d mu_M / d M_cmd``. On a
    vehicle whose actuation mismatch is a few per cent of the command the true gain is close
    to the identity (singular values near 1). A model that attributes the residual's variation
    along a trajectory to the torque command (possible when the training inputs are collinear,
    e.g. data on one closed curve) can have a gain near singular there: the compensation then
    asks for large, wrong torque corrections, or its solver stalls. ``inputs`` is ``(n, 6)``
    ``W_cmd``; returns ``(n,)``.

    Examples
    --------
    A model that learned a residual ``-0.5 M_x`` (the vehicle makes half the commanded roll
    torque) has the gain ``diag(0.5, 1, 1)``; a model of no residual, the identity:

    >>> import numpy as np
    >>> from omnispin.symbolic.gp import GPModel
    >>> rng = np.random.default_rng(0)
    >>> X = np.c_[rng.normal(0, 3, (30, 2)), np.full(30, 39.2), rng.normal(0, 0.1, (30, 3))]
    >>> Z = np.zeros((30, 3))
    >>> Z[:, 0] = -0.5 * X[:, 3]
    >>> hyper = dict(output_index=[3, 4, 5], lengthscale=np.tile([30, 30, 30, 1.0, 1, 1], (3, 1)),
    ...              signal_variance=[0.1] * 3, noise_variance=[1e-6] * 3, mean=[0.0] * 3)
    >>> learned_torque_gain(GPModel.from_data(X, Z, **hyper), X[:3]).round(1).tolist()
    [0.5, 0.5, 0.5]
    >>> learned_torque_gain(GPModel.from_data(X, 0 * Z, **hyper), X[:3]).round(6).tolist()
    [1.0, 1.0, 1.0]
    """
    if tuple(int(i) for i in model.output_index) != TORQUE_OUTPUTS:
        raise ParameterError("model", "must model the three torques")
    points = np.atleast_2d(np.asarray(inputs, dtype=float))
    if points.shape[1] != len(WRENCH) or not np.all(np.isfinite(points)):
        raise ParameterError("inputs", "must be finite wrench commands of shape (n, 6)")
    torque = np.arange(len(WRENCH))[WRENCH["M"]]
    out = np.empty(points.shape[0])
    for k, xi in enumerate(points):
        _, jacobian = model.mean_jacobian(xi)
        gain = np.eye(torque.size) + jacobian[:, torque]
        out[k] = np.linalg.svd(gain, compute_uv=False)[-1]
    return out


def flight_data(log: BatchLog, index: int, params: OmavParams) -> tuple[np.ndarray, np.ndarray]:
    """Training data of flight ``index``: ``W_cmd`` and the IMU-measured ``W_meas - W_cmd``.

    Examples
    --------
    A flight of 50 control periods commanding hover and no torque, whose accelerometer reads
    5 % more than gravity and whose gyro shows a roll acceleration of 0.5 rad/s^2: the
    residual is ``0.05 m g`` in ``F_z`` and ``I_xx 0.5`` in ``M_x``:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> from omnispin.toolbox.omav.batch import BatchLog
    >>> omav = OmavParams.reference()
    >>> n, dt = 50, 0.004
    >>> wrench_cmd = np.zeros((1, n, 6))
    >>> wrench_cmd[..., 2] = omav.mass * omav.gravity
    >>> accel, omega = np.zeros((1, n, 3)), np.zeros((1, n, 3))
    >>> accel[..., 2] = 1.05 * omav.gravity
    >>> omega[..., 0] = 0.5 * dt * np.arange(n)
    >>> zeros = [np.zeros((1, n, k)) for k in (13, 3, 6, 18)]
    >>> log = BatchLog(
    ...     t=dt * np.arange(n), state=zeros[0], position_ref=zeros[1],
    ...     rotation_ref=np.zeros((1, n, 3, 3)), wrench_des=wrench_cmd, wrench_cmd=wrench_cmd,
    ...     u_cmd=zeros[3], wrench_true=zeros[2], omega_meas=omega, accel_meas=accel,
    ...     status_code=np.zeros((1, n), dtype=int), alive=np.array([True]),
    ... )
    >>> W, residual = flight_data(log, 0, omav)
    >>> W.shape, residual.shape  # the last period has no successor
    ((49, 6), (49, 6))
    >>> residual.mean(axis=0).round(4).tolist(), round(0.05 * omav.mass * omav.gravity, 4)
    ([0.0, 0.0, 1.962, 0.0505, 0.0, 0.0], 1.962)
    """
    measured = measured_wrench(log.flight(index), params)
    return measured.wrench_cmd, measured.residual()


# -- the sampling-based search (6.17) -----------------------------------------------------------


@dataclass(frozen=True)
class InformativeSettings:
    """Settings of the informative search (6.17) (values the thesis leaves out are chosen).

    Attributes
    ----------
    n_candidates
        Candidates per search (the thesis generates 20, section 5.2).
    samples_per_candidate
        Residual samples ``g'`` each candidate is simulated with (the same ``G`` samples for
        every candidate: common random numbers make their costs comparable).
    task_runs
        ``M`` simulated task runs of the neighbourhood estimate (6.12)-(6.13).
    neighbourhood_points
        ``S`` Monte Carlo points of (6.14).
    score_points
        Points subsampled from each simulated candidate flight (k-medoids, as a real flight's
        data are), the data whose effect the cost measures.
    epsilon
        Radius of the neighbourhood in units of the GP's lengthscales; ``None``: the mean
        distance between commanded and achieved wrench of the simulated task runs (the
        thesis's heuristic, section 5.1).
    kmedoids_candidates
        Samples of a flight entering k-medoids (evenly thinned before; bounds its cost).
    bounds
        The sampling set of the DFT coefficients.
    n_frequencies
        ``P`` of (6.16).

    Examples
    --------
    >>> settings = InformativeSettings(n_candidates=10, task_runs=2)
    >>> settings.n_candidates, settings.neighbourhood_points, settings.bounds.frequency_max_hz
    (10, 1000, 2.0)
    >>> InformativeSettings(n_candidates=0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: n_candidates: must be an integer >= 1 (got 0)
    """

    n_candidates: int = 20
    samples_per_candidate: int = 1
    task_runs: int = 4
    neighbourhood_points: int = 1000
    score_points: int = 50
    epsilon: float | None = None
    kmedoids_candidates: int = 1000
    bounds: DeviationBounds = field(default_factory=DeviationBounds)
    n_frequencies: int = 2

    def __post_init__(self) -> None:
        for name in ("n_candidates", "samples_per_candidate", "task_runs",
                     "neighbourhood_points", "score_points", "kmedoids_candidates",
                     "n_frequencies"):  # fmt: skip
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ParameterError(name, f"must be an integer >= 1 (got {value!r})")
        if self.epsilon is not None and not (np.isfinite(self.epsilon) and self.epsilon > 0):
            raise ParameterError("epsilon", "must be > 0 (or None for the heuristic)")


@dataclass(frozen=True)
class SearchResult:
    """Outcome of one informative search.

    Attributes
    ----------
    thetas
        ``(C, 12)`` candidate coefficients.
    costs
        ``(C,)`` informative costs (6.14), averaged over the residual samples; ``inf`` for a
        candidate whose simulation diverged.
    best
        Index of the minimum (the informative trajectory).
    prior_cost
        The cost of the prior model (no new data), the same Monte Carlo points.
    epsilon
        The neighbourhood radius used (lengthscale units).
    neighbourhood
        The estimated neighbourhood (6.13).
    timing_s
        Wall-clock seconds per stage: ``simulation`` (the batch of task runs and candidates),
        ``neighbourhood`` (6.13 and the Monte Carlo points), ``subsampling`` (k-medoids of
        each candidate), ``posterior_update`` (rank-k updates and the costs).
    candidate_inputs
        ``W_cmd`` of every simulated candidate flight, ``(C, G, N, 6)``.
    effective_points
        The effective number of the Monte Carlo points (:func:`effective_points` of their
        weights): how many equally weighted points the cost's estimate is worth.

    Examples
    --------
    :func:`search_informative` returns one (its own example runs a search); here one built by
    hand from three candidates, the third of which diverged (cost ``inf``). The informative
    trajectory is the minimum, and its cost is half the prior's:

    >>> import numpy as np
    >>> from omnispin.solvers.informative import TaskNeighbourhood
    >>> hood = TaskNeighbourhood(np.zeros((1, 6)), np.ones(6), epsilon=0.1)
    >>> costs = np.array([0.8, 0.5, np.inf])
    >>> result = SearchResult(
    ...     thetas=np.arange(36.0).reshape(3, 12), costs=costs, best=int(np.argmin(costs)),
    ...     prior_cost=1.0, epsilon=hood.epsilon, neighbourhood=hood, timing_s={},
    ...     candidate_inputs=np.zeros((3, 1, 5, 6)), effective_points=200.0)
    >>> result.best, result.theta[:3].tolist(), float(result.costs[result.best] / result.prior_cost)
    (1, [12.0, 13.0, 14.0], 0.5)
    """

    thetas: np.ndarray
    costs: np.ndarray
    best: int
    prior_cost: float
    epsilon: float
    neighbourhood: TaskNeighbourhood
    timing_s: dict[str, float]
    candidate_inputs: np.ndarray
    effective_points: float

    @property
    def theta(self) -> np.ndarray:
        """The informative trajectory's coefficients."""
        return self.thetas[self.best]


def search_informative(
    loop: InformativeLoop,
    model: GPModel,
    *,
    thetas: np.ndarray | None = None,
    settings: InformativeSettings | None = None,
    seed: int = 0,
) -> SearchResult:
    """The sampling-based search (6.17) for the most informative trajectory.

    Steps (section 3.3): sample the candidates (unless ``thetas`` are given); simulate the
    ``M`` task runs and every candidate with residuals ``g'`` sampled from ``model`` and the
    controller using ``model`` (6.11)-(6.12), all in one batch; estimate the neighbourhood
    (6.13) and its Monte Carlo points; for each candidate flight subsample its inputs
    (k-medoids), update the posterior variance at the points (rank-k update of the Cholesky
    factor, no refactorisation) and evaluate the cost (6.14); pick the minimum.

    Parameters
    ----------
    loop
        The compiled loop of the task family.
    model
        The prior model (also the controller's).
    thetas
        ``(C, 12)`` candidates; ``None`` draws ``settings.n_candidates`` of them.
    settings
        Search settings.
    seed
        Seed of the candidates, the residual samples, the sensor noise and the Monte Carlo
        points.

    Returns
    -------
    SearchResult
        The candidates, their informative costs (6.14), the chosen one (``best``) and the
        prior's cost at the same points.

    Raises
    ------
    ParameterError
        If ``model`` does not model the three torques (``model``).

    Examples
    --------
    A small search on the attitude figure-8 with a prior learned from twelve hover commands:
    every candidate's data lower the posterior variance on the task's neighbourhood, and the
    minimum is chosen.

    >>> import numpy as np
    >>> from omnispin.solvers.compensation import CompensatorSettings
    >>> from omnispin.symbolic.gp import GPModel
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> rng = np.random.default_rng(0)
    >>> X = np.c_[rng.normal(0, 3, (12, 2)), 39 + rng.normal(0, 1, 12),
    ...           rng.normal(0, 0.1, (12, 3))]
    >>> prior = GPModel.from_data(
    ...     X, 0.2 + 0.02 * rng.normal(size=(12, 3)), output_index=[3, 4, 5],
    ...     lengthscale=np.tile([20, 20, 20, 1, 1, 1.0], (3, 1)), signal_variance=[0.01] * 3,
    ...     noise_variance=[1e-4] * 3, mean=[0.2] * 3)
    >>> loop = InformativeLoop(OmavParams.reference(), trajectory("attitude8"), capacity=16,
    ...                        n_features=8, settings=CompensatorSettings(max_iterations=1))
    >>> settings = InformativeSettings(n_candidates=3, task_runs=2, neighbourhood_points=200,
    ...                                score_points=10)
    >>> result = search_informative(loop, prior, settings=settings, seed=1)
    >>> result.costs.shape, bool(np.all(result.costs < result.prior_cost))
    ((3,), True)
    >>> result.best == int(np.argmin(result.costs))
    True
    """
    settings = settings or InformativeSettings()
    rng = np.random.default_rng(seed)
    if thetas is None:
        thetas = sample_deviations(settings.n_candidates, settings.bounds,
                                   n_frequencies=settings.n_frequencies, seed=rng)  # fmt: skip
    thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
    n_cand, n_g, n_task = thetas.shape[0], settings.samples_per_candidate, settings.task_runs
    timing = {}

    start = time.perf_counter()
    samples = draw_function_samples(model, n_task + n_g, n_features=loop.n_features,
                                    seed=int(rng.integers(2**31)))  # fmt: skip
    comp = loop.compensator(model)
    noise = int(rng.integers(2**31))
    flights = [Flight(task_theta(loop.family.n_frequencies), comp, loop.model_plant(samples, j),
                      noise + j) for j in range(n_task)]  # fmt: skip
    for c in range(n_cand):
        for g in range(n_g):
            flights.append(Flight(thetas[c], comp, loop.model_plant(samples, n_task + g),
                                  noise + n_task + c * n_g + g))  # fmt: skip
    log = loop.fly(flights)
    timing["simulation"] = time.perf_counter() - start

    start = time.perf_counter()
    scale = kernel_scale(model)
    task_cmd, task_true = [], []
    for j in range(n_task):
        good = np.all(np.isfinite(log.wrench_cmd[j]), axis=1)
        task_cmd.append(log.wrench_cmd[j, good])
        task_true.append(log.wrench_true[j, good])
    epsilon = settings.epsilon or epsilon_from_runs(task_cmd, task_true, scale)
    hood = TaskNeighbourhood(np.vstack(task_cmd), scale, epsilon)
    points, weights = hood.sample(settings.neighbourhood_points, seed=int(rng.integers(2**31)))
    timing["neighbourhood"] = time.perf_counter() - start

    start = time.perf_counter()
    # small matrices: one BLAS thread (a pool's threads idling beside the batch kernel's
    # OpenMP threads slow these products down by an order of magnitude on a busy machine)
    limits = threadpool_limits(1)
    update = VarianceUpdate(model, points)
    prior_cost = informative_cost(update.prior_variance, weights)
    subsampling = 0.0
    costs = np.empty((n_cand, n_g))
    inputs = np.full((n_cand, n_g) + log.wrench_cmd.shape[1:], np.nan)
    for c in range(n_cand):
        for g in range(n_g):
            i = n_task + c * n_g + g
            inputs[c, g] = log.wrench_cmd[i]
            if not log.alive[i]:
                costs[c, g] = np.inf
                continue
            t0 = time.perf_counter()
            chosen = subsample_kmedoids(log.wrench_cmd[i], settings.score_points,
                                        max_candidates=settings.kmedoids_candidates, seed=seed)
            subsampling += time.perf_counter() - t0  # fmt: skip
            variance = update.variance_after(log.wrench_cmd[i, chosen])
            costs[c, g] = informative_cost(variance, weights)
    limits.restore_original_limits()
    timing["subsampling"] = subsampling
    timing["posterior_update"] = time.perf_counter() - start - subsampling
    mean_costs = costs.mean(axis=1)
    return SearchResult(
        thetas=thetas, costs=mean_costs, best=int(np.argmin(mean_costs)), prior_cost=prior_cost,
        epsilon=float(epsilon), neighbourhood=hood, timing_s=timing, candidate_inputs=inputs,
        effective_points=effective_points(weights),
    )  # fmt: skip


# -- the outer loop ----------------------------------------------------------------------------


class ActiveLearner:
    """The outer loop of active model learning on one vehicle (Part B2 section 3.3).

    Holds the training data (wrench commands and IMU-measured residuals) and the current
    model. :meth:`collect` flies trajectories of the family on the true plant with the
    current model in the controller and returns their data; :meth:`add` appends a k-medoids
    subsample of a flight's data and re-optimises the hyperparameters (GPy);
    :meth:`iterate` is one round: search, fly the informative trajectory, add its data.

    Parameters
    ----------
    loop
        The compiled loop of the task family.
    true_plant
        The real vehicle's mismatch draw.
    restarts
        Maximum-likelihood restarts of each refit.
    seed
        Seed of the sensor noise of the true flights, the subsampling and the refits.
    signal_variance_ratio_max
        Bound on the refits' signal variances relative to their targets' variance
        (:func:`~omnispin.toolbox.learning.fit_mismatch_gp`; ``None``: unbounded). The same
        for every model of the learner, whatever trajectory its data come from.
    lengthscale_min
        Lower bounds on the refits' lengthscales (6 values; ``None``: none), the same for
        every model.

    Examples
    --------
    A learner starts without data or model, so it cannot search yet. The data of a flight
    (made up here: lateral force commands at hover and a constant torque residual) enter the
    training set as a k-medoids subsample of its rows, what :meth:`add` fits:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> from omnispin.toolbox.omav.plant import DefaultMismatch
    >>> omav = OmavParams.reference()
    >>> loop = InformativeLoop(omav, trajectory("attitude8"), capacity=16, n_features=8)
    >>> learner = ActiveLearner(loop, DefaultMismatch(omav, seed=0))
    >>> learner.model is None, learner.inputs.shape
    (True, (0, 6))
    >>> learner.iterate(n_points=10)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: model: collect and add a first flight before searching
    >>> rng = np.random.default_rng(0)
    >>> W = np.c_[rng.normal(0, 3, (200, 2)), 39.2 + rng.normal(0, 0.5, 200),
    ...           rng.normal(0, 0.1, (200, 3))]
    >>> residual = np.zeros((200, 6))
    >>> residual[:, 3:] = [0.05, -0.05, 0.1]
    >>> X, Z = learner.training_set([(W, residual)], [12])
    >>> X.shape, bool((X[:, None] == W[None]).all(axis=2).any(axis=1).all())  # rows of W
    ((12, 6), True)
    """

    def __init__(
        self, loop: InformativeLoop, true_plant: DefaultMismatch, *, restarts: int = 2,
        seed: int = 0, signal_variance_ratio_max: float | None = None,
        lengthscale_min: ArrayLike | None = None,
    ) -> None:  # fmt: skip
        self.loop = loop
        self.true_plant = true_plant
        self.restarts = int(restarts)
        self.signal_variance_ratio_max = signal_variance_ratio_max
        self.lengthscale_min = lengthscale_min
        self.seed = int(seed)
        self.inputs = np.zeros((0, 6))
        self.residuals = np.zeros((0, 6))
        self.model: GPModel | None = None
        self._flights = 0

    def collect(self, thetas: Sequence[np.ndarray], model: GPModel | None = None,
                ) -> list[tuple[np.ndarray, np.ndarray]]:  # fmt: skip
        """Fly ``thetas`` on the true plant (one batch) with ``model`` (default: current)."""
        model = self.model if model is None else model
        comp = self.loop.compensator(model)
        plant = self.loop.true_plant(self.true_plant)
        flights = [Flight(np.asarray(th), comp, plant, self.seed * 1000 + self._flights + k)
                   for k, th in enumerate(thetas)]  # fmt: skip
        self._flights += len(flights)
        log = self.loop.fly(flights)
        if not np.all(log.alive):
            raise RuntimeError("a true flight diverged; its data cannot train the model")
        return [flight_data(log, k, self.loop.params) for k in range(len(flights))]

    def training_set(
        self, data: Sequence[tuple[np.ndarray, np.ndarray]], n_points: Sequence[int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """The current training data plus a k-medoids subsample of each flight's data."""
        X, Z = [self.inputs], [self.residuals]
        for (x, z), n in zip(data, n_points, strict=True):
            chosen = subsample_kmedoids(x, int(n), seed=self.seed)
            X.append(x[chosen])
            Z.append(z[chosen])
        return np.vstack(X), np.vstack(Z)

    def fit(self, X: np.ndarray, Z: np.ndarray) -> GPModel:
        """Maximum-likelihood torque GPs on all of ``X, Z`` (hyperparameters re-optimised)."""
        return fit_mismatch_gp(  # on one BLAS thread, as every fit_mismatch_gp
            X, Z, outputs="torques", n_points=X.shape[0], restarts=self.restarts,
            signal_variance_ratio_max=self.signal_variance_ratio_max,
            lengthscale_min=self.lengthscale_min, seed=self.seed,
        )  # fmt: skip

    def add(
        self, data: Sequence[tuple[np.ndarray, np.ndarray]], n_points: Sequence[int]
    ) -> GPModel:
        """Append subsamples of flights to the training data and refit; returns the model."""
        self.inputs, self.residuals = self.training_set(data, n_points)
        self.model = self.fit(self.inputs, self.residuals)
        return self.model

    def iterate(self, n_points: int, settings: InformativeSettings | None = None,
                seed: int = 0) -> SearchResult:  # fmt: skip
        """One round: search (6.17), fly the informative trajectory, add ``n_points``, refit."""
        if self.model is None:
            raise ParameterError("model", "collect and add a first flight before searching")
        result = search_informative(self.loop, self.model, settings=settings, seed=seed)
        self.add(self.collect([result.theta]), [n_points])
        return result
