"""rlkit.seeding: seeding every generator; RNG snapshots restore exactly (also through torch.save)."""

import io
import random

import gymnasium as gym
import numpy as np
import torch

from rlkit.seeding import generator_state, rng_state, seed_everything, set_generator_state, set_rng_state


def _draws() -> tuple:
    """One draw from each global generator, including the cached-Gaussian paths of python and numpy."""
    return (
        random.random(),
        random.gauss(0.0, 1.0),
        np.random.rand(3).tolist(),
        float(np.random.standard_normal()),
        torch.randn(4).tolist(),
    )


def test_same_seed_same_draws_and_generator():
    rng_a = seed_everything(7)
    a = _draws()
    rng_b = seed_everything(7)
    b = _draws()
    assert a == b
    assert rng_a.random(5).tolist() == rng_b.random(5).tolist() == np.random.default_rng(7).random(5).tolist()
    seed_everything(8)
    assert _draws() != a


def test_restoring_state_repeats_next_draws():
    seed_everything(1)
    random.gauss(0.0, 1.0)  # leave a cached Gaussian in python's state ...
    np.random.standard_normal()  # ... and numpy's legacy state: both must be captured
    state = rng_state()
    expected = _draws()
    _draws()  # move every generator on
    set_rng_state(state)
    assert _draws() == expected


def test_state_survives_torch_save_weights_only():
    seed_everything(3)
    state = rng_state()
    expected = _draws()
    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    loaded = torch.load(buf, weights_only=True)
    seed_everything(99)
    set_rng_state(loaded)
    assert _draws() == expected


def test_generator_state_round_trip():
    rng = seed_everything(5)
    rng.normal(size=3)
    state = generator_state(rng)
    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    expected = rng.normal(size=4).tolist()
    other = np.random.default_rng(0)
    set_generator_state(other, torch.load(buf, weights_only=True))
    assert other.normal(size=4).tolist() == expected


def test_env_and_spaces_are_seeded():
    env_a, env_b = gym.make("CartPole-v1"), gym.make("CartPole-v1")
    seed_everything(11, env_a)
    seed_everything(11, env_b)
    obs_a, _ = env_a.reset()
    obs_b, _ = env_b.reset()
    np.testing.assert_array_equal(obs_a, obs_b)
    samples_a = [env_a.action_space.sample() for _ in range(20)]
    assert samples_a == [env_b.action_space.sample() for _ in range(20)]
    reference = gym.make("CartPole-v1")
    reference.reset(seed=11)
    np.testing.assert_array_equal(reference.reset()[0], obs_a)  # so seed_everything did reset(seed=11)


def test_vector_env_sub_envs_get_seed_plus_i():
    venv = gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1") for _ in range(2)])
    seed_everything(20, venv)
    obs, _ = venv.reset(seed=20)
    for i in range(2):
        single_obs, _ = gym.make("CartPole-v1").reset(seed=20 + i)
        np.testing.assert_array_equal(obs[i], single_obs)
    venv.close()
