"""Value-function helpers every on-policy trainer shares: V(s_{t+1}) under autoreset, explained variance."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

__all__ = ["explained_variance", "next_state_values", "to_numpy"]


def to_numpy(x: Any, dtype: type = np.float64) -> np.ndarray:
    """A numpy copy of an array-like or (CPU or GPU) tensor, for math that runs in numpy."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=dtype)


def next_state_values(values: Any, last_values: Any, truncated: Any, bootstrap_values: Any) -> np.ndarray:
    """V(s_{t+1}) for each step of a ``(T, N)`` rollout collected with same-step autoreset.

    The next row's V(s) is V(s_{t+1}), except after the last row (``last_values``) and on truncated steps,
    where the env has already reset and s_{t+1} is the episode's true last observation (``bootstrap_values``).
    After a termination the value is unused (masked by ``1 - terminated``).
    """
    values, truncated = to_numpy(values), to_numpy(truncated)
    next_values = np.empty_like(values)
    next_values[:-1] = values[1:]  # V(s_{t+1}) is the next row's V(s) ...
    next_values[-1] = to_numpy(last_values)  # ... V(s_T) after the batch's last step ...
    return np.where(truncated > 0, to_numpy(bootstrap_values), next_values)  # ... V(final_obs) at a time limit


def explained_variance(y_pred: Any, y_true: Any) -> float:
    """``1 - Var[y - y_pred] / Var[y]``: 1 is a perfect critic, 0 no better than a constant; NaN if Var[y]=0."""
    y_pred, y_true = to_numpy(y_pred).reshape(-1), to_numpy(y_true).reshape(-1)
    var_y = np.var(y_true)
    return float("nan") if var_y == 0 else float(1.0 - np.var(y_true - y_pred) / var_y)
