"""The public self-check of a training exercise that runs a trainer's preset: one short run in the student's
kernel with their ``run_<algo>`` (04's TD3, 05's D4PG, 06's GAIL), judged on the best evaluation it logged.

The grader's version (``rlkit.grading.hidden.preset_training``) trains the student's pieces in a kernel of
its own on seeds it draws, and evaluates the policies itself; this one only tells a student early that the
run learns.
"""

from __future__ import annotations

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Make, Outcome, Probe, ProbeResult, as_array

__all__ = ["preset_training_check"]


def preset_training_check(runner: str, algo: str, env_id: str, stop_at: float, judged_from: int, floor: float,
                          advice: str) -> Make:
    """``runner(env_id, preset(algo, env_id, total_steps=budget.train_steps, seed=0, stop_at_return=stop_at),
    progress=False).export()`` in the student's kernel. It fails when the result is not a trainer's, has no
    evaluations, or (with at least ``judged_from`` steps in the budget, so never in smoke) its best evaluation
    stays below ``floor``; ``advice`` is what the failure tells the student to look at."""
    probe_code = (f"{runner}({env_id!r}, __import__('rlkit.trainers', fromlist=['preset']).preset({algo!r}, "
                  f"{env_id!r}, total_steps=inputs['steps'], seed=inputs['seed'], stop_at_return={stop_at!r}), "
                  "progress=False).export()")
    trainer = f"train_{algo}"

    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], object]:
        steps = int(budget.train_steps)

        def verify(results: list[ProbeResult]) -> Outcome:
            value = results[0].value
            if not isinstance(value, dict) or not {"spec", "state_dict", "history"} <= set(value):
                return Outcome.failed(f"{runner} must return {trainer}'s result (its .export() has spec, "
                                      "state_dict, history).")
            returns = as_array(value["history"].get("eval_return"))
            if returns is None or returns.size == 0:
                return Outcome.failed("the run has no evaluations in its history.")
            trained = int(value["history"]["env_steps"][-1])
            if steps >= judged_from and returns.max() < floor:
                return Outcome.failed(f"after {trained:,} steps the best eval return is {returns.max():.0f}; "
                                      f"{advice}")
            return Outcome.passed(f"best eval return {returns.max():.0f} after {trained:,} env steps",
                                  show_on_pass=steps >= judged_from)

        return [Probe(probe_code, {"steps": steps, "seed": 0})], verify

    return make
