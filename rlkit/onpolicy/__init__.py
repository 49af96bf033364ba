"""On-policy training shared by the course: rollout collection, VPG and PPO loops, value helpers.

Students use these trainers with the functions they write (see :mod:`rlkit.onpolicy.functions`); the
reference versions of those functions live in the instructor-only ``rlkit.answer_key``. Submodules import on
use, so ``import rlkit.onpolicy`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "PPOConfig": "ppo", "PPOResult": "ppo", "train_ppo": "ppo",
    "VPGConfig": "vpg", "VPGResult": "vpg", "train_vpg": "vpg",
    "OnPolicyResult": "rollout", "TrainingRun": "rollout", "collect_rollout": "rollout",
    "RolloutBuffer": "rollout", "export_policy": "rlkit.export", "policy_from_export": "rlkit.export",
    "next_state_values": "values", "explained_variance": "values",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Lazy exports (PEP 562): ``from rlkit.onpolicy import train_ppo`` imports torch only then."""
    if name in _EXPORTS:
        module = _EXPORTS[name]
        return getattr(importlib.import_module(module if "." in module else f"rlkit.onpolicy.{module}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
