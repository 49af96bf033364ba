"""The off-policy run: act in the envs, store transitions in a replay, update from samples of it.

:class:`OffPolicyRun` is :class:`rlkit.run.Run` (envs, evaluation, logging, progress, checkpoints) plus the
collection step every off-policy trainer shares (DDPG, TD3, D4PG):

- before ``learning_starts`` the actions are uniform in the action box, afterwards the trainer's ``act``;
- every action is checked against the bounds before it reaches the env;
- each vector-env step goes through an :class:`~rlkit.offpolicy.nstep.NStepAdder` (n = 1: plain transitions)
  into the replay, with the *true* next observation (``final_obs`` on a time limit, so a truncation
  bootstraps and only a termination cuts the target);
- observations are stored raw; the running normalizer (when used) is updated here and applied when a batch
  is sampled (:meth:`OffPolicyRun.sample`), with the statistics of that moment, never stale ones.

A checkpoint holds the nets, optimizers, normalizer, RNG states and the replay (``save_replay=True``; else
the checkpoint says so and a resumed run refills the replay for ``learning_starts`` steps before updating
again). The simulators' state cannot be saved: on resume the envs restart and the n-step windows that were
open at the checkpoint are dropped, which ends those episodes as truncations.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from rlkit.offpolicy.nstep import NStepAdder
from rlkit.offpolicy.prioritized import PrioritizedReplayBuffer
from rlkit.offpolicy.replay import ReplayBatch, ReplayBuffer
from rlkit.run import Run, RunConfig, RunResult, finished_episodes

__all__ = ["ActorCollection", "OffPolicyConfig", "OffPolicyRun", "action_bounds", "checked_actions",
           "replay_function_names", "train_off_policy"]


@dataclass
class OffPolicyConfig(RunConfig):
    """The replay and schedule fields every off-policy trainer reads (DDPG, TD3, D4PG add their own)."""

    num_envs: int = 1  # envs stepped together (each step adds num_envs transitions)
    total_steps: int = 100_000  # env steps to train for (summed over envs)
    eval_every: int | None = 5_000  # env steps between evaluations (and log rows)
    buffer_size: int = 1_000_000  # replay capacity (transitions)
    batch_size: int = 256  # transitions per gradient step
    learning_starts: int = 5_000  # env steps of uniform random actions before the first update
    updates_per_step: float = 1.0  # gradient steps per env step (the update-to-data ratio)
    gamma: float = 0.99  # discount factor
    n_step: int = 1  # rewards summed per transition (n-step returns; 1: DDPG and TD3 as published)
    prioritized: bool = False  # prioritized replay (sum tree) instead of uniform sampling
    per_alpha: float = 0.6  # prioritized replay: priority exponent
    per_beta: float = 0.4  # prioritized replay: importance-sampling exponent, annealed to 1 over the run
    normalize_obs: bool = False  # running mean/std observations, applied when a batch is sampled
    actors: int = 0  # actor processes collecting while the learner learns (0: the learner steps its own envs)
    engine: str = "process"  # where the actors run: "process" (this machine) or "ray" (pip install 'rlkit[ray]')
    address: str | None = None  # engine="ray": a running cluster's "host:port" (None: a local Ray)
    publish_every: int = 100  # gradient steps between two weight broadcasts to the actors
    save_replay: bool = True  # checkpoints hold the replay (else a resumed run refills it first)
    checkpoint_every: int = 50_000  # env steps between checkpoints (when a checkpoint_dir is given)

    def problems(self) -> list[str]:
        """What is wrong with these values, each with its fix (empty when nothing is)."""
        out = []
        if self.batch_size < 1 or self.buffer_size < self.batch_size:
            out.append(f"buffer_size={self.buffer_size} must hold at least one batch (batch_size={self.batch_size})")
        if self.learning_starts < self.batch_size:
            out.append(f"learning_starts={self.learning_starts} is below batch_size={self.batch_size}: the first "
                       "update would sample a replay that holds less than a batch; raise learning_starts")
        if self.updates_per_step <= 0:
            out.append(f"updates_per_step={self.updates_per_step} must be positive")
        if self.n_step < 1:
            out.append(f"n_step={self.n_step} must be at least 1")
        if not 0.0 < self.gamma <= 1.0:
            out.append(f"gamma={self.gamma} must be in (0, 1]")
        if self.actors < 0 or self.publish_every < 1:
            out.append(f"actors={self.actors} must be >= 0 and publish_every={self.publish_every} >= 1")
        if self.engine not in ("process", "ray"):
            out.append(f"engine={self.engine!r} must be 'process' or 'ray'")
        if self.address is not None and (self.engine != "ray" or not self.actors):
            out.append(f"address={self.address!r} is a Ray cluster's: set engine='ray' and actors >= 1")
        return out


def checked_actions(action: np.ndarray, low: np.ndarray, high: np.ndarray, num_envs: int) -> np.ndarray:
    """The action batch clipped to the bounds, or a clear error when it has the wrong shape, NaNs, or leaves
    the bounds by more than rounding (the learner's collection and every actor process check the same way)."""
    shape = (num_envs, low.size)
    if action.shape != shape:
        raise ValueError(f"the policy returned actions of shape {action.shape}; expected {shape} (one action per env)")
    if not np.all(np.isfinite(action)):
        raise ValueError("the policy returned NaN or inf actions: check the actor (a NaN loss or observation "
                         "earlier makes its weights NaN)")
    tol = 1e-5 * np.maximum(np.abs(low), np.abs(high)) + 1e-6
    if np.any(action < low - tol) or np.any(action > high + tol):
        worst = float(np.max(np.maximum(low - action, action - high)))
        raise ValueError(f"an action leaves the action bounds [{low.min():g}, {high.max():g}] by {worst:.3g}: "
                         "clip the exploration noise to the bounds (noisy_action)")
    return np.clip(action, low, high)


def replay_function_names(cfg: OffPolicyConfig) -> tuple[str, ...]:
    """The student functions the replay side of ``cfg`` calls: notebook 05's n-step sum and PER weights."""
    return (("n_step_return",) if cfg.n_step > 1 else ()) + (("importance_weights",) if cfg.prioritized else ())


def action_bounds(space: gym.Space) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` of a bounded flat Box action space as float32, or a clear error for any other space."""
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise ValueError(
            f"off-policy trainers (DDPG, TD3, D4PG) need a flat Box action space, got {space}; "
            "for Discrete actions use PPO or VPG"
        )
    low, high = np.asarray(space.low, np.float32), np.asarray(space.high, np.float32)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise ValueError(
            f"the action space {space} is unbounded; a deterministic tanh actor needs finite bounds "
            "(wrap the env in gymnasium.wrappers.ClipAction or rescale it)"
        )
    return low, high


class OffPolicyRun(Run):
    """:class:`rlkit.run.Run` for the off-policy trainers: ``collect`` one vector step into the replay,
    ``sample`` a normalized batch from it."""

    restart_envs_at_checkpoint = False  # an n-step window or an OU noise state must not be cut at every save
    exploration_noise: Any = None  # a stateful noise (OU) to reset where an episode ends; the trainer sets it

    def prepare(self, cfg: OffPolicyConfig, fns: Mapping[str, Callable[..., Any]] | None = None) -> int:
        """Check the spaces, make the replay (prioritized where asked) and the n-step adder; return obs_dim.
        ``fns`` holds the resolved ``n_step_return`` / ``importance_weights`` where ``cfg`` needs them."""
        fns = fns or {}
        obs_space = self.envs.single_observation_space
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError(f"off-policy trainers need flat Box observations, got {obs_space}")
        low, high = action_bounds(self.envs.single_action_space)
        if not np.allclose(low, -high):
            raise ValueError(f"the action box [{low}, {high}] is not centred on 0; rlkit's tanh actor "
                             "outputs [-limit, limit] (rescale the env's actions, e.g. gymnasium's RescaleAction)")
        limit = getattr(getattr(self.eval_env, "spec", None), "max_episode_steps", None)
        if limit is not None and cfg.n_step > limit:
            raise ValueError(f"n_step={cfg.n_step} is longer than an episode of {self.eval_env.spec.id} "
                             f"({limit} steps): every transition would be cut short; take n_step <= {limit} "
                             "(D4PG uses 5)")
        if cfg.prioritized:
            replay: ReplayBuffer = PrioritizedReplayBuffer(cfg.buffer_size, obs_space.shape, low.shape,
                                                           alpha=cfg.per_alpha, beta=cfg.per_beta,
                                                           importance_weights=fns.get("importance_weights"))
        else:
            replay = ReplayBuffer(cfg.buffer_size, obs_space.shape, low.shape)
        self.setup_replay(replay, cfg.n_step, cfg.gamma, fns.get("n_step_return"))
        return int(obs_space.shape[0])

    def setup_replay(self, replay: ReplayBuffer, n_step: int, gamma: float,
                     n_step_return: Callable[..., Any] | None = None) -> None:
        """Use ``replay`` and an n-step adder over the run's envs; the action bounds the collection checks."""
        self.replay = replay
        self.adder = NStepAdder(n_step, gamma, self.config.num_envs, n_step_return)
        self.low, self.high = action_bounds(self.envs.single_action_space)

    def on_env_restart(self) -> None:
        """A resumed run starts new episodes: the windows of the old ones are gone with their simulators."""
        if self.exploration_noise is not None:
            self.exploration_noise.reset()
        self.adder = NStepAdder(self.adder.n, self.adder.gamma, self.config.num_envs, self.adder.n_step_return)

    def normalized(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` normalized by the running statistics as they are now (unchanged without a normalizer)."""
        return obs if self.obs_rms is None else self.obs_rms.normalize(obs)

    def collect(self, act: Callable[[torch.Tensor], torch.Tensor], random: bool) -> list[tuple[float, int]]:
        """One step of every env: uniform random actions (``random``) or ``act(normalized obs batch)``; the
        transitions go to the replay through the n-step adder. Returns the episodes that finished."""
        start = time.perf_counter()
        obs = self.obs
        if self.obs_rms is not None:
            self.obs_rms.update(obs)  # running mean / variance of raw observations
        if random:
            action = self.rng.uniform(self.low, self.high, size=(self.config.num_envs, self.low.size))
        else:
            with torch.inference_mode():
                action = act(torch.as_tensor(self.normalized(obs), dtype=torch.float32)).numpy()
        action = self._checked(np.asarray(action, dtype=np.float32))
        env_start = time.perf_counter()
        next_obs, reward, terminated, truncated, infos = self.envs.step(action)
        env_time = time.perf_counter() - env_start
        self.timings["env"] += env_time
        real_next = np.array(next_obs, copy=True)
        if "final_obs" in infos:  # same-step autoreset: next_obs is already the reset obs where an episode ended
            ended = np.asarray(infos.get("_final_obs", terminated | truncated), dtype=bool)
            for i in np.flatnonzero(ended):
                real_next[i] = infos["final_obs"][i]  # s_{t+1}: the true last observation of the episode
        out = self.adder.add(obs, action, reward, real_next, terminated, truncated)
        if out is not None:
            self.replay.add(**out)
        if self.exploration_noise is not None:  # OU noise restarts from 0 with each episode
            self.exploration_noise.reset(np.asarray(terminated) | np.asarray(truncated))
        self.obs = next_obs
        self.timings["steps"] += self.config.num_envs
        self.timings["policy"] += time.perf_counter() - start - env_time
        return finished_episodes(infos)

    def _checked(self, action: np.ndarray) -> np.ndarray:
        return checked_actions(action, self.low, self.high, self.config.num_envs)

    def sample(self, batch_size: int) -> ReplayBatch:
        """A batch from the replay with ``obs`` and ``next_obs`` normalized by the current statistics."""
        batch = self.replay.sample(batch_size, self.rng)
        if self.obs_rms is not None:
            batch.obs = _normalized_tensor(self.obs_rms, batch.obs)
            batch.next_obs = _normalized_tensor(self.obs_rms, batch.next_obs)
        return batch



class ActorCollection:
    """Collection by ``cfg.actors`` actor processes (or Ray actors) instead of the learner's own envs: the
    chunks they send go through one n-step adder per actor into the learner's replay; the learner publishes
    its actor's weights (and the normalizer's statistics) every ``publish_every`` gradient steps."""

    def __init__(self, run: OffPolicyRun, agent: Any, cfg: OffPolicyConfig) -> None:
        from rlkit.offpolicy.actors import ActorPool, ActorSpec

        self.run, self.agent, self.cfg = run, agent, cfg
        spec = ActorSpec(run.env_id, run.env_kwargs, cfg.num_envs, agent.actor.spec, agent.cfg.exploration_noise,
                         run.low, run.high, agent.fns["noisy_action"])
        self.pool = ActorPool(spec, cfg.actors, cfg.seed, engine=cfg.engine, address=cfg.address)
        self.adders = {i: self._adder() for i in range(cfg.actors)}
        self.acting = False  # the actors take uniform actions until the warm-up is over
        self.updates_since_publish = 0

    def _adder(self) -> NStepAdder:
        return NStepAdder(self.run.adder.n, self.run.adder.gamma, self.cfg.num_envs, self.run.adder.n_step_return)

    def collect(self, random: bool) -> tuple[int, list[tuple[float, int]]]:
        """The env steps that have arrived from the actors, into the replay; (steps, finished episodes)."""
        if not random and not self.acting:
            self.acting = True
            self.publish()
        with self.run.timer("env"):
            chunks = self.pool.collect()
        for actor in self.pool.restarted_since_last_collect():
            self.adders[actor] = self._adder()  # the restarted actor's episodes begin anew
        steps, episodes = 0, []
        for chunk in chunks:
            adder = self.adders[chunk.actor]
            for t in range(len(chunk.reward)):
                if self.run.obs_rms is not None:
                    self.run.obs_rms.update(chunk.obs[t])
                out = adder.add(chunk.obs[t], chunk.action[t], chunk.reward[t], chunk.next_obs[t],
                                chunk.terminated[t], chunk.truncated[t])
                if out is not None:
                    self.run.replay.add(**out)
            steps += int(chunk.reward.size)
            episodes += chunk.episodes
        self.run.timings["steps"] += steps
        return steps, episodes

    def updated(self, n: int) -> None:
        """``n`` more gradient steps: publish the weights when ``publish_every`` of them have passed."""
        self.updates_since_publish += n
        if self.acting and self.updates_since_publish >= self.cfg.publish_every:
            self.publish()

    def publish(self) -> None:
        """The learner's actor (and normalizer statistics) to every actor process."""
        rms = self.run.obs_rms
        stats = None if rms is None else (np.asarray(rms.mean), np.asarray(rms.var))
        self.pool.publish(self.agent.actor.state_dict(), stats, random=False)
        self.updates_since_publish = 0

    def close(self) -> None:
        self.pool.close()


def _normalized_tensor(rms: Any, x: torch.Tensor) -> torch.Tensor:
    return torch.as_tensor(rms.normalize(x.numpy()), dtype=torch.float32)


def train_off_policy(run: OffPolicyRun, agent: Any, cfg: OffPolicyConfig, name: str) -> RunResult:
    """The loop every off-policy trainer shares, after ``run.prepare`` and ``run.attach``: resume, then per env
    step collect (uniform actions during the warm-up, ``agent.act`` after), ``updates_per_step`` calls of
    ``agent.update(batch)`` (its ``priorities`` go back to a prioritized replay), log and evaluate every
    ``eval_every`` steps, checkpoint, stop."""
    step = run.resume()
    run.start()
    actors = ActorCollection(run, agent, cfg) if cfg.actors else None  # else the learner steps its own envs
    try:
        return _loop(run, agent, cfg, name, step, actors)
    finally:
        if actors is not None:
            actors.close()


def _loop(run: OffPolicyRun, agent: Any, cfg: OffPolicyConfig, name: str, step: int,
          actors: ActorCollection | None) -> RunResult:
    window: dict[str, list[float]] = {}
    episodes: list[tuple[float, int]] = []
    window_start, window_steps, owed = time.perf_counter(), 0, 0.0
    while not run.finished:
        random = step < cfg.learning_starts  # uniform actions while warming up
        if actors is None:
            episodes += run.collect(agent.act, random=random)
            new = cfg.num_envs
        else:
            new, finished = actors.collect(random)
            episodes += finished
        before, step = step, step + new
        window_steps += new
        # update once the warm-up is over and the replay holds learning_starts transitions (a run resumed from a
        # checkpoint without its replay refills it first)
        if step >= cfg.learning_starts and len(run.replay) >= cfg.learning_starts:
            with run.timer("update"):
                owed += cfg.updates_per_step * new  # gradient steps due: the update-to-data ratio
                done = int(owed)
                while owed >= 1.0:
                    owed -= 1.0
                    if cfg.prioritized:  # beta anneals to 1: the IS correction is exact by the end of the run
                        run.replay.beta = cfg.per_beta + (1.0 - cfg.per_beta) * min(step / cfg.total_steps, 1.0)
                    batch = run.sample(cfg.batch_size)
                    stats = agent.update(batch)
                    priorities = stats.pop("priorities", None)
                    if cfg.prioritized and priorities is not None:
                        run.replay.update_priorities(batch.indices, priorities)
                    for key, value in stats.items():
                        window.setdefault(key, []).append(value)
            if actors is not None:
                actors.updated(done)
        if (cfg.eval_every and step // cfg.eval_every > before // cfg.eval_every) or step >= cfg.total_steps:
            scalars = {k: float(sum(v) / len(v)) for k, v in window.items() if v}
            scalars["steps_per_s"] = window_steps / max(time.perf_counter() - window_start, 1e-9)
            run.log(step, episodes, **scalars)
            window, episodes, window_start, window_steps = {}, [], time.perf_counter(), 0
        run.end_of_update(step)
    result = run.finish(step)
    if not math.isfinite(result.final_eval.mean):
        raise FloatingPointError(f"{name} ended with a non-finite evaluation return: the nets went NaN (check the "
                                 "critic target and the learning rates)")
    return result
