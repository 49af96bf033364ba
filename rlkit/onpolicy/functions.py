"""The pieces of VPG and PPO that students write, passed to the trainers as plain functions.

The trainers in :mod:`rlkit.onpolicy` are shared code; the math students implement in notebooks 02 and 03
(advantages and returns, the policy-gradient loss, the clipped surrogate, the value loss) is handed to them
by name. Left out, each is an error that says which one to pass, in every install; the instructor's reference
(``rlkit.answer_key.pg_math``, not in the student release) is used only where the caller asks for it, with
``"reference"`` in place of a function or the switch ``RLKIT_REFERENCE_ANSWERS=1`` (see :mod:`rlkit.resolve`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rlkit.resolve import missing_functions_message, resolve

__all__ = ["resolve_functions"]

REFERENCE_MODULE = "rlkit.answer_key.pg_math"
NOTEBOOK = {  # where a student writes each function
    "advantages_and_returns": "02_policy_gradient / 03_ppo",
    "policy_gradient_loss": "02_policy_gradient",
    "clipped_surrogate_loss": "03_ppo",
    "value_loss": "03_ppo",
}
REFERENCE_NAME = {"advantages_and_returns": "gae_targets"}


def resolve_functions(trainer: str, **functions: Callable[..., Any] | None) -> dict[str, Callable[..., Any]]:
    """The functions by name: each given one, the reference where it is ``"reference"`` or left out with the
    switch on (:mod:`rlkit.resolve`); a clear TypeError for one left out otherwise."""

    return resolve(functions, functions, REFERENCE_MODULE, trainer, reference_names=REFERENCE_NAME,
                   explain=missing_functions_message(trainer, NOTEBOOK))


def checked_targets(out: Any, shape: tuple[int, ...], name: str = "advantages_and_returns") -> tuple[Any, Any]:
    """``(advantages, returns)`` from a student's function as float32 arrays of ``shape``, or a clear error."""
    import numpy as np

    from rlkit.onpolicy.values import to_numpy

    if not isinstance(out, tuple | list) or len(out) != 2:
        raise TypeError(f"{name} must return the pair (advantages, returns), got {type(out).__name__}")
    arrays = tuple(to_numpy(x, np.float32) for x in out)
    for label, arr in zip(("advantages", "returns"), arrays):
        if arr.shape != shape:
            raise ValueError(f"{name}: {label} has shape {arr.shape}; expected {shape} (num_steps, num_envs)")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: {label} holds NaN or inf")
    return arrays
