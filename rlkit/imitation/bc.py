"""Behaviour cloning: supervised learning of a policy from demonstrations, with the student's ``bc_loss``.

    for step in range(n_steps):
        (s, a) = a minibatch of demonstration transitions
        minimize bc_loss(actor, s, a)     # -E[log pi(a|s)] (stochastic actor)  or  E[||mu(s) - a||^2] (deterministic)

The baseline GAIL is measured against (and a warm start for it). The returned actor is an ordinary rlkit
actor: ``evaluate(torch_policy(actor), env_id, obs_normalizer=...)`` scores it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from rlkit.imitation.demos import Demos
from rlkit.imitation.functions import checked_loss, resolve_functions
from rlkit.nets import CategoricalActor, DeterministicActor, GaussianActor
from rlkit.normalizer import RunningMeanStd
from rlkit.run import torch_settings

__all__ = ["behaviour_cloning", "make_actor"]

ACTORS = ("gaussian", "deterministic", "categorical")


def make_actor(
    kind: str, observation_space: gym.Space, action_space: gym.Space, hidden: Sequence[int] = (64, 64),
    activation: str = "Tanh",
) -> nn.Module:
    """A fresh rlkit actor for the spaces: ``"gaussian"`` (:class:`~rlkit.nets.GaussianActor`),
    ``"deterministic"`` (:class:`~rlkit.nets.DeterministicActor`, limit = the Box's symmetric bound) or
    ``"categorical"`` (Discrete actions)."""
    obs_dim = int(np.prod(observation_space.shape))
    if kind == "categorical" or isinstance(action_space, gym.spaces.Discrete):
        if not isinstance(action_space, gym.spaces.Discrete):
            raise ValueError(f"a categorical actor needs Discrete actions, got {action_space}")
        return CategoricalActor(obs_dim, int(action_space.n), hidden, activation)
    if not isinstance(action_space, gym.spaces.Box):
        raise ValueError(f"behaviour cloning handles Box or Discrete actions, got {action_space}")
    act_dim = int(np.prod(action_space.shape))
    if kind == "gaussian":
        return GaussianActor(obs_dim, act_dim, hidden, activation=activation)
    if kind == "deterministic":
        low, high = np.asarray(action_space.low, np.float64), np.asarray(action_space.high, np.float64)
        if not (np.all(np.isfinite(high)) and np.allclose(low, -high)):
            raise ValueError(f"a DeterministicActor needs finite bounds symmetric about 0 (act_limit * tanh), got "
                             f"[{low}, {high}]; use a GaussianActor, or rescale the actions")
        limit = float(high[0]) if np.allclose(high, high[0]) else [float(h) for h in high]
        return DeterministicActor(obs_dim, act_dim, hidden, act_limit=limit, activation=activation)
    raise ValueError(f"actor must be an rlkit actor module or one of {ACTORS}, got {kind!r}")


def behaviour_cloning(
    demos: Demos,
    actor: nn.Module | str = "gaussian",
    *,
    bc_loss: Callable[..., Any] | str | None = None,
    n_steps: int = 2_000,
    batch_size: int = 256,
    lr: float = 1e-3,
    hidden: Sequence[int] = (64, 64),
    activation: str = "Tanh",
    obs_normalizer: RunningMeanStd | None = None,
    seed: int = 0,
    history: list[float] | None = None,
    torch_threads: int | None = 1,
) -> nn.Module:
    """Fit ``actor`` to the demonstrations' (obs, action) pairs with ``bc_loss(actor, obs, actions)`` (yours;
    ``"reference"`` for the answer key's where installed) and return it.

    actor: an rlkit actor (trained in place) or the kind of a fresh one (:func:`make_actor`, with ``hidden``
        and ``activation``; its initial weights come from ``seed``, without touching torch's global RNG).
    obs_normalizer: applied (never updated) to the observations; evaluate with the same one.
    history: a list that receives the loss of every step.
    torch_threads: torch threads while fitting (small MLPs run fastest on one; None leaves it alone).
    """
    fns = resolve_functions("behaviour_cloning", bc_loss=bc_loss)
    loss_fn = fns["bc_loss"]
    if not isinstance(demos, Demos):
        raise TypeError(f"behaviour_cloning takes the Demos of load_demos, got {type(demos).__name__}")
    if len(demos) == 0:
        raise ValueError("behaviour_cloning: the demonstrations are empty")
    with torch.random.fork_rng(devices=[]), torch_settings(torch_threads):
        torch.manual_seed(int(seed))
        if isinstance(actor, str):
            actor = make_actor(actor, demos.observation_space, demos.action_space, hidden, activation)
        elif not isinstance(actor, nn.Module):
            raise TypeError(f"actor must be an rlkit actor module or one of {ACTORS}, got {type(actor).__name__}")
        obs = demos.obs if obs_normalizer is None else obs_normalizer.normalize(demos.obs)
        obs_t = torch.as_tensor(np.ascontiguousarray(obs, dtype=np.float32))
        discrete = demos.actions.ndim == 1 and np.issubdtype(demos.actions.dtype, np.integer)
        act_t = torch.as_tensor(demos.actions) if discrete else torch.as_tensor(demos.actions, dtype=torch.float32)
        rng = np.random.default_rng(seed)
        optimizer = torch.optim.Adam(actor.parameters(), lr=lr)
        actor.train()
        for _ in range(int(n_steps)):
            idx = torch.as_tensor(rng.integers(0, len(obs_t), size=int(batch_size)))
            loss = checked_loss(loss_fn(actor, obs_t[idx], act_t[idx]), "bc_loss")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            if history is not None:
                history.append(loss.item())
    actor.eval()
    return actor
