"""Proximal Policy Optimization (clipped surrogate, GAE, separate actor and critic), CleanRL-style.

Pseudocode (Schulman et al. 2017; the "37 implementation details" blog for the tricks), one line each below:

    for update k = 0, 1, ...:
        lr <- (1 - k / K) * lr_0                                   (anneal_lr)
        collect T steps of N envs with pi_old                      (obs normalization, reward scaling)
        A, R <- GAE(gamma, lambda) with V_old; V(final_obs) bootstraps time-limit truncations
        for each epoch, for each shuffled minibatch:
            A <- (A - mean A) / std A                              (norm_adv)
            L = L^CLIP(theta) - c_ent * H[pi] + c_vf * L^V(phi)    (clipped surrogate, clipped value loss)
            stop the update if approx KL(pi_old || pi) > target_kl
            one Adam step on L with the gradient norm clipped to max_grad_norm

The three pieces students write in notebook 03 (``advantages_and_returns``, ``clipped_surrogate_loss``,
``value_loss``) are arguments; the rollout and the run's bookkeeping (evaluation, logging, checkpoints) are
in :mod:`rlkit.onpolicy.rollout`, shared with VPG.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from rlkit.logger import Logger
from rlkit.normalizer import RewardScaler, RunningMeanStd
from rlkit.onpolicy.functions import checked_targets, resolve_functions
from rlkit.onpolicy.rollout import (
    OnPolicyResult,
    RewardModel,
    TrainingRun,
    make_actor_critic,
    make_buffer,
    torch_settings,
)
from rlkit.onpolicy.values import explained_variance
from rlkit.run import RunConfig

__all__ = ["PPOConfig", "PPOResult", "train_ppo"]

PPOResult = OnPolicyResult

_UPDATE_FIELDS = ("obs", "actions", "log_probs", "values")  # what a minibatch needs from the buffer


@dataclass
class PPOConfig(RunConfig):
    """PPO hyperparameters. Defaults follow CleanRL's ``ppo_continuous_action`` (MuJoCo), except 8 envs
    x 256 steps per rollout and 256-sample minibatches (same 2048-step batch, 4x fewer, larger Adam steps:
    ~3x the env steps/s on a CPU)."""

    num_envs: int = 8  # parallel envs in one synchronous vector env
    num_steps: int = 256  # steps per env per rollout; batch = num_envs * num_steps
    total_steps: int = 1_000_000  # env steps to train for (summed over envs)
    learning_rate: float = 3e-4  # Adam step size for actor and critic (one optimizer)
    anneal_lr: bool = True  # decay the learning rate linearly to 0 over the run
    gamma: float = 0.99  # discount factor
    gae_lambda: float = 0.95  # GAE lambda: 0 = one-step TD advantages, 1 = Monte Carlo returns minus V
    num_minibatches: int = 8  # minibatches per epoch (ignored when minibatch_size is set)
    minibatch_size: int | None = None  # samples per minibatch; None: batch // num_minibatches
    update_epochs: int = 10  # passes over each batch
    norm_adv: bool = True  # normalize advantages per minibatch to mean 0, std 1
    clip_coef: float = 0.2  # epsilon: the ratio pi/pi_old is clipped to [1 - eps, 1 + eps]
    clip_vloss: bool = True  # clip V around V_old by clip_coef as well (PPO2's value clipping)
    ent_coef: float = 0.0  # weight of the entropy bonus
    vf_coef: float = 0.5  # weight of the value loss
    max_grad_norm: float = 0.5  # clip the global gradient norm to this
    target_kl: float | None = None  # stop the update early once approx KL exceeds this (None: never)
    desired_kl: float | None = None  # adapt the lr to keep approx KL near this (rsl_rl); overrides anneal_lr
    normalize_obs: bool = True  # running mean/std observation normalization (frozen for evaluation)
    normalize_reward: bool = True  # divide rewards by the running std of the discounted return
    hidden: tuple[int, ...] = (64, 64)  # hidden layer sizes of actor and critic
    activation: str = "Tanh"  # activation between layers (a name in rlkit.nets.ACTIVATIONS)
    log_std_init: float = 0.0  # initial log std of the Gaussian policy (continuous actions only)
    eval_every: int | None = 50_000  # env steps between evaluations (None: only at the end)
    # eval_episodes, stop_at_return, stop_at_metric, keep_best_metric, checkpoint_every, torch_threads, seed:
    # see rlkit.run.RunConfig

    @property
    def batch_size(self) -> int:
        """Transitions per rollout: ``num_envs * num_steps``."""
        return self.num_envs * self.num_steps

    @property
    def minibatch(self) -> int:
        """Samples per minibatch."""
        return self.minibatch_size or max(self.batch_size // self.num_minibatches, 1)


def train_ppo(
    env_id: str,
    config: PPOConfig | None = None,
    *,
    advantages_and_returns: Callable[..., Any] | None = None,
    clipped_surrogate_loss: Callable[..., Any] | None = None,
    value_loss: Callable[..., Any] | None = None,
    logger: Logger | None = None,
    dashboard: Any | None = None,
    checkpoint_dir: str | Path | None = None,
    progress: bool = True,
    env_kwargs: dict[str, Any] | None = None,
    eval_fn: Callable[[nn.Module, RunningMeanStd | None], Mapping[str, float]] | None = None,
    reward_model: RewardModel | None = None,
) -> PPOResult:
    """Train PPO on ``env_id`` (Discrete or Box actions) and return the nets, normalizer and eval curve.

    ``logger`` receives one row per update (episode_return, policy_loss, value_loss, entropy, approx_kl,
    clip_fraction, explained_variance, learning_rate, steps_per_s) and every evaluation (eval_return);
    ``dashboard`` (an ``rlkit.dashboard.Dashboard`` not already following ``logger``) gets the same rows.
    With ``checkpoint_dir`` the run saves every ``config.checkpoint_every`` steps and, called again with
    the same arguments, resumes from the newest checkpoint and ends exactly as an uninterrupted run would.
    ``advantages_and_returns(buffer, gamma, lam)``, ``clipped_surrogate_loss`` and ``value_loss`` are the
    student's functions (required; ``"reference"`` or the switch ``RLKIT_REFERENCE_ANSWERS=1`` takes the
    answer key's where installed, see :mod:`rlkit.resolve`). ``env_kwargs`` go to the env
    factories (e.g. ``config`` and ``observation_fn`` of a ``"go2:..."`` env); ``eval_fn(actor, obs_rms)``
    returns the task's own measures (e.g. success rate), logged and kept in the history at every evaluation.
    ``reward_model`` (GAIL, AMP: :class:`~rlkit.onpolicy.rollout.RewardModel`) replaces the env's rewards
    after each rollout with its own; the env's true return is still what is logged, evaluated and stopped on.
    """
    cfg = config or PPOConfig()
    fns = resolve_functions("train_ppo", advantages_and_returns=advantages_and_returns,
                            clipped_surrogate_loss=clipped_surrogate_loss, value_loss=value_loss)
    run = TrainingRun("PPO", env_id, cfg, logger, dashboard, checkpoint_dir, progress, env_kwargs,
                      eval_fn)  # envs, eval, logs, checkpoints
    with torch_settings(cfg.torch_threads), run:  # one torch thread; envs closed even if training is interrupted
        actor, critic = make_actor_critic(run.envs, cfg.hidden, cfg.activation, cfg.log_std_init)
        params = [*actor.parameters(), *critic.parameters()]
        optimizer = torch.optim.Adam(params, lr=cfg.learning_rate, eps=1e-5, fused=True)
        obs_shape = run.envs.single_observation_space.shape
        obs_rms = RunningMeanStd(obs_shape) if cfg.normalize_obs else None
        reward_scaler = RewardScaler(cfg.gamma) if cfg.normalize_reward else None
        buffer = make_buffer(run.envs, cfg.num_steps, raw_obs=reward_model is not None)
        num_updates = max(cfg.total_steps // cfg.batch_size, 1)

        run.attach(actor, critic, obs_rms, reward_scaler, reward_model,
                   optimizer=optimizer)  # what rollouts use and checkpoints save
        step = run.resume()  # 0, or the step of the newest checkpoint in checkpoint_dir
        run.start()  # evaluate the initial policy
        update = step // cfg.batch_size
        while not run.finished and update < num_updates:
            iteration_start = time.perf_counter()
            if cfg.anneal_lr and cfg.desired_kl is None:
                optimizer.param_groups[0]["lr"] = (1.0 - update / num_updates) * cfg.learning_rate

            # 1. Rollout: T steps of N envs with the current policy (and a reward model's rewards, if any).
            episodes = run.rollout(buffer)

            # 2. Advantages: GAE(gamma, lambda), V(final_obs) bootstrapping truncated steps.
            with run.timer("update"):
                advantages, returns = checked_targets(fns["advantages_and_returns"](buffer, cfg.gamma, cfg.gae_lambda),
                                                      buffer.rewards.shape)

                # 3. Update: epochs of shuffled minibatches.
                stats = _update(actor, critic, optimizer, params, buffer, advantages, returns, run.rng, cfg, fns)
            if cfg.desired_kl is not None:
                optimizer.param_groups[0]["lr"] = adaptive_learning_rate(
                    optimizer.param_groups[0]["lr"], stats["approx_kl"], cfg.desired_kl)
            update += 1
            step = update * cfg.batch_size
            stats["explained_variance"] = explained_variance(buffer.values, returns)
            stats["learning_rate"] = optimizer.param_groups[0]["lr"]
            stats["steps_per_s"] = cfg.batch_size / (time.perf_counter() - iteration_start)
            run.log(step, episodes, **stats, **run.reward_stats)
            run.end_of_update(step, last=update == num_updates)  # evaluate, checkpoint, stop when done or solved
        return run.finish(step)


def adaptive_learning_rate(lr: float, approx_kl: float, desired_kl: float,
                           factor: float = 1.5, lo: float = 1e-5, hi: float = 1e-2) -> float:
    """rsl_rl's KL-adaptive step size: divide by ``factor`` when KL > 2 desired, multiply when KL < desired / 2."""
    if approx_kl != approx_kl:  # NaN: no gradient step was taken
        return lr
    if approx_kl > 2.0 * desired_kl:
        return max(lr / factor, lo)
    if approx_kl < 0.5 * desired_kl:
        return min(lr * factor, hi)
    return lr


def _update(
    actor: nn.Module,
    critic: nn.Module,
    optimizer: torch.optim.Optimizer,
    params: list[nn.Parameter],
    buffer: Any,
    advantages: Any,
    returns: Any,
    rng: Any,
    cfg: PPOConfig,
    fns: dict[str, Callable[..., Any]],
) -> dict[str, float]:
    """PPO's epochs over minibatches; returns the mean of each loss statistic over the steps taken."""
    totals = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0, "clip_fraction": 0.0}
    n_steps = 0
    for _epoch in range(cfg.update_epochs):
        for mb in buffer.minibatches(cfg.minibatch, rng, _UPDATE_FIELDS, advantages=advantages, returns=returns):
            log_prob, entropy = actor.log_prob_and_entropy(mb["obs"], mb["actions"])  # log pi_theta(a|s), H[pi]
            entropy = entropy.mean()
            adv = mb["advantages"]
            if cfg.norm_adv and adv.numel() > 1:
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)  # A <- (A - mean) / std, per minibatch
            surrogate = fns["clipped_surrogate_loss"]
            pg_loss, approx_kl, clip_fraction = surrogate(log_prob, mb["log_probs"], adv, cfg.clip_coef)
            if cfg.target_kl is not None and float(approx_kl) > cfg.target_kl:
                return _means(totals, n_steps, approx_kl=float(approx_kl))  # early stop: pi moved too far
            v_loss = fns["value_loss"](
                critic(mb["obs"]),
                mb["returns"],
                mb["values"] if cfg.clip_vloss else None,  # V_old for PPO2's value clipping
                cfg.clip_coef if cfg.clip_vloss else None,
            )
            loss = pg_loss - cfg.ent_coef * entropy + cfg.vf_coef * v_loss  # L^CLIP - c_ent H + c_vf L^V

            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)  # ||g|| <= max_grad_norm
            optimizer.step()

            n_steps += 1
            for key, value in (("policy_loss", pg_loss), ("value_loss", v_loss), ("entropy", entropy),
                               ("approx_kl", approx_kl), ("clip_fraction", clip_fraction)):
                totals[key] += float(value.detach())
    return _means(totals, n_steps)


def _means(totals: dict[str, float], n: int, **last: float) -> dict[str, float]:
    """Average accumulated statistics over ``n`` steps (the KL that stopped an update, if any, is kept)."""
    out = {k: (v / n if n else float("nan")) for k, v in totals.items()}
    out.update(last)
    out["gradient_steps"] = float(n)
    return out
