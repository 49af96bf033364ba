"""The grader's training check of an exercise that trains a trainer's preset from the student's pieces (04's
TD3, 05's D4PG, 06's GAIL): seeds the grader draws, each trained in a kernel of its own that holds only the
student's functions, stopped once an evaluation reaches the bar (else the best evaluation's policy is handed
back), then evaluated here on eval seeds of the grader's (:func:`rlkit.course.exercise.seeds_training_check`).

The student's ``run_<algo>`` is never called: what is trained is the registry's training function with the
student's pieces passed by name, so a ``run_<algo>`` that returns some other policy gains nothing.
"""

from __future__ import annotations

from collections.abc import Sequence

from rlkit.course.exercise import Harness, Make, exported_policy, seeds_training_check
from rlkit.trainers import get_trainer

__all__ = ["preset_training"]

RECIPE = "_train(inputs['seed'], inputs['steps']).export()"


def preset_harness(algo: str, env_id: str, stop_at: float, functions: Sequence[str] | None = None) -> Harness:
    """The kernel the grader trains in: the student's ``functions`` (default: what the registry says ``algo``
    takes), then ``_train(seed, steps)``, the preset with that seed and budget, early-stopped at ``stop_at``."""
    trainer = get_trainer(algo)
    names = tuple(functions or trainer.functions)
    module, _, train_fn = trainer.train_path.partition(":")
    setup = "_PIECES = {" + ", ".join(f"{name!r}: {name}" for name in names) + "}\n" + f"""
from {module} import {train_fn} as _train_algo
from rlkit.trainers import preset as _preset


def _train(seed, steps):
    config = _preset({algo!r}, {env_id!r}, total_steps=steps, seed=seed, stop_at_return={stop_at!r},
                     keep_best_metric=("eval_return", "max"))
    return _train_algo({env_id!r}, config, progress=False, **_PIECES)
"""
    return Harness(names, setup=setup, workers=2)


def preset_training(algo: str, env_id: str, threshold: float, reference_curve: str, runner: str,
                    functions: Sequence[str] | None = None, stop_at: float | None = None) -> Make:
    """The check: ``budget.train_seeds`` grader-drawn seeds of ``algo``'s preset on ``env_id`` for at most
    ``budget.train_steps`` steps each, 2 of 3 at ``threshold`` for full marks, drawn over ``reference_curve``'s
    band; ``runner`` (e.g. ``"run_gail"``) is the notebook's name for the training exercise, for the feedback.
    A seed stops at its first evaluation at ``stop_at`` (default: ``threshold``; a margin above it where a
    policy that has just crossed the bar on the training evaluation's seeds may not hold it on the grader's)."""
    return seeds_training_check(
        RECIPE, lambda budget, seed: {"steps": int(budget.train_steps), "seed": seed},
        lambda value: exported_policy(value, runner), env_id, threshold, reference_curve,
        seeds=lambda budget: budget.train_seeds,
        harness=preset_harness(algo, env_id, threshold if stop_at is None else stop_at, functions))
