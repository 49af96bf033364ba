"""The policy-gradient math, one small named function per equation (instructor-only: students write these).

Conventions: rollout arrays are ``(T, N)`` (time x env), numpy in and numpy out (CPU torch tensors are
accepted); ``terminated``/``truncated``/``dones`` are 0/1 (or bool) per step and mark the step on which an
episode ended. Losses take and return torch tensors so they can be differentiated.

    reward-to-go        R_t = r_t + gamma * (1 - d_t) * R_{t+1}
    TD error            delta_t = r_t + gamma * (1 - term_t) * V(s_{t+1}) - V(s_t)
    GAE(gamma, lambda)  A_t = delta_t + gamma * lambda * (1 - done_t) * A_{t+1},  returns = A + V
    policy gradient     L^PG = -E[log pi(a|s) * w]
    PPO clip            L^CLIP = -E[min(r A, clip(r, 1 - eps, 1 + eps) A)],  r = pi(a|s) / pi_old(a|s)
    value loss          L^V = 1/2 E[(V(s) - R)^2]  (optionally clipped around V_old, as in PPO2)
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from rlkit.onpolicy.values import next_state_values, to_numpy

__all__ = [
    "clipped_surrogate_loss",
    "discount_cumsum",
    "gae_advantages",
    "gae_targets",
    "policy_gradient_loss",
    "reinforce_targets",
    "reward_to_go",
    "value_loss",
]


def discount_cumsum(x: Any, gamma: float) -> np.ndarray:
    """Discounted cumulative sum along axis 0: ``y_t = sum_{k>=t} gamma^(k-t) x_k`` (one episode, no ends)."""
    x = to_numpy(x)
    y = np.zeros_like(x)
    running = np.zeros_like(x[0]) if x.size else 0.0
    for t in reversed(range(x.shape[0])):
        running = x[t] + gamma * running  # y_t = x_t + gamma * y_{t+1}
        y[t] = running
    return y


def reward_to_go(rewards: Any, dones: Any, gamma: float, last_values: Any = None) -> np.ndarray:
    """Discounted reward-to-go of a ``(T, N)`` batch that restarts after every step flagged ``dones``.

    ``last_values`` (shape ``(N,)``, default 0) is the value that follows the last step of an episode the
    batch cut off; leave it None for REINFORCE without a critic.
    """
    rewards, dones = to_numpy(rewards), to_numpy(dones)
    returns = np.zeros_like(rewards)
    running = np.zeros_like(rewards[0]) if last_values is None else to_numpy(last_values).copy()
    for t in reversed(range(rewards.shape[0])):
        running = rewards[t] + gamma * (1.0 - dones[t]) * running  # R_t = r_t + gamma (1 - d_t) R_{t+1}
        returns[t] = running
    return returns.astype(np.float32)


def gae_advantages(
    rewards: Any,
    values: Any,
    next_values: Any,
    terminated: Any,
    truncated: Any,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Generalized Advantage Estimation over a ``(T, N)`` rollout; returns ``(advantages, returns)``.

    ``next_values[t]`` is V(s_{t+1}) (see :func:`next_state_values`; on truncated steps, V(final_obs)).
    Termination zeroes the bootstrap (the episode is over); truncation keeps it (the episode was cut by a
    time limit). Either ends the recursion, because the next row belongs to a new episode.
    """
    rewards, values, next_values = to_numpy(rewards), to_numpy(values), to_numpy(next_values)
    terminated, truncated = to_numpy(terminated), to_numpy(truncated)
    dones = np.maximum(terminated, truncated)
    advantages = np.zeros_like(rewards)
    last_gae = np.zeros_like(rewards[0])
    for t in reversed(range(rewards.shape[0])):
        delta = rewards[t] + gamma * (1.0 - terminated[t]) * next_values[t] - values[t]  # r + g V(s') - V(s)
        last_gae = delta + gamma * lam * (1.0 - dones[t]) * last_gae  # A_t = delta_t + g l (1 - d_t) A_{t+1}
        advantages[t] = last_gae
    returns = advantages + values  # value target R_t = A_t + V(s_t) (TD(lambda) return)
    return advantages.astype(np.float32), returns.astype(np.float32)


def policy_gradient_loss(log_prob: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Surrogate whose gradient is the policy gradient: ``-(log pi(a|s) * w).mean()``; ``w`` is a constant."""
    return -(log_prob * weights.detach()).mean()  # grad = -E[grad log pi(a|s) * w]


def clipped_surrogate_loss(
    log_prob: torch.Tensor, old_log_prob: torch.Tensor, advantages: torch.Tensor, clip_coef: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """PPO's clipped surrogate; returns ``(loss, approx_kl, clip_fraction)``, the last two without grad.

    ``approx_kl`` is the k3 estimator of KL(pi_old || pi), ``E[(r - 1) - log r]`` (unbiased, never
    negative); ``clip_fraction`` is the share of samples whose ratio lies outside ``[1 - eps, 1 + eps]``.
    """
    advantages = advantages.detach()
    log_ratio = log_prob - old_log_prob.detach()
    ratio = log_ratio.exp()  # r = pi(a|s) / pi_old(a|s)
    unclipped = ratio * advantages  # r A
    clipped = ratio.clamp(1.0 - clip_coef, 1.0 + clip_coef) * advantages  # clip(r, 1 - eps, 1 + eps) A
    loss = -torch.min(unclipped, clipped).mean()  # L^CLIP = -E[min(r A, clip(r) A)]
    with torch.no_grad():
        approx_kl = ((ratio - 1.0) - log_ratio).mean()  # k3: E[(r - 1) - log r] ~ KL(pi_old || pi)
        clip_fraction = ((ratio - 1.0).abs() > clip_coef).float().mean()
    return loss, approx_kl, clip_fraction


def value_loss(
    values: torch.Tensor,
    returns: torch.Tensor,
    old_values: torch.Tensor | None = None,
    clip_coef: float | None = None,
) -> torch.Tensor:
    """``1/2 E[(V(s) - R)^2]``; with ``old_values`` and ``clip_coef``, PPO2's pessimistic clipped version."""
    returns = returns.detach()
    unclipped = (values - returns) ** 2  # (V - R)^2
    if old_values is None or clip_coef is None:
        return 0.5 * unclipped.mean()
    old_values = old_values.detach()
    v_clipped = old_values + (values - old_values).clamp(-clip_coef, clip_coef)  # V_old + clip(V - V_old)
    return 0.5 * torch.max(unclipped, (v_clipped - returns) ** 2).mean()  # 1/2 E[max(unclipped, clipped)]



def reinforce_targets(buffer: Any, gamma: float, lam: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """REINFORCE with a baseline from a RolloutBuffer: ``returns`` = reward-to-go, ``advantages = R - V``.

    A time limit folds V(final_obs) into that step's reward (``r + gamma V``), so the reward-to-go that
    restarts at every episode end still bootstraps a truncation; ``lam`` is ignored (this is lambda = 1).
    """
    rewards = buffer.rewards + gamma * buffer.bootstrap_values  # bootstrap_values is 0 except at time limits
    dones = np.maximum(buffer.terminated, buffer.truncated)
    returns = reward_to_go(rewards, dones, gamma, buffer.last_values)  # R_t, bootstrapped at the batch's end
    return (returns - buffer.values).astype(np.float32), returns  # A_t = R_t - V(s_t)


def gae_targets(buffer: Any, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """GAE(gamma, lambda) advantages and TD(lambda) returns of a RolloutBuffer (the fix of notebook 03's bug).

    Termination stops the bootstrap; truncation bootstraps from V(final_obs), not from the reset obs.
    """
    next_values = next_state_values(buffer.values, buffer.last_values, buffer.truncated, buffer.bootstrap_values)
    return gae_advantages(buffer.rewards, buffer.values, next_values, buffer.terminated, buffer.truncated, gamma, lam)
