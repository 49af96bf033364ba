"""The training check of 07_amp (instructor only): the grader trains AMP on the Go2 from the student's pieces
in a kernel of its own, then scores the policy itself on tracking and on the contact pattern.

The pieces are notebook 03's PPO functions, notebook 09's 48-D observation and two tracking terms, and notebook
07's AMP observation, discriminator loss, gradient penalty, style reward and task/style combination: what
``run_amp`` hands to ``train_amp``. The student's own run never reaches the verdict. The grader evaluates 12
robots commanded 0.5 m/s forward for 20 s from its own start states (a seed it draws), observing them through
the reference 48-D layout, and scores :func:`rlkit.imitation.amp.amp_score`: the lower of the tracking score
(100 = on speed, 80 = 0.1 m/s off, a fallen robot counted as standing) and 100 x the match of the legs'
contact pattern with the trot clip's. A policy that walks on command in any other gait, or shuffles, or trots
at the wrong speed, stays below the bar.
"""

from __future__ import annotations

from typing import Any

from rlkit.course.exercise import Harness, seeds_training_check
from rlkit.course.public.nb09_go2_lab import go2_policy
from rlkit.grading.hidden import nb03_ppo as ppo_checks

__all__ = ["AMP_FUNCTIONS", "EARLY_STOP", "HARNESS", "THRESHOLD", "amp_training_check"]

AMP_FUNCTIONS = ("amp_observation", "amp_discriminator_loss", "amp_gradient_penalty", "amp_style_reward",
                 "combined_reward")
GO2_FUNCTIONS = ("observation", "tracking_lin_vel", "tracking_ang_vel")
# amp_score %: within 0.2 m/s of 0.5 m/s and a gait match >= 0.60 with the trot. Measured: the reference runs'
# training evaluations after 2M steps scored 86, 88 and 80 (data/curves/amp-trot_go2.csv), and the solution
# trained by the grader on a seed of its own scored 71.7 on the grader's evaluation (tests/test_grade_nb07.py);
# against the trot clip, standing still scores 33, the pace and bound policies of data/amp/ about 38 and 39,
# the task reward alone 43 (data/) and 48 (the grading test's no-style mutant).
THRESHOLD = 60.0
EVAL_SECONDS = 20.0
# a seed stops once a training evaluation (12 robots, 20 s, the training reset noise) scores 80 (the reference
# seeds did after 1.25M, 1.5M and 2M steps): the margin covers the grader's other start states; one that never
# does hands back its best evaluated policy
EARLY_STOP = ("amp_score", ">=", 80.0)

HARNESS = Harness((*GO2_FUNCTIONS, *AMP_FUNCTIONS, *ppo_checks.PPO_FUNCTIONS),
                  setup=ppo_checks.PPO_PIECES_SETUP + f"""
from rlkit.imitation.amp import AMPConfig as _AMPConfig, train_amp as _train_amp

_AMP = {{{", ".join(f"{name!r}: {name}" for name in AMP_FUNCTIONS)}}}


def _train(seed, steps, eval_every):
    config = _AMPConfig(clip="trot", total_steps=int(steps), seed=int(seed), eval_every=int(eval_every),
                        stop_at_metric={EARLY_STOP!r}, keep_best_metric=("amp_score", "max"))
    return _train_amp(config, observation_fn=observation,
                      reward_fns={{"tracking_lin_vel": tracking_lin_vel, "tracking_ang_vel": tracking_ang_vel}},
                      progress=False, **_AMP, **_PPO)
""", workers=1)  # the Go2 env steps its robots on both cores already
TRAIN_RECIPE = "_train(inputs['seed'], inputs['steps'], inputs['eval_every']).export()"


def _to_policy(value: Any) -> tuple[Any, dict[str, list[float]] | None]:
    policy, obs_dim = go2_policy(value, producer="train_amp")
    if obs_dim != 48:
        raise ValueError(f"the policy takes {obs_dim}-D observations; the grader observes the robots through "
                         "notebook 09's 48-D layout")
    history = value.get("history") if isinstance(value.get("history"), dict) else {}
    x, score = history.get("env_steps", []), history.get("amp_score", [])
    curve = None
    if len(x) and len(x) == len(score):
        curve = {"x": [float(v) for v in x], "y": [float(v) for v in score]}
    return policy, curve


def _evaluate(policy: Any, eval_seeds: list[int]) -> float:
    from rlkit.answer_key.go2 import observation  # the grader observes through the reference 48-D layout
    from rlkit.envs.go2_gaits import load_clip
    from rlkit.imitation.amp import AMPConfig, amp_score, clip_path, evaluate_amp

    clip = load_clip(clip_path("trot"))
    result = evaluate_amp(policy, AMPConfig(), clip, EVAL_SECONDS, seed=int(eval_seeds[0]) % 2**31,
                          observation_fn=observation)
    return amp_score(result, clip)


amp_training_check = seeds_training_check(
    TRAIN_RECIPE, lambda budget, seed: {"steps": int(budget.train_steps), "seed": seed,
                                        "eval_every": int(budget.train_eval_every)}, _to_policy, "go2:forward",
    THRESHOLD, None, seeds=lambda budget: budget.train_seeds, n_eval=1,
    condition=f" (12 robots commanded 0.5 m/s for {EVAL_SECONDS:.0f} s, scored against the trot clip)",
    evaluator=_evaluate, score_label="AMP score: min(tracking score %, 100 x gait match with the trot)",
    y_label="AMP score % (training evaluations)", harness=HARNESS)
