"""Running statistics for observation normalization and PPO-style reward scaling.

``RunningMeanStd`` merges batch moments with Chan et al.'s parallel algorithm, so it matches the mean and
(population) variance of everything seen so far, up to a tiny pseudo-count prior (``epsilon``, mean 0, var 1)
that keeps the first normalizations finite. ``RewardScaler`` divides rewards by the running std of the
discounted return, as in OpenAI baselines' ``VecNormalize``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

__all__ = ["RewardScaler", "RunningMeanStd"]

NORMALIZE_EPS = 1e-8  # added to the variance before dividing, so a constant feature doesn't blow up


class RunningMeanStd:
    """Running mean and variance of samples of a fixed shape, updated batch by batch (Chan et al. merge)."""

    def __init__(self, shape: Sequence[int] | int = (), epsilon: float = 1e-4) -> None:
        self.shape: tuple[int, ...] = (
            (int(shape),) if isinstance(shape, int) else tuple(int(s) for s in shape)
        )
        self.mean = np.zeros(self.shape, dtype=np.float64)
        self.var = np.ones(self.shape, dtype=np.float64)
        self.count = float(epsilon)

    def update(self, x: np.ndarray) -> None:
        """Fold a batch ``x`` of shape ``(batch, *shape)`` into the running mean, variance and count."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != len(self.shape) + 1 or x.shape[1:] != self.shape:
            raise ValueError(
                f"RunningMeanStd(shape={self.shape}).update expects an array shaped (batch, *{self.shape}), "
                f"got {x.shape}; for a single sample use x[None]"
            )
        if x.shape[0] == 0:
            return
        self.update_from_moments(x.mean(axis=0), x.var(axis=0), x.shape[0])

    def update_from_moments(self, batch_mean: np.ndarray, batch_var: np.ndarray, batch_count: float) -> None:
        """Merge precomputed batch moments (population variance) into the running ones."""
        total = self.count + batch_count
        delta = batch_mean - self.mean
        new_mean = self.mean + delta * (batch_count / total)
        m2 = self.var * self.count + batch_var * batch_count + delta**2 * (self.count * batch_count / total)
        self.mean = np.asarray(new_mean, dtype=np.float64)
        self.var = np.asarray(m2 / total, dtype=np.float64)
        self.count = float(total)

    @property
    def std(self) -> np.ndarray:
        """Running standard deviation (with the same small epsilon that ``normalize`` uses)."""
        return np.sqrt(self.var + NORMALIZE_EPS)

    def normalize(self, x: np.ndarray, clip: float | None = 10.0) -> np.ndarray:
        """Return ``(x - mean) / std`` clipped to ``[-clip, clip]``; does not update the statistics."""
        x = np.asarray(x)
        out_dtype = x.dtype if np.issubdtype(x.dtype, np.floating) else np.float32
        z = (x - self.mean) / self.std
        if clip is not None:
            z = np.clip(z, -clip, clip)
        return z.astype(out_dtype, copy=False)

    def state_dict(self) -> dict[str, Any]:
        """Statistics as tensors and floats (safe for ``torch.load(weights_only=True)``)."""
        return {
            "mean": torch.from_numpy(self.mean.copy()),
            "var": torch.from_numpy(self.var.copy()),
            "count": self.count,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore statistics saved by :meth:`state_dict` (tensors, arrays or lists)."""
        mean = np.asarray(torch.as_tensor(state["mean"], dtype=torch.float64).numpy(), dtype=np.float64)
        var = np.asarray(torch.as_tensor(state["var"], dtype=torch.float64).numpy(), dtype=np.float64)
        if mean.shape != self.shape or var.shape != self.shape:
            raise ValueError(f"state has shape {mean.shape}, this RunningMeanStd has shape {self.shape}")
        self.mean, self.var, self.count = mean.copy(), var.copy(), float(state["count"])

    def __repr__(self) -> str:
        return f"RunningMeanStd(shape={self.shape}, count={self.count:g})"


class RewardScaler:
    """Scale rewards by the running std of the discounted return (PPO's reward normalization).

    For each env the return ``R <- gamma * R + r`` is tracked, its variance estimated by a RunningMeanStd,
    and ``r / sqrt(var + epsilon)`` returned; ``R`` restarts at 0 after a step flagged done.
    """

    def __init__(self, gamma: float = 0.99, epsilon: float = 1e-8) -> None:
        self.gamma = float(gamma)
        self.epsilon = float(epsilon)
        self.return_rms = RunningMeanStd(shape=())
        self.returns: np.ndarray | None = None

    def scale(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """Scale one step of rewards (shape ``(num_envs,)``); ``dones`` marks envs whose episode ended now."""
        rewards = np.asarray(rewards, dtype=np.float64).reshape(-1)
        dones = np.asarray(dones, dtype=bool).reshape(-1)
        if rewards.shape != dones.shape:
            raise ValueError(f"rewards {rewards.shape} and dones {dones.shape} must have the same shape")
        if self.returns is None:
            self.returns = np.zeros_like(rewards)
        if self.returns.shape != rewards.shape:
            raise ValueError(
                f"RewardScaler was used with {self.returns.size} envs, got {rewards.size} rewards"
            )
        self.returns = self.gamma * self.returns + rewards
        self.return_rms.update(self.returns)
        scaled = rewards / np.sqrt(self.return_rms.var + self.epsilon)
        self.returns[dones] = 0.0
        return scaled.astype(np.float32)

    def state_dict(self) -> dict[str, Any]:
        """Return statistics and the in-progress discounted returns (weights_only-safe)."""
        return {
            "gamma": self.gamma,
            "epsilon": self.epsilon,
            "return_rms": self.return_rms.state_dict(),
            "returns": None if self.returns is None else torch.from_numpy(self.returns.copy()),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`."""
        self.gamma = float(state["gamma"])
        self.epsilon = float(state["epsilon"])
        self.return_rms.load_state_dict(state["return_rms"])
        returns = state["returns"]
        self.returns = (
            None if returns is None else torch.as_tensor(returns, dtype=torch.float64).numpy().copy()
        )
