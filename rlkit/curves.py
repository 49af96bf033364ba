"""Reference learning curves: train a preset of any trainer (:mod:`rlkit.trainers`) over seeds and write eval
return vs env steps and wall time to data/.

``rlkit curves ppo HalfCheetah-v5 --seeds 0 1 2 -j 2`` trains each seed in its own process (one torch thread
each), then writes ``data/curves/ppo_HalfCheetah-v5.csv`` (seed, env_steps, wall_s, eval_return, eval_std) and
its provenance (command, seeds, config, versions, machine, final returns) into data/MANIFEST.json. A run of
hours takes ``--checkpoint-dir DIR``: each seed checkpoints to ``DIR/seed<N>``, and the same command again resumes.

Tasks with measures of their own add columns: the hammer envs (``rlkit curves ppo rlkit/Hammer-v0``, written
to ``curves/ppo_rlkit-Hammer-v0.csv``) log ``success_rate``, ``nail_depth`` and each reward term's
per-episode sum, raw (``term_<name>``) and weighted (``return_<name>``), at every evaluation.
"""

from __future__ import annotations

import multiprocessing as mp
import re
import statistics
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

__all__ = ["CheckpointMismatchError", "claim_checkpoint_dir", "curve_name", "make_curves", "task_eval_fn", "train_seed"]

_HISTORY = ("env_steps", "wall_time", "eval_return", "eval_std")


def curve_name(algo: str, env_id: str, variant: str | None = None) -> str:
    """Where the reference curve of ``algo`` (or its ``variant``, an ablation's arm) on ``env_id`` lives under
    data/ (a namespace's "/" and the "dmc:" prefix's ":" become "-", so every name is a portable file name)."""
    if variant is not None and not re.fullmatch(r"[a-z0-9][a-z0-9.+-]*", variant):
        raise ValueError(f"variant {variant!r}: use lower-case letters, digits, '.', '+' and '-' (e.g. 'no-nstep')")
    label = algo.lower() if variant is None else f"{algo.lower()}-{variant}"
    return f"curves/{label}_{env_id.replace('/', '-').replace(':', '-')}.csv"


def task_eval_fn(env_id: str) -> Any:
    """The task's own measures at each evaluation (``train_ppo``'s ``eval_fn``), or None: success rate and
    reward-term sums for the hammer envs (under the env's own weights)."""
    import gymnasium as gym

    import rlkit.envs  # noqa: F401  (registers rlkit/Hammer-v0 and friends)

    spec = gym.registry.get(env_id)
    if spec is None or spec.entry_point != "rlkit.envs.hammer:HammerEnv":
        return None
    from rlkit.envs.hammer import hammer_eval_fn

    return hammer_eval_fn(spec.kwargs.get("weights"))


def train_seed(algo: str, env_id: str, seed: int, overrides: dict[str, Any],
               log_dir: str | None = None, checkpoint_dir: str | None = None) -> dict[str, Any]:
    """Train one seed of the preset with the trainer the registry names; return its curve and summary (runs in a
    worker process). With ``log_dir`` the run's rows go to ``log_dir/seed<seed>/progress.csv`` as it trains;
    with ``checkpoint_dir`` it checkpoints to ``checkpoint_dir/seed<seed>`` and resumes from there."""
    from rlkit.logger import Logger
    from rlkit.trainers import get_trainer, preset

    trainer = get_trainer(algo)
    cfg = preset(algo, env_id, seed=seed, **overrides)
    eval_fn = task_eval_fn(env_id) if trainer.takes_eval_fn else None
    kwargs: dict[str, Any] = {"eval_fn": eval_fn} if eval_fn is not None else {}
    if log_dir is not None:
        kwargs["logger"] = Logger(Path(log_dir) / f"seed{seed}", tensorboard=False)
    if checkpoint_dir is not None:
        kwargs["checkpoint_dir"] = claim_checkpoint_dir(Path(checkpoint_dir) / f"seed{seed}", algo, env_id, cfg)
    result = trainer.train(env_id, cfg, progress=False, **kwargs)
    return {"seed": seed, "history": result.history, "steps_per_s": result.steps_per_s,
            "wall_time": result.wall_time, "final": result.final_eval.mean, "config": asdict(cfg)}


class CheckpointMismatchError(ValueError):
    """A checkpoint directory that holds another run's checkpoints (another trainer, task or config)."""


def claim_checkpoint_dir(directory: Path, algo: str, env_id: str, cfg: Any) -> Path:
    """``directory`` for one seed's checkpoints, holding ``run.json`` (trainer, task, config): a rerun resumes
    only a run of the same command, and any other gets an error naming the fields that differ."""
    import json

    from rlkit.atomic import atomic_write_text

    wanted = json.loads(json.dumps({"algo": algo, "env_id": env_id, "config": asdict(cfg)}, default=str))
    path = directory / "run.json"
    if path.is_file():
        held = json.loads(path.read_text())
        if held != wanted:
            fields = sorted({k for k in {*held.get("config", {}), *wanted["config"]}
                             if held.get("config", {}).get(k) != wanted["config"].get(k)})
            what = fields or [k for k in ("algo", "env_id") if held.get(k) != wanted[k]]
            raise CheckpointMismatchError(
                f"{directory} holds the checkpoints of another run ({held.get('algo')} {held.get('env_id')}; "
                f"differing: {', '.join(what)}): pass a fresh --checkpoint-dir, or rerun the command that made it "
                "to resume")
    else:
        directory.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(wanted, indent=1, sort_keys=True))
    return directory


def make_curves(algo: str, env_id: str, seeds: list[int], jobs: int = 1, log: Any = print,
                variant: str | None = None, log_dir: str | None = None, checkpoint_dir: str | None = None,
                **overrides: Any) -> str:
    """Train ``seeds`` (``jobs`` at a time) and write the reference curve; returns its data/ name. ``log_dir``:
    each seed's rows as it trains (to watch a long run), in ``log_dir/seed<seed>/progress.csv``.
    ``checkpoint_dir``: each seed checkpoints to ``checkpoint_dir/seed<seed>`` every ``checkpoint_every`` env
    steps, and the same command run again resumes every seed where its newest checkpoint left off (a run of
    hours survives an interrupt; a finished seed is only evaluated again)."""
    from rlkit.data import write_curve

    args = [(algo, env_id, s, overrides, log_dir, checkpoint_dir) for s in seeds]
    if jobs > 1:
        with mp.get_context("spawn").Pool(min(jobs, len(seeds))) as pool:
            runs = pool.starmap(train_seed, args)
    else:
        runs = [train_seed(*a) for a in args]
    rows = []
    for run in runs:
        h = run["history"]
        extra = [k for k in h if k not in _HISTORY and len(h[k]) == len(h["env_steps"])]  # the task's measures
        for i, (steps, wall, ret, std) in enumerate(zip(*(h[k] for k in _HISTORY))):
            rows.append({"seed": run["seed"], "env_steps": steps, "wall_s": round(wall, 2),
                         "eval_return": round(ret, 2), "eval_std": round(std, 2),
                         **{k: round(float(h[k][i]), 4) for k in extra}})
        success = f", success rate {h['success_rate'][-1]:.0%}" if "success_rate" in extra else ""
        log(f"seed {run['seed']}: final eval return {run['final']:.1f}{success} at {h['env_steps'][-1]:,.0f} steps, "
            f"{run['wall_time'] / 60:.1f} min, {run['steps_per_s']:,.0f} training steps/s")
    finals = [r["final"] for r in runs]
    config = {k: v for k, v in runs[0]["config"].items() if k != "seed"}
    notes = (f"{algo.upper()} {env_id}: final deterministic eval return (10 episodes, EVAL_SEEDS) per seed "
             f"{ {r['seed']: round(r['final'], 1) for r in runs} }, mean {statistics.mean(finals):.1f}; wall minutes "
             f"per seed {[round(r['wall_time'] / 60, 1) for r in runs]} with {jobs} seed(s) at a time; "
             f"training steps/s {[round(r['steps_per_s']) for r in runs]}")
    if checkpoint_dir is not None:
        notes += (f"; checkpointed every {config.get('checkpoint_every')} env steps (--checkpoint-dir): a seed resumed "
                  "after an interrupt counts the wall time of its segments, not the steps it redid")
    if all("success_rate" in r["history"] for r in runs):
        notes += (f"; final success rate per seed { {r['seed']: r['history']['success_rate'][-1] for r in runs} }, "
                  f"first eval step with success >= 0.8 per seed "
                  f"{ {r['seed']: _first_at(r['history'], 'success_rate', 0.8) for r in runs} }")
    name = curve_name(algo, env_id, variant)
    command = " ".join(["rlkit curves", algo, env_id, "--seeds", *map(str, seeds), "-j", str(jobs),
                        *[f"--set {k}={v}" for k, v in overrides.items()],
                        *([f"--variant {variant}"] if variant else [])])
    write_curve(name, rows, {"command": command, "seeds": list(seeds), "config": config, "notes": notes})
    log(f"wrote data/{name}")
    return name


def _first_at(history: dict[str, list[float]], key: str, level: float) -> list[float] | None:
    """``[env_steps, wall_s]`` of the first evaluation with ``history[key] >= level``, or None."""
    for steps, wall, value in zip(history["env_steps"], history["wall_time"], history[key]):
        if value >= level:
            return [int(steps), round(wall, 1)]
    return None


if __name__ == "__main__":  # pragma: no cover - `rlkit curves` is the entry point
    sys.exit("use: rlkit curves ALGO ENV --seeds ...")
