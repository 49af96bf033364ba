"""Behaviour cloning: supervised learning of a policy from demonstrations, with the student's ``bc_loss``.

    for step in range(n_steps):
        (s, a) = a minibatch of demonstration transitions
        minimize bc_loss(actor, s, a)     # -E[log pi(a|s)] (stochastic actor)  or  E[||mu(s) - a||^2] (deterministic)

The baseline GAIL is measured against (and a warm start for it). The returned actor is an ordinary rlkit
actor: ``evaluate(torch_policy(actor), env_id, obs_normalizer=...)`` scores it.

    python -m rlkit.imitation.bc HalfCheetah-v5 --episodes 10 --seeds 0 1 2   # data/imitation/bc_HalfCheetah-v5.csv

fits BC on the first k episodes of the task's GAIL dataset (the preset's ``dataset_id``) over seeds and writes
the deterministic eval returns, the baseline the GAIL curves of ``rlkit curves gail ENV`` are read beside.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from rlkit.imitation.demos import Demos
from rlkit.imitation.functions import checked_loss, resolve_functions
from rlkit.nets import CategoricalActor, DeterministicActor, GaussianActor
from rlkit.normalizer import RunningMeanStd
from rlkit.run import torch_settings

__all__ = ["baseline_name", "bc_baseline", "behaviour_cloning", "demo_normalizer", "make_actor"]

ACTORS = ("gaussian", "deterministic", "categorical")


def make_actor(
    kind: str, observation_space: gym.Space, action_space: gym.Space, hidden: Sequence[int] = (64, 64),
    activation: str = "Tanh",
) -> nn.Module:
    """A fresh rlkit actor for the spaces: ``"gaussian"`` (:class:`~rlkit.nets.GaussianActor`),
    ``"deterministic"`` (:class:`~rlkit.nets.DeterministicActor`, limit = the Box's symmetric bound) or
    ``"categorical"`` (Discrete actions)."""
    obs_dim = int(np.prod(observation_space.shape))
    if kind == "categorical" or isinstance(action_space, gym.spaces.Discrete):
        if not isinstance(action_space, gym.spaces.Discrete):
            raise ValueError(f"a categorical actor needs Discrete actions, got {action_space}")
        return CategoricalActor(obs_dim, int(action_space.n), hidden, activation)
    if not isinstance(action_space, gym.spaces.Box):
        raise ValueError(f"behaviour cloning handles Box or Discrete actions, got {action_space}")
    act_dim = int(np.prod(action_space.shape))
    if kind == "gaussian":
        return GaussianActor(obs_dim, act_dim, hidden, activation=activation)
    if kind == "deterministic":
        low, high = np.asarray(action_space.low, np.float64), np.asarray(action_space.high, np.float64)
        if not (np.all(np.isfinite(high)) and np.allclose(low, -high)):
            raise ValueError(f"a DeterministicActor needs finite bounds symmetric about 0 (act_limit * tanh), got "
                             f"[{low}, {high}]; use a GaussianActor, or rescale the actions")
        limit = float(high[0]) if np.allclose(high, high[0]) else [float(h) for h in high]
        return DeterministicActor(obs_dim, act_dim, hidden, act_limit=limit, activation=activation)
    raise ValueError(f"actor must be an rlkit actor module or one of {ACTORS}, got {kind!r}")


def behaviour_cloning(
    demos: Demos,
    actor: nn.Module | str = "gaussian",
    *,
    bc_loss: Callable[..., Any] | str | None = None,
    n_steps: int = 2_000,
    batch_size: int = 256,
    lr: float = 1e-3,
    hidden: Sequence[int] = (64, 64),
    activation: str = "Tanh",
    obs_normalizer: RunningMeanStd | None = None,
    seed: int = 0,
    history: list[float] | None = None,
    torch_threads: int | None = 1,
) -> nn.Module:
    """Fit ``actor`` to the demonstrations' (obs, action) pairs with ``bc_loss(actor, obs, actions)`` (yours;
    ``"reference"`` for the answer key's where installed) and return it.

    actor: an rlkit actor (trained in place) or the kind of a fresh one (:func:`make_actor`, with ``hidden``
        and ``activation``; its initial weights come from ``seed``, without touching torch's global RNG).
    obs_normalizer: applied (never updated) to the observations; evaluate with the same one.
    history: a list that receives the loss of every step.
    torch_threads: torch threads while fitting (small MLPs run fastest on one; None leaves it alone).
    """
    fns = resolve_functions("behaviour_cloning", bc_loss=bc_loss)
    loss_fn = fns["bc_loss"]
    if not isinstance(demos, Demos):
        raise TypeError(f"behaviour_cloning takes the Demos of load_demos, got {type(demos).__name__}")
    if len(demos) == 0:
        raise ValueError("behaviour_cloning: the demonstrations are empty")
    with torch.random.fork_rng(devices=[]), torch_settings(torch_threads):
        torch.manual_seed(int(seed))
        if isinstance(actor, str):
            actor = make_actor(actor, demos.observation_space, demos.action_space, hidden, activation)
        elif not isinstance(actor, nn.Module):
            raise TypeError(f"actor must be an rlkit actor module or one of {ACTORS}, got {type(actor).__name__}")
        obs = demos.obs if obs_normalizer is None else obs_normalizer.normalize(demos.obs)
        obs_t = torch.as_tensor(np.ascontiguousarray(obs, dtype=np.float32))
        discrete = demos.actions.ndim == 1 and np.issubdtype(demos.actions.dtype, np.integer)
        act_t = torch.as_tensor(demos.actions) if discrete else torch.as_tensor(demos.actions, dtype=torch.float32)
        rng = np.random.default_rng(seed)
        optimizer = torch.optim.Adam(actor.parameters(), lr=lr)
        actor.train()
        for _ in range(int(n_steps)):
            idx = torch.as_tensor(rng.integers(0, len(obs_t), size=int(batch_size)))
            loss = checked_loss(loss_fn(actor, obs_t[idx], act_t[idx]), "bc_loss")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            if history is not None:
                history.append(loss.item())
    actor.eval()
    return actor


def demo_normalizer(demos: Demos) -> RunningMeanStd:
    """An observation normalizer fitted on the demonstrations' observations (frozen for BC and its evaluation)."""
    rms = RunningMeanStd(demos.obs.shape[1:])
    rms.update(demos.obs.astype(np.float64))
    return rms


def bc_baseline(dataset_id: str, env_id: str, expert_episodes: int, seeds: Sequence[int], *, n_steps: int = 10_000,
                actor: str = "gaussian", hidden: Sequence[int] = (64, 64), bc_loss: Callable[..., Any] | str | None
                = None, eval_episodes: int = 10) -> list[dict[str, float]]:
    """BC on the first ``expert_episodes`` of ``dataset_id``, one fit per seed, each scored by the course's
    deterministic evaluation on ``env_id`` (the observations normalized by the demonstrations' statistics);
    one row per seed (seed, expert_episodes, n_steps, eval_return, eval_std, eval_length, fit_s)."""
    from rlkit.evaluation import evaluate, torch_policy
    from rlkit.imitation.demos import load_demos

    demos = load_demos(dataset_id, env_id, expert_episodes)
    rms = demo_normalizer(demos)
    rows = []
    for seed in seeds:
        start = time.perf_counter()
        policy = behaviour_cloning(demos, actor, bc_loss=bc_loss, n_steps=n_steps, hidden=hidden,
                                   obs_normalizer=rms, seed=int(seed))
        fit_s = time.perf_counter() - start
        result = evaluate(torch_policy(policy), env_id, n_episodes=eval_episodes, obs_normalizer=rms)
        rows.append({"seed": int(seed), "expert_episodes": int(expert_episodes), "n_steps": int(n_steps),
                     "eval_return": round(result.mean, 2), "eval_std": round(result.std, 2),
                     "eval_length": float(np.mean(result.lengths)), "fit_s": round(fit_s, 1)})
    return rows


def baseline_name(env_id: str, variant: str | None = None) -> str:
    """Where the BC baseline of ``env_id`` (fitted on the preset's dataset, or on a named variant's) lives in data/."""
    from rlkit.curves import curve_name  # the same portable naming and variant check as the reference curves

    return "imitation/" + curve_name("bc", env_id, variant).removeprefix("curves/")


def main(argv: list[str] | None = None) -> int:
    """``python -m rlkit.imitation.bc ENV --episodes K [K ...] --seeds ...``: the BC baseline into data/."""
    from rlkit.data import write_curve
    from rlkit.trainers import preset

    parser = argparse.ArgumentParser(prog="python -m rlkit.imitation.bc", description=__doc__.split("\n")[0])
    parser.add_argument("env_id", help="a task with a GAIL preset, e.g. HalfCheetah-v5")
    parser.add_argument("--episodes", type=int, nargs="+", default=[10], help="expert episodes to fit on")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--n-steps", type=int, default=10_000, help="Adam steps of 256-transition minibatches")
    parser.add_argument("--dataset-id", help="another Minari dataset of the task (default: the GAIL preset's)")
    parser.add_argument("--variant", help="name the table bc-VARIANT_ENV.csv (required with --dataset-id)")
    args = parser.parse_args(argv)
    if args.dataset_id and not args.variant:
        parser.error("--dataset-id needs --variant NAME, so that the table does not replace the preset's baseline")
    try:
        dataset_id = args.dataset_id or preset("gail", args.env_id).dataset_id
    except KeyError as exc:
        parser.error(str(exc.args[0]))
    rows = []
    for k in args.episodes:
        rows += bc_baseline(dataset_id, args.env_id, k, args.seeds, n_steps=args.n_steps, bc_loss="reference")
        returns = [r["eval_return"] for r in rows if r["expert_episodes"] == k]
        print(f"BC {args.env_id}, {k} expert episodes: eval returns {returns}, mean {np.mean(returns):.1f}")
    command = " ".join(["python -m rlkit.imitation.bc", args.env_id, "--episodes", *map(str, args.episodes),
                        "--seeds", *map(str, args.seeds), "--n-steps", str(args.n_steps)])
    if args.dataset_id:
        command += f" --dataset-id {args.dataset_id}"
    if args.variant:
        command += f" --variant {args.variant}"
    name = baseline_name(args.env_id, args.variant)
    write_curve(name, rows, {"command": command, "seeds": list(args.seeds), "config": {
        "dataset_id": dataset_id, "actor": "gaussian (64, 64) Tanh", "lr": 1e-3, "batch_size": 256,
        "n_steps": args.n_steps, "obs_normalizer": "fitted on the demonstrations, frozen"},
        "notes": f"BC baseline beside GAIL on {args.env_id}: deterministic eval on EVAL_SEEDS per seed"})
    print(f"wrote data/{name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
