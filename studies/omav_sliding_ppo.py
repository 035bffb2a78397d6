"""PPO refinement of the step policy (thesis Part C section 3.5), the ``[rl]`` extra.

``omnispin study omav-sliding-ppo`` trains the step teacher and student exactly as
``omnispin study omav-sliding`` does (:mod:`omnispin.studies.omav_sliding`, same settings and
seed, so the same files), refines the student by PPO on the reward (7.12) with the thesis's
curriculum of 1 cm, then 2 cm steps (:func:`omnispin.toolbox.sliding.ppo.refine_with_ppo`),
and evaluates the distilled and the refined policy with that study's step evaluation (Fig. 7.6:
a 2 cm step on a slippery whiteboard, pitch-rate RMS over the 2 s after the tip leaves the
step).
Needs Stable-Baselines3 and PyTorch (``pip install -e '.[rl]'``, ``docs/sliding.md``); they
are imported when the study runs, not when this module is imported.

Files: ``teacher_step.json``, ``policy_step.json``, ``training_step.json`` (as in
``omav-sliding``), ``policy_step_ppo.json`` (the refined student), ``ppo_step.json`` (the
refinement record), ``distilled/step.png`` and ``refined/step.png``. ``--resume`` reads the
finished files back.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.studies.omav_sliding import fly_rollouts, step_section
from omnispin.toolbox.sliding.controllers import ConstantGains, ScheduledTeacher, StudentPolicy
from omnispin.toolbox.sliding.learning import scenarios, train_policy
from omnispin.toolbox.sliding.params import SlidingParams
from omnispin.toolbox.study_runner import check_resume

__all__ = ["PPO_RUN", "REWARD_INSTANCES", "TITLE", "report", "run"]

TITLE = "PPO refinement of the step policy (section 3.5, Fig. 7.6)"

#: Settings of :func:`~omnispin.toolbox.sliding.ppo.refine_with_ppo` (quick, full):
#: environment steps per curriculum stage (1 cm, then 2 cm) and of the critic's warm-up.
PPO_RUN: dict[bool, dict[str, int]] = {
    True: {"timesteps": 102_400, "critic_warmup": 16_384, "num_envs": 32},
    False: {"timesteps": 1_024_000, "critic_warmup": 65_536, "num_envs": 64},
}
#: Fresh 2 cm training instances on which the reward (7.12) of each policy is compared.
REWARD_INSTANCES = {True: 32, False: 64}


def _training_reward(params: SlidingParams, blocks: dict[str, Any], n: int, seed: int
                     ) -> dict[str, dict[str, Any]]:
    """Mean reward (7.12) per step after the approach on ``n`` fresh 2 cm training instances.

    Every controller runs on the same instances and noise (common random numbers); an
    unstable rollout is counted and left out of the mean.
    """
    rng = np.random.default_rng(seed + 10_000)  # not the seeds of training
    envs, maps = scenarios(params, "step", n, rng, 2)
    seeds = rng.integers(0, 2**31, n)
    k = len(blocks)
    duration = params.approach_time + params.settle_time + params.slide_time
    r = fly_rollouts(params, np.tile(envs, k), np.tile(maps, k), np.tile(seeds, k), duration,
                     list(blocks.values()), np.repeat(np.arange(k), n))
    start = int(round(params.approach_time / params.control_period))
    reward = r.series("reward")[start:]
    out: dict[str, dict[str, Any]] = {}
    for j, name in enumerate(blocks):
        sel = np.arange(j * n, (j + 1) * n)
        stable = sel[r.alive[sel]]
        out[name] = {"mean_reward": float(np.mean(reward[:, stable])) if stable.size else None,
                     "unstable": int(n - stable.size),
                     "unstable_instances": np.flatnonzero(~r.alive[sel]).tolist()}
    return out


def run(out_dir: Path, quick: bool = False, progress: bool = True, seed: int = 0,
        resume: bool = False) -> dict[str, Any]:
    """Train, refine and evaluate the step policy; return the summary."""
    from omnispin.toolbox.sliding.ppo import refine_with_ppo, require_rl_extra

    require_rl_extra()  # before the training, not after it
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    params = SlidingParams.reference()
    check_resume(out_dir, {"quick": quick, "seed": seed}, resume)
    student, training, _ = train_policy(params, out_dir, "step", quick, resume, seed, progress)
    schedule = training["teacher_search"]["schedule"]
    teacher = ScheduledTeacher(params, np.array(list(schedule.values())))
    refined_path, record_path = out_dir / "policy_step_ppo.json", out_dir / "ppo_step.json"
    if resume and refined_path.exists() and record_path.exists():
        refined = StudentPolicy.load(refined_path)
        record = json.loads(record_path.read_text())
    else:
        history: list[dict[str, float]] = []
        start = time.perf_counter()
        refined = refine_with_ppo(student, params, "step", curriculum=(1, 2), seed=seed,
                                  history=history, **PPO_RUN[quick])
        record = {"seconds": time.perf_counter() - start, "settings": PPO_RUN[quick],
                  "curriculum": [1, 2], "history": history}
        refined.save(refined_path)
        record_path.write_text(json.dumps(record, indent=2))
    # the baseline of the step evaluation (the same constant gains)
    baseline = ConstantGains(params, params.translational_gains[0], params.angular_gains[1])
    evaluations = {}
    for name, policy in (("distilled", student), ("refined", refined)):
        (out_dir / name).mkdir(exist_ok=True)
        evaluations[name] = step_section(params, policy, teacher, out_dir / name, quick, seed)
    metrics = ("pitch_rate_rms_after_detach", "detach_time_s", "detached_at_step",
               "max_pitch_deg", "pitch_rate_rms_after_release", "max_pitch_rate")
    step = {
        key: {"baseline": evaluations["distilled"][key]["baseline"],
              "teacher": evaluations["distilled"][key]["teacher"],
              "distilled": evaluations["distilled"][key]["policy"],
              "refined": evaluations["refined"][key]["policy"]}
        for key in metrics
    }
    summary = {
        "step": step,
        "step_randomised": {name: e["randomised"] for name, e in evaluations.items()},
        "training_reward": _training_reward(
            params, {"distilled": student, "refined": refined, "teacher": teacher,
                     "baseline": baseline}, REWARD_INSTANCES[quick], seed),
        "ppo": record,
        "weight_change": float(np.linalg.norm(refined.theta - student.theta)
                               / np.linalg.norm(student.theta)),
        "figures": [str(out_dir / name / figure) for name in evaluations
                    for figure in ("step.png", "step_randomised.png")],
    }
    (out_dir / "results.json").write_text(json.dumps(summary, indent=2))
    return summary


def report(summary: dict[str, Any]) -> str:
    """Readable result: the step metric before and after the refinement."""
    s = summary["step"]["pitch_rate_rms_after_release"]
    p = summary["ppo"]
    w = summary["training_reward"]
    return (
        f"2 cm step, pitch-rate RMS from the release [rad/s]: baseline {s['baseline']:.3f}, "
        f"distilled {s['distilled']:.3f}, PPO-refined {s['refined']:.3f}, teacher "
        f"{s['teacher']:.3f}\n2 cm training instances, mean reward (7.12) per step after the "
        f"approach (unstable rollouts): "
        + ", ".join(f"{k} {v['mean_reward'] or float('nan'):.3f} ({v['unstable']})"
                    for k, v in w.items())
        + f"\nPPO: {p['settings']['timesteps']} steps per stage (1 cm, 2 cm), "
        f"{p['seconds']:.0f} s; weights moved by {summary['weight_change']:.2%} (relative norm)"
    )
