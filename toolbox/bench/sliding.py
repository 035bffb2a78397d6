"""Benchmark of aerial sliding (thesis Part C): training time and simulation throughput.

* ``teacher_search_s`` -- wall time of :func:`omnispin.toolbox.sliding.learning.search_teacher`
  on the flat heterogeneous surfaces (CMA-ES over the teacher's gain schedule, the settings of
  the study's full mode, or of its quick mode with ``--quick``);
* ``teacher_to_student_s`` -- wall time of :func:`omnispin.toolbox.sliding.learning.train_student`
  from that teacher on the flat heterogeneous surfaces (the teacher's round and the DAgger
  rounds of 100 instances, 18 s each, with the L-BFGS fits; the study's settings,
  ``STUDENT_TRAINING``), against the issue's target of 10 minutes; ``training_total_s`` is the
  sum of the two;
* ``instance_seconds_per_second`` -- simulated instance-seconds per wall-second of the batched
  compiled environment (100 instances, constant gains, median of three 5 s batches);
* ``student_gradient`` -- the student's loss (7.13) and its gradient on 6e4 samples by the
  NumPy backpropagation the training uses
  (:func:`omnispin.toolbox.sliding.learning.loss_and_gradient`) against CasADi's reverse mode
  through :func:`omnispin.symbolic.policy.network_batch` (its virtual machine), medians of
  three evaluations each: the measurement behind writing the backpropagation by hand.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
from omnispin.symbolic.contact import flat_map
from omnispin.symbolic.policy import HIDDEN, network_batch
from omnispin.toolbox.sliding.controllers import ConstantGains
from omnispin.toolbox.sliding.learning import (
    STUDENT_TRAINING,
    TEACHER_SEARCH,
    initial_weights,
    loss_and_gradient,
    search_teacher,
    train_student,
)
from omnispin.toolbox.sliding.params import SlidingParams
from omnispin.toolbox.sliding.simulation import SlidingBatch, randomised_env

__all__ = ["TRAINING_TARGET_S", "bench_sliding", "bench_student_gradient"]

TRAINING_TARGET_S = 600.0


def bench_student_gradient(n_samples: int = 60_000, repeats: int = 3) -> dict:
    """Time the loss (7.13) and its gradient: NumPy backpropagation against CasADi AD.

    Parameters
    ----------
    n_samples
        Training samples (the study's data sets hold 1e4 to 1e5).
    repeats
        Evaluations per implementation; the medians are reported.

    Returns
    -------
    dict
        ``samples``, ``numpy_median_s``, ``casadi_median_s``, ``ratio`` (CasADi over NumPy)
        and ``gradient_max_difference`` between the two.
    """
    rng = np.random.default_rng(0)
    sizes = (6, *HIDDEN, 2)
    theta = initial_weights(sizes, rng)
    zn = rng.standard_normal((sizes[0], n_samples))
    target = rng.uniform(size=(sizes[-1], n_samples))
    batch = network_batch(n_samples)
    t = ca.MX.sym("theta", theta.size)
    loss = ca.sumsqr(batch(ca.DM(zn), t) - ca.DM(target)) / n_samples
    casadi_loss = ca.Function("student_loss", [t], [loss, ca.gradient(loss, t)])

    def timed(evaluate):
        times, out = [], None
        for _ in range(repeats):
            start = time.perf_counter()
            out = evaluate()
            times.append(time.perf_counter() - start)
        return float(np.median(times)), out

    numpy_s, (_, grad_np) = timed(lambda: loss_and_gradient(theta, zn, target, sizes))
    casadi_s, (_, grad_ca) = timed(lambda: casadi_loss(theta))
    return {
        "samples": n_samples,
        "numpy_median_s": numpy_s,
        "casadi_median_s": casadi_s,
        "ratio": casadi_s / numpy_s,
        "gradient_max_difference": float(np.max(np.abs(np.asarray(grad_ca).ravel() - grad_np))),
    }


def bench_sliding(quick: bool = False) -> dict:
    """Measure the training time and the batched environment's throughput."""
    params = SlidingParams.reference()
    n = 100
    batch = SlidingBatch(params, n)  # compiles (cached) before timing
    rng = np.random.default_rng(0)
    envs = np.column_stack([randomised_env(params, rng) for _ in range(n)])
    maps = np.column_stack([flat_map(mu) for mu in np.linspace(0.05, 0.9, n)])
    block = ConstantGains(params, 10.0, 50.0)
    steps = int(round(5.0 / params.control_period))
    rates = []
    for rep in range(3):
        start = time.perf_counter()
        batch.rollout(envs, maps, np.arange(n) + rep, steps, block)
        rates.append(n * steps * params.control_period / (time.perf_counter() - start))
    mode = "quick" if quick else "full"
    found = search_teacher(params, "flat", seed=0, progress=True, **TEACHER_SEARCH[mode])
    training = STUDENT_TRAINING[mode] | {"n": n}
    iterations = training["iterations"]
    result = train_student(params, "flat", seed=0, teacher=found.teacher, progress=True,
                           **training)
    return {
        "teacher_search_s": found.seconds,
        "teacher_search_evaluations": found.evaluations,
        "teacher_to_student_s": result.seconds,
        "teacher_to_student_rollout_s": result.rollout_seconds,
        "teacher_to_student_fit_s": result.fit_seconds,
        "training_total_s": found.seconds + result.seconds,
        "dagger_iterations": iterations,
        "instances": n,
        "samples": result.samples[-1],
        "training_target_s": TRAINING_TARGET_S,
        "training_within_target": result.seconds <= TRAINING_TARGET_S,
        "training_total_within_target": found.seconds + result.seconds <= TRAINING_TARGET_S,
        "instance_seconds_per_second": float(np.median(rates)),
        "instance_seconds_per_second_runs": rates,
        "student_gradient": bench_student_gradient(),
        "quick": quick,
    }
