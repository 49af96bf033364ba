"""The pieces of GAIL, AMP and behaviour cloning that students write, passed to shared code as plain functions.

The discriminator trainer (:mod:`rlkit.imitation.discriminator`) and behaviour cloning (:mod:`rlkit.imitation.bc`)
are shared code; the math students implement in notebook 06 (GAIL: the BCE discriminator loss with expert = 1,
its LSGAN variant and clipped reward, the reward from the discriminator in its sign conventions, the gradient
penalty on interpolates, behaviour cloning) and notebook 07 (AMP: the LSGAN discriminator on (s, s'), the
gradient penalty on reference samples, the style reward, the task/style combination) is handed to them by
name. Left out, each is an error that says which one to pass and where it is written, in every install; the
instructor's reference (``rlkit.answer_key.imitation_math``, not in the student release) is used only where the
caller asks for it, with ``"reference"`` in place of a function or the switch ``RLKIT_REFERENCE_ANSWERS=1``
(see :mod:`rlkit.resolve`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rlkit.resolve import missing_functions_message, resolve

__all__ = ["GRADIENT_PENALTY_FIX", "NOTEBOOK", "OBJECTIVES", "REFERENCE_MODULE", "checked_loss", "checked_reward",
           "resolve_functions"]

REFERENCE_MODULE = "rlkit.answer_key.imitation_math"
NOTEBOOK = {  # where a student writes each function
    "discriminator_loss": "06_gail",
    "lsgan_loss": "06_gail",
    "gail_reward": "06_gail",
    "lsgan_reward": "06_gail",
    "gradient_penalty": "06_gail",
    "bc_loss": "06_gail",
    "amp_discriminator_loss": "07_amp",
    "amp_gradient_penalty": "07_amp",
    "amp_style_reward": "07_amp",
    "combined_reward": "07_amp",
}
# What each discriminator objective calls: (loss, gradient penalty, reward). The penalty of the GAIL
# objectives is on expert/policy interpolates, that of the AMP ones on the reference (expert) samples.
OBJECTIVES: dict[str, tuple[str, str, str]] = {
    "gail": ("discriminator_loss", "gradient_penalty", "gail_reward"),
    "gail-lsgan": ("lsgan_loss", "gradient_penalty", "lsgan_reward"),
    "amp": ("amp_discriminator_loss", "amp_gradient_penalty", "amp_style_reward"),
    # ASE / IsaacGymEnvs / MimicKit train AMP's discriminator with BCE and reward -log(1 - D), not the paper's LSGAN
    "amp-bce": ("discriminator_loss", "amp_gradient_penalty", "gail_reward"),
}
TRAINER_FUNCTIONS: dict[str, tuple[str, ...]] = {  # what each user needs when the caller names no function
    **{f"DiscriminatorTrainer({name!r})": names for name, names in OBJECTIVES.items()},
    "behaviour_cloning": ("bc_loss",),
}


def resolve_functions(trainer: str, **functions: Callable[..., Any] | None) -> dict[str, Callable[..., Any]]:
    """The functions by name: each given one as it is, the reference where it is ``"reference"`` or left out
    (None) with the switch on (:mod:`rlkit.resolve`); a clear TypeError for one left out otherwise.

    The names are those passed (the caller passes each function it will call, None where it was given
    none); with none passed at all, those :data:`TRAINER_FUNCTIONS` lists for ``trainer``.
    """
    names = list(functions) or list(TRAINER_FUNCTIONS.get(trainer, ()))
    return resolve(names, functions, REFERENCE_MODULE, trainer, explain=missing_functions_message(trainer, NOTEBOOK))


GRADIENT_PENALTY_FIX = ("take the gradient of the discriminator's outputs with respect to its inputs with "
                        "torch.autograd.grad(..., create_graph=True), so that the penalty stays differentiable and "
                        "can train the discriminator's weights")


def checked_loss(out: Any, name: str, no_gradient_fix: str | None = None) -> Any:
    """A student's loss as a finite scalar torch tensor that carries gradient, or a clear error (``no_gradient_fix``
    replaces the generic advice when the tensor has no gradient)."""
    import torch

    if not isinstance(out, torch.Tensor):
        raise TypeError(f"{name} must return a torch tensor (a scalar loss), got {type(out).__name__}")
    if out.numel() != 1:
        raise ValueError(f"{name} returned shape {tuple(out.shape)}; a loss is a scalar: take the .mean()")
    if not out.requires_grad:
        fix = no_gradient_fix or ("compute it from the discriminator's outputs with torch operations (no .item(), "
                                  ".detach() or numpy in between)")
        raise ValueError(f"{name} returned a tensor without gradient: {fix}")
    if not bool(torch.isfinite(out).all()):
        raise ValueError(f"{name} returned NaN or inf (use the logits with BCE-with-logits / softplus, never "
                         "the log of a sigmoid)")
    return out.reshape(())


def checked_reward(out: Any, n: int, name: str) -> Any:
    """A student's reward as a finite float32 torch tensor of shape ``(n,)`` without gradient, or a clear error."""
    import numpy as np
    import torch

    if isinstance(out, np.ndarray):
        out = torch.from_numpy(out)
    if not isinstance(out, torch.Tensor):
        raise TypeError(f"{name} must return a torch tensor of shape ({n},), got {type(out).__name__}")
    if tuple(out.shape) != (n,):
        hint = " (squeeze the last dimension)" if tuple(out.shape) == (n, 1) else ""
        raise ValueError(f"{name} returned shape {tuple(out.shape)}; expected ({n},), one reward per sample{hint}")
    if out.requires_grad:
        raise ValueError(f"{name} returned a tensor that requires grad; compute it under torch.no_grad(): "
                         "no gradient may flow from the reward into the policy or the discriminator")
    out = out.to(torch.float32)
    if not bool(torch.isfinite(out).all()):
        raise ValueError(f"{name} returned NaN or inf")
    return out
