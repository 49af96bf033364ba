"""The trainer registry: one table of rlkit's algorithms that presets, ``rlkit curves`` and the CLI share.

Each entry names the training function, its config class, its preset table and the functions a student
writes for it, as ``module:attribute`` strings so that reading the table imports nothing heavy.
``preset(algo, env_id, **overrides)`` returns a fresh config from the trainer's table.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

__all__ = ["TRAINERS", "Trainer", "get_trainer", "preset"]


def _load(path: str) -> Any:
    module, _, attr = path.partition(":")
    return getattr(importlib.import_module(module), attr)


@dataclass(frozen=True)
class Trainer:
    """One algorithm: where its trainer, config and presets live, and the student functions it takes."""

    name: str
    family: str  # "onpolicy", "offpolicy" or "imitation"
    train_path: str  # "module:function", called as train(env_id, config, **functions, progress=..., eval_fn=...)
    config_path: str  # "module:ConfigClass" (a subclass of rlkit.run.RunConfig)
    presets_path: str  # "module:PRESETS", a dict {(algo, env_id): config}
    functions: tuple[str, ...]  # the functions a student writes for it, passed by name
    takes_eval_fn: bool = True  # whether train(...) accepts eval_fn= (the task's own measures)

    @property
    def train(self) -> Callable[..., Any]:
        """The training function."""
        return _load(self.train_path)

    @property
    def config_class(self) -> type:
        """The config dataclass."""
        return _load(self.config_path)

    def presets(self) -> dict[str, Any]:
        """``{env_id: config}`` of this trainer's presets."""
        table = _load(self.presets_path)
        return {env_id: cfg for (algo, env_id), cfg in table.items() if algo == self.name}


TRAINERS: dict[str, Trainer] = {
    "vpg": Trainer("vpg", "onpolicy", "rlkit.onpolicy.vpg:train_vpg", "rlkit.onpolicy.vpg:VPGConfig",
                   "rlkit.onpolicy.presets:PRESETS", ("advantages_and_returns", "policy_gradient_loss"),
                   takes_eval_fn=False),
    "ppo": Trainer("ppo", "onpolicy", "rlkit.onpolicy.ppo:train_ppo", "rlkit.onpolicy.ppo:PPOConfig",
                   "rlkit.onpolicy.presets:PRESETS",
                   ("advantages_and_returns", "clipped_surrogate_loss", "value_loss")),
    "ddpg": Trainer("ddpg", "offpolicy", "rlkit.offpolicy.ddpg:train_ddpg", "rlkit.offpolicy.ddpg:DDPGConfig",
                    "rlkit.offpolicy.presets:PRESETS",
                    ("critic_target", "actor_loss", "polyak_update", "noisy_action")),
    "td3": Trainer("td3", "offpolicy", "rlkit.offpolicy.ddpg:train_td3", "rlkit.offpolicy.ddpg:TD3Config",
                   "rlkit.offpolicy.presets:PRESETS",
                   ("td3_target", "smoothed_target_action", "actor_loss", "polyak_update", "noisy_action")),
    "d4pg": Trainer("d4pg", "offpolicy", "rlkit.offpolicy.d4pg:train_d4pg", "rlkit.offpolicy.d4pg:D4PGConfig",
                    "rlkit.offpolicy.presets:PRESETS",
                    ("projected_distribution", "categorical_critic_loss", "n_step_return", "actor_loss",
                     "polyak_update", "noisy_action")),
    "gail": Trainer("gail", "imitation", "rlkit.imitation.gail:train_gail", "rlkit.imitation.gail:GAILConfig",
                    "rlkit.imitation.presets:PRESETS",
                    ("advantages_and_returns", "clipped_surrogate_loss", "value_loss", "discriminator_loss",
                     "gradient_penalty", "gail_reward")),
}


def get_trainer(name: str) -> Trainer:
    """The registry entry of ``name`` ('vpg', 'ppo', 'ddpg', 'td3', 'd4pg', 'gail'), or a KeyError listing the
    known ones."""
    key = name.lower()
    if key not in TRAINERS:
        raise KeyError(f"no trainer {name!r}; known: {', '.join(sorted(TRAINERS))}")
    return TRAINERS[key]


def preset(algo: str, env_id: str, **overrides: Any) -> Any:
    """A copy of the preset config for ``algo`` on ``env_id``, with ``overrides`` applied."""
    trainer = get_trainer(algo)
    table = trainer.presets()
    if env_id not in table:
        known = ", ".join(f"{t}/{e}" for t in sorted(TRAINERS) for e in sorted(TRAINERS[t].presets()))
        raise KeyError(f"no preset for {algo}/{env_id}; known: {known}. Build a "
                       f"{trainer.config_path.rpartition(':')[2]} instead.")
    return replace(table[env_id], **overrides)
