"""Hidden checks for 02_policy_gradient (instructor only; left out of the student release).

Every input is drawn from the grader's generator, and every expected value comes from an independent
computation here: explicit double sums over each episode for the returns and GAE, the analytic score
function of a categorical and a Gaussian policy for the loss's gradient, and for the training check the
grader's own evaluation of the exported policy on its own seeds. Nothing here imports rlkit.answer_key.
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
    as_array,
    describe,
    exported_policy,
    seeds_training_check,
)

# ---------------------------------------------------------------- random rollouts


def _ends(rng: np.random.Generator, T: int, N: int, p_term: float, p_trunc: float) -> tuple[np.ndarray, np.ndarray]:
    """0/1 terminated and truncated flags, never both on one step."""
    u = rng.random((T, N))
    terminated = (u < p_term).astype(float)
    truncated = ((u >= p_term) & (u < p_term + p_trunc)).astype(float)
    return terminated, truncated


def _step_kind(case: dict[str, Any], t: int, n: int) -> str:
    """How step t of env n ends, for feedback: terminated, truncated, an episode end, or the batch's last step."""
    last = " (the batch's last row)" if t == np.shape(case["rewards"])[0] - 1 else ""
    if "terminated" in case and case["terminated"][t, n]:
        return "a terminal step" + last
    if "truncated" in case and case["truncated"][t, n]:
        return "a time-limit step" + last
    if "dones" in case and case["dones"][t, n]:
        return "an episode's last step" + last
    return "the batch's last row" if last else "a step"


def _latest(bad: np.ndarray) -> tuple[int, int]:
    """The wrong [t, n] with the largest t: errors of a backward recursion start there and spread to earlier t."""
    rows = np.argwhere(bad)
    t, n = rows[np.argmax(rows[:, 0])]
    return int(t), int(n)


def _rollout_check(function: str, cases: Any, reference: Any, show: Any, names: tuple[str, ...],
                   rtol: float = 1e-4, atol: float = 1e-5) -> Any:
    """Like compare_calls, for (T, N) outputs: a mismatch names the first wrong [t, n] and what kind of step it is."""

    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        case_list = list(cases(rng, budget))
        probe = Probe(f"[{function}(**case) for case in inputs['cases']]", {"cases": case_list})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(case_list):
                return Outcome.failed(f"{function} did not return one value per call.")
            for i, (case, got) in enumerate(zip(case_list, values)):
                label = f"case {i + 1}/{len(case_list)} ({show(case)})"
                want = reference(**case)
                wants = want if isinstance(want, tuple) else (want,)
                if len(names) > 1 and (not isinstance(got, list) or len(got) != len(names)):
                    return Outcome.failed(f"{label}: {function} must return the pair ({', '.join(names)}).")
                for name, w, g in zip(names, wants, got if len(names) > 1 else [got]):
                    arr = as_array(g)
                    if arr is None or arr.shape != w.shape:
                        return Outcome.failed(f"{label}: {name} must be an array of shape {w.shape}, got "
                                              f"{describe(g) if arr is None else f'shape {arr.shape}'}.")
                    bad = ~np.isclose(arr, w, rtol=rtol, atol=atol)
                    if bad.any():
                        t, n = _latest(bad)
                        return Outcome.failed(f"{label}: {int(bad.sum())} of {bad.size} entries differ; the latest "
                                              f"is {name}[{t}, {n}], {_step_kind(case, t, n)}: expected "
                                              f"{w[t, n]:.4f}, got {arr[t, n]:.4f}.")
            return Outcome.passed(f"{len(case_list)} random batches match")

        return [probe], verify

    return make


def _episode_end(dones: np.ndarray, t: int, n: int) -> int:
    """The last step of the episode that step t of env n belongs to (T - 1 when the batch cuts it off)."""
    k = t
    while k < dones.shape[0] - 1 and not dones[k, n]:
        k += 1
    return k


# ---------------------------------------------------------------- ex1: the policy-gradient loss

_TORCH = "(lambda T: {body})(__import__('torch'))"
CATEGORICAL_PROBE = _TORCH.format(body=(
    "[(logits := T.tensor(c['logits'], dtype=T.float64, requires_grad=True),"
    " lp := T.log_softmax(logits, dim=-1).gather(-1, T.as_tensor(c['actions']).view(-1, 1)).squeeze(-1),"
    " L := policy_gradient_loss(lp, T.as_tensor(c['weights'], dtype=T.float64)),"
    " [L.detach(), T.autograd.grad(L, logits)[0]])[-1] for c in inputs['cases']]"))
GAUSSIAN_PROBE = _TORCH.format(body=(
    "[(mu := T.tensor(c['mean'], dtype=T.float64, requires_grad=True),"
    " lp := T.distributions.Normal(mu, T.as_tensor(c['log_std']).exp()).log_prob(T.as_tensor(c['actions'])).sum(-1),"
    " L := policy_gradient_loss(lp, T.as_tensor(c['weights'], dtype=T.float64)),"
    " [L.detach(), T.autograd.grad(L, mu)[0]])[-1] for c in inputs['cases']]"))
WEIGHTS_PROBE = _TORCH.format(body=(
    "[(lp := T.tensor(c['log_prob'], dtype=T.float64, requires_grad=True),"
    " w := T.tensor(c['weights'], dtype=T.float64, requires_grad=True),"
    " L := policy_gradient_loss(lp, w),"
    " [None if g is None else g.detach() for g in T.autograd.grad(L, [lp, w], allow_unused=True)])[-1]"
    " for c in inputs['cases']]"))


def _softmax(logits: np.ndarray) -> np.ndarray:
    z = np.exp(logits - logits.max(axis=-1, keepdims=True))
    return z / z.sum(axis=-1, keepdims=True)


def _categorical_expected(case: dict[str, Any]) -> tuple[float, np.ndarray]:
    """L = -1/B sum_i w_i log pi(a_i), dL/dlogits_i = -w_i (onehot(a_i) - softmax(logits_i)) / B, by hand."""
    logits, actions, w = (np.asarray(case[k], dtype=float) for k in ("logits", "actions", "weights"))
    B, K = logits.shape
    probs = _softmax(logits)
    onehot = np.eye(K)[actions.astype(int)]
    log_pi = np.log(probs[np.arange(B), actions.astype(int)])
    return float(-(w * log_pi).sum() / B), -(w[:, None] * (onehot - probs)) / B


def _gaussian_expected(case: dict[str, Any]) -> tuple[float, np.ndarray]:
    """d/dmu log N(a; mu, sigma) = (a - mu) / sigma^2, so dL/dmu_i = -w_i (a_i - mu_i) / sigma^2 / B."""
    mean, log_std, actions, w = (np.asarray(case[k], dtype=float) for k in ("mean", "log_std", "actions", "weights"))
    var = np.exp(2 * log_std)
    log_pi = (-0.5 * (actions - mean) ** 2 / var - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
    B = len(mean)
    return float(-(w * log_pi).sum() / B), -(w[:, None] * (actions - mean) / var) / B


def _loss_check(policy: str) -> Any:
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        cases = []
        for _ in range(5):
            B = int(rng.integers(2, 40))
            if policy == "categorical":
                K = int(rng.integers(2, 6))
                cases.append({"logits": rng.normal(0, 1.5, (B, K)), "actions": rng.integers(0, K, B),
                              "weights": rng.normal(0, 2, B)})
            else:
                D = int(rng.integers(1, 4))
                cases.append({"mean": rng.normal(0, 1, (B, D)), "log_std": rng.normal(-0.5, 0.3, D),
                              "actions": rng.normal(0, 1.5, (B, D)), "weights": rng.normal(0, 2, B)})
        expected = _categorical_expected if policy == "categorical" else _gaussian_expected
        probe = Probe(CATEGORICAL_PROBE if policy == "categorical" else GAUSSIAN_PROBE, {"cases": cases})
        wrt = "logits" if policy == "categorical" else "Gaussian mean"

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(cases):
                return Outcome.failed("policy_gradient_loss did not return one loss per call.")
            for i, (case, got) in enumerate(zip(cases, values)):
                loss_want, grad_want = expected(case)
                loss, grad = as_array(got[0]), as_array(got[1])
                label = f"case {i + 1} ({policy} policy, batch {len(case['weights'])})"
                if loss is None or loss.shape != ():
                    return Outcome.failed(f"{label}: the loss must be a scalar tensor (the mean over the batch), "
                                          f"got shape {None if loss is None else loss.shape}.")
                if grad is None or grad.shape != grad_want.shape:
                    return Outcome.failed(f"{label}: the gradient w.r.t. the {wrt} has the wrong shape.")
                if not np.allclose(grad, grad_want, rtol=1e-5, atol=1e-8):
                    ratio = float(np.sum(grad * grad_want) / max(np.sum(grad_want**2), 1e-12))
                    why = (" It points the wrong way: gradient descent on the loss must climb J." if ratio < 0 else
                           f" It is {ratio:.3g} times the expected one: average over the batch." if abs(ratio - 1)
                           > 1e-3 and np.allclose(grad, ratio * grad_want, rtol=1e-4, atol=1e-8) else "")
                    return Outcome.failed(f"{label}: the gradient w.r.t. the {wrt} is not -1/B sum_i w_i grad "
                                          f"log pi(a_i|s_i).{why}")
                if not np.isclose(float(loss), loss_want, rtol=1e-5, atol=1e-8):
                    return Outcome.failed(f"{label}: the loss should be -mean(log_prob * weights) = {loss_want:.5f},"
                                          f" got {float(loss):.5f}.")
            return Outcome.passed(f"loss and gradient w.r.t. the {wrt} match the score function on "
                                  f"{len(cases)} batches")

        return [probe], verify

    return make


def _make_constant_weights(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
    cases = []
    for _ in range(3):
        B = int(rng.integers(2, 30))
        cases.append({"log_prob": -rng.exponential(1.0, B), "weights": rng.normal(0, 2, B)})

    def verify(results: list[ProbeResult]) -> Outcome:
        values = results[0].value
        if not isinstance(values, list) or len(values) != len(cases):
            return Outcome.failed("policy_gradient_loss did not return one loss per call.")
        for case, got in zip(cases, values):
            g_logp, g_w = got
            if g_w is not None and not np.allclose(as_array(g_w), 0.0):
                return Outcome.failed("the weights get a gradient: they are data (advantages), not a function of "
                                      "the policy's parameters; detach them.")
            want = -np.asarray(case["weights"]) / len(case["weights"])
            arr = None if g_logp is None else as_array(g_logp)
            if arr is None or arr.shape != want.shape or not np.allclose(arr, want, rtol=1e-5, atol=1e-8):
                return Outcome.failed("d loss / d log_prob should be -weights / batch size.")
        return Outcome.passed("the weights are treated as constants")

    return [Probe(WEIGHTS_PROBE, {"cases": cases})], verify


# ---------------------------------------------------------------- ex2: reward-to-go


def _rtg_cases(rng: np.random.Generator, budget: Budget) -> list[dict[str, Any]]:
    cases = []
    for i in range(8):
        T, N = int(rng.integers(1, 25)), int(rng.integers(1, 6))
        terminated, truncated = _ends(rng, T, N, 0.1, 0.1)
        case: dict[str, Any] = {"rewards": rng.normal(0, 1, (T, N)), "dones": np.maximum(terminated, truncated),
                                "gamma": float(rng.uniform(0.5, 0.999))}
        if i % 2:
            case["last_values"] = rng.normal(0, 3, N)
        cases.append(case)
    cases.append({"rewards": rng.normal(0, 1, (12, 3)), "dones": _ends(rng, 12, 3, 0.2, 0.0)[0], "gamma": 1.0,
                  "last_values": rng.normal(0, 3, 3)})  # undiscounted
    cases.append({"rewards": rng.normal(0, 1, (12, 3)), "dones": np.zeros((12, 3)), "gamma": 0.0})
    return cases


def _ref_reward_to_go(rewards: np.ndarray, dones: np.ndarray, gamma: float,
                      last_values: np.ndarray | None = None) -> np.ndarray:
    """R_t = sum_{k=t}^{end} gamma^(k-t) r_k (+ gamma^(T-t) V(s_T) when the batch cut the episode), term by term."""
    T, N = rewards.shape
    out = np.zeros((T, N))
    for n in range(N):
        for t in range(T):
            end = _episode_end(dones, t, n)
            total = sum(gamma ** (k - t) * rewards[k, n] for k in range(t, end + 1))
            if last_values is not None and end == T - 1 and not dones[end, n]:
                total += gamma ** (T - t) * last_values[n]
            out[t, n] = total
    return out


def _show_rtg(case: dict[str, Any]) -> str:
    T, N = case["rewards"].shape
    return (f"T={T}, N={N}, gamma={case['gamma']:.3f}, {int(case['dones'].sum())} episode ends, "
            f"last_values {'given' if 'last_values' in case else 'None'}")


# ---------------------------------------------------------------- ex3: REINFORCE targets from a RolloutBuffer

BUFFER_FIELDS = ("rewards", "values", "terminated", "truncated", "bootstrap_values", "last_values")
BUFFER_PROBE = (
    "[(buf := __import__('rlkit.buffers', fromlist=['RolloutBuffer']).RolloutBuffer(c['T'], c['N'], (3,)),"
    " [__import__('numpy').copyto(getattr(buf, f), c[f]) for f in inputs['fields']],"
    " reinforce_targets(buf, c['gamma'], c['lam']))[-1] for c in inputs['cases']]"
)


def _buffer_case(rng: np.random.Generator) -> dict[str, Any]:
    T, N = int(rng.integers(5, 30)), int(rng.integers(1, 6))
    terminated, truncated = _ends(rng, T, N, 0.08, 0.08)
    rewards = rng.normal(0, 1, (T, N)).astype(np.float32)
    return {"T": T, "N": N, "gamma": float(rng.uniform(0.8, 0.999)), "lam": float(rng.uniform(0.9, 1.0)),
            "rewards": rewards, "values": rng.normal(0, 2, (T, N)).astype(np.float32),
            "terminated": terminated.astype(np.float32), "truncated": truncated.astype(np.float32),
            "bootstrap_values": np.where(truncated > 0, rng.normal(0, 3, (T, N)), 0.0).astype(np.float32),
            "last_values": rng.normal(0, 3, N).astype(np.float32)}


def _ref_buffer_returns(c: dict[str, Any]) -> np.ndarray:
    """The bootstrapped discounted return of each step, summed over its own episode by hand."""
    T, N, gamma = c["T"], c["N"], c["gamma"]
    r, term, trunc = (np.asarray(c[k], dtype=float) for k in ("rewards", "terminated", "truncated"))
    boot, last = np.asarray(c["bootstrap_values"], dtype=float), np.asarray(c["last_values"], dtype=float)
    dones = np.maximum(term, trunc)
    out = np.zeros((T, N))
    for n in range(N):
        for t in range(T):
            end = _episode_end(dones, t, n)
            total = sum(gamma ** (k - t) * r[k, n] for k in range(t, end + 1))
            if trunc[end, n]:
                total += gamma ** (end + 1 - t) * boot[end, n]  # a time limit: V(final_obs)
            elif not term[end, n]:
                total += gamma ** (end + 1 - t) * last[n]  # the batch cut the episode: V(s_T)
            out[t, n] = total
    return out


def _make_reinforce_targets(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
    cases = [_buffer_case(rng) for _ in range(5)]
    probe = Probe(BUFFER_PROBE, {"cases": cases, "fields": list(BUFFER_FIELDS)})

    def verify(results: list[ProbeResult]) -> Outcome:
        values = results[0].value
        if not isinstance(values, list) or len(values) != len(cases):
            return Outcome.failed("reinforce_targets did not return one result per call.")
        for i, (case, got) in enumerate(zip(cases, values)):
            if not isinstance(got, list) or len(got) != 2:
                return Outcome.failed("reinforce_targets must return the pair (advantages, returns).")
            want = _ref_buffer_returns(case)
            adv, ret = as_array(got[0]), as_array(got[1])
            label = (f"buffer {i + 1} (T={case['T']}, N={case['N']}, gamma={case['gamma']:.3f}, "
                     f"{int(case['terminated'].sum())} terminations, {int(case['truncated'].sum())} time limits)")
            if ret is None or ret.shape != want.shape:
                return Outcome.failed(f"{label}: returns must have shape {want.shape}.")
            if not np.allclose(ret, want, rtol=1e-4, atol=1e-4):
                t, n = _latest(~np.isclose(ret, want, rtol=1e-4, atol=1e-4))
                where = ("a time-limit step" if case["truncated"][t, n] else "a terminal step"
                         if case["terminated"][t, n] else "a step")
                return Outcome.failed(f"{label}: returns[{t}, {n}] ({where}) should be {want[t, n]:.4f}, got "
                                      f"{ret[t, n]:.4f}.")
            if adv is None or adv.shape != want.shape or not np.allclose(adv, want - case["values"], rtol=1e-4,
                                                                        atol=1e-4):
                return Outcome.failed(f"{label}: advantages must be returns - values.")
        return Outcome.passed(f"{len(cases)} buffers with terminations and time limits match")

    return [probe], verify


# ---------------------------------------------------------------- ex5: GAE


def _gae_case(rng: np.random.Generator, lam: float) -> dict[str, Any]:
    T, N = int(rng.integers(4, 25)), int(rng.integers(1, 6))
    terminated, truncated = _ends(rng, T, N, 0.1, 0.1)
    values = rng.normal(0, 2, (T, N))
    # V(s_{t+1}): the next row, V(final_obs) at a time limit, and junk after a termination (it must be masked)
    next_values = np.concatenate([values[1:], rng.normal(0, 2, (1, N))])
    next_values = np.where(truncated > 0, rng.normal(0, 3, (T, N)), next_values)
    next_values = np.where(terminated > 0, rng.normal(0, 50, (T, N)), next_values)
    return {"rewards": rng.normal(0, 1, (T, N)), "values": values, "next_values": next_values,
            "terminated": terminated, "truncated": truncated, "gamma": float(rng.uniform(0.8, 0.999)),
            "lam": lam}


def _gae_cases(kind: str) -> Any:
    def cases(rng: np.random.Generator, budget: Budget) -> list[dict[str, Any]]:
        if kind == "td":
            return [_gae_case(rng, 0.0) for _ in range(4)]
        if kind == "mc":
            return [_gae_case(rng, 1.0) for _ in range(4)]
        return [_gae_case(rng, float(rng.uniform(0.5, 0.99))) for _ in range(6)]

    return cases


def _delta(c: dict[str, Any], k: int, n: int) -> float:
    nv = 0.0 if c["terminated"][k, n] else c["gamma"] * c["next_values"][k, n]
    return c["rewards"][k, n] + nv - c["values"][k, n]


def _ref_gae(rewards, values, next_values, terminated, truncated, gamma, lam) -> tuple[np.ndarray, np.ndarray]:
    """A_t = sum_{k=t}^{end of episode or batch} (gamma lam)^(k-t) delta_k, as a double sum."""
    c = {"rewards": rewards, "values": values, "next_values": next_values, "terminated": terminated, "gamma": gamma}
    dones = np.maximum(terminated, truncated)
    T, N = rewards.shape
    adv = np.zeros((T, N))
    for n in range(N):
        for t in range(T):
            adv[t, n] = sum((gamma * lam) ** (k - t) * _delta(c, k, n) for k in range(t, _episode_end(dones, t, n) + 1))
    return adv, adv + values


def _ref_td(rewards, values, next_values, terminated, truncated, gamma, lam) -> tuple[np.ndarray, np.ndarray]:
    """lambda = 0: the one-step TD error r_t + gamma V(s_{t+1}) - V(s_t) (no bootstrap after a termination)."""
    adv = rewards + gamma * (1.0 - terminated) * next_values - values
    return adv, adv + values


def _ref_mc(rewards, values, next_values, terminated, truncated, gamma, lam) -> tuple[np.ndarray, np.ndarray]:
    """lambda = 1: the discounted return to the episode's end, bootstrapped there unless it terminated, minus V."""
    dones = np.maximum(terminated, truncated)
    T, N = rewards.shape
    ret = np.zeros((T, N))
    for n in range(N):
        for t in range(T):
            end = _episode_end(dones, t, n)
            total = sum(gamma ** (k - t) * rewards[k, n] for k in range(t, end + 1))
            if not terminated[end, n]:
                total += gamma ** (end + 1 - t) * next_values[end, n]
            ret[t, n] = total
    return ret - values, ret


def _show_gae(case: dict[str, Any]) -> str:
    T, N = case["rewards"].shape
    return (f"T={T}, N={N}, gamma={case['gamma']:.3f}, lam={case['lam']:.3f}, {int(case['terminated'].sum())} "
            f"terminations, {int(case['truncated'].sum())} truncations")


# ---------------------------------------------------------------- ex4: REINFORCE with a baseline on CartPole

REFERENCE_CURVE = "curves/vpg_CartPole-v1.csv"
THRESHOLD = 475.0
# The grader trains, in a kernel of its own, VPG with the student's reinforce_targets and policy_gradient_loss
# (and the reward_to_go they call): what train_reinforce in the notebook does, minus anything else it could do.
HARNESS = Harness(("reinforce_targets", "policy_gradient_loss"), setup="""
from rlkit.onpolicy import train_vpg as _train_vpg
from rlkit.onpolicy.presets import preset as _preset


def _train(seed, steps):
    pieces = {"advantages_and_returns": reinforce_targets, "policy_gradient_loss": policy_gradient_loss}
    return _train_vpg("CartPole-v1", _preset("vpg", "CartPole-v1", total_steps=steps, seed=seed), progress=False,
                      **pieces)
""", workers=2)
TRAIN_RECIPE = "_train(inputs['seed'], inputs['steps']).export()"


_make_training = seeds_training_check(
    TRAIN_RECIPE, lambda budget, seed: {"steps": int(budget.train_steps), "seed": seed},
    lambda value: exported_policy(value, "train_reinforce"), "CartPole-v1", THRESHOLD, REFERENCE_CURVE,
    seeds=lambda budget: budget.train_seeds, condition=" after the grade budget's env steps", harness=HARNESS)


# ---------------------------------------------------------------- the suite

SUITE = Suite("02_policy_gradient", [
    Check("ex1_pg_loss", "pg_loss_categorical", 1.5, _loss_check("categorical")),
    Check("ex1_pg_loss", "pg_loss_gaussian", 0.5, _loss_check("gaussian")),
    Check("ex1_pg_loss", "pg_loss_constant_weights", 1, _make_constant_weights),
    Check("ex2_reward_to_go", "reward_to_go", 4,
          _rollout_check("reward_to_go", _rtg_cases, _ref_reward_to_go, _show_rtg, ("returns",))),
    Check("ex3_reinforce_targets", "reinforce_targets", 2, _make_reinforce_targets),
    Check("ex4_train_cartpole", "reinforce_cartpole", 6, _make_training, kind="training", timeout_s=300),
    Check("ex5_gae", "gae_advantages", 3,
          _rollout_check("gae_advantages", _gae_cases("gae"), _ref_gae, _show_gae, ("advantages", "returns"))),
    Check("ex5_gae", "gae_lambda0_td_error", 1,
          _rollout_check("gae_advantages", _gae_cases("td"), _ref_td, _show_gae, ("advantages", "returns"))),
    Check("ex5_gae", "gae_lambda1_discounted_return", 1,
          _rollout_check("gae_advantages", _gae_cases("mc"), _ref_mc, _show_gae, ("advantages", "returns"))),
])
