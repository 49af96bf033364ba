"""The course's evaluation protocol: a separate env, deterministic actions, fixed seeds, mean ± std.

Training curves mix exploration noise and ever-changing episodes; comparing policies needs the same start
states for everyone. ``evaluate`` runs one episode per seed in ``EVAL_SEEDS`` (disjoint from training seeds)
with a frozen observation normalizer and reports the returns.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from rlkit.normalizer import RunningMeanStd

__all__ = ["EVAL_SEEDS", "EvalResult", "eval_seeds", "evaluate", "torch_policy"]

EVAL_SEEDS: tuple[int, ...] = tuple(range(10_000, 10_010))

Policy = Callable[[np.ndarray], "np.ndarray | int"]


@dataclass
class EvalResult:
    """Per-episode returns and lengths of one evaluation, with the seed each episode was reset with."""

    returns: np.ndarray
    lengths: np.ndarray
    seeds: tuple[int, ...]

    @property
    def mean(self) -> float:
        """Mean episode return."""
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        """Standard deviation of episode returns (population, ddof=0)."""
        return float(np.std(self.returns))

    def __str__(self) -> str:
        return f"{self.mean:.2f} ± {self.std:.2f} over {len(self.returns)} episodes"


def eval_seeds(n_episodes: int, seeds: Sequence[int] | None = None) -> tuple[int, ...]:
    """The seed of each of ``n_episodes`` episodes: ``seeds`` (default EVAL_SEEDS) in order, then
    ``max(seeds) + 1, max(seeds) + 2, ...`` when more episodes than seeds are asked for (never a repeat)."""
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be at least 1, got {n_episodes}")
    base = tuple(int(s) for s in (EVAL_SEEDS if seeds is None else seeds))
    if not base:
        raise ValueError("seeds must not be empty (pass None for the course's EVAL_SEEDS)")
    if len(set(base)) != len(base):
        raise ValueError(f"seeds must be distinct, got {base}")
    extra = tuple(max(base) + 1 + k for k in range(max(n_episodes - len(base), 0)))
    return (base + extra)[:n_episodes]


def _to_env_action(action: object, space: gym.Space | None = None) -> np.ndarray | int:
    """Turn a policy's output (int, numpy, or torch) into something ``env.step`` accepts.

    Box actions are clipped to the space's bounds, as the training rollouts clip their samples: a mean
    action outside the bounds would otherwise pay control costs on an action the env never applies.
    """
    if isinstance(action, torch.Tensor):
        action = action.detach().cpu().numpy()
    arr = np.asarray(action)
    if arr.ndim == 0 and np.issubdtype(arr.dtype, np.integer):
        return int(arr)
    if isinstance(space, gym.spaces.Box):
        return np.clip(arr, space.low, space.high).astype(space.dtype, copy=False)
    return arr


def evaluate(
    policy: Policy,
    env: str | Callable[[], gym.Env] | gym.Env,
    n_episodes: int = 10,
    seeds: Sequence[int] | None = None,
    obs_normalizer: RunningMeanStd | None = None,
    max_steps: int | None = None,
) -> EvalResult:
    """Run ``policy`` (one 1-D observation -> one action) for ``n_episodes`` seeded episodes; return returns.

    ``env`` is an id for ``rlkit.envs.make_env``, a zero-argument factory, or an env (reused, not closed).
    ``obs_normalizer`` is applied, never updated. An episode ends on terminated, truncated or ``max_steps``.
    """
    episode_seeds = eval_seeds(n_episodes, seeds)
    if isinstance(env, gym.Env):
        eval_env, owned = env, False
    elif isinstance(env, str):
        from rlkit.envs import make_env

        eval_env, owned = make_env(env), True
    elif callable(env):
        eval_env, owned = env(), True
    else:
        raise TypeError(
            f"env must be an env id, a zero-argument env factory or a gym.Env, got {type(env).__name__}"
        )

    returns = np.zeros(n_episodes, dtype=np.float64)
    lengths = np.zeros(n_episodes, dtype=np.int64)
    try:
        for i, seed in enumerate(episode_seeds):
            obs, _ = eval_env.reset(seed=seed)
            done = False
            while not done:
                if obs_normalizer is not None:
                    obs = obs_normalizer.normalize(obs)
                action = _to_env_action(policy(obs), eval_env.action_space)
                obs, reward, terminated, truncated, _ = eval_env.step(action)
                returns[i] += float(reward)
                lengths[i] += 1
                done = terminated or truncated or (max_steps is not None and lengths[i] >= max_steps)
    finally:
        if owned:
            eval_env.close()
    return EvalResult(returns=returns, lengths=lengths, seeds=episode_seeds)


def torch_policy(actor: nn.Module, deterministic: bool = True) -> Callable[[np.ndarray], np.ndarray | int]:
    """Wrap an rlkit actor (anything with ``act(obs_batch, deterministic)``) as a numpy policy.

    Discrete actors yield a python int, continuous ones a 1-D numpy array; runs under ``torch.no_grad()``.
    """
    if not callable(getattr(actor, "act", None)):
        raise TypeError(
            f"{type(actor).__name__} has no act(obs, deterministic) method; wrap it in a function"
        )
    param = next(actor.parameters(), None)
    device = param.device if param is not None else torch.device("cpu")
    dtype = param.dtype if param is not None else torch.float32

    def policy(obs: np.ndarray) -> np.ndarray | int:
        with torch.no_grad():
            batch = torch.as_tensor(np.asarray(obs), dtype=dtype, device=device).unsqueeze(0)
            action = actor.act(batch, deterministic=deterministic)[0]
        if action.ndim == 0 and not action.dtype.is_floating_point:
            return int(action.item())
        return action.cpu().numpy()

    return policy
