"""Learning the Omav's actuation mismatch from flights (thesis Part B1 sections 5.2 and 6.1).

The pipeline of section 6.1: fly a task trajectory with the nominal controller and sinusoidal
excitation added to the reference (:func:`omnispin.toolbox.omav.trajectories.excited`),
measure the wrench with the IMU (:mod:`omnispin.toolbox.omav.measured_wrench`), pair each
wrench command ``W_cmd`` with the measured mismatch ``W_meas - W_cmd`` (5.9)-(5.10),
subsample with k-medoids and fit independent GPs by maximum likelihood
(:func:`omnispin.toolbox.learning.fit_mismatch_gp`). :func:`prediction_errors` is Table 5.1:
how far the command, and the command plus the learned mismatch, are from the measured torque.
A real vehicle's flights enter as log files (:func:`training_data_from_logs`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.solvers.compensation import CompensatorSettings
from omnispin.symbolic.gp import WRENCH_NAMES, GPModel
from omnispin.toolbox.learning import fit_mismatch_gp
from omnispin.toolbox.omav.batch import fly
from omnispin.toolbox.omav.measured_wrench import (
    MeasuredWrench,
    measured_wrench,
    read_measured_wrench,
)
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.simulation import SimulationConfig, SimulationLog
from omnispin.toolbox.omav.trajectories import Trajectory

__all__ = [
    "TrainingData",
    "filter_settings",
    "learn_mismatch",
    "prediction_errors",
    "training_data",
    "training_data_from_logs",
]


@dataclass(frozen=True)
class TrainingData:
    """Wrench commands and measured mismatches of training flights (one row per period).

    Examples
    --------
    :func:`training_data` flies the trajectory; here, 60 commands about hover with a torque
    mismatch made up for the purpose (a constant offset plus a part growing with the torque
    command), measured with 0.01 N m of noise:

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> cmd = [0, 0, 39.24, 0, 0, 0] + rng.normal(scale=[1, 1, 2, 0.3, 0.3, 0.3], size=(60, 6))
    >>> true = np.zeros((60, 6))
    >>> true[:, 3:] = [0.2, 0.1, 0.5] + 0.1 * cmd[:, 3:]  # torque offsets as in Table 5.1
    >>> mismatch = true + 0.01 * rng.standard_normal((60, 6))  # measured, with noise
    >>> data = TrainingData(wrench_cmd=cmd, mismatch=mismatch, logs=())
    >>> data.wrench_cmd.shape, data.mismatch[:, 3:].mean(axis=0).round(1).tolist()
    ((60, 6), [0.2, 0.1, 0.5])
    """

    wrench_cmd: np.ndarray  #: GP inputs W_cmd, (n, 6)
    mismatch: np.ndarray  #: GP targets W_meas - W_cmd, (n, 6)
    logs: tuple[SimulationLog, ...]  #: the flights


def training_data(
    params: OmavParams,
    trajectory: Trajectory,
    *,
    plant: Any,
    seeds: Sequence[int] = (0, 1, 2),
    config: SimulationConfig | None = None,
    window_s: float = 0.1,
    true_params: OmavParams | None = None,
) -> TrainingData:
    """Fly ``trajectory`` once per noise seed with the nominal controller; measure the mismatch.

    Parameters
    ----------
    params, plant
        The vehicle and its true plant.
    trajectory
        The training reference (with excitation, for diverse data).
    seeds
        Noise seeds of the flights (one flight each; in one compiled batch when possible).
    config
        Simulation settings.
    window_s
        Smoothing window of the measured wrench.
    true_params
        The vehicle flown, if not ``params`` (:func:`~omnispin.toolbox.omav.simulate`); the
        wrench is measured with ``params``'s mass and inertia, as a flight computer does, so
        a model's mass or inertia error is part of the mismatch learned.

    Examples
    --------
    Three flights of the excited pitching trajectory on the default mismatched plant: one row
    per control period but each flight's last (1728 of its 1729 records), the commands are the
    flights', and the measured torque mismatch is the signature of Table 5.1 (about 0.2, 0.1
    and 0.5 N m), on average within 0.03 N m of the plant's true one:

    >>> import numpy as np
    >>> from omnispin.symbolic.omav import WRENCH
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> from omnispin.toolbox.omav.trajectories import excited
    >>> omav = OmavParams.reference()
    >>> data = training_data(omav, excited(trajectory("pitch")), plant="default")
    >>> data.wrench_cmd.shape, data.mismatch.shape, [log.t.size for log in data.logs]
    ((5184, 6), (5184, 6), [1729, 1729, 1729])
    >>> bool(np.array_equal(data.wrench_cmd[:1728], data.logs[0].wrench_cmd[:-1]))
    True
    >>> M = WRENCH["M"]
    >>> np.abs(data.mismatch[:, M]).mean(axis=0).round(1).tolist()
    [0.2, 0.1, 0.5]
    >>> true = np.vstack([log.wrench_true[:-1] - log.wrench_cmd[:-1] for log in data.logs])
    >>> bool(np.all(np.abs(data.mismatch - true)[:, M].mean(axis=0) < 0.03))
    True
    """
    logs = fly(params, trajectory, seeds=seeds, plant=plant, config=config,
               true_params=true_params)
    measured = [measured_wrench(log, params, window_s=window_s) for log in logs]
    return TrainingData(
        wrench_cmd=np.vstack([m.wrench_cmd for m in measured]),
        mismatch=np.vstack([m.residual() for m in measured]),
        logs=tuple(logs),
    )


def training_data_from_logs(
    paths: Sequence[str | Path], params: OmavParams, *, window_s: float = 0.1,
    resample: bool = False,
) -> TrainingData:
    """The training data of flight log files: a real vehicle's flights, in place of simulated.

    One file per flight, read by
    :func:`~omnispin.toolbox.omav.measured_wrench.read_measured_wrench`; the rows of every
    file's measured wrench, in the order of ``paths``; ``logs`` is empty. ``resample`` puts
    a jittered log on a uniform grid first.

    Examples
    --------
    A simulated flight written as a log gives the data :func:`training_data` takes from it:

    >>> import tempfile, numpy as np
    >>> from omnispin.toolbox.omav import OmavParams, simulate, trajectory
    >>> omav = OmavParams.reference()
    >>> log = simulate(omav, trajectory("pitch"), plant="default", duration_s=0.5)
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     data = training_data_from_logs([log.write_csv(f"{folder}/a.csv")], omav)
    >>> measured = measured_wrench(log, omav)
    >>> bool(np.array_equal(data.mismatch, measured.residual())), data.logs
    (True, ())
    """
    measured = [read_measured_wrench(path, params, window_s=window_s, resample=resample)
                for path in paths]  # fmt: skip
    return TrainingData(wrench_cmd=np.vstack([m.wrench_cmd for m in measured]),
                        mismatch=np.vstack([m.residual() for m in measured]), logs=())  # fmt: skip


def learn_mismatch(
    data: TrainingData,
    *,
    n_points: int = 100,
    outputs: str | Sequence[str] = "torques",
    restarts: int = 3,
    seed: int = 0,
) -> GPModel:
    """The mismatch GPs (5.11)-(5.14) of ``data``: ``n_points`` k-medoids, GPy's likelihood.

    Examples
    --------
    A GP of the yaw torque on 20 of 60 made-up training commands (:class:`TrainingData`)
    predicts the mismatch at all of them within a few hundredths of a newton metre:

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> cmd = [0, 0, 39.24, 0, 0, 0] + rng.normal(scale=[1, 1, 2, 0.3, 0.3, 0.3], size=(60, 6))
    >>> true = np.zeros((60, 6))
    >>> true[:, 3:] = [0.2, 0.1, 0.5] + 0.1 * cmd[:, 3:]  # torque offsets as in Table 5.1
    >>> mismatch = true + 0.01 * rng.standard_normal((60, 6))  # measured, with noise
    >>> data = TrainingData(wrench_cmd=cmd, mismatch=mismatch, logs=())
    >>> model = learn_mismatch(data, n_points=20, outputs=["M_z"], restarts=1)
    >>> model.output_names, model.n_points
    (('M_z',), 20)
    >>> mean, _ = model.predict(cmd)
    >>> bool(np.abs(mean[:, 0] - true[:, 5]).max() < 0.03)
    True
    """
    return fit_mismatch_gp(
        data.wrench_cmd, data.mismatch, outputs=outputs, n_points=n_points, restarts=restarts,
        seed=seed,
    )  # fmt: skip


def prediction_errors(
    model: GPModel, measured: MeasuredWrench, components: Sequence[str] = WRENCH_NAMES[3:]
) -> dict[str, list[float]]:
    """Table 5.1: mean and std per body axis of ``|M_cmd - M_meas|`` and ``|M_pred - M_meas|``.

    ``M_pred = M_cmd + mu_M(W_cmd)`` is the torque the learned model predicts for the command.
    ``components`` (names of :data:`~omnispin.symbolic.gp.WRENCH_NAMES`; the torques by
    default, as the table) gives the same for other wrench components, e.g. the model's own
    ``model.output_names``; a component the model does not have is predicted as commanded.

    Examples
    --------
    On made-up data (see :class:`TrainingData`) the command misses the measured torque by the
    mismatch, 0.2, 0.1 and 0.5 N m on average; GPs of the three torques conditioned on the
    data (hyperparameters chosen, not fitted) predict it to within 0.01 N m:

    >>> from omnispin.symbolic.gp import GPModel
    >>> from omnispin.toolbox.omav.measured_wrench import MeasuredWrench
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> cmd = [0, 0, 39.24, 0, 0, 0] + rng.normal(scale=[1, 1, 2, 0.3, 0.3, 0.3], size=(60, 6))
    >>> true = np.zeros((60, 6))
    >>> true[:, 3:] = [0.2, 0.1, 0.5] + 0.1 * cmd[:, 3:]  # torque offsets as in Table 5.1
    >>> mismatch = true + 0.01 * rng.standard_normal((60, 6))  # measured, with noise
    >>> measured = MeasuredWrench(t=0.004 * np.arange(60), wrench_cmd=cmd,
    ...                           wrench_meas=cmd + mismatch, wrench_true=cmd + true)
    >>> model = GPModel.from_data(
    ...     cmd, mismatch[:, 3:], output_index=[3, 4, 5], mean=[0.2, 0.1, 0.5],
    ...     lengthscale=np.tile([3.0, 3.0, 6.0, 1.0, 1.0, 1.0], (3, 1)),
    ...     signal_variance=[0.05] * 3, noise_variance=[1e-4] * 3)
    >>> errors = prediction_errors(model, measured)
    >>> np.round(errors["nominal_mean"], 2).tolist(), bool(max(errors["learned_mean"]) < 0.01)
    ([0.19, 0.09, 0.5], True)
    >>> bool(min(errors["reduction"]) > 0.9)
    True
    """
    columns = [WRENCH_NAMES.index(name) for name in components]
    cmd = measured.wrench_cmd[:, columns]
    meas = measured.wrench_meas[:, columns]
    mean, _ = model.predict(measured.wrench_cmd)
    pred = cmd.copy()
    for output, index in enumerate(model.output_index):
        if index in columns:
            pred[:, columns.index(index)] += mean[:, output]
    nominal, learned = np.abs(cmd - meas), np.abs(pred - meas)
    return {
        "nominal_mean": nominal.mean(axis=0).tolist(),
        "nominal_std": nominal.std(axis=0).tolist(),
        "learned_mean": learned.mean(axis=0).tolist(),
        "learned_std": learned.std(axis=0).tolist(),
        "reduction": (1.0 - learned.mean(axis=0) / nominal.mean(axis=0)).tolist(),
    }


def filter_settings(model: GPModel, data_inputs: np.ndarray) -> CompensatorSettings:
    """Compensator settings whose uncertainty filter sits between the data and the prior.

    ``sigma_th`` is the geometric mean of the largest (over outputs) median posterior std at
    the training inputs and the smallest prior std ``sqrt(sf^2 + s^2)``; ``kappa = 4 ln 9 /
    gap`` takes beta from 0.1 to 0.9 over half of the gap between the two. The variance is the
    exact (5.13), as in the thesis.

    Examples
    --------
    For GPs of the three torques on made-up data (see :class:`TrainingData`) the threshold
    lies between the posterior std at the data and the prior std:

    >>> import math
    >>> from omnispin.symbolic.gp import GPModel
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> cmd = [0, 0, 39.24, 0, 0, 0] + rng.normal(scale=[1, 1, 2, 0.3, 0.3, 0.3], size=(60, 6))
    >>> true = np.zeros((60, 6))
    >>> true[:, 3:] = [0.2, 0.1, 0.5] + 0.1 * cmd[:, 3:]  # torque offsets as in Table 5.1
    >>> mismatch = true + 0.01 * rng.standard_normal((60, 6))  # measured, with noise
    >>> model = GPModel.from_data(
    ...     cmd, mismatch[:, 3:], output_index=[3, 4, 5], mean=[0.2, 0.1, 0.5],
    ...     lengthscale=np.tile([3.0, 3.0, 6.0, 1.0, 1.0, 1.0], (3, 1)),
    ...     signal_variance=[0.05] * 3, noise_variance=[1e-4] * 3)
    >>> settings = filter_settings(model, cmd)
    >>> _, variance = model.predict(cmd)
    >>> inside = float(np.max(np.sqrt(np.median(variance, axis=0))))
    >>> prior = math.sqrt(0.05 + 1e-4)
    >>> round(inside, 3), round(settings.sigma_threshold, 3), round(prior, 3), settings.variance
    (0.014, 0.056, 0.224, 'exact')
    >>> bool(np.isclose(settings.sigmoid_slope, 4 * math.log(9) / (prior - inside)))
    True
    """
    _, var = model.predict(data_inputs)
    inside = float(np.max(np.sqrt(np.median(var, axis=0))))
    prior = float(np.min(np.sqrt(model.signal_variance + model.noise_variance)))
    threshold = math.sqrt(inside * prior)
    width = max(prior - inside, 1e-6)
    return CompensatorSettings(
        sigma_threshold=threshold, sigmoid_slope=4.0 * math.log(9.0) / width, variance="exact"
    )
