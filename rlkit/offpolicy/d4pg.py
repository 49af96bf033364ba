"""D4PG (Barth-Maron et al. 2018): DDPG with a categorical critic, n-step returns, prioritized replay, K actors.

Pseudocode, with the functions a student writes (notebook 04's ``noisy_action``, ``polyak_update`` and
``actor_loss``; notebook 05's ``projected_distribution`` and ``categorical_critic_loss``):

    the critic outputs K logits over fixed atoms z_1 < ... < z_K (51 on [v_min, v_max])
    for each env step: act with noisy_action(mu(s)); store n-step transitions (s, a, R, s', terminated, gamma^m)
    for each gradient step:
        p' = softmax(Z'(s', mu'(s')))                               # the target distribution's probabilities
        m = projected_distribution(p', R, terminated, gamma^m, z)   # Phi(R + gamma^m (1 - d) z) onto the atoms
        L_Z = E[w * categorical_critic_loss(Z(s, a), m)]            # cross-entropy; per-sample values -> priorities
        L_mu = actor_loss(mu, E[Z], s)                              # -E_z[Z(s, mu(s))] = -sum_i softmax_i z_i
        polyak_update(targets, online, tau)

Each of the four changes is a switch, so the ablation trains the same code with one change at a time:
``distributional`` (False: DDPG's scalar critic), ``n_step``, ``prioritized`` and ``num_envs`` (the K actors,
here stepped together in one process).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from rlkit.logger import Logger
from rlkit.nets import mlp
from rlkit.normalizer import RunningMeanStd
from rlkit.offpolicy.ddpg import DDPGAgent, DDPGConfig, check_config, ddpg_functions, frozen_parameters, target_copy
from rlkit.offpolicy.functions import checked_target, resolve_functions
from rlkit.offpolicy.loop import OffPolicyRun, replay_function_names, train_off_policy
from rlkit.offpolicy.replay import ReplayBatch
from rlkit.run import RunResult, torch_settings

__all__ = ["CategoricalQCritic", "D4PGAgent", "D4PGConfig", "ExpectedQ", "categorical_support", "support_bounds",
           "train_d4pg"]


def categorical_support(v_min: float, v_max: float, num_atoms: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """The ``num_atoms`` evenly spaced atoms ``z_i = v_min + i * dz`` from ``v_min`` to ``v_max``, shape ``(K,)``
    (acme's D4PG: 51 atoms on [-150, 150]); a clear error for an empty range or fewer than 2 atoms."""
    if not (math.isfinite(v_min) and math.isfinite(v_max)) or v_min >= v_max:
        raise ValueError(f"categorical_support: v_min ({v_min}) must be below v_max ({v_max}), both finite; "
                         "swap them, or take a symmetric range from support_bounds(r_max, gamma)")
    if isinstance(num_atoms, bool) or int(num_atoms) != num_atoms or num_atoms < 2:
        raise ValueError(f"categorical_support: num_atoms must be a whole number >= 2, got {num_atoms!r}; "
                         "D4PG and C51 use 51")
    return torch.linspace(v_min, v_max, int(num_atoms), dtype=dtype)  # z_i = v_min + i (v_max - v_min) / (K - 1)


def support_bounds(r_max: float, gamma: float, horizon: int | None = None) -> tuple[float, float]:
    """A symmetric ``(v_min, v_max)`` by acme's rule: ``v_max`` is the discounted return of the largest per-step
    reward ``r_max`` held forever, ``r_max / (1 - gamma)`` (with ``horizon``, over that many steps only), and
    ``v_min = -v_max``. acme's issue #57: rewards in [0, 1] at gamma 0.99 give 100; its D4PG takes 150."""
    if not r_max > 0:
        raise ValueError(f"support_bounds: r_max must be positive (the largest |reward| of one step), got {r_max}")
    if horizon is None:
        if not 0.0 <= gamma < 1.0:
            raise ValueError(f"support_bounds: gamma must lie in [0, 1) for r_max / (1 - gamma), got {gamma}; "
                             "pass horizon= (the episode length) for gamma = 1")
        v_max = r_max / (1.0 - gamma)  # sum_t gamma^t r_max
    else:
        if horizon < 1 or not 0.0 <= gamma <= 1.0:
            raise ValueError(f"support_bounds: need horizon >= 1 and gamma in [0, 1], got {horizon} and {gamma}")
        v_max = r_max * horizon if gamma == 1.0 else r_max * (1.0 - gamma**horizon) / (1.0 - gamma)  # sum_{t<H}
    return -v_max, v_max


class CategoricalQCritic(nn.Module):
    """Z(s, a): ``num_atoms`` logits of the return's distribution over fixed atoms, on the concatenation [s, a]."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], num_atoms: int,
                 activation: str = "ReLU") -> None:
        super().__init__()
        self.spec: dict[str, Any] = {"class": "CategoricalQCritic", "obs_dim": int(obs_dim), "act_dim": int(act_dim),
                                     "hidden": [int(h) for h in hidden], "num_atoms": int(num_atoms),
                                     "activation": activation}
        self.z_net = mlp([obs_dim + act_dim, *hidden, num_atoms], activation, inplace=True)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """Logits ``(batch, num_atoms)``."""
        return self.z_net(torch.cat([obs, act], dim=-1))


class ExpectedQ(nn.Module):
    """Q(s, a) = E[Z(s, a)] = sum_i softmax(logits)_i z_i, shape ``(batch,)``: what the actor climbs."""

    def __init__(self, critic: CategoricalQCritic, support: torch.Tensor) -> None:
        super().__init__()
        self.critic = critic
        self.register_buffer("support", support, persistent=False)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return (torch.softmax(self.critic(obs, act), dim=-1) * self.support).sum(-1)  # sum_i p_i z_i


@dataclass
class D4PGConfig(DDPGConfig):
    """D4PG: DDPG's fields plus the categorical critic's support; acme's defaults where they fit 2 cores
    (51 atoms, n = 5, uniform replay as acme's agent; ``prioritized=True`` for the paper's PER)."""

    distributional: bool = True  # False: DDPG's scalar critic (the ablation's "no categorical critic")
    num_atoms: int = 51  # atoms of the categorical critic
    v_min: float = -150.0  # the support's lowest atom (acme: -150 for dm_control; rule: support_bounds)
    v_max: float = 150.0  # the support's highest atom
    n_step: int = 5  # rewards summed per transition (the paper's largest single gain)


class D4PGAgent(DDPGAgent):
    """DDPG's agent with a categorical critic: the target is the projected distribution, the loss a
    cross-entropy, the actor climbs the critic's mean. Without ``distributional`` it is DDPG's agent."""

    def __init__(self, obs_dim: int, low: torch.Tensor, high: torch.Tensor, cfg: D4PGConfig,
                 fns: Mapping[str, Callable[..., Any]], rng: Any = None) -> None:
        super().__init__(obs_dim, low, high, cfg, fns, rng)
        if not cfg.distributional:
            return
        self.support = categorical_support(cfg.v_min, cfg.v_max, cfg.num_atoms)
        act_dim = int(low.numel())
        self.critic = CategoricalQCritic(obs_dim, act_dim, cfg.hidden, cfg.num_atoms, cfg.activation)
        self.critic_target = target_copy(self.critic)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, fused=True)
        self.expected_q = ExpectedQ(self.critic, self.support)

    def update(self, batch: ReplayBatch) -> dict[str, Any]:
        """One gradient step of the categorical critic and the actor; ``priorities`` are the per-sample losses."""
        cfg, fns = self.cfg, self.fns
        if not getattr(cfg, "distributional", False):
            return super().update(batch)
        with torch.no_grad():
            next_probs = torch.softmax(self.critic_target(batch.next_obs, self.actor_target(batch.next_obs)), -1)
            target = fns["projected_distribution"](next_probs, batch.reward, batch.terminated, batch.discount,
                                                   self.support)  # Phi(R + gamma^m (1 - d) z)
        target = checked_target(target, (len(batch), cfg.num_atoms), "projected_distribution", probabilities=True)
        per_sample = fns["categorical_critic_loss"](self.critic(batch.obs, batch.action), target)  # cross-entropy
        if not isinstance(per_sample, torch.Tensor) or tuple(per_sample.shape) != (len(batch),):
            raise ValueError(f"categorical_critic_loss must return one loss per sample, shape ({len(batch)},), got "
                             f"{tuple(getattr(per_sample, 'shape', ()))}: take the sum over atoms, not the mean "
                             "over the batch (the trainer weights and averages)")
        critic_loss = (batch.weights * per_sample).mean()  # E[w L_Z]
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        self.counters.updates += 1
        stats: dict[str, Any] = {"critic_loss": critic_loss.item(), "priorities": per_sample.detach().numpy()}
        if self.counters.updates % cfg.policy_delay == 0:
            with frozen_parameters(self.critic.parameters()):  # only dQ/da is needed, not the critic's weight gradients
                loss = fns["actor_loss"](self.actor, self.expected_q, batch.obs)  # -E[sum_i p_i(s, mu(s)) z_i]
            self.actor_optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.actor_optimizer.step()  # only the actor's parameters
            fns["polyak_update"](self.actor_target, self.actor, cfg.tau)
            fns["polyak_update"](self.critic_target, self.critic, cfg.tau)
            stats["actor_loss"] = loss.item()
            stats["q_mean"] = -loss.item()
        return stats


def d4pg_functions(cfg: D4PGConfig, **given: Callable[..., Any] | None) -> dict[str, Callable[..., Any]]:
    """The student functions this config's update calls, resolved by name."""
    if not cfg.distributional:
        return ddpg_functions(cfg, **given)
    names = ("projected_distribution", "categorical_critic_loss", "actor_loss", "polyak_update", "noisy_action",
             *replay_function_names(cfg))
    return resolve_functions("train_d4pg", **{n: given.get(n) for n in names})


def train_d4pg(
    env_id: str,
    config: D4PGConfig | None = None,
    *,
    logger: Logger | None = None,
    dashboard: Any | None = None,
    checkpoint_dir: str | Path | None = None,
    progress: bool = True,
    env_kwargs: dict[str, Any] | None = None,
    eval_fn: Callable[[nn.Module, RunningMeanStd | None], Mapping[str, float]] | None = None,
    **functions: Callable[..., Any] | None,
) -> RunResult:
    """Train D4PG on ``env_id`` with the student's functions by name (``projected_distribution``,
    ``categorical_critic_loss``, ``actor_loss``, ``polyak_update``, ``noisy_action``, ``n_step_return`` when
    ``n_step`` > 1, ``importance_weights`` with ``prioritized``; with
    ``distributional=False`` DDPG's ``critic_target`` instead); the rest as :func:`train_ddpg`."""
    cfg = config or D4PGConfig()
    if not isinstance(cfg, D4PGConfig):
        raise TypeError(f"train_d4pg needs a D4PGConfig, got {type(cfg).__name__}")
    if cfg.distributional:
        categorical_support(cfg.v_min, cfg.v_max, cfg.num_atoms)  # a clear error for a bad support, up front
    check_config(cfg)
    fns = d4pg_functions(cfg, **functions)
    run = OffPolicyRun("D4PG", env_id, cfg, logger, dashboard, checkpoint_dir, progress, env_kwargs, eval_fn)
    with torch_settings(cfg.torch_threads), run:
        obs_dim = run.prepare(cfg, fns)
        agent = D4PGAgent(obs_dim, torch.as_tensor(run.low), torch.as_tensor(run.high), cfg, fns, run.rng)
        run.exploration_noise = agent.ou  # reset where an episode ends (OU noise; None for Gaussian)
        obs_rms = RunningMeanStd((obs_dim,)) if cfg.normalize_obs else None
        run.attach(agent.actor, obs_rms, critic=agent.critic, **agent.state(),
                   replay=run.replay if cfg.save_replay else None)
        return train_off_policy(run, agent, cfg, "D4PG")
