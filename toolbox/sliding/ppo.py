"""Refinement of the student policy with PPO (thesis Part C section 3.5), the ``[rl]`` extra.

The thesis trains its policy with proximal policy optimisation (PPO) on the reward (7.12),
the step policy by a curriculum of 1 cm steps, then 2 cm. Here PPO refines the distilled
student (:func:`omnispin.toolbox.sliding.learning.train_student`): the actor of a
Stable-Baselines3 PPO has the student's architecture (:mod:`omnispin.symbolic.policy`:
6-32-32-32-2, leaky ReLU, sigmoid), its fixed input normalisation and its weights; the
Gaussian's mean is the sigmoid output, so the deterministic action is the student's. After
training, the actor's weights are written back into a
:class:`~omnispin.toolbox.sliding.controllers.StudentPolicy`, so the CasADi and C export and the
compiled simulator use the refined policy unchanged.

Stable-Baselines3 and PyTorch are imported when a function of this module is called, not when
it is imported: the default install does not carry them (``pip install -e '.[rl]'``, see
``docs/sliding.md``).
"""

from __future__ import annotations

import functools
import importlib.util
from typing import TYPE_CHECKING, Any

import numpy as np
from omnispin.symbolic.errors import MissingExtraError
from omnispin.symbolic.policy import LEAKY_SLOPE
from omnispin.toolbox.sliding.controllers import StudentPolicy
from omnispin.toolbox.sliding.params import SlidingParams

if TYPE_CHECKING:
    from omnispin.toolbox.sliding.gym import SlidingVectorEnv

__all__ = [
    "PPO_SETTINGS",
    "RL_EXTRA_MESSAGE",
    "actor_critic",
    "refine_with_ppo",
    "require_rl_extra",
    "sb3_vec_env",
    "student_from_actor",
]

#: PPO settings of :func:`refine_with_ppo` (Stable-Baselines3 names). A small learning rate
#: and exploration noise, since training starts from a policy that already works.
PPO_SETTINGS: dict[str, Any] = {
    "learning_rate": 1e-4,
    "n_steps": 128,
    "batch_size": 1024,
    "n_epochs": 5,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.1,
    "ent_coef": 0.0,
    "max_grad_norm": 0.5,
}
#: Standard deviation of the exploration noise at the start (normalised gains in [0, 1]).
INITIAL_STD = 0.05
#: Hidden layers of the value function (not deployed).
VALUE_HIDDEN = (64, 64)


#: What :class:`~omnispin.symbolic.errors.MissingExtraError` says without the ``[rl]`` extra.
RL_EXTRA_MESSAGE = ("PPO refinement needs the optional extra: pip install -e '.[rl]' "
                    "(on a CPU machine install torch==2.13.0 first, see docs/sliding.md)")


def require_rl_extra() -> None:
    """Raise :class:`~omnispin.symbolic.errors.MissingExtraError` without the ``[rl]`` extra.

    Checks that Stable-Baselines3 and PyTorch are installed without importing them, so a
    study can refuse before its training rather than after it.

    Examples
    --------
    Without the extra, as in the default install (simulated here, so that the example does
    not depend on what is installed), it refuses with an ``ImportError`` whose message says
    how to install the extra:

    >>> from unittest import mock
    >>> with mock.patch("importlib.util.find_spec", return_value=None):  # nothing installed
    ...     require_rl_extra()
    Traceback (most recent call last):
    ...
    omnispin.symbolic.errors.MissingExtraError: PPO refinement needs the optional extra:
    pip install -e '.[rl]' (on a CPU machine install torch==2.13.0 first, see docs/sliding.md)
    """
    if any(importlib.util.find_spec(name) is None for name in ("stable_baselines3", "torch")):
        raise MissingExtraError(RL_EXTRA_MESSAGE)


@functools.cache
def _sb3() -> dict[str, Any]:
    """Stable-Baselines3 and PyTorch, and the classes built on them (imported on first use)."""
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.logger import Logger
        from stable_baselines3.common.policies import ActorCriticPolicy
        from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
        from stable_baselines3.common.vec_env import VecEnv, VecNormalize
    except ImportError as err:  # pragma: no cover - depends on the install
        raise MissingExtraError(RL_EXTRA_MESSAGE) from err

    class Normalise(BaseFeaturesExtractor):
        """The student's fixed input normalisation ``(z - z_mean) / z_scale``."""

        def __init__(self, observation_space, z_mean: list[float], z_scale: list[float]):
            super().__init__(observation_space, features_dim=len(z_mean))
            self.register_buffer("z_mean", torch.as_tensor(z_mean, dtype=torch.float32))
            self.register_buffer("z_scale", torch.as_tensor(z_scale, dtype=torch.float32))

        def forward(self, obs):
            return (obs - self.z_mean) / self.z_scale

    class LeakyReLU(torch.nn.LeakyReLU):
        """The student's activation (:data:`omnispin.symbolic.policy.LEAKY_SLOPE`)."""

        def __init__(self) -> None:
            super().__init__(LEAKY_SLOPE)

    class SigmoidPolicy(ActorCriticPolicy):
        """Actor-critic whose Gaussian mean is the sigmoid of the actor's last layer."""

        def _get_action_dist_from_latent(self, latent_pi):
            mean = torch.sigmoid(self.action_net(latent_pi))
            return self.action_dist.proba_distribution(mean, self.log_std)

    class SlidingVecEnv(VecEnv):
        """A :class:`~omnispin.toolbox.sliding.gym.SlidingVectorEnv` as an SB3 VecEnv."""

        def __init__(self, env) -> None:
            self.env = env
            self.render_mode = None
            super().__init__(env.num_envs, env.single_observation_space,
                             env.single_action_space)
            self._actions = None

        def reset(self):
            seed = self._seeds[0]
            obs, _ = self.env.reset(seed=seed)
            self._reset_seeds()
            return obs.astype(np.float32)

        def step_async(self, actions) -> None:
            self._actions = np.asarray(actions, dtype=float)

        def step_wait(self):
            obs, reward, terminated, truncated, info = self.env.step(self._actions)
            done = terminated | truncated
            infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
            for j in np.flatnonzero(done):
                infos[j]["terminal_observation"] = info["final_obs"][j].astype(np.float32)
                infos[j]["TimeLimit.truncated"] = bool(truncated[j])
            return obs.astype(np.float32), reward.astype(np.float32), done, infos

        def close(self) -> None:
            """Nothing to close."""

        def get_attr(self, attr_name, indices=None):
            return [getattr(self, attr_name, None)] * len(self._indices(indices))

        def set_attr(self, attr_name, value, indices=None) -> None:
            setattr(self, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            raise NotImplementedError(f"{method_name}: the instances share one batch")

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._indices(indices))

        def _indices(self, indices) -> list[int]:
            if indices is None:
                return list(range(self.num_envs))
            return [indices] if isinstance(indices, int) else list(indices)

    return {"torch": torch, "PPO": PPO, "VecNormalize": VecNormalize, "Logger": Logger,
            "Normalise": Normalise, "LeakyReLU": LeakyReLU, "SigmoidPolicy": SigmoidPolicy,
            "SlidingVecEnv": SlidingVecEnv}


def sb3_vec_env(env: SlidingVectorEnv) -> Any:
    """A :class:`~omnispin.toolbox.sliding.gym.SlidingVectorEnv` as an SB3 ``VecEnv``.

    The environment must use same-step autoreset; observations are float32, a finished
    instance's last observation is its info's ``terminal_observation``.
    """
    from gymnasium.vector import AutoresetMode

    if env.metadata["autoreset_mode"] != AutoresetMode.SAME_STEP:
        raise ValueError("env.autoreset_mode must be AutoresetMode.SAME_STEP for SB3")
    return _sb3()["SlidingVecEnv"](env)


def actor_critic(student: StudentPolicy, env: Any, seed: int = 0, **settings: Any) -> Any:
    """An SB3 PPO on ``env`` (an SB3 VecEnv) whose actor is ``student``.

    The actor network has the student's layers and weights and its input normalisation; the
    value function (:data:`VALUE_HIDDEN`) starts from SB3's initialisation. ``settings``
    override :data:`PPO_SETTINGS`.
    """
    lib = _sb3()
    torch = lib["torch"]
    kwargs = PPO_SETTINGS | settings
    model = lib["PPO"](
        lib["SigmoidPolicy"], env, seed=seed, device="cpu", verbose=0,
        policy_kwargs={
            "net_arch": {"pi": list(student.hidden), "vf": list(VALUE_HIDDEN)},
            "activation_fn": lib["LeakyReLU"],
            "features_extractor_class": lib["Normalise"],
            "features_extractor_kwargs": {"z_mean": student.z_mean.tolist(),
                                          "z_scale": student.z_scale.tolist()},
            "log_std_init": float(np.log(INITIAL_STD)),
        },
        **kwargs,
    )
    # a logger without outputs: SB3's default, built in ``learn``, creates an empty
    # ``SB3-<date>`` folder in the temporary directory for every model even with verbose=0
    model.set_logger(lib["Logger"](folder=None, output_formats=[]))
    linears = _actor_layers(model.policy)
    if len(linears) != len(student.layers):
        raise ValueError(f"the actor has {len(linears)} layers, the student {len(student.layers)}")
    with torch.no_grad():
        for linear, (w, b) in zip(linears, student.layers, strict=True):
            linear.weight.copy_(torch.as_tensor(w))
            linear.bias.copy_(torch.as_tensor(b))
    return model


def _actor_layers(policy) -> list[Any]:
    """The actor's linear layers in order (hidden layers, then the output layer)."""
    torch = _sb3()["torch"]
    hidden = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    return [*hidden, policy.action_net]


def student_from_actor(model: Any, student: StudentPolicy) -> StudentPolicy:
    """The actor's current weights as a :class:`StudentPolicy` (``student``'s normalisation)."""
    parts = []
    for linear in _actor_layers(model.policy):
        w = linear.weight.detach().cpu().double().numpy()
        parts += [w.ravel(order="F"), linear.bias.detach().cpu().double().numpy()]
    return StudentPolicy(np.concatenate(parts), student.z_mean, student.z_scale, student.hidden)


def refine_with_ppo(
    student: StudentPolicy,
    params: SlidingParams | None = None,
    kind: str = "step",
    curriculum: tuple[int, ...] = (1, 2),
    timesteps: int = 50_000,
    num_envs: int = 32,
    duration: float | None = None,
    critic_warmup: int = 0,
    seed: int = 0,
    history: list[dict[str, float]] | None = None,
    threads: int = 1,
    **settings: Any,
) -> StudentPolicy:
    """Refine ``student`` by PPO on :class:`~omnispin.toolbox.sliding.gym.SlidingVectorEnv`.

    Parameters
    ----------
    student
        The distilled policy; the actor starts from its weights.
    params
        Sliding parameters (default: the shipped reference).
    kind
        Training surfaces (``"flat"``, ``"step"``, ``"rock"``).
    curriculum
        Scenario iteration of each training stage (``kind="step"``: 1 for 1 cm steps, 2 for
        2 cm, the thesis's curriculum); an instance draws the stage's surfaces at its next
        episode.
    timesteps
        Environment steps (instances x control periods) per stage.
    num_envs
        Instances stepped together.
    duration
        Episode length [s] (default approach + settle + slide).
    critic_warmup
        Environment steps before the first stage in which only the value function learns
        (the actor frozen), so that the first policy updates use a fitted baseline.
    seed
        Seed of the scenarios, the noise and PyTorch.
    history
        If given, one record per PPO update is appended: the stage, the timesteps so far and
        the mean reward per step of the update's rollout (unnormalised, (7.12)).
    threads
        PyTorch's intra-op threads for the run (restored afterwards); one is fastest for
        these small networks (with more, each 32-unit layer waits on the other threads).
    settings
        Overrides of :data:`PPO_SETTINGS`.

    Returns
    -------
    StudentPolicy
        The refined weights with the student's normalisation.
    """
    if timesteps < 1 or num_envs < 1 or critic_warmup < 0 or threads < 1:
        raise ValueError("timesteps, num_envs and threads must be >= 1, critic_warmup >= 0")
    if not curriculum:
        raise ValueError("curriculum needs at least one stage")
    torch = _sb3()["torch"]
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        return _refine(student, params, kind, curriculum, timesteps, num_envs, duration,
                       critic_warmup, seed, history, settings)
    finally:
        torch.set_num_threads(previous)


def _refine(student, params, kind, curriculum, timesteps, num_envs, duration, critic_warmup,
            seed, history, settings) -> StudentPolicy:
    """:func:`refine_with_ppo` with PyTorch's threads set."""
    from gymnasium.vector import AutoresetMode
    from omnispin.toolbox.sliding.gym import SlidingVectorEnv
    from stable_baselines3.common.callbacks import BaseCallback

    lib = _sb3()
    lib["torch"].manual_seed(seed)
    gym_env = SlidingVectorEnv(
        num_envs, kind, params, duration, curriculum=curriculum[0],
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    vec = lib["VecNormalize"](sb3_vec_env(gym_env), norm_obs=False, norm_reward=True,
                              gamma=(PPO_SETTINGS | settings)["gamma"])
    model = actor_critic(student, vec, seed=seed, **settings)
    stage_of = {"stage": -1}

    class Record(BaseCallback):
        """Mean unnormalised reward per step of each rollout into ``history``."""

        def _on_rollout_start(self) -> None:
            self.total, self.count = 0.0, 0

        def _on_step(self) -> bool:
            self.total += float(np.sum(vec.get_original_reward()))
            self.count += num_envs
            return True

        def _on_rollout_end(self) -> None:
            if history is not None:
                history.append({"stage": stage_of["stage"], "timesteps": self.num_timesteps,
                                "reward": self.total / max(self.count, 1)})

    actor = [*model.policy.mlp_extractor.policy_net.parameters(),
             *model.policy.action_net.parameters(), model.policy.log_std]
    first = True
    if critic_warmup:
        for p in actor:
            p.requires_grad_(False)
        model.learn(critic_warmup, callback=Record(), reset_num_timesteps=True)
        for p in actor:
            p.requires_grad_(True)
        first = False
    for stage, level in enumerate(curriculum):
        gym_env.curriculum = level
        stage_of["stage"] = stage
        model.learn(timesteps, callback=Record(), reset_num_timesteps=first)
        first = False
    return student_from_actor(model, student)
