"""The batched sliding simulation as a gymnasium vector environment (for RL libraries).

:class:`SlidingVectorEnv` steps ``num_envs`` instances together through one compiled step
Function (:class:`omnispin.toolbox.sliding.simulation.SlidingBatch`). Observation: the six
measurements of section 4.1 (:data:`~omnispin.toolbox.sliding.simulation.OBSERVATION`);
action: the normalised gains ``pi`` in [0, 1]^2 of (7.6); reward (7.12). An episode is one
sliding task (approach, contact, slide); it is truncated at its duration and terminated when
the vehicle becomes unstable (pitch beyond 60 degrees or a non-finite state). Finished
instances restart with a new randomised scenario, drawn by
:func:`omnispin.toolbox.sliding.learning.scenarios`: on the next step (gymnasium's next-step
autoreset, the default) or within the same step (same-step autoreset, the convention of
Stable-Baselines3's vector environments; the last observation of a finished episode is then in
``info["final_obs"]``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from omnispin.symbolic.errors import ParameterError
from omnispin.toolbox.sliding.learning import KINDS, scenarios
from omnispin.toolbox.sliding.params import SlidingParams
from omnispin.toolbox.sliding.simulation import LOG, N_OBS, SlidingBatch

__all__ = ["SlidingVectorEnv"]


class SlidingVectorEnv(VectorEnv):
    """Gymnasium vector environment of aerial sliding with domain randomisation.

    Parameters
    ----------
    num_envs
        Instances stepped together (the thesis: a hundred).
    kind
        Training surfaces: ``"flat"``, ``"step"`` or ``"rock"``.
    params
        Sliding parameters (default: the shipped reference).
    duration
        Episode length [s] (default approach + settle + slide).
    curriculum
        Iteration index passed to the scenario generator (``kind="step"``: 1 for 1 cm steps,
        2 for 2 cm); may be changed between episodes (a curriculum).
    autoreset_mode
        ``AutoresetMode.NEXT_STEP`` or ``AutoresetMode.SAME_STEP``.

    Raises
    ------
    ParameterError
        If ``num_envs`` is not a positive integer, ``kind`` not one of the training surfaces,
        ``duration`` not positive or ``autoreset_mode`` not one of the two.

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.toolbox.sliding.gym import SlidingVectorEnv
    >>> env = SlidingVectorEnv(num_envs=2, duration=0.05)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (2, 6)
    >>> obs, reward, terminated, truncated, info = env.step(np.full((2, 2), 0.5))
    >>> reward.shape, bool(truncated.any())
    ((2,), False)
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self, num_envs: int = 100, kind: str = "flat", params: SlidingParams | None = None,
        duration: float | None = None, curriculum: int = 2,
        autoreset_mode: AutoresetMode = AutoresetMode.NEXT_STEP,
    ) -> None:
        if autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ParameterError("autoreset_mode",
                                 f"must be NEXT_STEP or SAME_STEP (got {autoreset_mode})")
        if int(num_envs) != num_envs or num_envs < 1:
            raise ParameterError("num_envs", f"must be an integer >= 1 (got {num_envs})")
        if kind not in KINDS:
            raise ParameterError("kind", f"must be one of {KINDS} (got {kind!r})")
        if duration is not None and not duration > 0.0:
            raise ParameterError("duration", f"must be > 0 s (got {duration})")
        self.metadata = {"autoreset_mode": autoreset_mode}
        self.params = params or SlidingParams.reference()
        self.num_envs = num_envs
        self.kind = kind
        self.curriculum = curriculum
        p = self.params
        duration = duration or (p.approach_time + p.settle_time + p.slide_time)
        self.max_steps = int(round(duration / p.control_period))
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (N_OBS,), np.float64)
        self.single_action_space = gym.spaces.Box(0.0, 1.0, (2,), np.float64)
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, num_envs
        )
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.batch = SlidingBatch(self.params, num_envs)
        self._rng = np.random.default_rng()
        self._pending = np.zeros(num_envs, dtype=bool)

    def _draw(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        envs, maps = scenarios(self.params, self.kind, n, self._rng, self.curriculum)
        return envs, maps, self._rng.integers(0, 2**31, n)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start every instance with a new randomised scenario."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        envs, maps, seeds = self._draw(self.num_envs)
        z, _ = self.batch.reset(envs, maps, seeds, self.max_steps + 1)
        self._pending[:] = False
        return z.T.copy(), {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control period for every instance (finished ones restart, see the class)."""
        actions = np.asarray(actions, dtype=float).reshape(self.num_envs, 2)
        z, _, log = self.batch.step(actions.T)
        reward = log[LOG.index("reward")].copy()
        pitch = log[LOG.index("pitch")]
        terminated = ~np.isfinite(reward) | (np.abs(pitch) > np.radians(60.0))
        truncated = (self.batch.k >= self.max_steps) & ~terminated
        reward = np.where(np.isfinite(reward), reward, -1e3)
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP:
            return self._same_step(np.asarray(z), reward, terminated, truncated)
        restarted = np.flatnonzero(self._pending)
        if restarted.size:
            envs, maps, seeds = self._draw(restarted.size)
            self.batch.reset_instances(restarted, envs, maps, seeds)
            reward[restarted] = 0.0
            terminated[restarted] = False
            truncated[restarted] = False
        self._pending = terminated | truncated
        z, _ = self.batch.observe()
        return z.T.copy(), reward, terminated, truncated, {}

    def _same_step(
        self, z: np.ndarray, reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Restart the finished instances now; their last observation goes in the info."""
        obs = z.T.copy()
        info: dict[str, Any] = {}
        done = np.flatnonzero(terminated | truncated)
        if done.size:
            final = np.full(self.num_envs, None, dtype=object)
            for j in done:
                final[j] = obs[j].copy()
            # as gymnasium's own vector envs: the instances' last infos (they have none)
            info = {"final_obs": final, "_final_obs": terminated | truncated,
                    "final_info": {}, "_final_info": terminated | truncated}  # fmt: skip
            envs, maps, seeds = self._draw(done.size)
            self.batch.reset_instances(done, envs, maps, seeds)
            z, _ = self.batch.observe()
            obs[done] = z.T[done]
        return obs, reward, terminated, truncated, info
