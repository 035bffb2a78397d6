"""Informative trajectories on the Omav: thesis Part B2 section 5 (Figs. 6.1, 6.3, 6.4, Table 6.1).

``omnispin study omav-informative`` flies, for several random seeds (each a new draw of the
vehicle's imperfections, of the candidates, of the residual samples and of the sensor noise):

1. **Correlation** (section 5.1, Fig. 6.1a): on the pitching trajectory (0 -> 60 -> 0
   degrees), a prior model from one task flight; five sampled candidates and the task
   trajectory are scored by the informative cost (6.14) in simulation, then each is flown on
   the true plant with the prior model in the controller, its data added to the prior data,
   the hyperparameters re-optimised, and the resulting model evaluated by flying the task:
   the Spearman correlation between cost and tracking error over the six.
2. **Informative against task trajectory** (section 5.2, Fig. 6.1b): on the attitude
   figure-8 (26 degrees), a prior model from one task flight; 20 candidates scored, the best
   (the informative trajectory) and the task flown with the prior model; 20, 40, 60 and 80
   points subsampled from each flight augment the prior data (hyperparameters
   re-optimised), and each model is evaluated on the task.
3. **Generalisation** (section 5.3, Table 6.1, Figs. 6.3-6.4): the models with 100 data
   points fly the modified figure-8 (43 degrees); the reduction of the tracking error per
   axis relative to no learning.

Tracking error: the mean absolute angular-acceleration error per body axis, ``I^-1 (M_des -
M)`` (Part B2 footnote 4), averaged over the three axes where one number is needed.

Choices the thesis leaves open (parameters of :class:`StudyConfig`): the prior model has 20
points (``prior_points``); "100 data points" of section 5.3 is read as the model's total,
the 20 prior points plus 80 from the flight, which makes the generalisation models those of
the 80-point comparison; a candidate's simulated flight contributes ``score_points`` points to
its cost; the compensator solves (5.18) with one Levenberg-Marquardt iteration per control
step, warm-started (``max_iterations = 1``; the compiled kernel grows with every iteration);
every refit bounds its signal variances by ``signal_variance_ratio_max`` times its targets'
variance, the same for every model.

Besides Table 6.1's numbers the study reports, per model, the smallest singular value of the
learned torque gain along the task flight (:func:`learned_torque_gain`): a near-singular one
marks a model whose compensation destabilises the loop (``docs/informative.md``).
Results are written as they are obtained (``results.jsonl``) and ``--resume`` continues.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omnispin.solvers.compensation import CompensatorSettings  # noqa: E402
from omnispin.symbolic.omav import STATE  # noqa: E402
from omnispin.toolbox.learning.informative import (  # noqa: E402
    ActiveLearner,
    Flight,
    InformativeLoop,
    InformativeSettings,
    angular_acceleration_error,
    attitude_figure8,
    learned_torque_gain,
    sample_deviations,
    search_informative,
    task_theta,
)
from omnispin.toolbox.omav.params import MISMATCH_PRESETS, OmavParams  # noqa: E402
from omnispin.toolbox.omav.plant import DefaultMismatch  # noqa: E402
from omnispin.toolbox.omav.simulation import quaternion_matrices  # noqa: E402
from omnispin.toolbox.omav.trajectories import trajectory  # noqa: E402
from omnispin.toolbox.params import ParameterError  # noqa: E402
from omnispin.toolbox.study_runner import check_resume  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402
from tqdm import tqdm  # noqa: E402

TITLE = "Informative trajectories for active model learning on the Omav (Part B2 section 5)"

#: Table 6.1: angular-acceleration tracking-error reduction relative to no learning [%].
THESIS_TABLE_6_1 = {"task": [38.4, 41.7, 23.0], "informative": [43.2, 57.9, 62.0]}
#: Section 5.2: the informative trajectory's average improvement over the task's.
THESIS_IMPROVEMENT = 0.133
POINT_COUNTS = (20, 40, 60, 80)
WIDE_AMPLITUDE_DEG = 43.0


@dataclass(frozen=True)
class StudyConfig:
    """Sizes of the study (full and ``--quick`` differ only here)."""

    seeds: int = 5
    candidates: int = 20  #: section 5.2
    correlation_candidates: int = 5  #: section 5.1 (plus the task trajectory)
    task_runs: int = 4  #: M of (6.12)
    neighbourhood_points: int = 1000  #: S of (6.14)
    score_points: int = 50
    prior_points: int = 20
    restarts: int = 5  #: maximum-likelihood restarts per refit (fit_mismatch_gp's default)
    evaluation_seeds: int = 2  #: noise seeds each model is evaluated with
    n_features: int = 128  #: random features of the residual samples
    max_iterations: int = 1  #: Levenberg-Marquardt iterations of the compensator per step
    #: bound on every refit's signal variance relative to its targets' variance (``None``:
    #: unbounded); the same for the informative, task and prior models
    signal_variance_ratio_max: float | None = 10.0
    #: lower bound on every refit's lengthscales of the three torque inputs [N m] (``None``:
    #: none; a sensitivity setting, off in the study's runs)
    torque_lengthscale_min: float | None = None

    @classmethod
    def quick(cls) -> StudyConfig:
        """The ``--quick`` sizes: two seeds, fewer candidates and restarts."""
        return cls(seeds=2, candidates=8, task_runs=2, neighbourhood_points=500,
                   restarts=2, evaluation_seeds=1)  # fmt: skip


def _results(path: Path, resume: bool) -> dict[str, Any]:
    done: dict[str, Any] = {}
    if resume and path.exists():
        for line in path.read_text().splitlines():
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut short by an interruption
            done[record["id"]] = record["result"]
    elif path.exists():
        path.unlink()
    return done


def _append(path: Path, key: str, result: dict[str, Any]) -> None:
    with path.open("a") as handle:
        handle.write(json.dumps({"id": key, "result": result}) + "\n")
        handle.flush()


def run(
    out_dir: Path,
    quick: bool = False,
    progress: bool = True,
    seed: int | None = None,
    resume: bool | None = None,
    plant: str = "default",
    config: StudyConfig | None = None,
) -> dict[str, Any]:
    """Run the three experiments for every seed; write the figures; return the summary.

    ``config`` replaces the sizes of ``quick`` (e.g. a sensitivity setting of the fits).
    """
    if plant not in MISMATCH_PRESETS:
        raise ParameterError("plant", f"must be one of {', '.join(MISMATCH_PRESETS)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = config or (StudyConfig.quick() if quick else StudyConfig())
    first = 0 if seed is None else int(seed)
    seeds = list(range(first, first + cfg.seeds))
    # a resumed run must share the plant, the seeds and the sizes of the interrupted one
    check_resume(out_dir, {"plant": plant, "first_seed": first, "config": asdict(cfg)},
                 bool(resume))  # fmt: skip
    params = OmavParams.reference().replace(mismatch=MISMATCH_PRESETS[plant])
    path = out_dir / "results.jsonl"
    done = _results(path, bool(resume))
    settings = CompensatorSettings(variance="exact", max_iterations=cfg.max_iterations)
    timing: dict[str, float] = {}
    start = time.perf_counter()
    figure8 = InformativeLoop(params, attitude_figure8(26.0),
                              capacity=cfg.prior_points + max(POINT_COUNTS),
                              n_features=cfg.n_features, settings=settings)  # fmt: skip
    pitch = InformativeLoop(params, trajectory("pitch"),
                            capacity=cfg.prior_points + cfg.score_points,
                            n_features=cfg.n_features, settings=settings)  # fmt: skip
    figure8.compile()
    pitch.compile()
    timing["build_and_compile_s"] = time.perf_counter() - start
    jobs = [(part, s) for s in seeds for part in ("correlation", "comparison")]
    bar = tqdm(jobs, disable=not progress, desc="omav-informative")
    for part, s in bar:
        key = f"{part}/seed{s}"
        bar.set_postfix_str(key)
        if key in done:
            continue
        t0 = time.perf_counter()
        if part == "correlation":
            result = _correlation(pitch, params, s, cfg)
        else:
            result = _comparison(figure8, params, s, cfg, out_dir if s == first else None)
        result["wall_time_s"] = time.perf_counter() - t0
        _append(path, key, result)
        done[key] = result
    summary = _summarise(done, seeds, cfg, plant)
    summary["timing_s"] = {**timing, "seeds": {k: v["wall_time_s"] for k, v in done.items()}}
    summary["figures"] = _figures(done, seeds, out_dir)
    return summary


def _learner(loop: InformativeLoop, params: OmavParams, s: int, cfg: StudyConfig,
             ) -> ActiveLearner:  # fmt: skip
    """A learner on the seed's true vehicle with its prior model from one task flight."""
    floor = cfg.torque_lengthscale_min
    learner = ActiveLearner(
        loop, DefaultMismatch(params, seed=s), restarts=cfg.restarts, seed=s,
        signal_variance_ratio_max=cfg.signal_variance_ratio_max,
        lengthscale_min=None if floor is None else [0.0, 0.0, 0.0, floor, floor, floor],
    )  # fmt: skip
    learner.add(learner.collect([task_theta()], model=None), [cfg.prior_points])
    return learner


def _evaluate(
    loop: InformativeLoop, learner: ActiveLearner, models: list[Any], s: int, cfg: StudyConfig,
    task: np.ndarray | None = None,
) -> tuple[np.ndarray, Any]:
    """Tracking errors ``(len(models), 3)`` of each model flying the task on the true plant."""
    plant = loop.true_plant(learner.true_plant)
    flights = [
        Flight(task_theta(), loop.compensator(m), plant, 10_000 * (s + 1) + 100 * e + i, task)
        for i, m in enumerate(models) for e in range(cfg.evaluation_seeds)
    ]  # fmt: skip
    log = loop.fly(flights)
    error = angular_acceleration_error(log, loop.params)
    return error.reshape(len(models), cfg.evaluation_seeds, 3).mean(axis=1), log


def _correlation(loop: InformativeLoop, params: OmavParams, s: int, cfg: StudyConfig,
                 ) -> dict[str, Any]:  # fmt: skip
    """Section 5.1 for one seed."""
    learner = _learner(loop, params, s, cfg)
    prior = learner.model
    rng = np.random.default_rng(1000 + s)
    thetas = np.vstack([sample_deviations(cfg.correlation_candidates, seed=rng), task_theta()])
    search = search_informative(loop, prior, thetas=thetas, seed=s, settings=InformativeSettings(
        task_runs=cfg.task_runs, neighbourhood_points=cfg.neighbourhood_points,
        score_points=cfg.score_points, n_features=cfg.n_features))  # fmt: skip
    data = learner.collect(list(thetas), model=prior)
    models = [learner.fit(*learner.training_set([d], [cfg.score_points])) for d in data]
    error, _ = _evaluate(loop, learner, models + [prior], s, cfg)
    mean_error = error[:-1].mean(axis=1)
    rho = spearmanr(search.costs, mean_error).statistic
    rho_y = spearmanr(search.costs, error[:-1, 1]).statistic
    return {
        "costs": search.costs.tolist(), "prior_cost": search.prior_cost,
        "tracking_error": error[:-1].tolist(), "prior_tracking_error": error[-1].tolist(),
        "spearman": float(rho), "spearman_y": float(rho_y), "epsilon": search.epsilon,
        "search_timing_s": search.timing_s,
    }  # fmt: skip


def _comparison(loop: InformativeLoop, params: OmavParams, s: int, cfg: StudyConfig,
                figure_dir: Path | None) -> dict[str, Any]:  # fmt: skip
    """Sections 5.2 and 5.3 for one seed."""
    learner = _learner(loop, params, s, cfg)
    prior = learner.model
    search = search_informative(loop, prior, seed=s, settings=InformativeSettings(
        n_candidates=cfg.candidates, task_runs=cfg.task_runs,
        neighbourhood_points=cfg.neighbourhood_points, score_points=cfg.score_points,
        n_features=cfg.n_features))  # fmt: skip
    data = learner.collect([search.theta, task_theta()], model=prior)
    models = {}
    for n in POINT_COUNTS:
        for k, name in ((0, "informative"), (1, "task")):
            models[(name, n)] = learner.fit(*learner.training_set([data[k]], [n]))
    keys = list(models)
    error, _ = _evaluate(loop, learner, [models[k] for k in keys] + [prior, None], s, cfg)
    wide = np.array([np.deg2rad(WIDE_AMPLITUDE_DEG)])
    gen_models = [models[("informative", 80)], models[("task", 80)], prior, None]
    wide_error, wide_log = _evaluate(loop, learner, gen_models, s, cfg, task=wide)
    by_points = {
        name: {str(n): error[keys.index((name, n))].tolist() for n in POINT_COUNTS}
        for name in ("informative", "task")
    }
    # the learned torque gain along the task flight (a near-singular one marks a model that
    # attributes the residual to the torque command; see learned_torque_gain)
    task_inputs = data[1][0][:: max(1, data[1][0].shape[0] // 100)]
    gain = {f"{name}-{n}": float(learned_torque_gain(m, task_inputs).min())
            for (name, n), m in models.items()}  # fmt: skip
    gain["prior"] = float(learned_torque_gain(prior, task_inputs).min())
    if figure_dir is not None:
        _save_figure_data(figure_dir / "figure_data.npz", learner, search.theta, wide_log, cfg)
    return {
        "costs": search.costs.tolist(), "best": search.best, "prior_cost": search.prior_cost,
        "epsilon": search.epsilon, "theta": search.theta.tolist(),
        "tracking_error": by_points, "prior_tracking_error": error[-2].tolist(),
        "no_learning_tracking_error": error[-1].tolist(),
        "wide_tracking_error": {"informative": wide_error[0].tolist(),
                                "task": wide_error[1].tolist(), "prior": wide_error[2].tolist(),
                                "no_learning": wide_error[3].tolist()},
        "search_timing_s": search.timing_s,
        "torque_gain_min": gain,
        "hyperparameters": {f"{name}-{n}": {"lengthscale": m.lengthscale.tolist(),
                                            "signal_variance": m.signal_variance.tolist(),
                                            "noise_variance": m.noise_variance.tolist()}
                            for (name, n), m in models.items()},
    }  # fmt: skip


def _save_figure_data(path: Path, learner: ActiveLearner, theta: np.ndarray, wide_log: Any,
                      cfg: StudyConfig) -> None:  # fmt: skip
    """The flights behind Figs. 6.3-6.4 (first seed): commands, rates, attitudes."""
    loop = learner.loop
    comp, plant = loop.compensator(learner.model), loop.true_plant(learner.true_plant)
    wide = [np.deg2rad(WIDE_AMPLITUDE_DEG)]
    # with the prior model: the task, the modified task and the informative trajectory
    log = loop.fly([Flight(task_theta(), comp, plant, 7), Flight(task_theta(), comp, plant, 7,
                    wide), Flight(theta, comp, plant, 7)])  # fmt: skip
    stride = cfg.evaluation_seeds
    rotations = np.full(wide_log.state[::stride].shape[:2] + (3, 3), np.nan)
    for k, x in enumerate(wide_log.state[::stride]):
        good = np.all(np.isfinite(x), axis=1)  # up to a divergence, if any
        rotations[k, good] = quaternion_matrices(x[good][:, STATE["q"]])
    np.savez(
        path,
        task_cmd=log.wrench_cmd[0], task_omega=log.state[0, :, STATE["omega"]],
        wide_cmd=log.wrench_cmd[1], wide_omega=log.state[1, :, STATE["omega"]],
        informative_cmd=log.wrench_cmd[2], informative_omega=log.state[2, :, STATE["omega"]],
        wide_rotation=rotations, wide_rotation_ref=wide_log.rotation_ref[0],
    )  # fmt: skip


def _mean_std(values: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    array = np.asarray(values, dtype=float)
    return array.mean(axis=0), array.std(axis=0)


def _summarise(done: dict[str, Any], seeds: list[int], cfg: StudyConfig, plant: str,
               ) -> dict[str, Any]:  # fmt: skip
    corr = [done[f"correlation/seed{s}"] for s in seeds]
    comp = [done[f"comparison/seed{s}"] for s in seeds]
    rho, rho_std = _mean_std([c["spearman"] for c in corr])
    pooled = spearmanr(
        np.concatenate([np.asarray(c["costs"]) / c["prior_cost"] for c in corr]),
        np.concatenate([np.mean(c["tracking_error"], axis=1) for c in corr]),
    ).statistic
    improvement, spread, per_seed, median, errors = {}, {}, {}, {}, {}
    failures = {"informative": 0, "task": 0, "prior": 0}
    for c in comp:
        # a failed model: it removes less than half of the mismatch (error above half of the
        # nominal controller's), e.g. a wild extrapolation of a fit to one-dimensional data
        half = 0.5 * np.mean(c["no_learning_tracking_error"])
        for name in ("informative", "task"):
            failures[name] += int(sum(np.mean(v) > half
                                      for v in c["tracking_error"][name].values()))  # fmt: skip
        failures["prior"] += int(np.mean(c["prior_tracking_error"]) > half)
    for n in POINT_COUNTS:
        info = np.array([np.mean(c["tracking_error"]["informative"][str(n)]) for c in comp])
        task = np.array([np.mean(c["tracking_error"]["task"][str(n)]) for c in comp])
        improvement[str(n)] = float(1 - info.mean() / task.mean())
        ratios = 1 - info / task
        per_seed[str(n)] = ratios.tolist()
        spread[str(n)] = float(ratios.std())
        median[str(n)] = float(np.median(ratios))
        errors[str(n)] = {"informative": [float(info.mean()), float(info.std())],
                          "task": [float(task.mean()), float(task.std())]}  # fmt: skip
    # smallest learned torque gain of each model along its task flight, and the errors of the
    # models with a near-singular one (below 0.3) against the others
    gains = {name: np.array([[c["torque_gain_min"][f"{name}-{n}"] for n in POINT_COUNTS]
                             for c in comp]) for name in ("informative", "task")}  # fmt: skip
    all_gain = np.concatenate([g.ravel() for g in gains.values()])
    all_error = np.concatenate([[np.mean(c["tracking_error"][name][str(n)]) for c in comp
                                 for n in POINT_COUNTS] for name in gains])  # fmt: skip
    singular = all_gain < 0.3
    torque_gain = {
        "median": {name: float(np.median(g)) for name, g in gains.items()},
        "below_0.3": {name: int((g < 0.3).sum()) for name, g in gains.items()},
        "error_below_0.3": float(all_error[singular].mean()) if singular.any() else None,
        "error_above_0.3": float(all_error[~singular].mean()) if (~singular).any() else None,
        "spearman_gain_vs_error": float(spearmanr(all_gain, all_error).statistic),
    }
    generalization, gen_spread, gen_median = {}, {}, {}
    none = np.array([c["wide_tracking_error"]["no_learning"] for c in comp])
    for name in ("informative", "task"):
        err = np.array([c["wide_tracking_error"][name] for c in comp])
        generalization[name] = (1 - err.mean(axis=0) / none.mean(axis=0)).tolist()
        gen_spread[name] = (1 - err / none).std(axis=0).tolist()
        gen_median[name] = np.median(1 - err / none, axis=0).tolist()
    return {
        "spearman_cost_vs_error": float(rho),
        "spearman_spread": float(rho_std),
        "spearman_by_seed": [c["spearman"] for c in corr],
        "spearman_y_by_seed": [c["spearman_y"] for c in corr],
        "spearman_pooled": float(pooled),
        "improvement_by_points": improvement,
        "improvement_mean": float(np.mean(list(improvement.values()))),
        "improvement_spread": spread,
        "improvement_by_seed": per_seed,
        "improvement_median_by_points": median,
        "failed_models": failures,
        "torque_gain": torque_gain,
        "tracking_error_rad_s2": errors,
        "prior_tracking_error_rad_s2": float(np.mean([np.mean(c["prior_tracking_error"])
                                                      for c in comp])),  # fmt: skip
        "no_learning_tracking_error_rad_s2": float(np.mean(
            [np.mean(c["no_learning_tracking_error"]) for c in comp])),  # fmt: skip
        "generalization": generalization,
        "generalization_spread": gen_spread,
        "generalization_median": gen_median,
        "informative_cost_ratio": [float(c["costs"][c["best"]] / c["prior_cost"])
                                   for c in comp],  # fmt: skip
        "epsilon": [c["epsilon"] for c in comp],
        "seeds": len(seeds),
        "plant": plant,
        "config": asdict(cfg),
        "thesis": {"improvement": THESIS_IMPROVEMENT, "table_6_1_percent": THESIS_TABLE_6_1,
                   "spearman_target": 0.6},  # fmt: skip
    }


def _figures(done: dict[str, Any], seeds: list[int], out_dir: Path) -> dict[str, str]:
    figures = {}
    corr = [done[f"correlation/seed{s}"] for s in seeds]
    comp = [done[f"comparison/seed{s}"] for s in seeds]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    ax = axes[0]
    for s, c in zip(seeds, corr, strict=True):
        cost = np.asarray(c["costs"]) / c["prior_cost"]
        err = np.mean(c["tracking_error"], axis=1)
        line, = ax.plot(cost[:-1], err[:-1], "o", label=f"seed {s}: rho = {c['spearman']:.2f}")
        ax.plot(cost[-1], err[-1], "*", ms=12, color=line.get_color())
    ax.set_xlabel("informative cost / prior cost")
    ax.set_ylabel("tracking error [rad/s^2]")
    ax.set_yscale("log")
    ax.set_title("(a) sampled trajectories (o) and task (*), pitching task")
    ax.legend(fontsize=7)
    ax.grid(True)
    ax = axes[1]
    counts = np.array(POINT_COUNTS)
    for k, (name, marker) in enumerate((("informative", "o-"), ("task", "s--"))):
        values = np.array([[np.mean(c["tracking_error"][name][str(n)]) for n in counts]
                           for c in comp])  # fmt: skip
        line, = ax.plot(counts, values.mean(axis=0), marker, label=f"{name} trajectory (mean)")
        offset = (k - 0.5) * 2.0  # the seeds' values beside each other
        ax.plot(np.repeat(counts + offset, len(comp)), values.T.ravel(), ".", alpha=0.5,
                color=line.get_color())  # fmt: skip
    prior = np.mean([np.mean(c["prior_tracking_error"]) for c in comp])
    ax.axhline(prior, color="0.5", ls=":", label="prior model (20 points)")
    ax.set_xlabel("subsampled points added to the prior model")
    ax.set_ylabel("tracking error [rad/s^2]")
    ax.set_title(f"(b) attitude figure-8 (26 deg), {len(seeds)} seeds (dots: each seed)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.grid(True)
    fig.tight_layout()
    figures["fig_6_1"] = str(_save(fig, out_dir / "tracking_comparison.png"))
    data_path = out_dir / "figure_data.npz"
    if data_path.exists():
        with np.load(data_path) as data:
            figures["fig_6_4"] = str(_phase_plot(data, out_dir / "phase_plot.png"))
            figures["fig_6_3"] = str(_sphere_plot(data, out_dir / "unit_sphere.png"))
    return figures


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _phase_plot(data: Any, path: Path) -> Path:
    """Fig. 6.4: body rate against commanded torque per axis; the training points."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for i, ax in enumerate(axes):
        ax.plot(data["wide_omega"][:, i], data["wide_cmd"][:, 3 + i], color="tab:red", lw=1,
                label="modified task (43 deg)")  # fmt: skip
        if "informative_omega" in data:
            ax.plot(data["informative_omega"][:, i], data["informative_cmd"][:, 3 + i],
                    color="tab:green", lw=0.8, label="informative trajectory")  # fmt: skip
        ax.plot(data["task_omega"][:, i], data["task_cmd"][:, 3 + i], color="tab:blue", lw=1.5,
                label="task (26 deg)")  # fmt: skip
        ax.set_xlabel(f"omega_{'xyz'[i]} [rad/s]")
        ax.set_ylabel(f"M_cmd,{'xyz'[i]} [N m]")
        ax.grid(True)
    axes[0].legend(fontsize=8)
    fig.suptitle("Phase plots (body rate, torque command) with the prior model in the controller")
    fig.tight_layout()
    return _save(fig, path)


def _sphere_plot(data: Any, path: Path) -> Path:
    """Fig. 6.3: a body-fixed unit vector (1, 1, 1)/sqrt(3) on the unit sphere."""
    v = np.ones(3) / np.sqrt(3.0)
    fig = plt.figure(figsize=(10, 5))
    u, w = np.mgrid[0 : 2 * np.pi : 40j, 0 : np.pi : 20j]
    labels = ("informative (100 points)", "task (100 points)", "prior (20 points)",
              "no learning")  # fmt: skip
    rotations = data["wide_rotation"]
    reference = data["wide_rotation_ref"] @ v
    for k, (name, index) in enumerate((("informative", 0), ("task", 1))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.plot_wireframe(np.cos(u) * np.sin(w), np.sin(u) * np.sin(w), np.cos(w), color="0.85",
                          lw=0.4)  # fmt: skip
        ax.plot(*reference.T, "k", lw=1.5, label="reference")
        ax.plot(*(rotations[3] @ v).T, color="tab:gray", lw=1, label=labels[3])
        ax.plot(*(rotations[index] @ v).T, color="tab:green" if index == 0 else "tab:orange",
                lw=1, label=labels[index])  # fmt: skip
        centre = reference.mean(axis=0)
        span = 0.6
        ax.set_xlim(centre[0] - span, centre[0] + span)
        ax.set_ylim(centre[1] - span, centre[1] + span)
        ax.set_zlim(centre[2] - span, centre[2] + span)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
        ax.set_title(f"modified figure-8 (43 deg): {name} model")
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return _save(fig, path)


def report(summary: dict[str, Any]) -> str:
    """The correlation, the comparison by point count and Table 6.1's analogue."""
    lines = [
        f"seeds: {summary['seeds']}, plant: {summary['plant']}",
        f"Spearman(informative cost, tracking error): {summary['spearman_cost_vs_error']:.2f} "
        f"+- {summary['spearman_spread']:.2f} over seeds (pooled {summary['spearman_pooled']:.2f}"
        f"; thesis target >= 0.6)",
        "points   informative  task   [rad/s^2]   improvement (seed spread)",
    ]
    for n, imp in summary["improvement_by_points"].items():
        e = summary["tracking_error_rad_s2"][n]
        lines.append(f"{n:>6}   {e['informative'][0]:.4f}      {e['task'][0]:.4f}       "
                     f"{100 * imp:5.1f} % ({100 * summary['improvement_spread'][n]:.1f})")
    lines.append(f"mean improvement {100 * summary['improvement_mean']:.1f} % "
                 f"(thesis {100 * THESIS_IMPROVEMENT:.1f} %); median over seeds by points: "
                 + ", ".join(f"{100 * v:.1f} %" for v in
                             summary["improvement_median_by_points"].values()))  # fmt: skip
    lines.append(f"failed models (error above half of no learning's): "
                 f"{summary['failed_models']}")
    g = summary["torque_gain"]
    lines.append(f"smallest learned torque gain along the task (median): informative "
                 f"{g['median']['informative']:.2f}, task {g['median']['task']:.2f}; models "
                 f"below 0.3: {g['below_0.3']}, their mean error {g['error_below_0.3']}, "
                 f"the others' {g['error_above_0.3']}")
    lines.append("reduction vs no learning, modified figure-8 (x, y, z) [%]:")
    for name in ("task", "informative"):
        ours = ", ".join(f"{100 * v:.1f}" for v in summary["generalization"][name])
        thesis = ", ".join(f"{v:.1f}" for v in THESIS_TABLE_6_1[name])
        med = ", ".join(f"{100 * v:.1f}" for v in summary["generalization_median"][name])
        lines.append(f"  {name:12s} {ours}   median over seeds {med}   (thesis {thesis})")
    return "\n".join(lines)
