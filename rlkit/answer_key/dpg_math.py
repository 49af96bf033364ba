"""The deterministic-policy-gradient math, one small named function per equation (instructor-only: students
write these in notebooks 04, DDPG with TD3's fixes, and 05, D4PG).

Conventions: torch in, torch out, batch first. ``reward``, ``terminated`` (0/1 or bool: the episode ended in
a terminal state; a time-limit truncation is *not* a termination and keeps the bootstrap) and Q values are
``(B,)``; actions are ``(B, act_dim)`` with per-dimension bounds ``low``/``high`` (floats, arrays or
tensors); categorical distributions are ``(B, K)`` over a fixed support ``z`` of shape ``(K,)``. ``gamma``
or ``discount`` is a float or a per-sample ``(B,)`` tensor: an n-step transition of m <= n steps carries
gamma^m. Targets carry no gradient (they are returned detached).

    critic target        y = r + gamma * (1 - term) * Q'(s', mu'(s'))
    TD3 target           y = r + gamma * (1 - term) * min(Q1'(s', a~), Q2'(s', a~))
    smoothing (TD3)      a~ = clip(mu'(s') + clip(eps, -c, c) * scale, low, high),  eps ~ N(0, sigma^2)
    exploration          a = clip(mu(s) + sigma * scale * N(0, 1), low, high),  scale = (high - low) / 2
    Polyak averaging     theta' <- tau * theta + (1 - tau) * theta'
    actor loss (DPG)     L^mu = -E[Q(s, mu(s))]   (grad = -E[grad_a Q(s, a)|_{a=mu(s)} * grad_theta mu(s)])
    support              z_i = v_min + i * dz,  dz = (v_max - v_min) / (K - 1),  v_max ~ r_max / (1 - gamma)
    projection (C51)     m_i = sum_j p_j * clip(1 - |clip(r + gamma (1 - term) z_j, v_min, v_max) - z_i| / dz, 0, 1)
    critic loss (D4PG)   L^Z = -sum_i m_i * log softmax(logits)_i   (per sample; the caller takes the mean)
    n-step return        R = sum_{k<m} gamma^k r_{t+k},  discount = gamma^m,  m = steps to the window's first end
    PER weights          w_i = (N * P(i))^-beta / max_j (N * P(j))^-beta
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

__all__ = [
    "actor_loss",
    "categorical_critic_loss",
    "critic_target",
    "importance_weights",
    "n_step_return",
    "noisy_action",
    "polyak_update",
    "projected_distribution",
    "smoothed_target_action",
    "td3_target",
]


def critic_target(
    reward: torch.Tensor, terminated: torch.Tensor, next_q: torch.Tensor, gamma: float | torch.Tensor
) -> torch.Tensor:
    """The one-step (or n-step, with ``gamma`` = gamma^m per sample) TD target, detached, shape ``(B,)``.

    ``next_q`` is the target critic at the target actor's action, Q'(s', mu'(s')); termination zeroes the
    bootstrap, truncation keeps it (the replay buffer stores the true s' of a truncated step).
    """
    not_done = 1.0 - terminated.to(next_q.dtype)  # (1 - term): 0 where the episode really ended
    return (reward + gamma * not_done * next_q).detach()  # y = r + gamma (1 - term) Q'(s', mu'(s'))


def td3_target(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    next_q1: torch.Tensor,
    next_q2: torch.Tensor,
    gamma: float | torch.Tensor,
) -> torch.Tensor:
    """TD3's clipped double-Q target: the smaller of the two target critics bootstraps, detached, ``(B,)``."""
    next_q = torch.minimum(next_q1, next_q2)  # min(Q1', Q2')(s', a~): fights Q overestimation
    return critic_target(reward, terminated, next_q, gamma)  # y = r + gamma (1 - term) min(Q1', Q2')


def _action_scale(like: torch.Tensor, low: Any, high: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(low, high, scale)`` as tensors on ``like``'s device and dtype; ``scale = (high - low) / 2``."""
    low_t = torch.as_tensor(low, dtype=like.dtype, device=like.device)
    high_t = torch.as_tensor(high, dtype=like.dtype, device=like.device)
    return low_t, high_t, (high_t - low_t) / 2.0  # half the range: max_action for bounds [-max, max]


def smoothed_target_action(
    target_action: torch.Tensor, policy_noise: float, noise_clip: float, low: Any, high: Any
) -> torch.Tensor:
    """TD3's target policy smoothing: the target actor's action plus clipped Gaussian noise, within bounds.

    ``policy_noise`` and ``noise_clip`` are in units of the action scale ``(high - low) / 2``, so TD3's
    0.2 and 0.5 mean the same on every env. For the usual symmetric bounds ``[-max_action, max_action]``
    this is exactly Fujimoto et al.'s TD3 (``policy_noise * max_action``, ``noise_clip * max_action``) and
    CleanRL (``clip(N(0, 0.2^2), -0.5, 0.5) * action_scale``).
    """
    low_t, high_t, scale = _action_scale(target_action, low, high)
    eps = (torch.randn_like(target_action) * policy_noise).clamp(-noise_clip, noise_clip)  # clip(N(0, s^2), -c, c)
    return torch.clamp(target_action + eps * scale, low_t, high_t)  # a~ = clip(mu'(s') + eps * scale, low, high)


def noisy_action(action: torch.Tensor, sigma: float, low: Any, high: Any) -> torch.Tensor:
    """Gaussian exploration: ``clip(a + sigma * scale * N(0, 1), low, high)``, ``scale = (high - low) / 2``.

    As in CleanRL (``exploration_noise * action_scale``, 0.1 by default) and acme's D4PG (sigma 0.3 on
    actions in [-1, 1]). The caller runs it under ``torch.no_grad()``: exploration is not differentiated.
    """
    low_t, high_t, scale = _action_scale(action, low, high)
    noise = sigma * scale * torch.randn_like(action)  # sigma * scale * N(0, 1)
    return torch.clamp(action + noise, low_t, high_t)  # keep the action inside the bounds


def polyak_update(target: nn.Module, online: nn.Module, tau: float) -> None:
    """In place and without gradient: ``theta' <- tau * theta + (1 - tau) * theta'`` for every parameter;
    buffers (e.g. normalization statistics) are copied. ``tau = 1`` is the hard copy (acme's periodic
    target update), ``tau = 0`` leaves the target as it is.

    It uses the fused multi-tensor ops ``torch._foreach_mul_`` / ``torch._foreach_add_`` (one kernel launch
    per op for all parameters, instead of a Python loop over them), as SB3 and torch's own optimizers do.
    """
    target_params, online_params = list(target.parameters()), list(online.parameters())
    if len(target_params) != len(online_params):
        raise ValueError(f"polyak_update: the target has {len(target_params)} parameter tensors and the online "
                         f"net {len(online_params)}; make the target a copy.deepcopy of the online net")
    with torch.no_grad():
        torch._foreach_mul_(target_params, 1.0 - tau)  # (1 - tau) * theta'
        torch._foreach_add_(target_params, online_params, alpha=tau)  # + tau * theta
        for target_buffer, online_buffer in zip(target.buffers(), online.buffers()):
            target_buffer.copy_(online_buffer)


def actor_loss(actor: nn.Module, critic: Any, obs: torch.Tensor) -> torch.Tensor:
    """The deterministic policy gradient as a loss: ``-Q(s, mu(s)).mean()``.

    Only the actor is stepped by it: rlkit's trainers freeze the critic's parameters while this loss is built
    (the gradient flows through Q to the action, not into Q's weights) and step only the actor's optimizer.
    ``critic(obs, action)`` returns ``(B,)``:
    TD3 passes Q1 only; D4PG passes the mean of the categorical critic, ``sum_i softmax(logits)_i z_i``.
    """
    return -critic(obs, actor(obs)).mean()  # L^mu = -E[Q(s, mu(s))]


def projected_distribution(
    next_probs: torch.Tensor,
    reward: torch.Tensor,
    terminated: torch.Tensor,
    discount: float | torch.Tensor,
    support: torch.Tensor,
) -> torch.Tensor:
    """The categorical (C51 / D4PG) target: the distribution of ``r + discount * (1 - term) * Z'`` projected
    onto the fixed, evenly spaced ``support``, shape ``(B, K)``, rows summing to 1, detached.

    Each shifted atom ``Tz_j`` is clipped to ``[v_min, v_max]``; its position on the grid is
    ``b = (Tz_j - v_min) / dz`` and its probability is split between the atoms ``l = floor(b)`` and
    ``u = ceil(b)`` in proportion to closeness: ``(u - b)`` to ``l`` and ``(b - l)`` to ``u``. When ``b`` is a
    whole number, ``l == u`` and both weights are 0: the classic C51 bug loses that mass. Here the lower
    weight becomes ``u + (l == u) - b`` = 1 (CleanRL's fix), so an atom hit exactly keeps all of it. A
    terminated row is a one- or two-hot at ``clip(r)``. O(B K): two ``scatter_add`` calls.

    next_probs: ``(B, K)``, the target critic's probabilities at ``(s', mu'(s'))``. reward, terminated:
    ``(B,)``. discount: a float or ``(B,)`` (gamma^m of an m-step transition). support: ``(K,)``.
    """
    z = support.to(next_probs.dtype)
    v_min, v_max, k = z[0], z[-1], z.numel()
    dz = (v_max - v_min) / (k - 1)
    reward = torch.as_tensor(reward, dtype=z.dtype, device=z.device).reshape(-1, 1)  # (B, 1)
    not_done = 1.0 - torch.as_tensor(terminated, device=z.device).to(z.dtype).reshape(-1, 1)  # (B, 1)
    discount = torch.as_tensor(discount, dtype=z.dtype, device=z.device).reshape(-1, 1)  # (B, 1) or (1, 1)
    target_atoms = (reward + discount * not_done * z).clamp(v_min, v_max)  # Tz_j = clip(r + g (1 - term) z_j)
    b = ((target_atoms - v_min) / dz).clamp(0, k - 1)  # the shifted atom's position on the grid
    lower, upper = b.floor().long(), b.ceil().long()  # its two neighbouring atoms l <= b <= u
    p = next_probs.detach()
    m = torch.zeros_like(p)
    m.scatter_add_(1, lower, p * (upper.to(z.dtype) + (lower == upper).to(z.dtype) - b))  # to l: (u - b), or 1
    m.scatter_add_(1, upper, p * (b - lower.to(z.dtype)))  # to u: (b - l)
    return m  # m_i = sum_j p_j * weight(Tz_j, z_i)


def categorical_critic_loss(logits: torch.Tensor, target_probs: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of the online critic's ``logits`` ``(B, K)`` against the projected target ``(B, K)``,
    per sample, shape ``(B,)``: the caller takes the mean (weighted by importance weights under PER, whose
    new priorities are these per-sample values). Log-softmax on the logits, never the log of probabilities.
    """
    log_probs = torch.log_softmax(logits, dim=-1)  # log softmax(logits)_i, stable
    return -(target_probs.detach() * log_probs).sum(-1)  # L^Z = -sum_i m_i log p_i, one per sample


def n_step_return(
    rewards: torch.Tensor, terminated: torch.Tensor, truncated: torch.Tensor, gamma: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The n-step transition of each window of ``n`` consecutive steps, ``(R, discount, done)``, each ``(M,)``.

    Row i holds the steps t, t+1, ..., t+n-1 of one env (``rewards``, ``terminated``, ``truncated``: ``(M, n)``);
    the window stops at its first end, m = 1 + the first k where the episode terminated or was truncated
    (m = n when it runs on), and what lies after that end belongs to another episode. ``R = sum_{k<m} gamma^k
    r_{t+k}``, ``discount = gamma^m``, ``done`` = the window ended in a termination (a truncation bootstraps).
    """
    rewards = torch.as_tensor(rewards, dtype=torch.float64)
    ended = torch.as_tensor(terminated, dtype=torch.bool) | torch.as_tensor(truncated, dtype=torch.bool)
    n = rewards.shape[1]
    k = torch.arange(n)
    first_end = torch.where(ended, k, n).min(dim=1).values  # index of the first end, n where there is none
    m = torch.clamp(first_end + 1, max=n)  # rewards summed
    inside = k < m[:, None]  # the steps of the window's own episode
    R = (torch.where(inside, gamma**k * rewards, 0.0)).sum(1)  # sum_{k<m} gamma^k r_{t+k}
    done = torch.as_tensor(terminated, dtype=torch.bool).gather(1, (m - 1)[:, None])[:, 0]  # terminated at t+m-1
    return R.float(), (gamma ** m.double()).float(), done


def importance_weights(probabilities: torch.Tensor, size: int, beta: float) -> torch.Tensor:
    """Prioritized replay's importance-sampling weights, ``(B,)``: ``w_i = (N P(i))^-beta`` normalized by their
    maximum, so the largest weight is 1 and the correction only ever scales the loss down.

    probabilities: ``(B,)``, P(i) of each sampled transition; size: N, transitions stored; beta in [0, 1].
    """
    w = (size * torch.as_tensor(probabilities, dtype=torch.float64)) ** -beta  # (N P(i))^-beta
    return (w / w.max()).float()  # / max_j w_j
