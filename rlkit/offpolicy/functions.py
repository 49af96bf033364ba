"""The pieces of DDPG, TD3 and D4PG that students write, passed to the trainers as plain functions.

The off-policy trainers are shared code; the math students implement in notebook 04 (DDPG with TD3's fixes:
the critic target, TD3's clipped double-Q target, target policy smoothing, exploration noise, Polyak
averaging, the actor loss) and notebook 05 (D4PG: the categorical projection and the cross-entropy critic
loss) is handed to them by name. Left out, each is an error that says which one to pass and where it is
written, in every install; the instructor's reference (``rlkit.answer_key.dpg_math``, not in the student
release) is used only where the caller asks for it, with ``"reference"`` in place of a function or the switch
``RLKIT_REFERENCE_ANSWERS=1`` (see :mod:`rlkit.resolve`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rlkit.resolve import missing_functions_message, resolve

__all__ = ["checked_target", "resolve_functions"]

REFERENCE_MODULE = "rlkit.answer_key.dpg_math"
NOTEBOOK = {  # where a student writes each function
    "critic_target": "04_ddpg",
    "td3_target": "04_ddpg",
    "smoothed_target_action": "04_ddpg",
    "noisy_action": "04_ddpg",
    "polyak_update": "04_ddpg",
    "actor_loss": "04_ddpg",
    "projected_distribution": "05_d4pg",
    "categorical_critic_loss": "05_d4pg",
    "n_step_return": "05_d4pg",
    "importance_weights": "05_d4pg",
}


def _trainer_functions() -> dict[str, tuple[str, ...]]:
    """What each off-policy trainer needs when the caller names no function: the registry's lists."""
    from rlkit.trainers import TRAINERS

    return {f"train_{t.name}": t.functions for t in TRAINERS.values() if t.family == "offpolicy"}


TRAINER_FUNCTIONS: dict[str, tuple[str, ...]] = _trainer_functions()


def resolve_functions(trainer: str, **functions: Callable[..., Any] | None) -> dict[str, Callable[..., Any]]:
    """The functions by name: each given one as it is, the reference where it is ``"reference"`` or left out
    (None) with the switch on (:mod:`rlkit.resolve`); a clear TypeError for one left out otherwise.

    The names are those passed (a trainer passes each function it will call, None where the caller gave
    none); with none passed at all, those :data:`TRAINER_FUNCTIONS` lists for ``trainer``.
    """
    names = list(functions) or list(TRAINER_FUNCTIONS.get(trainer, ()))
    return resolve(names, functions, REFERENCE_MODULE, trainer, explain=missing_functions_message(trainer, NOTEBOOK))


def checked_target(
    out: Any, shape: tuple[int, ...], name: str = "critic_target", *, probabilities: bool = False
) -> Any:
    """A student's returned target as a float32 torch tensor of ``shape`` (on its own device), or a clear error.

    Raises TypeError for something that is not a tensor (or an array), ValueError for a wrong shape (a
    ``(B, 1)`` target broadcast against ``(B,)`` Q values is a silent bug), for NaN or inf, and for a target
    that carries gradient. With ``probabilities`` (a projected distribution, ``(B, K)``) it also checks that
    the rows are non-negative and sum to 1.
    """
    import numpy as np
    import torch

    if isinstance(out, np.ndarray):
        out = torch.from_numpy(out)
    if not isinstance(out, torch.Tensor):
        raise TypeError(f"{name} must return a torch tensor of shape {tuple(shape)}, got {type(out).__name__}")
    shape = tuple(int(n) for n in shape)
    if tuple(out.shape) != shape:
        hint = ""
        if tuple(out.shape) == (*shape, 1):
            hint = " (squeeze the last dimension: a (B, 1) target broadcasts against (B,) values into (B, B))"
        elif len(shape) == 1 and tuple(out.shape) == (shape[0], shape[0]):
            hint = " (a (B, 1) and a (B,) tensor were combined and broadcast to (B, B): squeeze the (B, 1) one)"
        raise ValueError(f"{name} returned shape {tuple(out.shape)}; expected {shape}{hint}")
    if out.requires_grad:
        raise ValueError(
            f"{name} returned a tensor that requires grad; detach it / compute under torch.no_grad(): "
            "the target must not carry gradient"
        )
    if out.is_complex():
        raise TypeError(f"{name} must return a real tensor, got dtype {out.dtype}")
    out = out.to(torch.float32)
    if not bool(torch.isfinite(out).all()):
        raise ValueError(f"{name} returned NaN or inf")
    if probabilities:
        if bool((out < -1e-6).any()):
            raise ValueError(f"{name} returned negative probabilities (min {float(out.min()):.3g})")
        sums = out.sum(-1).reshape(-1)
        worst = int((sums - 1.0).abs().argmax()) if sums.numel() else 0
        if sums.numel() and abs(float(sums[worst]) - 1.0) > 1e-4:
            raise ValueError(
                f"{name}: each row must sum to 1, row {worst} sums to {float(sums[worst]):.6g} "
                "(is mass lost where a shifted atom lands exactly on an atom, l == u?)"
            )
    return out
