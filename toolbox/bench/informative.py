"""Benchmark of the informative search: scoring 20 candidates (thesis (6.17)), by stage.

One search on the attitude figure-8 with a prior model of 20 points from one flight, as
``omnispin study omav-informative`` runs it: 20 candidates and 4 task runs simulated with
sampled residuals in one compiled batch, the neighbourhood (6.13) with 1000 Monte Carlo
points, each candidate's flight subsampled to 50 points (k-medoids) and the posterior variance
updated by the rank-k update for the cost (6.14). Reported (medians over the repetitions):

* ``score_20_candidates_s`` -- the whole search, against the target ``target_s`` (60 s);
* ``stages_s`` -- ``simulation``, ``neighbourhood``, ``subsampling``, ``posterior_update``;
* ``full_refactorisation_s`` -- the baseline of the posterior update: conditioning from
  scratch (a new Cholesky factorisation of the ``N + k`` points and solves at the points) for
  the same 20 candidates, measured in the same run; ``update_speedup`` its ratio; the
  ``..._200_points`` keys the same for a prior model of 200 points (after more rounds of the
  outer loop);
* ``compile_s`` -- building and compiling the kernel (once per machine: it is cached).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from omnispin.solvers.compensation import CompensatorSettings
from omnispin.solvers.informative import VarianceUpdate, condition
from omnispin.symbolic.gp import GPModel
from omnispin.toolbox.learning.informative import (
    ActiveLearner,
    InformativeLoop,
    InformativeSettings,
    attitude_figure8,
    search_informative,
    task_theta,
)
from omnispin.toolbox.learning.subsampling import subsample_kmedoids
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import DefaultMismatch
from threadpoolctl import threadpool_limits

__all__ = ["TARGET_S", "bench_informative"]

TARGET_S = 60.0


def _refactorised_variance(model: GPModel, X_new: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The baseline: the posterior variance at ``points`` from a new factorisation."""
    X = np.vstack([model.X, X_new])
    full = GPModel.from_data(
        X, np.zeros((X.shape[0], model.n_outputs)), output_index=model.output_index,
        lengthscale=model.lengthscale, signal_variance=model.signal_variance,
        noise_variance=model.noise_variance, mean=model.mean,
    )  # fmt: skip
    return full.predict(points)[1] - model.noise_variance


def bench_informative(quick: bool = False) -> dict[str, Any]:
    """Time the scoring of 20 candidates (simulation, posterior update, cost) by stage."""
    params = OmavParams.reference()
    start = time.perf_counter()
    loop = InformativeLoop(params, attitude_figure8(26.0), capacity=100, n_features=128,
                           settings=CompensatorSettings(max_iterations=1))  # fmt: skip
    loop.compile()
    compile_s = time.perf_counter() - start
    learner = ActiveLearner(loop, DefaultMismatch(params, seed=0), restarts=1, seed=0)
    learner.add(learner.collect([task_theta()], model=None), [20])
    settings = InformativeSettings(n_candidates=20)
    totals, stages, baselines, updates, baselines_200, updates_200 = [], [], [], [], [], []
    for repetition in range(1 if quick else 3):
        t0 = time.perf_counter()
        result = search_informative(loop, learner.model, settings=settings, seed=repetition)
        totals.append(time.perf_counter() - t0)
        stages.append(result.timing_s)
        points, _ = result.neighbourhood.sample(settings.neighbourhood_points, seed=0)
        chosen = [
            result.candidate_inputs[c, 0][subsample_kmedoids(
                result.candidate_inputs[c, 0], settings.score_points,
                max_candidates=settings.kmedoids_candidates)]
            for c in range(result.thetas.shape[0])
        ]  # fmt: skip
        with threadpool_limits(1):
            t0 = time.perf_counter()
            update = VarianceUpdate(learner.model, points)
            fast = [update.variance_after(x) for x in chosen]
            updates.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            slow = [_refactorised_variance(learner.model, x, points) for x in chosen]
            baselines.append(time.perf_counter() - t0)
            difference = max(float(np.max(np.abs(a - b))) for a, b in zip(fast, slow,
                                                                          strict=True))
            # the same after more rounds of the outer loop: a model of 200 points
            extra = np.vstack(chosen)[: 200 - learner.model.n_points]
            grown = condition(learner.model, extra, np.zeros((extra.shape[0], 3)))
            t0 = time.perf_counter()
            update = VarianceUpdate(grown, points)
            _ = [update.variance_after(x) for x in chosen]
            updates_200.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            _ = [_refactorised_variance(grown, x, points) for x in chosen]
            baselines_200.append(time.perf_counter() - t0)
    median_stages = {k: float(np.median([s[k] for s in stages])) for k in stages[0]}
    return {
        "score_20_candidates_s": float(np.median(totals)),
        "target_s": TARGET_S,
        "meets_target": bool(np.median(totals) <= TARGET_S),
        "stages_s": median_stages,
        "rank_update_s": float(np.median(updates)),
        "full_refactorisation_s": float(np.median(baselines)),
        "update_speedup": float(np.median(baselines) / np.median(updates)),
        "max_update_difference": difference,
        "rank_update_200_points_s": float(np.median(updates_200)),
        "full_refactorisation_200_points_s": float(np.median(baselines_200)),
        "update_speedup_200_points": float(np.median(baselines_200) / np.median(updates_200)),
        "prior_points": learner.model.n_points,
        "neighbourhood_points": settings.neighbourhood_points,
        "score_points": settings.score_points,
        "kernel_instructions": loop.instructions,
        "compile_s": compile_s,
        "repetitions": len(totals),
    }
