"""rlkit.evaluation: the fixed-seed protocol against manual rollouts, a frozen normalizer, torch actors."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from rlkit.evaluation import EVAL_SEEDS, EvalResult, eval_seeds, evaluate, torch_policy
from rlkit.nets import CategoricalActor, GaussianActor
from rlkit.normalizer import RunningMeanStd


def _manual_rollout(seed: int, action: int) -> tuple[float, int]:
    env = gym.make("CartPole-v1")
    env.reset(seed=seed)
    total, length, done = 0.0, 0, False
    while not done:
        _, reward, terminated, truncated, _ = env.step(action)
        total, length, done = total + reward, length + 1, terminated or truncated
    env.close()
    return total, length


def _lean_right(obs: np.ndarray) -> int:
    return 1


def test_eval_seeds_are_fixed_and_disjoint():
    assert EVAL_SEEDS == tuple(range(10_000, 10_010))
    assert eval_seeds(3) == (10_000, 10_001, 10_002)
    assert eval_seeds(12) == (*EVAL_SEEDS, 10_010, 10_011)
    assert eval_seeds(4, seeds=[7, 3]) == (7, 3, 8, 9)  # extended past max(seeds): never a repeat
    with pytest.raises(ValueError):
        eval_seeds(2, seeds=[1, 1])


def test_constant_policy_matches_manual_rollouts():
    result = evaluate(_lean_right, "CartPole-v1", n_episodes=5)
    expected = [_manual_rollout(seed, action=1) for seed in EVAL_SEEDS[:5]]
    np.testing.assert_array_equal(result.returns, [r for r, _ in expected])
    np.testing.assert_array_equal(result.lengths, [n for _, n in expected])
    assert result.seeds == EVAL_SEEDS[:5]
    assert len(set(result.lengths.tolist())) > 1  # seeds really differ, so the comparison has teeth


def test_same_seeds_give_identical_results_and_env_kinds_agree():
    by_id = evaluate(_lean_right, "CartPole-v1", n_episodes=3, seeds=[1, 2, 3])
    by_factory = evaluate(_lean_right, lambda: gym.make("CartPole-v1"), n_episodes=3, seeds=[1, 2, 3])
    env = gym.make("CartPole-v1")
    by_env = evaluate(_lean_right, env, n_episodes=3, seeds=[1, 2, 3])
    env.reset(seed=0)  # an env passed in is not closed
    for other in (by_factory, by_env):
        np.testing.assert_array_equal(other.returns, by_id.returns)
        np.testing.assert_array_equal(other.lengths, by_id.lengths)


def test_normalizer_is_applied_but_not_updated():
    rms = RunningMeanStd(shape=(4,))
    rms.update(np.random.default_rng(0).normal(1.0, 3.0, size=(100, 4)))
    before = rms.state_dict()
    seen = []

    def recording_policy(obs):
        seen.append(obs.copy())
        return 0

    evaluate(recording_policy, "CartPole-v1", n_episodes=2, seeds=[5, 6], obs_normalizer=rms)
    first_obs, _ = gym.make("CartPole-v1").reset(seed=5)
    np.testing.assert_allclose(seen[0], (first_obs - rms.mean) / np.sqrt(rms.var + 1e-8), rtol=1e-5)
    after = rms.state_dict()
    assert torch.equal(after["mean"], before["mean"]) and torch.equal(after["var"], before["var"])
    assert after["count"] == before["count"]


def test_max_steps_cuts_episodes():
    result = evaluate(_lean_right, "CartPole-v1", n_episodes=2, max_steps=4)
    np.testing.assert_array_equal(result.lengths, [4, 4])
    np.testing.assert_array_equal(result.returns, [4.0, 4.0])


def test_eval_result_summary():
    result = EvalResult(returns=np.array([1.0, 3.0]), lengths=np.array([5, 7]), seeds=(0, 1))
    assert (result.mean, result.std) == (2.0, 1.0)
    assert str(result) == "2.00 ± 1.00 over 2 episodes"


def test_torch_policy_wraps_actors():
    torch.manual_seed(0)
    cat = CategoricalActor(obs_dim=4, n_actions=2)
    policy = torch_policy(cat)
    obs = np.array([0.1, -0.2, 0.3, 0.0], dtype=np.float32)
    action = policy(obs)
    assert isinstance(action, int)
    assert action == int(cat(torch.as_tensor(obs)[None]).argmax())

    gauss = GaussianActor(obs_dim=3, act_dim=2)
    cont = torch_policy(gauss)(np.ones(3, dtype=np.float32))
    assert isinstance(cont, np.ndarray) and cont.shape == (2,)
    np.testing.assert_allclose(cont, gauss(torch.ones(1, 3))[0].detach().numpy())

    result = evaluate(torch_policy(cat), "CartPole-v1", n_episodes=2)
    manual = evaluate(lambda o: int(cat(torch.as_tensor(o)[None]).argmax()), "CartPole-v1", n_episodes=2)
    np.testing.assert_array_equal(result.returns, manual.returns)


def test_box_actions_are_clipped_to_the_bounds_like_the_training_rollouts():
    """HalfCheetah's control cost reads the raw action: an unclipped mean of 5 would cost 25x more."""
    clipped = evaluate(lambda obs: np.full(6, 5.0), "HalfCheetah-v5", n_episodes=1, max_steps=50)
    at_bound = evaluate(lambda obs: np.ones(6), "HalfCheetah-v5", n_episodes=1, max_steps=50)
    np.testing.assert_allclose(clipped.returns, at_bound.returns)
