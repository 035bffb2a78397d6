"""Benchmark of the Omav allocations (medians of seconds per call, one run).

Measured in the same run, on the same random feasible wrench commands around hover:

* ``pinv_python_s`` -- :class:`omnispin.solvers.allocation.PinvAllocator` (NumPy, with ``h(u)``);
* ``pinv_c_s`` -- the pseudo-inverse allocation ``sat(n(W))`` of (5.8)
  (:func:`omnispin.solvers.allocation.pinv_allocation`) exported to C by CasADi, compiled with gcc
  ``-O2`` and loaded with ``casadi.external`` (the time includes CasADi's call overhead from
  Python);
* ``pinv_c_native_s`` -- the same generated C called from a compiled C loop, as a flight
  computer would call it (no Python in the loop), on the hover wrench nudged by 1e-12 N per
  call (the loop reads one wrench);
* ``qp_python_s`` -- :class:`omnispin.solvers.allocation.QPAllocator` (qpsolvers + OSQP,
  warm-started).
"""

from __future__ import annotations

import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np
from omnispin.solvers.allocation import PinvAllocator, QPAllocator, pinv_allocation
from omnispin.solvers.codegen import compile_c, generate_c
from omnispin.toolbox.omav.batch import CompiledLoop
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import DefaultMismatch
from omnispin.toolbox.omav.simulation import SimulationConfig, simulate
from omnispin.toolbox.omav.trajectories import (
    read_trajectory_file,
    trajectory,
    write_trajectory_file,
)

__all__ = ["bench_allocation", "bench_simulation", "compile_pinv"]


def _median_time(function: Callable[[np.ndarray], object], inputs: np.ndarray) -> float:
    samples = []
    for wrench in inputs:
        start = time.perf_counter()
        function(wrench)
        samples.append(time.perf_counter() - start)
    return float(np.median(samples))


def compile_pinv(directory: Path) -> ca.Function:
    """Generate C for the pseudo-inverse allocation, compile it with gcc and load it."""
    function = pinv_allocation()
    source = generate_c(function, directory)[0]
    library = compile_c([source])
    return ca.external(function.name(), str(library))


_NATIVE_DRIVER = r"""
#include <stdio.h>
#include <time.h>
#include "omav_pinv_allocation.h"
int main(int argc, char** argv) {
  casadi_real wrench[6], p[N_PARAMS], u[18];
  for (int i = 0; i < N_PARAMS; ++i) if (scanf("%lf", &p[i]) != 1) return 1;
  for (int i = 0; i < 6; ++i) if (scanf("%lf", &wrench[i]) != 1) return 1;
  const casadi_real* arg[OMAV_SZ_ARG]; casadi_real* res[OMAV_SZ_RES];
  casadi_int iw[OMAV_SZ_IW + 1]; casadi_real w[OMAV_SZ_W + 1];
  casadi_real status;
  arg[0] = wrench; arg[1] = p; res[0] = u; res[1] = &status;
  long n = N_CALLS;
  for (int rep = 0; rep < 7; ++rep) {
    struct timespec t0, t1; clock_gettime(CLOCK_MONOTONIC, &t0);
    for (long k = 0; k < n; ++k) { wrench[0] += 1e-12; omav_pinv_allocation(arg, res, iw, w, 0); }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double s = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
    printf("%.12e\n", s / n);
  }
  return 0;
}
"""


def _native_median(function: ca.Function, directory: Path, wrench: np.ndarray,
                   p_vec: np.ndarray, calls: int) -> float:
    """Median seconds per call of the generated C from a compiled C loop (7 batches)."""
    generate_c(function, directory)
    sizes = (function.sz_arg(), function.sz_res(), function.sz_iw(), function.sz_w())
    driver = directory / "driver.c"
    driver.write_text(
        f"#define N_PARAMS {p_vec.size}\n#define N_CALLS {calls}L\n"
        f"#define OMAV_SZ_ARG {sizes[0]}\n#define OMAV_SZ_RES {sizes[1]}\n"
        f"#define OMAV_SZ_IW {sizes[2]}\n#define OMAV_SZ_W {sizes[3]}\n" + _NATIVE_DRIVER
    )
    binary = compile_c(
        [driver, directory / "omav_pinv_allocation.c"], kind="executable",
        flags=("-O2", f"-I{directory}"),
    )
    stdin = " ".join(f"{v:.17g}" for v in [*p_vec, *wrench])
    out = subprocess.run([str(binary)], input=stdin, capture_output=True, text=True, check=True)
    return float(np.median([float(v) for v in out.stdout.split()[:7]]))


def bench_allocation(quick: bool = False) -> dict:
    """Median seconds per call of the pinv (Python and C) and QP allocations.

    Parameters
    ----------
    quick
        200 timed calls per method instead of 2000 (after a few warm-up calls).

    Returns
    -------
    dict
        ``pinv_python_s``, ``pinv_c_s``, ``pinv_c_native_s``, ``qp_python_s`` (medians [s]),
        ``repeats`` and ``max_pinv_c_difference`` (largest difference between the C and
        Python commands).
    """
    repeats = 200 if quick else 2000
    params = OmavParams.reference()
    rng = np.random.default_rng(0)
    hover = np.array([0.0, 0.0, params.mass * params.gravity, 0.0, 0.0, 0.0])
    scale = np.array([5.0, 5.0, 5.0, 0.5, 0.5, 0.5])
    inputs = hover + scale * rng.uniform(-1.0, 1.0, size=(repeats, 6))
    warmup = inputs[: min(5, repeats)]

    pinv = PinvAllocator(params)
    qp = QPAllocator(params)
    p_vec = params.vector()
    with tempfile.TemporaryDirectory() as tmp:
        compiled = compile_pinv(Path(tmp))

        def pinv_c(wrench: np.ndarray) -> object:
            return compiled(wrench, p_vec)[0]

        for function in (pinv, qp, pinv_c):
            for wrench in warmup:
                function(wrench)
        result = {
            "pinv_python_s": _median_time(pinv, inputs),
            "pinv_c_s": _median_time(pinv_c, inputs),
            "pinv_c_native_s": _native_median(
                pinv_allocation(), Path(tmp), hover, p_vec, 20_000 if quick else 200_000
            ),
            "qp_python_s": _median_time(qp, inputs),
        }
        difference = max(
            float(np.max(np.abs(np.asarray(pinv_c(w)).ravel() - pinv(w).u))) for w in inputs
        )
    result["repeats"] = repeats
    result["max_pinv_c_difference"] = difference
    return result


def bench_simulation(quick: bool = False) -> dict:
    """Simulated vehicle-seconds per wall-second: the Python loop against the compiled batch.

    Both fly the figure-8 at the 1 ms RK4 step with the default mismatched plant and the
    default blocks in the same run: the Python loop one vehicle (B = 1, median of repeats),
    the compiled batch B = 64 vehicles (64 plant draws and noise seeds; compilation outside
    the timing, median of repeats). ``max_state_difference`` is the largest difference
    between the Python loop's states and the batch's flight of the same seed and draw.
    ``sampled_trajectory`` flies the same batch along the figure-8 sampled at 50 Hz
    (:func:`~omnispin.toolbox.omav.trajectories.read_trajectory_file`): its rate, its ratio
    to the analytic figure-8's and its largest state difference from those flights.

    Parameters
    ----------
    quick
        Fly 2 s of the figure-8 instead of the whole 12 s.
    """
    params = OmavParams.reference()
    figure8 = trajectory("figure8")
    duration = 2.0 if quick else figure8.duration_s
    batch = 64
    config = SimulationConfig(dt_s=0.001)
    python_times, log = [], None
    for _ in range(3 if quick else 2):
        start = time.perf_counter()
        log = simulate(params, figure8, plant="default", config=config, duration_s=duration)
        python_times.append(time.perf_counter() - start)
    plants = [DefaultMismatch(params, seed=s) for s in range(batch)]
    build = time.perf_counter()
    loop = CompiledLoop(params, figure8, plant=plants, config=config)
    loop.compile()
    build_s = time.perf_counter() - build
    batch_times, result = [], None
    for _ in range(5):
        start = time.perf_counter()
        result = loop.run(list(range(batch)), duration_s=duration)
        batch_times.append(time.perf_counter() - start)
    python_s, batch_s = float(np.median(python_times)), float(np.median(batch_times))
    python_rate = duration / python_s
    batch_rate = batch * duration / batch_s
    sampled = _sampled_batch(params, plants, config, duration, batch, result.state)
    return {
        "benchmark": "omav-sim",
        "trajectory": "figure8",
        "plant": "default",
        "dt_s": config.dt_s,
        "duration_s": duration,
        "python_vehicle_s_per_s": python_rate,
        "batched_vehicle_s_per_s": batch_rate,
        "ratio": batch_rate / python_rate,
        "batch": batch,
        "max_state_difference": float(np.max(np.abs(result.state[0] - log.state))),
        "python_median_s": python_s,
        "batch_median_s": batch_s,
        "build_and_compile_s": build_s,
        "target_ratio": 200.0,
        "sampled_trajectory": {**sampled, "ratio_to_analytic": sampled["batched_vehicle_s_per_s"]
                               / batch_rate},  # fmt: skip
    }


#: Sample rate of the figure-8 written to a file for the sampled-trajectory batch [Hz].
SAMPLED_RATE_HZ = 50.0


def _sampled_batch(params: OmavParams, plants: list, config: SimulationConfig, duration: float,
                   batch: int, analytic_states: np.ndarray) -> dict:
    """The same batch along the figure-8 sampled at 50 Hz and read back from its file.

    The sampled trajectory's B-splines make the step call Functions, which the compiled batch
    runs as CasADi's generated C instead of its lane-parallel translation.
    """
    with tempfile.TemporaryDirectory() as tmp:
        path = write_trajectory_file(Path(tmp) / "figure8.csv", trajectory("figure8"),
                                     SAMPLED_RATE_HZ)  # fmt: skip
        sampled = read_trajectory_file(path)
    loop = CompiledLoop(params, sampled, plant=plants, config=config)
    loop.compile()
    times, result = [], None
    for _ in range(5):
        start = time.perf_counter()
        result = loop.run(list(range(batch)), duration_s=duration)
        times.append(time.perf_counter() - start)
    median = float(np.median(times))
    return {"rate_hz": SAMPLED_RATE_HZ, "batched_vehicle_s_per_s": batch * duration / median,
            "batch_median_s": median,
            "max_state_difference": float(np.max(np.abs(result.state - analytic_states)))}
