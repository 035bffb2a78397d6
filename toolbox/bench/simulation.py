"""Benchmark of the batched nonlinear Monte Carlo (section 5.2) against ``solve_ivp``."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from omnispin.symbolic.monospinner import inertial_dynamics
from omnispin.symbolic.monospinner_loop import NOISE_BLOCKS
from omnispin.toolbox.monospinner.blocks import controller_parameters, kalman_parameters
from omnispin.toolbox.monospinner.closed_loop import SimulationConfig, compiled_loop
from omnispin.toolbox.monospinner.control import N_STATES, design_controller
from omnispin.toolbox.monospinner.frames import hover_state
from omnispin.toolbox.monospinner.noise import mocap_divider
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.monospinner.robustness import monte_carlo, monte_carlo_many
from scipy.integrate import solve_ivp

__all__ = ["TARGET_RATIO", "TARGET_S", "bench_monte_carlo"]

#: Issue target: 100 designs x 200 vehicles x 10 s.
TARGET_S = 120.0
#: Issue target of the speed-up over the per-vehicle ``solve_ivp`` baseline.
TARGET_RATIO = 50.0


def _baseline(design, params: MonospinnerParams, duration: float, n_vehicles: int) -> float:
    """Seconds per vehicle-second of a straightforward per-vehicle ``solve_ivp`` closed loop.

    The same discrete controller and filter (4.44)-(4.50) run at the control rate (the step
    Function evaluated by CasADi's virtual machine); between control steps the plant
    (4.1)-(4.8), (4.42) is integrated by ``solve_ivp`` (RK45) with the command held. Noise is
    drawn with NumPy.
    """
    f = inertial_dynamics(params.drag_law)
    loop = compiled_loop(params.drag_law, mocap_divider("hold", design.noise.rate_ratio))
    layout, record = loop.step.state, loop.step.record
    step = loop.step.function
    config = SimulationConfig(duration_s=duration)
    p = params.vector()
    flight = loop.flight_parameters(
        design, p[None, :], kalman_parameters(design), controller_parameters(design), config
    )[0]
    state0 = loop.initial_state(hover_state(design), np.zeros(N_STATES), np.zeros(1), 1)[0]
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for _ in range(n_vehicles):
        state = state0.copy()
        for _ in range(config.ticks(design.dt)):
            w = rng.standard_normal(NOISE_BLOCKS.size)
            nxt, y, _ = (np.asarray(a).ravel() for a in step(state, flight, w, 0.0))
            f_com = float(y[record["f_com"]][0])
            plant = solve_ivp(
                lambda t, x, u=f_com: np.asarray(f(x, u, p)).ravel(),
                (0.0, design.dt), state[layout["plant"]], rtol=1e-6, atol=1e-9,
            ).y[:, -1]  # fmt: skip
            state = nxt
            state[layout["plant"]] = plant
    return (time.perf_counter() - start) / (n_vehicles * duration)


def bench_monte_carlo(quick: bool = False) -> dict[str, Any]:
    """Median wall time of the Monte Carlo of many designs, and the ratio to ``solve_ivp``.

    Full: 100 designs x 200 vehicles x 10 s (the reference design repeated with different
    seeds: every design costs the same), 3 repeats. Quick: 5 designs x 200 vehicles x 2 s.
    The ``solve_ivp`` baseline runs a few vehicles for 0.2 s and is extrapolated per
    vehicle-second.
    """
    params = MonospinnerParams.reference()
    design = design_controller(params)
    n_designs, n_vehicles, duration, repeats = (5, 200, 2.0, 3) if quick else (100, 200, 10.0, 3)
    monte_carlo(design, params, 8, duration=0.1)  # compile the kernel outside the timing
    times = []
    for r in range(repeats):
        start = time.perf_counter()
        monte_carlo_many(
            [design] * n_designs, [params] * n_designs, n_vehicles, duration=duration,
            seeds=[1000 * r + k for k in range(n_designs)], progress=not quick,
        )
        times.append(time.perf_counter() - start)
    median = float(np.median(times))
    vehicle_seconds = n_designs * n_vehicles * duration
    baseline = _baseline(design, params, 0.2, 2 if quick else 3)
    per_vehicle_second = median / vehicle_seconds
    return {
        "benchmark": "monte-carlo",
        "designs": n_designs,
        "vehicles_per_design": n_vehicles,
        "duration_s": duration,
        "median_s": median,
        "times_s": times,
        "target_s": TARGET_S if not quick else None,
        "ns_per_vehicle_step": per_vehicle_second * design.dt * 1e9,
        "baseline_s_per_vehicle_second": baseline,
        "baseline_extrapolated_s": baseline * vehicle_seconds,
        "ratio_vs_solve_ivp": baseline / per_vehicle_second,
        "target_ratio": TARGET_RATIO,
    }
