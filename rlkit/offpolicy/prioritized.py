"""Prioritized experience replay (Schaul et al. 2016): a sum tree and the proportional-priority buffer.

Transition i is drawn with probability P(i) = p_i^alpha / sum_j p_j^alpha, where p_i = |delta_i| + eps
comes from its last TD error (or, for D4PG, its per-sample cross-entropy). The bias of sampling off the
replay distribution is corrected by importance-sampling weights

    w_i = (N * P(i))^-beta / max_j w_j,

normalized by their maximum so they only ever scale the loss down (max weight 1). beta is annealed from
about 0.4 to 1 over training by the caller, by setting ``buffer.beta``. New transitions enter at the
largest priority seen so far (1.0 at the start), so each is sampled at least about once before its TD error
is known. The weights are the student's ``importance_weights`` (notebook 05), passed by name as the
trainers' other pieces are.

``SumTree`` stores the p^alpha of every row in the leaves of a complete binary tree whose internal nodes
hold the sums of their children. The total is the root, and a prefix-sum search goes down the tree in
log2(capacity) steps. Both updates and searches are vectorized over a batch. The D4PG paper found PER gave
little or inconsistent gain, and acme uses uniform replay; it is here so that can be checked.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from rlkit.offpolicy.replay import ReplayBatch, ReplayBuffer, _as_numpy

__all__ = ["PrioritizedReplayBuffer", "SumTree"]


class SumTree:
    """A binary sum tree over ``capacity`` non-negative leaf values (float64), array-based.

    The tree is padded to a power of two ``P >= capacity``: node 1 is the root, node i has children 2i and
    2i+1, and leaf j (data row j) is node P + j. Padding leaves stay 0, so they are never found.
    """

    def __init__(self, capacity: int) -> None:
        if int(capacity) < 1:
            raise ValueError(f"SumTree capacity must be at least 1, got {capacity}")
        self.capacity = int(capacity)
        self.depth = max(0, int(np.ceil(np.log2(self.capacity))))  # levels below the root
        self._leaf0 = 1 << self.depth  # P: index of the first leaf
        self.tree = np.zeros(2 * self._leaf0, dtype=np.float64)  # node 0 unused

    @property
    def total(self) -> float:
        """Sum of all leaves (the root)."""
        return float(self.tree[1])

    def __getitem__(self, indices: Any) -> Any:
        """Leaf values at data rows ``indices`` (an int or an array of ints)."""
        idx = np.asarray(indices)
        if np.any((idx < 0) | (idx >= self.capacity)):
            raise IndexError(f"SumTree index out of range [0, {self.capacity}): {idx}")
        out = self.tree[self._leaf0 + idx]
        return float(out) if np.ndim(out) == 0 else out

    def update(self, indices: Any, values: Any) -> None:
        """Set leaves ``indices`` to ``values`` (vectorized; for a repeated index the last value wins)."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        val = np.asarray(values, dtype=np.float64).reshape(-1)
        if idx.shape != val.shape:
            raise ValueError(f"update got {idx.size} indices and {val.size} values; pass one value per index")
        if np.any((idx < 0) | (idx >= self.capacity)):
            raise IndexError(
                f"SumTree index out of range [0, {self.capacity}): {idx[(idx < 0) | (idx >= self.capacity)]}"
            )
        if not np.all(np.isfinite(val) & (val >= 0)):
            raise ValueError(f"SumTree values must be finite and >= 0, got {val[~(np.isfinite(val) & (val >= 0))]}")
        if idx.size == 0:
            return
        last = idx.size - 1 - np.unique(idx[::-1], return_index=True)[1]  # the last occurrence of each index
        nodes = self._leaf0 + idx[last]
        self.tree[nodes] = val[last]
        for _ in range(self.depth):  # recompute the ancestors level by level: node = left child + right child
            nodes = np.unique(nodes // 2)
            self.tree[nodes] = self.tree[2 * nodes] + self.tree[2 * nodes + 1]

    def find(self, values: Any) -> np.ndarray:
        """Data rows i with ``cumsum[i-1] <= v < cumsum[i]`` for each v in ``values`` (prefix-sum search).

        Values are meant to lie in ``[0, total)``; one at or beyond the total (round-off) gives the last
        non-zero leaf. A zero leaf is never returned while the total is positive.
        """
        v = np.array(values, dtype=np.float64).reshape(-1)
        node = np.ones(v.shape, dtype=np.int64)
        for _ in range(self.depth):
            left = 2 * node
            left_sum = self.tree[left]
            # go right when v is past the left subtree's mass (and the right one has any mass: round-off)
            go_right = (v >= left_sum) & (self.tree[left + 1] > 0)
            v = np.where(go_right, v - left_sum, v)  # the search value inside the chosen subtree
            node = left + go_right
        return node - self._leaf0

    def state_dict(self) -> dict[str, Any]:
        """The leaf values as a float64 tensor (the internal sums are rebuilt on load)."""
        return {
            "capacity": self.capacity,
            "leaves": torch.from_numpy(self.tree[self._leaf0 : self._leaf0 + self.capacity].copy()),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`; the sums are recomputed from the leaves, exactly as ``update`` does."""
        leaves = torch.as_tensor(state["leaves"], dtype=torch.float64).numpy()
        if int(state["capacity"]) != self.capacity or leaves.shape != (self.capacity,):
            raise ValueError(f"the saved SumTree has capacity {int(state['capacity'])}, this one {self.capacity}")
        self.tree[:] = 0.0
        self.update(np.arange(self.capacity), leaves)

    def __repr__(self) -> str:
        return f"SumTree(capacity={self.capacity}, total={self.total:g})"


class PrioritizedReplayBuffer(ReplayBuffer):
    """A :class:`ReplayBuffer` sampled in proportion to p^alpha, with importance weights in ``batch.weights``.

    After each learner step call ``update_priorities(batch.indices, per_sample_loss_or_abs_td_error)``.
    ``beta`` (the IS exponent) can be reassigned at any time, e.g. annealed linearly to 1.
    """

    def __init__(
        self,
        capacity: int,
        obs_shape: Sequence[int] | int,
        act_shape: Sequence[int] | int,
        obs_dtype: Any = np.float32,
        alpha: float = 0.6,
        beta: float = 0.4,
        eps: float = 1e-6,
        importance_weights: Callable[..., Any] | str | None = None,
    ) -> None:
        from rlkit.offpolicy.functions import resolve_functions

        super().__init__(capacity, obs_shape, act_shape, obs_dtype)
        if not (np.isfinite(alpha) and alpha >= 0):
            raise ValueError(f"alpha must be >= 0 (0 is uniform sampling, 0.6 the PER default), got {alpha}")
        if not (np.isfinite(eps) and eps >= 0):
            raise ValueError(f"eps must be >= 0 (it keeps every priority positive, e.g. 1e-6), got {eps}")
        self.alpha, self.eps = float(alpha), float(eps)
        self.beta = beta  # validated by the setter
        self.importance_weights = resolve_functions(  # the student's (N P(i))^-beta / max, notebook 05
            "PrioritizedReplayBuffer", importance_weights=importance_weights)["importance_weights"]
        self.tree = SumTree(self.capacity)
        self.max_priority = 1.0  # largest p = |delta| + eps seen; new rows get max_priority^alpha

    @property
    def beta(self) -> float:
        """Importance-sampling exponent in [0, 1] (0: no correction, 1: full correction)."""
        return self._beta

    @beta.setter
    def beta(self, value: float) -> None:
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"beta must lie in [0, 1], got {value}: anneal it from 0.4 to 1 and clip at 1")
        self._beta = float(value)

    def add(self, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any, discount: Any) -> np.ndarray:
        """As :meth:`ReplayBuffer.add`; the new rows get the maximum priority seen so far."""
        rows = super().add(obs, action, reward, next_obs, terminated, discount)
        self.tree.update(rows, np.full(len(rows), self.max_priority**self.alpha))  # p_new = max p, stored as p^alpha
        return rows

    def sample(self, batch_size: int, rng: np.random.Generator) -> ReplayBatch:
        """Stratified proportional sampling: one uniform draw in each of ``batch_size`` equal slices of the mass."""
        self._check_can_sample(batch_size)
        total = self.tree.total  # sum_j p_j^alpha
        if not total > 0:
            raise RuntimeError("every stored priority is 0: use eps > 0 so each transition keeps a chance")
        b = int(batch_size)
        values = (np.arange(b) + rng.random(b)) * (total / b)  # v_i ~ U[i * total / b, (i + 1) * total / b)
        indices = self.tree.find(values)
        probs = self.tree[indices] / total  # P(i) = p_i^alpha / sum_j p_j^alpha
        weights = self.importance_weights(torch.as_tensor(probs), len(self), self.beta)  # (N P(i))^-beta / max
        return self._batch(indices, _checked_weights(weights, b))

    def update_priorities(self, indices: Any, priorities: Any) -> None:
        """Set p = priority + eps for the rows ``indices`` (priority: |TD error| or per-sample loss, >= 0)."""
        idx = _as_numpy(indices).astype(np.int64).reshape(-1)
        pri = _as_numpy(priorities).astype(np.float64).reshape(-1)
        if idx.shape != pri.shape:
            raise ValueError(
                f"update_priorities got {idx.size} indices and {pri.size} priorities: pass batch.indices and "
                "one priority per sample (e.g. td_error.abs().detach(), not a mean loss)"
            )
        if not np.all(np.isfinite(pri)):
            raise ValueError(f"non-finite priorities {pri[~np.isfinite(pri)][:5]}: check the loss (NaN/inf TD errors)")
        if np.any(pri < 0):
            raise ValueError(f"negative priorities {pri[pri < 0][:5]}: pass |TD error| or a per-sample loss >= 0")
        if np.any((idx < 0) | (idx >= len(self))):
            raise IndexError(f"indices outside the {len(self)} stored transitions: pass batch.indices from sample()")
        p = pri + self.eps  # p_i = |delta_i| + eps
        self.tree.update(idx, p**self.alpha)  # the tree stores p_i^alpha
        if p.size:
            self.max_priority = max(self.max_priority, float(p.max()))

    def state_dict(self) -> dict[str, Any]:
        """:meth:`ReplayBuffer.state_dict` plus the tree leaves, the max priority and alpha (weights_only-safe)."""
        state = super().state_dict()
        state["priorities"] = torch.from_numpy(self.tree[np.arange(self.size)].copy())  # p^alpha of the filled rows
        state["max_priority"] = torch.tensor(self.max_priority, dtype=torch.float64)
        state["alpha"] = torch.tensor(self.alpha, dtype=torch.float64)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` exactly (rows, priorities, max priority)."""
        saved_alpha = float(state["alpha"])
        if saved_alpha != self.alpha:
            raise ValueError(
                f"the saved replay used alpha={saved_alpha}, this one alpha={self.alpha}: its stored p^alpha "
                "would be wrong; build the buffer with the same alpha"
            )
        priorities = torch.as_tensor(state["priorities"], dtype=torch.float64).numpy()
        if priorities.shape != (int(state["size"]),):
            raise ValueError(f"the saved replay has {priorities.size} priorities for {int(state['size'])} rows")
        super().load_state_dict(state)
        leaves = np.zeros(self.capacity)
        leaves[: self.size] = priorities
        self.tree.load_state_dict({"capacity": self.capacity, "leaves": torch.from_numpy(leaves)})
        self.max_priority = float(state["max_priority"])


def _checked_weights(weights: Any, rows: int) -> np.ndarray:
    """``importance_weights``' output as float32 ``(rows,)`` in (0, 1], or a clear error naming what is off."""
    arr = _as_numpy(weights)
    if arr.shape != (rows,):
        raise ValueError(f"importance_weights returned shape {arr.shape}; expected ({rows},), one weight per sample")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0) or np.any(arr > 1 + 1e-5):
        raise ValueError(f"importance_weights returned weights outside (0, 1] (min {np.nanmin(arr):.3g}, max "
                         f"{np.nanmax(arr):.3g}): divide (N P(i))^-beta by its maximum")
    return arr.astype(np.float32)
