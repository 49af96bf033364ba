"""What the on-policy trainers share: the rollout loop, the actor-critic pair, and their run.

``collect_rollout`` fills a :class:`~rlkit.buffers.RolloutBuffer` from a same-step-autoreset vector env:
observations normalized on the numpy side, actions sampled under ``torch.inference_mode()`` for all envs
at once (no per-env Python loop), rewards scaled, and V(final_obs) stored on truncated steps so that a time
limit bootstraps instead of looking like a termination. ``TrainingRun`` is :class:`rlkit.run.Run` (envs,
evaluation, logging, progress bar, checkpoints) with the rollout added.

Checkpoints and env state: a checkpoint holds weights, optimizer moments, normalizers and RNG states, but
not the simulators' internal state. So that a resumed run continues *exactly* like an uninterrupted one,
the training envs restart (with seeds derived from the seed and step) right after every checkpoint, in both
runs; the episodes in progress there are cut and bootstrapped like a time-limit truncation.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from rlkit.buffers import RolloutBuffer
from rlkit.nets import HALF_LOG_2PI, CategoricalActor, Critic, GaussianActor
from rlkit.normalizer import RewardScaler, RunningMeanStd
from rlkit.run import Run, RunResult, finished_episodes, torch_settings

__all__ = [
    "OnPolicyResult",
    "RewardModel",
    "TrainingRun",
    "collect_rollout",
    "make_actor_critic",
    "make_buffer",
    "sample_actions",
    "torch_settings",
]


def make_actor_critic(
    envs: gym.vector.VectorEnv, hidden: tuple[int, ...], activation: str, log_std_init: float
) -> tuple[nn.Module, Critic]:
    """A Categorical (Discrete actions) or Gaussian (Box actions) actor and a separate critic for ``envs``."""
    obs_space, act_space = envs.single_observation_space, envs.single_action_space
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise ValueError(f"on-policy trainers need flat Box observations, got {obs_space}")
    obs_dim = obs_space.shape[0]
    if isinstance(act_space, gym.spaces.Discrete):
        actor: nn.Module = CategoricalActor(obs_dim, int(act_space.n), hidden, activation)
    elif isinstance(act_space, gym.spaces.Box) and len(act_space.shape) == 1:
        actor = GaussianActor(obs_dim, act_space.shape[0], hidden, log_std_init, activation)
    else:
        raise ValueError(f"on-policy trainers support Discrete or flat Box actions, got {act_space}")
    return actor, Critic(obs_dim, hidden, activation)


def make_buffer(envs: gym.vector.VectorEnv, num_steps: int, raw_obs: bool = False) -> RolloutBuffer:
    """A RolloutBuffer shaped for ``num_steps`` steps of ``envs`` (``raw_obs``: keep the raw (s, s') too)."""
    act_space = envs.single_action_space
    return RolloutBuffer(
        num_steps,
        envs.num_envs,
        envs.single_observation_space.shape,
        act_space.shape,
        discrete=isinstance(act_space, gym.spaces.Discrete),
        raw_obs=raw_obs,
    )


def _as_float32(obs: np.ndarray) -> torch.Tensor:
    """Wrap a numpy batch as a float32 tensor (no copy when it is already float32)."""
    return torch.from_numpy(np.asarray(obs, dtype=np.float32))


def sample_actions(actor: nn.Module, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Sample a ~ pi(.|s) for a batch and return ``(a, log pi(a|s))``.

    For rlkit's Gaussian and Categorical actors the same distribution is sampled without building a
    ``torch.distributions`` object (about twice as fast at rollout batch sizes); any other actor goes
    through its ``distribution(obs)``. tests/test_ppo.py checks both paths against ``actor.log_prob``.
    """
    if isinstance(actor, GaussianActor):
        mu, log_std = actor(obs), actor.log_std
        eps = torch.randn_like(mu)  # eps ~ N(0, I)
        action = mu + log_std.exp() * eps  # a = mu + sigma * eps
        log_prob = -0.5 * eps.square().sum(-1) - (log_std.sum() + mu.shape[-1] * HALF_LOG_2PI)  # log N(a; mu, sigma)
        return action, log_prob
    if isinstance(actor, CategoricalActor):
        log_p = actor(obs).log_softmax(-1)  # log pi(.|s)
        action = torch.multinomial(log_p.exp(), 1)  # a ~ Categorical(pi(.|s))
        return action.squeeze(-1), log_p.gather(-1, action).squeeze(-1)
    dist = actor.distribution(obs)
    action = dist.sample()
    return action, dist.log_prob(action)


def collect_rollout(
    envs: gym.vector.VectorEnv,
    obs: np.ndarray,
    actor: nn.Module,
    critic: nn.Module,
    buffer: RolloutBuffer,
    obs_rms: RunningMeanStd | None = None,
    reward_scaler: RewardScaler | None = None,
    timings: dict[str, float] | None = None,
    on_step: Callable[[dict[str, Any]], None] | None = None,
) -> tuple[np.ndarray, list[tuple[float, int]]]:
    """Fill ``buffer`` with ``buffer.num_steps`` steps of every env in ``envs``, starting from raw ``obs``.

    Returns the raw observation that follows the last step and the (return, length) of every episode that
    finished meanwhile (undiscounted, unscaled). ``obs_rms`` is updated with each raw observation and used
    to normalize it; ``reward_scaler`` scales the rewards that are stored. ``timings["env"]`` accumulates
    the seconds spent inside ``envs.step``. ``on_step(infos)`` sees the infos of every step, in order (a
    reward model that needs more of the env than the observations, as AMP's (s, s') features).
    """
    act_space = envs.single_action_space
    box = isinstance(act_space, gym.spaces.Box)
    if box:
        low, high = torch.as_tensor(act_space.low), torch.as_tensor(act_space.high)
    episodes: list[tuple[float, int]] = []
    env_time = 0.0
    buffer.reset()
    keep_raw = buffer.raw_obs is not None
    with torch.inference_mode():
        while not buffer.full:
            raw_obs = obs
            if obs_rms is not None:
                obs_rms.update(obs)  # running mean / variance of raw observations
                obs = obs_rms.normalize(obs)  # o <- clip((o - mu) / sigma, -10, 10)
            obs_t = _as_float32(obs)
            action, log_prob = sample_actions(actor, obs_t)  # a ~ pi_old(.|s), log pi_old(a|s): all envs at once
            value = critic(obs_t)  # V_old(s)
            # the env gets a legal action, the buffer keeps the sample (its log-prob is the one stored)
            env_action = torch.clamp(action, low, high).numpy() if box else action.numpy()

            start = time.perf_counter()
            next_obs, reward, terminated, truncated, infos = envs.step(env_action)
            env_time += time.perf_counter() - start
            if on_step is not None:
                on_step(infos)

            raw_next_obs = None
            if keep_raw:  # s' of each step: at an episode's end the true last observation, not the reset's
                raw_next_obs = np.array(next_obs, dtype=np.float32)
                ended = terminated | truncated
                if ended.any():
                    raw_next_obs[ended] = np.stack(infos["final_obs"][ended])
            bootstrap = None
            cut = truncated & ~terminated
            if cut.any():  # time limit: s_{t+1} is the true last obs, already replaced by the reset obs
                final_obs = np.stack(infos["final_obs"][cut])
                if obs_rms is not None:
                    final_obs = obs_rms.normalize(final_obs)  # frozen stats: not a training observation
                bootstrap = np.zeros(envs.num_envs, dtype=np.float32)
                bootstrap[cut] = critic(_as_float32(final_obs)).numpy()  # V(final_obs)
            if reward_scaler is not None:
                reward = reward_scaler.scale(reward, terminated | truncated)  # r / std(discounted return)
            buffer.add(obs, action.numpy(), log_prob.numpy(), reward, value.numpy(), terminated, truncated, bootstrap,
                       raw_obs, raw_next_obs)
            episodes += finished_episodes(infos)
            obs = next_obs

        last = obs if obs_rms is None else obs_rms.normalize(obs)
        buffer.last_values[:] = critic(_as_float32(last)).numpy()  # V(s_T) bootstraps unfinished episodes
    if timings is not None:
        timings["env"] = timings.get("env", 0.0) + env_time
    return obs, episodes


OnPolicyResult = RunResult  # what VPG and PPO return (see rlkit.run.RunResult)


@runtime_checkable
class RewardModel(Protocol):
    """A learned reward that takes the env's place in on-policy training (GAIL, AMP).

    After each rollout, ``relabel(buffer)`` reads the batch (``raw_obs``, ``actions``, ``raw_next_obs``, and
    ``rewards``, which then hold the env's own unscaled rewards), trains what it learns (a discriminator) and
    returns the rewards to train on, ``(num_steps, num_envs)``, plus statistics to log. The env's true return
    still drives the logged episode returns, evaluation and early stops. It is checkpointed with the run.
    A reward model that also has ``observe(infos)`` is shown the infos of every rollout step, in order.
    """

    def relabel(self, buffer: RolloutBuffer) -> tuple[np.ndarray, dict[str, float]]: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


class TrainingRun(Run):
    """:class:`rlkit.run.Run` for the on-policy trainers: rollouts into a :class:`~rlkit.buffers.RolloutBuffer`.

    Use: ``attach`` the nets, normalizers and optimizers, ``resume``, ``start``, then per update ``rollout``,
    ``log`` and ``end_of_update`` (True: stop), and finally ``finish``. The training envs restart after every
    checkpoint, so that a resumed run repeats the uninterrupted one exactly (see :mod:`rlkit.run`).
    """

    restart_envs_at_checkpoint = True

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.reward_scaler: RewardScaler | None = None
        self.reward_model: RewardModel | None = None
        self.reward_stats: dict[str, float] = {}  # the reward model's statistics of the last rollout

    def attach(  # type: ignore[override]
        self,
        actor: nn.Module,
        critic: nn.Module,
        obs_rms: RunningMeanStd | None,
        reward_scaler: RewardScaler | None,
        reward_model: RewardModel | None = None,
        **optimizers: torch.optim.Optimizer,
    ) -> None:
        """Register what the rollout uses and what a checkpoint saves (``None`` normalizers are skipped)."""
        if reward_model is not None and not isinstance(reward_model, RewardModel):
            raise TypeError(f"reward_model must have relabel(buffer), state_dict() and load_state_dict() (a "
                            f"rlkit.onpolicy.rollout.RewardModel), got {type(reward_model).__name__}")
        super().attach(actor, obs_rms, critic=critic, reward_scaler=reward_scaler, reward_model=reward_model,
                       **optimizers)
        self.reward_scaler, self.reward_model = reward_scaler, reward_model

    def rollout(self, buffer: RolloutBuffer) -> list[tuple[float, int]]:
        """:func:`collect_rollout` from the current observation; returns the episodes that finished.

        With a reward model the stored rewards are then replaced by its own (scaled by the reward scaler,
        step by step, as the env's would have been); its statistics go to ``reward_stats``."""
        assert self.actor is not None and self.critic is not None, "call attach() first"
        start, env_before = time.perf_counter(), self.timings["env"]
        scaler = self.reward_scaler if self.reward_model is None else None
        observe = getattr(self.reward_model, "observe", None)  # optional: a reward model that reads the infos
        self.obs, episodes = collect_rollout(
            self.envs, self.obs, self.actor, self.critic, buffer, self.obs_rms, scaler, self.timings, observe
        )
        self.timings["policy"] += time.perf_counter() - start - (self.timings["env"] - env_before)
        self.timings["steps"] += buffer.batch_size
        if self.reward_model is not None:
            with self.timer("reward_model"):
                rewards, self.reward_stats = self.reward_model.relabel(buffer)
                rewards = np.asarray(rewards, dtype=np.float32)
                if rewards.shape != buffer.rewards.shape or not np.isfinite(rewards).all():
                    raise ValueError(f"the reward model returned rewards of shape {rewards.shape} (finite: "
                                     f"{bool(np.isfinite(rewards).all())}); expected finite "
                                     f"{buffer.rewards.shape} (num_steps, num_envs)")
                if self.reward_scaler is not None:
                    dones = (buffer.terminated + buffer.truncated) > 0
                    rewards = np.stack([self.reward_scaler.scale(r, d) for r, d in zip(rewards, dones)])
                buffer.rewards[:] = rewards
        return episodes

    def on_env_restart(self) -> None:
        """The discounted returns the reward scaler tracks restart with the episodes."""
        if self.reward_scaler is not None and self.reward_scaler.returns is not None:
            self.reward_scaler.returns[:] = 0.0
