"""Hidden checks for 03_ppo (instructor only; left out of the student release).

Inputs come from the grader's generator (random log-probabilities, advantages, values, rollout buffers,
evaluation seeds), and every expected value is computed here independently: element-wise loops over the
PPO formulas, brute-force sums over each episode for GAE, rollouts of a real time-limited env, and the
grader's own evaluation of the trained policy. Nothing is imported from the reference solutions.
"""

from __future__ import annotations

import math
from typing import Any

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
    all_of,
    answers_check,
    as_array,
    exported_policy,
    seeds_training_check,
)
from rlkit.course.public.nb03_ppo import HELPERS, gae_probe, tensor_note

# ---------------------------------------------------------------- ex1: the clipped surrogate


def _surrogate_cases(rng: np.random.Generator) -> list[dict[str, Any]]:
    cases = []
    for _ in range(6):
        n = int(rng.integers(8, 40))
        eps = float(rng.choice([0.1, 0.2, 0.3]))
        old = rng.normal(-1.0, 1.0, n)
        log_ratio = rng.normal(0.0, 0.35, n)
        adv = rng.normal(0.0, 1.5, n)
        # one sample in each region: ratio inside / above / below the clip range, for A > 0 and A < 0
        for k, (lr, sign) in enumerate([(0.5 * eps, 1), (0.5 * eps, -1), (2.5 * eps, 1), (2.5 * eps, -1),
                                        (-2.5 * eps, 1), (-2.5 * eps, -1)]):
            log_ratio[k] = math.log1p(lr) if lr > -1 else lr
            adv[k] = sign * abs(adv[k]) + sign * 0.1
        # no ratio on the clip boundary itself, where the gradient of min/clamp is a convention
        r = np.exp(log_ratio)
        near = np.abs(np.abs(r - 1.0) - eps) < 1e-3
        log_ratio[near] += 0.01
        cases.append({"log_prob": old + log_ratio, "old_log_prob": old, "advantages": adv, "clip_coef": eps})
    n = int(rng.integers(8, 20))  # ratio exactly 1: the clipped surrogate's gradient is the policy gradient's
    old = rng.normal(-1.0, 1.0, n)
    cases.append({"log_prob": old.copy(), "old_log_prob": old, "advantages": rng.normal(0, 1, n), "clip_coef": 0.2})
    return cases


def _ref_surrogate(log_prob: np.ndarray, old_log_prob: np.ndarray, advantages: np.ndarray,
                   clip_coef: float) -> dict[str, Any]:
    """Element by element: the objective, its derivative in log pi, and the diagnostics."""
    n = len(log_prob)
    objective, kl, clipped, grad = 0.0, 0.0, 0, np.zeros(n)
    for i in range(n):
        r = math.exp(log_prob[i] - old_log_prob[i])
        a = advantages[i]
        r_clip = min(max(r, 1.0 - clip_coef), 1.0 + clip_coef)
        if r * a <= r_clip * a:  # the unclipped term is the min (or both agree): d(r a)/d log pi = r a
            objective += r * a
            grad[i] = -r * a / n
        else:  # the clipped term is the min, and it is constant in log pi
            objective += r_clip * a
        kl += (r - 1.0) - math.log(r)
        clipped += abs(r - 1.0) > clip_coef
    return {"loss": -objective / n, "approx_kl": kl / n, "clip_fraction": clipped / n, "grad": grad}


def _describe_case(case: dict[str, Any]) -> str:
    r = np.exp(case["log_prob"] - case["old_log_prob"])
    return (f"{len(r)} samples, eps={case['clip_coef']}, ratios {np.round(r[:4], 3).tolist()}..., "
            f"advantages {np.round(case['advantages'][:4], 3).tolist()}...")


def _make_surrogate(part: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        cases = _surrogate_cases(rng)
        probe = Probe(f"{HELPERS}.surrogate_outputs(clipped_surrogate_loss, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(cases):
                return Outcome.failed("clipped_surrogate_loss did not return one result per call.")
            for i, (case, got) in enumerate(zip(cases, values)):
                want = _ref_surrogate(**case)
                label = f"case {i + 1}/{len(cases)} ({_describe_case(case)})"
                if part == "loss":
                    if not math.isclose(got["loss"], want["loss"], rel_tol=1e-4, abs_tol=1e-6):
                        return Outcome.failed(f"{label}: expected loss {want['loss']:.6f}, got {got['loss']:.6f} "
                                              "(L = -mean(min(r A, clip(r, 1-eps, 1+eps) A))).")
                elif part == "diagnostics":
                    if tensor_note(got):
                        return Outcome.failed(tensor_note(got))
                    for key in ("approx_kl", "clip_fraction"):
                        if not math.isclose(got[key], want[key], rel_tol=1e-4, abs_tol=1e-6):
                            return Outcome.failed(f"{label}: expected {key} {want[key]:.6f}, got {got[key]:.6f}.")
                else:
                    grad = None if got["grad"] is None else as_array(got["grad"])
                    if grad is None:
                        return Outcome.failed(f"{label}: the loss has no gradient with respect to log_prob "
                                              "(was it detached, or computed outside torch?).")
                    if grad.shape != want["grad"].shape or not np.allclose(grad, want["grad"], rtol=1e-4, atol=1e-7):
                        ratio_one = np.allclose(case["log_prob"], case["old_log_prob"])
                        why = ("at ratio 1 it must equal the policy gradient's, -A / n" if ratio_one else
                               "it must be 0 where the clipped term is the min and -r A / n elsewhere")
                        return Outcome.failed(f"{label}: d loss / d log_prob is wrong: {why}; expected "
                                              f"{np.round(want['grad'][:6], 4).tolist()}..., got "
                                              f"{np.round(grad[:6], 4).tolist()}...")
            return Outcome.passed(f"{len(cases)} cases match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex2: the value loss


def _value_cases(rng: np.random.Generator, clipped: bool) -> list[dict[str, Any]]:
    cases = []
    for _ in range(5):
        n = int(rng.integers(5, 30))
        old = rng.normal(0, 2, n)
        values = old + rng.normal(0, 0.5, n)  # moves inside and outside +-eps around V_old
        case: dict[str, Any] = {"values": values, "returns": old + rng.normal(0, 1.5, n)}
        if clipped:
            case.update(old_values=old, clip_coef=float(rng.choice([0.1, 0.2, 0.5])))
        elif len(cases) % 2:
            case["old_values"] = None  # the trainer's call with clipping off: (values, returns, None, None)
        cases.append(case)
    return cases


def _ref_value_loss(values: np.ndarray, returns: np.ndarray, old_values: np.ndarray | None = None,
                    clip_coef: float | None = None) -> tuple[float, np.ndarray]:
    n = len(values)
    total, grad = 0.0, np.zeros(n)
    for i in range(n):
        err = values[i] - returns[i]
        if old_values is None or clip_coef is None:
            total += err**2
            grad[i] = err / n
            continue
        v_clip = old_values[i] + min(max(values[i] - old_values[i], -clip_coef), clip_coef)
        err_clip = v_clip - returns[i]
        if err**2 >= err_clip**2:
            total += err**2
            grad[i] = err / n
        else:
            total += err_clip**2
            grad[i] = err_clip / n if abs(values[i] - old_values[i]) < clip_coef else 0.0
    return 0.5 * total / n, grad


def _make_value_loss(clipped: bool):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        cases = _value_cases(rng, clipped)
        probe = Probe(f"{HELPERS}.value_loss_outputs(value_loss, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(cases):
                return Outcome.failed("value_loss did not return one result per call.")
            for i, (case, got) in enumerate(zip(cases, values)):
                want, want_grad = _ref_value_loss(**case)
                how = (f"clip_coef={case['clip_coef']}" if clipped else
                       "old_values=None, clip_coef=None" if "old_values" in case else "two arguments")
                label = f"case {i + 1}/{len(cases)} ({len(case['values'])} values, {how})"
                if not math.isclose(got["loss"], want, rel_tol=1e-5, abs_tol=1e-7):
                    formula = ("0.5 * mean(max((V - R)^2, (V_old + clip(V - V_old, -eps, eps) - R)^2))" if clipped
                               else "0.5 * mean((V - R)^2)")
                    return Outcome.failed(f"{label}: expected {want:.6f}, got {got['loss']:.6f} ({formula}).")
                grad = None if got["grad"] is None else as_array(got["grad"])
                if grad is None or grad.shape != want_grad.shape or not np.allclose(grad, want_grad, atol=1e-7):
                    return Outcome.failed(f"{label}: the loss value is right but its gradient with respect to "
                                          "values is not (is something detached that should not be?).")
            return Outcome.passed(f"{len(cases)} cases match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex3: advantages and returns, time limits


def _ref_gae(rewards: np.ndarray, values: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
             bootstrap_values: np.ndarray, last_values: np.ndarray, gamma: float, lam: float,
             **_: Any) -> tuple[np.ndarray, np.ndarray]:
    """A_t = sum_{k=t}^{end of episode} (gamma lam)^(k-t) delta_k, summed term by term for every (t, n)."""
    T, N = rewards.shape
    adv = np.zeros((T, N))
    for n in range(N):
        deltas = np.zeros(T)
        for k in range(T):
            if terminated[k, n]:
                future = 0.0  # no future after a terminal state
            elif truncated[k, n]:
                future = bootstrap_values[k, n]  # the time limit cut a state that had a future: V(final_obs)
            elif k + 1 < T:
                future = values[k + 1, n]
            else:
                future = last_values[n]
            deltas[k] = rewards[k, n] + gamma * future - values[k, n]
        for t in range(T):
            total, k = 0.0, t
            while k < T:
                total += (gamma * lam) ** (k - t) * deltas[k]
                if terminated[k, n] or truncated[k, n]:
                    break
                k += 1
            adv[t, n] = total
    return adv, adv + values


def _random_buffer(rng: np.random.Generator) -> dict[str, Any]:
    T, N = int(rng.integers(6, 25)), int(rng.integers(1, 5))
    ends = rng.random((T, N))
    terminated = (ends < 0.08).astype(float)
    truncated = ((ends >= 0.08) & (ends < 0.18)).astype(float)
    return {"rewards": rng.normal(0, 1, (T, N)), "values": rng.normal(0, 2, (T, N)), "terminated": terminated,
            "truncated": truncated, "bootstrap_values": truncated * rng.normal(3, 2, (T, N)),
            "last_values": rng.normal(0, 2, N), "gamma": float(rng.uniform(0.8, 0.999)),
            "lam": float(rng.choice([0.0, 0.9, 0.95, 1.0, float(rng.uniform(0.5, 1.0))]))}


def _time_limit_buffer(rng: np.random.Generator) -> dict[str, Any]:
    """A rollout of Pendulum-v1 (it never terminates) with a short time limit, collected as the trainer does."""
    from rlkit.envs import make_vec_env
    from rlkit.nets import Critic, GaussianActor
    from rlkit.onpolicy.rollout import collect_rollout, make_buffer

    seed = int(rng.integers(10**6))
    torch.manual_seed(seed)
    envs = make_vec_env("Pendulum-v1", 3, seed=seed, max_episode_steps=int(rng.integers(12, 30)))
    try:
        actor, critic = GaussianActor(3, 1, (16,)), Critic(3, (16,))
        with torch.no_grad():  # a critic whose V(s) varies a lot with s: V(final_obs) != V(reset obs)
            for p in critic.parameters():
                p.mul_(4.0)
        buffer = make_buffer(envs, int(rng.integers(60, 90)))
        obs, _ = envs.reset(seed=[seed + i for i in range(3)])
        collect_rollout(envs, obs, actor, critic, buffer)
    finally:
        envs.close()
    case = {name: getattr(buffer, name).astype(float) for name in
            ("rewards", "values", "terminated", "truncated", "bootstrap_values")}
    case.update(last_values=buffer.last_values.astype(float), gamma=float(rng.uniform(0.9, 0.99)),
                lam=float(rng.uniform(0.8, 1.0)))
    return case


def _make_gae(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        cases = [_time_limit_buffer(rng)] if kind == "time_limit" else [_random_buffer(rng) for _ in range(5)]
        for case in cases:  # the buffer stores float32: compare with what the student's function receives
            for key in ("rewards", "values", "terminated", "truncated", "bootstrap_values", "last_values"):
                case[key] = np.asarray(case[key], dtype=np.float32).astype(np.float64)
        probe = Probe(gae_probe(), {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(cases):
                return Outcome.failed("advantages_and_returns did not return one result per buffer.")
            for i, (case, got) in enumerate(zip(cases, values)):
                want_adv, want_ret = _ref_gae(**case)
                T, N = want_ret.shape
                label = (f"Pendulum-v1 rollout ({T} steps x {N} envs, time limit only)" if kind == "time_limit"
                         else f"buffer {i + 1}/{len(cases)} ({T} steps x {N} envs, gamma={case['gamma']:.3f}, "
                              f"lambda={case['lam']:.3f})")
                if not isinstance(got, list) or len(got) != 2:
                    return Outcome.failed("advantages_and_returns must return the pair (advantages, returns).")
                adv, ret = as_array(got[0]), as_array(got[1])
                if adv is None or ret is None or adv.shape != (T, N) or ret.shape != (T, N):
                    return Outcome.failed(f"{label}: advantages and returns must have shape ({T}, {N}).")
                cut = (case["truncated"] > 0) & (case["terminated"] == 0)
                if cut.any():
                    want_cut = case["rewards"][cut] + case["gamma"] * case["bootstrap_values"][cut]
                    if not np.allclose(ret[cut], want_cut, rtol=1e-4, atol=1e-4):
                        as_termination = np.allclose(ret[cut], case["rewards"][cut], rtol=1e-4, atol=1e-4)
                        why = (" They equal r_t: the time limit was treated as a termination." if as_termination
                               else "")
                        return Outcome.failed(
                            f"{label}: at the {int(cut.sum())} time-limit steps the value target must be "
                            f"r_t + gamma V(final_obs), e.g. {np.round(want_cut[:3], 4).tolist()}, got "
                            f"{np.round(ret[cut][:3], 4).tolist()}.{why}")
                if not np.allclose(ret, want_ret, rtol=1e-4, atol=1e-4):
                    t, n = np.unravel_index(np.argmax(np.abs(ret - want_ret)), ret.shape)
                    return Outcome.failed(f"{label}: returns differ from the brute-force GAE sum, e.g. at t={t}, "
                                          f"env {n}: expected {want_ret[t, n]:.4f}, got {ret[t, n]:.4f}.")
                if not np.allclose(adv, want_adv, rtol=1e-4, atol=1e-4):
                    return Outcome.failed(f"{label}: returns are right but advantages are not returns - values.")
            return Outcome.passed(f"{len(cases)} buffer(s) match the brute-force GAE, time limits bootstrapped")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex4: PPO trained with the student's functions

REFERENCE_CURVE = "curves/ppo_InvertedPendulum-v5.csv"
THRESHOLD = 950.0


# The student's three PPO functions, by name, in a harness kernel (08 and 09 train with them too).
PPO_FUNCTIONS = ("advantages_and_returns", "clipped_surrogate_loss", "value_loss")
PPO_PIECES_SETUP = "_PPO = {" + ", ".join(f"{name!r}: {name}" for name in PPO_FUNCTIONS) + "}\n"

# The grader trains, in a kernel of its own, PPO with the student's three functions (what run_ppo does).
HARNESS = Harness(PPO_FUNCTIONS, setup=PPO_PIECES_SETUP + """
from rlkit.onpolicy import train_ppo as _train_ppo
from rlkit.onpolicy.presets import preset as _preset


def _train(seed, steps):
    config = _preset("ppo", "InvertedPendulum-v5", total_steps=steps, seed=seed)
    return _train_ppo("InvertedPendulum-v5", config, progress=False, **_PPO)
""", workers=2)
TRAIN_RECIPE = "_train(inputs['seed'], inputs['steps']).export()"

_make_training = seeds_training_check(
    TRAIN_RECIPE, lambda budget, seed: {"steps": int(budget.train_steps), "seed": seed},
    lambda value: exported_policy(value, "run_ppo"), "InvertedPendulum-v5", THRESHOLD, REFERENCE_CURVE,
    seeds=lambda budget: budget.train_seeds, harness=HARNESS)


# ---------------------------------------------------------------- ex5: reading the diagnostics

DIAGNOSES = {  # question -> (answer, why)
    "q1": ("step-too-large", "approx KL of 0.1-0.5 and a clip fraction above 0.5 mean each update moves the policy "
                             "far outside the trust region: lower the learning rate (or epochs), or set target_kl."),
    "q2": ("critic-not-learning", "explained variance near 0 means V(s) predicts the returns no better than a "
                                  "constant, so the advantages are mostly noise; look at the value targets and "
                                  "the reward scale."),
    "q3": ("exploration-collapsed", "a Gaussian policy's entropy falling fast while the return stalls means its "
                                    "std shrank before it found better actions: the policy stopped exploring."),
    "q4": ("healthy", "KL around 0.01, a clip fraction of 0.05-0.2, slowly falling entropy and a rising explained "
                      "variance are what a PPO run that learns looks like."),
}


def your_ppo_checks(exercise: str) -> list[Check]:
    """This notebook's hidden checks of the three PPO pieces, one point each, for a later notebook's "your PPO
    from notebook 03" exercise (08 and 09 train with the student's own functions)."""
    return [
        Check(exercise, "ppo_surrogate", 1, all_of(_make_surrogate("loss"), _make_surrogate("gradient"),
                                                   _make_surrogate("diagnostics"))),
        Check(exercise, "ppo_value_loss", 1, all_of(_make_value_loss(clipped=False), _make_value_loss(clipped=True))),
        Check(exercise, "ppo_gae", 1, all_of(_make_gae("time_limit"), _make_gae("random")), timeout_s=60),
    ]


SUITE = Suite("03_ppo", [
    Check("ex1_clipped_surrogate", "surrogate_loss", 2, _make_surrogate("loss")),
    Check("ex1_clipped_surrogate", "approx_kl_and_clip_fraction", 1, _make_surrogate("diagnostics")),
    Check("ex1_clipped_surrogate", "surrogate_gradient", 2, _make_surrogate("gradient")),
    Check("ex2_value_loss", "value_loss_unclipped", 1, _make_value_loss(clipped=False)),
    Check("ex2_value_loss", "value_loss_clipped", 1, _make_value_loss(clipped=True)),
    Check("ex3_truncation_bug", "time_limit_bootstrap", 2, _make_gae("time_limit"), timeout_s=60),
    Check("ex3_truncation_bug", "gae_brute_force", 2, _make_gae("random")),
    Check("ex4_run_ppo", "ppo_inverted_pendulum", 5, _make_training, kind="training", timeout_s=300),
    *[Check("ex5_diagnoses", q, 1, answers_check("DIAGNOSES", q, a, why)) for q, (a, why) in DIAGNOSES.items()],
])
