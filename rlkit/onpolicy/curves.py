"""Reference learning curves: train a preset over seeds and write eval return vs env steps and wall time to data/.

``rlkit curves ppo HalfCheetah-v5 --seeds 0 1 2 -j 2`` trains each seed in its own process (one torch thread
each), then writes ``data/curves/ppo_HalfCheetah-v5.csv`` (seed, env_steps, wall_s, eval_return, eval_std) and
its provenance (command, seeds, config, versions, machine, final returns) into data/MANIFEST.json.
"""

from __future__ import annotations

import multiprocessing as mp
import statistics
import sys
from dataclasses import asdict
from typing import Any

__all__ = ["curve_name", "make_curves", "train_seed"]


def curve_name(algo: str, env_id: str) -> str:
    """Where the reference curve of ``algo`` on ``env_id`` lives under data/."""
    return f"curves/{algo.lower()}_{env_id}.csv"


def train_seed(algo: str, env_id: str, seed: int, overrides: dict[str, Any]) -> dict[str, Any]:
    """Train one seed of the preset; return its curve and summary (runs in a worker process)."""
    from rlkit.onpolicy.ppo import train_ppo
    from rlkit.onpolicy.presets import preset
    from rlkit.onpolicy.vpg import train_vpg

    cfg = preset(algo, env_id, seed=seed, **overrides)
    train = train_ppo if algo.lower() == "ppo" else train_vpg
    result = train(env_id, cfg, progress=False)
    return {"seed": seed, "history": result.history, "steps_per_s": result.steps_per_s,
            "wall_time": result.wall_time, "final": result.final_eval.mean, "config": asdict(cfg)}


def make_curves(algo: str, env_id: str, seeds: list[int], jobs: int = 1, log: Any = print,
                **overrides: Any) -> str:
    """Train ``seeds`` (``jobs`` at a time) and write the reference curve; returns its data/ name."""
    from rlkit.data import write_curve

    args = [(algo, env_id, s, overrides) for s in seeds]
    if jobs > 1:
        with mp.get_context("spawn").Pool(min(jobs, len(seeds))) as pool:
            runs = pool.starmap(train_seed, args)
    else:
        runs = [train_seed(*a) for a in args]
    rows = []
    for run in runs:
        h = run["history"]
        for steps, wall, ret, std in zip(h["env_steps"], h["wall_time"], h["eval_return"], h["eval_std"]):
            rows.append({"seed": run["seed"], "env_steps": steps, "wall_s": round(wall, 2),
                         "eval_return": round(ret, 2), "eval_std": round(std, 2)})
        log(f"seed {run['seed']}: final eval return {run['final']:.1f} at {h['env_steps'][-1]:,.0f} steps, "
            f"{run['wall_time'] / 60:.1f} min, {run['steps_per_s']:,.0f} training steps/s")
    finals = [r["final"] for r in runs]
    config = {k: v for k, v in runs[0]["config"].items() if k != "seed"}
    notes = (f"{algo.upper()} {env_id}: final deterministic eval return (10 episodes, EVAL_SEEDS) per seed "
             f"{ {r['seed']: round(r['final'], 1) for r in runs} }, mean {statistics.mean(finals):.1f}; wall minutes "
             f"per seed {[round(r['wall_time'] / 60, 1) for r in runs]} with {jobs} seed(s) at a time; "
             f"training steps/s {[round(r['steps_per_s']) for r in runs]}")
    name = curve_name(algo, env_id)
    command = " ".join(["rlkit curves", algo, env_id, "--seeds", *map(str, seeds), "-j", str(jobs),
                        *[f"--set {k}={v}" for k, v in overrides.items()]])
    write_curve(name, rows, {"command": command, "seeds": list(seeds), "config": config, "notes": notes})
    log(f"wrote data/{name}")
    return name


if __name__ == "__main__":  # pragma: no cover - `rlkit curves` is the entry point
    sys.exit("use: rlkit curves ALGO ENV --seeds ...")
