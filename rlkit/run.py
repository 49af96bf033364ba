"""The run loop every trainer shares: envs, evaluation, logging, progress, early stops and checkpoints.

A trainer (VPG and PPO in :mod:`rlkit.onpolicy`, DDPG and TD3 in :mod:`rlkit.offpolicy`) owns only its
algorithm: how it acts, what it stores and how it updates. Everything else of a run is here, written once:

- :class:`RunConfig`, the typed fields the loop reads (a trainer's config subclasses it);
- :class:`Run`, the bookkeeping: a seeded vector env and its current raw observation, a separate eval env,
  deterministic evaluation on the fixed eval seeds, the task's own measures (``eval_fn``), the logger, the
  dashboard, the progress bar, timings, the evaluation history, ``stop_at_return`` / ``stop_at_metric`` /
  ``keep_best_metric`` and atomic, resumable checkpoints of whatever the trainer registers;
- :class:`RunResult`, what a trainer returns.

Use: ``attach`` the objects a checkpoint saves, ``resume``, ``start``, then per iteration the trainer's own
collection and update, ``log`` and ``end_of_update`` (True: stop), and finally ``finish``.

Checkpoints cannot hold the simulators' internal state. A trainer chooses what happens to the episodes in
progress: ``restart_envs_at_checkpoint=True`` (the on-policy trainers) restarts the envs with seeds derived
from (seed, step) right after every checkpoint and on resume, so a resumed run repeats the uninterrupted one
exactly; ``False`` (the off-policy trainers, whose n-step windows and replay would be cut at every
checkpoint) restarts them only on resume, and calls ``on_env_restart`` so the trainer can end the episodes
in progress there as truncations.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.distributions import Distribution

from rlkit.checkpoint import Checkpointer
from rlkit.envs import make_env, make_vec_env
from rlkit.evaluation import EvalResult, evaluate, torch_policy
from rlkit.logger import Logger
from rlkit.normalizer import RunningMeanStd
from rlkit.progress import progress as progress_bar
from rlkit.seeding import seed_everything

__all__ = ["HISTORY_KEYS", "Run", "RunConfig", "RunResult", "finished_episodes", "torch_settings"]

HISTORY_KEYS = ("env_steps", "wall_time", "eval_return", "eval_std", "eval_length")


@dataclass
class RunConfig:
    """The fields of a config that :class:`Run` reads; each trainer's config adds its algorithm's own."""

    num_envs: int = 1  # parallel envs in one synchronous vector env
    total_steps: int = 100_000  # env steps to train for (summed over envs)
    eval_every: int | None = 10_000  # env steps between evaluations (None: only at the end)
    eval_episodes: int = 10  # episodes per evaluation (seeds rlkit.evaluation.EVAL_SEEDS)
    stop_at_return: float | None = None  # stop once an evaluation's mean return reaches this
    # stop once an evaluation's eval_fn measure passes a bar: (name, ">=" or "<=", value), e.g. the grader's
    # early stop ("success_rate", ">=", 0.8)
    stop_at_metric: tuple[str, str, float] | None = None
    # hand back the policy of the best evaluation, not the last: (name, "max" or "min") of an eval_fn measure
    # or "eval_return" (kept in memory: a resumed run keeps only what it evaluates after the resume)
    keep_best_metric: tuple[str, str] | None = None
    checkpoint_every: int = 100_000  # env steps between checkpoints (when a checkpoint_dir is given)
    torch_threads: int | None = 1  # torch threads while training (None: leave the setting alone)
    seed: int = 0  # seeds torch, numpy, python and the envs (env i gets seed + i)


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


def finished_episodes(infos: Mapping[str, Any]) -> list[tuple[float, int]]:
    """(return, length) of the episodes that ended this step, from RecordEpisodeStatistics' ``infos``."""
    if "_episode" not in infos or not infos["_episode"].any():
        return []
    done = infos["_episode"]
    return list(zip(infos["episode"]["r"][done].tolist(), infos["episode"]["l"][done].tolist()))


@dataclass
class RunResult:
    """What a training run returns: the nets, the frozen normalizer, the evaluation curve and timings.

    ``history`` has equal-length lists ``env_steps``, ``wall_time`` (seconds since the start, resumed runs
    included), ``eval_return``, ``eval_std`` and ``eval_length`` (the mean episode length), plus the ``eval_fn``
    measures. ``timings`` splits the training time into ``env`` (inside ``envs.step``), ``policy`` (the rest of
    the collection), ``update``, ``eval`` and ``checkpoint``; ``steps`` counts the env steps collected in this process.
    """

    actor: nn.Module
    critic: nn.Module | None
    obs_normalizer: RunningMeanStd | None
    history: dict[str, list[float]]
    final_eval: EvalResult  # the returned actor's: the last evaluation, or the best one with keep_best_metric
    logger: Logger
    env_steps: int
    wall_time: float
    timings: dict[str, float]
    config: Any = None
    extras: dict[str, Any] = field(default_factory=dict)  # what else the trainer learned (GAIL's discriminator)

    @property
    def steps_per_s(self) -> float:
        """Env steps per second of training (collection + update; evaluation and checkpoints excluded)."""
        train = self.timings.get("env", 0.0) + self.timings.get("policy", 0.0) + self.timings.get("update", 0.0)
        return self.timings.get("steps", self.env_steps) / train if train > 0 else float("nan")

    def solved_at(self, threshold: float) -> tuple[int, float] | None:
        """(env steps, wall seconds) of the first evaluation with mean return >= ``threshold``, or None."""
        for steps, wall, ret in zip(self.history["env_steps"], self.history["wall_time"], self.history["eval_return"]):
            if ret >= threshold:
                return int(steps), float(wall)
        return None

    def export(self) -> dict[str, Any]:
        """The actor, frozen normalizer and curve as plain data (see :mod:`rlkit.export`)."""
        from rlkit.export import export_policy

        return export_policy(self.actor, self.obs_normalizer, self.history)

    def policy(self, deterministic: bool = True) -> Callable[[np.ndarray], Any]:
        """A numpy policy (one raw observation -> one action) that applies the frozen normalizer itself."""
        act = torch_policy(self.actor, deterministic=deterministic)
        rms = self.obs_normalizer
        return act if rms is None else (lambda obs: act(rms.normalize(obs)))


class Run:
    """The bookkeeping of one training run, so each trainer's file shows only its own algorithm.

    Owns the seeded vector env (``envs``, current raw observation ``obs``), a separate eval env, the logger,
    an optional dashboard, the progress bar, timings, the evaluation history and the checkpointer; reads the
    fields of :class:`RunConfig` from ``config``.
    """

    restart_envs_at_checkpoint = False

    def __init__(
        self,
        name: str,
        env_id: str,
        config: RunConfig,
        logger: Logger | None = None,
        dashboard: Any | None = None,
        checkpoint_dir: str | Path | None = None,
        progress: bool = True,
        env_kwargs: dict[str, Any] | None = None,
        eval_fn: Callable[[nn.Module, RunningMeanStd | None], Mapping[str, float]] | None = None,
    ) -> None:
        if not isinstance(config, RunConfig):
            raise TypeError(f"{name}: config must be a RunConfig (e.g. the trainer's own config class), "
                            f"got {type(config).__name__}")
        self.config = config
        self.eval_fn = eval_fn
        self.rng = seed_everything(config.seed)  # python, numpy, torch; the Generator the trainer samples with
        env_kwargs = dict(env_kwargs or {})
        self.env_id, self.env_kwargs = env_id, env_kwargs  # what a trainer's own actor processes rebuild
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
        self.history: dict[str, list[float]] = {k: [] for k in HISTORY_KEYS}
        self.timings: dict[str, float] = {
            "env": 0.0, "policy": 0.0, "update": 0.0, "eval": 0.0, "checkpoint": 0.0, "steps": 0.0
        }
        self.last_eval: EvalResult | None = None
        self.finished = False
        self.actor: nn.Module | None = None
        self.critic: nn.Module | None = None
        self.obs_rms: RunningMeanStd | None = None
        self._saved: dict[str, Any] = {}
        self._elapsed_before = 0.0
        self._started = time.perf_counter()
        self._bar = progress_bar(config.total_steps, desc=f"{name} {env_id}") if progress else None
        self._last_eval_step = -1
        # keep_best_metric: (value, step, actor state, normalizer state, that evaluation's EvalResult)
        self._best: tuple[float, int, dict[str, Any], dict[str, Any] | None, EvalResult] | None = None
        self._closed = False

    def attach(self, actor: nn.Module, obs_rms: RunningMeanStd | None = None, critic: nn.Module | None = None,
               **objects: Any) -> None:
        """Register the policy that evaluation runs (``actor``, on observations normalized by ``obs_rms``),
        the critic the result hands back, and everything else a checkpoint saves (optimizers, target nets,
        normalizers, replay: anything with ``state_dict``/``load_state_dict``; ``None`` values are skipped)."""
        self.actor, self.critic, self.obs_rms = actor, critic, obs_rms
        saved = {"actor": actor, "critic": critic, "obs_rms": obs_rms, **objects}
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

    # -- evaluation and logging ------------------------------------------------------------------------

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
            length = float(np.mean(result.lengths))  # episodes that end early show here (GAIL's reward bias)
            for key, value in zip(HISTORY_KEYS, (step, self.wall_time, result.mean, result.std, length)):
                self.history.setdefault(key, []).append(float(value))  # (a checkpoint from before a key)
            for key, value in extra.items():
                self.history.setdefault(key, []).append(value)
            self._emit(step, {"eval_return": result.mean, "eval_std": result.std, "eval_length": length, **extra})
        self.last_eval, self._last_eval_step = result, step
        if record and self.config.keep_best_metric is not None:
            self._remember_if_best(step, {"eval_return": result.mean, **extra}, result)
        return result

    def _remember_if_best(self, step: int, measures: Mapping[str, float], result: EvalResult) -> None:
        """Keep a copy of the actor and normalizer when this evaluation is the best so far (keep_best_metric)."""
        assert self.actor is not None and self.config.keep_best_metric is not None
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
            self._best = (value, step, copy.deepcopy(self.actor.state_dict()), rms, result)

    def start(self) -> None:
        """Evaluate the initial policy (the 'random policy' point of the curve) unless resuming."""
        if self.config.eval_every and not self.history["env_steps"]:
            self.evaluate(0)

    def log(self, step: int, episodes: list[tuple[float, int]], **scalars: float) -> None:
        """Log one iteration's scalars, plus the mean return and length of the episodes that finished (if any)."""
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

    # -- stopping --------------------------------------------------------------------------------------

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
            if saved and not self.finished and self.restart_envs_at_checkpoint:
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

    def finish(self, step: int) -> RunResult:
        """Final evaluation (reused when the last one was at this step), close envs and bar, build the result."""
        assert self.actor is not None, "call attach() first"
        if self.last_eval is None or self._last_eval_step != step:
            # a resumed, already finished run re-evaluates without adding a duplicate point to the curve
            self.evaluate(step, record=self._last_eval_step != step)
        assert self.last_eval is not None
        final_eval = self.last_eval
        if self._best is not None and self._best[1] != self._last_eval_step:  # the best evaluation's policy
            _, _, actor_state, rms_state, final_eval = self._best  # and its evaluation, not the last one's
            self.actor.load_state_dict(actor_state)
            if rms_state is not None and self.obs_rms is not None:
                self.obs_rms.load_state_dict(rms_state)
        self.close()
        return RunResult(
            actor=self.actor,
            critic=self.critic,
            obs_normalizer=self.obs_rms,
            history={k: list(v) for k, v in self.history.items()},
            final_eval=final_eval,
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

    def __enter__(self) -> Run:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()  # also when training stops with an exception (e.g. KeyboardInterrupt): envs don't leak

    # -- checkpoints -----------------------------------------------------------------------------------

    def on_env_restart(self) -> None:
        """Called after the training envs restarted: a trainer resets what follows the episodes in progress
        (the reward scaler's discounted returns, the n-step windows, the OU noise state)."""

    def _restart_envs(self, step: int) -> None:
        """Reset every training env with seeds derived from (seed, step): what a resumed run can repeat."""
        base = int(np.random.SeedSequence([self.config.seed, step]).generate_state(1)[0]) % 2**30
        self.obs, _ = self.envs.reset(seed=[base + i for i in range(self.config.num_envs)])
        self.on_env_restart()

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
            self._restart_envs(step)  # the simulators' state is not in the checkpoint: the episodes restart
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
