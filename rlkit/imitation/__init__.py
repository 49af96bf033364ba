"""Imitation from demonstrations shared by the course: expert data in Minari's format, the discriminator of
GAIL and AMP, and behaviour cloning.

Notebooks 06 (GAIL) and 07 (AMP) build on it. Students pass the math they write there (the discriminator
losses, the gradient penalties, the rewards, the behaviour-cloning loss; see :mod:`rlkit.imitation.functions`)
by name; the reference versions live in the instructor-only ``rlkit.answer_key``. Submodules import on use.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Demos": "demos", "DemosError": "demos", "load_demos": "demos", "record_dataset": "demos",
    "register_dataset": "demos", "find_dataset": "demos", "minari_dir": "demos",
    "Discriminator": "discriminator", "DiscriminatorTrainer": "discriminator", "FeatureReplay": "discriminator",
    "gail_features": "discriminator", "amp_features": "discriminator", "interpolates": "discriminator",
    "behaviour_cloning": "bc", "make_actor": "bc", "make_expert_dataset": "experts",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Lazy exports (PEP 562): ``from rlkit.imitation import load_demos`` imports minari only then."""
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"rlkit.imitation.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
