"""What every on-policy trainer shares: the rollout loop, the actor-critic pair, and the run's bookkeeping.

``collect_rollout`` fills a :class:`~rlkit.buffers.RolloutBuffer` from a same-step-autoreset vector env:
observations normalized on the numpy side, actions sampled under ``torch.inference_mode()`` for all envs
at once (no per-env Python loop), rewards scaled, and V(final_obs) stored on truncated steps so that a time
limit bootstraps instead of looking like a termination. ``TrainingRun`` does the rest of a run that is not
the algorithm: vector and eval envs, periodic evaluation, logging, the progress bar, checkpoints.

Checkpoints and env state: a checkpoint holds weights, optimizer moments, normalizers and RNG states, but
not the simulators' internal state. So that a resumed run continues *exactly* like an uninterrupted one,
the training envs restart (with seeds derived from the seed and step) right after every checkpoint, in both
runs; the episodes in progress there are cut and bootstrapped like a time-limit truncation.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.distributions import Distribution

from rlkit.buffers import RolloutBuffer
from rlkit.checkpoint import Checkpointer
from rlkit.envs import make_env, make_vec_env
from rlkit.evaluation import EvalResult, evaluate, torch_policy
from rlkit.logger import Logger
from rlkit.nets import HALF_LOG_2PI, CategoricalActor, Critic, GaussianActor
from rlkit.normalizer import RewardScaler, RunningMeanStd
from rlkit.progress import progress as progress_bar
from rlkit.seeding import seed_everything

__all__ = [
    "OnPolicyResult",
    "TrainingRun",
    "collect_rollout",
    "make_actor_critic",
    "make_buffer",
    "sample_actions",
    "torch_settings",
]


@contextmanager
def torch_settings(num_threads: int | None = 1) -> Iterator[None]:
    """Train with ``num_threads`` torch threads (None: leave as is) and without distribution argument checks.

    Small MLPs run fastest on one thread (more threads only add synchronization), and the argument checks
    of ``torch.distributions`` cost more than the math at these sizes. Both settings are restored on exit.
    """
    old_threads = torch.get_num_threads()
    old_validate = getattr(Distribution, "_validate_args", True)
    if num_threads is not None:
        torch.set_num_threads(int(num_threads))
    Distribution.set_default_validate_args(False)
    try:
        yield
    finally:
        torch.set_num_threads(old_threads)
        Distribution.set_default_validate_args(bool(old_validate))


def make_actor_critic(
    envs: gym.vector.VectorEnv, hidden: tuple[int, ...], activation: str, log_std_init: float
) -> tuple[nn.Module, Critic]:
    """A Categorical (Discrete actions) or Gaussian (Box actions) actor and a separate critic for ``envs``."""
    obs_space, act_space = envs.single_observation_space, envs.single_action_space
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise ValueError(f"on-policy trainers need flat Box observations, got {obs_space}")
    obs_dim = obs_space.shape[0]
    if isinstance(act_space, gym.spaces.Discrete):
        actor: nn.Module = CategoricalActor(obs_dim, int(act_space.n), hidden, activation)
    elif isinstance(act_space, gym.spaces.Box) and len(act_space.shape) == 1:
        actor = GaussianActor(obs_dim, act_space.shape[0], hidden, log_std_init, activation)
    else:
        raise ValueError(f"on-policy trainers support Discrete or flat Box actions, got {act_space}")
    return actor, Critic(obs_dim, hidden, activation)


def make_buffer(envs: gym.vector.VectorEnv, num_steps: int) -> RolloutBuffer:
    """A RolloutBuffer shaped for ``num_steps`` steps of ``envs``."""
    act_space = envs.single_action_space
    return RolloutBuffer(
        num_steps,
        envs.num_envs,
        envs.single_observation_space.shape,
        act_space.shape,
        discrete=isinstance(act_space, gym.spaces.Discrete),
    )


def _as_float32(obs: np.ndarray) -> torch.Tensor:
    """Wrap a numpy batch as a float32 tensor (no copy when it is already float32)."""
    return torch.from_numpy(np.asarray(obs, dtype=np.float32))


def finished_episodes(infos: Mapping[str, Any]) -> list[tuple[float, int]]:
    """(return, length) of the episodes that ended this step, from RecordEpisodeStatistics' ``infos``."""
    if "_episode" not in infos or not infos["_episode"].any():
        return []
    done = infos["_episode"]
    return list(zip(infos["episode"]["r"][done].tolist(), infos["episode"]["l"][done].tolist()))


def sample_actions(actor: nn.Module, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Sample a ~ pi(.|s) for a batch and return ``(a, log pi(a|s))``.

    For rlkit's Gaussian and Categorical actors the same distribution is sampled without building a
    ``torch.distributions`` object (about twice as fast at rollout batch sizes); any other actor goes
    through its ``distribution(obs)``. tests/test_ppo.py checks both paths against ``actor.log_prob``.
    """
    if isinstance(actor, GaussianActor):
        mu, log_std = actor(obs), actor.log_std
        eps = torch.randn_like(mu)  # eps ~ N(0, I)
        action = mu + log_std.exp() * eps  # a = mu + sigma * eps
        log_prob = -0.5 * eps.square().sum(-1) - (log_std.sum() + mu.shape[-1] * HALF_LOG_2PI)  # log N(a; mu, sigma)
        return action, log_prob
    if isinstance(actor, CategoricalActor):
        log_p = actor(obs).log_softmax(-1)  # log pi(.|s)
        action = torch.multinomial(log_p.exp(), 1)  # a ~ Categorical(pi(.|s))
        return action.squeeze(-1), log_p.gather(-1, action).squeeze(-1)
    dist = actor.distribution(obs)
    action = dist.sample()
    return action, dist.log_prob(action)


def collect_rollout(
    envs: gym.vector.VectorEnv,
    obs: np.ndarray,
    actor: nn.Module,
    critic: nn.Module,
    buffer: RolloutBuffer,
    obs_rms: RunningMeanStd | None = None,
    reward_scaler: RewardScaler | None = None,
    timings: dict[str, float] | None = None,
) -> tuple[np.ndarray, list[tuple[float, int]]]:
    """Fill ``buffer`` with ``buffer.num_steps`` steps of every env in ``envs``, starting from raw ``obs``.

    Returns the raw observation that follows the last step and the (return, length) of every episode that
    finished meanwhile (undiscounted, unscaled). ``obs_rms`` is updated with each raw observation and used
    to normalize it; ``reward_scaler`` scales the rewards that are stored. ``timings["env"]`` accumulates
    the seconds spent inside ``envs.step``.
    """
    act_space = envs.single_action_space
    box = isinstance(act_space, gym.spaces.Box)
    if box:
        low, high = torch.as_tensor(act_space.low), torch.as_tensor(act_space.high)
    episodes: list[tuple[float, int]] = []
    env_time = 0.0
    buffer.reset()
    with torch.inference_mode():
        while not buffer.full:
            if obs_rms is not None:
                obs_rms.update(obs)  # running mean / variance of raw observations
                obs = obs_rms.normalize(obs)  # o <- clip((o - mu) / sigma, -10, 10)
            obs_t = _as_float32(obs)
            action, log_prob = sample_actions(actor, obs_t)  # a ~ pi_old(.|s), log pi_old(a|s): all envs at once
            value = critic(obs_t)  # V_old(s)
            # the env gets a legal action, the buffer keeps the sample (its log-prob is the one stored)
            env_action = torch.clamp(action, low, high).numpy() if box else action.numpy()

            start = time.perf_counter()
            next_obs, reward, terminated, truncated, infos = envs.step(env_action)
            env_time += time.perf_counter() - start

            bootstrap = None
            cut = truncated & ~terminated
            if cut.any():  # time limit: s_{t+1} is the true last obs, already replaced by the reset obs
                final_obs = np.stack(infos["final_obs"][cut])
                if obs_rms is not None:
                    final_obs = obs_rms.normalize(final_obs)  # frozen stats: not a training observation
                bootstrap = np.zeros(envs.num_envs, dtype=np.float32)
                bootstrap[cut] = critic(_as_float32(final_obs)).numpy()  # V(final_obs)
            if reward_scaler is not None:
                reward = reward_scaler.scale(reward, terminated | truncated)  # r / std(discounted return)
            buffer.add(obs, action.numpy(), log_prob.numpy(), reward, value.numpy(), terminated, truncated, bootstrap)
            episodes += finished_episodes(infos)
            obs = next_obs

        last = obs if obs_rms is None else obs_rms.normalize(obs)
        buffer.last_values[:] = critic(_as_float32(last)).numpy()  # V(s_T) bootstraps unfinished episodes
    if timings is not None:
        timings["env"] = timings.get("env", 0.0) + env_time
    return obs, episodes


@dataclass
class OnPolicyResult:
    """What a training run returns: the nets, the frozen normalizer, the evaluation curve and timings.

    ``history`` has equal-length lists ``env_steps``, ``wall_time`` (seconds since the start, resumed runs
    included), ``eval_return`` and ``eval_std``. ``timings`` splits the training time into ``env``
    (inside ``envs.step``), ``policy`` (the rest of the rollout), ``update``, ``eval`` and ``checkpoint``.
    """

    actor: nn.Module
    critic: nn.Module
    obs_normalizer: RunningMeanStd | None
    history: dict[str, list[float]]
    final_eval: EvalResult
    logger: Logger
    env_steps: int
    wall_time: float
    timings: dict[str, float]
    config: Any = None

    @property
    def steps_per_s(self) -> float:
        """Env steps per second of training (rollout + update; evaluation and checkpoints excluded)."""
        train = self.timings.get("env", 0.0) + self.timings.get("policy", 0.0) + self.timings.get("update", 0.0)
        return self.timings.get("steps", self.env_steps) / train if train > 0 else float("nan")

    def solved_at(self, threshold: float) -> tuple[int, float] | None:
        """(env steps, wall seconds) of the first evaluation with mean return >= ``threshold``, or None."""
        for steps, wall, ret in zip(self.history["env_steps"], self.history["wall_time"], self.history["eval_return"]):
            if ret >= threshold:
                return int(steps), float(wall)
        return None

    def export(self) -> dict[str, Any]:
        """The actor, frozen normalizer and curve as plain data (see :mod:`rlkit.onpolicy.export`)."""
        from rlkit.onpolicy.export import export_policy

        return export_policy(self.actor, self.obs_normalizer, self.history)

    def policy(self, deterministic: bool = True) -> Callable[[np.ndarray], Any]:
        """A numpy policy (one raw observation -> one action) that applies the frozen normalizer itself."""
        act = torch_policy(self.actor, deterministic=deterministic)
        rms = self.obs_normalizer
        return act if rms is None else (lambda obs: act(rms.normalize(obs)))


_HISTORY_KEYS = ("env_steps", "wall_time", "eval_return", "eval_std")


class TrainingRun:
    """The bookkeeping of an on-policy run, so each algorithm's file shows only its own loop.

    Owns the seeded vector env (``envs``, current raw observation ``obs``), a separate eval env, the logger,
    an optional dashboard, the progress bar, timings, the evaluation history and the checkpointer. Reads
    ``num_envs, seed, total_steps, eval_every, eval_episodes, stop_at_return, stop_at_metric, checkpoint_every``
    from config.
    Use: ``attach`` the nets, normalizers and optimizers, ``resume``, ``start``, then per update ``rollout``,
    ``log`` and ``end_of_update`` (True: stop), and finally ``finish``.
    """

    def __init__(
        self,
        name: str,
        env_id: str,
        config: Any,
        logger: Logger | None = None,
        dashboard: Any | None = None,
        checkpoint_dir: str | Path | None = None,
        progress: bool = True,
        env_kwargs: dict[str, Any] | None = None,
        eval_fn: Callable[[nn.Module, RunningMeanStd | None], Mapping[str, float]] | None = None,
    ) -> None:
        self.config = config
        self.eval_fn = eval_fn
        self.rng = seed_everything(config.seed)  # python, numpy, torch; the Generator shuffles minibatches
        env_kwargs = dict(env_kwargs or {})
        self.envs = make_vec_env(env_id, config.num_envs, seed=config.seed, **env_kwargs)
        self.obs, _ = self.envs.reset(seed=[config.seed + i for i in range(config.num_envs)])
        self.eval_env = make_env(env_id, **env_kwargs)
        self.logger = logger if logger is not None else Logger(None)
        self.dashboard = dashboard
        self.checkpointer = (
            Checkpointer(checkpoint_dir, every_steps=config.checkpoint_every, keep_last=2)
            if checkpoint_dir is not None
            else None
        )
        self.history: dict[str, list[float]] = {k: [] for k in _HISTORY_KEYS}
        self.timings: dict[str, float] = {
            "env": 0.0, "policy": 0.0, "update": 0.0, "eval": 0.0, "checkpoint": 0.0, "steps": 0.0
        }
        self.last_eval: EvalResult | None = None
        self.finished = False
        self.actor: nn.Module | None = None
        self.critic: nn.Module | None = None
        self.obs_rms: RunningMeanStd | None = None
        self.reward_scaler: RewardScaler | None = None
        self._saved: dict[str, Any] = {}
        self._elapsed_before = 0.0
        self._started = time.perf_counter()
        self._bar = progress_bar(config.total_steps, desc=f"{name} {env_id}") if progress else None
        self._last_eval_step = -1
        self._best: tuple[float, int, dict[str, Any], dict[str, Any] | None] | None = None  # keep_best_metric
        self._closed = False

    def attach(
        self,
        actor: nn.Module,
        critic: nn.Module,
        obs_rms: RunningMeanStd | None,
        reward_scaler: RewardScaler | None,
        **optimizers: torch.optim.Optimizer,
    ) -> None:
        """Register what the rollout uses and what a checkpoint saves (``None`` normalizers are skipped)."""
        self.actor, self.critic, self.obs_rms, self.reward_scaler = actor, critic, obs_rms, reward_scaler
        saved = {"actor": actor, "critic": critic, "obs_rms": obs_rms, "reward_scaler": reward_scaler, **optimizers}
        self._saved = {name: obj for name, obj in saved.items() if obj is not None}

    # -- time ------------------------------------------------------------------------------------------

    @property
    def wall_time(self) -> float:
        """Seconds since the run started (including the time before a resume)."""
        return self._elapsed_before + time.perf_counter() - self._started

    @contextmanager
    def timer(self, key: str) -> Iterator[None]:
        """Add the seconds spent in the block to ``timings[key]``."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.timings[key] = self.timings.get(key, 0.0) + time.perf_counter() - start

    # -- the loop --------------------------------------------------------------------------------------

    def rollout(self, buffer: RolloutBuffer) -> list[tuple[float, int]]:
        """:func:`collect_rollout` from the current observation; returns the episodes that finished."""
        assert self.actor is not None and self.critic is not None, "call attach() first"
        start, env_before = time.perf_counter(), self.timings["env"]
        self.obs, episodes = collect_rollout(
            self.envs, self.obs, self.actor, self.critic, buffer, self.obs_rms, self.reward_scaler, self.timings
        )
        self.timings["policy"] += time.perf_counter() - start - (self.timings["env"] - env_before)
        self.timings["steps"] += buffer.batch_size
        return episodes

    def evaluate(self, step: int, record: bool = True) -> EvalResult:
        """Deterministic actions on the eval env with the normalizer frozen; appended to ``history``."""
        assert self.actor is not None, "call attach() first"
        with self.timer("eval"):
            result = evaluate(
                torch_policy(self.actor, deterministic=True),
                self.eval_env,
                n_episodes=self.config.eval_episodes,
                obs_normalizer=self.obs_rms,
            )
        extra: dict[str, float] = {}
        if self.eval_fn is not None:  # the task's own measures (success rate, tracking error), same points
            with self.timer("eval"):
                extra = {k: float(v) for k, v in self.eval_fn(self.actor, self.obs_rms).items()}
        if record:
            for key, value in zip(_HISTORY_KEYS, (step, self.wall_time, result.mean, result.std)):
                self.history[key].append(float(value))
            for key, value in extra.items():
                self.history.setdefault(key, []).append(value)
            self._emit(step, {"eval_return": result.mean, "eval_std": result.std, **extra})
        self.last_eval, self._last_eval_step = result, step
        if record and self.config.keep_best_metric is not None:
            self._remember_if_best(step, {"eval_return": result.mean, **extra})
        return result

    def _remember_if_best(self, step: int, measures: Mapping[str, float]) -> None:
        """Keep a copy of the actor and normalizer when this evaluation is the best so far (keep_best_metric)."""
        name, sense = self.config.keep_best_metric
        if sense not in ("max", "min"):
            raise ValueError(f"keep_best_metric={(name, sense)!r}: the sense must be 'max' or 'min'.")
        if name not in measures:
            raise KeyError(f"keep_best_metric names {name!r}, which no evaluation measures (it has "
                           f"{sorted(measures)}); pass an eval_fn that returns it.")
        value = float(measures[name])
        best = self._best
        if best is None or (value > best[0] if sense == "max" else value < best[0]):
            rms = copy.deepcopy(self.obs_rms.state_dict()) if self.obs_rms is not None else None
            self._best = (value, step, copy.deepcopy(self.actor.state_dict()), rms)

    def start(self) -> None:
        """Evaluate the initial policy (the 'random policy' point of the curve) unless resuming."""
        if self.config.eval_every and not self.history["env_steps"]:
            self.evaluate(0)

    def log(self, step: int, episodes: list[tuple[float, int]], **scalars: float) -> None:
        """Log one update's scalars, plus the mean return and length of the episodes that finished (if any)."""
        row = {}
        if episodes:
            row["episode_return"] = float(np.mean([r for r, _ in episodes]))
            row["episode_length"] = float(np.mean([n for _, n in episodes]))
        self._emit(step, {**row, **scalars})

    def _emit(self, step: int, row: dict[str, float]) -> None:
        self.logger.log(step, **row)
        if self.dashboard is not None:
            self.dashboard.update(step, **row)
        if self._bar is not None:
            postfix = {"return": row["episode_return"]} if "episode_return" in row else {}
            if "eval_return" in row:
                postfix["eval"] = row["eval_return"]
            self._bar.update(max(step - self._bar.n, 0), **postfix)

    def end_of_update(self, step: int, last: bool = False) -> bool:
        """Evaluate and checkpoint when due; return True when training should stop: after the ``last`` update,
        at ``total_steps``, or once an evaluation reached ``stop_at_return`` or ``stop_at_metric``."""
        cfg = self.config
        if cfg.eval_every and step // cfg.eval_every > max(self._last_eval_step, 0) // cfg.eval_every:
            result = self.evaluate(step)
            if cfg.stop_at_return is not None and result.mean >= cfg.stop_at_return:
                self.finished = True
            if cfg.stop_at_metric is not None and self._metric_passed(*cfg.stop_at_metric):
                self.finished = True
        if last or step >= cfg.total_steps:
            self.finished = True
        if self.checkpointer is not None:
            saved = self._save(step, force=self.finished)
            if saved and not self.finished:
                self._restart_envs(step)
        return self.finished

    def _metric_passed(self, name: str, op: str, value: float) -> bool:
        """Whether the last evaluation's ``name`` (an ``eval_fn`` measure) is ``op`` (">=" or "<=") ``value``."""
        if op not in (">=", "<="):
            raise ValueError(f"stop_at_metric={(name, op, value)!r}: the comparison must be '>=' or '<='.")
        series = self.history.get(name)
        if not series:
            raise KeyError(f"stop_at_metric names {name!r}, which no evaluation measures (the history has "
                           f"{sorted(self.history)}); pass an eval_fn that returns it.")
        last = series[-1]
        return last >= value if op == ">=" else last <= value

    def finish(self, step: int) -> OnPolicyResult:
        """Final evaluation (reused when the last one was at this step), close envs and bar, build the result."""
        assert self.actor is not None and self.critic is not None, "call attach() first"
        if self.last_eval is None or self._last_eval_step != step:
            # a resumed, already finished run re-evaluates without adding a duplicate point to the curve
            self.evaluate(step, record=self._last_eval_step != step)
        assert self.last_eval is not None
        if self._best is not None and self._best[1] != self._last_eval_step:  # the best evaluation's policy
            _, _, actor_state, rms_state = self._best
            self.actor.load_state_dict(actor_state)
            if rms_state is not None and self.obs_rms is not None:
                self.obs_rms.load_state_dict(rms_state)
        self.close()
        return OnPolicyResult(
            actor=self.actor,
            critic=self.critic,
            obs_normalizer=self.obs_rms,
            history={k: list(v) for k, v in self.history.items()},
            final_eval=self.last_eval,
            logger=self.logger,
            env_steps=step,
            wall_time=self.wall_time,
            timings=dict(self.timings),
            config=self.config,
        )

    def close(self) -> None:
        """Close the envs and the progress bar; draw the dashboard's final state (once; later calls do nothing)."""
        if self._closed:
            return
        self._closed = True
        self.envs.close()
        self.eval_env.close()
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self.dashboard is not None:
            self.dashboard.close()

    def __enter__(self) -> TrainingRun:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()  # also when training stops with an exception (e.g. KeyboardInterrupt): envs don't leak

    # -- checkpoints -----------------------------------------------------------------------------------

    def _restart_envs(self, step: int) -> None:
        """Reset every training env with seeds derived from (seed, step): what a resumed run can repeat."""
        base = int(np.random.SeedSequence([self.config.seed, step]).generate_state(1)[0]) % 2**30
        self.obs, _ = self.envs.reset(seed=[base + i for i in range(self.config.num_envs)])
        if self.reward_scaler is not None and self.reward_scaler.returns is not None:
            self.reward_scaler.returns[:] = 0.0  # the discounted returns restart with the episodes

    def resume(self) -> int:
        """Load the newest checkpoint into the attached objects if there is one; return its step (else 0)."""
        if self.checkpointer is None:
            return 0
        step = self.checkpointer.resume(rng=self.rng, **self._saved)
        if step == 0:
            return 0
        extra = self.checkpointer.extra
        self.history = {k: [float(v) for v in values] for k, values in extra["history"].items()}
        self._elapsed_before = float(extra["wall_time"])
        self._started = time.perf_counter()
        self.timings.update({k: float(v) for k, v in extra["timings"].items()})
        self.finished = bool(extra["finished"])
        self._last_eval_step = int(self.history["env_steps"][-1]) if self.history["env_steps"] else -1
        if not self.finished:
            self._restart_envs(step)  # the uninterrupted run restarted its envs right after this checkpoint
        if self._bar is not None:
            self._bar.update(step)
        return step

    def _save(self, step: int, force: bool) -> bool:
        assert self.checkpointer is not None
        extra = {
            "history": {k: list(v) for k, v in self.history.items()},
            "wall_time": self.wall_time,
            "timings": dict(self.timings),
            "finished": self.finished,
        }
        with self.timer("checkpoint"):
            if force:
                return self.checkpointer.save(step, extra=extra, rng=self.rng, **self._saved) is not None
            return self.checkpointer.maybe_save(step, extra=extra, rng=self.rng, **self._saved) is not None
