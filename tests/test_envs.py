"""rlkit.envs: Gymnasium and dm_control through one factory, seeding, truncation, same-step autoreset."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering; must precede any mujoco/dm_control import

import warnings

import dm_env
import gymnasium as gym
import numpy as np
import pytest
from dm_control import suite
from gymnasium.utils.env_checker import check_env

from rlkit.envs import DMCEnv, make_env, make_vec_env

DMC_ID = "dmc:cartpole-swingup"


def _rollout(env: gym.Env, seed: int, actions) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    trajectory = [obs]
    for action in actions:
        obs, _, terminated, truncated, _ = env.step(action)
        trajectory.append(obs)
        if terminated or truncated:
            break
    return trajectory


def test_make_env_gymnasium_id():
    env = make_env("CartPole-v1", seed=3)
    assert isinstance(env.action_space, gym.spaces.Discrete) and env.observation_space.shape == (4,)
    reference = gym.make("CartPole-v1")
    reference.reset(seed=3)
    np.testing.assert_array_equal(env.reset()[0], reference.reset()[0])  # make_env did reset(seed=3)


def test_make_env_gymnasium_mujoco_id():
    env = make_env("HalfCheetah-v5", seed=0)
    assert env.observation_space.shape == (17,)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
    env.close()


def test_make_env_dmc_matches_raw_dm_control():
    env = make_env(DMC_ID)
    assert isinstance(env, DMCEnv)
    assert env.observation_space == gym.spaces.Box(-np.inf, np.inf, (5,), np.float32)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert env.metadata["render_fps"] == 100  # cartpole's control timestep is 0.01 s

    raw = suite.load("cartpole", "swingup", task_kwargs={"random": 4})
    time_step = raw.reset()
    obs, _ = env.reset(seed=4)
    expected = np.concatenate([time_step.observation["position"], time_step.observation["velocity"]])
    np.testing.assert_allclose(obs, expected.astype(np.float32))
    obs, reward, *_ = env.step(np.array([0.3], dtype=np.float32))
    time_step = raw.step(np.array([0.3]))
    np.testing.assert_allclose(obs, np.concatenate(list(time_step.observation.values())), rtol=1e-6)
    assert reward == pytest.approx(time_step.reward)


def test_dmc_passes_gymnasium_env_checker():
    env = make_env(DMC_ID, render_mode="rgb_array", height=48, width=64)
    with warnings.catch_warnings():
        # unbounded observations and "no gym spec" are expected for a DMC env built directly
        warnings.filterwarnings("ignore", message=".*(infinity|spec).*")
        check_env(env)


def test_dmc_render_returns_rgb_frame():
    env = make_env(DMC_ID, seed=0, render_mode="rgb_array", height=60, width=80)
    frame = env.render()
    assert frame.shape == (60, 80, 3) and frame.dtype == np.uint8
    assert frame.std() > 0  # an actual picture, not a blank buffer
    env.close()
    env.close()  # closing twice is allowed


@pytest.mark.parametrize("env_id", ["CartPole-v1", DMC_ID])
def test_same_seed_same_trajectory(env_id):
    env = make_env(env_id)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(25)]
    first = _rollout(env, seed=7, actions=actions)
    second = _rollout(make_env(env_id), seed=7, actions=actions)
    np.testing.assert_array_equal(np.stack(first), np.stack(second))
    other = _rollout(env, seed=8, actions=actions)
    assert not np.array_equal(first[0], other[0])


def test_dmc_time_limit_is_truncation_not_termination():
    env = make_env(DMC_ID, seed=0, time_limit=0.1)  # 0.1 s at 0.01 s per step: 10 steps
    raw = suite.load("cartpole", "swingup", task_kwargs={"random": 0, "time_limit": 0.1})
    raw.reset()
    raw_steps = 1
    while not raw.step(np.zeros(1)).last():
        raw_steps += 1
    assert raw_steps == 10
    for t in range(1, raw_steps + 1):
        _, _, terminated, truncated, info = env.step(np.zeros(1, dtype=np.float32))
        assert not terminated
        assert truncated == (t == raw_steps)
    assert info["discount"] == 1.0


def test_dmc_task_termination_is_terminated(monkeypatch):
    env = make_env(DMC_ID, seed=0)
    obs = {"position": np.zeros(3), "velocity": np.zeros(2)}
    monkeypatch.setattr(env._env, "step", lambda action: dm_env.termination(reward=0.5, observation=obs))
    _, reward, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
    assert (reward, terminated, truncated) == (0.5, True, False)


@pytest.mark.parametrize(
    ("bad_id", "suggestion"),
    [
        ("CartPol-v1", "'CartPole-v1'"),
        ("dmc:cartpole-swingupp", "'dmc:cartpole-swingup'"),
        ("cartpole-swingup", "'dmc:cartpole-swingup'"),
        ("dmx:cartpole-swingup", "'dmc:cartpole-swingup'"),
    ],
)
def test_unknown_id_error_names_id_and_suggests(bad_id, suggestion):
    with pytest.raises(ValueError) as err:
        make_env(bad_id)
    message = str(err.value)
    assert repr(bad_id) in message
    assert f"Did you mean {suggestion}" in message
    assert "dmc:<domain>-<task>" in message


def test_vector_env_sub_envs_are_seeded_seed_plus_i():
    venv = make_vec_env("CartPole-v1", num_envs=3, seed=40)
    obs, _ = venv.reset(seed=40)
    for i in range(3):
        np.testing.assert_array_equal(obs[i], make_env("CartPole-v1").reset(seed=40 + i)[0])
    venv.close()


def test_vector_same_step_final_obs_and_episode_stats():
    venv = make_vec_env("CartPole-v1", num_envs=2, seed=0)
    venv.reset(seed=0)
    returns = np.zeros(2)
    for _ in range(200):
        obs, rewards, terminated, truncated, infos = venv.step(np.array([1, 1]))
        returns += rewards
        done = terminated | truncated
        if done.any():
            break
    assert done.any()
    np.testing.assert_array_equal(infos["_final_obs"], done)
    np.testing.assert_array_equal(infos["_episode"], done)
    for i in np.flatnonzero(done):
        final = infos["final_obs"][i]
        assert not np.allclose(final, obs[i])
        assert abs(final[2]) > 0.2095 or abs(final[0]) > 2.4  # the terminal state: pole fell / cart left
        assert np.all(np.abs(obs[i]) <= 0.05)  # the returned obs is a fresh reset state
        assert infos["episode"]["r"][i] == returns[i]
        assert infos["episode"]["l"][i] == returns[i]  # CartPole pays 1 per step
    venv.close()


def test_vector_truncation_final_obs_matches_single_env():
    seed, horizon = 5, 6
    venv = make_vec_env("CartPole-v1", num_envs=2, seed=seed, max_episode_steps=horizon)
    venv.reset(seed=seed)
    actions = [np.array([t % 2, (t + 1) % 2]) for t in range(horizon)]
    for action in actions:
        _, _, terminated, truncated, infos = venv.step(action)
    assert not terminated.any() and truncated.all()
    for i in range(2):
        single = _rollout(make_env("CartPole-v1"), seed=seed + i, actions=[int(a[i]) for a in actions])
        np.testing.assert_array_equal(infos["final_obs"][i], single[-1])
    np.testing.assert_array_equal(infos["episode"]["l"], [horizon, horizon])
    venv.close()


def test_async_matches_sync():
    kwargs = {"num_envs": 2, "seed": 11}
    sync, asyn = make_vec_env(DMC_ID, **kwargs), make_vec_env(DMC_ID, vectorization="async", **kwargs)
    try:
        np.testing.assert_array_equal(sync.reset(seed=11)[0], asyn.reset(seed=11)[0])
        actions = np.full((2, 1), 0.5, dtype=np.float32)
        for _ in range(3):
            np.testing.assert_array_equal(sync.step(actions)[0], asyn.step(actions)[0])
    finally:
        sync.close()
        asyn.close()
    with pytest.raises(ValueError, match="vectorization"):
        make_vec_env("CartPole-v1", num_envs=2, vectorization="threads")
