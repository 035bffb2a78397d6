"""Student-teacher learning of the gain-adaptation policy (thesis Part C section 3.5, (7.13)).

0. Find the teacher: :func:`search_teacher` fits the parameters of a gain schedule on the
   privileged information (:class:`~omnispin.toolbox.sliding.controllers.ScheduledTeacher`)
   to the reward (7.12) on the training surfaces by CMA-ES (the ``cma`` package), the whole
   population of candidate teachers rolled out in one batch of the compiled simulator. The
   handcrafted teacher of section 3.5 is its starting point.
1. Roll out the batched simulation with the teacher (privileged information):
   approach, contact, slide (section 4.1), on randomised training surfaces and vehicles.
2. Fit the student ``pi(z)`` to the teacher's actions by (7.13),
   ``min ||pi_t(z_gt) - pi(z)||^2``.
3. DAgger: roll out the *student*, label every visited state with the teacher's action,
   aggregate with the earlier data and fit again.

**Optimiser.** Full-batch L-BFGS (SciPy's ``L-BFGS-B``) on the mean squared error: the data
set is small (1e5 samples, 2402 weights), so a quasi-Newton method on the whole set converges
in a few hundred iterations without a learning rate to tune, deterministically: the fit runs
on one BLAS thread, because a threaded BLAS sums its products in an order set by the number of
threads, and over hundreds of iterations that difference changes the student (and the study's
numbers) from one machine setting to another. The loss and
its gradient are evaluated by NumPy matrix products (BLAS): CasADi's reverse mode through the
same network's dense matrix products (:func:`omnispin.symbolic.policy.network_batch`, its
virtual machine) took 0.98 s per loss-and-gradient on 6e4 samples here against 0.100 s by
NumPy, 9.8 times longer (key ``student_gradient`` of ``omnispin bench sliding``), and
L-BFGS evaluates it hundreds of times per round. The network stays
one definition: the
NumPy evaluation is checked against the CasADi Function and its gradient against CasADi's
reverse-mode AD in ``tests/test_sliding.py``; the deployed and exported policy is the CasADi
Function (:meth:`omnispin.toolbox.sliding.controllers.StudentPolicy.casadi`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cma
import numpy as np
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.policy import HIDDEN, LEAKY_SLOPE, n_weights
from omnispin.toolbox.sliding import surfaces
from omnispin.toolbox.sliding.controllers import (
    HandcraftedTeacher,
    ScheduledTeacher,
    StudentPolicy,
    unit_schedule,
    unpack,
)
from omnispin.toolbox.sliding.params import SlidingParams
from omnispin.toolbox.sliding.simulation import (
    N_OBS,
    SlidingBatch,
    Trajectory,
    randomised_env,
)
from scipy.optimize import minimize
from scipy.special import expit
from threadpoolctl import threadpool_limits
from tqdm import tqdm

__all__ = [
    "HANDCRAFTED_SCHEDULE",
    "KINDS",
    "STUDENT_TRAINING",
    "TEACHER_SEARCH",
    "UNSTABLE_REWARD",
    "TeacherSearch",
    "TrainingResult",
    "initial_weights",
    "loss_and_gradient",
    "scenarios",
    "search_teacher",
    "train_policy",
    "train_student",
]

#: Kinds of training environment: one policy per kind, as in the thesis (section 4.1).
KINDS = ("flat", "step", "rock")


def scenarios(
    params: SlidingParams, kind: str, n: int, rng: np.random.Generator, iteration: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Randomised training instances: ENV vectors and maps (``N`` x n each).

    ``kind`` is ``"flat"`` (friction patches of :data:`surfaces.FLAT_TRAINING_MU`),
    ``"step"`` (iteration 0 flat, 1 with 1 cm steps, later 2 cm: the thesis's curriculum) or
    ``"rock"`` (procedural terrain, friction from :data:`surfaces.ROCK_TRAINING_MU`).
    Trajectories slide up or down from ``z = 1`` (up) or ``z = 4`` (down) at a random lateral
    offset.

    Examples
    --------
    Four flat-wall instances: each slides up from 1 m or down from 4 m, within 0.3 m of the
    wall's centre line; the step curriculum starts on the same flat walls:

    >>> import numpy as np
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> from omnispin.toolbox.sliding.simulation import ENV
    >>> sliding = SlidingParams.reference()
    >>> envs, maps = scenarios(sliding, "flat", 4, np.random.default_rng(0))
    >>> envs.shape == (len(ENV), 4), maps.shape[1]
    (True, 4)
    >>> task = dict(zip(ENV, envs))
    >>> task["direction"].tolist(), task["tip_z0"].tolist()
    ([1.0, -1.0, -1.0, 1.0], [1.0, 4.0, 4.0, 1.0])
    >>> bool(np.all(np.abs(task["tip_y0"]) <= 0.3))
    True
    >>> step0 = scenarios(sliding, "step", 4, np.random.default_rng(0), iteration=0)
    >>> bool(np.array_equal(step0[0], envs)), bool(np.array_equal(step0[1], maps))
    (True, True)
    >>> scenarios(sliding, "ice", 1, np.random.default_rng(0))
    Traceback (most recent call last):
    ...
    ValueError: unknown training kind 'ice' (known: flat, step, rock)
    """
    envs, maps = [], []
    for _ in range(n):
        direction = float(rng.choice([-1.0, 1.0]))
        z0 = 1.0 if direction > 0 else 4.0
        trajectory = Trajectory(float(rng.uniform(-0.3, 0.3)), z0, direction)
        envs.append(randomised_env(params, rng, trajectory))
        if kind == "flat" or (kind == "step" and iteration == 0):
            maps.append(surfaces.flat_training(rng, z0 + 0.3 * direction, direction))
        elif kind == "step":
            step = 0.01 if iteration == 1 else 0.02
            maps.append(surfaces.step_training(rng, z0 + 0.3 * direction, step, direction))
        elif kind == "rock":
            maps.append(surfaces.rock_training(rng, z0, direction))
        else:
            raise ValueError(f"unknown training kind {kind!r} (known: {', '.join(KINDS)})")
    return np.column_stack(envs), np.column_stack(maps)


#: The handcrafted teacher's rules written as a schedule (the search's starting point):
#: softer in translation and stiffer in pitch with more friction, softest translation and
#: stiffest pitch at an edge, compliant pitch for a second after the tip leaves the surface.
HANDCRAFTED_SCHEDULE: dict[str, float] = {
    "t_contact": 0.225, "t_mu": -1.5, "a_contact": 0.75, "a_mu": 1.6, "t_edge": 0.0,
    "a_edge": 1.0, "release_time": 1.0, "t_release": 0.5, "a_release": 0.1, "t_free": 0.5,
    "a_free": 0.5,
}  # fmt: skip
#: Settings of :func:`search_teacher` in the study's quick and full modes (and the bench).
TEACHER_SEARCH: dict[str, dict[str, float | int | None]] = {
    "quick": {"popsize": 8, "scenarios_per_candidate": 8, "generations": 12, "duration": 10.0},
    "full": {"popsize": 12, "scenarios_per_candidate": 10, "generations": 25, "duration": None},
}
#: Settings of :func:`train_student` in the study's quick and full modes (and the bench).
STUDENT_TRAINING: dict[str, dict[str, int]] = {
    "quick": {"n": 64, "iterations": 2, "maxiter": 200, "subsample": 10},
    "full": {"n": 100, "iterations": 3, "maxiter": 200, "subsample": 20},
}
#: Reward per step charged to a rollout that became unstable (far below any stable one).
UNSTABLE_REWARD = -100.0


@dataclass
class TeacherSearch:
    """A teacher found by :func:`search_teacher` and the record of the search.

    Examples
    --------
    :func:`search_teacher` fills it (it rolls out the compiled simulator, so it is not run
    here). The record of the starting schedule, before any search: in contact at
    ``mu = MU_PIVOT`` the teacher commands ``(t_contact, a_contact)``:

    >>> import numpy as np
    >>> from omnispin.toolbox.sliding.controllers import ScheduledTeacher
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> from omnispin.toolbox.sliding.simulation import PRIVILEGED
    >>> teacher = ScheduledTeacher(SlidingParams.reference(), list(HANDCRAFTED_SCHEDULE.values()))
    >>> found = TeacherSearch(teacher=teacher, schedule=teacher.as_dict())
    >>> found.schedule == HANDCRAFTED_SCHEDULE, found.rewards, found.evaluations
    (True, [], 0)
    >>> priv = np.zeros((len(PRIVILEGED), 1))
    >>> priv[[PRIVILEGED.index(k) for k in ("mu", "n_x", "normal_force")], 0] = [0.35, -1.0, 2.0]
    >>> found.teacher(np.zeros((6, 1)), priv).round(3).tolist()
    [[0.225], [0.75]]
    """

    teacher: ScheduledTeacher
    schedule: dict[str, float]  #: the best parameters (layout SCHEDULE)
    rewards: list[float] = field(default_factory=list)  #: best mean reward per generation
    initial_reward: float = 0.0  #: mean reward of the starting schedule (final instances)
    final_reward: float = 0.0  #: mean reward of the chosen schedule (the same instances)
    evaluations: int = 0  #: candidate teachers rolled out
    seconds: float = 0.0


def _mean_reward(rollout, start: int = 0) -> np.ndarray:
    """Mean reward (7.12) per instance from step ``start`` on (unstable: a fixed penalty).

    An instance that became unstable gets :data:`UNSTABLE_REWARD`.
    """
    reward = rollout.series("reward")[start:]
    finite = np.all(np.isfinite(reward), axis=0)
    mean = np.where(finite, np.mean(np.where(np.isfinite(reward), reward, 0.0), axis=0),
                    UNSTABLE_REWARD)
    return np.where(rollout.alive, mean, UNSTABLE_REWARD)


def search_teacher(
    params: SlidingParams,
    kind: str = "flat",
    popsize: int = 10,
    scenarios_per_candidate: int = 8,
    generations: int = 15,
    duration: float | None = None,
    seed: int = 0,
    start: dict[str, float] | None = None,
    sigma: float = 0.2,
    progress: bool = False,
) -> TeacherSearch:
    """Fit a :class:`ScheduledTeacher` to the reward (7.12) by CMA-ES on training surfaces.

    Each generation draws ``scenarios_per_candidate`` randomised training instances of
    ``kind`` (:func:`scenarios`; for ``"step"`` half with 1 cm and half with 2 cm steps) and
    rolls out every candidate of the population on the same instances (common random numbers)
    in one batch of ``popsize * scenarios_per_candidate`` instances. A candidate's fitness is
    its mean reward per step over the instances from the end of the approach on (before, the
    distance term of (7.12) measures the approach reference), an unstable rollout counting
    :data:`UNSTABLE_REWARD` per step. CMA-ES (``cma``, a maintained implementation) searches the
    unit box of the schedule's parameter ranges
    (:data:`~omnispin.toolbox.sliding.controllers.SCHEDULE`), starting from ``start`` (default
    :data:`HANDCRAFTED_SCHEDULE`). The result is the best mean of the final search
    distribution or the best candidate seen, whichever does better on a fresh set of instances
    (where the starting schedule is evaluated too, for comparison).

    Why a policy search over eleven parameters, not PPO over a network: the teacher may use
    privileged information, so a small schedule holds what it needs (friction, local normal,
    contact state); CMA-ES needs only rollouts of the batched simulator on the CPU, no
    gradient of the closed loop and no value function.

    Parameters
    ----------
    params
        Sliding parameters.
    kind
        Training environment (:data:`KINDS`).
    popsize
        CMA-ES population per generation.
    scenarios_per_candidate
        Randomised instances each candidate is rolled out on per generation.
    generations
        CMA-ES generations.
    duration
        Rollout length [s]; default approach + settle + slide of ``params``. The fitness is
        taken after the approach, so a rollout must last longer than ``approach_time``.
    seed
        Seed of the scenarios, the noise and CMA-ES.
    start
        Starting schedule (default :data:`HANDCRAFTED_SCHEDULE`), layout
        :data:`~omnispin.toolbox.sliding.controllers.SCHEDULE`.
    sigma
        Initial CMA-ES step size in the unit box.
    progress
        Show a progress bar over the generations.

    Returns
    -------
    TeacherSearch
        The teacher (the stiffness schedule of (7.6)), its parameters and the rewards (7.12)
        of the search, of the starting and of the chosen schedule.

    Raises
    ------
    ParameterError
        If ``duration`` does not last past the approach.
    """
    start_time = time.perf_counter()
    rng = np.random.default_rng(seed)
    duration = duration or (params.approach_time + params.settle_time + params.slide_time)
    steps = int(round(duration / params.control_period))
    n_s = scenarios_per_candidate
    n = popsize * n_s
    # the task's reward: from the end of the approach, when the reference tip is behind the
    # surface (before, the distance term d of (7.12) measures the approach, not the teacher)
    first = int(round(params.approach_time / params.control_period))
    if steps <= first:
        raise ParameterError("duration", f"must be longer than the approach, "
                             f"{params.approach_time:g} s (got {duration:g} s)")  # fmt: skip
    batch = SlidingBatch(params, n)
    x0 = np.clip(unit_schedule(np.array(list((start or HANDCRAFTED_SCHEDULE).values()))),
                 0.0, 1.0)
    es = cma.CMAEvolutionStrategy(
        x0, sigma, {"bounds": [0.0, 1.0], "popsize": popsize, "seed": int(seed) + 1,
                    "verbose": -9, "maxiter": generations},
    )  # fmt: skip
    result = TeacherSearch(teacher=None, schedule={})  # type: ignore[arg-type]
    best_x, best_f = x0, np.inf

    def draw(count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if kind == "step":
            half = count // 2
            e1, m1 = scenarios(params, kind, half, rng, 1)
            e2, m2 = scenarios(params, kind, count - half, rng, 2)
            envs, maps = np.hstack([e1, e2]), np.hstack([m1, m2])
        else:
            envs, maps = scenarios(params, kind, count, rng, 2)
        return envs, maps, rng.integers(0, 2**31, count)

    def evaluate(candidates: list[np.ndarray]) -> np.ndarray:
        envs, maps, seeds = draw(n_s)
        reps = int(np.ceil(n / (len(candidates) * n_s)))
        cols = [np.tile(c[:, None], (1, n_s)) for c in candidates] * reps
        unit = np.hstack(cols)[:, :n]
        tile = (n + n_s - 1) // n_s
        teacher = ScheduledTeacher.from_unit(params, unit)
        rollout = batch.rollout(np.tile(envs, tile)[:, :n], np.tile(maps, tile)[:, :n],
                                np.tile(seeds, tile)[:n], steps, teacher)  # fmt: skip
        mean = _mean_reward(rollout, first)[: len(candidates) * n_s]
        return mean.reshape(len(candidates), n_s).mean(axis=1)

    bar = tqdm(total=generations, desc=f"teacher ({kind})", disable=not progress)
    while not es.stop():
        xs = es.ask()
        f = -evaluate(xs)
        es.tell(xs, f.tolist())
        result.evaluations += len(xs)
        k = int(np.argmin(f))
        if f[k] < best_f:
            best_x, best_f = np.asarray(xs[k]), float(f[k])
        result.rewards.append(float(-f[k]))
        bar.update(1)
        bar.set_postfix(reward=f"{-f[k]:.3f}")
    bar.close()
    mean_x = np.clip(np.asarray(es.result.xfavorite), 0.0, 1.0)
    final = evaluate([mean_x, best_x, x0])
    chosen = mean_x if final[0] >= final[1] else best_x
    result.final_reward = float(max(final[0], final[1]))
    result.initial_reward = float(final[2])
    result.teacher = ScheduledTeacher.from_unit(params, chosen)
    result.schedule = result.teacher.as_dict()
    result.seconds = time.perf_counter() - start_time
    return result


def loss_and_gradient(
    theta: np.ndarray, zn: np.ndarray, target: np.ndarray, sizes: tuple[int, ...]
) -> tuple[float, np.ndarray]:
    """Mean squared error (7.13) of the network on normalised inputs and its gradient.

    ``zn`` (n_in x N), ``target`` (n_out x N); backpropagation through the leaky-ReLU layers
    and the sigmoid output, in the weight layout of :mod:`omnispin.symbolic.policy`.

    Examples
    --------
    On a tiny network and data set the loss is the mean over samples of the squared error of
    :func:`~omnispin.toolbox.sliding.controllers.forward`, and the gradient matches a central
    finite difference of the loss:

    >>> import numpy as np
    >>> from omnispin.toolbox.sliding.controllers import forward, unpack
    >>> sizes = (3, 4, 2)
    >>> rng = np.random.default_rng(0)
    >>> theta = initial_weights(sizes, rng) + 0.1 * rng.standard_normal(26)
    >>> zn, target = rng.standard_normal((3, 5)), rng.uniform(size=(2, 5))
    >>> loss, grad = loss_and_gradient(theta, zn, target, sizes)
    >>> bool(np.isclose(loss, np.sum((forward(unpack(theta, sizes), zn) - target) ** 2) / 5))
    True
    >>> h = 1e-6
    >>> fd = [(loss_and_gradient(theta + h * e, zn, target, sizes)[0]
    ...        - loss_and_gradient(theta - h * e, zn, target, sizes)[0]) / (2 * h)
    ...       for e in np.eye(theta.size)]
    >>> grad.shape, bool(np.allclose(grad, fd, rtol=0, atol=1e-8))
    ((26,), True)
    """
    layers = unpack(theta, sizes)
    n = zn.shape[1]
    acts, pres = [zn], []
    a = zn
    for j, (w, b) in enumerate(layers):
        pre = w @ a + b[:, None]
        pres.append(pre)
        last = j == len(layers) - 1
        a = expit(pre) if last else np.maximum(pre, LEAKY_SLOPE * pre)
        acts.append(a)
    err = a - target
    loss = float(np.sum(err**2) / n)
    delta = (2.0 / n) * err * a * (1.0 - a)
    grads = []
    for j in range(len(layers) - 1, -1, -1):
        w, _ = layers[j]
        grads.append((delta @ acts[j].T, delta.sum(axis=1)))
        if j > 0:
            delta = (w.T @ delta) * np.where(pres[j - 1] > 0.0, 1.0, LEAKY_SLOPE)
    flat = []
    for gw, gb in reversed(grads):
        flat.append(gw.ravel(order="F"))
        flat.append(gb)
    return loss, np.concatenate(flat)


def initial_weights(sizes: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """He-initialised weights (for leaky ReLU), zero biases.

    Examples
    --------
    The student's layout, biases zero; the weights of a layer of 400 inputs have the standard
    deviation ``sqrt(2 / 400)``:

    >>> import numpy as np
    >>> from omnispin.symbolic.policy import HIDDEN, n_weights
    >>> from omnispin.toolbox.sliding.controllers import unpack
    >>> sizes = (6, *HIDDEN, 2)
    >>> theta = initial_weights(sizes, np.random.default_rng(0))
    >>> theta.size == n_weights(sizes), [float(np.abs(b).max()) for _, b in unpack(theta, sizes)]
    (True, [0.0, 0.0, 0.0, 0.0])
    >>> w = unpack(initial_weights((400, 100, 1), np.random.default_rng(0)), (400, 100, 1))[0][0]
    >>> w.shape, round(float(w.std() / np.sqrt(2 / 400)), 2)
    ((100, 400), 1.0)
    """
    out = []
    for o, i in zip(sizes[1:], sizes[:-1], strict=True):
        out.append((rng.standard_normal((o, i)) * np.sqrt(2.0 / i)).ravel(order="F"))
        out.append(np.zeros(o))
    return np.concatenate(out)


@dataclass
class TrainingResult:
    """A trained student and the record of its training.

    Examples
    --------
    :func:`train_student` fills it after rollouts of the compiled simulator (not run here).
    One fit of its L-BFGS on made-up labels, the record kept the same way: a small student
    (8 hidden units) reproduces the labels:

    >>> import numpy as np
    >>> from scipy.optimize import minimize
    >>> from scipy.special import expit
    >>> from omnispin.toolbox.sliding.controllers import StudentPolicy
    >>> sizes = (6, 8, 2)
    >>> rng = np.random.default_rng(0)
    >>> z = rng.normal(size=(6, 200))
    >>> labels = np.vstack([expit(z[0] - z[1]), np.full(200, 0.7)])
    >>> fit = minimize(loss_and_gradient, initial_weights(sizes, rng), args=(z, labels, sizes),
    ...                jac=True, method="L-BFGS-B", options={"maxiter": 200})
    >>> result = TrainingResult(policy=StudentPolicy(fit.x, np.zeros(6), np.ones(6), hidden=(8,)),
    ...                         losses=[float(fit.fun)], samples=[z.shape[1]])
    >>> bool(result.losses[0] < 1e-4), bool(np.allclose(result.policy(z), labels, atol=0.01))
    (True, True)
    """

    policy: StudentPolicy
    losses: list[float] = field(default_factory=list)  #: final MSE per DAgger iteration
    samples: list[int] = field(default_factory=list)  #: aggregated data set size
    seconds: float = 0.0  #: wall time of rollouts and fitting
    rollout_seconds: float = 0.0
    fit_seconds: float = 0.0
    teacher_reward: float = 0.0  #: mean reward (7.12) of the teacher's rollouts
    student_reward: list[float] = field(default_factory=list)  #: per DAgger iteration


def _labelled_rollout(
    batch: SlidingBatch, envs: np.ndarray, maps: np.ndarray, seeds: np.ndarray, steps: int,
    teacher: HandcraftedTeacher | ScheduledTeacher, executor: Callable | None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Roll out ``executor`` (the teacher if None); label every visited state by the teacher."""
    labels = []
    teacher.reset(batch.n)

    def act(z: np.ndarray, priv: np.ndarray) -> np.ndarray:
        a_t = teacher(z, priv)
        labels.append(a_t)
        return a_t if executor is None else executor(z, priv)

    rollout = batch.rollout(envs, maps, seeds, steps, act)
    z = rollout.z  # (steps, n, 6)
    y = np.transpose(np.stack(labels), (0, 2, 1))  # (steps, n, 2)
    alive = rollout.alive
    reward = float(np.mean(rollout.series("reward")[:, alive])) if alive.any() else -np.inf
    return z[:, alive].reshape(-1, N_OBS).T, y[:, alive].reshape(-1, 2).T, reward


def train_student(
    params: SlidingParams,
    kind: str = "flat",
    n: int = 100,
    iterations: int = 3,
    duration: float | None = None,
    subsample: int = 5,
    maxiter: int = 300,
    seed: int = 0,
    teacher: HandcraftedTeacher | ScheduledTeacher | None = None,
    progress: bool = False,
) -> TrainingResult:
    """Teacher rollouts, then ``iterations`` DAgger rounds of student rollouts and refits.

    Parameters
    ----------
    params
        Sliding parameters.
    kind
        Training environment (:data:`KINDS`).
    n
        Instances per rollout batch (the thesis: a hundred).
    iterations
        DAgger rounds after the teacher's round.
    duration
        Rollout length [s]; default approach + settle + slide of ``params`` (18 s).
    subsample
        Keep every ``subsample``-th step of each rollout.
    maxiter
        L-BFGS iterations per fit.
    seed
        Seed of the scenarios, the noise and the initial weights.
    teacher
        The teacher (default :class:`HandcraftedTeacher` with its default rules).
    progress
        Show a progress bar over the DAgger rounds.

    Returns
    -------
    TrainingResult
        The student policy, the minimiser of (7.13) on the aggregated data, with its losses,
        data set sizes and the rewards (7.12) of the teacher's and the student's rollouts.
    """
    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    teacher = teacher or HandcraftedTeacher(params)
    duration = duration or (params.approach_time + params.settle_time + params.slide_time)
    steps = int(round(duration / params.control_period))
    batch = SlidingBatch(params, n)
    sizes = (N_OBS, *HIDDEN, 2)
    result = TrainingResult(policy=None)  # type: ignore[arg-type]
    data_z, data_y = [], []
    theta = initial_weights(sizes, rng)
    z_mean = z_scale = None
    policy = None
    rollout_time = fit_time = 0.0
    rounds = tqdm(range(iterations + 1), desc=f"student ({kind})", disable=not progress)
    for it in rounds:
        envs, maps = scenarios(params, kind, n, rng, it)
        seeds = rng.integers(0, 2**31, n)
        t0 = time.perf_counter()
        z, y, reward = _labelled_rollout(batch, envs, maps, seeds, steps, teacher, policy)
        rollout_time += time.perf_counter() - t0
        if it == 0:
            result.teacher_reward = reward
        else:
            result.student_reward.append(reward)
        data_z.append(z[:, ::subsample])
        data_y.append(y[:, ::subsample])
        zs, ys = np.hstack(data_z), np.hstack(data_y)
        if z_mean is None:
            z_mean = zs.mean(axis=1)
            z_scale = zs.std(axis=1) + 1e-6
        zn = (zs - z_mean[:, None]) / z_scale[:, None]
        t0 = time.perf_counter()
        with threadpool_limits(1):  # the same fit whatever the BLAS's thread count
            fit = minimize(
                loss_and_gradient, theta, args=(zn, ys, sizes), jac=True, method="L-BFGS-B",
                options={"maxiter": maxiter},
            )
        fit_time += time.perf_counter() - t0
        theta = fit.x
        policy = StudentPolicy(theta, z_mean, z_scale)
        result.losses.append(float(fit.fun))
        result.samples.append(int(zs.shape[1]))
        rounds.set_postfix(loss=f"{fit.fun:.4f}", samples=zs.shape[1])
    result.policy = policy
    result.seconds = time.perf_counter() - start
    result.rollout_seconds = rollout_time
    result.fit_seconds = fit_time
    assert theta.size == n_weights(sizes)
    return result


def train_policy(
    params: SlidingParams, out_dir: str | Path, kind: str, quick: bool = False,
    resume: bool = False, seed: int = 0, progress: bool = True,
) -> tuple[StudentPolicy, dict[str, Any], bool]:
    """Teacher search (CMA-ES on the reward (7.12)), then DAgger; both written as they finish.

    The pipeline of section 3.5 with the settings :data:`TEACHER_SEARCH` and
    :data:`STUDENT_TRAINING` (``quick`` or full). In ``out_dir``: ``teacher_KIND.json`` holds
    the teacher's schedule and its search record, ``policy_KIND.json`` the student
    (:meth:`~omnispin.toolbox.sliding.controllers.StudentPolicy.save`), ``training_KIND.json``
    the training record; with ``resume`` each finished file is read instead of recomputed.

    Returns
    -------
    tuple
        The student, the training record (``seconds``, ``rollout_seconds``, ``fit_seconds``,
        ``losses``, ``samples``, ``teacher_reward``, ``student_reward``, ``teacher_search``),
        and whether the student was read (not trained now).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"policy_{kind}.json"
    info_path = out_dir / f"training_{kind}.json"
    teacher_path = out_dir / f"teacher_{kind}.json"
    if resume and path.exists() and info_path.exists():
        return StudentPolicy.load(path), json.loads(info_path.read_text()), True
    if resume and teacher_path.exists():
        record = json.loads(teacher_path.read_text())
        teacher = ScheduledTeacher(params, np.array(list(record["schedule"].values())))
    else:
        found = search_teacher(params, kind, seed=seed, progress=progress,
                               **TEACHER_SEARCH["quick" if quick else "full"])
        teacher = found.teacher
        record = {
            "schedule": found.schedule, "seconds": found.seconds,
            "evaluations": found.evaluations, "initial_reward": found.initial_reward,
            "final_reward": found.final_reward, "rewards": found.rewards,
        }
        teacher_path.write_text(json.dumps(record, indent=2))
    res = train_student(params, kind, seed=seed, teacher=teacher, progress=progress,
                        **STUDENT_TRAINING["quick" if quick else "full"])
    res.policy.save(path)
    info = {
        "seconds": res.seconds, "rollout_seconds": res.rollout_seconds,
        "fit_seconds": res.fit_seconds, "losses": res.losses, "samples": res.samples,
        "teacher_reward": res.teacher_reward, "student_reward": res.student_reward,
        "teacher_search": record,
    }
    info_path.write_text(json.dumps(info, indent=2))
    return res.policy, info, False
