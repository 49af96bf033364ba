"""N-step transitions from a vector env, as acme's ``NStepTransitionAdder``: the D4PG return.

D4PG's largest gain over DDPG is its n-step target. For the transition that starts at step t,

    R_t = sum_{k<m} gamma^k r_{t+k},        discount_t = gamma^m,
    y_t = R_t + discount_t * (1 - terminated_t) * Q'(s_{t+m}, pi'(s_{t+m}))

with m = min(n, steps until the episode ended). ``next_obs`` is s_{t+m}, the observation after step
t+m-1, and ``terminated`` says whether the episode TERMINATED at step t+m-1. A time-limit truncation has
``terminated = False``, so its target bootstraps from the true final observation. n = 1 gives exactly the
1-step transitions (``discount = gamma``).

The sum itself is the student's ``n_step_return`` (notebook 05), passed by name as every other piece of the
trainers' math: the adder hands it each emitted window of n steps (rewards and end flags, zero-padded past
the window's end) and stores the ``(R, discount, done)`` it returns. With n = 1 there is nothing to sum and
the adder needs no function (``R = r``, ``discount = gamma``): DDPG and TD3 of notebook 04 run without it.

``NStepAdder`` keeps, for each env, a window of at most n steps of the episode in progress. Each ``add``
appends one step per env and returns the transitions this step completes:

* a full window (n steps, episode still running) emits the transition of its oldest step, which leaves;
* an episode end (terminated or truncated) emits every step still in the window (m = n, n-1, ..., 1, the
  shorter transitions at the end of the episode) and clears it.

So every step of every episode yields exactly one transition. The output is a dict ready for
``ReplayBuffer.add(**out)``.

acme stores ``discount = gamma^(m-1) * prod d_i`` and its learner multiplies by gamma once more. Here
``discount`` is gamma^m itself and terminations are the separate ``terminated`` flag, the convention of
:class:`~rlkit.offpolicy.replay.ReplayBuffer`.

State is not saved in checkpoints. The windows hold at most n - 1 steps per env, and a resumed run restarts
its envs, so the episodes those steps belong to are over: a fresh adder starts new windows, and only those
few pending steps are never stored. Where the envs restart but the adder lives on (a run that resets its
training envs, at a checkpoint or to evaluate on them), call :meth:`NStepAdder.flush_as_truncated` first and
add its output to the replay: the pending steps end as truncations. Flushing is correct at any time, since a
cut window is a shorter m-step transition that bootstraps.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

__all__ = ["NStepAdder"]


def _as_numpy(x: Any) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


class NStepAdder:
    """Per-env windows of the last ``n`` steps that turn 1-step vector-env data into n-step transitions."""

    def __init__(self, n: int, gamma: float, num_envs: int,
                 n_step_return: Callable[..., Any] | str | None = None) -> None:
        if int(n) != n or n < 1:
            raise ValueError(f"n must be an integer >= 1 (the number of rewards summed), got {n}; n=1 is 1-step TD")
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must lie in (0, 1], got {gamma}: pass the discount factor, e.g. 0.99")
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs}: pass envs.num_envs")
        self.n, self.gamma, self.num_envs = int(n), float(gamma), int(num_envs)
        self.n_step_return: Callable[..., Any] | None = None
        if self.n > 1:  # the student's sum over the window (or the answer key's, where asked for)
            from rlkit.offpolicy.functions import resolve_functions

            self.n_step_return = resolve_functions("NStepAdder", n_step_return=n_step_return)["n_step_return"]
        self._gamma_pow = self.gamma ** np.arange(self.n + 1, dtype=np.float64)  # gamma^0 ... gamma^n
        self._length = np.zeros(self.num_envs, dtype=np.int64)  # steps pending in each env's window
        # windows, allocated by the first add (which fixes obs and action shapes and dtypes)
        self._obs: np.ndarray | None = None  # (num_envs, n, *obs_shape): s_t of the pending steps
        self._action: np.ndarray | None = None  # (num_envs, n, *act_shape)
        self._reward = np.zeros((self.num_envs, self.n), dtype=np.float64)
        self._next_obs: np.ndarray | None = None  # (num_envs, *obs_shape): s_{t+1} of each env's latest step

    @property
    def pending(self) -> np.ndarray:
        """Steps waiting in each env's window (shape ``(num_envs,)``, each in ``0 .. n - 1`` between adds)."""
        return self._length.copy()

    def _check(self, name: str, value: Any, row_shape: tuple[int, ...] | None = None) -> np.ndarray:
        arr = _as_numpy(value)
        if arr.ndim == 0 or arr.shape[0] != self.num_envs or (row_shape is not None and arr.shape[1:] != row_shape):
            want = f"({self.num_envs}, ...)" if row_shape is None else str((self.num_envs, *row_shape))
            raise ValueError(
                f"NStepAdder.add: {name} has shape {arr.shape}, expected {want}: one row per env of the "
                f"{self.num_envs}-env vector env, the same shapes on every step"
            )
        return arr

    def add(
        self, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any, truncated: Any
    ) -> dict[str, np.ndarray] | None:
        """Append one vector-env step; return the n-step transitions it completes (``None`` when none).

        ``next_obs`` must hold ``infos["final_obs"]`` on the steps that ended an episode (the next ``obs`` is
        then the new episode's first). A step that is both terminated and truncated counts as terminated.
        """
        obs_shape = None if self._obs is None else self._obs.shape[2:]
        act_shape = None if self._action is None else self._action.shape[2:]
        obs_arr = self._check("obs", obs, obs_shape)
        obs_shape = obs_arr.shape[1:]
        next_arr = self._check("next_obs", next_obs, obs_shape)
        act_arr = self._check("action", action, act_shape)
        rew_arr = self._check("reward", reward, ()).astype(np.float64)
        term_arr = self._check("terminated", terminated, ()).astype(bool)
        trunc_arr = self._check("truncated", truncated, ()).astype(bool)
        if not np.isfinite(rew_arr).all():
            env = int(np.flatnonzero(~np.isfinite(rew_arr))[0])
            raise ValueError(
                f"a non-finite reward from the env ({rew_arr[env]}) in env {env}: check the env / reward function"
            )
        if self._obs is None:
            obs_dtype = np.result_type(obs_arr.dtype, next_arr.dtype)  # one dtype for s_t and s_{t+m}
            self._obs = np.zeros((self.num_envs, self.n, *obs_shape), dtype=obs_dtype)
            self._action = np.zeros((self.num_envs, self.n, *act_arr.shape[1:]), dtype=act_arr.dtype)
            self._next_obs = np.zeros((self.num_envs, *obs_shape), dtype=obs_dtype)
        assert self._action is not None and self._next_obs is not None

        envs, t = np.arange(self.num_envs), self._length  # the new step goes to slot t of each window
        self._obs[envs, t] = obs_arr
        self._action[envs, t] = act_arr
        self._reward[envs, t] = rew_arr
        self._next_obs[:] = next_arr
        length = self._length + 1

        ended = term_arr | trunc_arr
        full = ~ended & (length == self.n)
        # transitions emitted per env: all pending starts at an episode end, the oldest one of a full window
        counts = np.where(ended, length, full.astype(np.int64))
        out = self._emit(length, counts, terminated=term_arr, ended=ended)

        self._length = np.where(ended, 0, np.where(full, self.n - 1, length))  # cleared / oldest step left
        if full.any():  # slide the full windows by one step
            self._obs[full, :-1] = self._obs[full, 1:]
            self._action[full, :-1] = self._action[full, 1:]
            self._reward[full, :-1] = self._reward[full, 1:]
        return out

    def flush_as_truncated(self) -> dict[str, np.ndarray] | None:
        """Emit every pending window as if its episode had been truncated now, and clear them all.

        Use it before the envs restart outside the episode flow (a reset at a checkpoint, or to evaluate on
        the training envs): each pending step becomes an m-step transition, m < n, that bootstraps from the
        last observation seen (``terminated = False``). A resumed run has no windows to flush.
        """
        if self._obs is None or not self._length.any():
            return None
        out = self._emit(self._length, self._length.copy(), terminated=np.zeros(self.num_envs, dtype=bool),
                         ended=np.ones(self.num_envs, dtype=bool))
        self._length = np.zeros(self.num_envs, dtype=np.int64)
        return out

    def _emit(self, length: np.ndarray, counts: np.ndarray, terminated: np.ndarray,
              ended: np.ndarray) -> dict[str, np.ndarray] | None:
        """The transitions starting at slots ``0 .. counts[e] - 1`` of each env ``e``'s window of ``length[e]``.

        Every emitted window ends at the latest step of its env, so that step gives next_obs and terminated.
        """
        total = int(counts.sum())
        if total == 0:
            return None
        assert self._obs is not None and self._action is not None and self._next_obs is not None
        env = np.repeat(np.arange(self.num_envs), counts)  # env of each transition
        start = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)  # its slot t: 0, 1, ...
        m = length[env] - start  # m = min(n, steps until the episode ended): rewards summed
        out = {
            "obs": self._obs[env, start],  # s_t
            "action": self._action[env, start],  # a_t
            "next_obs": self._next_obs[env].copy(),  # s_{t+m}: the observation after step t+m-1
        }
        if self.n_step_return is None:  # n = 1: the transition is the step itself
            out["reward"] = self._reward[env, start].astype(np.float32)
            out["terminated"] = terminated[env].copy()
            out["discount"] = np.full(total, self.gamma, dtype=np.float32)
            return out
        out.update(self._summed(env, start, m, ended=ended[env], terminated=terminated[env]))
        return out

    def _summed(self, env: np.ndarray, start: np.ndarray, m: np.ndarray, ended: np.ndarray,
                terminated: np.ndarray) -> dict[str, np.ndarray]:
        """``reward``, ``terminated``, ``discount`` of the windows, from the student's ``n_step_return``.

        Each window is n steps wide: its m steps, the last flagged terminated or truncated where the episode
        ended there, then zeros (the next episode's steps are not the window's business).
        """
        slot = np.arange(self.n)
        window_steps = slot[None, :] < m[:, None]  # the steps of the window's own episode; zeros after them
        rewards = np.where(window_steps, self._reward[env[:, None], np.minimum(start[:, None] + slot, self.n - 1)], 0.0)
        last = slot == (m - 1)[:, None]  # the window's last step
        term = last & (ended & terminated)[:, None]  # the episode ended at the window's last step: how
        trunc = last & (ended & ~terminated)[:, None]
        got = self.n_step_return(torch.as_tensor(rewards, dtype=torch.float32), torch.as_tensor(term),
                                 torch.as_tensor(trunc), self.gamma)
        R, discount, done = _checked_return(got, len(env))
        return {"reward": R, "terminated": done, "discount": discount}

    def __repr__(self) -> str:
        return f"NStepAdder(n={self.n}, gamma={self.gamma}, num_envs={self.num_envs}, pending={self._length.tolist()})"


def _checked_return(got: Any, rows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n_step_return``'s ``(R, discount, done)`` as float32, float32, bool arrays of ``(rows,)``, or a clear error."""
    if not isinstance(got, tuple | list) or len(got) != 3:
        raise TypeError(f"n_step_return must return a tuple (R, discount, done), got {type(got).__name__}")
    out = []
    for name, value in zip(("R", "discount", "done"), got):
        arr = _as_numpy(value)
        if arr.shape != (rows,):
            raise ValueError(f"n_step_return returned {name} of shape {arr.shape}; expected ({rows},), one value "
                             "per window (sum over the window's steps, axis 1)")
        if name != "done" and not np.all(np.isfinite(arr)):
            raise ValueError(f"n_step_return returned a non-finite {name}")
        out.append(arr.astype(bool) if name == "done" else arr.astype(np.float32))
    return out[0], out[1], out[2]
