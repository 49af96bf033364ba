"""Public self-checks for 05_d4pg: small hand-derived cases a student can verify on paper.

The helpers ``projection_outputs``, ``critic_loss_outputs``, ``n_step_outputs`` and ``weights_outputs`` run
inside the student's kernel (the self-checks and the grader's probes both call them): they build torch tensors
from plain arrays, call the student's function the way the trainer does, and hand back plain numbers plus
what the call did (its shape, gradient or not).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Check, Outcome, Probe, ProbeResult, Suite, answers_form_check, as_array
from rlkit.course.public import nb04_ddpg
from rlkit.course.public.preset_training import preset_training_check

HELPERS = "__import__('rlkit.course.public.nb05_d4pg', fromlist=['projection_outputs'])"

# ---------------------------------------------------------------- helpers that run in the student's kernel


def _tensor(x: Any, dtype: str = "float32", requires_grad: bool = False) -> Any:
    import torch

    return torch.tensor(np.asarray(x, dtype=np.float64), dtype=getattr(torch, dtype), requires_grad=requires_grad)


def _returned(value: Any, name: str) -> Any:
    import torch

    if not isinstance(value, torch.Tensor):
        raise TypeError(f"{name} must return a torch tensor, got {type(value).__name__}")
    return value


def projection_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]]) -> list[dict]:
    """``fn(next_probs, reward, terminated, discount, support)`` per case, on float32 tensors as the trainer
    passes them (``next_probs`` with gradient, as a softmax of a net's output would carry outside
    ``no_grad``; ``terminated`` 0/1 floats, or bools where the case says ``"bool"``; ``discount`` a float, or
    a per-sample tensor where the case gives a list). Returns the projection, its shape and whether it
    requires grad."""
    out = []
    for case in cases:
        probs = _tensor(case["next_probs"], requires_grad=True)
        terminated = _tensor(case["terminated"])
        if case.get("bool"):
            terminated = terminated.bool()
        discount = case["discount"]
        discount = float(discount) if np.ndim(discount) == 0 else _tensor(discount)
        m = _returned(fn(probs, _tensor(case["reward"]), terminated, discount, _tensor(case["support"])),
                      "projected_distribution")
        out.append({"m": m.detach().double().numpy(), "shape": list(m.shape), "requires_grad": bool(m.requires_grad)})
    return out


def critic_loss_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]]) -> list[dict]:
    """``fn(logits, target_probs)`` per case: ``logits`` with gradient, ``target_probs`` with gradient too (a
    target that is not detached inside would pass gradient back to it). Returns the per-sample losses, their
    shape, the gradient of their sum with respect to the logits and whether any reached the target."""
    out = []
    for case in cases:
        logits = _tensor(case["logits"], requires_grad=True)
        target = _tensor(case["target_probs"], requires_grad=True)
        loss = _returned(fn(logits, target), "categorical_critic_loss")
        row: dict[str, Any] = {"loss": loss.detach().double().numpy(), "shape": list(loss.shape),
                               "logits_grad": None, "target_grad": False}
        if loss.requires_grad:
            loss.sum().backward()
            row["logits_grad"] = None if logits.grad is None else logits.grad.double().numpy()
            row["target_grad"] = target.grad is not None and bool(target.grad.abs().sum() > 0)
        out.append(row)
    return out


def n_step_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]]) -> list[dict]:
    """``fn(rewards, terminated, truncated, gamma)`` per case, as the ``NStepAdder`` calls it: float32
    ``(M, n)`` rewards, bool ``(M, n)`` flags, a float gamma. Returns ``R``, ``discount`` and ``done``."""
    out = []
    for case in cases:
        got = fn(_tensor(case["rewards"]), _tensor(case["terminated"]).bool(), _tensor(case["truncated"]).bool(),
                 float(case["gamma"]))
        if not isinstance(got, tuple | list) or len(got) != 3:
            raise TypeError(f"n_step_return must return a tuple (R, discount, done), got {type(got).__name__}")
        R, discount, done = (_returned(v, "n_step_return") for v in got)
        out.append({"R": R.detach().double().numpy(), "discount": discount.detach().double().numpy(),
                    "done": done.detach().double().numpy(), "shapes": [list(v.shape) for v in (R, discount, done)]})
    return out


def weights_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]]) -> list[dict]:
    """``fn(probabilities, size, beta)`` per case, as the prioritized buffer calls it: a float64 ``(B,)``
    tensor of P(i), an int, a float. Returns the weights and their shape."""
    out = []
    for case in cases:
        w = _returned(fn(_tensor(case["probabilities"], "float64"), int(case["size"]), float(case["beta"])),
                      "importance_weights")
        out.append({"w": w.detach().double().numpy(), "shape": list(w.shape)})
    return out


# ---------------------------------------------------------------- ex2: the projection

# support [0, 1, 2, 3, 4] (dz = 1), p' = [0, 0.5, 0.5, 0, 0] on atoms 1 and 2.
# row 1: R = 0.5, gamma 1: atoms move to 1.5 and 2.5 -> 0.25 each on 1, 2 and 2, 3: m = [0, .25, .5, .25, 0]
# row 2: R = 1, gamma 1 (lands exactly on atoms 2 and 3, l == u): m = [0, 0, .5, .5, 0]
# row 3: R = 3, gamma 1: 4 and 5 -> 5 clipped to 4: m = [0, 0, 0, 0, 1]
# row 4: terminated, R = 2.25: all mass at 2.25 -> 0.75 on 2, 0.25 on 3
PROJECTION_CASE = {"next_probs": [[0.0, 0.5, 0.5, 0.0, 0.0]] * 4, "reward": [0.5, 1.0, 3.0, 2.25],
                   "terminated": [0.0, 0.0, 0.0, 1.0], "discount": 1.0, "support": [0.0, 1.0, 2.0, 3.0, 4.0]}
PROJECTION_WANT = [[0.0, 0.25, 0.5, 0.25, 0.0], [0.0, 0.0, 0.5, 0.5, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0],
                   [0.0, 0.0, 0.75, 0.25, 0.0]]
ROWS = ("R = 0.5 (between atoms)", "R = 1 (exactly on atoms, l == u)", "R = 3 (beyond v_max)",
        "terminated, R = 2.25")


def _make_projection(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.projection_outputs(projected_distribution, inputs['cases'])",
                  {"cases": [PROJECTION_CASE]})

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value[0]
        m = as_array(got["m"])
        if m is None or tuple(got["shape"]) != (4, 5):
            return Outcome.failed("projected_distribution must return shape (B, K) = (4, 5), got "
                                  f"{tuple(got['shape'])}.")
        for i, label in enumerate(ROWS):
            if not np.allclose(m[i], PROJECTION_WANT[i], atol=1e-5):
                why = (" The row sums to less than 1: the mass of atoms that land exactly on the grid (l == u) was "
                       "lost." if m[i].sum() < 0.999 else "")
                return Outcome.failed(f"support [0, 1, 2, 3, 4], p' = 0.5 on atoms 1 and 2, gamma 1, {label}: expected "
                                      f"{PROJECTION_WANT[i]}, got {np.round(m[i], 4).tolist()}.{why}")
        if got["requires_grad"]:
            return Outcome.failed("the values are right but the projection carries gradient; it is the critic's "
                                  "target: detach it.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex3: the critic loss

# logits [0, 0] (p = [1/2, 1/2]) against m = [1, 0]: L = -log(1/2) = log 2, gradient p - m = [-1/2, 1/2];
# logits [log 3, 0] (p = [3/4, 1/4]) against m = [1/2, 1/2]: L = -(log 3/4 + log 1/4) / 2
LOSS_CASE = {"logits": [[0.0, 0.0], [math.log(3.0), 0.0]], "target_probs": [[1.0, 0.0], [0.5, 0.5]]}
LOSS_WANT = [math.log(2.0), -0.5 * (math.log(0.75) + math.log(0.25))]
LOSS_GRAD = [[-0.5, 0.5], [0.25, -0.25]]


def _make_critic_loss(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.critic_loss_outputs(categorical_critic_loss, inputs['cases'])", {"cases": [LOSS_CASE]})

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value[0]
        loss = as_array(got["loss"])
        if loss is None or tuple(got["shape"]) != (2,):
            return Outcome.failed(f"categorical_critic_loss must return one loss per sample, shape (2,), got "
                                  f"{tuple(got['shape'])} (sum over the atoms, not the mean over the batch).")
        if not np.allclose(loss, LOSS_WANT, atol=1e-5):
            return Outcome.failed(f"logits [[0, 0], [log 3, 0]] against m = [[1, 0], [0.5, 0.5]]: expected "
                                  f"{np.round(LOSS_WANT, 4).tolist()}, got {np.round(loss, 4).tolist()}.")
        grad = as_array(got["logits_grad"])
        if grad is None or not np.allclose(grad, LOSS_GRAD, atol=1e-5):
            return Outcome.failed("the gradient with respect to the logits should be softmax(logits) - m.")
        if got["target_grad"]:
            return Outcome.failed("gradient flowed into the target distribution; detach it.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex4: n-step returns

# n = 3, gamma 0.5, rewards [1, 2, 4] in every row:
# row 1: no end: R = 1 + 1 + 1 = 3, discount 0.125, done False
# row 2: terminated at step 1: R = 1 + 1 = 2, discount 0.25, done True (the 4 belongs to the next episode)
# row 3: truncated at step 0: R = 1, discount 0.5, done False (a time limit bootstraps)
N_STEP_CASE = {"rewards": [[1.0, 2.0, 4.0]] * 3, "terminated": [[0, 0, 0], [0, 1, 0], [0, 0, 0]],
               "truncated": [[0, 0, 0], [0, 0, 0], [1, 0, 0]], "gamma": 0.5}
N_STEP_WANT = {"R": [3.0, 2.0, 1.0], "discount": [0.125, 0.25, 0.5], "done": [0.0, 1.0, 0.0]}


def _make_n_step(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.n_step_outputs(n_step_return, inputs['cases'])", {"cases": [N_STEP_CASE]})

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value[0]
        if any(tuple(s) != (3,) for s in got["shapes"]):
            return Outcome.failed(f"R, discount and done must each have shape (M,) = (3,), got {got['shapes']}.")
        label = "rewards [1, 2, 4], gamma 0.5; rows: no end / terminated at step 1 / truncated at step 0"
        for key, want in N_STEP_WANT.items():
            value = as_array(got[key])
            if value is None or not np.allclose(value, want, atol=1e-5):
                return Outcome.failed(f"{label}: expected {key} = {want}, got "
                                      f"{None if value is None else np.round(value, 4).tolist()}.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex5: importance weights

# P = [0.5, 0.25, 0.125, 0.125], N = 8, beta 1: (N P)^-1 = [1/4, 1/2, 1, 1], max 1 -> unchanged;
# beta 0: all 1
WEIGHTS_CASES = [{"probabilities": [0.5, 0.25, 0.125, 0.125], "size": 8, "beta": 1.0},
                 {"probabilities": [0.5, 0.25, 0.125, 0.125], "size": 8, "beta": 0.0}]
WEIGHTS_WANT = [[0.25, 0.5, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]]


def _make_weights(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.weights_outputs(importance_weights, inputs['cases'])", {"cases": WEIGHTS_CASES})

    def verify(results: list[ProbeResult]) -> Outcome:
        for case, got, want in zip(WEIGHTS_CASES, results[0].value, WEIGHTS_WANT):
            w = as_array(got["w"])
            if w is None or not np.allclose(w, want, atol=1e-6):
                return Outcome.failed(f"P = {case['probabilities']}, N = 8, beta = {case['beta']}: expected "
                                      f"{want}, got {None if w is None else np.round(w, 4).tolist()}.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex6: D4PG with your functions

_make_training = preset_training_check(
    "run_d4pg", "d4pg", "Pendulum-v1", stop_at=-200.0, judged_from=10_000, floor=-400.0,
    advice="D4PG reaches -200 on Pendulum-v1 within 5k steps. Check the logged critic loss and q_mean, then the "
           "exercises' self-checks.")


# ---------------------------------------------------------------- ex7: concepts

CHOICES = {
    "q1": ("all", "half", "none"),
    "q2": ("two-hot-at-reward", "shifted-copy", "uniform"),
    "q3": ("current", "behaviour", "optimal"),
    "q4": ("faster", "unbiased", "exploration"),
    "q5": ("1", "2", "8"),
}
_make_answered = answers_form_check("CONCEPTS", CHOICES, "all")


SUITE = Suite("05_d4pg", [
    *nb04_ddpg.your_ddpg_checks("ex1_your_ddpg"),
    Check("ex2_projection", "projected_distribution", 5, _make_projection,
          hint="move each atom to R + discount * (1 - terminated) * z_j, clip it to [v_min, v_max], and split its "
               "probability between the two grid atoms around it in proportion to closeness; an atom that lands "
               "exactly on the grid (floor == ceil) must keep all of its mass; the rows sum to 1; no gradient."),
    Check("ex3_critic_loss", "categorical_critic_loss", 2, _make_critic_loss,
          hint="minus the sum over atoms of the target probability times the log-softmax of the logits, one "
               "value per sample; the target is data (detached)."),
    Check("ex4_n_step", "n_step_return", 3, _make_n_step,
          hint="a window stops at its first end, terminated or truncated (m = 1 + its index, else n); sum "
               "gamma^k r_k over the first m steps only, the discount is gamma^m, and done is whether that end "
               "was a termination."),
    Check("ex5_per", "importance_weights", 2, _make_weights,
          hint="(N * P(i)) to the power -beta, then divided by the largest of the batch."),
    Check("ex6_run_d4pg", "run_d4pg", 5, _make_training, kind="training",
          hint="run_d4pg is train_d4pg with your seven functions handed to it by keyword, and every keyword "
               "argument of run_d4pg passed on: a piece left out, or a dropped dashboard/logger, is the usual "
               "mistake; if the return stays low, look at the logged critic loss and q_mean."),
    Check("ex7_concepts", "answered", 5, _make_answered,
          hint="each answer is one of the choices listed with its question, as a string."),
])
