"""Vanilla policy gradient: REINFORCE with a learned value baseline (Spinning Up's VPG).

Pseudocode (Spinning Up, "Vanilla Policy Gradient"), one line each below:

    for batch k = 0, 1, ...:
        collect T steps of N envs with pi_theta_k
        R_t <- reward-to-go (bootstrapped with V at time limits and at the batch's end)
        A_t <- R_t - V_phi(s_t)                          (GAE with lambda = 1; lambda < 1 trades bias for variance)
        theta <- one Adam step on L^PG = -E[log pi_theta(a|s) A]
        phi <- train_v_iters Adam steps on L^V = 1/2 E[(V_phi(s) - R)^2]

The rollout and the run's bookkeeping are shared with PPO (:mod:`rlkit.onpolicy.rollout`); the two pieces
students write in notebook 02 (``advantages_and_returns``, ``policy_gradient_loss``) are arguments.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from rlkit.logger import Logger
from rlkit.normalizer import RewardScaler, RunningMeanStd
from rlkit.onpolicy.functions import checked_targets, resolve_functions
from rlkit.onpolicy.rollout import OnPolicyResult, TrainingRun, make_actor_critic, make_buffer, torch_settings
from rlkit.onpolicy.values import explained_variance
from rlkit.run import RunConfig

__all__ = ["VPGConfig", "VPGResult", "train_vpg"]

VPGResult = OnPolicyResult


@dataclass
class VPGConfig(RunConfig):
    """VPG hyperparameters; defaults are tuned for CartPole-v1 on a laptop CPU (see tests/test_vpg.py)."""

    num_envs: int = 8  # parallel envs in one synchronous vector env
    num_steps: int = 250  # steps per env per batch; batch = num_envs * num_steps
    total_steps: int = 500_000  # env steps to train for (summed over envs)
    pi_lr: float = 1e-2  # Adam step size of the policy (one step per batch)
    vf_lr: float = 1e-3  # Adam step size of the value function
    train_v_iters: int = 40  # value-function steps per batch
    vf_minibatch_size: int | None = None  # samples per value step (None: the whole batch)
    gamma: float = 0.99  # discount factor
    gae_lambda: float = 1.0  # 1: A = reward-to-go - V (REINFORCE with baseline); < 1: GAE(lambda)
    norm_adv: bool = True  # normalize advantages over the batch to mean 0, std 1
    ent_coef: float = 0.0  # weight of the entropy bonus
    max_grad_norm: float | None = None  # clip the policy's gradient norm to this (None: no clipping)
    normalize_obs: bool = True  # running mean/std observation normalization (frozen for evaluation)
    normalize_reward: bool = False  # divide rewards by the running std of the discounted return
    hidden: tuple[int, ...] = (64, 64)  # hidden layer sizes of actor and critic
    activation: str = "Tanh"  # activation between layers (a name in rlkit.nets.ACTIVATIONS)
    log_std_init: float = -0.5  # initial log std of the Gaussian policy (continuous actions only)
    eval_every: int | None = 20_000  # env steps between evaluations (None: only at the end)
    # eval_episodes, stop_at_return, stop_at_metric, keep_best_metric, checkpoint_every, torch_threads, seed:
    # see rlkit.run.RunConfig

    @property
    def batch_size(self) -> int:
        """Transitions per batch: ``num_envs * num_steps``."""
        return self.num_envs * self.num_steps


def train_vpg(
    env_id: str,
    config: VPGConfig | None = None,
    *,
    advantages_and_returns: Callable[..., Any] | None = None,
    policy_gradient_loss: Callable[..., Any] | None = None,
    logger: Logger | None = None,
    dashboard: Any | None = None,
    checkpoint_dir: str | Path | None = None,
    progress: bool = True,
) -> VPGResult:
    """Train VPG (REINFORCE with a value baseline) on ``env_id``; same arguments and result as ``train_ppo``.

    Logged per batch: episode_return, policy_loss, value_loss, entropy, approx_kl (how far the one policy
    step moved pi), explained_variance, steps_per_s; and eval_return at every evaluation.
    ``advantages_and_returns(buffer, gamma, lam)`` and ``policy_gradient_loss(log_prob, weights)`` are the
    student's functions (required; ``"reference"`` or the switch ``RLKIT_REFERENCE_ANSWERS=1`` takes the
    answer key's where installed, see :mod:`rlkit.resolve`).
    """
    cfg = config or VPGConfig()
    fns = resolve_functions("train_vpg", advantages_and_returns=advantages_and_returns,
                            policy_gradient_loss=policy_gradient_loss)
    run = TrainingRun("VPG", env_id, cfg, logger, dashboard, checkpoint_dir, progress)  # envs, eval, logs, checkpoints
    with torch_settings(cfg.torch_threads), run:  # one torch thread; envs closed even if training is interrupted
        actor, critic = make_actor_critic(run.envs, cfg.hidden, cfg.activation, cfg.log_std_init)
        pi_optimizer = torch.optim.Adam(actor.parameters(), lr=cfg.pi_lr)
        vf_optimizer = torch.optim.Adam(critic.parameters(), lr=cfg.vf_lr)
        obs_shape = run.envs.single_observation_space.shape
        obs_rms = RunningMeanStd(obs_shape) if cfg.normalize_obs else None
        reward_scaler = RewardScaler(cfg.gamma) if cfg.normalize_reward else None
        buffer = make_buffer(run.envs, cfg.num_steps)
        num_batches = max(cfg.total_steps // cfg.batch_size, 1)

        run.attach(actor, critic, obs_rms, reward_scaler, pi_optimizer=pi_optimizer, vf_optimizer=vf_optimizer)
        step = run.resume()  # 0, or the step of the newest checkpoint in checkpoint_dir
        run.start()  # evaluate the initial policy
        batch = step // cfg.batch_size
        while not run.finished and batch < num_batches:
            iteration_start = time.perf_counter()

            # 1. Rollout: T steps of N envs with the current policy.
            episodes = run.rollout(buffer)

            with run.timer("update"):
                # 2. Advantages: A = reward-to-go - V (lambda = 1), bootstrapped at time limits and batch end.
                advantages, returns = checked_targets(fns["advantages_and_returns"](buffer, cfg.gamma, cfg.gae_lambda),
                                                      buffer.rewards.shape)
                data = {k: v.reshape(cfg.batch_size, *v.shape[2:]) for k, v in buffer.tensors().items()}
                adv = torch.from_numpy(advantages).reshape(-1)
                ret = torch.from_numpy(returns).reshape(-1)
                if cfg.norm_adv:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)  # A <- (A - mean) / std over the batch

                # 3. Policy: one gradient step on the whole batch.
                log_prob, entropy = actor.log_prob_and_entropy(data["obs"], data["actions"])  # log pi_theta(a|s), H
                entropy = entropy.mean()
                pi_loss = fns["policy_gradient_loss"](log_prob, adv) - cfg.ent_coef * entropy  # -E[log pi * A] - c H
                pi_optimizer.zero_grad(set_to_none=True)
                pi_loss.backward()
                if cfg.max_grad_norm is not None:
                    nn.utils.clip_grad_norm_(actor.parameters(), cfg.max_grad_norm)  # ||g|| <= max_grad_norm
                pi_optimizer.step()

                # 4. Value function: regress V_phi(s) onto the returns.
                v_loss = torch.tensor(float("nan"))
                for _ in range(cfg.train_v_iters):
                    idx = (
                        torch.from_numpy(run.rng.integers(0, cfg.batch_size, cfg.vf_minibatch_size))
                        if cfg.vf_minibatch_size
                        else slice(None)
                    )
                    v_loss = 0.5 * (critic(data["obs"][idx]) - ret[idx]).square().mean()  # 1/2 E[(V(s) - R)^2]
                    vf_optimizer.zero_grad(set_to_none=True)
                    v_loss.backward()
                    vf_optimizer.step()

                with torch.no_grad():
                    log_ratio = actor.log_prob(data["obs"], data["actions"]) - data["log_probs"]
                    approx_kl = float(((log_ratio.exp() - 1.0) - log_ratio).mean())  # k3 KL(pi_old || pi)
            batch += 1
            step = batch * cfg.batch_size
            run.log(
                step,
                episodes,
                policy_loss=float(pi_loss.detach()),
                value_loss=float(v_loss.detach()),
                entropy=float(entropy.detach()),
                approx_kl=approx_kl,
                explained_variance=explained_variance(buffer.values, returns),
                steps_per_s=cfg.batch_size / (time.perf_counter() - iteration_start),
            )
            run.end_of_update(step, last=batch == num_batches)  # evaluate, checkpoint, stop when done or solved
        return run.finish(step)
