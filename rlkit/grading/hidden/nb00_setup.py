"""Hidden checks for 00_setup: the grader replays the same seeded random episodes in its own process."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Check, Outcome, Probe, ProbeResult, Suite

ENVS = ("CartPole-v1", "Pendulum-v1", "MountainCar-v0")


def _reference(env_id: str, seed: int) -> float:
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    total, done = 0.0, False
    while not done:
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        total, done = total + float(reward), terminated or truncated
    return total


def _make_random_return(rng: np.random.Generator, budget: Budget):
    cases = [{"env_id": e, "seed": int(rng.integers(10**6))} for e in ENVS]
    code = "[random_return(__import__('gymnasium').make(c['env_id']), c['seed']) for c in inputs['cases']]"

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value
        if not isinstance(got, list) or len(got) != len(cases):
            return Outcome.failed("random_return did not return one number per call.")
        for case, g in zip(cases, got):
            want = _reference(**case)
            if not isinstance(g, int | float) or not np.isclose(g, want, atol=1e-6):
                return Outcome.failed(f"{case['env_id']} with seed {case['seed']}: expected {want:.4f}, got {g!r}. "
                                      "Seed reset and the action space with the same seed.")
        return Outcome.passed("returns match the grader's own seeded episodes")

    return [Probe(code, {"cases": cases})], verify


SUITE = Suite("00_setup", [Check("ex1_random_return", "random_return", 2, _make_random_return)])
