"""Hidden checks for 06_gail (instructor only; left out of the student release).

Inputs come from the grader's generator (random logits and scores, confident ones of magnitude 20-150 where
the log of a sigmoid is -inf in float32, discriminators and actors with random weights, random target norms),
and every expected value is computed here independently, in numpy: softplus as max(l, 0) + log1p(e^-|l|) and
the BCE gradient from the sigmoid, the LSGAN terms and their gradient, the reward in each sign convention, the
input gradient of each discriminator in closed form (w for a linear one, W1^T (w2 (1 - h^2)) for a Tanh net
with one hidden layer, A x for D(x) = x^T A x / 2) and the gradient the penalty gives their weights, each
actor's forward pass, its log-likelihood and the gradient of its last bias (and of log_std). Nothing is
imported from the reference solutions.

Expert and policy batches are always equal-sized, as the trainer draws them: for unequal ones the BCE mean over
the concatenated batch (the answer key's) and the average of the two means (the LSGAN formula's) differ, and
the notebook asks for neither.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import (
    Check,
    Outcome,
    Probe,
    ProbeResult,
    Suite,
    answers_check,
    as_array,
)
from rlkit.course.public.nb06_gail import (
    HELPERS,
    describe_value,
    penalty_error,
    reward_problem,
    scalar_problem,
)
from rlkit.grading.hidden import nb03_ppo as ppo_checks
from rlkit.grading.hidden.preset_training import preset_training

# ---------------------------------------------------------------- independent numpy math


def _f32(x: Any) -> np.ndarray:
    """What the student's function receives: the case's numbers as float32."""
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def _softplus(x: np.ndarray) -> np.ndarray:
    """log(1 + e^x), stable for any x."""
    return np.maximum(x, 0.0) + np.log1p(np.exp(-np.abs(x)))


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _value(got: dict[str, Any]) -> float:
    return float(np.asarray(got["value"], dtype=float).reshape(-1)[0])


def _grad_problem(got: dict[str, Any], key: str, want: np.ndarray, label: str, what: str) -> str:
    grad = as_array(got.get(key))
    if grad is None:
        return f"{label}: no gradient reached the {what}."
    grad = grad.reshape(-1)
    if grad.shape != want.shape or not np.all(np.isfinite(grad)):
        return f"{label}: the gradient with respect to the {what} is {describe_value(grad)}, not finite numbers."
    if not np.allclose(grad, want, rtol=1e-3, atol=1e-5):
        i = int(np.argmax(np.abs(grad - want)))
        return (f"{label}: the gradient with respect to the {what} should be {want[i]:.6f} at index {i}, got "
                f"{grad[i]:.6f}.")
    return ""


# ---------------------------------------------------------------- ex2: the discriminator loss


def _bce_case(rng: np.random.Generator, kind: str) -> dict[str, Any]:
    b = int(rng.integers(4, 40))
    if kind == "large":  # confident logits, many on the wrong side: log(sigmoid) is -inf, torch's BCE clamps at 100
        expert = rng.uniform(20, 150, b) * np.where(rng.random(b) < 0.6, -1.0, 1.0)
        policy = rng.uniform(20, 150, b) * np.where(rng.random(b) < 0.6, 1.0, -1.0)
        expert[0], policy[0] = -rng.uniform(100, 150), rng.uniform(100, 150)
    else:
        expert, policy = rng.normal(1.0, 3.0, b), rng.normal(-1.0, 3.0, b)
    case: dict[str, Any] = {"expert": expert.tolist(), "policy": policy.tolist()}
    if kind == "column":
        case.update(column=True, catch=True)
    return case


def _bce(case: dict[str, Any]) -> tuple[float, np.ndarray, np.ndarray]:
    """The loss and its gradients: mean over the 2B samples of softplus(-l) (expert) and softplus(l) (policy)."""
    e, p = _f32(case["expert"]), _f32(case["policy"])
    n = len(e) + len(p)
    return (_softplus(-e).sum() + _softplus(p).sum()) / n, -_sigmoid(-e) / n, _sigmoid(p) / n


def _bce_label(i: int, n: int, case: dict[str, Any], kind: str) -> str:
    what = ", (B, 1)-shaped logits" if case.get("column") else ", logits of magnitude 20-150" if kind == "large" else ""
    return f"batch {i + 1}/{n} ({len(case['expert'])} expert and {len(case['policy'])} policy logits{what})"


def _make_bce(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        kinds = {"value": ["random"] * 3, "large": ["large"] * 3, "gradient": ["random", "random", "column"]}[kind]
        cases = [_bce_case(rng, k) for k in kinds]
        probe = Probe(f"{HELPERS}.loss_outputs(discriminator_loss, inputs['cases'], 'discriminator_loss')",
                      {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(cases):
                return Outcome.failed("discriminator_loss did not return one loss per call.")
            for i, (case, got) in enumerate(zip(cases, values)):
                label = _bce_label(i, len(cases), case, kind)
                problem = scalar_problem(got, "discriminator_loss", label)
                if problem:
                    if case.get("column") and "error_type" in got:
                        problem += " A discriminator may return (B, 1): flatten both batches first."
                    return Outcome.failed(problem)
                want, grad_e, grad_p = _bce(case)
                value = _value(got)
                if not np.isclose(value, want, rtol=1e-4, atol=1e-4):
                    e, p = _f32(case["expert"]), _f32(case["policy"])
                    n = len(e) + len(p)
                    swapped = (_softplus(e).sum() + _softplus(-p).sum()) / n
                    why = ""
                    if np.isclose(value, swapped, rtol=1e-4, atol=1e-4):
                        why = (" That is the loss with the labels swapped; D = P(expert): expert samples have label 1, "
                               "policy samples label 0.")
                    elif np.isclose(value, want * n, rtol=1e-4):
                        why = " That is the sum over the samples; take the mean."
                    elif np.isclose(value, -want, rtol=1e-4):
                        why = " The sign is flipped: the loss is minus the log-likelihood of the labels."
                    elif kind == "large":
                        why = (" With confident logits the log of a sigmoid is -inf (or clamped, as torch's BCE on "
                               "probabilities clamps it at -100): work with the logits (softplus, BCE with logits).")
                    return Outcome.failed(f"{label}: expected the mean binary cross-entropy {want:.5f}, got "
                                          f"{value:.5f}.{why}")
                if kind in ("large", "gradient"):
                    for key, grad, side in (("expert_grad", grad_e, "expert"), ("policy_grad", grad_p, "policy")):
                        problem = _grad_problem(got, key, grad, label, f"{side} logits")
                        if problem:
                            return Outcome.failed(problem + " The gradient of the mean BCE with respect to a logit "
                                                  "is (D - label) / 2B.")
            return Outcome.passed(f"{len(cases)} batches match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex3: LSGAN


def _lsgan_case(rng: np.random.Generator, column: bool) -> dict[str, Any]:
    b = int(rng.integers(4, 40))
    case: dict[str, Any] = {"expert": rng.normal(0.5, 1.5, b).tolist(), "policy": rng.normal(-0.5, 1.5, b).tolist()}
    if column:
        case.update(column=True, catch=True)
    return case


def _make_lsgan_loss(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
    cases = [_lsgan_case(rng, False), _lsgan_case(rng, False), _lsgan_case(rng, True)]
    probe = Probe(f"{HELPERS}.loss_outputs(lsgan_loss, inputs['cases'], 'lsgan_loss')", {"cases": cases})

    def verify(results: list[ProbeResult]) -> Outcome:
        for i, (case, got) in enumerate(zip(cases, results[0].value)):
            e, p = _f32(case["expert"]), _f32(case["policy"])
            label = (f"batch {i + 1}/{len(cases)} ({len(e)} expert and {len(p)} policy scores"
                     f"{', (B, 1)-shaped' if case.get('column') else ''})")
            problem = scalar_problem(got, "lsgan_loss", label)
            if problem:
                if case.get("column") and "error_type" in got:
                    problem += " A discriminator may return (B, 1): flatten both batches first."
                return Outcome.failed(problem)
            want = 0.5 * (np.mean((e - 1.0) ** 2) + np.mean((p + 1.0) ** 2))
            value = _value(got)
            if not np.isclose(value, want, rtol=1e-4, atol=1e-5):
                swapped = 0.5 * (np.mean((e + 1.0) ** 2) + np.mean((p - 1.0) ** 2))
                why = ""
                if np.isclose(value, swapped, rtol=1e-4):
                    why = " That is the loss with the targets swapped: expert scores go to +1, policy scores to -1."
                elif np.isclose(value, 2.0 * want, rtol=1e-4):
                    why = " That is twice the loss: it is half the sum of the two means."
                elif np.isclose(value, want * len(e), rtol=1e-4) or np.isclose(value, 2 * want * len(e), rtol=1e-4):
                    why = " That is a sum over the samples; take the means."
                return Outcome.failed(f"{label}: expected 1/2 (mean (d_E - 1)^2 + mean (d_pi + 1)^2) = {want:.5f}, "
                                      f"got {value:.5f}.{why}")
            for key, grad, side in (("expert_grad", (e - 1.0) / len(e), "expert"),
                                    ("policy_grad", (p + 1.0) / len(p), "policy")):
                problem = _grad_problem(got, key, grad, label, f"{side} scores")
                if problem:
                    return Outcome.failed(problem)
        return Outcome.passed(f"{len(cases)} batches match")

    return [probe], verify


def _lsgan_reward(d: np.ndarray) -> np.ndarray:
    return np.maximum(0.0, 1.0 - 0.25 * (d - 1.0) ** 2)


def _make_lsgan_reward(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        cases = []
        for _ in range(3):
            b = int(rng.integers(6, 50))
            if kind == "values":  # inside [-1, 3], where nothing is clipped
                scores = rng.uniform(-1.0, 3.0, b)
                scores[0] = 1.0
            else:  # mostly outside: clipped at 0 on both sides, with the edges -1 and 3 and d = 5 (1 - 4 = -3)
                scores = np.concatenate([rng.uniform(-8.0, -1.0, b // 2), rng.uniform(3.0, 10.0, b - b // 2)])
                scores[:3] = [-1.0, 3.0, 5.0]
                scores = rng.permutation(scores)
            cases.append({"scores": scores.tolist()})
        probe = Probe(f"{HELPERS}.reward_outputs(lsgan_reward, inputs['cases'], 'lsgan_reward')", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            for i, (case, got) in enumerate(zip(cases, results[0].value)):
                d = _f32(case["scores"])
                reward = as_array(got.get("reward"))
                why = (" A reward below 0: it is clipped at 0 (far from the expert target on either side pays nothing)."
                       if reward is not None and np.any(reward < -1e-6) else "")
                label = f"batch {i + 1}/{len(cases)} ({len(d)} scores in [{d.min():.2f}, {d.max():.2f}])"
                problem = reward_problem(got, _lsgan_reward(d), "lsgan_reward", label, why, no_grad=kind == "clip")
                if problem:
                    return Outcome.failed(problem)
            return Outcome.passed(f"{len(cases)} batches match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex4: the GAIL reward

GAIL_REWARDS = {  # kind -> (the reward of logit l, its formula)
    "survival": (lambda x: _softplus(x), "-log(1 - D) = softplus(l)"),
    "termination": (lambda x: -_softplus(-x), "log D = -softplus(-l)"),
    "airl": (lambda x: x, "log D - log(1 - D) = l"),
}


def _logits(rng: np.random.Generator) -> np.ndarray:
    b = int(rng.integers(8, 60))
    logits = rng.normal(0.0, 3.0, b)
    big = rng.random(b) < 0.4  # confident ones: softplus(l) is l, or e^l, where the log of a sigmoid is -inf
    logits[big] = rng.uniform(20, 150, int(big.sum())) * rng.choice([-1.0, 1.0], int(big.sum()))
    logits[:2] = [rng.uniform(100, 150), -rng.uniform(100, 150)]
    return rng.permutation(logits)


def _make_gail_reward(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        if kind == "airl":  # airl values, an unknown kind, and no gradient from any kind
            cases: list[dict[str, Any]] = [{"scores": _logits(rng).tolist(), "kind": k}
                                           for k in ("airl", "airl", "survival", "termination")]
            cases.append({"scores": _logits(rng).tolist(), "kind": str(rng.choice(["gail", "lsgan", "surviving"])),
                          "catch": True})
        else:
            cases = [{"scores": _logits(rng).tolist(), "kind": kind} for _ in range(2)]
            if kind == "survival":
                cases.append({"scores": _logits(rng).tolist()})  # the default kind
        probe = Probe(f"{HELPERS}.reward_outputs(gail_reward, inputs['cases'], 'gail_reward')", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            rows = results[0].value
            for i, (case, got) in enumerate(zip(cases, rows)):
                if case.get("catch"):
                    if got.get("error_type") != "ValueError":
                        what = f"raised {got['error_type']}" if "error_type" in got else "returned a reward"
                        return Outcome.failed(f"kind={case['kind']!r}: gail_reward {what}; a kind other than "
                                              "'survival', 'termination' or 'airl' must raise ValueError.")
                    continue
                k = case.get("kind", "survival")
                if kind == "airl" and k != "airl":  # here only its gradient: its values are the other checks'
                    if got.get("requires_grad"):
                        return Outcome.failed(f"kind={k!r}: the reward requires grad; a reward is data for the "
                                              "policy's update: compute it without recording gradients, whatever "
                                              "the kind.")
                    continue
                reward_of, formula = GAIL_REWARDS[k]
                logits = _f32(case["scores"])
                want = reward_of(logits)
                label = (f"batch {i + 1}/{len(cases)} ({len(logits)} logits in [{logits.min():.0f}, "
                         f"{logits.max():.0f}], " + (f"kind={k!r})" if "kind" in case else "no kind: the default, "
                                                      "'survival')"))
                got_r = as_array(got.get("reward"))
                why = f" The {k} reward is {formula}."
                if got_r is not None and got_r.shape == want.shape and np.all(np.isfinite(got_r)):
                    for other, (fn, other_formula) in GAIL_REWARDS.items():
                        if other != k and np.allclose(got_r, fn(logits), rtol=1e-4, atol=1e-4):
                            why = f" That is the {other} reward ({other_formula}); the {k} reward is {formula}."
                    if np.allclose(got_r, -want, rtol=1e-4, atol=1e-4) or np.allclose(got_r, _softplus(-logits),
                                                                                      rtol=1e-4, atol=1e-4):
                        why += " The reward must grow with the logit: D = P(expert)."
                problem = reward_problem(got, want, "gail_reward", label, why, no_grad=kind == "airl")
                if problem:
                    return Outcome.failed(problem)
            return Outcome.passed(f"{len(cases)} calls match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex5: the gradient penalty


def _linear_case(rng: np.random.Generator, target: float | None) -> dict[str, Any]:
    d, b = int(rng.integers(2, 8)), int(rng.integers(4, 32))
    w = rng.normal(0.0, 1.0, d)
    w *= rng.uniform(0.2, 3.0) / np.linalg.norm(w)
    case = {"net": "linear", "w": w.tolist(), "b": float(rng.normal()), "inputs": rng.normal(0, 1.5, (b, d)).tolist()}
    if target is not None:
        case["target_norm"] = target
    return case


def _mlp_case(rng: np.random.Generator, target: float | None) -> dict[str, Any]:
    d, h, b = int(rng.integers(2, 7)), int(rng.integers(3, 17)), int(rng.integers(4, 32))
    case = {"net": "mlp", "W1": (1.5 * rng.normal(0, 1 / math.sqrt(d), (h, d))).tolist(),
            "b1": rng.normal(0, 0.5, h).tolist(), "w2": (2.0 * rng.normal(0, 1 / math.sqrt(h), (1, h))).tolist(),
            "b2": float(rng.normal()), "inputs": rng.normal(0, 1.5, (b, d)).tolist()}
    if target is not None:
        case["target_norm"] = target
    return case


def _quadratic_case(rng: np.random.Generator, target: float | None) -> dict[str, Any]:
    d, b = int(rng.integers(2, 7)), int(rng.integers(4, 32))
    m = rng.normal(0, 1, (d, d))
    case: dict[str, Any] = {"net": "quadratic", "A": (0.5 * (m + m.T)).tolist(),
                            "inputs": rng.normal(0, 1.0, (b, d)).tolist()}
    if target is not None:
        case["target_norm"] = target
    return case


def _input_grads(case: dict[str, Any]) -> np.ndarray:
    """grad_x D(x) per row, in closed form."""
    x = _f32(case["inputs"])
    if case["net"] == "linear":
        return np.broadcast_to(_f32(case["w"]), x.shape)
    if case["net"] == "quadratic":
        a = _f32(case["A"])
        return x @ (0.5 * (a + a.T))  # rows: ((A + A^T) / 2) x
    w1, b1, w2 = _f32(case["W1"]), _f32(case["b1"]), _f32(case["w2"]).reshape(-1)
    h = np.tanh(x @ w1.T + b1)
    return (w2 * (1.0 - h**2)) @ w1  # rows: W1^T (w2 * (1 - h^2))


def _penalty(case: dict[str, Any], c: float | None = None) -> float:
    c = float(case.get("target_norm", 1.0)) if c is None else c
    return float(np.mean((np.linalg.norm(_input_grads(case), axis=1) - c) ** 2))


def _param_grads(case: dict[str, Any]) -> dict[str, np.ndarray]:
    """The gradient of the penalty with respect to the weights: for D = w.x + b, 2 (||w|| - c) w / ||w|| (and
    nothing for b); for D = x^T A x / 2, mean_i 2 (n_i - c) (u_i x_i^T + x_i u_i^T) / 2 with u_i the unit
    input gradient of row i and n_i its norm."""
    c = float(case.get("target_norm", 1.0))
    if case["net"] == "linear":
        w = _f32(case["w"])
        n = np.linalg.norm(w)
        return {"w": 2.0 * (n - c) * w / n, "b": np.zeros(1)}
    x, g = _f32(case["inputs"]), _input_grads(case)
    n = np.linalg.norm(g, axis=1, keepdims=True)
    u = g / n
    coef = 2.0 * (n - c) / len(x)  # (B, 1)
    grad_a = 0.5 * ((coef * u).T @ x + (coef * x).T @ u)
    return {"A": grad_a.reshape(-1)}


def _gp_label(i: int, n: int, case: dict[str, Any]) -> str:
    x = np.asarray(case["inputs"])
    net = {"linear": "D(x) = w.x + b", "mlp": "a Tanh net with one hidden layer", "quadratic": "D(x) = x^T A x / 2"}
    target = (f"target_norm={case['target_norm']:.3g}" if "target_norm" in case else "the default target norm")
    return f"batch {i + 1}/{n} ({net[case['net']]}, {x.shape[0]} rows of {x.shape[1]} features, {target})"


def _gp_why(case: dict[str, Any], value: float) -> str:
    """The likely mistake behind a wrong penalty value, '' when none fits."""
    g = _input_grads(case)
    c = float(case.get("target_norm", 1.0))
    norms = np.linalg.norm(g, axis=1)
    candidates = [
        (len(g) * _penalty(case), " That is the sum over the rows; the penalty is their mean."),
        (float(np.mean((norms**2 - c) ** 2)), " That penalizes the squared norm; the penalty is on the norm itself."),
        (float((np.linalg.norm(g) - c) ** 2), " That is the norm of the whole batch's gradient; one norm per row."),
        (float(np.mean((np.abs(g) - c) ** 2)), " That penalizes each coordinate; take one L2 norm per row."),
    ]
    if c != 1.0:
        candidates.append((_penalty(case, 1.0), " That is the value for target norm 1: use the target_norm given."))
    for alt, why in candidates:
        if np.isclose(value, alt, rtol=1e-4, atol=1e-5):
            return why
    return ""


def _make_gp(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        # only the first check varies the target norm (0, 1 and another): ignoring it costs that point alone
        if kind == "linear":
            cases = [_linear_case(rng, None), _linear_case(rng, 0.0), _linear_case(rng, float(rng.uniform(0.3, 2.0)))]
        elif kind == "per_row":
            cases = [_mlp_case(rng, None), _mlp_case(rng, 1.0), _mlp_case(rng, None), _quadratic_case(rng, 1.0)]
        else:
            cases = [_linear_case(rng, None), _linear_case(rng, 1.0), _quadratic_case(rng, None)]
        probe = Probe(f"{HELPERS}.penalty_outputs(gradient_penalty, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            for i, (case, got) in enumerate(zip(cases, results[0].value)):
                label = _gp_label(i, len(cases), case)
                if "error_type" in got:
                    return Outcome.failed(penalty_error(got, label))
                if int(np.prod(got["shape"])) != 1:
                    return Outcome.failed(f"{label}: expected one number (the mean over the rows), got shape "
                                          f"{tuple(got['shape'])}.")
                want, value = _penalty(case), _value(got)
                if not np.isfinite(value) or not np.isclose(value, want, rtol=1e-4, atol=1e-5):
                    return Outcome.failed(f"{label}: expected mean over rows of (||grad_x D(x)||_2 - c)^2 = "
                                          f"{want:.5f}, got {value:.5f}.{_gp_why(case, value)}")
                if kind != "gradient":
                    continue
                grads = got["param_grads"]
                if not got["requires_grad"] or grads is None or all(v is None for v in grads.values()):
                    return Outcome.failed(f"{label}: the value is right but the penalty carries no gradient to the "
                                          "discriminator's weights, so it cannot train them: the input gradient must "
                                          "itself be differentiable (kept in the autograd graph).")
                for name, want_grad in _param_grads(case).items():
                    got_grad = grads.get(name)
                    if got_grad is None and not np.any(want_grad):
                        continue  # b: the penalty does not depend on it
                    if got_grad is None or not np.allclose(got_grad, want_grad, rtol=1e-3, atol=1e-5):
                        return Outcome.failed(f"{label}: backpropagating the penalty gives {name} the gradient "
                                              f"{describe_value(got_grad) if got_grad is not None else 'none'}, "
                                              f"expected {describe_value(want_grad)}.")
            return Outcome.passed(f"{len(cases)} penalties match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex6: behaviour cloning


def _actor_case(rng: np.random.Generator, actor: str) -> dict[str, Any]:
    obs_dim, h, b = int(rng.integers(2, 7)), int(rng.integers(4, 17)), int(rng.integers(8, 64))
    out_dim = {"gaussian": int(rng.integers(1, 5)), "categorical": int(rng.integers(2, 7)),
               "deterministic": int(rng.integers(2, 5))}[actor]
    layers = [[rng.normal(0, 1 / math.sqrt(obs_dim), (h, obs_dim)).tolist(), rng.normal(0, 0.3, h).tolist()],
              [rng.normal(0, 1 / math.sqrt(h), (out_dim, h)).tolist(), rng.normal(0, 0.3, out_dim).tolist()]]
    case: dict[str, Any] = {"actor": actor, "layers": layers, "obs": rng.normal(0, 1, (b, obs_dim)).tolist(),
                            "activation": "ReLU" if actor == "deterministic" else "Tanh"}
    if actor == "gaussian":
        case["log_std"] = rng.uniform(-1.5, 0.5, out_dim).tolist()
        mu = _pre_activation(case)
        case["actions"] = (mu + 1.3 * np.exp(case["log_std"]) * rng.normal(0, 1, mu.shape)).tolist()
    elif actor == "categorical":
        case["actions"] = rng.integers(0, out_dim, b).tolist()
    else:
        limit = rng.uniform(0.5, 2.5, out_dim)
        case["act_limit"] = float(limit[0]) if rng.random() < 0.5 else limit.tolist()
        case["actions"] = (rng.uniform(-1, 1, (b, out_dim)) * np.broadcast_to(case["act_limit"], (out_dim,))).tolist()
    return case


def _pre_activation(case: dict[str, Any]) -> np.ndarray:
    """The last Linear layer's output: the Gaussian mean, the categorical logits, the deterministic pre-tanh."""
    h = _f32(case["obs"])
    act = np.tanh if case["activation"] == "Tanh" else (lambda z: np.maximum(z, 0.0))
    layers = case["layers"]
    for k, (w, b) in enumerate(layers):
        h = h @ _f32(w).T + _f32(b)
        if k < len(layers) - 1:
            h = act(h)
    return h


def _bc_reference(case: dict[str, Any]) -> tuple[float, dict[str, np.ndarray], dict[str, float]]:
    """The loss, the gradients of the last bias (and log_std), and the values of the usual mistakes."""
    pre, b = _pre_activation(case), len(case["obs"])
    if case["actor"] == "gaussian":
        a, log_std = _f32(case["actions"]), _f32(case["log_std"])
        sigma = np.exp(log_std)
        z = (a - pre) / sigma
        nll = 0.5 * (z**2).sum(1) + log_std.sum() + 0.5 * len(log_std) * math.log(2 * math.pi)
        grads = {"bias_grad": -(z / sigma).mean(0), "log_std_grad": (1.0 - z**2).mean(0)}
        mistakes = {"the squared error of the mean, not the log-likelihood": float(((pre - a) ** 2).sum(1).mean())}
        return float(nll.mean()), grads, mistakes
    if case["actor"] == "categorical":
        a = np.asarray(case["actions"], dtype=int)
        log_p = pre - pre.max(1, keepdims=True)
        log_p -= np.log(np.exp(log_p).sum(1, keepdims=True))
        onehot = np.eye(pre.shape[1])[a]
        return float(-log_p[np.arange(b), a].mean()), {"bias_grad": (np.exp(log_p) - onehot).mean(0)}, {}
    a = _f32(case["actions"])
    limit = np.broadcast_to(_f32(case["act_limit"]), (pre.shape[1],))
    t = np.tanh(pre)
    mu = limit * t
    sq = (mu - a) ** 2
    grads = {"bias_grad": (2.0 * (mu - a) * limit * (1.0 - t**2)).mean(0)}
    mistakes = {"the mean over every element; sum the squared error over the action dimensions": float(sq.mean()),
                "half the squared error; the loss is the squared error itself": float(0.5 * sq.sum(1).mean())}
    return float(sq.sum(1).mean()), grads, mistakes


def _make_bc(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        actors = ["gaussian", "gaussian", "categorical"] if kind == "stochastic" else ["deterministic"] * 3
        cases = [_actor_case(rng, a) for a in actors]
        probe = Probe(f"{HELPERS}.bc_outputs(bc_loss, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            names = {"gaussian": "GaussianActor", "categorical": "CategoricalActor",
                     "deterministic": "DeterministicActor"}
            for i, (case, got) in enumerate(zip(cases, results[0].value)):
                label = (f"batch {i + 1}/{len(cases)} ({names[case['actor']]}, {len(case['obs'])} observations of "
                         f"{len(case['obs'][0])} features)")
                problem = scalar_problem(got, "bc_loss", label)
                if problem:
                    return Outcome.failed(problem)
                want, grads, mistakes = _bc_reference(case)
                value = _value(got)
                if not np.isclose(value, want, rtol=1e-4, atol=1e-4):
                    mistakes = {**mistakes, "the sum over the batch; take the mean": want * len(case["obs"]),
                                "minus the loss: the sign is flipped": -want}
                    why = next((f" That is {what}." for what, alt in mistakes.items()
                                if np.isclose(value, alt, rtol=1e-4, atol=1e-4)), "")
                    formula = ("-mean log pi(a|s)" if case["actor"] != "deterministic" else
                               "mean over the batch of ||mu(s) - a||^2")
                    return Outcome.failed(f"{label}: expected {formula} = {want:.5f}, got {value:.5f}.{why}")
                for key, grad in grads.items():
                    what = "actor's last bias" if key == "bias_grad" else "log_std"
                    problem = _grad_problem(got, key, grad, label, what)
                    if problem:
                        return Outcome.failed(problem)
            return Outcome.passed(f"{len(cases)} batches match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex7: the training check

# -250, not 04/05's -200: the grader's 10 eval seeds are its own draw, and on one such draw the solution's three
# seeds (each stopped at -150 on the training evaluation's seeds) scored -200.0, -201.2 and -201.7, just under
# -200. A policy that swings up and holds scores -100 to -250 by the draw; hanging or spinning, below -1000.
THRESHOLD = -250.0
REFERENCE_CURVE = "curves/gail_Pendulum-v1.csv"

# The grader trains, in kernels of its own, GAIL with the student's six functions: the Pendulum preset (4 expert
# episodes from the grader's own data/, D on (s, a), survival reward, penalty weight 1), each seed stopped once
# an evaluation of the *true* return reaches -150. The margin over the bar: GAIL's return oscillates, and the
# solution's seeds stopped at their first -200 scored -230 to -310 on the grader's own eval seeds. The
# student's code never sees the env's reward: PPO trains on the discriminator's.
STOP_AT = -150.0
_make_training = preset_training("gail", "Pendulum-v1", THRESHOLD, REFERENCE_CURVE, "run_gail", stop_at=STOP_AT)


# ---------------------------------------------------------------- ex8: concepts

CONCEPTS = {  # question -> (answer, why)
    "q1": ("0.5", "when the two occupancy measures are equal, every (s, a) is as likely to come from either, so "
                  "the best discriminator says 1/2 everywhere."),
    "q2": ("stands", "at D = 1/2 each step pays -log(1/2) = log 2 > 0, so 1,000 steps collect 50 times what 20 "
                     "do: the survival bias pays for living, whatever the expert did."),
    "q3": ("termination", "log D <= 0: every step costs, so the shortest episode loses least."),
    "q4": ("scale-differences", "each batch would be brought to mean 0 and std 1 on its own, which erases "
                                "exactly the shifts and spreads that tell the two distributions apart."),
    "q5": ("compounding-error", "BC's small mistakes take it to states the demonstrations never cover, where it "
                                "has no data and errs more (covariate shift); GAIL trains on the states it "
                                "reaches."),
}


SUITE = Suite("06_gail", [
    *ppo_checks.your_ppo_checks("ex1_your_ppo"),
    Check("ex2_discriminator_loss", "bce_value", 1, _make_bce("value")),
    Check("ex2_discriminator_loss", "bce_large_logits", 1, _make_bce("large")),
    Check("ex2_discriminator_loss", "bce_gradient_and_shapes", 1, _make_bce("gradient")),
    Check("ex3_lsgan", "lsgan_loss", 1, _make_lsgan_loss),
    Check("ex3_lsgan", "lsgan_reward_values", 1, _make_lsgan_reward("values")),
    Check("ex3_lsgan", "lsgan_reward_clip_no_gradient", 1, _make_lsgan_reward("clip")),
    Check("ex4_gail_reward", "gail_reward_survival", 1, _make_gail_reward("survival")),
    Check("ex4_gail_reward", "gail_reward_termination", 1, _make_gail_reward("termination")),
    Check("ex4_gail_reward", "gail_reward_airl_unknown_kind_no_gradient", 1, _make_gail_reward("airl")),
    Check("ex5_gradient_penalty", "gp_linear_target_norms", 1, _make_gp("linear")),
    Check("ex5_gradient_penalty", "gp_per_row_norms", 1, _make_gp("per_row")),
    Check("ex5_gradient_penalty", "gp_parameter_gradient", 1, _make_gp("gradient")),
    Check("ex6_bc_loss", "bc_stochastic", 1, _make_bc("stochastic")),
    Check("ex6_bc_loss", "bc_deterministic", 1, _make_bc("deterministic")),
    Check("ex7_run_gail", "gail_pendulum", 5, _make_training, kind="training", timeout_s=300),
    *[Check("ex8_concepts", q, 1, answers_check("CONCEPTS", q, a, why)) for q, (a, why) in CONCEPTS.items()],
])
