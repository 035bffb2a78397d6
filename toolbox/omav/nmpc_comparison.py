"""Figure-8 tracking of the Omav: PID, GP-compensated PID, nominal NMPC and GP-NMPC.

:func:`figure8_comparison` learns the actuation mismatch of a true plant as the compensation
study does for its figure-8 (Part B1 section 6.2): training flights along the 70-degree tilt
sweep with sinusoidal excitation, the IMU-measured mismatch, k-medoid points and three torque
GPs (:mod:`omnispin.toolbox.omav.mismatch_learning`). Then it flies the 63-degree figure-8
with that plant four times, with the same sensor noise:

* ``pid`` -- the geometric controller (5.4)-(5.7) with the thesis's gains (attitude integral
  gain 0.3), no compensation;
* ``gp_pid`` -- the same with the GP compensator (5.15)-(5.20)
  (:class:`omnispin.solvers.compensation.GPCompensator`, generated C, the filter of
  :func:`omnispin.toolbox.omav.mismatch_learning.filter_settings`);
* ``nominal`` -- the NMPC (:class:`omnispin.toolbox.omav.mpc.NMPCController`, generated C real-time
  iteration, nominal rigid-body model) at the loop's control rate;
* ``gp`` -- the NMPC with the GP mean in its prediction model (GP-NMPC), same settings.

Every controller feeds the same allocation (5.8); the NMPCs run at every control step
(``SimulationConfig.controller_rate_hz``, 250 Hz by default).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from omnispin.solvers.compensation import GPCompensator
from omnispin.solvers.omav_nmpc import NMPCSettings
from omnispin.symbolic.gp import GPModel
from omnispin.toolbox.omav.control import ControllerGains, GeometricController
from omnispin.toolbox.omav.mismatch_learning import filter_settings, learn_mismatch, training_data
from omnispin.toolbox.omav.mpc import NMPCController
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import load_plant
from omnispin.toolbox.omav.simulation import (
    SimulationConfig,
    SimulationLog,
    simulate,
    tracking_errors,
)
from omnispin.toolbox.omav.trajectories import excited, trajectory

__all__ = ["Figure8Flights", "figure8_comparison", "figure8_flights"]


def figure8_comparison(
    params: OmavParams | None = None,
    quick: bool = False,
    *,
    plant: str = "default",
    seed: int = 0,
    settings: NMPCSettings | None = None,
    config: SimulationConfig | None = None,
    duration_s: float | None = None,
    details: bool = False,
) -> dict[str, Any]:
    """Fly the figure-8 with the four controllers of the module docstring; compare.

    Parameters
    ----------
    params
        The vehicle (default: the reference Omav).
    quick
        Two training flights and 100 GP points with one likelihood restart instead of three
        flights, 200 points and three restarts; the flights are the same.
    plant
        The true plant (:func:`omnispin.toolbox.omav.plant.load_plant`).
    seed
        Seed of the training noise, the GP fit and (``seed + 200``) the figure-8 flights.
    settings
        NMPC settings of both NMPCs.
    config
        Simulation settings.
    duration_s
        Length of the figure-8 flights (default: the trajectory's, one period).
    details
        Add the key ``details``: per flight the position RMS [m], divergence, samples and
        saturated samples; the NMPC statuses, each NMPC's median solve time, the NMPC's horizon
        and rate, and the number of GP points.

    Returns
    -------
    dict
        ``solve_median_ms`` and ``solve_max_ms`` (every NMPC call of both NMPC flights, timed
        around the call of the compiled solver), the attitude RMS per body axis [deg] of each
        flight (``pid_attitude_rms_deg``, ``gp_pid_attitude_rms_deg``,
        ``nominal_attitude_rms_deg``, ``gp_attitude_rms_deg``); with ``details`` also
        ``details``.
    """
    return figure8_flights(params, quick, plant=plant, seed=seed, settings=settings,
                           config=config, duration_s=duration_s).summary(details)  # fmt: skip


@dataclass(frozen=True)
class Figure8Flights:
    """The four figure-8 flights of :func:`figure8_flights` and what flew them."""

    logs: dict[str, SimulationLog]  #: the flights, keys ``pid``, ``gp_pid``, ``nominal``, ``gp``
    nominal: NMPCController  #: the nominal NMPC, with its solve times and statuses
    learned: NMPCController  #: the GP-NMPC
    model: GPModel  #: the learned mismatch
    control_rate_hz: float  #: the loop's control rate

    def summary(self, details: bool = False) -> dict[str, Any]:
        """The result of :func:`figure8_comparison` (its Returns)."""
        out: dict[str, Any] = {}
        record: dict[str, Any] = {}
        for name, log in self.logs.items():
            errors = tracking_errors(log)
            out[f"{name}_attitude_rms_deg"] = errors["attitude_rms_deg"]
            record[name] = {"position_rms_m": errors["position_rms_m"],
                            "diverged": errors["diverged"], "samples": errors["samples"],
                            "saturated_samples": errors["saturated_samples"]}  # fmt: skip
        nominal, learned = self.nominal, self.learned
        times = np.array(nominal.solve_times + learned.solve_times)
        statuses = nominal.statuses + learned.statuses
        record["nmpc_status_counts"] = {s: statuses.count(s) for s in sorted(set(statuses))}
        record["gp_solve_median_ms"] = float(np.median(learned.solve_times) * 1e3)
        record["nominal_solve_median_ms"] = float(np.median(nominal.solve_times) * 1e3)
        record["nmpc"] = {"horizon_steps": nominal.settings.horizon_steps,
                          "step_s": nominal.settings.step_s,
                          "control_rate_hz": self.control_rate_hz}  # fmt: skip
        record["gp_points"] = int(self.model.n_points)
        result = {
            "solve_median_ms": float(np.median(times) * 1e3),
            "solve_max_ms": float(np.max(times) * 1e3),
            "nominal_attitude_rms_deg": out["nominal_attitude_rms_deg"],
            "gp_attitude_rms_deg": out["gp_attitude_rms_deg"],
            "pid_attitude_rms_deg": out["pid_attitude_rms_deg"],
            "gp_pid_attitude_rms_deg": out["gp_pid_attitude_rms_deg"],
        }
        if details:
            result["details"] = record
        return result


def figure8_flights(
    params: OmavParams | None = None,
    quick: bool = False,
    *,
    plant: str = "default",
    seed: int = 0,
    settings: NMPCSettings | None = None,
    config: SimulationConfig | None = None,
    duration_s: float | None = None,
) -> Figure8Flights:
    """Learn the mismatch and fly the four flights of :func:`figure8_comparison`.

    The arguments are those of :func:`figure8_comparison`; the flights are returned whole,
    for plotting (``omnispin study mpc``).
    """
    params = params if params is not None else OmavParams.reference()
    config = config if config is not None else SimulationConfig()
    true_plant = load_plant(plant, params, seed=0)
    seeds = (seed + 3, seed + 4) if quick else (seed + 3, seed + 4, seed + 5)
    data = training_data(params, excited(trajectory("tilt-sweep")), plant=true_plant,
                         seeds=seeds, config=config)  # fmt: skip
    model = learn_mismatch(data, n_points=100 if quick else 200, restarts=1 if quick else 3,
                           seed=seed)  # fmt: skip
    eight = trajectory("figure8")
    flight_config = config.replace(seed=seed + 200)
    nominal = NMPCController(params, eight, settings)
    learned = NMPCController(params, eight, settings, gp_model=model)
    runs = {
        "pid": {"controller": GeometricController(params, ControllerGains())},
        "gp_pid": {"controller": GeometricController(params, ControllerGains()),
                   "compensator": GPCompensator(model, filter_settings(model, data.wrench_cmd),
                                                backend="c")},
        "nominal": {"controller": nominal},
        "gp": {"controller": learned},
    }  # fmt: skip
    logs = {name: simulate(params, eight, plant=true_plant, config=flight_config,
                           duration_s=duration_s, **blocks)
            for name, blocks in runs.items()}  # fmt: skip
    return Figure8Flights(logs, nominal, learned, model, flight_config.controller_rate_hz)
