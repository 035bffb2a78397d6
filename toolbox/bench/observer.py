"""Benchmark of the Omav's wrench observer: its generated C against its CasADi block, per call.

The inputs are what the observer was given in one flight (the figure-8 on the default
mismatched plant with an 8 N gust, the observer's C in the loop; ``--quick``: its first 3 s):
the desired wrench and the estimate of every control period. Measured in the same run, on
those inputs, from the filter's start:

* ``c_median_us``, ``c_max_us`` -- ``omnispin_observer_step``, timed inside C
  (:meth:`omnispin.solvers.omav_observer_codegen.CompiledWrenchObserver.time_sequence`),
  the code a flight computer runs;
* ``casadi_median_us`` -- the same filter as the CasADi block the loop flies, called from
  Python (:class:`omnispin.toolbox.loop.BlockRunner`), the baseline;
* ``ratio`` -- ``casadi_median_us / c_median_us``;

for the observer without a model and with a GP of the three torques (the model of
``omnispin omav learn``'s defaults: two excited tilt-sweep flights, 200 k-medoid points; 60
with ``--quick``), its predictive variance exact and local (8 points). ``max_difference`` is
the largest difference between the C's and the block's wrench over the calls.
"""

from __future__ import annotations

import time

import numpy as np
from omnispin.toolbox.loop import BlockRunner
from omnispin.toolbox.omav.mismatch_learning import learn_mismatch, training_data
from omnispin.toolbox.omav.observer import ObserverSettings, WrenchObserver, wind_gust
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.simulation import SimulationConfig, simulate
from omnispin.toolbox.omav.trajectories import excited, trajectory

__all__ = ["bench_observer"]


def _casadi_times(observer: WrenchObserver, wrenches: np.ndarray,
                  estimates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    runner = BlockRunner(observer.casadi_block())
    seconds, out = np.zeros(wrenches.shape[0]), np.zeros_like(wrenches)
    for k, (w, e) in enumerate(zip(wrenches, estimates, strict=True)):
        start = time.perf_counter()
        (out[k],) = runner(w, e, 0.0)
        seconds[k] = time.perf_counter() - start
    return seconds, out


def bench_observer(quick: bool = False) -> dict:
    """Time the observer's C and its CasADi block on a flight's inputs; see the module."""
    params = OmavParams.reference()
    config = SimulationConfig()
    duration = 3.0 if quick else None
    start = time.perf_counter()
    data = training_data(params, excited(trajectory("tilt-sweep")), plant="default",
                         seeds=(0, 1), config=config)  # fmt: skip
    model = learn_mismatch(data, n_points=60 if quick else 200, restarts=1, seed=0)
    fit_s = time.perf_counter() - start
    flown = WrenchObserver(params, config.dt_control, backend="c")
    log = simulate(params, trajectory("figure8"), plant="default", config=config,
                   duration_s=duration, compensator=flown,
                   disturbance=wind_gust([8.0, 0.0, 0.0], start_s=1.0, duration_s=2.0))
    wrenches, estimates = log.wrench_des, log.estimate
    cases = {"no_model": dict(model=None),
             "gp_exact": dict(model=model, settings=ObserverSettings(variance="exact")),
             "gp_local": dict(model=model, settings=ObserverSettings(variance="local"))}
    results = {}
    for name, options in cases.items():
        observer = WrenchObserver(params, config.dt_control, **options)
        compiled = observer.compiled()
        compiled.reset()
        c_seconds, c_out, status = compiled.time_sequence(wrenches, estimates)
        casadi_seconds, casadi_out = _casadi_times(observer, wrenches, estimates)
        c_median, casadi_median = np.median(c_seconds) * 1e6, np.median(casadi_seconds) * 1e6
        results[name] = {
            "c_median_us": float(c_median), "c_max_us": float(np.max(c_seconds) * 1e6),
            "casadi_median_us": float(casadi_median), "ratio": float(casadi_median / c_median),
            "c_status_ok": int(np.sum(status == 0)),
            "max_difference": float(np.max(np.abs(c_out - casadi_out))),
        }  # fmt: skip
    return {
        "benchmark": "observer",
        "calls": int(wrenches.shape[0]),
        "trajectory": "figure8",
        "plant": "default",
        "gp_points": model.n_points,
        "gp_outputs": list(model.output_names),
        "model_fit_s": fit_s,
        **results,
    }
