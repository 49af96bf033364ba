"""Vectorized envs with same-step autoreset, per-env seeds and episode statistics.

With ``AutoresetMode.SAME_STEP`` a sub-env that ends an episode is reset inside the same ``step`` call: the
returned observation is the new episode's first one, and the true last observation (needed to bootstrap a
truncated episode with V(s_T)) is in ``infos["final_obs"][i]`` where ``infos["_final_obs"][i]`` is True.
Finished episodes' return and length are in ``infos["episode"]["r"/"l"]``, masked by ``infos["_episode"]``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import gymnasium as gym
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv
from gymnasium.wrappers.vector import RecordEpisodeStatistics

from rlkit.envs.factory import make_env

__all__ = ["make_vec_env"]

VECTORIZATIONS = ("sync", "async")


def _env_thunk(env_id: str, index_seed: int, kwargs: dict[str, Any]) -> Callable[[], gym.Env]:
    def thunk() -> gym.Env:
        env = make_env(env_id, **kwargs)
        env.action_space.seed(index_seed)
        env.observation_space.seed(index_seed)
        return env

    return thunk


def make_vec_env(
    env_id: str,
    num_envs: int,
    seed: int = 0,
    vectorization: str = "sync",
    **kwargs: Any,
) -> gym.vector.VectorEnv:
    """``num_envs`` copies of ``make_env(env_id, **kwargs)``, sub-env i seeded ``seed + i``, already reset.

    ``vectorization="async"`` runs each copy in a subprocess (fork on Linux). Calling ``reset()`` again
    without a seed continues each sub-env's seeded RNG stream; ``reset(seed=seed)`` repeats the first
    episodes.
    """
    if num_envs < 1:
        raise ValueError(f"num_envs must be at least 1, got {num_envs}")
    if vectorization not in VECTORIZATIONS:
        raise ValueError(f"vectorization must be one of {VECTORIZATIONS}, got {vectorization!r}")
    if env_id.startswith("go2:"):  # N robots in one batched MuJoCo env that records its own episode stats
        from rlkit.envs.go2 import make_go2_vec_env

        return make_go2_vec_env(env_id, num_envs, seed=seed, **kwargs)
    env_fns = [_env_thunk(env_id, seed + i, kwargs) for i in range(num_envs)]
    if vectorization == "sync":
        venv: gym.vector.VectorEnv = SyncVectorEnv(env_fns, autoreset_mode=AutoresetMode.SAME_STEP)
    else:
        make_env(env_id, **kwargs).close()  # raise a bad id or kwargs here, not inside a worker process
        context = "fork" if sys.platform.startswith("linux") else None
        venv = AsyncVectorEnv(env_fns, context=context, autoreset_mode=AutoresetMode.SAME_STEP)
    venv = RecordEpisodeStatistics(venv)
    venv.reset(seed=[seed + i for i in range(num_envs)])
    venv.action_space.seed(seed)
    venv.single_action_space.seed(seed)
    venv.observation_space.seed(seed)
    return venv
