"""Benchmarks: throughput measured as ratios within one process, so a noisy machine still gives a fair answer.

``rlkit bench go2`` prints the batched Go2 env's steps/s with 256 robots under random actions;
``rlkit bench go2-ppo`` the PPO training rate on it against the raw rate, with the time split.

``rlkit bench ppo-vs-sb3`` trains rlkit PPO and Stable-Baselines3 PPO with matched settings (the notebook 03
configuration: envs, rollout length, minibatch, epochs, network sizes, observation and reward
normalization, one torch thread), alternating rounds in the same process, and prints env steps/s of each,
their ratio, and the raw rate of the same vector env under random actions.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

__all__ = ["BenchRow", "go2_throughput", "go2_training", "ppo_vs_sb3", "raw_env_rate"]


@dataclass
class BenchRow:
    """One measured contender: steps/s of each round and their median."""

    name: str
    rates: list[float]

    @property
    def median(self) -> float:
        return statistics.median(self.rates)


def raw_env_rate(env_id: str, num_envs: int, steps: int, seed: int = 0) -> float:
    """Env steps/s of rlkit's vector env under random actions (no policy, no learning): the ceiling."""
    from rlkit.envs import make_vec_env

    envs = make_vec_env(env_id, num_envs, seed=seed)
    actions = np.stack([envs.single_action_space.sample() for _ in range(64)])  # drawn ahead: time the env only
    actions = np.broadcast_to(actions[:, None], (64, num_envs, *actions.shape[1:])).copy()
    start = time.perf_counter()
    for t in range(max(steps // num_envs, 1)):
        envs.step(actions[t % 64])
    elapsed = time.perf_counter() - start
    envs.close()
    return max(steps // num_envs, 1) * num_envs / elapsed


def _rlkit_round(env_id: str, config: Any, steps: int, seed: int) -> tuple[float, dict[str, float]]:
    """rlkit PPO steps/s over ``steps`` and where its training time went (env, policy, update seconds)."""
    from rlkit.onpolicy.ppo import train_ppo

    cfg = replace(config, total_steps=steps, eval_every=None, eval_episodes=1, seed=seed)
    result = train_ppo(env_id, cfg, progress=False)
    return result.steps_per_s, {k: result.timings[k] for k in ("env", "policy", "update")}


def _sb3_round(env_id: str, config: Any, steps: int, seed: int) -> float:
    """SB3 PPO with the same settings; steps/s of ``learn`` (rollout + update), like rlkit's figure."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from rlkit.envs import make_env

    venv = sb3_make_vec_env(lambda: make_env(env_id), n_envs=config.num_envs, seed=seed)
    venv = VecNormalize(venv, norm_obs=config.normalize_obs, norm_reward=config.normalize_reward,
                        gamma=config.gamma)
    activation = getattr(torch.nn, config.activation)
    model = PPO(
        "MlpPolicy", venv, learning_rate=config.learning_rate, n_steps=config.num_steps,
        batch_size=config.minibatch, n_epochs=config.update_epochs, gamma=config.gamma,
        gae_lambda=config.gae_lambda, clip_range=config.clip_coef,
        clip_range_vf=config.clip_coef if config.clip_vloss else None, ent_coef=config.ent_coef,
        vf_coef=config.vf_coef, max_grad_norm=config.max_grad_norm, target_kl=config.target_kl,
        policy_kwargs={"net_arch": {"pi": list(config.hidden), "vf": list(config.hidden)},
                       "activation_fn": activation, "log_std_init": config.log_std_init},
        seed=seed, device="cpu", verbose=0,
    )
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    elapsed = time.perf_counter() - start
    venv.close()
    return model.num_timesteps / elapsed


def ppo_vs_sb3(env_id: str = "HalfCheetah-v5", steps: int = 100_000, rounds: int = 3, seed: int = 0,
               config: Any = None, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Alternate rlkit and SB3 PPO rounds of ``steps`` env steps; return (and print) the rates and ratio."""
    import torch

    from rlkit.onpolicy.ppo import PPOConfig

    try:
        import stable_baselines3
    except ModuleNotFoundError:
        raise SystemExit("rlkit bench ppo-vs-sb3 needs Stable-Baselines3: pip install stable-baselines3==2.9.2 "
                         "(python3 bootstrap.py setup installs it)") from None
    cfg = config or PPOConfig()
    torch.set_num_threads(1)  # both contenders on one torch thread (rlkit's trainer sets the same)
    log(f"ppo-vs-sb3 on {env_id}: {cfg.num_envs} envs x {cfg.num_steps} steps, minibatch {cfg.minibatch}, "
        f"{cfg.update_epochs} epochs, hidden {cfg.hidden}; {rounds} alternating rounds of {steps:,} steps; "
        f"torch {torch.__version__}, SB3 {stable_baselines3.__version__}, 1 torch thread")
    rows = {"rlkit": BenchRow("rlkit PPO", []), "sb3": BenchRow("SB3 PPO", []),
            "raw": BenchRow("raw vector env (random actions)", [])}
    split = {"env": 0.0, "policy": 0.0, "update": 0.0}
    for r in range(rounds):
        rows["raw"].rates.append(raw_env_rate(env_id, cfg.num_envs, steps // 4, seed=seed + r))
        rate, timings = _rlkit_round(env_id, cfg, steps, seed + r)
        rows["rlkit"].rates.append(rate)
        split = {k: split[k] + timings[k] for k in split}
        rows["sb3"].rates.append(_sb3_round(env_id, cfg, steps, seed + r))
        log(f"  round {r + 1}: rlkit {rows['rlkit'].rates[-1]:,.0f}  SB3 {rows['sb3'].rates[-1]:,.0f}  "
            f"raw env {rows['raw'].rates[-1]:,.0f} steps/s")
    ratio = rows["rlkit"].median / rows["sb3"].median
    log("")
    log(f"{'contender':36s} {'median steps/s':>15s} {'rounds':>28s}")
    for row in rows.values():
        log(f"{row.name:36s} {row.median:15,.0f} {' '.join(f'{x:,.0f}' for x in row.rates):>28s}")
    log(f"\nrlkit / SB3 = {ratio:.2f}x; rlkit training reaches {rows['rlkit'].median / rows['raw'].median:.0%} "
        f"of the raw env rate, SB3 {rows['sb3'].median / rows['raw'].median:.0%}")
    total = sum(split.values())
    share = {k: v / total for k, v in split.items()}
    log("rlkit training time: " + ", ".join(f"{k} {v:.0%}" for k, v in share.items())
        + " (env: inside envs.step; policy: the rest of the rollout; update: GAE + minibatch epochs)")
    return {"env_id": env_id, "steps": steps, "rounds": rounds, "ratio": ratio, "rlkit_time_share": share,
            **{k: {"median": v.median, "rates": v.rates} for k, v in rows.items()}}


def go2_throughput(**kwargs: Any) -> dict[str, Any]:
    """Env steps/s of the batched Go2 env under random actions (see rlkit.envs.go2_bench.go2_throughput)."""
    from rlkit.envs.go2_bench import go2_throughput as run

    return run(**kwargs)


def go2_training(steps: int = 307_200, rounds: int = 2, commands: str = "forward", seed: int = 0,
                 log: Callable[[str], None] = print, **env_fns: Any) -> dict[str, Any]:
    """PPO training steps/s on the Go2 (``rlkit.locomotion.GO2_PPO``: 256 robots) against the same env's raw
    rate under random actions, alternating in one process; prints medians, the fraction of the raw rate that
    training reaches, and where training time goes. ``env_fns``: ``observation_fn`` and ``reward_fns`` for
    the env (``rlkit bench`` turns the switch ``RLKIT_REFERENCE_ANSWERS`` on: the answer key's, see
    :mod:`rlkit.resolve`)."""
    from rlkit.envs.go2 import Go2VecEnv, go2_config
    from rlkit.locomotion import GO2_PPO, train_go2

    cfg = replace(GO2_PPO, total_steps=steps, eval_every=None, seed=seed)
    env_cfg = go2_config("legged_gym", commands)
    train_rates, raw_rates, timings = [], [], []
    for _ in range(rounds):
        result, _ = train_go2(commands, config=cfg, progress=False, **env_fns)
        train_rates.append(result.steps_per_s)
        timings.append(result.timings)
        env = Go2VecEnv(cfg.num_envs, env_cfg, seed=seed, **env_fns)
        env.reset(seed=seed)
        actions = np.random.default_rng(seed).uniform(-1, 1, (16, cfg.num_envs, 12))
        calls = max(steps // cfg.num_envs // 4, 1)
        start = time.perf_counter()
        for t in range(calls):
            env.step(actions[t % 16])
        raw_rates.append(calls * cfg.num_envs / (time.perf_counter() - start))
        env.close()
    train, raw = statistics.median(train_rates), statistics.median(raw_rates)
    split = {k: statistics.median(t[k] for t in timings) for k in ("env", "policy", "update")}
    total = sum(split.values())
    log(f"Go2 PPO training ({cfg.num_envs} robots x {cfg.num_steps} steps, {cfg.update_epochs} epochs x "
        f"{cfg.num_minibatches} minibatches, {list(cfg.hidden)} {cfg.activation}), {steps:,} steps x {rounds} rounds")
    log(f"  training      {train:10,.0f} env steps/s  ({train / raw:.0%} of the raw env rate)")
    log(f"  raw env       {raw:10,.0f} env steps/s  (random actions, same env)")
    log("  training time: " + ", ".join(f"{k} {v / total:.0%}" for k, v in split.items()))
    return {"train_steps_per_s": train, "raw_steps_per_s": raw, "rates": train_rates, "raw_rates": raw_rates,
            "time_split": {k: v / total for k, v in split.items()}}
