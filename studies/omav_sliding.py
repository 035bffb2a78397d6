"""Learned variable impedance for aerial sliding (thesis Part C section 4, Figs. 7.5-7.8).

``omnispin study omav-sliding`` trains, per training environment as in the thesis (flat
heterogeneous, steps, rock-like), a teacher on privileged information (CMA-ES over a gain
schedule, on the reward (7.12)) and a student policy distilled from it by DAgger
(:mod:`omnispin.toolbox.sliding.learning`), and evaluates baseline, student and teacher on
*different* surfaces (:mod:`omnispin.toolbox.sliding.surfaces`) against constant-gain
impedance control:

* ``heterogeneous.png`` (Fig. 7.5): whiteboard / sandpaper / whiteboard; pitch and the two
  gains over time; mean tilt on the high-friction patch;
* ``step.png`` (Fig. 7.6): a 2 cm step on a slippery whiteboard; pitch rate, RMS over 2 s
  from the release from the step (the pitch maximum, an event of every controller) and after
  the tip leaves the surface on the step (for those whose tip does);
* ``rock.png`` (Fig. 7.7): the evaluation rock, two trajectories, nine constant-gain
  combinations (low/middle/high translational x angular stiffness) and the policy; RMS
  tangential position error against RMS pitch error, log-log, each point the mean of three
  runs;
* ``policy_io.png`` (Fig. 7.8): inputs and outputs of the rock policy along one trajectory.

Instabilities are counted over randomised rollouts on the evaluation rock. JSON keys are
documented in ``docs/cli.md``. Teachers, policies and each evaluation are written as they
finish (``teacher_KIND.json``, ``policy_KIND.json``, ``section_NAME.json``) and read back
with ``--resume``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omnispin.toolbox.sliding import surfaces  # noqa: E402
from omnispin.toolbox.sliding.controllers import (  # noqa: E402
    ConstantGains,
    ScheduledTeacher,
    StudentPolicy,
)
from omnispin.toolbox.sliding.learning import train_policy  # noqa: E402
from omnispin.toolbox.sliding.params import SlidingParams  # noqa: E402
from omnispin.toolbox.sliding.simulation import (  # noqa: E402
    OBSERVATION,
    Rollout,
    SlidingBatch,
    Trajectory,
    env_vector,
    randomisation_factors,
    randomised_env,
)
from omnispin.toolbox.study_runner import cached_section, check_resume  # noqa: E402

__all__ = [
    "GAIN_LEVELS",
    "CONTROLLERS",
    "RANDOMISED_ROLLOUTS",
    "ROCK_TRAJECTORIES",
    "TITLE",
    "fly_on_common_instances",
    "fly_rollouts",
    "randomised_instances",
    "report",
    "run",
    "spread",
    "step_section",
]

TITLE = "Learned variable impedance for aerial sliding (Figs. 7.5-7.8)"

#: Trajectories on the evaluation rock ("red" and "blue" of Fig. 7.7).
ROCK_TRAJECTORIES = {
    "red": Trajectory(tip_y0=-0.15, tip_z0=1.0, direction=1.0),
    "blue": Trajectory(tip_y0=0.2, tip_z0=4.2, direction=-1.0),
}
#: Low, middle and high stiffness of the nine constant-gain combinations [1/s^2].
GAIN_LEVELS = ("low", "mid", "high")

#: The evaluation step (Fig. 7.6): the foam block from 0.6 m to 1.0 m of the slide [m].
STEP_START, STEP_END = 0.6, 1.0


def _gain_grid(params: SlidingParams) -> dict[str, tuple[float, float]]:
    kt = params.translational_gain_range
    ka = params.angular_gain_range
    levels_t = (kt[0], float(np.sqrt(kt[0] * kt[1])), kt[1])
    levels_a = (ka[0], float(np.sqrt(ka[0] * ka[1])), ka[1])
    return {
        f"kt_{lt}_ka_{la}": (levels_t[i], levels_a[j])
        for i, lt in enumerate(GAIN_LEVELS)
        for j, la in enumerate(GAIN_LEVELS)
    }


class _Mixed:
    """Per-instance controllers in one batch: instance j runs ``blocks[owner[j]]``."""

    def __init__(self, blocks: list, owner: np.ndarray) -> None:
        self.blocks, self.owner = blocks, np.asarray(owner)

    def __call__(self, z: np.ndarray, priv: np.ndarray) -> np.ndarray:
        out = np.zeros((2, z.shape[1]))
        for k, block in enumerate(self.blocks):
            sel = self.owner == k
            if sel.any():
                out[:, sel] = block(z[:, sel], priv[:, sel])
        return out


def fly_rollouts(
    params: SlidingParams, envs: np.ndarray, maps: np.ndarray, seeds: np.ndarray,
    duration: float, blocks: list, owner: np.ndarray,
) -> Rollout:
    """Fly the instances of ``envs`` on ``maps`` for ``duration``, each with its block.

    ``blocks`` are the controllers; ``owner[i]`` is the index of instance ``i``'s block.
    """
    n = envs.shape[1]
    batch = SlidingBatch(params, n)
    steps = int(round(duration / params.control_period))
    return batch.rollout(envs, maps, seeds, steps, _Mixed(blocks, owner))


#: Randomised rollouts per controller (quick, full): the instability count on the rock and the
#: randomised repeats of the sandpaper and step evaluations.
RANDOMISED_ROLLOUTS = {True: 24, False: 48}

#: Controllers of the sandpaper and step evaluations, in their rollouts' column order.
CONTROLLERS = ("baseline", "policy", "teacher")


def randomised_instances(
    params: SlidingParams, trajectories: list[Trajectory], n: int, rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` randomised evaluation instances (:func:`randomised_env`) and their noise seeds.

    Instance ``i`` flies ``trajectories[i % len(trajectories)]``. Every controller is flown on
    the same instances and seeds (common random numbers), so their differences are the
    controllers', not the draws'.
    """
    envs = np.column_stack([randomised_env(params, rng, trajectories[i % len(trajectories)],
                                           training=False) for i in range(n)])  # fmt: skip
    return envs, rng.integers(0, 2**31, size=n)


def fly_on_common_instances(
    params: SlidingParams, envs: np.ndarray, surface_map: np.ndarray, seeds: np.ndarray,
    duration: float, blocks: list,
) -> tuple[Rollout, np.ndarray]:
    """Fly every block on every instance of ``envs``; return the rollout and each column's block.

    Columns ``k n`` to ``(k + 1) n - 1`` are block ``k`` on the ``n`` instances.
    """
    n = envs.shape[1]
    owner = np.repeat(np.arange(len(blocks)), n)
    tiled = np.tile(envs, (1, len(blocks)))
    r = fly_rollouts(params, tiled, np.repeat(surface_map[:, None], tiled.shape[1], axis=1),
                     np.tile(seeds, len(blocks)), duration, blocks, owner)  # fmt: skip
    return r, owner


def _by_controller(value: Callable[[int], Any]) -> dict[str, Any]:
    """``{name: value(k)}`` over :data:`CONTROLLERS`, ``k`` the controller's block index."""
    return {name: value(k) for k, name in enumerate(CONTROLLERS)}


def spread(values: np.ndarray) -> dict[str, float | int | None]:
    """Mean, median, standard deviation, extremes and count of the finite ``values``.

    Examples
    --------
    NaN (an unstable rollout) and infinities are left out; without finite values every
    statistic is ``None``:

    >>> import numpy as np
    >>> s = spread(np.array([3.0, np.nan, 1.0, 2.0, np.inf]))
    >>> s["n"], s["mean"], s["median"], s["min"], s["max"], round(s["std"], 4)
    (3, 2.0, 2.0, 1.0, 3.0, 0.8165)
    >>> empty = spread(np.array([np.nan]))
    >>> empty["n"], empty["mean"], empty["std"]
    (0, None, None)
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": None, "median": None, "std": None, "min": None, "max": None, "n": 0}
    return {"mean": float(np.mean(v)), "median": float(np.median(v)), "std": float(np.std(v)),
            "min": float(np.min(v)), "max": float(np.max(v)), "n": int(v.size)}  # fmt: skip


#: The sandpaper (high friction) of the heterogeneous evaluation, heights above the start [m].
SANDPAPER = (0.8, 1.4)


def sandpaper_tilt(r: Rollout, tip_z0: float) -> np.ndarray:
    """Mean absolute pitch [deg] of each rollout column while its tip is on the sandpaper.

    ``nan`` for an unstable rollout or one whose tip never reaches the patch.
    """
    tip_z = r.series("tip_z")
    on = (tip_z >= tip_z0 + SANDPAPER[0]) & (tip_z < tip_z0 + SANDPAPER[1])
    pitch = np.where(on, np.abs(r.series("pitch")), 0.0)
    count = on.sum(axis=0)
    tilt = np.degrees(pitch.sum(axis=0) / np.maximum(count, 1))
    return np.where(r.alive & (count > 0), tilt, np.nan)


def _heterogeneous(params: SlidingParams, policy: StudentPolicy, teacher: ScheduledTeacher,
                   out_dir: Path, quick: bool, seed: int) -> dict[str, Any]:
    """Fig. 7.5 on the nominal instance, and its tilt over randomised instances."""
    traj = Trajectory(0.0, 1.0, 1.0)
    m = surfaces.heterogeneous_evaluation(traj.tip_z0)
    baseline = ConstantGains(params, *params.translational_gains[0:1], params.angular_gains[1])
    blocks = [baseline, policy, teacher]
    env = env_vector(params, traj, training=False)
    r, _ = fly_on_common_instances(params, env[:, None], m, np.array([1]), 13.0, blocks)
    tilt = {name: float(v) for name, v in zip(CONTROLLERS, sandpaper_tilt(r, traj.tip_z0),
                                               strict=True)}  # fmt: skip
    t = r.series("t")[:, 0]
    tip_z = r.series("tip_z")
    z_lo, z_hi = traj.tip_z0 + SANDPAPER[0], traj.tip_z0 + SANDPAPER[1]
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    on = (tip_z[:, 1] >= z_lo) & (tip_z[:, 1] < z_hi)
    for a in ax:
        a.axvspan(t[on][0], t[on][-1], color="tab:orange", alpha=0.15)
        a.grid(alpha=0.3)
    for j, (name, style) in enumerate(zip(CONTROLLERS, ("--", "-", ":"), strict=True)):
        ax[0].plot(t, np.degrees(r.series("pitch")[:, j]), style, label=name)
        ax[1].plot(t, r.series("k_a")[:, j], style, label=name)
        ax[2].plot(t, r.series("k_t")[:, j], style, label=name)
    ax[0].set_ylabel("pitch [deg]")
    ax[1].set_ylabel("$k_a$ [1/s$^2$]")
    ax[2].set_ylabel("$k_t$ [1/s$^2$]")
    ax[2].set_xlabel("time [s] (shaded: sandpaper, high friction)")
    ax[0].legend()
    ax[0].set_title(
        f"whiteboard ($\\mu$={surfaces.WHITEBOARD_MU}) / sandpaper "
        f"($\\mu$={surfaces.SANDPAPER_MU}) / whiteboard; mean tilt on sandpaper: "
        f"baseline {tilt['baseline']:.2f}°, policy {tilt['policy']:.2f}°", fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(out_dir / "heterogeneous.png", dpi=110)
    plt.close(fig)
    n = RANDOMISED_ROLLOUTS[quick]
    envs, seeds = randomised_instances(params, [traj], n, np.random.default_rng([seed, 1]))
    rr, owner = fly_on_common_instances(params, envs, m, seeds, 13.0, blocks)
    per = sandpaper_tilt(rr, traj.tip_z0).reshape(len(blocks), n)
    with np.errstate(invalid="ignore"):
        ratio = per[1] / per[0]
    return {
        "tilt_deg": tilt,
        "randomised": {
            "rollouts": n,
            "tilt_deg": _by_controller(lambda k: spread(per[k])),
            "unstable": _by_controller(lambda k: int(np.sum(~rr.alive[owner == k]))),
            "tilt_ratio": spread(ratio),
            "ratio_at_most_a_third": int(np.sum(ratio <= 1.0 / 3.0)),
            "factors": randomisation_factors(params, envs),
        },
    }


def step_metrics(r: Rollout, tip_z0: float) -> dict[str, np.ndarray]:
    """The step evaluation's metrics of each rollout column (Fig. 7.6).

    ``pitch_rate_rms_after_release``: RMS pitch rate [rad/s] over 2 s from the pitch maximum,
    the blocked tip's release where the swing back starts (the tip may still touch the
    surface then), an event at the step of every controller; ``release_time_s``.
    ``detached_at_step``: the tip leaves the surface on the step, before the block's far edge
    (whose drop-off is another disturbance); ``pitch_rate_rms_after_detach`` over the 2 s after
    that and ``detach_time_s``, ``nan`` where it stays on. ``max_pitch_deg``,
    ``max_pitch_rate``. Unstable columns are ``nan`` throughout (``detached_at_step`` false).
    """
    t = r.series("t")[:, 0]
    pitch, rate = r.series("pitch"), r.series("pitch_rate")
    tip_z = r.series("tip_z")
    n = pitch.shape[1]
    out = {key: np.full(n, np.nan) for key in (
        "pitch_rate_rms_after_release", "release_time_s", "pitch_rate_rms_after_detach",
        "detach_time_s", "max_pitch_deg", "max_pitch_rate")}  # fmt: skip
    out["detached_at_step"] = np.zeros(n, dtype=bool)
    for j in np.flatnonzero(r.alive):
        k1 = int(np.argmax(np.abs(pitch[:, j])))
        release = (t >= t[k1]) & (t < t[k1] + 2.0)
        out["pitch_rate_rms_after_release"][j] = np.sqrt(np.mean(rate[release, j] ** 2))
        out["release_time_s"][j] = t[k1]
        on_step = ((tip_z[:, j] > tip_z0 + STEP_START - 0.03)
                   & (tip_z[:, j] < tip_z0 + STEP_END - 0.03))  # fmt: skip
        off = on_step & (r.series("penetration")[:, j] < -0.003)
        if off.any():
            k0 = int(np.argmax(off))
            window = (t >= t[k0]) & (t < t[k0] + 2.0)
            out["detached_at_step"][j] = True
            out["pitch_rate_rms_after_detach"][j] = np.sqrt(np.mean(rate[window, j] ** 2))
            out["detach_time_s"][j] = t[k0]
        out["max_pitch_deg"][j] = np.degrees(np.max(np.abs(pitch[:, j])))
        out["max_pitch_rate"][j] = np.max(np.abs(rate[:, j]))
    return out


def _number(value: float | bool) -> float | bool | None:
    """A metric as JSON: ``None`` for ``nan``."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    return None if not np.isfinite(value) else float(value)


def _randomised_step_figure(r: Rollout, owner: np.ndarray, path: Path) -> None:
    """Pitch over time of every randomised step instance, one panel per controller."""
    t = r.series("t")[:, 0]
    pitch = np.degrees(r.series("pitch"))
    fig, ax = plt.subplots(1, len(CONTROLLERS), figsize=(11, 3.8), sharey=True)
    for k, (name, colour) in enumerate(zip(CONTROLLERS, ("C0", "C1", "C2"), strict=True)):
        columns = np.flatnonzero(owner == k)
        for j in columns:
            style = {"color": colour, "lw": 0.7, "alpha": 0.6} if r.alive[j] else {
                "color": "k", "lw": 0.9}  # fmt: skip
            ax[k].plot(t, pitch[:, j], **style)
        lost = int(np.sum(~r.alive[columns]))
        ax[k].set_title(f"{name}: {lost} of {columns.size} unstable (black)", fontsize=9)
        ax[k].set_xlabel("time [s]")
        ax[k].grid(alpha=0.3)
    ax[0].set_ylabel("pitch [deg]")
    ax[0].set_ylim(-20, 70)
    fig.suptitle("2 cm step, randomised instances (the same for every controller)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def step_section(params: SlidingParams, policy: StudentPolicy, teacher: ScheduledTeacher,
                 out_dir: Path, quick: bool = True, seed: int = 0) -> dict[str, Any]:
    """The 2 cm step (Fig. 7.6): baseline, policy and teacher, nominal and randomised.

    The nominal instance gives the figure and the metrics of :func:`step_metrics` per
    controller; ``randomised`` repeats them on :data:`RANDOMISED_ROLLOUTS` randomised
    instances (common random numbers).
    """
    traj = Trajectory(0.0, 1.0, 1.0)
    env = env_vector(params, traj, training=False)
    m = surfaces.step_evaluation(traj.tip_z0, start=STEP_START, length=STEP_END - STEP_START)
    baseline = ConstantGains(params, params.translational_gains[0], params.angular_gains[1])
    blocks = [baseline, policy, teacher]
    r, _ = fly_on_common_instances(params, env[:, None], m, np.array([2]), 12.0, blocks)
    metrics = step_metrics(r, traj.tip_z0)
    out: dict[str, Any] = {
        key: {name: _number(values[j]) for j, name in enumerate(CONTROLLERS)}
        for key, values in metrics.items()
    }
    t = r.series("t")[:, 0]
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for j, (name, style, colour) in enumerate(zip(CONTROLLERS, ("--", "-", ":"),
                                                  ("C0", "C1", "C2"), strict=True)):  # fmt: skip
        q = r.series("pitch_rate")[:, j]
        if metrics["detached_at_step"][j]:
            k0 = metrics["detach_time_s"][j]
            ax[1].axvspan(k0, k0 + 2.0, color="gold" if j else "grey", alpha=0.15)
        ax[0].plot(t, np.degrees(r.series("pitch")[:, j]), style, color=colour, label=name)
        ax[1].plot(t, q, style, color=colour, label=name)
        ax[1].axvline(metrics["release_time_s"][j], color=colour, lw=0.8, alpha=0.7)
        ax[2].plot(t, r.series("k_a")[:, j], style, color=colour, label=f"$k_a$ {name}")
        ax[2].plot(t, 5 * r.series("k_t")[:, j], style, color=colour, lw=0.7,
                   label=f"5 $k_t$ {name}")  # fmt: skip
    ax[0].set_ylabel("pitch [deg]")
    ax[1].set_ylabel("pitch rate [rad/s]")
    ax[2].set_ylabel("stiffness [1/s$^2$]")
    ax[2].set_xlabel("time [s] (lines: the release, at the pitch maximum; shaded: 2 s after "
                     "the tip leaves the surface on the step)", fontsize=9)
    ax[0].legend()
    ax[2].legend(fontsize=7, ncol=2)
    rel = out["pitch_rate_rms_after_release"]
    detached = ", ".join(name for name, d in out["detached_at_step"].items() if d) or "none"
    ax[0].set_title(
        f"2 cm step on a slippery whiteboard; pitch-rate RMS over 2 s from the release: "
        f"baseline {rel['baseline']:.3f}, policy {rel['policy']:.3f} rad/s\n(tip leaves the "
        f"surface on the step: {detached})", fontsize=9,
    )
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_dir / "step.png", dpi=110)
    plt.close(fig)
    n = RANDOMISED_ROLLOUTS[quick]
    envs, seeds = randomised_instances(params, [traj], n, np.random.default_rng([seed, 2]))
    rr, owner = fly_on_common_instances(params, envs, m, seeds, 12.0, blocks)
    per = {key: v.reshape(len(blocks), n) for key, v in step_metrics(rr, traj.tip_z0).items()}
    release = per["pitch_rate_rms_after_release"]
    _randomised_step_figure(rr, owner, out_dir / "step_randomised.png")
    out["randomised"] = {
        "rollouts": n,
        **{key: _by_controller(lambda k, key=key: spread(per[key][k])) for key in (
            "pitch_rate_rms_after_release", "pitch_rate_rms_after_detach", "max_pitch_deg")},
        "detached_at_step": _by_controller(lambda k: int(per["detached_at_step"][k].sum())),
        "unstable": _by_controller(lambda k: int(np.sum(~rr.alive[owner == k]))),
        "unstable_instances": _by_controller(
            lambda k: [int(i) for i in np.flatnonzero(~rr.alive[owner == k])]),
        "factors": randomisation_factors(params, envs),
        "policy_below_baseline": int(np.sum(release[1] < release[0])),
        "policy_minus_baseline": spread(release[1] - release[0]),
    }
    return out


def _tracking(r: Rollout, params: SlidingParams) -> tuple[np.ndarray, np.ndarray]:
    """RMS tangential position error [m] and RMS pitch error [rad] while sliding."""
    t = r.series("t")[:, 0]
    sliding = t > params.approach_time + params.settle_time
    e_pos = np.sqrt(np.mean(r.series("e_slide")[sliding] ** 2
                            + r.series("e_lateral")[sliding] ** 2, axis=0))
    e_pitch = np.sqrt(np.mean(r.series("pitch_error")[sliding] ** 2, axis=0))
    return e_pos, e_pitch


def _rock(params: SlidingParams, policy: StudentPolicy, teacher: ScheduledTeacher,
          out_dir: Path, quick: bool, seed: int) -> dict[str, Any]:
    grid = _gain_grid(params)
    blocks = [ConstantGains(params, kt, ka) for kt, ka in grid.values()] + [policy, teacher]
    names = [*grid, "policy", "teacher"]
    i_policy = names.index("policy")
    m = surfaces.rock_evaluation()
    duration = params.approach_time + params.settle_time + 15.0
    envs, owner, traj_of, seeds = [], [], [], []
    for name, traj in ROCK_TRAJECTORIES.items():
        for k in range(len(blocks)):
            for run in range(3):
                envs.append(env_vector(params, traj, training=False))
                owner.append(k)
                traj_of.append(name)
                seeds.append(run)  # the same noise for every controller
    envs = np.column_stack(envs)
    r = fly_rollouts(params, envs, np.repeat(m[:, None], envs.shape[1], axis=1), np.array(seeds),
                     duration, blocks, np.array(owner))
    e_pos, e_pitch = _tracking(r, params)
    traj_of = np.array(traj_of)
    owner = np.array(owner)
    points: dict[str, dict[str, list[float]]] = {}
    for tname in ROCK_TRAJECTORIES:
        points[tname] = {}
        for k, cname in enumerate(names):
            sel = (traj_of == tname) & (owner == k)
            stable = bool(r.alive[sel].all())
            points[tname][cname] = [float(np.mean(e_pos[sel])), float(np.mean(e_pitch[sel])),
                                    stable]
    dominates = all(
        points[t]["policy"][0] < points[t][c][0] and points[t]["policy"][1] < points[t][c][1]
        for t in points for c in grid
    )
    # the best constant gains per axis, and the policy's and teacher's errors relative to them
    best = {
        t: [min(points[t][c][axis] for c in grid) for axis in (0, 1)] for t in points
    }
    relative = {
        t: {who: [points[t][who][axis] / best[t][axis] for axis in (0, 1)]
            for who in ("policy", "teacher")}
        for t in points
    }  # fmt: skip
    # Fig. 7.8: policy inputs and outputs along the red trajectory (first run)
    j = int(np.flatnonzero((traj_of == "red") & (owner == i_policy))[0])
    t = r.series("t")[:, 0]
    fig, ax = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    ax[0].plot(t, r.z[:, j, OBSERVATION.index("pitch_error")], label="pitch error [rad]")
    ax[0].plot(t, r.z[:, j, OBSERVATION.index("pitch_rate_f")], label="filtered pitch rate "
               "[rad/s]")
    ax[1].plot(t, r.z[:, j, OBSERVATION.index("normal_f")], label="normal force [N]")
    ax[1].plot(t, r.z[:, j, OBSERVATION.index("friction_f")], label="friction force [N]")
    ax[2].plot(t, r.z[:, j, OBSERVATION.index("position_error_slide")],
               label="position error, sliding [m]")
    ax[2].plot(t, r.z[:, j, OBSERVATION.index("velocity_slide")], label="velocity, sliding "
               "[m/s]")
    ax[3].plot(t, r.series("k_a")[:, j], label="$k_a$")
    ax[3].plot(t, 5 * r.series("k_t")[:, j], label="5 $k_t$")
    ax[3].set_ylabel("stiffness [1/s$^2$]")
    ax[3].set_xlabel("time [s]")
    for a in ax:
        a.legend(fontsize=7, loc="upper left")
        a.grid(alpha=0.3)
    ax[0].set_title("Rock policy on the evaluation rock (red trajectory): inputs and outputs",
                    fontsize=9)
    fig.tight_layout()
    fig.savefig(out_dir / "policy_io.png", dpi=110)
    plt.close(fig)
    # Fig. 7.7
    fig, ax = plt.subplots(figsize=(7, 6))
    colours = {"red": "tab:red", "blue": "tab:blue"}
    for tname, pts in points.items():
        for cname, (ep, ea, stable) in pts.items():
            marker = {"policy": "*", "teacher": "P"}.get(cname, "o" if stable else "x")
            size = {"policy": 200, "teacher": 90}.get(cname, 40)
            ax.scatter(ep, np.degrees(ea), color=colours[tname], marker=marker, s=size,
                       edgecolors="k" if cname == "teacher" else "none", zorder=3)
            if cname not in ("policy", "teacher"):
                label = cname.replace("kt_", "$k_t$ ").replace("_ka_", ", $k_a$ ")
                ax.annotate(label, (ep, np.degrees(ea)), fontsize=6, alpha=0.7)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("RMS tangential position error [m]")
    ax.set_ylabel("RMS pitch error [deg]")
    ax.set_title("Evaluation rock, red and blue trajectories: nine constant gains\n"
                 "(o; x unstable), the policy (*) and its teacher (+)", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out_dir / "rock.png", dpi=110)
    plt.close(fig)
    # instabilities over randomised rollouts, every controller on the same instances
    n_roll = RANDOMISED_ROLLOUTS[quick]
    envs, seeds = randomised_instances(params, list(ROCK_TRAJECTORIES.values()), n_roll,
                                       np.random.default_rng([seed, 3]))  # fmt: skip
    rr, owner = fly_on_common_instances(params, envs, m, seeds, duration, blocks)
    failed = {c: [int(i) for i in np.flatnonzero(~rr.alive[owner == k])]
              for k, c in enumerate(names)}  # fmt: skip
    unstable = {c: len(v) for c, v in failed.items()}
    return {
        "points": points,
        "dominates_constant_gains": dominates,
        "best_constant": best,
        "relative_to_best_constant": relative,
        "instabilities": {"policy": unstable.pop("policy"), "rollouts": n_roll,
                          "teacher": unstable.pop("teacher"), "baseline": unstable},
        "gains": {c: list(v) for c, v in grid.items()},
        "unstable_instances": failed,
        "instance_factors": randomisation_factors(params, envs),
    }


def run(out_dir: Path, quick: bool = False, progress: bool = True, seed: int = 0,
        resume: bool = False) -> dict[str, Any]:
    """Train the three policies, run the four evaluations, write figures; return the summary."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    params = SlidingParams.reference()
    check_resume(out_dir, {"quick": quick, "seed": seed}, resume)
    policies, teachers, training = {}, {}, {}
    reused = resume
    for kind in ("flat", "step", "rock"):
        policies[kind], training[kind], loaded = train_policy(
            params, out_dir, kind, quick, resume, seed, progress
        )
        reused &= loaded
        schedule = training[kind]["teacher_search"]["schedule"]
        teachers[kind] = ScheduledTeacher(params, np.array(list(schedule.values())))
    # an evaluation is read back only if it was made with the policies read back
    sandpaper = cached_section(out_dir / "section_heterogeneous.json", reused, lambda: (
        _heterogeneous(params, policies["flat"], teachers["flat"], out_dir, quick, seed)),
        newest_key="randomised")
    step = cached_section(out_dir / "section_step.json", reused, lambda: step_section(
        params, policies["step"], teachers["step"], out_dir, quick, seed),
        newest_key="randomised")
    rock = cached_section(out_dir / "section_rock.json", reused, lambda: _rock(
        params, policies["rock"], teachers["rock"], out_dir, quick, seed),
        newest_key="instance_factors")
    tilt = sandpaper["tilt_deg"]
    summary = {
        "tilt_deg": tilt,
        "tilt_ratio": tilt["policy"] / tilt["baseline"],
        "tilt_deg_randomised": sandpaper["randomised"],
        "dominates_constant_gains": rock["dominates_constant_gains"],
        "instabilities": rock["instabilities"],
        "step": step,
        "rock": {"points": rock["points"], "gains": rock["gains"],
                 "best_constant": rock["best_constant"],
                 "relative_to_best_constant": rock["relative_to_best_constant"],
                 "unstable_instances": rock["unstable_instances"],
                 "instance_factors": rock["instance_factors"]},
        "training": training,
        "figures": [str(out_dir / f) for f in
                    ("heterogeneous.png", "step.png", "step_randomised.png", "rock.png",
                     "policy_io.png")],
    }
    (out_dir / "results.json").write_text(json.dumps(summary, indent=2))
    return summary


def _rate(value: float | None) -> str:
    return "no detachment" if value is None else f"{value:.3f} rad/s"


def _mean(stats: dict[str, Any]) -> str:
    """``mean (std)`` of a :func:`spread`, ``-`` if it has no values."""
    if not stats["n"]:
        return "-"
    return f"{stats['mean']:.3g} (std {stats['std']:.2g})"


def report(summary: dict[str, Any]) -> str:
    """Readable result: the four claims of section 4 with the measured numbers."""
    t = summary["tilt_deg"]
    s = summary["step"]["pitch_rate_rms_after_detach"]
    rel = summary["step"]["pitch_rate_rms_after_release"]
    inst = summary["instabilities"]
    tr = summary["tilt_deg_randomised"]
    sr = summary["step"]["randomised"]
    rr = sr["pitch_rate_rms_after_release"]
    lines = [
        f"high-friction patch, mean tilt: baseline {t['baseline']:.2f} deg, policy "
        f"{t['policy']:.2f} deg (ratio {summary['tilt_ratio']:.2f}; thesis 4.9 -> 1.3); over "
        f"{tr['rollouts']} randomised instances: baseline {_mean(tr['tilt_deg']['baseline'])}, "
        f"policy {_mean(tr['tilt_deg']['policy'])} deg, ratio at most 1/3 in "
        f"{tr['ratio_at_most_a_third']}",
        f"2 cm step, pitch-rate RMS from the release: baseline {rel['baseline']:.3f}, policy "
        f"{rel['policy']:.3f} rad/s; after detaching on the step: baseline "
        f"{_rate(s['baseline'])}, policy {_rate(s['policy'])}; over {sr['rollouts']} "
        f"randomised instances: baseline {_mean(rr['baseline'])}, policy "
        f"{_mean(rr['policy'])} rad/s, policy below baseline in {sr['policy_below_baseline']}",
        f"rock: policy below and left of all nine constant gains on both trajectories: "
        f"{summary['dominates_constant_gains']}; policy / best constant (position, pitch): "
        + ", ".join(f"{k} {v['policy'][0]:.2f}, {v['policy'][1]:.2f}"
                    for k, v in summary["rock"]["relative_to_best_constant"].items()),
        f"instabilities in {inst['rollouts']} randomised rollouts: policy {inst['policy']}, "
        + ", ".join(f"{k} {v}" for k, v in inst["baseline"].items()),
    ]
    return "\n".join(lines)
