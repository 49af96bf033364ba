"""Policy and value networks for the course's algorithms (REINFORCE, PPO, DDPG/TD3/SAC-style critics).

Every module records its constructor arguments in ``self.spec`` (a JSON-able dict with a ``"class"`` key), so
``build_from_spec(spec)`` plus ``load_state_dict`` rebuilds a trained net without running student code.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
from torch import nn
from torch.distributions import Categorical, Independent, Normal

__all__ = [
    "ACTIVATIONS",
    "CategoricalActor",
    "Critic",
    "DeterministicActor",
    "GaussianActor",
    "QCritic",
    "build_from_spec",
    "layer_init",
    "mlp",
]

# Activations a spec may name: a fixed table, not getattr(torch.nn, name), so specs build nothing else.
ACTIVATIONS: dict[str, type[nn.Module]] = {
    cls.__name__: cls
    for cls in (
        nn.Tanh,
        nn.ReLU,
        nn.ELU,
        nn.LeakyReLU,
        nn.GELU,
        nn.SiLU,
        nn.Mish,
        nn.Sigmoid,
        nn.Softplus,
        nn.Identity,
    )
}


def _activation_name(activation: str | type[nn.Module]) -> str:
    name = activation if isinstance(activation, str) else activation.__name__
    if name not in ACTIVATIONS:
        raise ValueError(f"unsupported activation {name!r}; choose one of {sorted(ACTIVATIONS)}")
    return name


def mlp(
    sizes: Sequence[int],
    activation: str | type[nn.Module] = nn.Tanh,
    output_activation: str | type[nn.Module] = nn.Identity,
    inplace: bool = False,
) -> nn.Sequential:
    """Stack ``Linear`` layers ``sizes[0] -> ... -> sizes[-1]`` with ``activation`` between them.

    ``inplace``: a hidden ReLU overwrites the output of the Linear before it (nothing else holds that tensor,
    and ReLU's backward needs only its result), saving an allocation and a pass over memory per layer; the
    DDPG/TD3 nets use it (measured with ``rlkit bench ddpg-vs-sb3``). Other activations are left as they are.
    """
    if len(sizes) < 2:
        raise ValueError(f"mlp needs at least an input and an output size, got sizes={list(sizes)}")
    hidden_act = ACTIVATIONS[_activation_name(activation)]
    out_act = ACTIVATIONS[_activation_name(output_activation)]
    layers: list[nn.Module] = []
    for j in range(len(sizes) - 1):
        hidden = j < len(sizes) - 2
        act = hidden_act if hidden else out_act
        layers += [nn.Linear(int(sizes[j]), int(sizes[j + 1])),
                   act(inplace=True) if inplace and hidden and act is nn.ReLU else act()]
    return nn.Sequential(*layers)


def layer_init(layer: nn.Linear, std: float = math.sqrt(2), bias: float = 0.0) -> nn.Linear:
    """Orthogonal weight init with gain ``std`` and constant bias (a PPO implementation detail)."""
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, bias)
    return layer


def _init_mlp(net: nn.Sequential, output_std: float) -> nn.Sequential:
    """Orthogonal-init each Linear in ``net``: gain sqrt(2) for hidden layers, ``output_std`` for the last."""
    linears = [m for m in net if isinstance(m, nn.Linear)]
    for layer in linears[:-1]:
        layer_init(layer)
    layer_init(linears[-1], std=output_std)
    return net


HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)  # log of the Gaussian's normalizer, per dimension


class CategoricalActor(nn.Module):
    """Stochastic policy over ``n_actions`` discrete actions: pi(.|s) = Categorical(softmax(logits(s)))."""

    def __init__(
        self,
        obs_dim: int,
        n_actions: int,
        hidden: Sequence[int] = (64, 64),
        activation: str | type[nn.Module] = nn.Tanh,
    ) -> None:
        super().__init__()
        act_name = _activation_name(activation)
        self.spec: dict[str, Any] = {
            "class": "CategoricalActor",
            "obs_dim": int(obs_dim),
            "n_actions": int(n_actions),
            "hidden": [int(h) for h in hidden],
            "activation": act_name,
        }
        self.logits_net = _init_mlp(mlp([obs_dim, *hidden, n_actions], act_name), output_std=0.01)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Unnormalized action logits, shape ``(batch, n_actions)``."""
        return self.logits_net(obs)

    def distribution(self, obs: torch.Tensor) -> Categorical:
        """The action distribution pi(.|s)."""
        return Categorical(logits=self.logits_net(obs))

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """log pi(a|s) for a batch of integer actions, shape ``(batch,)``."""
        return self.distribution(obs).log_prob(act.long())

    def log_prob_and_entropy(self, obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(log pi(a|s), H[pi(.|s)])`` per sample in one pass, without building a distribution object."""
        log_p = self.logits_net(obs).log_softmax(-1)  # log pi(.|s)
        entropy = -(log_p.exp() * log_p).sum(-1)  # H = -sum_a pi(a|s) log pi(a|s)
        return log_p.gather(-1, act.long().unsqueeze(-1)).squeeze(-1), entropy

    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """Sample a ~ pi(.|s), or take argmax of the logits when ``deterministic`` (used for evaluation)."""
        if deterministic:
            return self.logits_net(obs).argmax(dim=-1)
        return self.distribution(obs).sample()


class GaussianActor(nn.Module):
    """Diagonal Gaussian policy N(mu(s), diag(exp(log_std))^2) with a state-independent learned log_std."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (64, 64),
        log_std_init: float = -0.5,
        activation: str | type[nn.Module] = nn.Tanh,
    ) -> None:
        super().__init__()
        act_name = _activation_name(activation)
        self.spec: dict[str, Any] = {
            "class": "GaussianActor",
            "obs_dim": int(obs_dim),
            "act_dim": int(act_dim),
            "hidden": [int(h) for h in hidden],
            "log_std_init": float(log_std_init),
            "activation": act_name,
        }
        self.mu_net = _init_mlp(mlp([obs_dim, *hidden, act_dim], act_name), output_std=0.01)
        self.log_std = nn.Parameter(torch.full((int(act_dim),), float(log_std_init)))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The mean action mu(s), shape ``(batch, act_dim)``."""
        return self.mu_net(obs)

    def distribution(self, obs: torch.Tensor) -> Independent:
        """pi(.|s) as ``Independent(Normal(mu, std), 1)``: ``log_prob``/``entropy`` sum over action dims."""
        return Independent(Normal(self.mu_net(obs), self.log_std.exp()), 1)

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """log pi(a|s) summed over action dimensions, shape ``(batch,)``."""
        return self.distribution(obs).log_prob(act)

    def log_prob_and_entropy(self, obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(log pi(a|s), H[pi(.|s)])`` per sample in closed form (faster than ``distribution`` in a PPO update)."""
        z = (act - self.mu_net(obs)) * torch.exp(-self.log_std)  # (a - mu) / sigma
        log_prob = -0.5 * z.square().sum(-1) - (self.log_std.sum() + z.shape[-1] * HALF_LOG_2PI)
        entropy = (0.5 + HALF_LOG_2PI + self.log_std).sum().expand(z.shape[0])  # H = sum_i 1/2 log(2 pi e sigma_i^2)
        return log_prob, entropy

    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """Sample a ~ pi(.|s), or return the mean mu(s) when ``deterministic``; actions are not clipped."""
        if deterministic:
            return self.mu_net(obs)
        return self.distribution(obs).sample()


class Critic(nn.Module):
    """State-value function V(s) returning shape ``(batch,)``."""

    def __init__(
        self,
        obs_dim: int,
        hidden: Sequence[int] = (64, 64),
        activation: str | type[nn.Module] = nn.Tanh,
    ) -> None:
        super().__init__()
        act_name = _activation_name(activation)
        self.spec: dict[str, Any] = {
            "class": "Critic",
            "obs_dim": int(obs_dim),
            "hidden": [int(h) for h in hidden],
            "activation": act_name,
        }
        self.v_net = _init_mlp(mlp([obs_dim, *hidden, 1], act_name), output_std=1.0)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """V(s) for a batch of observations, shape ``(batch,)``."""
        return self.v_net(obs).squeeze(-1)


class QCritic(nn.Module):
    """Action-value function Q(s, a) on the concatenation [s, a], returning shape ``(batch,)``."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (256, 256),
        activation: str | type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__()
        act_name = _activation_name(activation)
        self.spec: dict[str, Any] = {
            "class": "QCritic",
            "obs_dim": int(obs_dim),
            "act_dim": int(act_dim),
            "hidden": [int(h) for h in hidden],
            "activation": act_name,
        }
        self.q_net = mlp([obs_dim + act_dim, *hidden, 1], act_name, inplace=True)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """Q(s, a) for a batch, shape ``(batch,)``."""
        return self.q_net(torch.cat([obs, act], dim=-1)).squeeze(-1)


class DeterministicActor(nn.Module):
    """Deterministic policy mu(s) = act_limit * tanh(net(s)) for DDPG/TD3; ``act`` adds exploration noise."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (256, 256),
        act_limit: float | Sequence[float] = 1.0,
        activation: str | type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__()
        act_name = _activation_name(activation)
        limit_t = torch.as_tensor(act_limit, dtype=torch.float64)
        limit: float | list[float] = (
            float(limit_t) if limit_t.ndim == 0 else [float(v) for v in limit_t.tolist()]
        )
        self.spec: dict[str, Any] = {
            "class": "DeterministicActor",
            "obs_dim": int(obs_dim),
            "act_dim": int(act_dim),
            "hidden": [int(h) for h in hidden],
            "act_limit": limit,
            "activation": act_name,
        }
        self.mu_net = mlp([obs_dim, *hidden, act_dim], act_name, output_activation=nn.Tanh, inplace=True)
        # Not persistent: the limit comes from the spec, so state_dicts stay interchangeable across limits.
        self.register_buffer("act_limit", torch.as_tensor(limit, dtype=torch.float32), persistent=False)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """mu(s), each component in ``[-act_limit, act_limit]``, shape ``(batch, act_dim)``."""
        return self.act_limit * self.mu_net(obs)

    def act(self, obs: torch.Tensor, deterministic: bool = False, noise_scale: float = 0.1) -> torch.Tensor:
        """mu(s), plus N(0, noise_scale^2) exploration noise clipped to the limits unless deterministic."""
        action = self.forward(obs)
        if deterministic or noise_scale == 0.0:
            return action
        noisy = action + noise_scale * torch.randn_like(action)
        return torch.max(torch.min(noisy, self.act_limit), -self.act_limit)


_REGISTRY: dict[str, type[nn.Module]] = {
    cls.__name__: cls for cls in (CategoricalActor, GaussianActor, Critic, QCritic, DeterministicActor)
}


def build_from_spec(spec: dict[str, Any]) -> nn.Module:
    """Construct the rlkit network described by ``spec`` (a module's ``.spec``); load weights afterwards."""
    kwargs = dict(spec)
    name = kwargs.pop("class", None)
    if name not in _REGISTRY:
        raise ValueError(f"spec class {name!r} is not an rlkit network; expected one of {sorted(_REGISTRY)}")
    return _REGISTRY[name](**kwargs)
