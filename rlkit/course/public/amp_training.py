"""The public self-check of 07_amp's ``run_amp``: a short AMP run in the student's kernel that proves the wiring
(every piece reaches ``train_amp``, the run evaluates and exports); the notebook's own trot run then shows
whether it learns, and the grader (``rlkit.grading.hidden.amp_training``) trains the pieces itself.
"""

from __future__ import annotations

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Make, Outcome, Probe, ProbeResult, as_array

__all__ = ["amp_run_check"]

GAIT_KEYS = ("amp_score", "gait_match", "sync_diagonal", "foot_clearance", "speed_error")


def amp_run_check(runner: str = "run_amp") -> Make:
    """``runner(AMPConfig(total_steps=budget.check_steps, ...), progress=False).export()`` in the student's
    kernel; fails when it is not train_amp's result or its evaluations lack the Go2 and gait measures."""
    probe_code = (f"{runner}(__import__('rlkit.imitation.amp', fromlist=['AMPConfig']).AMPConfig("
                  "total_steps=inputs['steps'], eval_every=inputs['steps'], seed=0), progress=False).export()")

    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], object]:
        steps = int(budget.check_steps)

        def verify(results: list[ProbeResult]) -> Outcome:
            value = results[0].value
            if not isinstance(value, dict) or not {"spec", "state_dict", "history"} <= set(value):
                return Outcome.failed(f"{runner} must return train_amp's result (its .export() has spec, "
                                      "state_dict, history).")
            history = value["history"]
            missing = [k for k in GAIT_KEYS if as_array(history.get(k)) is None]
            if missing:
                return Outcome.failed(f"the run's evaluations have no {missing}: return train_amp(...)'s result "
                                      "itself, with its own evaluation (do not pass eval_fn).")
            spec = value["spec"] if isinstance(value["spec"], dict) else {}
            if spec.get("obs_dim") not in (None, 48):
                return Outcome.failed(f"the policy observes {spec.get('obs_dim')} numbers; pass your 48-D "
                                      "observation from notebook 09 as observation_fn.")
            trained = int(history["env_steps"][-1])
            return Outcome.passed(f"train_amp ran {trained:,} steps with your pieces; evaluation: AMP score "
                                  f"{float(as_array(history['amp_score'])[-1]):.0f} %", show_on_pass=False)

        return [Probe(probe_code, {"steps": steps})], verify

    return make
