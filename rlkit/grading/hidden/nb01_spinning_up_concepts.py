"""Hidden checks for 01_spinning_up_concepts (instructor only; left out of the student release).

Every input is drawn from the grader's generator, so a submission cannot hard-code answers, and every
expected value comes from an independent computation here (brute-force loops, torch.distributions,
fixed-point iteration, the grader's own rollouts), never from the solution code.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import torch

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
    compare_calls,
    seeds_training_check,
)

# ---------------------------------------------------------------- ex1: the agent-environment loop


def _reference_rollout(T: int, k: float, seed: int) -> dict[str, Any]:
    env = gym.make("CartPole-v1", max_episode_steps=T)
    obs, _ = env.reset(seed=seed)
    out: dict[str, Any] = {"obs": [], "actions": [], "rewards": []}
    while True:
        action = int(obs[2] + k * obs[3] > 0)
        out["obs"].append(obs)
        out["actions"].append(action)
        obs, reward, terminated, truncated, _ = env.step(action)
        out["rewards"].append(reward)
        if terminated or truncated:
            out.update(terminated=bool(terminated), truncated=bool(truncated))
            return out


def _make_rollout(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
    # k=-1 falls over (terminated); k=1 balances until the time limit (truncated)
    cases = [{"T": int(rng.integers(40, 80)), "k": 1.0, "seed": int(rng.integers(1e6))},
             {"T": 500, "k": -1.0, "seed": int(rng.integers(1e6))},
             {"T": int(rng.integers(5, 15)), "k": 1.0, "seed": int(rng.integers(1e6))}]
    code = ("[rollout(__import__('gymnasium').make('CartPole-v1', max_episode_steps=c['T']), "
            "(lambda k: (lambda o: int(o[2] + k * o[3] > 0)))(c['k']), seed=c['seed']) for c in inputs['cases']]")

    def verify(results: list[ProbeResult]) -> Outcome:
        values = results[0].value
        if not isinstance(values, list) or len(values) != len(cases):
            return Outcome.failed("rollout did not return a trajectory per call.")
        for i, (case, got) in enumerate(zip(cases, values)):
            want = _reference_rollout(**case)
            if not isinstance(got, dict):
                return Outcome.failed(f"rollout must return a dict, got {type(got).__name__}.")
            missing = {"obs", "actions", "rewards", "terminated", "truncated"} - set(got)
            if missing:
                return Outcome.failed(f"the trajectory dict lacks keys {sorted(missing)}.")
            label = f"case {i + 1} (max_episode_steps={case['T']}, seed={case['seed']})"
            rew = as_array(got["rewards"])
            if rew is None or rew.shape != (len(want["rewards"]),):
                n = None if rew is None else rew.shape
                return Outcome.failed(f"{label}: expected {len(want['rewards'])} rewards, got shape {n}.")
            obs = as_array(got["obs"])
            if obs is None or obs.shape != np.shape(want["obs"]) or not np.allclose(obs, want["obs"], atol=1e-6):
                return Outcome.failed(f"{label}: obs must hold the observation each action was taken in, "
                                      "starting with the one reset() returned.")
            acts = as_array(got["actions"])
            if acts is None or acts.shape != (len(want["actions"]),) or not np.array_equal(acts, want["actions"]):
                return Outcome.failed(f"{label}: actions differ from the policy's actions.")
            for flag in ("terminated", "truncated"):
                if bool(got[flag]) != want[flag]:
                    return Outcome.failed(f"{label}: {flag} should be {want[flag]} (the episode "
                                          f"{'fell over' if want['terminated'] else 'hit its time limit'}).")
        return Outcome.passed("trajectories match, including terminated vs truncated")

    return [Probe(code, {"cases": cases})], verify


# ---------------------------------------------------------------- ex2/ex3: stochastic policies


def _logits_cases(rng: np.random.Generator, budget: Budget) -> list[dict[str, Any]]:
    cases = []
    for _ in range(6):
        B, K = int(rng.integers(1, 9)), int(rng.integers(2, 7))
        cases.append({"logits": rng.normal(0, 3, (B, K)), "actions": rng.integers(0, K, B)})
    cases.append({"logits": np.array([[1000.0, 0.0, -1000.0]]), "actions": np.array([1])})  # stability
    return cases


def _ref_categorical_log_prob(logits: np.ndarray, actions: np.ndarray) -> np.ndarray:
    dist = torch.distributions.Categorical(logits=torch.as_tensor(logits, dtype=torch.float64))
    return dist.log_prob(torch.as_tensor(actions)).numpy()


def _gaussian_cases(rng: np.random.Generator, budget: Budget) -> list[dict[str, Any]]:
    cases = []
    for _ in range(6):
        B, D = int(rng.integers(1, 9)), int(rng.integers(1, 5))
        cases.append({"mean": rng.normal(0, 2, (B, D)), "log_std": rng.normal(-0.5, 0.5, D),
                      "actions": rng.normal(0, 2, (B, D))})
    return cases


def _ref_gaussian_log_prob(mean: np.ndarray, log_std: np.ndarray, actions: np.ndarray) -> np.ndarray:
    dist = torch.distributions.Normal(torch.as_tensor(mean), torch.as_tensor(np.exp(log_std)))
    return dist.log_prob(torch.as_tensor(actions)).sum(-1).numpy()


def _make_categorical_sampling(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
    K, n = int(rng.integers(3, 6)), 20_000
    logits = rng.normal(0, 1.5, K)
    probe = Probe("sample_categorical(np.tile(np.asarray(inputs['logits']), (inputs['n'], 1)), "
                  "np.random.default_rng(inputs['seed']))",
                  {"logits": logits, "n": n, "seed": int(rng.integers(1e6))})
    probs = np.exp(logits - logits.max())
    probs /= probs.sum()

    def verify(results: list[ProbeResult]) -> Outcome:
        a = as_array(results[0].value)
        if a is None or a.shape != (n,):
            return Outcome.failed(f"expected one action per row ({n},), got {None if a is None else a.shape}.")
        if not np.all(np.isin(a, np.arange(K))):
            return Outcome.failed(f"actions must be integers in 0..{K - 1}.")
        counts = np.bincount(a.astype(int), minlength=K)
        chi2 = float(np.sum((counts - n * probs) ** 2 / (n * probs)))
        # chi-square with K-1 <= 4 dof: P(chi2 > 25) < 1e-4 for a correct sampler
        if chi2 > 25.0:
            return Outcome.failed(f"sampled frequencies {np.round(counts / n, 3).tolist()} do not match "
                                  f"softmax(logits) = {np.round(probs, 3).tolist()} (chi2={chi2:.1f}).")
        return Outcome.passed(f"frequencies match softmax(logits) (chi2={chi2:.1f})")

    return [probe], verify


def _make_gaussian_sampling(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
    D, n = int(rng.integers(2, 5)), 20_000
    mean, log_std = rng.normal(0, 2, D), rng.normal(-0.5, 0.5, D)
    probe = Probe("sample_gaussian(np.tile(np.asarray(inputs['mean']), (inputs['n'], 1)), "
                  "np.asarray(inputs['log_std']), np.random.default_rng(inputs['seed']))",
                  {"mean": mean, "log_std": log_std, "n": n, "seed": int(rng.integers(1e6))})
    std = np.exp(log_std)

    def verify(results: list[ProbeResult]) -> Outcome:
        x = as_array(results[0].value)
        if x is None or x.shape != (n, D):
            return Outcome.failed(f"expected samples of shape ({n}, {D}), got {None if x is None else x.shape}.")
        z_mean = np.abs(x.mean(0) - mean) / (std / math.sqrt(n))
        rel_std = np.abs(x.std(0) / std - 1)
        if z_mean.max() > 5 or rel_std.max() > 0.05:
            return Outcome.failed(f"sample mean {np.round(x.mean(0), 3).tolist()} / std "
                                  f"{np.round(x.std(0), 3).tolist()} do not match mean {np.round(mean, 3).tolist()}"
                                  f" / std exp(log_std) = {np.round(std, 3).tolist()}.")
        return Outcome.passed("sample mean and std match")

    return [probe], verify


# ---------------------------------------------------------------- ex4: returns


def _reward_cases(rng: np.random.Generator, budget: Budget) -> list[dict[str, Any]]:
    cases = [{"rewards": rng.normal(0, 1, int(rng.integers(1, 40))), "gamma": float(rng.uniform(0.5, 0.999))}
             for _ in range(8)]
    cases.append({"rewards": rng.normal(0, 1, 10), "gamma": 1.0})  # finite-horizon undiscounted
    cases.append({"rewards": rng.normal(0, 1, 10), "gamma": 0.0})
    return cases


def _ref_discounted_return(rewards: np.ndarray, gamma: float) -> float:
    total = 0.0
    for t in range(len(rewards)):
        total += gamma**t * rewards[t]  # 0.0**0 == 1.0, so gamma=0 keeps r_0
    return total


def _ref_reward_to_go(rewards: np.ndarray, gamma: float) -> np.ndarray:
    return np.array([_ref_discounted_return(rewards[t:], gamma) for t in range(len(rewards))])


# ---------------------------------------------------------------- ex5/ex6: value functions on a small MDP


def _random_mdp(rng: np.random.Generator) -> dict[str, Any]:
    S, A = int(rng.integers(2, 6)), int(rng.integers(2, 4))
    return {"P": rng.dirichlet(np.ones(S), size=(S, A)), "R": rng.uniform(-1, 1, (S, A)),
            "pi": rng.dirichlet(np.ones(A), size=S), "gamma": float(rng.uniform(0.5, 0.9))}


def _ref_values(P: np.ndarray, R: np.ndarray, pi: np.ndarray, gamma: float) -> tuple[np.ndarray, ...]:
    """Iterative policy evaluation to convergence: an independent check of a linear solve."""
    V = np.zeros(P.shape[0])
    for _ in range(5000):
        Q = R + gamma * P @ V
        V = (pi * Q).sum(1)
    Q = R + gamma * P @ V
    return V, Q, Q - V[:, None]


def _make_bellman(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
    cases = [_random_mdp(rng) for _ in range(5)]
    probe = Probe("[bellman_solve(**c) for c in inputs['cases']]", {"cases": cases})

    def verify(results: list[ProbeResult]) -> Outcome:
        values = results[0].value
        if not isinstance(values, list) or len(values) != len(cases):
            return Outcome.failed("bellman_solve did not return one result per call.")
        for i, (case, got) in enumerate(zip(cases, values)):
            if not isinstance(got, list) or len(got) != 3:
                return Outcome.failed("bellman_solve must return the tuple (V, Q, A).")
            for name, want, g in zip(("V", "Q", "A"), _ref_values(**case), got):
                arr = as_array(g)
                if arr is None or arr.shape != want.shape or not np.allclose(arr, want, atol=1e-6):
                    S, A = case["R"].shape
                    return Outcome.failed(f"MDP {i + 1} ({S} states, {A} actions, gamma={case['gamma']:.3f}): "
                                          f"{name} is wrong: expected {np.round(want, 4).tolist()}, got "
                                          f"{None if arr is None else np.round(arr, 4).tolist()}.")
        return Outcome.passed("V, Q and A match iterative policy evaluation")

    return [probe], verify


def _make_monte_carlo(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
    case = _random_mdp(rng)
    n, horizon = 400, 60
    inputs = {**case, "n_episodes": n, "horizon": horizon, "seed": int(rng.integers(1e6))}
    probe = Probe("mc_q_values(**inputs)", inputs)
    _, Q, _ = _ref_values(case["P"], case["R"], case["pi"], case["gamma"])
    # |return| <= 1/(1-gamma); 6 standard errors plus the horizon's tail
    tol = 6 / (1 - case["gamma"]) / math.sqrt(n) * 0.6 + case["gamma"] ** horizon / (1 - case["gamma"])

    def verify(results: list[ProbeResult]) -> Outcome:
        arr = as_array(results[0].value)
        if arr is None or arr.shape != Q.shape:
            return Outcome.failed(f"expected Q of shape {Q.shape}, got {None if arr is None else arr.shape}.")
        err = float(np.abs(arr - Q).max())
        if err > tol:
            return Outcome.failed(f"Monte-Carlo Q is off by {err:.3f} (allowed {tol:.3f}): expected about "
                                  f"{np.round(Q, 2).tolist()}, got {np.round(arr, 2).tolist()}.")
        return Outcome.passed(f"within {err:.3f} of the exact Q (allowed {tol:.3f})")

    return [probe], verify


# ---------------------------------------------------------------- ex8: a first learning algorithm


REFERENCE_CURVE = "curves/01_random_search_CartPole-v1.csv"
RS_THRESHOLD = 475.0


def linear_policy(theta: np.ndarray) -> Any:
    """The policy every random-search submission is evaluated with: push right when theta . obs > 0."""
    return lambda obs: int(np.dot(theta, obs) > 0)


# The grader runs the student's random_search in a kernel of its own that holds only the answer cells'
# definitions, and counts the env steps it takes (every gymnasium env made there is wrapped): a theta that
# comes back without the search having stepped the env did not come from searching.
HARNESS = Harness(("random_search",), setup="""
import gymnasium as _gym

_ENV_STEPS = [0]
_make = _gym.make


class _CountSteps(_gym.Wrapper):
    def step(self, action):
        _ENV_STEPS[0] += 1
        return self.env.step(action)


_gym.make = lambda *args, **kwargs: _CountSteps(_make(*args, **kwargs))


def _search(seed, iterations):
    _ENV_STEPS[0] = 0
    theta, curve = random_search("CartPole-v1", iterations=iterations, seed=seed)
    return theta, curve, _ENV_STEPS[0]
""", workers=2)
MIN_STEPS_PER_ITERATION = 16  # at least two 8-step episodes (CartPole's shortest) per iteration


def _random_search_policy(value: Any, iterations: int) -> tuple[Any, dict[str, list[float]] | None]:
    """(linear policy, curve) from what the harness returns: random_search's (theta, curve) and the env steps
    it took."""
    if not (isinstance(value, list) and len(value) == 3):
        raise ValueError("random_search must return (theta of shape (4,), curve)")
    stepped = int(value[2])
    if stepped < MIN_STEPS_PER_ITERATION * iterations:
        raise ValueError(f"random_search stepped the env {stepped} times in {iterations} iterations: the theta it "
                         "returned did not come from searching (each iteration runs episodes of the env)")
    theta = as_array(value[0])
    if theta is None or theta.shape != (4,) or not np.all(np.isfinite(theta)):
        raise ValueError("random_search must return (theta of shape (4,), curve)")
    curve = as_array(value[1])
    if curve is not None and curve.ndim == 2 and curve.shape[1] == 2:
        return linear_policy(theta), {"x": curve[:, 0].tolist(), "y": curve[:, 1].tolist()}
    return linear_policy(theta), None


def _make_random_search(rng: np.random.Generator, budget: Budget) -> Any:
    iterations = int(budget.rs_iterations)
    return seeds_training_check(
        "_search(inputs['seed'], inputs['iterations'])", lambda budget, seed: {"iterations": iterations, "seed": seed},
        lambda value: _random_search_policy(value, iterations), "CartPole-v1", RS_THRESHOLD, REFERENCE_CURVE,
        seeds=lambda budget: budget.rs_seeds, y_label="episode return", x_log=True, harness=HARNESS)(rng, budget)


# ---------------------------------------------------------------- the suite

TAXONOMY = {  # question -> (answer, why)
    "q1": ("model-free", "PPO never learns or uses a model of the environment's transitions."),
    "q2": ("model-based", "AlphaZero plans with the known rules of the game, a given model."),
    "q3": ("on-policy", "VPG's gradient needs trajectories from the current policy."),
    "q4": ("off-policy", "DDPG learns Q from a replay buffer of old experience."),
    "q5": ("q-learning", "DQN learns Q* and acts greedily with respect to it."),
    "q6": ("both", "DDPG learns a Q-function and a deterministic policy together."),
}

SUITE = Suite("01_spinning_up_concepts", [
    Check("ex1_rollout", "rollout", 3, _make_rollout, kind="unit"),
    Check("ex2_categorical", "categorical_log_prob", 2,
          compare_calls("categorical_log_prob", _logits_cases, _ref_categorical_log_prob)),
    Check("ex2_categorical", "sample_categorical", 1, _make_categorical_sampling),
    Check("ex3_gaussian", "gaussian_log_prob", 2,
          compare_calls("gaussian_log_prob", _gaussian_cases, _ref_gaussian_log_prob)),
    Check("ex3_gaussian", "sample_gaussian", 1, _make_gaussian_sampling),
    Check("ex4_returns", "discounted_return", 2,
          compare_calls("discounted_return", _reward_cases, _ref_discounted_return)),
    Check("ex4_returns", "reward_to_go", 2, compare_calls("reward_to_go", _reward_cases, _ref_reward_to_go)),
    Check("ex5_bellman", "bellman_solve", 3, _make_bellman),
    Check("ex6_monte_carlo", "mc_q_values", 2, _make_monte_carlo, timeout_s=120),
    *[Check("ex7_taxonomy", q, 1, answers_check("ANSWERS", q, a, why)) for q, (a, why) in TAXONOMY.items()],
    Check("ex8_random_search", "random_search", 4, _make_random_search, kind="training", timeout_s=300),
])
