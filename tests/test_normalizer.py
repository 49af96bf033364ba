"""rlkit.normalizer: batch-merged moments against numpy, reward scaling against a hand computation."""

import io

import numpy as np
import pytest
import torch

from rlkit.normalizer import RewardScaler, RunningMeanStd


def _round_trip(state: dict) -> dict:
    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    return torch.load(buf, weights_only=True)


def test_hand_derived_merge():
    rms = RunningMeanStd(shape=(1,), epsilon=0.0)
    rms.update(np.array([[1.0], [3.0]]))
    rms.update(np.array([[5.0]]))
    # data 1, 3, 5: mean 3, population variance (4 + 0 + 4) / 3
    np.testing.assert_allclose(rms.mean, [3.0])
    np.testing.assert_allclose(rms.var, [8.0 / 3.0])
    assert rms.count == 3.0


@pytest.mark.parametrize("shape", [(3,), (2, 3), ()])
def test_many_batches_match_numpy_on_concatenated_data(shape):
    rng = np.random.default_rng(0)
    batches = [rng.normal(5.0, 3.0, size=(int(rng.integers(1, 50)), *shape)) for _ in range(200)]
    data = np.concatenate(batches)
    exact, default = RunningMeanStd(shape, epsilon=0.0), RunningMeanStd(shape)
    for batch in batches:
        exact.update(batch)
        default.update(batch)
    np.testing.assert_allclose(exact.mean, data.mean(axis=0), rtol=1e-10)
    np.testing.assert_allclose(exact.var, data.var(axis=0), rtol=1e-10)
    assert exact.count == len(data)
    # the default epsilon pseudo-count (mean 0, var 1) biases the estimate by only O(epsilon / n)
    np.testing.assert_allclose(default.mean, data.mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(default.var, data.var(axis=0), rtol=1e-6)


def test_normalize_clips_and_leaves_statistics_alone():
    rms = RunningMeanStd(shape=(2,), epsilon=0.0)
    rms.update(np.array([[0.0, 10.0], [2.0, 30.0]]))  # mean (1, 20), std (1, 10)
    x = np.array([[3.0, 20.0], [1001.0, -1000.0]], dtype=np.float32)
    z = rms.normalize(x, clip=5.0)
    np.testing.assert_allclose(z, [[2.0, 0.0], [5.0, -5.0]], rtol=1e-6)
    assert z.dtype == np.float32
    np.testing.assert_allclose(rms.normalize(x[1], clip=None), [1000.0, -102.0], rtol=1e-6)
    np.testing.assert_array_equal(rms.mean, [1.0, 20.0])
    assert rms.count == 2.0


def test_update_rejects_wrong_shape():
    with pytest.raises(ValueError, match=r"\(batch"):
        RunningMeanStd(shape=(3,)).update(np.zeros(3))


def test_state_dict_round_trip_weights_only():
    rms = RunningMeanStd(shape=(4,))
    rms.update(np.random.default_rng(1).normal(size=(100, 4)))
    clone = RunningMeanStd(shape=(4,))
    clone.load_state_dict(_round_trip(rms.state_dict()))
    np.testing.assert_array_equal(clone.mean, rms.mean)
    np.testing.assert_array_equal(clone.var, rms.var)
    assert clone.count == rms.count
    with pytest.raises(ValueError, match="shape"):
        RunningMeanStd(shape=(3,)).load_state_dict(rms.state_dict())


def _pooled_var_with_prior(values: list[float], prior_count: float = 1e-4) -> float:
    """Variance of the data pooled with a pseudo-sample of weight prior_count, mean 0, variance 1."""
    x = np.asarray(values)
    total = prior_count + len(x)
    mean = x.sum() / total
    return float((prior_count * (1.0 + mean**2) + ((x - mean) ** 2).sum()) / total)


def test_reward_scaler_matches_hand_computed_returns():
    gamma = 0.5
    rewards = [1.0, 2.0, 3.0, 4.0]
    dones = [False, True, False, False]
    # discounted returns by hand: 1; 0.5 * 1 + 2 = 2.5 (episode ends, reset); 3; 0.5 * 3 + 4 = 5.5
    returns_by_hand = [1.0, 2.5, 3.0, 5.5]
    scaler = RewardScaler(gamma=gamma, epsilon=1e-8)
    for t, (r, d) in enumerate(zip(rewards, dones)):
        scaled = scaler.scale(np.array([r]), np.array([d]))
        expected = r / np.sqrt(_pooled_var_with_prior(returns_by_hand[: t + 1]) + 1e-8)
        np.testing.assert_allclose(scaled, [expected], rtol=1e-6)


def test_reward_scaler_is_divided_by_return_std_per_env():
    rng = np.random.default_rng(0)
    n_envs, steps, gamma = 3, 2000, 0.9
    rewards = rng.normal(1.0, 2.0, size=(steps, n_envs))
    dones = rng.random((steps, n_envs)) < 0.05
    scaler = RewardScaler(gamma=gamma)
    running = np.zeros(n_envs)
    all_returns = []
    for t in range(steps):
        scaled = scaler.scale(rewards[t], dones[t])
        running = gamma * running + rewards[t]
        all_returns.append(running.copy())
        running[dones[t]] = 0.0
    np.testing.assert_allclose(scaled, rewards[-1] / np.std(np.concatenate(all_returns)), rtol=1e-4)


def test_reward_scaler_state_round_trip_continues_identically():
    rng = np.random.default_rng(2)
    scaler = RewardScaler(gamma=0.99)
    for _ in range(50):
        scaler.scale(rng.normal(size=2), rng.random(2) < 0.1)
    clone = RewardScaler(gamma=0.5)
    clone.load_state_dict(_round_trip(scaler.state_dict()))
    for _ in range(10):
        r, d = rng.normal(size=2), rng.random(2) < 0.1
        np.testing.assert_array_equal(clone.scale(r, d), scaler.scale(r, d))
