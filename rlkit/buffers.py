"""On-policy rollout storage: preallocated (time, env) arrays that a vector env fills step by step.

``RolloutBuffer`` holds one batch of experience for REINFORCE/VPG/PPO: ``num_steps`` steps of ``num_envs``
environments. Every field is a numpy array of shape ``(num_steps, num_envs, ...)`` allocated once; the
matching torch tensors (``buffer.tensors``) share the same memory on the CPU, so nothing is copied between
collecting a batch and training on it. It stores data only; returns and advantages are computed elsewhere.

Time-limit truncation: on a step where an episode was *truncated* (not terminated), the vector env has
already reset that sub-env, so ``V(s_{t+1})`` must come from the true last observation. The rollout stores
that value in ``bootstrap_values[t]`` (zero elsewhere), and ``last_values`` holds ``V(s_T)`` for the
observation after the last stored step, so an unfinished episode bootstraps at the end of the batch.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import torch

__all__ = ["RolloutBuffer"]

# (name, shape after (num_steps, num_envs), dtype); actions take their shape and dtype from the constructor.
_FLOAT_FIELDS = ("log_probs", "rewards", "values", "terminated", "truncated", "bootstrap_values")


def _shape(shape: Sequence[int] | int) -> tuple[int, ...]:
    return (int(shape),) if isinstance(shape, (int, np.integer)) else tuple(int(s) for s in shape)


class RolloutBuffer:
    """Storage for ``num_steps`` x ``num_envs`` transitions of an on-policy algorithm.

    Fields (numpy, shape ``(num_steps, num_envs, ...)``): ``obs`` (float32), ``actions`` (float32, or int64
    when ``act_shape == ()`` and ``discrete``), ``log_probs`` log pi_old(a|s), ``rewards`` (as trained on,
    e.g. scaled), ``values`` V_old(s), ``terminated`` and ``truncated`` (0/1 floats, so ``1 - terminated``
    is a mask), ``bootstrap_values`` V(final_obs) on truncated steps (0 elsewhere). Plus ``last_values``
    (shape ``(num_envs,)``): V(s_T) for the observation that follows the last step.

    With ``raw_obs=True`` it also keeps what a learned reward reads (GAIL, AMP): ``raw_obs`` (the observation
    before any normalization) and ``raw_next_obs`` (the raw observation that followed; at an episode's end the
    true last one, not the reset's), both ``(num_steps, num_envs, *obs_shape)``; otherwise both are None.
    """

    def __init__(
        self,
        num_steps: int,
        num_envs: int,
        obs_shape: Sequence[int] | int,
        act_shape: Sequence[int] | int = (),
        device: str | torch.device = "cpu",
        discrete: bool | None = None,
        raw_obs: bool = False,
    ) -> None:
        if num_steps < 1 or num_envs < 1:
            raise ValueError(f"num_steps and num_envs must be at least 1, got {num_steps} and {num_envs}")
        self.num_steps, self.num_envs = int(num_steps), int(num_envs)
        self.obs_shape, self.act_shape = _shape(obs_shape), _shape(act_shape)
        self.device = torch.device(device)
        # Discrete actions are integer indices; by default an action with no dimensions is discrete.
        self.discrete = (self.act_shape == ()) if discrete is None else bool(discrete)
        tn = (self.num_steps, self.num_envs)
        self.obs = np.zeros((*tn, *self.obs_shape), dtype=np.float32)
        self.actions = np.zeros((*tn, *self.act_shape), dtype=np.int64 if self.discrete else np.float32)
        self.log_probs = np.zeros(tn, dtype=np.float32)
        self.rewards = np.zeros(tn, dtype=np.float32)
        self.values = np.zeros(tn, dtype=np.float32)
        self.terminated = np.zeros(tn, dtype=np.float32)
        self.truncated = np.zeros(tn, dtype=np.float32)
        self.bootstrap_values = np.zeros(tn, dtype=np.float32)
        self.last_values = np.zeros(self.num_envs, dtype=np.float32)
        self.raw_obs = np.zeros((*tn, *self.obs_shape), dtype=np.float32) if raw_obs else None
        self.raw_next_obs = np.zeros((*tn, *self.obs_shape), dtype=np.float32) if raw_obs else None
        self.pos = 0
        # torch views of the same memory (zero-copy on the CPU); on another device, copies made by tensors().
        self._views = {name: torch.from_numpy(getattr(self, name)) for name in self.field_names}

    @property
    def field_names(self) -> tuple[str, ...]:
        """Names of the (num_steps, num_envs, ...) fields, in storage order."""
        return ("obs", "actions", *_FLOAT_FIELDS)

    @property
    def full(self) -> bool:
        """True once ``num_steps`` rows have been added."""
        return self.pos >= self.num_steps

    @property
    def batch_size(self) -> int:
        """Transitions in a full buffer: ``num_steps * num_envs``."""
        return self.num_steps * self.num_envs

    def reset(self) -> None:
        """Start a new batch: the next ``add`` writes row 0 (old data is overwritten, not zeroed)."""
        self.pos = 0

    def add(
        self,
        obs: Any,
        actions: Any,
        log_probs: Any,
        rewards: Any,
        values: Any,
        terminated: Any,
        truncated: Any,
        bootstrap_values: Any = None,
        raw_obs: Any = None,
        raw_next_obs: Any = None,
    ) -> None:
        """Write one time step for all envs (arrays or CPU tensors with leading dimension ``num_envs``);
        ``raw_obs`` and ``raw_next_obs`` are stored where the buffer keeps them (ignored otherwise)."""
        if self.full:
            raise RuntimeError(
                f"RolloutBuffer is full ({self.num_steps} steps); call reset() before adding a new batch"
            )
        t = self.pos
        self.obs[t] = obs
        self.actions[t] = actions
        self.log_probs[t] = log_probs
        self.rewards[t] = rewards
        self.values[t] = values
        self.terminated[t] = terminated
        self.truncated[t] = truncated
        self.bootstrap_values[t] = 0.0 if bootstrap_values is None else bootstrap_values
        if self.raw_obs is not None and self.raw_next_obs is not None:
            if raw_obs is None or raw_next_obs is None:
                raise ValueError("this RolloutBuffer keeps raw observations: pass raw_obs= and raw_next_obs=")
            self.raw_obs[t] = raw_obs
            self.raw_next_obs[t] = raw_next_obs
        self.pos = t + 1

    def tensors(self) -> dict[str, torch.Tensor]:
        """Every field as a torch tensor of shape ``(num_steps, num_envs, ...)`` on ``device``.

        On the CPU these share memory with the numpy arrays (no copy); elsewhere they are fresh copies.
        """
        if self.device.type == "cpu":
            return dict(self._views)
        return {name: view.to(self.device) for name, view in self._views.items()}

    def minibatches(
        self,
        batch_size: int,
        rng: np.random.Generator,
        fields: Sequence[str] | None = None,
        **arrays: Any,
    ) -> Iterator[dict[str, torch.Tensor]]:
        """Shuffle the ``num_steps * num_envs`` transitions and yield them ``batch_size`` at a time.

        Each item is a dict of flattened tensors: the stored ``fields`` (default: all), any extra ``arrays``
        (numpy or torch, shaped ``(num_steps, num_envs, ...)`` or already ``(num_steps * num_envs, ...)``,
        e.g. advantages and returns), and ``"indices"``, the flat indices of the batch (``t * num_envs +
        env``). The last batch is smaller when ``batch_size`` does not divide the total. Shuffling uses
        ``rng`` only, so a saved Generator state repeats the same minibatches.
        """
        if batch_size < 1:
            raise ValueError(f"batch_size must be at least 1, got {batch_size}")
        n = self.batch_size
        stored = self.tensors()
        unknown = set(fields or ()) - set(stored)
        if unknown:
            raise ValueError(f"unknown fields {sorted(unknown)}; the buffer stores {list(stored)}")
        names = self.field_names if fields is None else tuple(fields)
        flat = {name: stored[name].reshape(n, *stored[name].shape[2:]) for name in names}
        for name, value in arrays.items():
            if name in stored or name == "indices":
                raise ValueError(f"extra array name {name!r} clashes with a stored field")
            tensor = torch.as_tensor(value, device=self.device)
            if tensor.shape[:2] == (self.num_steps, self.num_envs):
                tensor = tensor.reshape(n, *tensor.shape[2:])
            elif tensor.shape[0] != n:
                raise ValueError(
                    f"array {name!r} has shape {tuple(tensor.shape)}; expected ({self.num_steps}, "
                    f"{self.num_envs}, ...) or ({n}, ...)"
                )
            flat[name] = tensor
        order = torch.from_numpy(rng.permutation(n)).to(self.device)
        for start in range(0, n, batch_size):
            idx = order[start : start + batch_size]
            yield {"indices": idx, **{name: t[idx] for name, t in flat.items()}}

    def __repr__(self) -> str:
        return (
            f"RolloutBuffer(num_steps={self.num_steps}, num_envs={self.num_envs}, obs_shape={self.obs_shape}, "
            f"act_shape={self.act_shape}, pos={self.pos})"
        )
