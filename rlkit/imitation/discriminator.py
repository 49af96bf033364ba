"""The discriminator of GAIL and AMP, and the trainer-side bookkeeping around the math students write.

One network serves both: an MLP from a feature vector to one output, the logit l = log D - log(1 - D) of
D = P(expert) (BCE objectives) or a least-squares score d with targets +1 / -1 (LSGAN objectives). What it
sees is decided by the feature function, the same for expert and policy data:

    GAIL       gail_features(obs) or gail_features(obs, actions)     (s) or (s, a)
    AMP        amp_features(obs, next_obs)                            (s, s'), at the same control dt

:class:`DiscriminatorTrainer` holds what is not an exercise: the optimizer (Adam, optional weight decay and
logit regularization on the last layer), a frozen normalizer applied to expert and policy features alike,
equal-sized expert and policy batches at every step, a replay of past policy features mixed into the
negatives (AMP's Algorithm 1), expert/policy interpolates for GAIL's gradient penalty, and clear errors for
features of the wrong size or with NaN. The loss, the penalty and the reward are the student's functions,
taken by name (:mod:`rlkit.imitation.functions`); each objective names the three it calls:

    objective     loss                               penalty (gp_weight > 0)                       reward
    "gail"        discriminator_loss (BCE, expert 1) gp_weight * gradient_penalty(interpolates)    gail_reward(l, kind)
    "gail-lsgan"  lsgan_loss (+1 / -1)               gp_weight * gradient_penalty(interpolates)    lsgan_reward(d)
    "amp"         amp_discriminator_loss (+1 / -1)   amp_gradient_penalty(reference, gp_weight)    amp_style_reward(d)
    "amp-bce"     discriminator_loss (BCE)           amp_gradient_penalty(reference, gp_weight)    gail_reward(l, kind)

"amp-bce" is what ASE, IsaacGymEnvs and MimicKit actually train (BCE, reward -log(1 - D)), not the paper's LSGAN.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from rlkit.imitation.functions import (
    GRADIENT_PENALTY_FIX,
    OBJECTIVES,
    checked_loss,
    checked_reward,
    resolve_functions,
)
from rlkit.nets import _activation_name, mlp
from rlkit.normalizer import RunningMeanStd
from rlkit.run import torch_settings
from rlkit.seeding import generator_state, set_generator_state

__all__ = [
    "Discriminator",
    "DiscriminatorTrainer",
    "FeatureReplay",
    "amp_features",
    "gail_features",
    "interpolates",
]

Array = np.ndarray | torch.Tensor


def _cat(parts: Sequence[Array]) -> Array:
    if any(isinstance(p, torch.Tensor) for p in parts):
        tensors = [torch.as_tensor(p, dtype=torch.float32) for p in parts]
        return torch.cat([t.reshape(len(t), -1) for t in tensors], dim=-1)
    arrays = [np.asarray(p, dtype=np.float32) for p in parts]
    return np.concatenate([a.reshape(len(a), -1) for a in arrays], axis=-1)


def gail_features(obs: Array, actions: Array | None = None) -> Array:
    """GAIL's discriminator input: the observations ``(B, obs_dim)``, or ``[obs, actions]`` ``(B, obs_dim +
    act_dim)`` (numpy in, numpy out; torch in, torch out). Discrete actions should be one-hot first."""
    return _cat([obs] if actions is None else [obs, actions])


def amp_features(obs: Array, next_obs: Array) -> Array:
    """AMP's discriminator input: the transition ``[s, s']``, ``(B, 2 * feature_dim)``, built by this one
    function for reference and policy data alike (both at the same control dt)."""
    return _cat([obs, next_obs])


def interpolates(expert: torch.Tensor, policy: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """Random points on the segments between paired expert and policy features, ``a x_E + (1 - a) x_pi`` with
    one ``a ~ U(0, 1)`` per row (WGAN-GP, DAC): where GAIL's gradient penalty is taken. Detached."""
    if expert.shape != policy.shape:
        raise ValueError(f"interpolates: expert {tuple(expert.shape)} and policy {tuple(policy.shape)} batches must "
                         "have the same shape (equal-sized batches of the same features)")
    alpha = torch.rand(expert.shape[0], 1, generator=generator, dtype=expert.dtype)
    return (alpha * expert + (1.0 - alpha) * policy).detach()


class Discriminator(nn.Module):
    """MLP from ``in_dim`` features to one output per sample, ``(B,)``: a logit (BCE) or an LSGAN score.

    ``spec`` records the constructor arguments (as the nets of :mod:`rlkit.nets`), so
    ``Discriminator.from_spec(spec)`` plus ``load_state_dict`` rebuilds a trained one.
    """

    def __init__(self, in_dim: int, hidden: Sequence[int] = (256, 256), activation: str | type[nn.Module] = "ReLU"):
        super().__init__()
        if isinstance(in_dim, bool) or int(in_dim) != in_dim or in_dim < 1:
            raise ValueError(f"Discriminator: in_dim must be a whole number >= 1 (the feature size), got {in_dim!r}")
        act_name = _activation_name(activation)
        self.spec: dict[str, Any] = {
            "class": "Discriminator",
            "in_dim": int(in_dim),
            "hidden": [int(h) for h in hidden],
            "activation": act_name,
        }
        self.net = mlp([int(in_dim), *hidden, 1], act_name)

    @property
    def in_dim(self) -> int:
        return int(self.spec["in_dim"])

    @property
    def last_layer(self) -> nn.Linear:
        """The output layer (AMP's logit regularization penalizes its weights)."""
        return [m for m in self.net if isinstance(m, nn.Linear)][-1]

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """One output per row of ``features`` ``(B, in_dim)``, shape ``(B,)``."""
        return self.net(features).squeeze(-1)

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any]) -> Discriminator:
        kwargs = dict(spec)
        if kwargs.pop("class", None) != "Discriminator":
            raise ValueError(f"not a Discriminator spec: {dict(spec)}")
        return cls(**kwargs)


class FeatureReplay:
    """A ring buffer of the last ``capacity`` policy feature rows (float32), sampled uniformly with
    replacement: AMP's replay of past policy transitions for the discriminator's negatives."""

    def __init__(self, capacity: int, dim: int) -> None:
        if int(capacity) < 1:
            raise ValueError(f"FeatureReplay: capacity must be at least 1, got {capacity}")
        self.capacity, self.dim = int(capacity), int(dim)
        self.data = np.zeros((self.capacity, self.dim), dtype=np.float32)
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, features: np.ndarray) -> None:
        """Append rows ``(n, dim)``; the oldest are overwritten once full."""
        rows = np.asarray(features, dtype=np.float32).reshape(-1, self.dim)[-self.capacity:]
        idx = (self.pos + np.arange(len(rows))) % self.capacity
        self.data[idx] = rows
        self.pos = int((self.pos + len(rows)) % self.capacity)
        self.size = min(self.size + len(rows), self.capacity)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        if self.size == 0:
            raise RuntimeError("FeatureReplay.sample: the replay is empty; add policy features first")
        return self.data[rng.integers(0, self.size, size=int(n))]

    def state_dict(self) -> dict[str, Any]:
        return {"capacity": self.capacity, "pos": self.pos, "size": self.size,
                "data": torch.from_numpy(self.data[: self.size].copy())}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if int(state["capacity"]) != self.capacity:
            raise ValueError(f"the saved replay has capacity {int(state['capacity'])}, this one {self.capacity}")
        data = torch.as_tensor(state["data"]).numpy()
        self.size, self.pos = int(state["size"]), int(state["pos"])
        self.data[: self.size] = data


class DiscriminatorTrainer:
    """Trains a :class:`Discriminator` against demonstrations with the student's loss, penalty and reward.

    objective: ``"gail"``, ``"gail-lsgan"``, ``"amp"`` or ``"amp-bce"`` (module docstring): which of the
        functions below it calls. Each is taken by name: your function, ``"reference"`` for the answer key's
        where installed, or left out with ``RLKIT_REFERENCE_ANSWERS=1`` (:mod:`rlkit.resolve`); only the three
        the objective needs are asked for (the penalty not at all with ``gp_weight=0``).
    reward_kind: the sign convention of ``gail_reward`` (``"survival"``, ``"termination"``, ``"airl"``).
    gp_weight: GAIL: lambda of ``lambda * gradient_penalty(D, interpolates, target_norm=gp_target_norm)``
        (DAC: 10, target norm 1); AMP: the paper's w_gp, passed to ``amp_gradient_penalty`` (10).
    lr, weight_decay: Adam's (AMP: 1e-5 and 1e-4 in the paper and ASE). logit_reg: times the squared
        weights of the last layer, added to the loss (ASE 0.01, IsaacGymEnvs 0.05).
    batch_size: the expert batch and the policy batch of every step both have this many rows.
    normalizer: a ``RunningMeanStd`` over the features, applied to expert and policy features alike and
        never updated by :meth:`update` (frozen; :meth:`fit_normalizer` updates it when you say so).
    replay_capacity, replay_fraction: with a capacity, every policy batch given to :meth:`update` is kept,
        and ``replay_fraction`` of each step's policy rows come from the replay of past ones.
    seed: of the batch draws and the interpolation weights. torch_threads: torch threads during
        :meth:`update` (small MLPs run fastest on one; None leaves the setting alone).
    """

    def __init__(
        self,
        discriminator: Discriminator,
        objective: str = "gail",
        *,
        discriminator_loss: Callable[..., Any] | str | None = None,
        lsgan_loss: Callable[..., Any] | str | None = None,
        gradient_penalty: Callable[..., Any] | str | None = None,
        gail_reward: Callable[..., Any] | str | None = None,
        lsgan_reward: Callable[..., Any] | str | None = None,
        amp_discriminator_loss: Callable[..., Any] | str | None = None,
        amp_gradient_penalty: Callable[..., Any] | str | None = None,
        amp_style_reward: Callable[..., Any] | str | None = None,
        reward_kind: str = "survival",
        gp_weight: float = 10.0,
        gp_target_norm: float = 1.0,
        lr: float = 3e-4,
        weight_decay: float = 0.0,
        logit_reg: float = 0.0,
        batch_size: int = 256,
        normalizer: RunningMeanStd | None = None,
        replay_capacity: int = 0,
        replay_fraction: float = 0.5,
        seed: int = 0,
        torch_threads: int | None = 1,
    ) -> None:
        if objective not in OBJECTIVES:
            raise ValueError(f"DiscriminatorTrainer: objective must be one of {sorted(OBJECTIVES)}, got {objective!r}")
        if not isinstance(discriminator, nn.Module) or not isinstance(getattr(discriminator, "spec", None), dict):
            raise TypeError("DiscriminatorTrainer needs an rlkit.imitation.Discriminator (a module with a spec)")
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be at least 1, got {batch_size}")
        if not 0.0 <= replay_fraction <= 1.0:
            raise ValueError(f"replay_fraction must lie in [0, 1], got {replay_fraction}")
        if gp_weight < 0 or logit_reg < 0 or weight_decay < 0:
            raise ValueError("gp_weight, logit_reg and weight_decay must be >= 0")
        given = {"discriminator_loss": discriminator_loss, "lsgan_loss": lsgan_loss,
                 "gradient_penalty": gradient_penalty, "gail_reward": gail_reward, "lsgan_reward": lsgan_reward,
                 "amp_discriminator_loss": amp_discriminator_loss, "amp_gradient_penalty": amp_gradient_penalty,
                 "amp_style_reward": amp_style_reward}
        loss_name, penalty_name, reward_name = OBJECTIVES[objective]
        needed = [loss_name, reward_name] + ([penalty_name] if gp_weight > 0 else [])
        fns = resolve_functions(f"DiscriminatorTrainer({objective!r})", **{n: given[n] for n in needed})
        self.objective = objective
        self.names = {"loss": loss_name, "penalty": penalty_name if gp_weight > 0 else None, "reward": reward_name}
        self._loss, self._reward = fns[loss_name], fns[reward_name]
        self._penalty = fns.get(penalty_name)
        self.reward_kind = reward_kind
        self.discriminator = discriminator
        self.in_dim = int(discriminator.spec["in_dim"])
        self.gp_weight, self.gp_target_norm = float(gp_weight), float(gp_target_norm)
        self.logit_reg = float(logit_reg)
        self.batch_size = int(batch_size)
        self.normalizer = normalizer
        if normalizer is not None and tuple(normalizer.shape) != (self.in_dim,):
            raise ValueError(f"the normalizer has shape {normalizer.shape}; the discriminator takes ({self.in_dim},)")
        self.replay = FeatureReplay(replay_capacity, self.in_dim) if replay_capacity else None
        self.replay_fraction = float(replay_fraction)
        self.optimizer = torch.optim.Adam(discriminator.parameters(), lr=lr, weight_decay=weight_decay)
        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(int(seed))
        self.torch_threads = torch_threads
        self.updates = 0

    # -------------------------------------------------------------- features in

    def _checked(self, features: Any, name: str) -> np.ndarray:
        """``features`` as a float32 ``(n, in_dim)`` numpy array, or a ValueError naming what is wrong."""
        if isinstance(features, torch.Tensor):
            features = features.detach().cpu().numpy()
        arr = np.asarray(features, dtype=np.float32)
        if arr.ndim != 2 or arr.shape[1] != self.in_dim:
            raise ValueError(
                f"{name} features have shape {arr.shape}; the discriminator takes (n, {self.in_dim}). Build expert "
                "and policy features with the same function: gail_features(obs) (obs_dim), gail_features(obs, "
                "actions) (obs_dim + act_dim) or amp_features(obs, next_obs) (2 * obs_dim)")
        if len(arr) == 0:
            raise ValueError(f"{name} features are empty (0 rows)")
        bad = ~np.isfinite(arr)
        if bad.any():
            row = int(np.argwhere(bad)[0][0])
            raise ValueError(f"{name} features hold NaN or inf (first at row {row} of {len(arr)}): check the env's "
                             "observations and the actions before they reach the discriminator")
        return arr

    def normalize(self, features: np.ndarray) -> torch.Tensor:
        """Features as the discriminator sees them: through the frozen normalizer (when there is one)."""
        if self.normalizer is not None:
            features = self.normalizer.normalize(features)
        return torch.as_tensor(np.ascontiguousarray(features, dtype=np.float32))

    def fit_normalizer(self, *feature_sets: Any) -> RunningMeanStd:
        """Fold ``feature_sets`` into the normalizer (made here when there is none) and return it; only this
        method updates it, so expert and policy batches always see the same, frozen statistics."""
        if self.normalizer is None:
            self.normalizer = RunningMeanStd((self.in_dim,))
        for features in feature_sets:
            self.normalizer.update(self._checked(features, "normalizer"))
        return self.normalizer

    def add_policy_samples(self, features: Any) -> None:
        """Keep policy features in the replay of past negatives (a no-op without ``replay_capacity``)."""
        if self.replay is not None:
            self.replay.add(self._checked(features, "policy"))

    # -------------------------------------------------------------- training

    def _policy_batch(self, policy: np.ndarray) -> np.ndarray:
        n = self.batch_size
        n_replay = round(self.replay_fraction * n) if self.replay is not None and len(self.replay) else 0
        fresh = policy[self.rng.integers(0, len(policy), size=n - n_replay)]
        if n_replay == 0:
            return fresh
        return np.concatenate([fresh, self.replay.sample(n_replay, self.rng)])

    def _penalty_term(self, expert: torch.Tensor, policy: torch.Tensor) -> torch.Tensor:
        if self._penalty is None:
            return expert.new_zeros(())
        name = self.names["penalty"]
        if name == "amp_gradient_penalty":  # on the reference samples only, (w_gp / 2) E ||grad||^2
            return checked_loss(self._penalty(self.discriminator, expert, w_gp=self.gp_weight), name,
                                GRADIENT_PENALTY_FIX)
        points = interpolates(expert, policy, self.generator)  # GAIL: between expert and policy samples
        return self.gp_weight * checked_loss(
            self._penalty(self.discriminator, points, target_norm=self.gp_target_norm), name, GRADIENT_PENALTY_FIX)

    def update(self, expert: Any, policy: Any, n_steps: int = 1) -> dict[str, float]:
        """``n_steps`` discriminator steps on equal-sized batches drawn from the ``expert`` and ``policy``
        feature rows (raw: the trainer normalizes them), then keep ``policy`` in the replay; the mean stats.

        Stats: ``loss`` (the objective's, penalty excluded), ``penalty``, ``expert_accuracy`` (share of expert
        rows with output > 0), ``policy_accuracy`` (output < 0), ``accuracy`` (their mean), ``expert_output``
        and ``policy_output`` (mean logit or score).
        """
        expert_arr, policy_arr = self._checked(expert, "expert"), self._checked(policy, "policy")
        with torch_settings(self.torch_threads):
            totals = self._steps(expert_arr, policy_arr, int(n_steps))
        if self.replay is not None:
            self.replay.add(policy_arr)
        return totals

    def _steps(self, expert_arr: np.ndarray, policy_arr: np.ndarray, n_steps: int) -> dict[str, float]:
        totals: dict[str, float] = {}
        self.discriminator.train()
        for _ in range(n_steps):
            e = self.normalize(expert_arr[self.rng.integers(0, len(expert_arr), size=self.batch_size)])
            p = self.normalize(self._policy_batch(policy_arr))
            out_e, out_p = self.discriminator(e), self.discriminator(p)
            loss = checked_loss(self._loss(out_e, out_p), self.names["loss"])
            penalty = self._penalty_term(e, p)
            total = loss + penalty
            if self.logit_reg > 0:
                total = total + self.logit_reg * self.discriminator.last_layer.weight.square().sum()
            self.optimizer.zero_grad(set_to_none=True)
            total.backward()
            self.optimizer.step()
            self.updates += 1
            stats = {"loss": loss.item(), "penalty": float(penalty.item()), **self._accuracy(out_e, out_p)}
            for key, value in stats.items():
                totals[key] = totals.get(key, 0.0) + value / n_steps
        return totals

    @staticmethod
    def _accuracy(out_e: torch.Tensor, out_p: torch.Tensor) -> dict[str, float]:
        with torch.no_grad():
            expert_acc = float((out_e > 0).float().mean())
            policy_acc = float((out_p < 0).float().mean())
            return {"expert_accuracy": expert_acc, "policy_accuracy": policy_acc,
                    "accuracy": 0.5 * (expert_acc + policy_acc),
                    "expert_output": float(out_e.mean()), "policy_output": float(out_p.mean())}

    def metrics(self, expert: Any, policy: Any) -> dict[str, float]:
        """The accuracy stats of :meth:`update` on all of ``expert`` and ``policy`` without training."""
        e = self.normalize(self._checked(expert, "expert"))
        p = self.normalize(self._checked(policy, "policy"))
        self.discriminator.eval()
        with torch.no_grad():
            return self._accuracy(self.discriminator(e), self.discriminator(p))

    def outputs(self, features: Any) -> torch.Tensor:
        """The discriminator's outputs (logits or scores) on ``features``, ``(B,)``, without gradient."""
        x = self.normalize(self._checked(features, "policy"))
        self.discriminator.eval()
        with torch.no_grad():
            return self.discriminator(x)

    def reward(self, features: Any) -> np.ndarray:
        """The imitation reward of each row of ``features``, ``(B,)`` float32, from the student's reward
        function under ``torch.no_grad()`` (no gradient reaches the policy or the discriminator)."""
        out = self.outputs(features)
        name = self.names["reward"]
        with torch.no_grad():
            reward = self._reward(out, self.reward_kind) if name == "gail_reward" else self._reward(out)
        return checked_reward(reward, len(out), name).numpy()

    # -------------------------------------------------------------- checkpoints

    def state_dict(self) -> dict[str, Any]:
        """The discriminator, the optimizer, the normalizer, the replay and the batch/interpolation draws' RNG
        states (``torch.load(weights_only=True)``-safe): a resumed run draws the same batches."""
        return {"discriminator": self.discriminator.state_dict(), "optimizer": self.optimizer.state_dict(),
                "normalizer": None if self.normalizer is None else self.normalizer.state_dict(),
                "replay": None if self.replay is None else self.replay.state_dict(), "updates": self.updates,
                "rng": generator_state(self.rng), "generator": self.generator.get_state()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.discriminator.load_state_dict(state["discriminator"])
        self.optimizer.load_state_dict(state["optimizer"])
        if state.get("normalizer") is not None:
            if self.normalizer is None:
                self.normalizer = RunningMeanStd((self.in_dim,))
            self.normalizer.load_state_dict(state["normalizer"])
        if state.get("replay") is not None and self.replay is not None:
            self.replay.load_state_dict(state["replay"])
        self.updates = int(state.get("updates", 0))
        if state.get("rng") is not None:
            set_generator_state(self.rng, state["rng"])
        if state.get("generator") is not None:
            self.generator.set_state(state["generator"])
