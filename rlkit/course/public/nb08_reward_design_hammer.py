"""Public self-checks for 08_reward_design_hammer: hand-derived values of each reward term, the weights judged
by the scripted policies, a short training run, and the form of the written answers.

The helpers ``call_terms``, ``scripted_returns``, ``hammer_config`` and ``success_eval_fn`` run inside the
student's kernel (the self-checks and the grader's probes both call them).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Check, Outcome, Probe, ProbeResult, Suite, answers_form_check, as_array, describe
from rlkit.course.public import nb03_ppo

HELPERS = "__import__('rlkit.course.public.nb08_reward_design_hammer', fromlist=['call_terms'])"
ENV_ID = "rlkit/Hammer-v0"

# term -> (the notebook's function name, its exercise cell)
TERM_FUNCTIONS: dict[str, tuple[str, str]] = {
    "align": ("align_reward", "ex1_progress_terms"),
    "grasp": ("grasp_reward", "ex1_progress_terms"),
    "lift": ("lift_reward", "ex1_progress_terms"),
    "move": ("move_reward", "ex1_progress_terms"),
    "overshoot": ("overshoot_penalty", "ex2_penalty_terms"),
    "slow": ("slow_penalty", "ex2_penalty_terms"),
    "redundant": ("redundant_penalty", "ex2_penalty_terms"),
}

# ---------------------------------------------------------------- helpers that run in the student's kernel


def call_terms(fn: Callable[..., Any], cases: Sequence[Sequence[Any]]) -> list[float]:
    """``fn(*args)`` for each case (positional, as the env calls it), each result as a float."""
    out = []
    for args in cases:
        value = fn(*[np.asarray(a, dtype=float) if isinstance(a, list) else a for a in args])
        arr = np.asarray(value, dtype=float)
        if arr.size != 1:
            raise TypeError(f"a reward term must return one number, got {describe(value, 60)}")
        out.append(float(arr.reshape(-1)[0]))
    return out


def scripted_returns(reward_fns: Mapping[str, Callable[..., Any]] | None, weights: Mapping[str, float],
                     seeds: Sequence[int]) -> dict[str, dict[str, Any]]:
    """The scripted hammerer and pusher under ``weights`` and ``reward_fns`` (None leaves them to the env, which
    asks for yours unless the reference answers are asked for, see :mod:`rlkit.resolve`)."""
    from rlkit.envs.hammer import evaluate_hammer, expert_policy, pushing_policy

    kwargs = {} if reward_fns is None else {"reward_fns": dict(reward_fns)}
    out = {}
    for name, policy in (("expert", expert_policy), ("pusher", pushing_policy)):
        res = evaluate_hammer(policy, dict(weights), list(seeds), **kwargs)
        out[name] = {"return": res["return"], "success_rate": res["success_rate"]}
    return out


def hammer_config(steps: int, seed: int) -> Any:
    """The hammer preset for ``steps`` env steps (evaluated 6 times) and ``seed``: what the checks train with."""
    from rlkit.onpolicy.presets import preset

    return preset("ppo", ENV_ID, total_steps=int(steps), seed=int(seed), eval_every=max(int(steps) // 6, 2_048))


def success_eval_fn(reward_fns: Mapping[str, Callable[..., Any]], weights: Mapping[str, float]) -> Any:
    """``train_ppo``'s ``eval_fn``: success rate and term sums at every evaluation (``hammer_eval_fn``)."""
    from rlkit.envs.hammer import hammer_eval_fn

    return hammer_eval_fn(dict(weights), reward_fns=dict(reward_fns))


def terms_probe(term: str) -> str:
    """The probe expression: the student's function of ``term`` on each case."""
    return f"{HELPERS}.call_terms({TERM_FUNCTIONS[term][0]}, inputs['cases'])"


def weights_problem(weights: Any) -> str:
    """'' when ``weights`` is a dict of seven non-negative numbers by term name, else what is wrong."""
    from rlkit.envs.hammer_rewards import TERMS

    if not isinstance(weights, dict):
        return f"WEIGHTS must be a dict {{term name: weight}}, got {describe(weights, 60)}."
    missing = [k for k in TERMS if k not in weights]
    unknown = sorted(set(weights) - set(TERMS))
    if missing or unknown:
        return f"WEIGHTS needs one weight per term {list(TERMS)}; missing {missing}, unknown {unknown}."
    bad = [k for k in TERMS if not isinstance(weights[k], int | float) or not math.isfinite(weights[k])
           or weights[k] < 0]
    if bad:
        return f"weights must be non-negative numbers (penalties are subtracted by the env): {bad}."
    return ""


def weights_verdict(scripted: Mapping[str, Mapping[str, float]]) -> Outcome:
    """The lesson of exercise 3: under good weights hammering must pay clearly more than shoving."""
    expert, pusher = scripted["expert"]["return"], scripted["pusher"]["return"]
    if expert <= 0:
        return Outcome.failed(f"the scripted hammerer earns {expert:.1f}: a policy that drives the nail must earn "
                              "a positive return.")
    if expert - pusher < 0.25 * abs(expert):
        return Outcome.failed(f"the scripted hammerer earns {expert:.1f} and the pusher {pusher:.1f}: shoving the "
                              "hammer along the table pays (almost) as well as hammering, so PPO may learn to shove. "
                              "Weigh lift and the penalties more, or move less.")
    return Outcome.passed(f"hammerer {expert:.1f}, pusher {pusher:.1f}")


# ---------------------------------------------------------------- ex1, ex2: the reward terms, hand-derived

GOAL = [0.27, 0.13, 0.07]
# (args, want, what): derived on paper from the formulas in the notebook
TERM_CASES: dict[str, list[tuple[list[Any], float, str]]] = {
    "align": [([[0.1, 0.2, 0.0125], [0.1, 0.2, 0.0125]], 1.0, "grip at the handle"),
              ([[0.1, 0.2, 0.0425], [0.1, 0.2, 0.0125]], 0.5, "3 cm above it: 1 / (1 + 1)"),
              ([[0.16, 0.2, 0.0125], [0.1, 0.2, 0.0125]], 0.2, "6 cm beside it: 1 / (1 + 4)")],
    "grasp": [([True, True, True, True], 1.0, "pinched and lifted"),
              ([True, True, True, False], 0.5, "pinched on the table"),
              ([False, False, True, True], 1.0, "between the pads, lifted (contacts flicker)"),
              ([True, False, True, False], 0.0, "one pad on the table"),
              ([True, True, False, True], 0.0, "a fist: both pads touch, handle not between them")],
    "lift": [([0.07, 0.07, 0.0175], 1.0, "face at the nail's height"),
             ([0.0175, 0.07, 0.0175], 0.0, "face at its resting height"),
             ([0.04375, 0.07, 0.0175], 0.75, "half-way up: 1 - 0.5^2"),
             ([0.09625, 0.07, 0.0175], 0.75, "as far above the nail"),
             ([0.2, 0.07, 0.0175], 0.0, "far above")],
    "move": [([GOAL, GOAL], 1.0, "face at the goal"),
             ([[0.27, 0.13, 0.02], GOAL], 1.0, "under the goal (height does not count)"),
             ([[0.12, 0.13, 0.07], GOAL], 0.5, "15 cm short"),
             ([[0.18, 0.1, 0.07], GOAL], 0.5, "dx = 9 cm, dy = 3 cm: sqrt(0.09^2 + (4 * 0.03)^2) = 0.15"),
             ([[-0.5, 0.13, 0.07], GOAL], 0.0, "far away")],
    "overshoot": [([0.20, 0.22], 0.0, "in front of the nail"),
                  ([0.23, 0.22], 0.0, "1 cm past it: within the margin"),
                  ([0.245, 0.22], 0.5, "2.5 cm past it: (0.025 - 0.01) / 0.03"),
                  ([0.30, 0.22], 1.0, "8 cm past it")],
    "slow": [([0.0, 0.04], 1.0, "nail not touched"),
             ([0.01, 0.04], 0.75, "1 cm in"),
             ([0.04, 0.04], 0.0, "driven"),
             ([0.05, 0.04], 0.0, "flush")],
    "redundant": [([True, True, 0.5], 1.0, "hitting a flush nail at 0.5 m/s"),
                  ([True, True, 0.06], 0.5, "at 0.06 m/s: (0.06 - 0.02) / 0.08"),
                  ([True, True, 0.0], 0.0, "resting on it"),
                  ([False, True, 0.5], 0.0, "the nail is not flush yet"),
                  ([True, False, 0.5], 0.0, "not touching it")],
}


def _make_term(term: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        cases = TERM_CASES[term]
        probe = Probe(terms_probe(term), {"cases": [args for args, _, _ in cases]})
        name = TERM_FUNCTIONS[term][0]

        def verify(results: list[ProbeResult]) -> Outcome:
            got = as_array(results[0].value)
            if got is None or got.shape != (len(cases),):
                return Outcome.failed(f"{name} did not return one number per call.")
            for value, (args, want, what) in zip(got, cases):
                if not math.isclose(value, want, rel_tol=1e-6, abs_tol=1e-6):
                    return Outcome.failed(f"{name}({', '.join(describe(a, 40) for a in args)}) ({what}): expected "
                                          f"{want}, got {value:.6f}.")
            return Outcome.passed(f"{len(cases)} hand-derived cases match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex3: the weights

WEIGHT_SEEDS = (0, 1, 2)


def _make_weights(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.scripted_returns(REWARD_FNS, WEIGHTS, inputs['seeds'])", {"seeds": list(WEIGHT_SEEDS)})
    form = Probe("WEIGHTS")

    def verify(results: list[ProbeResult]) -> Outcome:
        problem = weights_problem(results[0].value)
        return Outcome.failed(problem) if problem else weights_verdict(results[1].value)

    return [form, probe], verify


# ---------------------------------------------------------------- ex5: PPO drives the nail (a short run here)

TRAIN_PROBE = (f"run_hammer(WEIGHTS, {HELPERS}.hammer_config(inputs['steps'], inputs['seed']), progress=False, "
               f"eval_fn={HELPERS}.success_eval_fn(REWARD_FNS, WEIGHTS)).export()")


def _make_training(rng: np.random.Generator, budget: Budget):
    steps = min(int(budget.train_steps), 4_096)  # the self-check only proves the pieces fit together

    def verify(results: list[ProbeResult]) -> Outcome:
        value = results[0].value
        if not isinstance(value, dict) or not {"spec", "state_dict", "history"} <= set(value):
            return Outcome.failed("run_hammer must return train_ppo's result (its .export() has spec, state_dict, "
                                  "history).")
        if "success_rate" not in value["history"]:
            return Outcome.failed("run_hammer must pass its keyword arguments (eval_fn=...) on to train_ppo.")
        return Outcome.passed(f"PPO trains on your reward ({steps:,} steps here; the grader trains longer)")

    return [Probe(TRAIN_PROBE, {"steps": steps, "seed": 0})], verify


# ---------------------------------------------------------------- ex6: reward hacking, diagnosed

HACKING_CHOICES: dict[str, tuple[str, ...]] = {
    "q1": ("align", "grasp", "lift", "move", "overshoot", "slow", "redundant"),
    "q2": ("overshoot", "slow", "redundant"),
    "q3": ("return", "success_rate"),
    "q4": ("overshoot", "slow", "redundant"),
}


_make_answered = answers_form_check("HACKING", HACKING_CHOICES, "move")


SUITE = Suite("08_reward_design_hammer", [
    *[Check(cell, name, 1, _make_term(term), hint=hint) for (term, (name, cell)), hint in zip(
        TERM_FUNCTIONS.items(), (
            "closeness falls off with the square of the 3-D distance in units of ALIGN_SCALE (1/2 at one scale); "
            "a planar distance or a missing square is the usual slip.",
            "no pinch without the handle between the pads; a lifted handle counts as pinched (contacts flicker "
            "in the air), and holding it up earns the other half.",
            "1 at the nail's height, 0 at the resting height, falling off with the square of the height "
            "difference: above the nail counts like below it (an absolute value), and it never goes below 0.",
            "only the horizontal distance counts (height does not), the off-line part weighs LINE_WEIGHT times "
            "as much; 1 at the goal, 0 from MOVE_RANGE on.",
            "0 until the face is more than the margin past the nail, rising to 1 over OVERSHOOT_RANGE more; "
            "forgetting the margin, or not capping at 1, is the usual slip.",
            "the share of the job still undone: driven depth over success depth says how much is done; never "
            "below 0 once the nail is flush.",
            "only hitting a flush nail costs (both conditions), and by the speed of the hit scaled between the "
            "two HIT_SPEED bounds, capped to [0, 1].",
        ))],
    Check("ex3_weights", "weights", 2, _make_weights,
          hint="hammering (the scripted expert) must earn clearly more than shoving (the pusher): "
               "compare the two tables above the cell."),
    *nb03_ppo.your_ppo_checks("ex4_your_ppo"),
    Check("ex5_run_hammer", "ppo_hammer", 5, _make_training, kind="training",
          hint="train_ppo on the hammer env, whose reward is built from the env keyword arguments (your "
               "REWARD_FNS and these weights), with your PPO pieces; pass run_hammer's keyword arguments on, or the "
               "evaluation (eval_fn) never runs."),
    Check("ex6_hacking", "answered", 4, _make_answered,
          hint="each answer is one of the choices listed with its question, as a string."),
])
