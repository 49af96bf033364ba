"""Gymnasium ids for rlkit's own environments, registered when ``rlkit.envs`` is imported.

Entry points are strings, so registering imports neither MuJoCo nor the env modules. The hammer lab's
trainers take an env id (``train_ppo("rlkit/Hammer-v0", ...)``), so each weighting of its reward is an id:
``register_hammer("rlkit/HammerMine-v0", {"align": 1.0, ...})`` makes a new one.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym

from rlkit.envs.hammer_rewards import BAD_WEIGHTS, GOOD_WEIGHTS, check_weights

__all__ = ["HAMMER_EPISODE_STEPS", "register_hammer"]

HAMMER_EPISODE_STEPS = 100  # control steps of 0.04 s: 4 s per episode


def register_hammer(env_id: str, weights: Mapping[str, float], **env_kwargs: Any) -> str:
    """Register ``env_id`` as a ``HammerEnv`` with these reward ``weights`` (and ``env_kwargs``); return the id.

    Registering an id again with the same arguments does nothing; with other arguments it replaces it.
    """
    kwargs = {"weights": check_weights(weights), **env_kwargs}
    steps = int(kwargs.setdefault("max_episode_steps", HAMMER_EPISODE_STEPS))
    spec = gym.registry.get(env_id)
    if spec is not None:
        if spec.kwargs == kwargs:
            return env_id
        del gym.registry[env_id]
    gym.register(env_id, entry_point="rlkit.envs.hammer:HammerEnv", max_episode_steps=steps, kwargs=kwargs)
    return env_id


register_hammer("rlkit/Hammer-v0", GOOD_WEIGHTS)
register_hammer("rlkit/HammerBadWeights-v0", BAD_WEIGHTS)
