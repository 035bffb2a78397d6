"""The signature of a true plant: how far its wrench is from the command along a trajectory.

Table 5.1 of the thesis characterises the real Omav's mismatch on the pitching trajectory by
the mean and standard deviation of ``|M_cmd - M_meas|`` per body axis (0.21 +- 0.16,
0.23 +- 0.16, 0.50 +- 0.17 N m): mostly a constant offset, largest about body z, the force
error neglected (section 6.1). :func:`mismatch_signature` measures the same for a plant model,
over many random draws of its imperfections at once (the compiled batched simulator), both
from the true wrench and from the IMU (:mod:`omnispin.toolbox.omav.measured_wrench`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from omnispin.symbolic.omav import WRENCH
from omnispin.toolbox.omav.batch import simulate_batch
from omnispin.toolbox.omav.measured_wrench import measured_wrench
from omnispin.toolbox.omav.params import MismatchParams, OmavParams
from omnispin.toolbox.omav.plant import DefaultMismatch
from omnispin.toolbox.omav.simulation import SimulationConfig
from omnispin.toolbox.omav.trajectories import trajectory

__all__ = ["THESIS_TABLE_5_1", "mismatch_signature"]

#: Table 5.1, nominal model: mean and std of |M_cmd - M_meas| per body axis [N m].
THESIS_TABLE_5_1 = {"mean": (0.21, 0.23, 0.50), "std": (0.16, 0.16, 0.17)}


def mismatch_signature(
    params: OmavParams,
    mismatch: MismatchParams,
    *,
    draws: int = 16,
    trajectory_name: str = "pitch",
    config: SimulationConfig | None = None,
) -> dict[str, Any]:
    """Mean and std of ``|W_true - W_cmd|`` per axis along a trajectory, over plant draws.

    Parameters
    ----------
    params
        The vehicle.
    mismatch
        The mismatch magnitudes (draw ``s`` is ``DefaultMismatch(..., seed=s)``).
    draws
        Number of random draws (seeds ``0 .. draws-1``), flown in one batch.
    trajectory_name
        The trajectory flown by the nominal controller.
    config
        Simulation settings (noise seed 0 for every draw).

    Returns
    -------
    dict
        ``force_mean_N``, ``torque_mean_N_m``: the means over draws of each draw's mean
        absolute error per axis; ``torque_mean_spread_N_m``: their std over draws;
        ``draw0``: the first draw's ``torque_mean_N_m``, ``torque_std_N_m`` and
        ``force_mean_N`` from the true wrench, and ``measured_torque_mean_N_m``,
        ``measured_torque_std_N_m`` from the IMU, as Table 5.1 was measured.

    Examples
    --------
    Four draws of the ``default`` preset on the pitching trajectory have the signature of
    Table 5.1: the torque error is largest about body z, about 0.5 N m in the first draw, and
    the IMU measures the first draw's torque error to within 0.01 N m:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> from omnispin.toolbox.omav.params import MISMATCH_PRESETS
    >>> omav = OmavParams.reference()
    >>> signature = mismatch_signature(omav, MISMATCH_PRESETS["default"], draws=4)
    >>> torque = signature["torque_mean_N_m"]
    >>> signature["draws"], bool(torque[2] > max(torque[:2])), THESIS_TABLE_5_1["mean"][2]
    (4, True, 0.5)
    >>> draw0 = signature["draw0"]
    >>> round(draw0["torque_mean_N_m"][2], 2)
    0.5
    >>> error = np.subtract(draw0["measured_torque_mean_N_m"], draw0["torque_mean_N_m"])
    >>> bool(np.all(np.abs(error) < 0.01))
    True

    The ``severe`` preset's lift loss shows as a force error of several newtons along body z:

    >>> severe = mismatch_signature(omav, MISMATCH_PRESETS["severe"], draws=2)
    >>> bool(severe["force_mean_N"][2] > 3.0), bool(signature["force_mean_N"][2] < 1.0)
    (True, True)
    """
    vehicle = params.replace(mismatch=mismatch)
    plants = [DefaultMismatch(vehicle, seed=s) for s in range(draws)]
    log = simulate_batch(
        vehicle, trajectory(trajectory_name), seeds=[0] * draws, plant=plants, config=config
    )
    error = np.abs(log.wrench_true - log.wrench_cmd)  # (draws, N, 6)
    means = error.mean(axis=1)
    first = measured_wrench(log.flight(0), vehicle)
    measured = np.abs(first.wrench_meas - first.wrench_cmd)[:, WRENCH["M"]]
    return {
        "draws": draws,
        "trajectory": trajectory_name,
        "force_mean_N": means[:, WRENCH["F"]].mean(axis=0).tolist(),
        "torque_mean_N_m": means[:, WRENCH["M"]].mean(axis=0).tolist(),
        "torque_mean_spread_N_m": means[:, WRENCH["M"]].std(axis=0).tolist(),
        "draw0": {
            "force_mean_N": means[0, WRENCH["F"]].tolist(),
            "torque_mean_N_m": means[0, WRENCH["M"]].tolist(),
            "torque_std_N_m": error[0][:, WRENCH["M"]].std(axis=0).tolist(),
            "measured_torque_mean_N_m": measured.mean(axis=0).tolist(),
            "measured_torque_std_N_m": measured.std(axis=0).tolist(),
        },
    }
