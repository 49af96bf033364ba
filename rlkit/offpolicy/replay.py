"""Off-policy replay storage: a preallocated numpy ring buffer of transitions, sampled uniformly.

``ReplayBuffer`` is the memory DDPG, TD3 and D4PG learn from. Each item is one transition
``(obs, action, reward, next_obs, terminated, discount)``, and the critic's target is built from it as

    y = reward + discount * (1 - terminated) * Q'(next_obs, pi'(next_obs))

so one buffer serves 1-step transitions (``discount = gamma``) and n-step ones from
:class:`~rlkit.offpolicy.nstep.NStepAdder` (``reward`` = the discounted sum of m rewards, ``discount = gamma^m``).

Conventions every caller must follow:

* ``next_obs`` is the TRUE next observation. With a same-step-autoreset vector env, on a step that ended an
  episode the ``obs`` returned by ``step`` is already the next episode's first one; pass
  ``infos["final_obs"]`` there instead, so a time-limit truncation can bootstrap from V(final_obs).
* ``terminated`` marks real terminations only (no bootstrap). A truncation is ``terminated = False``.
* Observations are stored RAW. The learner normalizes them at sample time with its current statistics, so
  old transitions never carry stale normalization.

Everything is allocated once (``capacity`` rows); ``add`` writes a batch (one row per env) with wraparound,
so the buffer always holds the last ``capacity`` transitions. ``state_dict`` holds only the filled rows, as
torch tensors and ints, so a checkpoint can be loaded with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch

__all__ = ["ReplayBatch", "ReplayBuffer"]

# stored fields in state_dict order; obs and next_obs use obs_dtype, the others have fixed dtypes
_FIELDS = ("obs", "action", "reward", "next_obs", "terminated", "discount")


def _shape(shape: Sequence[int] | int) -> tuple[int, ...]:
    return (int(shape),) if isinstance(shape, (int, np.integer)) else tuple(int(s) for s in shape)


def _as_numpy(x: Any) -> np.ndarray:
    """``x`` as a numpy array (torch tensors are detached and moved to the CPU first)."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def _check_finite(name: str, value: np.ndarray, hint: str) -> None:
    """Raise ValueError naming the first non-finite row of ``value`` (floating arrays only)."""
    if not np.issubdtype(value.dtype, np.floating):
        return
    bad = ~np.isfinite(value)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        kind = "NaN" if np.isnan(value[row]).any() else "inf"
        raise ValueError(f"a {kind} {name} at row {row} of this add (of {len(value)} rows): {hint}")


@dataclass
class ReplayBatch:
    """One sampled batch: float32 torch tensors with leading dimension ``batch_size``.

    ``terminated`` is 0./1. (so ``1 - terminated`` is the bootstrap mask), ``discount`` the bootstrap
    discount gamma^m of each transition, ``indices`` the storage rows (numpy int64, what
    ``update_priorities`` takes), ``weights`` the importance-sampling weights (ones for uniform sampling).
    """

    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    discount: torch.Tensor
    indices: np.ndarray
    weights: torch.Tensor

    def to(self, device: str | torch.device) -> ReplayBatch:
        """The same batch with every tensor on ``device`` (``indices`` stays a numpy array)."""
        moved = {
            f.name: getattr(self, f.name) if f.name == "indices" else getattr(self, f.name).to(device)
            for f in fields(self)
        }
        return ReplayBatch(**moved)

    def __len__(self) -> int:
        return len(self.indices)


class ReplayBuffer:
    """Ring buffer of the last ``capacity`` transitions, sampled uniformly with replacement.

    Fields (numpy, first dimension ``capacity``, only the first ``len(self)`` rows filled): ``obs`` and
    ``next_obs`` (``obs_dtype``, raw), ``action`` (float32), ``reward`` (float32), ``terminated`` (bool),
    ``discount`` (float32). ``pos`` is the row the next transition goes to.
    """

    def __init__(
        self,
        capacity: int,
        obs_shape: Sequence[int] | int,
        act_shape: Sequence[int] | int,
        obs_dtype: Any = np.float32,
    ) -> None:
        if int(capacity) < 1:
            raise ValueError(
                f"capacity must be at least 1, got {capacity}: pass the number of transitions to keep "
                "(e.g. 1_000_000, or the total training steps when that is smaller)"
            )
        self.capacity = int(capacity)
        self.obs_shape, self.act_shape = _shape(obs_shape), _shape(act_shape)
        self.obs_dtype = np.dtype(obs_dtype)
        c = self.capacity
        self.obs = np.zeros((c, *self.obs_shape), dtype=self.obs_dtype)
        self.action = np.zeros((c, *self.act_shape), dtype=np.float32)
        self.reward = np.zeros(c, dtype=np.float32)
        self.next_obs = np.zeros((c, *self.obs_shape), dtype=self.obs_dtype)
        self.terminated = np.zeros(c, dtype=bool)
        self.discount = np.zeros(c, dtype=np.float32)
        self.pos = 0  # the row the next transition is written to
        self.size = 0  # rows filled so far (at most capacity)

    def __len__(self) -> int:
        return self.size

    @property
    def full(self) -> bool:
        """True once ``capacity`` transitions have been added (new ones now overwrite the oldest)."""
        return self.size == self.capacity

    def _checked(self, name: str, value: Any, n: int, row_shape: tuple[int, ...], flag: bool = False) -> np.ndarray:
        """``value`` as a numpy array of shape ``(n, *row_shape)``, or a ValueError saying what to pass."""
        arr = _as_numpy(value)
        if arr.shape != (n, *row_shape):
            single = f"; for a single transition use {name}[None]" if arr.shape == row_shape else ""
            raise ValueError(
                f"add: {name} has shape {arr.shape}, expected {(n, *row_shape)} (a batch of {n} rows like obs, "
                f"each of shape {row_shape}){single}"
            )
        if flag and arr.dtype != bool:
            if not np.isin(arr, (0, 1)).all():
                raise ValueError(f"add: {name} must be booleans or 0/1, got values {np.unique(arr)[:5]}")
        return arr

    def add(self, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any, discount: Any) -> np.ndarray:
        """Write a batch of ``n`` transitions (leading dim ``n``, e.g. one row per env); return their rows.

        ``discount`` may also be a single number (``gamma`` for 1-step transitions). A batch larger than
        ``capacity`` keeps only its last ``capacity`` rows, as if they had been added one by one.
        """
        obs_arr = _as_numpy(obs)
        if obs_arr.ndim != len(self.obs_shape) + 1 or obs_arr.shape[1:] != self.obs_shape:
            raise ValueError(
                f"add: obs has shape {obs_arr.shape}, expected (n, *{self.obs_shape}) with n rows (one per "
                f"env); for a single transition pass obs[None]"
            )
        n = obs_arr.shape[0]
        next_arr = self._checked("next_obs", next_obs, n, self.obs_shape)
        act_arr = self._checked("action", action, n, self.act_shape)
        rew_arr = self._checked("reward", reward, n, ())
        term_arr = self._checked("terminated", terminated, n, (), flag=True)
        disc_arr = _as_numpy(discount)
        disc_arr = np.broadcast_to(disc_arr, (n,)) if disc_arr.ndim == 0 else disc_arr
        disc_arr = self._checked("discount", disc_arr, n, ())
        _check_finite("reward from the env", rew_arr, "check the env / reward function (and any reward scaling)")
        _check_finite(
            "obs from the env", obs_arr, "check the env (a simulator that blew up?) before storing its observations"
        )
        _check_finite(
            "next_obs from the env", next_arr, "check the env (a simulator that blew up?) and the final_obs you pass"
        )
        _check_finite(
            "action from the actor", act_arr, "check the actor (a NaN loss or parameter?) and the exploration noise"
        )
        if not np.all((disc_arr > 0) & (disc_arr <= 1)):
            raise ValueError(
                f"add: discount must lie in (0, 1] (gamma^m, m = rewards summed), got {disc_arr[:5]}; mark "
                "terminations with terminated=True, not with discount 0"
            )
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        if n > self.capacity:  # only the last capacity rows would survive a row-by-row add
            drop = n - self.capacity
            obs_arr, next_arr, act_arr = obs_arr[drop:], next_arr[drop:], act_arr[drop:]
            rew_arr, term_arr, disc_arr = rew_arr[drop:], term_arr[drop:], disc_arr[drop:]
            self.pos = (self.pos + drop) % self.capacity
            n = self.capacity
        rows = (self.pos + np.arange(n)) % self.capacity  # ring: row (pos + i) mod capacity
        self.obs[rows] = obs_arr
        self.action[rows] = act_arr
        self.reward[rows] = rew_arr
        self.next_obs[rows] = next_arr
        self.terminated[rows] = term_arr
        self.discount[rows] = disc_arr
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)
        return rows.astype(np.int64)

    def _check_can_sample(self, batch_size: int) -> None:
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be at least 1, got {batch_size}")
        if self.size < batch_size:
            raise RuntimeError(
                f"the replay holds {self.size} transitions and a batch needs {batch_size}: start sampling "
                "after learning_starts >= batch_size steps"
            )

    def _batch(self, indices: np.ndarray, weights: np.ndarray | None = None) -> ReplayBatch:
        """The transitions at storage rows ``indices`` as a :class:`ReplayBatch` of float32 tensors."""

        def f32(a: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))

        return ReplayBatch(
            obs=f32(self.obs[indices]),
            action=f32(self.action[indices]),
            reward=f32(self.reward[indices]),
            next_obs=f32(self.next_obs[indices]),
            terminated=f32(self.terminated[indices]),
            discount=f32(self.discount[indices]),
            indices=indices.astype(np.int64),
            weights=torch.ones(len(indices)) if weights is None else f32(weights),
        )

    def sample(self, batch_size: int, rng: np.random.Generator) -> ReplayBatch:
        """``batch_size`` transitions drawn uniformly with replacement from the stored ones (uses ``rng`` only)."""
        self._check_can_sample(batch_size)
        indices = rng.integers(0, self.size, size=int(batch_size))  # i ~ U{0, ..., len - 1}
        return self._batch(indices)

    def state_dict(self) -> dict[str, Any]:
        """The filled rows (copied torch tensors) plus ``capacity``, ``pos`` and ``size``: weights_only-safe."""
        state: dict[str, Any] = {"capacity": self.capacity, "pos": self.pos, "size": self.size}
        for name in _FIELDS:  # rows 0..size-1 are exactly the filled ones: the ring fills from row 0
            state[name] = torch.from_numpy(getattr(self, name)[: self.size].copy())
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` exactly (same rows, ``pos`` and ``size``, so sampling repeats)."""
        if int(state["capacity"]) != self.capacity:
            raise ValueError(
                f"the saved replay has capacity {int(state['capacity'])}, this one {self.capacity}: build the "
                "buffer with the same capacity as the run that saved it"
            )
        size, pos = int(state["size"]), int(state["pos"])
        if not (0 <= size <= self.capacity and 0 <= pos < self.capacity):
            raise ValueError(f"corrupt replay state: size {size}, pos {pos}, capacity {self.capacity}")
        arrays = {}
        for name in _FIELDS:
            arr = torch.as_tensor(state[name]).numpy()
            target = getattr(self, name)
            if arr.shape != (size, *target.shape[1:]) or arr.dtype != target.dtype:
                raise ValueError(
                    f"the saved replay field {name!r} is {arr.dtype}{list(arr.shape)}, this buffer stores "
                    f"{target.dtype}{[size, *target.shape[1:]]}: build it with the obs_shape, act_shape and "
                    "obs_dtype of the run that saved it"
                )
            arrays[name] = arr
        for name, arr in arrays.items():
            getattr(self, name)[:size] = arr
        self.size, self.pos = size, pos

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(capacity={self.capacity}, size={self.size}, obs_shape={self.obs_shape}, "
            f"act_shape={self.act_shape}, obs_dtype={self.obs_dtype})"
        )
