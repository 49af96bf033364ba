"""Hidden checks for 08_reward_design_hammer (instructor only; left out of the student release).

Each reward term is compared, on inputs from the grader's generator, with the reference implementation
(``rlkit.answer_key.hammer_rewards``, instructor-only too): random values over every branch and clip of its
formula, and the arguments the env really passes in random and scripted episodes. The weights are judged
here with the reference terms, so a wrong term costs its own point only. The training check trains PPO on the
student's terms and weights in the student's kernel, then measures here, on the grader's own start states,
how often each policy drives the nail: success is the nail's depth, whatever the reward said.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import (
    Check,
    Harness,
    Outcome,
    Probe,
    ProbeResult,
    Suite,
    answers_check,
    as_array,
    describe,
    seeds_training_check,
)
from rlkit.course.public.nb08_reward_design_hammer import (
    TERM_FUNCTIONS,
    scripted_returns,
    terms_probe,
    weights_problem,
    weights_verdict,
)
from rlkit.grading.hidden import nb03_ppo as ppo_checks

# ---------------------------------------------------------------- ex1, ex2: the terms on random states


def _vec(rng: np.random.Generator, centre: np.ndarray, spread: float) -> list[float]:
    return (centre + rng.uniform(-spread, spread, 3)).tolist()


def _random_args(term: str, rng: np.random.Generator, n: int) -> list[list[Any]]:
    """Random inputs that reach every branch and both ends of every clip of ``term``'s formula."""
    goal = np.array([0.27, 0.13, 0.07])
    out: list[list[Any]] = []
    for i in range(n):
        if term == "align":
            handle = _vec(rng, np.array([0.0, 0.085, 0.0125]), 0.03)
            out.append([_vec(rng, np.asarray(handle), float(rng.choice([0.005, 0.03, 0.15]))), handle])
        elif term == "grasp":
            out.append([bool(b) for b in ((i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1, (i >> 3) & 1)])
        elif term == "lift":
            nail_z, rest_z = float(rng.uniform(0.05, 0.1)), float(rng.uniform(0.01, 0.03))
            out.append([float(rng.uniform(0.0, 0.2)), nail_z, rest_z])
        elif term == "move":
            g = _vec(rng, goal, 0.02)
            out.append([_vec(rng, np.asarray(g), float(rng.choice([0.02, 0.1, 0.4]))), g])
        elif term == "overshoot":
            nail_x = float(rng.uniform(0.21, 0.27))
            out.append([nail_x + float(rng.uniform(-0.05, 0.08)), nail_x])
        elif term == "slow":
            out.append([float(rng.uniform(0.0, 0.06)), float(rng.uniform(0.03, 0.05))])
        else:  # redundant
            out.append([bool(rng.random() < 0.7), bool(rng.random() < 0.7), float(rng.uniform(-0.3, 0.4))])
    return out


def _simulated_args(rng: np.random.Generator, n_per_term: int) -> dict[str, list[list[Any]]]:
    """The arguments the env passes each term in a few episodes (random actions and the scripted policies)."""
    from rlkit.answer_key.hammer_rewards import REWARD_FNS
    from rlkit.envs.hammer import HammerEnv, expert_policy, pushing_policy

    seen: dict[str, list[list[Any]]] = {k: [] for k in REWARD_FNS}

    def recorder(term: str):
        fn = REWARD_FNS[term]

        def record(*args: Any) -> float:
            seen[term].append([np.asarray(a, dtype=float).tolist() if isinstance(a, np.ndarray) else a for a in args])
            return fn(*args)

        return record

    env = HammerEnv(reward_fns={k: recorder(k) for k in REWARD_FNS})
    try:
        for policy in (None, expert_policy, pushing_policy):
            obs, _ = env.reset(seed=int(rng.integers(10**6)))
            for _ in range(100):
                action = rng.uniform(-1, 1, 4).astype(np.float32) if policy is None else policy(obs)
                obs, *_ = env.step(action)
    finally:
        env.close()
    out = {}
    for term, calls in seen.items():
        idx = rng.choice(len(calls), size=min(n_per_term, len(calls)), replace=False)
        out[term] = [calls[int(i)] for i in sorted(idx)]
    return out


def _plain(args: list[Any]) -> list[Any]:
    return [bool(a) if isinstance(a, bool | np.bool_) else (float(a) if isinstance(a, float | np.floating) else a)
            for a in args]


def _make_term(term: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        from rlkit.answer_key.hammer_rewards import REWARD_FNS

        cases = [_plain(a) for a in _random_args(term, rng, 16) + _simulated_args(rng, 16)[term]]
        reference = REWARD_FNS[term]
        name = TERM_FUNCTIONS[term][0]
        probe = Probe(terms_probe(term), {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            got = as_array(results[0].value)
            if got is None or got.shape != (len(cases),):
                return Outcome.failed(f"{name} did not return one number per call.")
            for i, (value, args) in enumerate(zip(got, cases)):
                want = float(reference(*[np.asarray(a) if isinstance(a, list) else a for a in args]))
                if not math.isclose(value, want, rel_tol=1e-5, abs_tol=1e-6):
                    call = f"{name}({', '.join(describe(a, 50) for a in args)})"
                    return Outcome.failed(f"case {i + 1}/{len(cases)}: {call}: expected {want:.6f}, got {value:.6f}.")
            return Outcome.passed(f"{len(cases)} random and simulated states match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex3: the weights, with the reference terms


def _make_weights(rng: np.random.Generator, budget: Budget):
    seeds = [int(s) for s in rng.integers(10**6, 10**7, size=4)]

    def verify(results: list[ProbeResult]) -> Outcome:
        weights = results[0].value
        problem = weights_problem(weights)
        if problem:
            return Outcome.failed(problem)
        # here, with the reference terms (asked for by name), so that a wrong term is not counted twice;
        # the student's kernel has only the student edition of rlkit, without them
        from rlkit.answer_key.hammer_rewards import REWARD_FNS

        return weights_verdict(scripted_returns(REWARD_FNS, weights, seeds))

    return [Probe("WEIGHTS")], verify


# ---------------------------------------------------------------- ex5: PPO on the student's reward drives the nail

SUCCESS_THRESHOLD = 0.5  # share of the grader's start states on which the nail ends driven in
N_EVAL = 10


def _to_policy(value: Any) -> tuple[Any, dict[str, list[float]] | None]:
    """The exported policy and its success-rate curve (the training history's ``success_rate``)."""
    from rlkit.export import policy_from_export

    if not isinstance(value, dict) or not {"spec", "state_dict"} <= set(value):
        raise TypeError("training must return the trainer's export")
    policy = policy_from_export(value)
    history = value.get("history") if isinstance(value.get("history"), dict) else {}
    x, y = as_array(history.get("env_steps", [])), as_array(history.get("success_rate", []))
    curve = None
    if x is not None and y is not None and x.ndim == 1 and x.shape == y.shape and len(x):
        curve = {"x": x.tolist(), "y": y.tolist()}
    return policy, curve


def _success_rate(policy: Any, eval_seeds: list[int]) -> float:
    """Share of the grader's start states with the nail driven, in the reference env (only success counts)."""
    from rlkit.answer_key.hammer_rewards import REWARD_FNS
    from rlkit.envs.hammer import evaluate_hammer
    from rlkit.envs.hammer_rewards import GOOD_WEIGHTS

    return float(evaluate_hammer(policy, GOOD_WEIGHTS, eval_seeds, reward_fns=REWARD_FNS)["success_rate"])


# The grader trains, in a kernel of its own, PPO with the student's three PPO functions on the hammer with the
# student's seven terms and WEIGHTS (what run_hammer does), and stops a seed early once its training
# evaluation drives the nail from 80 % of the eval start states; the verdict is the grader's own measure.
EARLY_STOP = ("success_rate", ">=", 0.8)
HARNESS = Harness((*[name for name, _ in TERM_FUNCTIONS.values()], "WEIGHTS", *ppo_checks.PPO_FUNCTIONS),
                  setup=ppo_checks.PPO_PIECES_SETUP + f"""
from rlkit.course.public.nb08_reward_design_hammer import success_eval_fn as _success_eval_fn
from rlkit.onpolicy import train_ppo as _train_ppo
from rlkit.onpolicy.presets import preset as _preset

_REWARD_FNS = {{{", ".join(f"{term!r}: {name}" for term, (name, _) in TERM_FUNCTIONS.items())}}}


def _train(seed, steps, eval_every):
    config = _preset("ppo", "rlkit/Hammer-v0", total_steps=steps, seed=seed, eval_every=eval_every,
                     stop_at_metric={EARLY_STOP!r}, keep_best_metric=("success_rate", "max"))
    return _train_ppo("rlkit/Hammer-v0", config, env_kwargs={{"reward_fns": _REWARD_FNS, "weights": WEIGHTS}},
                      eval_fn=_success_eval_fn(_REWARD_FNS, WEIGHTS), progress=False, **_PPO)
""", workers=2)
TRAIN_RECIPE = "_train(inputs['seed'], inputs['steps'], inputs['eval_every']).export()"

_make_training = seeds_training_check(
    TRAIN_RECIPE, lambda budget, seed: {"steps": int(budget.train_steps), "seed": seed,
                                        "eval_every": int(budget.train_eval_every)}, _to_policy,
    "rlkit/Hammer-v0", SUCCESS_THRESHOLD, "curves/ppo_rlkit-Hammer-v0.csv:success_rate",
    seeds=lambda budget: budget.train_seeds, n_eval=N_EVAL,
    evaluator=_success_rate, score_label=f"the share of {N_EVAL} grader start states with the nail driven",
    y_label="success rate", harness=HARNESS)


# ---------------------------------------------------------------- ex6: reward hacking, diagnosed

HACKING = {  # question -> (answer, why)
    "q1": ("move", "with BAD_WEIGHTS move weighs 10 and every other term 0.1 or 0: horizontal progress of the head "
                   "is nearly all of the return, and shoving the hammer under the nail earns most of it."),
    "q2": ("overshoot", "overshoot measures how far the face is past the nail's head along x: a head that slides "
                        "under, over or beside the nail ends up past it."),
    "q3": ("success_rate", "the return measures the reward you wrote, success the task: compare weightings by "
                           "success (the nail's depth), never by return."),
    "q4": ("redundant", "redundant charges a head hitting a nail that is already flush, at the speed it hits."),
}

SUITE = Suite("08_reward_design_hammer", [
    *[Check(cell, name, 1, _make_term(term), timeout_s=60) for term, (name, cell) in TERM_FUNCTIONS.items()],
    Check("ex3_weights", "weights", 2, _make_weights, timeout_s=60),
    *ppo_checks.your_ppo_checks("ex4_your_ppo"),
    Check("ex5_run_hammer", "ppo_hammer", 5, _make_training, kind="training", timeout_s=600),
    *[Check("ex6_hacking", q, 1, answers_check("HACKING", q, a, why)) for q, (a, why) in HACKING.items()],
])
