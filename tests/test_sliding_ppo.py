"""PPO refinement of the sliding policy (the optional ``[rl]`` extra; skipped without it)."""

import tempfile

import numpy as np
import pytest
from omnispin.symbolic.policy import HIDDEN
from omnispin.toolbox.sliding.controllers import StudentPolicy
from omnispin.toolbox.sliding.learning import initial_weights
from omnispin.toolbox.sliding.simulation import N_OBS

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from gymnasium.vector import AutoresetMode  # noqa: E402
from omnispin.toolbox.sliding.gym import SlidingVectorEnv  # noqa: E402
from omnispin.toolbox.sliding.ppo import (  # noqa: E402
    actor_critic,
    refine_with_ppo,
    sb3_vec_env,
    student_from_actor,
)


def _student(seed: int) -> StudentPolicy:
    rng = np.random.default_rng(seed)
    # He-initialised weights with non-zero biases, so every entry of theta matters
    theta = initial_weights((N_OBS, *HIDDEN, 2), rng)
    theta = theta + 0.1 * rng.standard_normal(theta.size)
    return StudentPolicy(theta, rng.normal(size=N_OBS), rng.uniform(0.5, 2.0, N_OBS))


@pytest.fixture(scope="module")
def env():
    gym_env = SlidingVectorEnv(num_envs=4, kind="step", duration=0.1, curriculum=1,
                               autoreset_mode=AutoresetMode.SAME_STEP)
    return gym_env, sb3_vec_env(gym_env)


def test_actor_is_the_student(env):
    _, vec = env
    student = _student(1)
    model = actor_critic(student, vec, seed=0, n_steps=32, batch_size=128)
    z = np.random.default_rng(2).normal(size=(50, N_OBS)) * 3.0
    actions, _ = model.predict(z.astype(np.float32), deterministic=True)
    expected = student(z.T).T
    assert np.max(np.abs(expected - 0.5)) > 0.05  # the policy is not trivially constant
    np.testing.assert_allclose(actions, expected, atol=2e-5)


def test_weights_round_trip(env):
    _, vec = env
    student = _student(3)
    back = student_from_actor(actor_critic(student, vec, n_steps=32, batch_size=128), student)
    np.testing.assert_allclose(back.theta, student.theta, rtol=1e-6, atol=1e-7)
    z = np.random.default_rng(4).normal(size=(N_OBS, 20))
    np.testing.assert_allclose(back(z), student(z), atol=1e-6)
    np.testing.assert_allclose(back.casadi()(z).full(), student(z), atol=1e-6)


def test_same_step_autoreset(env):
    gym_env, _ = env
    obs, _ = gym_env.reset(seed=0)
    steps = gym_env.max_steps
    for k in range(steps):
        obs, reward, terminated, truncated, info = gym_env.step(np.full((4, 2), 0.5))
        if k < steps - 1:
            assert not truncated.any()
    assert truncated.all()
    assert info["_final_obs"].all() and info["_final_info"].all()
    # the returned observation is the first of a new episode, the final one is in the info
    assert np.all(gym_env.batch.k == 0)
    final = np.stack(info["final_obs"])
    assert not np.allclose(final, obs)


def test_refinement_changes_the_policy_and_keeps_the_layout(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where SB3's default logger writes
    student = _student(5)
    history = []
    refined = refine_with_ppo(student, timesteps=256, num_envs=4, duration=0.2,
                              critic_warmup=128, n_steps=32, batch_size=64, n_epochs=1,
                              history=history)
    assert refined.theta.shape == student.theta.shape
    assert not np.allclose(refined.theta, student.theta)
    assert np.all(np.isfinite(refined.theta))
    stages = [h["stage"] for h in history]
    assert stages == sorted(stages) and set(stages) == {-1, 0, 1}  # warm-up, 1 cm, 2 cm
    assert all(np.isfinite(h["reward"]) for h in history)
    assert list(tmp_path.iterdir()) == []  # no log folders left behind
