"""GAIL on PPO: the raw (s, s') a learned reward reads, the discriminator as PPO's reward model, the env's true
return kept for logging and evaluation, checkpoints with the discriminator, and clear errors."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch

from rlkit.envs import make_vec_env
from rlkit.imitation import load_demos
from rlkit.imitation.gail import GAILConfig, GAILReward, demo_features, train_gail
from rlkit.logger import Logger
from rlkit.normalizer import RunningMeanStd
from rlkit.onpolicy.rollout import collect_rollout, make_actor_critic, make_buffer
from rlkit.trainers import preset

PENDULUM = "rlkit/pendulum/expert-v0"


def _tiny(**fields) -> GAILConfig:
    small = {"num_envs": 2, "num_steps": 64, "total_steps": 512, "eval_every": 256, "eval_episodes": 2,
             "disc_steps": 2, "disc_batch_size": 32, "seed": 3}
    return replace(preset("gail", "Pendulum-v1"), **{**small, **fields})


def test_the_buffer_keeps_raw_observations_and_the_true_last_one_at_episode_ends():
    """raw_obs / raw_next_obs against an independent replay of the same envs with the stored actions: the
    normalizer does not touch them, and at Pendulum's time limit s' is the last observation, not the reset's."""
    envs = make_vec_env("Pendulum-v1", 2, seed=5)
    obs, _ = envs.reset(seed=[5, 6])
    actor, critic = make_actor_critic(envs, (16,), "Tanh", 0.0)
    buffer = make_buffer(envs, 210, raw_obs=True)  # Pendulum truncates at step 200: one episode end inside
    collect_rollout(envs, obs, actor, critic, buffer, obs_rms=RunningMeanStd(obs.shape[1:]))
    envs.close()
    for i, seed in enumerate((5, 6)):
        env = gym.make("Pendulum-v1")
        o, _ = env.reset(seed=seed)
        for t in range(210):
            np.testing.assert_allclose(buffer.raw_obs[t, i], o, rtol=0, atol=1e-6)
            o2, _, term, trunc, _ = env.step(np.clip(buffer.actions[t, i], -2.0, 2.0))
            np.testing.assert_allclose(buffer.raw_next_obs[t, i], o2, rtol=0, atol=1e-6)
            o = env.reset()[0] if (term or trunc) else o2
        assert buffer.truncated[199, i] == 1.0
        assert not np.allclose(buffer.raw_next_obs[199, i], buffer.raw_obs[200, i])  # s' is not the reset's
        assert not np.allclose(buffer.obs[:, i], buffer.raw_obs[:, i])  # the stored obs are normalized, these not


def test_demo_features_one_hot_discrete_actions_and_clip_box_ones():
    discrete = demo_features(np.zeros((3, 2)), np.array([0, 2, 1]), gym.spaces.Discrete(3))
    np.testing.assert_array_equal(discrete[:, 2:], np.eye(3)[[0, 2, 1]])
    box = demo_features(np.ones((2, 1)), np.array([[3.0], [-0.5]]), gym.spaces.Box(-2.0, 2.0, (1,)))
    np.testing.assert_array_equal(box, [[1.0, 2.0], [1.0, -0.5]])
    assert demo_features(np.ones((2, 4)), None, gym.spaces.Discrete(2)).shape == (2, 4)


def test_the_reward_model_trains_on_the_rollout_and_labels_it_with_the_updated_discriminators_reward(
        reference_answers):
    """relabel = disc_steps discriminator steps on (expert, rollout), then the reward of the rollout's own
    (s, a) rows, computed here independently from the discriminator's logits: softplus(l) for "survival"."""
    from rlkit.imitation.discriminator import Discriminator, DiscriminatorTrainer

    demos = load_demos(PENDULUM, "Pendulum-v1", 2)
    envs = make_vec_env("Pendulum-v1", 2, seed=0)
    obs, _ = envs.reset(seed=[0, 1])
    actor, critic = make_actor_critic(envs, (16,), "Tanh", 0.0)
    buffer = make_buffer(envs, 32, raw_obs=True)
    collect_rollout(envs, obs, actor, critic, buffer)
    expert = demo_features(demos.obs, demos.actions, envs.single_action_space)
    trainer = DiscriminatorTrainer(Discriminator(4, (16,)), "gail", batch_size=16, gp_weight=1.0)
    model = GAILReward(trainer, expert, envs.single_action_space, use_actions=True, disc_steps=3)
    before = [p.detach().clone() for p in trainer.discriminator.parameters()]
    rewards, stats = model.relabel(buffer)
    assert trainer.updates == 3 and not all(torch.equal(a, b) for a, b in
                                           zip(before, trainer.discriminator.parameters()))
    feats = np.concatenate([buffer.raw_obs.reshape(64, 3), np.clip(buffer.actions.reshape(64, 1), -2, 2)], axis=1)
    x = torch.as_tensor(trainer.normalizer.normalize(feats), dtype=torch.float32)
    with torch.no_grad():
        logits = trainer.discriminator(x).double().numpy()
    np.testing.assert_allclose(rewards.reshape(-1), np.log1p(np.exp(logits)), rtol=1e-5, atol=1e-6)
    assert rewards.shape == (32, 2) and {"disc_loss", "disc_accuracy", "imitation_reward"} <= set(stats)
    envs.close()


def test_gail_logs_and_evaluates_the_envs_true_return_not_the_discriminators(reference_answers):
    """The rewards PPO trains on are the discriminator's (>= 0 under "survival"), but the episode returns and
    the evaluation are Pendulum's own, which are <= 0; the discriminator's statistics are logged too."""
    logger = Logger(None)
    rows: list[dict] = []
    logger.subscribe(lambda step, **scalars: rows.append(scalars))
    result = train_gail("Pendulum-v1", _tiny(), logger=logger, progress=False)
    train_rows = [r for r in rows if "imitation_reward" in r]
    assert train_rows and all(r["imitation_reward"] > 0 for r in train_rows)
    assert all(r["episode_return"] < 0 for r in train_rows if "episode_return" in r)
    assert all(v < 0 for v in result.history["eval_return"])
    assert result.extras["discriminator"].updates == (512 // 128) * 2  # 4 updates x 2 steps


class _InterruptError(Exception):
    pass


def test_an_interrupted_gail_run_resumes_with_its_discriminator_and_ends_as_an_uninterrupted_one(
        reference_answers, tmp_path):
    def config():
        return _tiny(total_steps=1024, checkpoint_every=256)

    full = train_gail("Pendulum-v1", config(), checkpoint_dir=tmp_path / "a", progress=False)
    logger = Logger(None)

    def crash(step, **scalars):
        if step >= 640 and "policy_loss" in scalars:
            raise _InterruptError

    logger.subscribe(crash)
    with pytest.raises(_InterruptError):
        train_gail("Pendulum-v1", config(), logger=logger, checkpoint_dir=tmp_path / "b", progress=False)
    resumed = train_gail("Pendulum-v1", config(), checkpoint_dir=tmp_path / "b", progress=False)
    a, b = full.extras["discriminator"], resumed.extras["discriminator"]
    for p, q in zip(a.discriminator.parameters(), b.discriminator.parameters()):
        torch.testing.assert_close(p, q, rtol=0, atol=0)
    np.testing.assert_array_equal(a.normalizer.mean, b.normalizer.mean)
    for p, q in zip(full.actor.parameters(), resumed.actor.parameters()):
        torch.testing.assert_close(p, q, rtol=0, atol=0)
    assert full.history["eval_return"] == resumed.history["eval_return"]


@pytest.mark.parametrize("change, message", [
    ({"objective": "amp"}, "objective must be one of"),
    ({"discriminator_input": "actions"}, "discriminator_input must be one of"),
    ({"expert_episodes": 99}, "from 1 to 25"),
    ({"dataset_id": None}, "needs demonstrations"),
])
def test_bad_gail_settings_get_a_clear_error(reference_answers, change, message):
    with pytest.raises(ValueError, match=message):
        train_gail("Pendulum-v1", _tiny(**change), progress=False)


def test_demonstrations_of_another_env_are_refused(reference_answers):
    demos = load_demos(PENDULUM, "Pendulum-v1", 1)
    with pytest.raises(ValueError, match="recorded on Pendulum-v1, not CartPole-v1"):
        train_gail("CartPole-v1", GAILConfig(total_steps=256), demos=demos, progress=False)


def test_a_reward_model_without_the_protocol_is_refused(reference_answers):
    from rlkit.onpolicy.ppo import PPOConfig, train_ppo

    with pytest.raises(TypeError, match="relabel"):
        train_ppo("CartPole-v1", PPOConfig(num_envs=1, num_steps=8, total_steps=8), reward_model=object(),
                  progress=False)
