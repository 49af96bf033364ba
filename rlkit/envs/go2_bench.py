"""``go2_throughput``: env steps/s of :class:`~rlkit.envs.go2.Go2VecEnv` under random actions.

Each row times the full ``step`` (physics, state, reward terms, observation, autoreset) with actions drawn
ahead, rows measured in alternating rounds in one process, so that a machine shared with other jobs
slows every row alike and the ratios stay fair. Besides wall-clock steps/s each row reports steps per
CPU-second of this process (all its threads), which other jobs disturb much less, and the fraction of the
step spent inside MuJoCo.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from rlkit.envs.go2 import Go2Config, Go2VecEnv, ObservationFn

__all__ = ["DEFAULT_VARIANTS", "go2_throughput"]

# name -> Go2Config changes; the baseline is the config passed in (default Go2Config())
DEFAULT_VARIANTS: dict[str, dict[str, Any]] = {
    "2 threads (default)": {"nthread": 2},
    "1 thread": {"nthread": 1},
    "2 threads, Newton solver": {"nthread": 2, "solver": "newton"},
    "2 threads, feet-only contacts": {"nthread": 2, "collisions": "feet"},
    "2 threads, dt 0.01 x 2 ('fast')": {"nthread": 2, "sim_dt": 0.01, "decimation": 2},
}


def _time_env(env: Go2VecEnv, actions: np.ndarray, steps: int) -> tuple[float, float, float]:
    """(wall s, CPU s, s inside batch.step) of ``steps`` env steps."""
    physics = 0.0
    inner = env.batch.step

    def timed_step(*args: Any, **kwargs: Any) -> None:
        nonlocal physics
        t = time.perf_counter()
        inner(*args, **kwargs)
        physics += time.perf_counter() - t

    env.batch.step = timed_step  # type: ignore[method-assign]
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for t in range(steps):
        env.step(actions[t % len(actions)])
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    env.batch.step = inner  # type: ignore[method-assign]
    return wall, cpu, physics


def go2_throughput(
    num_envs: int = 256,
    steps: int = 51_200,
    rounds: int = 3,
    config: Go2Config | None = None,
    variants: Mapping[str, Mapping[str, Any]] | Sequence[str] | None = None,
    seed: int = 0,
    log: Callable[[str], None] = print,
    observation_fn: ObservationFn | None = None,
    reward_fns: Mapping[str, Callable[..., np.ndarray]] | None = None,
) -> dict[str, Any]:
    """Env steps/s (robot control steps per second) of ``num_envs`` Go2 robots under uniform random actions.

    ``steps`` env steps (``steps // num_envs`` batched calls) per row and round, after 20 warm-up calls;
    ``variants`` maps row names to config changes (default :data:`DEFAULT_VARIANTS`; a list picks names
    from it). Prints a table of medians over ``rounds`` and returns ``{row: {"steps_per_s", "rates",
    "steps_per_cpu_s", "physics_fraction"}}`` plus the settings and the load average. ``observation_fn`` and
    ``reward_fns``: the observation and reward terms of notebook 09 (yours; ``rlkit bench go2`` takes the
    answer key's with the switch ``RLKIT_REFERENCE_ANSWERS=1``, see :mod:`rlkit.resolve`).
    """
    base = config if config is not None else Go2Config()
    if variants is None:
        rows = dict(DEFAULT_VARIANTS)
    elif isinstance(variants, Mapping):
        rows = {k: dict(v) for k, v in variants.items()}
    else:
        rows = {k: DEFAULT_VARIANTS[k] for k in variants}
    calls = max(steps // num_envs, 1)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (64, num_envs, 12)).astype(np.float32)
    envs = {name: Go2VecEnv(num_envs, replace(base, **changes), seed=seed, observation_fn=observation_fn,
                            reward_fns=reward_fns) for name, changes in rows.items()}
    for env in envs.values():
        env.reset(seed=seed)
        _time_env(env, actions, 20)
    load_before = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    results: dict[str, dict[str, Any]] = {name: {"rates": [], "cpu_rates": [], "physics": []} for name in rows}
    for _ in range(rounds):
        for name, env in envs.items():
            wall, cpu, physics = _time_env(env, actions, calls)
            results[name]["rates"].append(calls * num_envs / wall)
            results[name]["cpu_rates"].append(calls * num_envs / cpu)
            results[name]["physics"].append(physics / wall)
    for env in envs.values():
        env.close()
    load_after = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")

    log(f"Go2VecEnv throughput: {num_envs} robots, uniform random actions, {calls * num_envs:,} env steps per "
        f"row x {rounds} rounds; control dt {base.control_dt:g} s; {os.cpu_count()} CPUs, load average "
        f"{load_before:.1f} -> {load_after:.1f} (other jobs slow every row alike)")
    log(f"{'variant':34s} {'env steps/s':>12s} {'per CPU-s':>10s} {'in MuJoCo':>10s} {'vs first':>9s}")
    first = None
    out: dict[str, Any] = {"num_envs": num_envs, "steps": calls * num_envs, "rounds": rounds,
                           "load_average": (load_before, load_after)}
    for name, r in results.items():
        rate = statistics.median(r["rates"])
        first = rate if first is None else first
        out[name] = {"steps_per_s": rate, "rates": r["rates"], "steps_per_cpu_s": statistics.median(r["cpu_rates"]),
                     "physics_fraction": statistics.median(r["physics"])}
        log(f"{name:34s} {rate:12,.0f} {out[name]['steps_per_cpu_s']:10,.0f} "
            f"{out[name]['physics_fraction']:10.0%} {rate / first:8.2f}x")
    return out


if __name__ == "__main__":  # python -m rlkit.envs.go2_bench (as `rlkit bench go2`: the answer key's functions)
    from rlkit.resolve import use_reference_answers

    with use_reference_answers():
        go2_throughput()
