"""Measure a critic's bias: Q(s, mu(s)) against the discounted return the policy actually obtains from s.

DDPG's critic overestimates (Fujimoto et al. 2018, Fig. 1): the actor climbs the critic's errors, and the
target ``r + gamma Q'(s', mu'(s'))`` feeds them back. :func:`q_bias` rolls out the deterministic policy on the
eval seeds, records the critic's estimate at each visited state and the discounted return-to-go that followed
it, and returns both, so a notebook can plot one against the other for DDPG and TD3.

States near the end of an episode that a time limit cut see only a few remaining rewards; their
return-to-go is not the value the critic estimates (which bootstraps past the limit). Only states at least
``margin`` steps before a time-limit end are kept: the missing tail then weighs at most ``gamma ** margin``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from rlkit.envs import make_env
from rlkit.evaluation import EVAL_SEEDS
from rlkit.normalizer import RunningMeanStd

__all__ = ["QBias", "q_bias"]


@dataclass
class QBias:
    """Per visited state: the critic's ``q`` and the discounted ``mc_return`` that followed (same order)."""

    q: np.ndarray
    mc_return: np.ndarray

    @property
    def bias(self) -> float:
        """Mean of Q(s, mu(s)) - discounted return: > 0 means the critic overestimates."""
        return float(np.mean(self.q - self.mc_return)) if self.q.size else float("nan")


def q_bias(
    actor: nn.Module,
    q: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    env_id: str,
    gamma: float,
    n_episodes: int = 5,
    obs_normalizer: RunningMeanStd | None = None,
    margin: int | None = None,
    seeds: Sequence[int] | None = None,
) -> QBias:
    """Roll out ``actor`` deterministically for ``n_episodes`` (seeds: rlkit's EVAL_SEEDS) and compare
    ``q(s, actor(s))`` with the discounted return-to-go at every state ``margin`` (default: 3 / (1 - gamma))
    or more steps before a time-limit end (all states of an episode that terminated)."""
    margin = round(3.0 / (1.0 - gamma)) if margin is None else int(margin)
    seeds = list(seeds if seeds is not None else EVAL_SEEDS[:n_episodes])
    env = make_env(env_id)
    qs, gs = [], []
    try:
        for seed in seeds[:n_episodes]:
            obs, _ = env.reset(seed=int(seed))
            states, rewards = [], []
            while True:
                x = obs if obs_normalizer is None else obs_normalizer.normalize(obs)
                states.append(np.asarray(x, dtype=np.float32))
                with torch.no_grad():
                    action = actor(torch.as_tensor(states[-1]).unsqueeze(0))[0].numpy()
                obs, r, terminated, truncated, _info = env.step(action)
                rewards.append(float(r))
                if terminated or truncated:
                    break
            keep = len(rewards) if terminated else max(len(rewards) - margin, 0)
            if keep == 0:
                continue
            batch = torch.as_tensor(np.stack(states[:keep]))
            with torch.no_grad():
                qs.append(q(batch, actor(batch)).reshape(-1).numpy().astype(np.float64))  # Q(s, mu(s))
            t = np.arange(len(rewards))
            powers = np.triu(gamma ** (t[None, :] - t[:, None]).clip(0))  # gamma^(k - t) for k >= t, else 0
            gs.append((powers @ np.asarray(rewards))[:keep])  # G_t = sum_{k >= t} gamma^(k - t) r_k
    finally:
        env.close()
    if not qs:
        raise ValueError(f"no state of {env_id} lies {margin} steps before its time limit; lower margin")
    return QBias(q=np.concatenate(qs), mc_return=np.concatenate(gs))
