"""GAIL: PPO trained on a discriminator's reward instead of the env's (Ho & Ermon 2016, Algorithm 1).

    load expert (s, a) pairs; fit the discriminator's feature normalizer on them once (then frozen)
    for each PPO update:
        collect T steps of N envs with pi                           (the env's reward is not used)
        for disc_steps steps:  equal batches of expert and policy features
            minimize discriminator_loss(D(x_E), D(x_pi)) + gp_weight * gradient_penalty(D, interpolates)
        r_t <- gail_reward(D(s_t, a_t), reward_kind)                 (or lsgan_reward(D) for "gail-lsgan")
        PPO's update on r_t with your advantages_and_returns, clipped_surrogate_loss, value_loss

The rollout, PPO's update and the run's bookkeeping are :func:`rlkit.onpolicy.ppo.train_ppo`'s: the
discriminator enters as its ``reward_model`` (:class:`GAILReward`), so the logged episode returns, the
evaluation on the fixed eval seeds and the early stops all use the env's **true** return, never the
discriminator's. The math (losses, penalty, reward) is the student's, by name (:mod:`rlkit.imitation.functions`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from rlkit.buffers import RolloutBuffer
from rlkit.imitation.demos import Demos
from rlkit.imitation.discriminator import Discriminator, DiscriminatorTrainer, gail_features
from rlkit.logger import Logger
from rlkit.normalizer import RunningMeanStd
from rlkit.onpolicy.ppo import PPOConfig, train_ppo
from rlkit.run import RunResult

__all__ = ["GAILConfig", "GAILReward", "demo_features", "train_gail"]

INPUTS = ("obs", "obs-action")
GAIL_OBJECTIVES = ("gail", "gail-lsgan")


@dataclass
class GAILConfig(PPOConfig):
    """PPO's fields (:class:`~rlkit.onpolicy.ppo.PPOConfig`) plus the discriminator's. ``normalize_reward``
    scales the discriminator's reward as PPO scales an env's."""

    objective: str = "gail"  # "gail": BCE + gail_reward; "gail-lsgan": lsgan_loss + lsgan_reward
    reward_kind: str = "survival"  # gail_reward's sign: "survival" -log(1-D), "termination" log D, "airl" the logit
    discriminator_input: str = "obs-action"  # "obs": D(s) (state-only GAIL); "obs-action": D(s, a)
    disc_hidden: tuple[int, ...] = (64, 64)  # hidden layers of the discriminator (ReLU)
    disc_lr: float = 3e-4  # its Adam step size
    disc_batch_size: int = 256  # expert rows and policy rows per discriminator step (each)
    disc_steps: int = 8  # discriminator steps per PPO update
    gp_weight: float = 1.0  # lambda of the penalty on expert/policy interpolates (0: none; 10 wrecked D at the start)
    dataset_id: str | None = None  # the Minari dataset of the demonstrations, when train_gail is given none
    expert_episodes: int | None = None  # use the first k demonstration episodes (None: all of them)


def demo_features(obs: np.ndarray, actions: np.ndarray | None, action_space: gym.Space) -> np.ndarray:
    """GAIL's discriminator input from raw observations and actions: ``[s]`` (``actions`` None) or ``[s, a]``,
    Discrete actions one-hot; the same function for expert and policy rows, so both are built alike."""
    obs = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
    if actions is None:
        return gail_features(obs)
    actions = np.asarray(actions)
    if isinstance(action_space, gym.spaces.Discrete):
        actions = np.eye(int(action_space.n), dtype=np.float32)[actions.reshape(-1).astype(np.int64)]
    else:  # the env clips a Gaussian policy's sample to the bounds; the expert's actions lie within them
        actions = np.clip(actions.reshape(len(obs), -1), action_space.low, action_space.high)
    return gail_features(obs, actions)


class GAILReward:
    """The discriminator as PPO's reward model: trains on each rollout against the expert features, then
    labels the rollout with its reward (a :class:`~rlkit.onpolicy.rollout.RewardModel`)."""

    def __init__(self, trainer: DiscriminatorTrainer, expert_features: np.ndarray, action_space: gym.Space,
                 use_actions: bool, disc_steps: int) -> None:
        self.trainer = trainer
        self.expert = np.asarray(expert_features, dtype=np.float32)
        self.action_space, self.use_actions, self.disc_steps = action_space, bool(use_actions), int(disc_steps)

    def policy_features(self, buffer: RolloutBuffer) -> np.ndarray:
        """The rollout's discriminator input, ``(num_steps * num_envs, in_dim)``, from its raw observations."""
        if buffer.raw_obs is None:
            raise ValueError("GAIL needs the raw observations of the rollout: make the buffer with raw_obs=True")
        n = buffer.batch_size
        actions = buffer.actions.reshape(n, *buffer.act_shape) if self.use_actions else None
        return demo_features(buffer.raw_obs.reshape(n, -1), actions, self.action_space)

    def relabel(self, buffer: RolloutBuffer) -> tuple[np.ndarray, dict[str, float]]:
        """Discriminator steps on (expert, this rollout), then the rollout's rewards from the updated one."""
        policy = self.policy_features(buffer)
        if self.trainer.normalizer is None:  # the first rollout: fit on expert and policy rows, then frozen
            self.trainer.fit_normalizer(self.expert, policy)
        stats = self.trainer.update(self.expert, policy, n_steps=self.disc_steps)
        reward = self.trainer.reward(policy).reshape(buffer.rewards.shape)
        out = {f"disc_{key}": value for key, value in stats.items()}
        out["imitation_reward"] = float(reward.mean())
        return reward, out

    def state_dict(self) -> dict[str, Any]:
        return self.trainer.state_dict()

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.trainer.load_state_dict(state)


def _checked_config(cfg: GAILConfig) -> None:
    if not isinstance(cfg, GAILConfig):
        raise TypeError(f"train_gail: config must be a GAILConfig (PPO's fields plus the discriminator's), got "
                        f"{type(cfg).__name__}")
    if cfg.objective not in GAIL_OBJECTIVES:
        raise ValueError(f"GAILConfig.objective must be one of {GAIL_OBJECTIVES}, got {cfg.objective!r}")
    if cfg.discriminator_input not in INPUTS:
        raise ValueError(f"GAILConfig.discriminator_input must be one of {INPUTS}, got {cfg.discriminator_input!r}")
    if cfg.disc_steps < 1:
        raise ValueError(f"GAILConfig.disc_steps must be at least 1, got {cfg.disc_steps}")
    if cfg.expert_episodes is not None and cfg.expert_episodes < 1:
        raise ValueError(f"GAILConfig.expert_episodes must be at least 1 (or None for all), got {cfg.expert_episodes}")


def _checked_demos(demos: Demos | None, env_id: str, cfg: GAILConfig) -> Demos:
    if demos is None:
        if cfg.dataset_id is None:
            raise ValueError("train_gail needs demonstrations: pass demos=load_demos(dataset_id, env_id), or set "
                             "GAILConfig.dataset_id (the presets do: rlkit.trainers.preset('gail', env_id))")
        from rlkit.imitation.demos import load_demos

        demos = load_demos(cfg.dataset_id, env_id, cfg.expert_episodes)
    if not isinstance(demos, Demos):
        raise TypeError(f"train_gail takes the Demos of rlkit.imitation.load_demos, got {type(demos).__name__}")
    if demos.env_id != env_id:
        raise ValueError(f"the demonstrations were recorded on {demos.env_id}, not {env_id}: load a dataset of "
                         f"{env_id} (load_demos(dataset_id, {env_id!r}))")
    if cfg.expert_episodes is not None and cfg.expert_episodes > demos.n_episodes:
        raise ValueError(f"GAILConfig.expert_episodes = {cfg.expert_episodes}, but {demos.dataset_id} holds "
                         f"{demos.n_episodes} episodes")
    return demos


def first_episodes(demos: Demos, k: int | None) -> tuple[np.ndarray, np.ndarray]:
    """The (obs, actions) of the first ``k`` episodes of ``demos`` (all when None)."""
    if k is None or k >= demos.n_episodes:
        return demos.obs, demos.actions
    end = int(np.sum(demos.episode_lengths[:k]))
    return demos.obs[:end], demos.actions[:end]


def train_gail(
    env_id: str,
    config: GAILConfig | None = None,
    *,
    demos: Demos | None = None,
    advantages_and_returns: Callable[..., Any] | str | None = None,
    clipped_surrogate_loss: Callable[..., Any] | str | None = None,
    value_loss: Callable[..., Any] | str | None = None,
    discriminator_loss: Callable[..., Any] | str | None = None,
    lsgan_loss: Callable[..., Any] | str | None = None,
    gradient_penalty: Callable[..., Any] | str | None = None,
    gail_reward: Callable[..., Any] | str | None = None,
    lsgan_reward: Callable[..., Any] | str | None = None,
    logger: Logger | None = None,
    dashboard: Any | None = None,
    checkpoint_dir: str | Path | None = None,
    progress: bool = True,
    env_kwargs: dict[str, Any] | None = None,
    eval_fn: Callable[[nn.Module, RunningMeanStd | None], Mapping[str, float]] | None = None,
) -> RunResult:
    """Train a policy on ``env_id`` by GAIL from ``demos`` (default: ``config.dataset_id``'s, loaded with
    :func:`~rlkit.imitation.load_demos`) and return PPO's result; ``result.extras["discriminator"]`` is the
    :class:`DiscriminatorTrainer` (its net, normalizer and optimizer).

    The PPO pieces are notebook 03's, the discriminator's pieces notebook 06's (each your function, or
    ``"reference"`` for the answer key's where installed): ``objective="gail"`` calls ``discriminator_loss``
    and ``gail_reward``, ``"gail-lsgan"`` calls ``lsgan_loss`` and ``lsgan_reward``, both ``gradient_penalty``
    when ``gp_weight > 0``. Logged per update besides PPO's rows: ``disc_loss``, ``disc_accuracy``,
    ``disc_expert_accuracy``, ``disc_policy_accuracy``, ``disc_penalty``, ``imitation_reward``. With
    ``checkpoint_dir`` the discriminator, its optimizer and normalizer are checkpointed with the policy.
    """
    cfg = config or GAILConfig()
    _checked_config(cfg)
    demos = _checked_demos(demos, env_id, cfg)
    use_actions = cfg.discriminator_input == "obs-action"
    expert_obs, expert_actions = first_episodes(demos, cfg.expert_episodes)
    expert = demo_features(expert_obs, expert_actions if use_actions else None, demos.action_space)
    given = {"discriminator_loss": discriminator_loss, "lsgan_loss": lsgan_loss, "gradient_penalty": gradient_penalty,
             "gail_reward": gail_reward, "lsgan_reward": lsgan_reward}
    with torch.random.fork_rng(devices=[]):  # the discriminator's initial weights come from the run's seed
        torch.manual_seed(cfg.seed)
        discriminator = Discriminator(expert.shape[1], cfg.disc_hidden)
    trainer = DiscriminatorTrainer(
        discriminator, cfg.objective, **given, reward_kind=cfg.reward_kind,
        gp_weight=cfg.gp_weight, lr=cfg.disc_lr, batch_size=cfg.disc_batch_size, seed=cfg.seed,
        torch_threads=cfg.torch_threads)
    reward_model = GAILReward(trainer, expert, demos.action_space, use_actions, cfg.disc_steps)
    result = train_ppo(env_id, cfg, advantages_and_returns=advantages_and_returns,
                       clipped_surrogate_loss=clipped_surrogate_loss, value_loss=value_loss, logger=logger,
                       dashboard=dashboard, checkpoint_dir=checkpoint_dir, progress=progress, env_kwargs=env_kwargs,
                       eval_fn=eval_fn, reward_model=reward_model)
    result.extras["discriminator"] = trainer
    return result
