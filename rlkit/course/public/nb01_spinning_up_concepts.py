"""Public self-checks for 01_spinning_up_concepts: small hand-derived cases a student can verify on paper."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import (
    FORM_ONLY,
    SHOW_ON_PASS,
    Check,
    Outcome,
    Probe,
    ProbeResult,
    Suite,
    as_array,
    compare_calls,
)


def _fixed(cases: list[dict[str, Any]]):
    return lambda rng, budget: cases


def _key(**case: Any) -> str:
    return repr(sorted((k, np.asarray(v).tolist()) for k, v in case.items()))


# hand-derived: r = [1, 1, 1], gamma = 0.5 -> 1 + 0.5 + 0.25 = 1.75; reward-to-go [1.75, 1.5, 1]
RETURN_CASES = [
    ({"rewards": np.array([1.0, 1.0, 1.0]), "gamma": 0.5}, 1.75, [1.75, 1.5, 1.0]),
    ({"rewards": np.array([0.0, 0.0, 10.0]), "gamma": 0.9}, 8.1, [8.1, 9.0, 10.0]),
    ({"rewards": np.array([1.0, 2.0, 3.0]), "gamma": 1.0}, 6.0, [6.0, 5.0, 3.0]),
    ({"rewards": np.array([5.0]), "gamma": 0.99}, 5.0, [5.0]),
]
RET = {_key(**c): r for c, r, _ in RETURN_CASES}
RTG = {_key(**c): g for c, _, g in RETURN_CASES}

# log softmax of [0, ln 3] = [ln 1/4, ln 3/4]
LOGP_CASES = [({"logits": np.array([[0.0, math.log(3.0)]]), "actions": np.array([1])}, [math.log(0.75)]),
              ({"logits": np.array([[2.0, 2.0, 2.0, 2.0]]), "actions": np.array([3])}, [math.log(0.25)])]
LOGP = {_key(**c): v for c, v in LOGP_CASES}
# N(0, 1) at 0 in 2 dims: -log(2 pi); N(1, e^2) at 1: -log(e) - 0.5 log(2 pi)
GAUSS_CASES = [({"mean": np.zeros((1, 2)), "log_std": np.zeros(2), "actions": np.zeros((1, 2))},
                [-math.log(2 * math.pi)]),
               ({"mean": np.ones((1, 1)), "log_std": np.ones(1), "actions": np.ones((1, 1))},
                [-1.0 - 0.5 * math.log(2 * math.pi)])]
GAUSS = {_key(**c): v for c, v in GAUSS_CASES}


def _make_rollout(rng: np.random.Generator, budget: Budget):
    code = ("rollout(__import__('gymnasium').make('CartPole-v1', max_episode_steps=10), lambda o: 0, seed=0)")

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value
        if not isinstance(got, dict) or not {"obs", "actions", "rewards", "terminated", "truncated"} <= set(got):
            return Outcome.failed("rollout must return a dict with obs, actions, rewards, terminated, truncated.")
        rewards = as_array(got["rewards"])
        # always pushing left topples CartPole after 8-10 steps; it can't outlast a 10-step limit by much
        if rewards is None or rewards.ndim != 1 or not 1 <= len(rewards) <= 10:
            return Outcome.failed("expected between 1 and 10 rewards with max_episode_steps=10.")
        if len(as_array(got["obs"])) != len(rewards) or len(as_array(got["actions"])) != len(rewards):
            return Outcome.failed("obs, actions and rewards must have one entry per step.")
        if bool(got["terminated"]) == bool(got["truncated"]) and bool(got["terminated"]):
            return Outcome.failed("an episode that ends here is either terminated or truncated, not both.")
        if not (bool(got["terminated"]) or bool(got["truncated"])):
            return Outcome.failed("the loop must stop when the episode is terminated or truncated.")
        return Outcome.passed()

    return [Probe(code)], verify


def _make_sampling(function: str, shape_of: str):
    def make(rng: np.random.Generator, budget: Budget):
        if function == "sample_categorical":
            code = "sample_categorical(np.tile([0.0, 100.0, 0.0], (50, 1)), np.random.default_rng(0))"
        else:
            code = "sample_gaussian(np.tile([3.0, -3.0], (50, 1)), np.log([1e-6, 1e-6]), np.random.default_rng(0))"

        def verify(results: list[ProbeResult]) -> Outcome:
            x = as_array(results[0].value)
            if function == "sample_categorical":
                ok = x is not None and x.shape == (50,) and np.all(x == 1)
                return Outcome.passed() if ok else Outcome.failed(
                    "with logits [0, 100, 0] nearly every sample must be action 1, one per row.")
            ok = x is not None and x.shape == (50, 2) and np.allclose(x, [3.0, -3.0], atol=1e-3)
            return Outcome.passed() if ok else Outcome.failed(
                "with a tiny std every sample must equal the mean, shape (batch, act_dim).")

        return [Probe(code)], verify

    return make


def _make_bellman(rng: np.random.Generator, budget: Budget):
    # one state, one action, reward 1: V = 1 / (1 - gamma) = 2 for gamma = 0.5; Q = V; A = 0
    inputs = {"P": np.ones((1, 1, 1)), "R": np.ones((1, 1)), "pi": np.ones((1, 1)), "gamma": 0.5}

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value
        if not isinstance(got, list) or len(got) != 3:
            return Outcome.failed("bellman_solve must return (V, Q, A).")
        V, Q, A = (as_array(g) for g in got)
        if V is None or not np.allclose(V, [2.0]) or not np.allclose(Q, [[2.0]]) or not np.allclose(A, [[0.0]]):
            return Outcome.failed("one state, reward 1, gamma 0.5: expected V=[2], Q=[[2]], A=[[0]].")
        return Outcome.passed()

    return [Probe("bellman_solve(**inputs)", inputs)], verify


def _make_mc(rng: np.random.Generator, budget: Budget):
    inputs = {"P": np.ones((1, 2, 1)), "R": np.array([[1.0, 0.0]]), "pi": np.array([[0.5, 0.5]]), "gamma": 0.5,
              "n_episodes": 200, "horizon": 30, "seed": 0}
    # V = 0.5 / (1 - 0.5) = 1; Q(s, a) = R + gamma V = [1.5, 0.5]

    def verify(results: list[ProbeResult]) -> Outcome:
        q = as_array(results[0].value)
        if q is None or q.shape != (1, 2) or not np.allclose(q, [[1.5, 0.5]], atol=0.15):
            return Outcome.failed(f"expected Q close to [[1.5, 0.5]], got {None if q is None else q.tolist()}.")
        return Outcome.passed()

    return [Probe("mc_q_values(**inputs)", inputs)], verify


OPTIONS = {"model-free", "model-based", "on-policy", "off-policy", "policy-optimization", "q-learning", "both"}


def _make_answered(rng: np.random.Generator, budget: Budget):
    """Checks the form of the answers only; whether they are right is for the grader."""

    def verify(results: list[ProbeResult]) -> Outcome:
        answers = results[0].value
        if not isinstance(answers, dict):
            return Outcome.failed("ANSWERS must be a dict like {'q1': 'model-free', ...}.")
        missing = [q for q in ("q1", "q2", "q3", "q4", "q5", "q6") if not isinstance(answers.get(q), str)]
        if missing:
            return Outcome.failed(f"not answered yet: {', '.join(missing)}.")
        bad = [q for q, a in answers.items() if a.strip().lower() not in OPTIONS]
        if bad:
            return Outcome.failed(f"{', '.join(bad)}: answer with one of {sorted(OPTIONS)}.")
        return Outcome.passed(FORM_ONLY, **{SHOW_ON_PASS: True})  # PASS must not read as "right"

    return [Probe("ANSWERS")], verify


def _make_random_search(rng: np.random.Generator, budget: Budget):
    iters = min(int(budget.rs_iterations), 30)
    probe = Probe("random_search('CartPole-v1', iterations=inputs['iterations'], seed=0)", {"iterations": iters})

    def verify(results: list[ProbeResult]) -> Outcome:
        value = results[0].value
        if not isinstance(value, list) or len(value) != 2:
            return Outcome.failed("random_search must return (theta, curve).")
        theta, curve = as_array(value[0]), as_array(value[1])
        if theta is None or theta.shape != (4,):
            return Outcome.failed("theta must have shape (4,), one weight per CartPole observation.")
        if curve is None or curve.ndim != 2 or curve.shape[1] != 2 or len(curve) != iters:
            return Outcome.failed("curve must have one (env_steps, return) row per iteration.")
        if np.any(np.diff(curve[:, 0]) <= 0):
            return Outcome.failed("env_steps in the curve must increase.")
        if iters >= 20 and curve[-5:, 1].mean() <= curve[:5, 1].mean():
            return Outcome.failed("returns did not improve over training.")
        return Outcome.passed()

    return [probe], verify


SUITE = Suite("01_spinning_up_concepts", [
    Check("ex1_rollout", "rollout", 3, _make_rollout,
          hint="reset once with the seed, then step until terminated or truncated; store the obs you acted on."),
    Check("ex2_categorical", "categorical_log_prob", 2,
          compare_calls("categorical_log_prob", _fixed([c for c, _ in LOGP_CASES]), lambda **c: LOGP[_key(**c)]),
          hint="log pi(a|s) = logits[a] - logsumexp(logits); subtract the max before exponentiating."),
    Check("ex2_categorical", "sample_categorical", 1, _make_sampling("sample_categorical", "(batch,)"),
          hint="softmax the logits row by row, then draw one index per row with rng."),
    Check("ex3_gaussian", "gaussian_log_prob", 2,
          compare_calls("gaussian_log_prob", _fixed([c for c, _ in GAUSS_CASES]), lambda **c: GAUSS[_key(**c)]),
          hint="sum over action dims of -((a-mu)/sigma)^2/2 - log sigma - log(2 pi)/2."),
    Check("ex3_gaussian", "sample_gaussian", 1, _make_sampling("sample_gaussian", "(batch, act_dim)"),
          hint="a = mu + exp(log_std) * z with z ~ N(0, I) from rng.standard_normal."),
    Check("ex4_returns", "discounted_return", 2,
          compare_calls("discounted_return", _fixed([c for c, _, _ in RETURN_CASES]), lambda **c: RET[_key(**c)]),
          hint="R = sum_t gamma^t r_t, with t starting at 0."),
    Check("ex4_returns", "reward_to_go", 2,
          compare_calls("reward_to_go", _fixed([c for c, _, _ in RETURN_CASES]), lambda **c: RTG[_key(**c)]),
          hint="loop backwards: G_t = r_t + gamma * G_{t+1}."),
    Check("ex5_bellman", "bellman_solve", 3, _make_bellman,
          hint="V = (I - gamma P_pi)^-1 R_pi with P_pi[s, s'] = sum_a pi(a|s) P[s, a, s']."),
    Check("ex6_monte_carlo", "mc_q_values", 2, _make_mc,
          hint="start in s, take a, then follow pi; average the discounted returns of n episodes."),
    Check("ex7_taxonomy", "answered", 6, _make_answered,
          hint="each answer is one of the options listed in the question, as a string."),
    Check("ex8_random_search", "random_search", 4, _make_random_search,
          hint="evaluate theta + nu*delta and theta - nu*delta, step along (r+ - r-) * delta."),
])
