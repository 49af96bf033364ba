"""Off-policy training shared by the course: replay, n-step returns, prioritized replay, exploration noise,
parallel actors, DDPG, TD3 and D4PG.

A sibling of :mod:`rlkit.onpolicy`: both drive the run loop of :mod:`rlkit.run`. Students use these trainers
with the functions they write in notebooks 04 and 05 (see :mod:`rlkit.offpolicy.functions`); the reference
versions live in the instructor-only ``rlkit.answer_key``. Submodules import on use.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "DDPGConfig": "ddpg", "TD3Config": "ddpg", "train_ddpg": "ddpg", "train_td3": "ddpg",
    "D4PGConfig": "d4pg", "train_d4pg": "d4pg",
    "OffPolicyRun": "loop", "ReplayBuffer": "replay", "ReplayBatch": "replay", "NStepAdder": "nstep",
    "PrioritizedReplayBuffer": "prioritized", "SumTree": "prioritized",
    "OrnsteinUhlenbeckNoise": "noise", "ActorPool": "actors", "ActorSpec": "actors",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Lazy exports (PEP 562): ``from rlkit.offpolicy import train_ddpg`` imports torch only then."""
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"rlkit.offpolicy.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
