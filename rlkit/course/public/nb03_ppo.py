"""Public self-checks for 03_ppo: small hand-derived cases a student can verify on paper.

The helpers ``surrogate_outputs``, ``value_loss_outputs`` and ``make_buffer`` run inside the student's
kernel (the self-checks and the grader's probes both call them): they build torch tensors or a real
``RolloutBuffer`` from plain arrays, call the student's function, and hand back plain numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Check, Outcome, Probe, ProbeResult, Suite, answers_form_check, as_array

HELPERS = "__import__('rlkit.course.public.nb03_ppo', fromlist=['make_buffer'])"

# ---------------------------------------------------------------- helpers that run in the student's kernel


def _tensor(x: Any, requires_grad: bool = False) -> Any:
    import torch

    return torch.tensor(np.asarray(x, dtype=np.float64), dtype=torch.float64, requires_grad=requires_grad)


def _is_tensor(x: Any) -> bool:
    import torch

    return isinstance(x, torch.Tensor)


def surrogate_outputs(fn: Callable[..., Any], cases: list[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """``fn(log_prob, old_log_prob, advantages, clip_coef)`` on float64 tensors, per case: the loss, approx_kl,
    clip_fraction and d loss / d log_prob (None when the loss carries no gradient) as plain numbers."""
    import torch

    out = []
    for case in cases:
        log_prob = _tensor(case["log_prob"], requires_grad=True)
        res = fn(log_prob, _tensor(case["old_log_prob"]), _tensor(case["advantages"]), float(case["clip_coef"]))
        if not isinstance(res, tuple | list) or len(res) != 3:
            raise TypeError("clipped_surrogate_loss must return the tuple (loss, approx_kl, clip_fraction)")
        loss, approx_kl, clip_fraction = res
        if not _is_tensor(loss) or loss.numel() != 1:
            raise TypeError(f"loss must be a torch tensor holding one number, got {type(loss).__name__}")
        grad = None
        if loss.requires_grad:
            (g,) = torch.autograd.grad(loss.reshape(()), log_prob, allow_unused=True)
            grad = None if g is None else g.detach().numpy()
        row = {"loss": float(loss.detach()), "grad": grad, "not_tensors": []}
        for name, value in (("approx_kl", approx_kl), ("clip_fraction", clip_fraction)):
            if _is_tensor(value) and value.numel() == 1:
                row[name] = float(value.detach())
            else:  # the trainer logs float(value.detach()): a plain number would stop it
                row[name] = float(np.asarray(value, dtype=float).reshape(-1)[0])
                row["not_tensors"].append(name)
        out.append(row)
    return out


def tensor_note(got: Mapping[str, Any]) -> str:
    """'' when approx_kl and clip_fraction came back as tensors, else what to change."""
    names = got.get("not_tensors") or []
    return (f"{' and '.join(names)} must be torch tensors holding one number (the trainer logs "
            f"float(x.detach())); return e.g. ((ratio - 1) - log_ratio).mean() itself, not .item()."
            if names else "")


def value_loss_outputs(fn: Callable[..., Any], cases: list[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """``fn(values, returns[, old_values, clip_coef])`` on float64 tensors, per case: the loss and d loss / d values.

    A case without ``old_values`` calls ``fn(values, returns)``; one with ``"old_values": None`` passes the
    four arguments the trainer passes when value clipping is off (``None, None``).
    """
    import torch

    out = []
    for case in cases:
        values = _tensor(case["values"], requires_grad=True)
        returns = _tensor(case["returns"])
        if "old_values" not in case:
            loss = fn(values, returns)
        elif case["old_values"] is None:
            loss = fn(values, returns, None, None)
        else:
            loss = fn(values, returns, _tensor(case["old_values"]), float(case["clip_coef"]))
        if not _is_tensor(loss) or loss.numel() != 1:
            raise TypeError(f"value_loss must return a torch tensor holding one number, got {type(loss).__name__}")
        grad = None
        if loss.requires_grad:
            (g,) = torch.autograd.grad(loss.reshape(()), values, allow_unused=True)
            grad = None if g is None else g.detach().numpy()
        out.append({"loss": float(loss.detach()), "grad": grad})
    return out


BUFFER_FIELDS = ("rewards", "values", "terminated", "truncated", "bootstrap_values")


def make_buffer(case: Mapping[str, Any]) -> Any:
    """A real ``rlkit.buffers.RolloutBuffer`` holding the case's (T, N) arrays and ``last_values`` (N,)."""
    from rlkit.buffers import RolloutBuffer

    rewards = np.asarray(case["rewards"], dtype=np.float32)
    T, N = rewards.shape
    buf = RolloutBuffer(T, N, obs_shape=(1,), act_shape=(1,))
    for name in BUFFER_FIELDS:
        getattr(buf, name)[:] = np.asarray(case[name], dtype=np.float32)
    buf.last_values[:] = np.asarray(case["last_values"], dtype=np.float32)
    buf.pos = T
    return buf


def gae_probe(function: str = "advantages_and_returns") -> str:
    """The probe expression: the student's function on one fresh buffer per case."""
    return (f"[{function}({HELPERS}.make_buffer(c), c['gamma'], c['lam']) for c in inputs['cases']]")


# ---------------------------------------------------------------- ex1: the clipped surrogate

# ratios r = [0.5, 1, 1.5, 0.5, 1.5], A = [1, 1, 1, -1, -1], eps = 0.2:
# min(r A, clip(r) A) = [0.5, 1, 1.2, -0.8, -1.5] -> loss = -0.4 / 5 = -0.08
# |r - 1| > 0.2 for all but r = 1 -> clip_fraction = 0.8
# (r - 1) - log r = [0.19315, 0, 0.09453, 0.19315, 0.09453] -> approx_kl = 0.115073
SURROGATE_CASE = {"log_prob": np.log([0.5, 1.0, 1.5, 0.5, 1.5]), "old_log_prob": np.zeros(5),
                  "advantages": np.array([1.0, 1.0, 1.0, -1.0, -1.0]), "clip_coef": 0.2}
SURROGATE_WANT = {"loss": -0.08, "clip_fraction": 0.8,
                  "approx_kl": (2 * (-0.5 + math.log(2)) + 2 * (0.5 - math.log(1.5))) / 5}
# d loss / d log_prob_i = -r_i A_i / n where the unclipped term is the min, 0 where the clipped one is:
# r=0.5, A=1: unclipped active (0.5 < 0.8) -> -0.1; r=1: -0.2; r=1.5, A=1: clipped -> 0;
# r=0.5, A=-1: clipped (-0.8 < -0.5) -> 0; r=1.5, A=-1: unclipped (-1.5 < -1.2) -> +0.3
SURROGATE_GRAD = [-0.1, -0.2, 0.0, 0.0, 0.3]


def _make_surrogate(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.surrogate_outputs(clipped_surrogate_loss, inputs['cases'])", {"cases": [SURROGATE_CASE]})

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value[0]
        if tensor_note(got):
            return Outcome.failed(tensor_note(got))
        for key, want in SURROGATE_WANT.items():
            if not math.isclose(got[key], want, rel_tol=1e-4, abs_tol=1e-6):
                return Outcome.failed(f"ratios [0.5, 1, 1.5, 0.5, 1.5], advantages [1, 1, 1, -1, -1], eps 0.2: "
                                      f"expected {key} = {want:.6f}, got {got[key]:.6f}.")
        if got["grad"] is None:
            return Outcome.failed("the loss has no gradient with respect to log_prob (was it detached?).")
        grad = as_array(got["grad"])
        if grad is None or grad.shape != (5,) or not np.allclose(grad, SURROGATE_GRAD, atol=1e-6):
            return Outcome.failed(f"d loss / d log_prob should be {SURROGATE_GRAD} (zero where the clipped term "
                                  f"is the min), got {None if grad is None else np.round(grad, 4).tolist()}.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex2: the value loss

# unclipped: V = [1, 2], R = [0, 0] -> 0.5 * (1 + 4) / 2 = 1.25
# clipped: V_old = [0, 0], V = [1, -0.1], R = [2, 0], eps = 0.2 -> V_clip = [0.2, -0.1];
# max((V - R)^2, (V_clip - R)^2) = [max(1, 3.24), 0.01] -> 0.5 * 3.25 / 2 = 0.8125
VALUE_CASES = [({"values": np.array([1.0, 2.0]), "returns": np.zeros(2)}, 1.25),
               ({"values": np.array([1.0, 2.0]), "returns": np.zeros(2), "old_values": None}, 1.25),
               ({"values": np.array([1.0, -0.1]), "returns": np.array([2.0, 0.0]), "old_values": np.zeros(2),
                 "clip_coef": 0.2}, 0.8125)]


def _make_value_loss(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.value_loss_outputs(value_loss, inputs['cases'])", {"cases": [c for c, _ in VALUE_CASES]})
    labels = ["value_loss([1, 2], [0, 0])", "value_loss([1, 2], [0, 0], None, None)",
              "value_loss([1, -0.1], [2, 0], old_values=[0, 0], clip_coef=0.2)"]

    def verify(results: list[ProbeResult]) -> Outcome:
        for label, got, (_, want) in zip(labels, results[0].value, VALUE_CASES):
            if not math.isclose(got["loss"], want, rel_tol=1e-5, abs_tol=1e-7):
                return Outcome.failed(f"{label}: expected {want}, got {got['loss']:.6f}.")
            if got["grad"] is None:
                return Outcome.failed(f"{label}: the loss must keep its gradient with respect to values.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex3: the truncation bug

# one env, three steps, rewards 1, V = 0, gamma = 0.5, lambda = 1, last_values = 0.
# truncated at t=1 with V(final_obs) = 10: R_2 = 1, R_1 = 1 + 0.5 * 10 = 6, R_0 = 1 + 0.5 * R_1 = 4.
# terminated at t=1 instead: R_1 = 1 (no future), R_0 = 1.5.
def _col(xs: list[float]) -> np.ndarray:
    return np.array(xs, dtype=float)[:, None]  # (T,) -> (T, 1): one env


def _case(terminated: list[float], truncated: list[float], bootstrap: list[float]) -> dict[str, Any]:
    col = _col
    return {"rewards": col([1, 1, 1]), "values": col([0, 0, 0]), "terminated": col(terminated),
            "truncated": col(truncated), "bootstrap_values": col(bootstrap), "last_values": np.zeros(1),
            "gamma": 0.5, "lam": 1.0}


GAE_CASES = [(_case([0, 0, 0], [0, 1, 0], [0, 10, 0]), [4.0, 6.0, 1.0], "truncated at t=1, V(final_obs)=10"),
             (_case([0, 1, 0], [0, 0, 0], [0, 0, 0]), [1.5, 1.0, 1.0], "terminated at t=1")]


def _make_gae(rng: np.random.Generator, budget: Budget):
    probe = Probe(gae_probe(), {"cases": [c for c, _, _ in GAE_CASES]})

    def verify(results: list[ProbeResult]) -> Outcome:
        for got, (case, want, label) in zip(results[0].value, GAE_CASES):
            if not isinstance(got, list) or len(got) != 2:
                return Outcome.failed("advantages_and_returns must return the pair (advantages, returns).")
            adv, ret = as_array(got[0]), as_array(got[1])
            if ret is None or ret.shape != (3, 1) or adv is None or adv.shape != (3, 1):
                return Outcome.failed("advantages and returns must have the buffer's shape (T, N).")
            if not np.allclose(ret[:, 0], want, atol=1e-5):
                return Outcome.failed(f"rewards [1, 1, 1], V = 0, gamma 0.5, lambda 1, {label}: expected returns "
                                      f"{want}, got {np.round(ret[:, 0], 4).tolist()}.")
            if not np.allclose(adv, ret - case["values"], atol=1e-5):
                return Outcome.failed("advantages must equal returns - values.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex4: PPO with your functions

TRAIN_ENV = "InvertedPendulum-v5"
TRAIN_PROBE = ("run_ppo('InvertedPendulum-v5', __import__('rlkit.onpolicy.presets', fromlist=['preset']).preset("
               "'ppo', 'InvertedPendulum-v5', total_steps=inputs['steps'], seed=inputs['seed']), progress=False)"
               ".export()")


def _make_training(rng: np.random.Generator, budget: Budget):
    steps = min(int(budget.train_steps), 60_000)

    def verify(results: list[ProbeResult]) -> Outcome:
        value = results[0].value
        if not isinstance(value, dict) or not {"spec", "state_dict", "history"} <= set(value):
            return Outcome.failed("run_ppo must return train_ppo's result (its .export() has spec, state_dict, "
                                  "history).")
        history = value["history"]
        returns = as_array(history.get("eval_return"))
        if returns is None or returns.size == 0:
            return Outcome.failed("the run has no evaluations in its history.")
        if steps >= 40_000 and returns.max() < 950:
            return Outcome.failed(f"after {steps:,} steps the best eval return is {returns.max():.0f}; PPO reaches "
                                  "1000 on InvertedPendulum-v5 in 20k-30k steps. Check the dashboard's diagnostics.")
        return Outcome.passed()

    return [Probe(TRAIN_PROBE, {"steps": steps, "seed": 0})], verify


# ---------------------------------------------------------------- ex5: reading the diagnostics

DIAGNOSES = ("step-too-large", "exploration-collapsed", "critic-not-learning", "healthy")
QUESTIONS = ("q1", "q2", "q3", "q4")


_make_answered = answers_form_check("DIAGNOSES", {q: DIAGNOSES for q in QUESTIONS}, "healthy")


def your_ppo_checks(exercise: str) -> list[Check]:
    """This notebook's public checks of the three PPO pieces, one point each, for a later notebook's "your PPO
    from notebook 03" exercise."""
    return [
        Check(exercise, "clipped_surrogate_loss", 1, _make_surrogate,
              hint="paste your clipped_surrogate_loss from notebook 03 (its exercise 1)."),
        Check(exercise, "value_loss", 1, _make_value_loss,
              hint="paste your value_loss from notebook 03 (its exercise 2)."),
        Check(exercise, "advantages_and_returns", 1, _make_gae,
              hint="paste your fixed advantages_and_returns from notebook 03 (its exercise 3)."),
    ]


SUITE = Suite("03_ppo", [
    Check("ex1_clipped_surrogate", "clipped_surrogate_loss", 5, _make_surrogate,
          hint="the ratio of new to old probability comes from the log-probs (the old ones and the advantages are "
               "data: no gradient); the loss is minus the mean of the pessimistic minimum of the plain and the "
               "clipped surrogate; both diagnostics are computed without gradient (KL by the k3 estimator, the "
               "share of ratios outside 1 +- eps)."),
    Check("ex2_value_loss", "value_loss", 2, _make_value_loss,
          hint="half the mean squared error against returns that are data (no gradient); the clipped version "
               "keeps the new value within eps of the old one and takes the larger (pessimistic) of the two "
               "errors, not the smaller."),
    Check("ex3_truncation_bug", "advantages_and_returns", 4, _make_gae,
          hint="a time limit is not a termination: on truncated steps delta uses gamma * bootstrap_values[t] "
               "(V(final_obs)); only terminated zeroes the bootstrap, both end the GAE recursion."),
    Check("ex4_run_ppo", "run_ppo", 5, _make_training, kind="training",
          hint="run_ppo is train_ppo with your three functions handed to it by keyword, and every keyword "
               "argument of run_ppo passed on: a piece left out, or a dropped dashboard/logger, is the usual "
               "mistake; if the return stays low, the dashboard's diagnostics say which piece misbehaves."),
    Check("ex5_diagnoses", "answered", 4, _make_answered,
          hint="each answer is one of the four diagnoses listed above the cell, as a string."),
])
