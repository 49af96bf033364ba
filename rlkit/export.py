"""A trained policy as plain data, and back: what a training check hands from the student's kernel to the grader.

``export_policy`` turns an actor (and its frozen observation normalizer) into numpy arrays, a JSON-able spec
and the learning curve. ``policy_from_export`` rebuilds it with :func:`rlkit.nets.build_from_spec` only, so
the grader evaluates the weights a submission trained without running any of the submission's code.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch
from torch import nn

from rlkit.evaluation import torch_policy
from rlkit.nets import build_from_spec
from rlkit.normalizer import RunningMeanStd

__all__ = ["export_policy", "policy_from_export"]


def export_policy(actor: nn.Module, obs_normalizer: RunningMeanStd | None = None,
                  history: Mapping[str, list[float]] | None = None) -> dict[str, Any]:
    """``{"spec", "state_dict", "obs_rms", "history"}`` of an rlkit actor, as numpy arrays and lists."""
    if not hasattr(actor, "spec"):
        raise TypeError(f"export_policy needs an rlkit network with a .spec, got {type(actor).__name__}")
    state = {k: v.detach().cpu().numpy().copy() for k, v in actor.state_dict().items()}
    rms = None
    if obs_normalizer is not None:
        rms = {"mean": obs_normalizer.mean.copy(), "var": obs_normalizer.var.copy(),
               "count": float(obs_normalizer.count)}
    return {"spec": dict(actor.spec), "state_dict": state, "obs_rms": rms,
            "history": {k: [float(x) for x in v] for k, v in (history or {}).items()}}


def policy_from_export(exported: Mapping[str, Any], deterministic: bool = True) -> Callable[[np.ndarray], Any]:
    """A numpy policy (raw observation -> action) rebuilt from :func:`export_policy`'s output.

    Raises ValueError with the reason when the data does not describe an rlkit actor.
    """
    if not isinstance(exported, Mapping) or not {"spec", "state_dict"} <= set(exported):
        raise ValueError("expected the dict export_policy returns, with 'spec' and 'state_dict'")
    actor = build_from_spec(dict(exported["spec"]))
    try:
        state = {k: torch.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in exported["state_dict"].items()}
        actor.load_state_dict(state)
    except (RuntimeError, TypeError, ValueError) as exc:
        raise ValueError(f"the weights do not fit the network spec: {exc}") from None
    act = torch_policy(actor.eval(), deterministic=deterministic)
    rms_state = exported.get("obs_rms")
    if rms_state is None:
        return act
    mean = np.asarray(rms_state["mean"], dtype=np.float64)
    rms = RunningMeanStd(mean.shape)
    rms.load_state_dict(rms_state)
    return lambda obs: act(rms.normalize(obs))
