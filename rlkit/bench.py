"""Benchmarks: throughput measured as ratios within one process, so a noisy machine still gives a fair answer.

``rlkit bench go2`` prints the batched Go2 env's steps/s with 256 robots under random actions;
``rlkit bench go2-ppo`` the PPO training rate on it against the raw rate, with the time split.

``rlkit bench ppo-vs-sb3`` trains rlkit PPO and Stable-Baselines3 PPO with matched settings (the notebook 03
configuration: envs, rollout length, minibatch, epochs, network sizes, observation and reward
normalization, one torch thread), alternating rounds in the same process, and prints env steps/s of each,
their ratio, and the raw rate of the same vector env under random actions.

``rlkit bench ddpg-vs-sb3`` times gradient steps only: rlkit's TD3 (``DDPGAgent.update`` on a batch from its
replay) and SB3's TD3 (``model.train``) with matched settings (256x256 ReLU actor and twin critics, batch 256,
policy delay 2, target noise 0.2 clipped at 0.5, tau 0.005, Adam at 3e-4, the same torch threads, HalfCheetah-v5
shapes), each sampling from a replay of the same random transitions, alternating rounds in the same process.
It prints updates/s of each, their ratio, and the update's achieved GFLOP/s (an analytic count, see
:func:`ddpg_update_flops`) against a 256x256x256 float32 matmul timed in the same rounds: the machine's limit.

``rlkit bench time-to-return`` trains, where ``ddpg-vs-sb3`` only times updates: rlkit's TD3 preset for
HalfCheetah-v5 and SB3's TD3 with RL Zoo's settings, each until an evaluation reaches a return (3000), two
processes at a time so that both contenders run under the same load; it prints the training time to that
return of each and their ratio.
"""

from __future__ import annotations

import itertools
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

__all__ = ["RL_ZOO_TD3", "BenchRow", "ddpg_update_flops", "ddpg_vs_sb3", "go2_throughput", "go2_training",
           "matmul_gflops", "ppo_vs_sb3", "raw_env_rate", "time_to_return"]


def _require_sb3(what: str) -> Any:
    """The ``stable_baselines3`` module, or an exit naming the bench that needs it and how to install it."""
    try:
        import stable_baselines3
    except ModuleNotFoundError:
        raise SystemExit(f"rlkit bench {what} needs Stable-Baselines3: pip install stable-baselines3==2.9.2 "
                         "(python3 bootstrap.py setup installs it)") from None
    return stable_baselines3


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

    stable_baselines3 = _require_sb3("ppo-vs-sb3")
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


def ddpg_update_flops(cfg: Any, obs_dim: int, act_dim: int) -> float:
    """Floating-point operations of one DDPG/TD3 gradient step, averaged over the policy delay (analytic).

    A linear layer's forward costs ``2 * B * in * out`` (multiply-adds of the matmul; biases and activations
    are left out), its backward about twice that (the gradients of its input and of its weight). Per update:
    the target's forwards (mu'(s') and each target critic), each online critic's forward and backward, and
    every ``policy_delay`` steps the actor loss's forward and backward through the actor and Q1. Adam and the
    Polyak update (a few operations per parameter) are left out.
    """
    b = cfg.batch_size

    def forward(sizes: list[int]) -> int:
        return 2 * b * sum(n_in * n_out for n_in, n_out in itertools.pairwise(sizes))

    actor = forward([obs_dim, *cfg.hidden, act_dim])
    critic = forward([obs_dim + act_dim, *cfg.hidden, 1])
    n_q = 2 if cfg.twin_critics else 1
    target = actor + n_q * critic  # mu'(s'), then Q'(s', a') of each target critic (no backward)
    critics = 3 * n_q * critic  # forward + backward of each online critic
    policy = 3 * (actor + critic)  # -Q1(s, mu(s)).mean(): forward and backward through the actor and Q1
    return float(target + critics + policy / cfg.policy_delay)


def matmul_gflops(n: int = 256, seconds: float = 0.25) -> float:
    """GFLOP/s of an ``n x n x n`` float32 matmul (``2 n^3`` FLOPs) on the current torch threads, timed for
    about ``seconds``: the rate a small dense layer's math could reach on this machine."""
    import torch

    a, b, out = torch.randn(n, n), torch.randn(n, n), torch.empty(n, n)
    for _ in range(10):  # warm up the BLAS (thread pool, caches)
        torch.mm(a, b, out=out)
    reps, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        for _ in range(20):
            torch.mm(a, b, out=out)
        reps += 20
    return 2 * n**3 * reps / elapsed / 1e9


def _random_transitions(size: int, obs_dim: int, act_dim: int, seed: int) -> dict[str, np.ndarray]:
    """``size`` random transitions (Gaussian observations and rewards, uniform actions in [-1, 1], 1% terminal)."""
    rng = np.random.default_rng(seed)
    return {"obs": rng.standard_normal((size, obs_dim), dtype=np.float32),
            "action": rng.uniform(-1.0, 1.0, (size, act_dim)).astype(np.float32),
            "reward": rng.standard_normal(size, dtype=np.float32),
            "next_obs": rng.standard_normal((size, obs_dim), dtype=np.float32),
            "terminated": rng.random(size) < 0.01}


def _rlkit_updates(cfg: Any, data: dict[str, np.ndarray], seed: int,
                   fns: dict[str, Any]) -> Callable[[int], float]:
    """rlkit's agent on a replay holding ``data``: a function that runs ``n`` updates and returns updates/s."""
    import torch

    from rlkit.offpolicy.ddpg import DDPGAgent, ddpg_functions
    from rlkit.offpolicy.replay import ReplayBuffer

    size, obs_dim = data["obs"].shape
    act_dim = data["action"].shape[1]
    replay = ReplayBuffer(size, obs_dim, act_dim)
    replay.add(data["obs"], data["action"], data["reward"], data["next_obs"], data["terminated"], cfg.gamma)
    agent = DDPGAgent(obs_dim, -torch.ones(act_dim), torch.ones(act_dim), cfg, ddpg_functions(cfg, **fns))
    rng = np.random.default_rng(seed)

    def run(n: int) -> float:
        start = time.perf_counter()
        for _ in range(n):
            agent.update(replay.sample(cfg.batch_size, rng))
        return n / (time.perf_counter() - start)

    return run


def _sb3_updates(cfg: Any, data: dict[str, np.ndarray], seed: int) -> Callable[[int], float]:
    """SB3's TD3 (DDPG for a config without twin critics) with the same settings and its replay filled with
    ``data``: a function that runs ``model.train(gradient_steps=n)`` and returns updates/s."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import DDPG, TD3
    from stable_baselines3.common.logger import Logger

    size, obs_dim = data["obs"].shape
    act_dim = data["action"].shape[1]

    class Shapes(gym.Env):  # only the spaces are used: train() never steps an env
        observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (act_dim,), np.float32)

    policy_kwargs = {"net_arch": list(cfg.hidden), "activation_fn": getattr(torch.nn, cfg.activation)}
    common = {"learning_rate": cfg.critic_lr, "buffer_size": size, "learning_starts": 0,
              "batch_size": cfg.batch_size, "tau": cfg.tau, "gamma": cfg.gamma, "policy_kwargs": policy_kwargs,
              "seed": seed, "device": "cpu", "verbose": 0}
    if cfg.twin_critics:
        model = TD3("MlpPolicy", Shapes(), policy_delay=cfg.policy_delay, target_policy_noise=cfg.policy_noise,
                    target_noise_clip=cfg.noise_clip, **common)
    else:
        model = DDPG("MlpPolicy", Shapes(), **common)
    model.set_logger(Logger(None, []))  # train() records its losses; learn() would have set one up
    buffer = model.replay_buffer  # (size, n_envs=1, ...) arrays, filled directly
    buffer.observations[:, 0] = data["obs"]
    buffer.next_observations[:, 0] = data["next_obs"]
    buffer.actions[:, 0] = data["action"]
    buffer.rewards[:, 0] = data["reward"]
    buffer.dones[:, 0] = data["terminated"]
    buffer.timeouts[:] = 0.0
    buffer.pos, buffer.full = 0, True
    np.random.seed(seed)  # SB3 samples with numpy's global generator

    def run(n: int) -> float:
        start = time.perf_counter()
        model.train(gradient_steps=n, batch_size=cfg.batch_size)
        return n / (time.perf_counter() - start)

    return run


def ddpg_vs_sb3(updates: int = 1_000, rounds: int = 3, threads: int = 1, config: Any = None,
                obs_dim: int = 17, act_dim: int = 6, replay_size: int = 20_000, seed: int = 0,
                log: Callable[[str], None] = print, **fns: Any) -> dict[str, Any]:
    """Alternate rounds of ``updates`` gradient steps of rlkit's TD3 and SB3's TD3 (``config``: a
    :class:`~rlkit.offpolicy.ddpg.TD3Config`, 256x256 by default; a DDPGConfig compares against SB3's DDPG),
    each with a 256x256x256 matmul timed in the same round; return (and print) updates/s, their ratio and the
    achieved GFLOP/s against the matmul's. Shapes default to HalfCheetah-v5's (obs 17, act 6). ``fns``: the
    student functions by name (left out: the answer key's with the switch on, as ``rlkit bench`` sets)."""
    import torch

    from rlkit.offpolicy.ddpg import TD3Config
    from rlkit.run import torch_settings

    stable_baselines3 = _require_sb3("ddpg-vs-sb3")
    cfg = config or TD3Config()
    if cfg.actor_lr != cfg.critic_lr:
        raise ValueError(f"SB3 takes one learning rate; the config has actor_lr={cfg.actor_lr} and "
                         f"critic_lr={cfg.critic_lr}")
    name = "TD3" if cfg.twin_critics else "DDPG"
    flops = ddpg_update_flops(cfg, obs_dim, act_dim)
    data = _random_transitions(replay_size, obs_dim, act_dim, seed)
    rows = {"rlkit": BenchRow(f"rlkit {name}", []), "sb3": BenchRow(f"SB3 {name}", []),
            "matmul": BenchRow("matmul 256x256x256", [])}
    with torch_settings(threads):
        torch.manual_seed(seed)
        contenders = {"rlkit": _rlkit_updates(cfg, data, seed, fns), "sb3": _sb3_updates(cfg, data, seed)}
        log(f"ddpg-vs-sb3: {name}, hidden {list(cfg.hidden)} {cfg.activation}, batch {cfg.batch_size}, policy "
            f"delay {cfg.policy_delay}, obs {obs_dim}, act {act_dim}, replay {replay_size:,} random transitions; "
            f"{rounds} alternating rounds of {updates:,} updates; {flops / 1e6:.1f} MFLOP per update; torch "
            f"{torch.__version__}, SB3 {stable_baselines3.__version__}, {torch.get_num_threads()} torch thread(s)")
        for run in contenders.values():  # warm-up, untimed
            run(max(updates // 10, 2 * cfg.policy_delay))
        for r in range(rounds):
            for key, run in contenders.items():
                rows[key].rates.append(run(updates))
            rows["matmul"].rates.append(matmul_gflops())
            log(f"  round {r + 1}: rlkit {rows['rlkit'].rates[-1]:,.1f}  SB3 {rows['sb3'].rates[-1]:,.1f} updates/s "
                f"({rows['rlkit'].rates[-1] / rows['sb3'].rates[-1]:.2f}x)  matmul {rows['matmul'].rates[-1]:,.1f} "
                "GFLOP/s")
    limit = rows["matmul"].median
    ratio = rows["rlkit"].median / rows["sb3"].median
    out: dict[str, Any] = {"algo": name, "updates": updates, "rounds": rounds, "threads": threads,
                           "flops_per_update": flops, "ratio": ratio,
                           "matmul": {"median": limit, "rates": rows["matmul"].rates}}
    log("")
    log(f"{'contender':24s} {'updates/s':>10s} {'GFLOP/s':>8s} {'of matmul':>9s}   rounds (updates/s)")
    for key in ("rlkit", "sb3"):
        row = rows[key]
        gflops = row.median * flops / 1e9
        out[key] = {"median": row.median, "rates": row.rates, "gflops": gflops, "share_of_matmul": gflops / limit}
        log(f"{row.name:24s} {row.median:10,.1f} {gflops:8.1f} {gflops / limit:9.0%}   "
            + " ".join(f"{x:,.1f}" for x in row.rates))
    log(f"{rows['matmul'].name:24s} {'':10s} {limit:8.1f} {1:9.0%}   "
        + " ".join(f"{x:,.1f}" for x in rows["matmul"].rates) + " (GFLOP/s)")
    log(f"\nrlkit / SB3 = {ratio:.2f}x (medians; per round "
        + ", ".join(f"{a / b:.2f}x" for a, b in zip(rows["rlkit"].rates, rows["sb3"].rates)) + ")")
    return out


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


def actors_scaling(env_id: str = "Pendulum-v1", actor_counts: tuple[int, ...] = (1, 2, 3), seconds: float = 5.0,
                   train_actors: tuple[int, ...] = (0, 1, 2), train_steps: int = 6_000, seed: int = 0,
                   write: bool = True, log: Callable[[str], None] = print, **fns: Any) -> list[dict[str, Any]]:
    """D4PG's parallel actors on this machine: collection alone with each of ``actor_counts`` actor processes
    (env steps/s, a fixed 64x64 policy), then the D4PG preset for ``train_steps`` env steps with each of
    ``train_actors`` (0: the learner steps its own env): wall time, env steps/s and the learner's updates/s
    while updating. ``write``: the table goes to ``data/bench/actors_<env>.csv`` with its provenance (what
    notebook 05 prints beside its own measurement). ``fns``: the student functions by name (left out: the
    answer key's with the switch on, as ``rlkit bench`` sets)."""
    from rlkit.data import write_curve
    from rlkit.envs import make_env
    from rlkit.nets import DeterministicActor
    from rlkit.offpolicy import train_d4pg
    from rlkit.offpolicy.actors import ActorSpec, measure_collection
    from rlkit.offpolicy.functions import resolve_functions
    from rlkit.offpolicy.loop import action_bounds
    from rlkit.trainers import preset

    noisy = resolve_functions("rlkit bench actors", noisy_action=fns.get("noisy_action"))["noisy_action"]
    env = make_env(env_id)
    low, high = action_bounds(env.action_space)
    obs_dim = int(env.observation_space.shape[0])
    env.close()
    spec = ActorSpec(env_id, {}, 1, DeterministicActor(obs_dim, low.size, (64, 64), float(high.max())).spec, 0.1,
                     low, high, noisy)
    rows: list[dict[str, Any]] = []
    log(f"actors: {env_id}, collection alone for {seconds:g} s per count, then D4PG's preset for {train_steps:,} "
        f"env steps per count; {os.cpu_count()} CPUs")
    for actors, rate in measure_collection(spec, actor_counts, seconds=seconds, seed=seed):
        rows.append({"kind": "collection", "actors": actors, "steps_per_s": round(rate, 1), "wall_s": 0.0,
                     "updates_per_s": 0.0, "final_eval": 0.0})
        log(f"  collection alone, {actors} actor process(es): {rate:8.0f} env steps/s")
    for actors in train_actors:
        cfg = preset("d4pg", env_id, total_steps=train_steps, eval_every=None, seed=seed, actors=actors)
        run = train_d4pg(env_id, cfg, progress=False, **fns)
        updates = (run.env_steps - cfg.learning_starts) * cfg.updates_per_step / max(run.timings["update"], 1e-9)
        rows.append({"kind": "d4pg", "actors": actors, "steps_per_s": round(run.env_steps / run.wall_time, 1),
                     "wall_s": round(run.wall_time, 1), "updates_per_s": round(updates, 1),
                     "final_eval": round(run.final_eval.mean, 1)})
        log(f"  D4PG, actors={actors}: {run.wall_time:5.1f} s, {run.env_steps / run.wall_time:6.0f} env steps/s, "
            f"learner {updates:6.0f} updates/s while updating, final eval {run.final_eval.mean:7.1f}")
    if write:
        command = (f"rlkit bench actors --env-id {env_id} --seconds {seconds:g} --steps {train_steps}")
        path = write_curve(f"bench/actors_{env_id}.csv", rows, {"command": command, "seed": seed})
        log(f"wrote {path}")
    return rows


# -- time to a return: rlkit's TD3 preset against SB3's TD3 with RL Zoo's settings ------------------------------

# RL Zoo's td3.yml for the MuJoCo tasks (HalfCheetah among them): 400-300 nets, Adam 1e-3, batch 256, Gaussian
# action noise 0.1, one gradient step per env step after 10k random steps (SB3's TD3 defaults for the rest:
# tau 0.005, gamma 0.99, policy delay 2, target noise 0.2 clipped at 0.5)
RL_ZOO_TD3 = {"net_arch": [400, 300], "learning_rate": 1e-3, "batch_size": 256, "noise_std": 0.1,
              "learning_starts": 10_000, "buffer_size": 1_000_000}


def _to_target_rlkit(env_id: str, seed: int, target: float, max_steps: int, eval_every: int) -> dict[str, Any]:
    """rlkit's TD3 preset on ``env_id``, stopped at its first evaluation >= ``target``: the evaluation curve
    (env steps, return, wall seconds) and, when it got there, its training seconds (collection + update)."""
    from rlkit.offpolicy import train_td3
    from rlkit.trainers import preset

    cfg = preset("td3", env_id, total_steps=max_steps, eval_every=eval_every, stop_at_return=target, seed=seed)
    run = train_td3(env_id, cfg, progress=False)
    hist = run.history
    evals = [(int(s), float(r), float(w)) for s, r, w in zip(hist["env_steps"], hist["eval_return"], hist["wall_time"])]
    train_s = sum(run.timings.get(k, 0.0) for k in ("env", "policy", "update"))  # the run stops at the target
    hit = (evals[-1][0], train_s) if evals and evals[-1][1] >= target else None
    return {"contender": "rlkit", "seed": seed, "evals": evals, "hit": hit}


def _to_target_sb3(env_id: str, seed: int, target: float, max_steps: int, eval_every: int) -> dict[str, Any]:
    """SB3's TD3 with RL Zoo's settings on ``env_id``, evaluated like rlkit's runs (deterministic, the fixed
    eval seeds) every ``eval_every`` env steps, stopped at its first evaluation >= ``target``."""
    import torch
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    from rlkit.envs import make_env
    from rlkit.evaluation import evaluate

    torch.set_num_threads(1)
    env, eval_env = make_env(env_id), make_env(env_id)
    act_dim = int(env.action_space.shape[0])
    zoo = RL_ZOO_TD3
    model = TD3("MlpPolicy", env, learning_rate=zoo["learning_rate"], buffer_size=zoo["buffer_size"],
                learning_starts=zoo["learning_starts"], batch_size=zoo["batch_size"], train_freq=1, gradient_steps=1,
                action_noise=NormalActionNoise(np.zeros(act_dim), zoo["noise_std"] * np.ones(act_dim)),
                policy_kwargs={"net_arch": list(zoo["net_arch"])}, seed=seed, device="cpu", verbose=0)
    evals: list[tuple[int, float, float]] = []
    hit: list[tuple[int, float]] = []

    class EvalToTarget(BaseCallback):
        """Evaluate every ``eval_every`` env steps off the training clock; stop once the target is reached."""

        def _on_training_start(self) -> None:
            self.start, self.eval_s = time.perf_counter(), 0.0

        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every:
                return True
            t0 = time.perf_counter()
            result = evaluate(lambda obs: self.model.predict(obs, deterministic=True)[0], eval_env)
            now = time.perf_counter()
            self.eval_s += now - t0
            evals.append((int(self.num_timesteps), float(result.mean), now - self.start))
            if result.mean >= target:
                hit.append((int(self.num_timesteps), now - self.start - self.eval_s))
            return result.mean < target

    model.learn(total_timesteps=max_steps, callback=EvalToTarget())
    env.close()
    eval_env.close()
    return {"contender": "sb3", "seed": seed, "evals": evals, "hit": hit[0] if hit else None}


def _to_target(job: tuple[str, str, int, float, int, int]) -> dict[str, Any]:
    contender, env_id, seed, target, max_steps, eval_every = job
    run = _to_target_rlkit if contender == "rlkit" else _to_target_sb3
    return run(env_id, seed, target, max_steps, eval_every)


def time_to_return(env_id: str = "HalfCheetah-v5", target: float = 3000.0, seeds: tuple[int, ...] = (0,),
                   max_steps: int = 300_000, eval_every: int = 10_000, write: bool = True,
                   log: Callable[[str], None] = print) -> dict[str, Any]:
    """Train rlkit's TD3 preset and SB3's TD3 with RL Zoo's settings on ``env_id`` until an evaluation reaches
    ``target`` (or ``max_steps``), two processes at a time (one core and one torch thread each, so both
    contenders share the machine's load alike); print env steps and training seconds to the target per seed
    and the ratio SB3 / rlkit of the median seconds (training: collection and updates, evaluations left out).
    ``write``: the evaluation curves go to ``data/bench/td3_time_to_return_<env>.csv`` with their provenance."""
    import multiprocessing as mp

    stable_baselines3 = _require_sb3("time-to-return")
    from rlkit.data import write_curve
    from rlkit.trainers import preset

    cfg = preset("td3", env_id)
    log(f"time-to-return on {env_id}, target {target:,.0f}: rlkit TD3 preset (hidden {list(cfg.hidden)}, lr "
        f"{cfg.actor_lr:g}, batch {cfg.batch_size}, warm-up {cfg.learning_starts:,}) against SB3 "
        f"{stable_baselines3.__version__} TD3 with RL Zoo's settings (hidden {RL_ZOO_TD3['net_arch']}, lr "
        f"{RL_ZOO_TD3['learning_rate']:g}, batch {RL_ZOO_TD3['batch_size']}, warm-up "
        f"{RL_ZOO_TD3['learning_starts']:,}); seeds {list(seeds)}, evaluation every {eval_every:,} env steps "
        f"(10 fixed eval seeds, deterministic), at most {max_steps:,} steps; 2 processes at a time, 1 thread each")
    jobs = [(c, env_id, s, target, max_steps, eval_every) for s in seeds for c in ("rlkit", "sb3")]
    with mp.get_context("spawn").Pool(2) as pool:
        runs = pool.map(_to_target, jobs, chunksize=1)
    rows: list[dict[str, Any]] = []
    reached: dict[str, list[tuple[int, float] | None]] = {"rlkit": [], "sb3": []}
    for run in runs:
        for step, ret, wall_s in run["evals"]:
            rows.append({"contender": run["contender"], "seed": run["seed"], "env_steps": step,
                         "eval_return": round(ret, 1), "wall_s": round(wall_s, 1)})
        hit = run["hit"]
        reached[run["contender"]].append(hit)
        best = max((r for _, r, _ in run["evals"]), default=float("nan"))
        where = (f"{hit[0]:,} env steps, {hit[1]:,.0f} s ({hit[1] / 60:.1f} min) of training" if hit
                 else f"not reached in {max_steps:,} steps (best evaluation {best:,.0f})")
        log(f"  {run['contender']:5s} seed {run['seed']}: {where}")
    out: dict[str, Any] = {"env_id": env_id, "target": target, "seeds": list(seeds), "reached": reached}
    if all(reached["rlkit"]) and all(reached["sb3"]):
        med = {k: statistics.median(h[1] for h in v) for k, v in reached.items()}
        steps = {k: statistics.median(h[0] for h in v) for k, v in reached.items()}
        out["ratio"] = med["sb3"] / med["rlkit"]
        log(f"\nmedian training time to {target:,.0f}: rlkit {med['rlkit'] / 60:.1f} min ({steps['rlkit']:,.0f} env "
            f"steps), SB3 {med['sb3'] / 60:.1f} min ({steps['sb3']:,.0f} env steps): SB3 / rlkit = {out['ratio']:.2f}x")
    else:
        log(f"\nnot every run reached {target:,.0f}: no ratio (raise --steps)")
    if write:
        command = (f"rlkit bench time-to-return --env-id {env_id} --target {target:g} --seeds "
                   f"{' '.join(map(str, seeds))} --steps {max_steps}")
        path = write_curve(f"bench/td3_time_to_return_{env_id}.csv", rows,
                           {"command": command, "seeds": list(seeds), "sb3": stable_baselines3.__version__,
                            "rlkit_hidden": list(cfg.hidden),
                            "sb3_settings": RL_ZOO_TD3,
                            "ratio_sb3_over_rlkit": round(out["ratio"], 3) if "ratio" in out else None})
        log(f"wrote {path}")
    return out

