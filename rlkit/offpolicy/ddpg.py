"""DDPG (Lillicrap et al. 2016) and TD3 (Fujimoto et al. 2018): one trainer, TD3 being three switches.

Pseudocode (Spinning Up's DDPG and TD3 pages), with the functions a student writes in notebook 04:

    for each env step:
        a = noisy_action(mu(s), sigma, low, high)             # explore: clip(mu(s) + sigma * eps, bounds)
        store (s, a, r, s', terminated) in the replay          # s' = final_obs on a time limit
        for each gradient step (updates_per_step per env step):
            sample a batch B
            a' = mu'(s')                                       # the target actor
            TD3: a' = smoothed_target_action(a', 0.2, 0.5, ...) # target-policy smoothing
            y = critic_target(r, terminated, Q'(s', a'), gamma) # y = r + gamma (1 - d) Q'(s', a')
            TD3: y = td3_target(r, terminated, Q1'(s', a'), Q2'(s', a'), gamma)   # clipped double-Q
            minimize (Q(s, a) - y)^2 over the critic(s)
            every policy_delay steps (TD3: 2):
                minimize actor_loss(mu, Q1, s) = -Q1(s, mu(s)) over the actor only
                polyak_update(targets, online, tau)             # theta' <- tau theta + (1 - tau) theta'

n-step transitions (``n_step > 1``, used by D4PG's ablation) carry their own discount gamma^m, so the same
``critic_target`` applies. Speed choices (measured in docs and ``rlkit bench ddpg-vs-sb3``): one torch
thread, fused Adam, one optimizer step for both critics, the Polyak update with ``torch._foreach_*``
(the answer key's), no ``torch.distributions`` in the loop, ReLUs computed in place (``rlkit.nets.mlp``), and
the actor loss built with the critic's parameters frozen (its backward skips the critic's weight gradients).
"""

from __future__ import annotations

import contextlib
import copy
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from rlkit.logger import Logger
from rlkit.nets import DeterministicActor, QCritic
from rlkit.normalizer import RunningMeanStd
from rlkit.offpolicy.functions import checked_target, resolve_functions
from rlkit.offpolicy.loop import OffPolicyConfig, OffPolicyRun, replay_function_names, train_off_policy
from rlkit.offpolicy.noise import OrnsteinUhlenbeckNoise
from rlkit.offpolicy.replay import ReplayBatch
from rlkit.run import RunResult, torch_settings

__all__ = ["DDPGAgent", "DDPGConfig", "TD3Config", "check_config", "ddpg_functions", "frozen_parameters", "target_copy",
           "train_ddpg", "train_td3"]

OffPolicyResult = RunResult


@dataclass
class DDPGConfig(OffPolicyConfig):
    """DDPG hyperparameters. Defaults: CleanRL's ``ddpg_continuous_action`` (lr 3e-4, tau 0.005, batch 256,
    Gaussian exploration 0.1) with a shorter warm-up; the replay and schedule fields are OffPolicyConfig's."""

    tau: float = 0.005  # Polyak step of the target nets
    actor_lr: float = 3e-4  # Adam step size of the actor
    critic_lr: float = 3e-4  # Adam step size of the critic(s)
    exploration_noise: float = 0.1  # std of the Gaussian exploration noise (OU: its sigma), in action-scale units
    exploration: str = "gaussian"  # "gaussian" (noisy_action) or "ou" (the DDPG paper's Ornstein-Uhlenbeck noise)
    ou_theta: float = 0.15  # exploration="ou": the mean reversion rate (the paper's 0.15)
    ou_dt: float = 1e-2  # exploration="ou": the Euler time step (the paper's 1e-2)
    hidden: tuple[int, ...] = (256, 256)  # hidden layers of actor and critic
    activation: str = "ReLU"  # activation between layers (a name in rlkit.nets.ACTIVATIONS)
    twin_critics: bool = False  # TD3: two critics, the target takes their minimum (clipped double-Q)
    policy_delay: int = 1  # TD3: 2 (one actor and target update per policy_delay critic updates)
    policy_noise: float = 0.0  # TD3: 0.2 (target-policy smoothing noise, in units of the action scale)
    noise_clip: float = 0.5  # TD3: the smoothing noise is clipped to +-noise_clip (action-scale units)


@dataclass
class TD3Config(DDPGConfig):
    """TD3: DDPG with clipped double-Q, a delayed actor and target-policy smoothing (CleanRL's td3 defaults)."""

    twin_critics: bool = True
    policy_delay: int = 2
    policy_noise: float = 0.2


class TwinQ(nn.Module):
    """Two independent Q(s, a) critics (TD3); ``q1`` is the one the actor climbs."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...], activation: str) -> None:
        super().__init__()
        self.q1 = QCritic(obs_dim, act_dim, hidden, activation)
        self.q2 = QCritic(obs_dim, act_dim, hidden, activation)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """Q1(s, a), the critic the actor follows."""
        return self.q1(obs, act)


class _Counters:
    """The gradient-step count (the policy delay counts on it), saved in checkpoints."""

    def __init__(self) -> None:
        self.updates = 0

    def state_dict(self) -> dict[str, Any]:
        return {"updates": self.updates}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.updates = int(state["updates"])


def target_copy(net: nn.Module) -> nn.Module:
    """A target net: a copy of ``net`` (theta' <- theta) whose parameters take no gradient (Polyak moves them)."""
    target = copy.deepcopy(net)
    for p in target.parameters():
        p.requires_grad_(False)
    return target


@contextlib.contextmanager
def frozen_parameters(parameters: Iterable[nn.Parameter]) -> Iterator[None]:
    """``parameters`` without requires_grad inside the block (restored after), so a graph built there records no
    gradients for them: the actor loss's backward then skips the critic's weight gradients, which the actor
    step never uses (the critic's own step zeroes them anyway). The gradient reaching the actor is the same."""
    params = list(parameters)
    flags = [p.requires_grad for p in params]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, flag in zip(params, flags):
            p.requires_grad_(flag)


def check_config(cfg: DDPGConfig) -> None:
    """A clear ValueError listing what is wrong with ``cfg`` (the replay's and DDPG's fields), with the fixes."""
    problems = cfg.problems()
    if cfg.policy_delay < 1:
        problems.append(f"policy_delay={cfg.policy_delay} must be at least 1")
    if not 0.0 < cfg.tau <= 1.0:
        problems.append(f"tau={cfg.tau} must be in (0, 1]")
    if cfg.exploration not in ("gaussian", "ou"):
        problems.append(f"exploration={cfg.exploration!r} must be 'gaussian' or 'ou'")
    if cfg.exploration == "ou" and cfg.actors:
        problems.append("exploration='ou' is not available with actors (the actor processes explore with your "
                        "noisy_action): use exploration='gaussian' or actors=0")
    if problems:
        raise ValueError(f"{type(cfg).__name__}: " + "; ".join(problems))


class DDPGAgent:
    """DDPG's and TD3's nets, optimizers and update, driven by :func:`rlkit.offpolicy.loop.train_off_policy`.

    ``act(obs)`` explores around mu(s); ``update(batch)`` is one gradient step of the critic(s) and, every
    ``policy_delay`` steps, of the actor and the target nets. ``fns`` holds the student's functions by name.
    """

    def __init__(self, obs_dim: int, low: torch.Tensor, high: torch.Tensor, cfg: DDPGConfig,
                 fns: Mapping[str, Callable[..., Any]], rng: np.random.Generator | None = None) -> None:
        act_dim = int(low.numel())
        self.cfg, self.fns, self.low, self.high = cfg, fns, low, high
        self.ou = (OrnsteinUhlenbeckNoise(cfg.num_envs, act_dim, cfg.exploration_noise, cfg.ou_theta, cfg.ou_dt, rng)
                   if getattr(cfg, "exploration", "gaussian") == "ou" else None)
        self.actor = DeterministicActor(obs_dim, act_dim, cfg.hidden, high.tolist(), cfg.activation)
        self.critic: nn.Module = (TwinQ(obs_dim, act_dim, cfg.hidden, cfg.activation) if cfg.twin_critics
                                  else QCritic(obs_dim, act_dim, cfg.hidden, cfg.activation))
        self.actor_target, self.critic_target = target_copy(self.actor), target_copy(self.critic)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, fused=True)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, fused=True)  # both Qs
        self.counters = _Counters()

    def state(self) -> dict[str, Any]:
        """What a checkpoint saves besides the actor and critic (see :meth:`rlkit.run.Run.attach`)."""
        return {"actor_target": self.actor_target, "critic_target": self.critic_target,
                "actor_optimizer": self.actor_optimizer, "critic_optimizer": self.critic_optimizer,
                "counters": self.counters, "ou_noise": self.ou}

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        """Exploration: mu(s) plus Gaussian noise (``noisy_action``) or the OU process's state, in units of the
        action scale, clipped to the action bounds."""
        if self.ou is not None:
            scale = (self.high - self.low) / 2
            return torch.clamp(self.actor(obs) + scale * torch.from_numpy(self.ou.sample()), self.low, self.high)
        return self.fns["noisy_action"](self.actor(obs), self.cfg.exploration_noise, self.low, self.high)

    def target(self, batch: ReplayBatch) -> torch.Tensor:
        """y = r + gamma^m (1 - d) Q'(s', a'), a' = mu'(s') (TD3: smoothed, and the minimum of two critics)."""
        cfg, fns, critic_target = self.cfg, self.fns, self.critic_target
        r, d, s_next = batch.reward, batch.terminated, batch.next_obs
        with torch.no_grad():
            next_action = self.actor_target(s_next)  # a' = mu'(s')
            if cfg.policy_noise > 0:  # a' + clip(eps, -c, c), clipped to the bounds
                next_action = fns["smoothed_target_action"](next_action, cfg.policy_noise, cfg.noise_clip,
                                                            self.low, self.high)
            if cfg.twin_critics:  # y = r + gamma (1 - d) min(Q1'(s', a'), Q2'(s', a'))
                y = fns["td3_target"](r, d, critic_target.q1(s_next, next_action),
                                      critic_target.q2(s_next, next_action), batch.discount)
            else:  # y = r + gamma (1 - d) Q'(s', mu'(s'))
                y = fns["critic_target"](r, d, critic_target(s_next, next_action), batch.discount)
        return checked_target(y, (len(batch),), "td3_target" if cfg.twin_critics else "critic_target")

    def update(self, batch: ReplayBatch) -> dict[str, Any]:
        """One gradient step; returns the scalars to log and ``priorities`` (|TD error|) for a prioritized replay."""
        cfg, fns = self.cfg, self.fns
        y = self.target(batch)
        if cfg.twin_critics:
            q1, q2 = self.critic.q1(batch.obs, batch.action), self.critic.q2(batch.obs, batch.action)
            critic_loss = (batch.weights * ((q1 - y).square() + (q2 - y).square())).mean()  # both critics, one step
        else:
            q1 = self.critic(batch.obs, batch.action)
            critic_loss = (batch.weights * (q1 - y).square()).mean()  # E[w (Q(s, a) - y)^2]
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        self.counters.updates += 1
        stats: dict[str, Any] = {"critic_loss": critic_loss.item(), "q_mean": q1.detach().mean().item(),
                                 "priorities": (q1.detach() - y).abs().numpy()}
        if self.counters.updates % cfg.policy_delay == 0:  # TD3: the actor and the targets move every d steps
            q = self.critic.q1 if cfg.twin_critics else self.critic
            with frozen_parameters(self.critic.parameters()):  # only dQ/da is needed, not the weight gradients
                loss = fns["actor_loss"](self.actor, q, batch.obs)  # -Q(s, mu(s)).mean()
            if not isinstance(loss, torch.Tensor) or loss.ndim != 0 or not loss.requires_grad:
                raise TypeError("actor_loss must return a scalar tensor that depends on the actor (-Q(s, mu(s)).mean()"
                                f"), got {type(loss).__name__} {tuple(getattr(loss, 'shape', ()))}")
            self.actor_optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.actor_optimizer.step()  # only the actor's parameters: the critic is not stepped by this loss
            fns["polyak_update"](self.actor_target, self.actor, cfg.tau)  # theta' <- tau theta + (1 - tau) theta'
            fns["polyak_update"](self.critic_target, self.critic, cfg.tau)
            stats["actor_loss"] = loss.item()
        return stats


def ddpg_functions(cfg: DDPGConfig, **given: Callable[..., Any] | None) -> dict[str, Callable[..., Any]]:
    """The student functions this config's update calls, resolved by name (see :mod:`rlkit.offpolicy.functions`)."""
    names = ["actor_loss", "polyak_update", "noisy_action", "td3_target" if cfg.twin_critics else "critic_target"]
    if cfg.policy_noise > 0:
        names.append("smoothed_target_action")
    names += replay_function_names(cfg)
    return resolve_functions("train_td3" if cfg.twin_critics else "train_ddpg", **{n: given.get(n) for n in names})


def train_ddpg(
    env_id: str,
    config: DDPGConfig | None = None,
    *,
    critic_target: Callable[..., Any] | None = None,
    actor_loss: Callable[..., Any] | None = None,
    polyak_update: Callable[..., Any] | None = None,
    noisy_action: Callable[..., Any] | None = None,
    td3_target: Callable[..., Any] | None = None,
    smoothed_target_action: Callable[..., Any] | None = None,
    n_step_return: Callable[..., Any] | None = None,
    importance_weights: Callable[..., Any] | None = None,
    logger: Logger | None = None,
    dashboard: Any | None = None,
    checkpoint_dir: str | Path | None = None,
    progress: bool = True,
    env_kwargs: dict[str, Any] | None = None,
    eval_fn: Callable[[nn.Module, RunningMeanStd | None], Mapping[str, float]] | None = None,
) -> OffPolicyResult:
    """Train DDPG (or TD3, with a :class:`TD3Config`) on ``env_id`` (a bounded Box action space).

    The math comes in by name, as in ``train_ppo``: ``actor_loss``, ``polyak_update``, ``noisy_action`` and
    ``critic_target`` (DDPG) or ``td3_target`` (``twin_critics``), plus ``smoothed_target_action`` when
    ``policy_noise`` > 0, ``n_step_return`` when ``n_step`` > 1 and ``importance_weights`` with
    ``prioritized`` (notebook 05's pieces; required; ``"reference"`` or ``RLKIT_REFERENCE_ANSWERS=1`` takes the answer
    key's where installed, see :mod:`rlkit.resolve`). Logged per evaluation window: episode_return,
    critic_loss, actor_loss, q_mean, steps_per_s; and eval_return at every evaluation. With
    ``checkpoint_dir`` the run saves every ``checkpoint_every`` steps (replay included unless
    ``save_replay=False``) and, called again, resumes from the newest checkpoint.
    """
    cfg = config or DDPGConfig()
    check_config(cfg)
    fns = ddpg_functions(cfg, critic_target=critic_target, actor_loss=actor_loss, polyak_update=polyak_update,
                         noisy_action=noisy_action, td3_target=td3_target,
                         smoothed_target_action=smoothed_target_action, n_step_return=n_step_return,
                         importance_weights=importance_weights)
    name = "TD3" if cfg.twin_critics else "DDPG"
    run = OffPolicyRun(name, env_id, cfg, logger, dashboard, checkpoint_dir, progress, env_kwargs, eval_fn)
    with torch_settings(cfg.torch_threads), run:
        obs_dim = run.prepare(cfg, fns)  # the replay and the n-step adder; clear errors for unsupported spaces
        agent = DDPGAgent(obs_dim, torch.as_tensor(run.low), torch.as_tensor(run.high), cfg, fns, run.rng)
        run.exploration_noise = agent.ou  # reset where an episode ends (OU noise; None for Gaussian)
        obs_rms = RunningMeanStd((obs_dim,)) if cfg.normalize_obs else None
        run.attach(agent.actor, obs_rms, critic=agent.critic, **agent.state(),
                   replay=run.replay if cfg.save_replay else None)
        return train_off_policy(run, agent, cfg, name)


def train_td3(env_id: str, config: TD3Config | None = None, **kwargs: Any) -> OffPolicyResult:
    """Train TD3: :func:`train_ddpg` with a :class:`TD3Config` (clipped double-Q, delayed actor, smoothing)."""
    cfg = config or TD3Config()
    if not cfg.twin_critics:
        raise ValueError("train_td3 needs twin_critics=True (use a TD3Config, or train_ddpg for DDPG)")
    return train_ddpg(env_id, cfg, **kwargs)
