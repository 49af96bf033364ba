"""Public self-checks for 00_setup."""

from __future__ import annotations

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Check, Outcome, Probe, ProbeResult, Suite


def _make_random_return(rng: np.random.Generator, budget: Budget):
    # every step of CartPole pays 1, so the return is the episode length: between 8 and 500
    code = "[random_return(__import__('gymnasium').make('CartPole-v1'), s) for s in (0, 0, 1)]"

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value
        if not isinstance(got, list) or not all(isinstance(g, int | float) for g in got):
            return Outcome.failed("random_return must return a number.")
        if not all(8 <= g <= 500 for g in got):
            return Outcome.failed(f"CartPole returns lie in [8, 500]; got {got}.")
        if got[0] != got[1]:
            return Outcome.failed("the same seed must give the same return: seed both reset and the action space.")
        return Outcome.passed()

    return [Probe(code)], verify


SUITE = Suite("00_setup", [
    Check("ex1_random_return", "random_return", 2, _make_random_return,
          hint="seed both the env (at reset) and its action space, or the random actions differ from run to run; "
               "add up the rewards until the episode is terminated or truncated."),
])
