"""Learning the Omav's actuation mismatch from flights (thesis Part B1 sections 5.2 and 6.1).

The pipeline of section 6.1: fly a task trajectory with the nominal controller and sinusoidal
excitation added to the reference (:func:`omnispin.toolbox.omav.trajectories.excited`),
measure the wrench with the IMU (:mod:`omnispin.toolbox.omav.measured_wrench`), pair each
wrench command ``W_cmd`` with the measured mismatch ``W_meas - W_cmd`` (5.9)-(5.10),
subsample with k-medoids and fit independent GPs by maximum likelihood
(:func:`omnispin.toolbox.learning.fit_mismatch_gp`). :func:`prediction_errors` is Table 5.1:
how far the command, and the command plus the learned mismatch, are from the measured torque.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from omnispin.solvers.compensation import CompensatorSettings
from omnispin.symbolic.gp import GPModel
from omnispin.symbolic.omav import WRENCH
from omnispin.toolbox.learning import fit_mismatch_gp
from omnispin.toolbox.omav.batch import fly
from omnispin.toolbox.omav.measured_wrench import MeasuredWrench, measured_wrench
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.simulation import SimulationConfig, SimulationLog
from omnispin.toolbox.omav.trajectories import Trajectory

__all__ = [
    "TrainingData",
    "filter_settings",
    "learn_mismatch",
    "prediction_errors",
    "training_data",
]


@dataclass(frozen=True)
class TrainingData:
    """Wrench commands and measured mismatches of training flights (one row per period)."""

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
    """
    logs = fly(params, trajectory, seeds=seeds, plant=plant, config=config)
    measured = [measured_wrench(log, params, window_s=window_s) for log in logs]
    return TrainingData(
        wrench_cmd=np.vstack([m.wrench_cmd for m in measured]),
        mismatch=np.vstack([m.residual() for m in measured]),
        logs=tuple(logs),
    )


def learn_mismatch(
    data: TrainingData,
    *,
    n_points: int = 100,
    outputs: str | Sequence[str] = "torques",
    restarts: int = 3,
    seed: int = 0,
) -> GPModel:
    """The mismatch GPs (5.11)-(5.14) of ``data``: ``n_points`` k-medoids, GPy's likelihood."""
    return fit_mismatch_gp(
        data.wrench_cmd, data.mismatch, outputs=outputs, n_points=n_points, restarts=restarts,
        seed=seed,
    )  # fmt: skip


def prediction_errors(model: GPModel, measured: MeasuredWrench) -> dict[str, list[float]]:
    """Table 5.1: mean and std per body axis of ``|M_cmd - M_meas|`` and ``|M_pred - M_meas|``.

    ``M_pred = M_cmd + mu_M(W_cmd)`` is the torque the learned model predicts for the command.
    """
    torque = WRENCH["M"]
    cmd = measured.wrench_cmd[:, torque]
    meas = measured.wrench_meas[:, torque]
    mean, _ = model.predict(measured.wrench_cmd)
    pred = cmd.copy()
    for column, index in enumerate(model.output_index):
        if index >= torque.start:
            pred[:, index - torque.start] += mean[:, column]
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
    """
    _, var = model.predict(data_inputs)
    inside = float(np.max(np.sqrt(np.median(var, axis=0))))
    prior = float(np.min(np.sqrt(model.signal_variance + model.noise_variance)))
    threshold = math.sqrt(inside * prior)
    width = max(prior - inside, 1e-6)
    return CompensatorSettings(
        sigma_threshold=threshold, sigmoid_slope=4.0 * math.log(9.0) / width, variance="exact"
    )
