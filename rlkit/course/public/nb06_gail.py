"""Public self-checks for 06_gail: small hand-derived cases a student can verify on paper.

The helpers ``loss_outputs``, ``reward_outputs``, ``penalty_outputs`` and ``bc_outputs`` run inside the
student's kernel (the self-checks and the grader's probes both call them): they build torch tensors and small
networks from plain numbers, call the student's function the way the trainer does (discriminator outputs as
float32 tensors that carry gradient, interpolates that do not, rlkit actors), and hand back plain numbers plus
what the call did (its shape, gradient or not, the gradients it gave).

The label convention of the notebook: D = P(expert), so expert samples have label 1 and policy samples 0; the
discriminator returns the logit l = log D - log(1 - D), one per sample; an LSGAN discriminator returns a score
with targets +1 (expert) and -1 (policy).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Check, Outcome, Probe, ProbeResult, Suite, answers_form_check, as_array
from rlkit.course.public import nb03_ppo
from rlkit.course.public.preset_training import preset_training_check

HELPERS = "__import__('rlkit.course.public.nb06_gail', fromlist=['loss_outputs'])"

# ---------------------------------------------------------------- helpers that run in the student's kernel


def _tensor(x: Any, requires_grad: bool = False, column: bool = False) -> Any:
    import torch

    arr = np.asarray(x, dtype=np.float64)
    if column:
        arr = arr.reshape(-1, 1)
    return torch.tensor(arr, dtype=torch.float32, requires_grad=requires_grad)


def _numpy(t: Any) -> np.ndarray:
    return t.detach().cpu().double().numpy()


def _grad(t: Any) -> np.ndarray | None:
    return None if t.grad is None else _numpy(t.grad)


def _returned(value: Any, name: str) -> Any:
    import torch

    if not isinstance(value, torch.Tensor):
        raise TypeError(f"{name} must return a torch tensor, got {type(value).__name__}")
    return value


def _attempt(fn: Callable[..., Any], args: Sequence[Any], kwargs: Mapping[str, Any], catch: bool) -> tuple[Any, dict]:
    """``fn(*args, **kwargs)`` and ``{}``; with ``catch``, an exception comes back as ``{"error_type", "error"}``
    instead (a stub's NotImplementedError, or a timeout, always propagates)."""
    if not catch:
        return fn(*args, **kwargs), {}
    try:
        return fn(*args, **kwargs), {}
    except (NotImplementedError, TimeoutError):
        raise
    except Exception as exc:
        return None, {"error_type": type(exc).__name__, "error": str(exc)[:300]}


def error_text(row: Mapping[str, Any]) -> str:
    """``"ValueError: ..."`` from a row that holds a caught exception."""
    return f"{row['error_type']}: {row['error']}" if row.get("error") else row.get("error_type", "")


def loss_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]], name: str = "the loss",
                 sides: tuple[str, str] = ("expert", "policy")) -> list[dict]:
    """``fn(expert, policy)`` per case, on float32 tensors with gradient, as the discriminator's outputs reach
    the loss: shape ``(B,)``, or ``(B, 1)`` where the case says ``"column"``. Returns the loss, its shape,
    whether it requires grad and the gradients it gives the two inputs (None without gradient); where the
    case says ``"catch"``, an exception is returned (``error_type``, ``error``) instead of raised. ``sides``:
    the cases' keys of the two batches (07's AMP loss takes ``("reference", "policy")``), also the gradients'
    (``"<side>_grad"``)."""
    first, second = sides
    out = []
    for case in cases:
        column = bool(case.get("column"))
        a = _tensor(case[first], requires_grad=True, column=column)
        b = _tensor(case[second], requires_grad=True, column=column)
        value, error = _attempt(fn, (a, b), {}, bool(case.get("catch")))
        if error:
            out.append(error)
            continue
        loss = _returned(value, name)
        row: dict[str, Any] = {"value": _numpy(loss), "shape": list(loss.shape),
                               "requires_grad": bool(loss.requires_grad), f"{first}_grad": None, f"{second}_grad": None}
        if loss.requires_grad and loss.numel() == 1:
            loss.reshape(()).backward()
            row[f"{first}_grad"], row[f"{second}_grad"] = _grad(a), _grad(b)
        out.append(row)
    return out


def reward_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]], name: str = "the reward") -> list[dict]:
    """``fn(scores)``, or ``fn(scores, kind)`` where the case gives a ``kind`` (positional, as the trainer
    calls ``gail_reward``), per case, on float32 ``(B,)`` tensors that carry gradient (as a discriminator's
    outputs outside ``no_grad`` would). Returns the reward, its shape and whether it requires grad; where the
    case says ``"catch"``, an exception is returned (``error_type``, ``error``) instead of raised."""
    import torch

    out = []
    for case in cases:
        scores = _tensor(case["scores"], requires_grad=True)
        args = (scores, case["kind"]) if "kind" in case else (scores,)
        value, error = _attempt(fn, args, {}, bool(case.get("catch")))
        if error:
            out.append(error)
            continue
        if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":  # the trainer accepts numpy too
            value = torch.from_numpy(value)
        reward = _returned(value, name)
        out.append({"reward": _numpy(reward), "shape": list(reward.shape),
                    "requires_grad": bool(reward.requires_grad)})
    return out


def _quadratic(a: Any) -> Any:
    """The module D(x) = 1/2 x^T A x per row, ``(B, d) -> (B,)``, with A a parameter; grad_x D = (A + A^T) x / 2."""
    import torch
    from torch import nn

    class Quadratic(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.A = nn.Parameter(_tensor(a))

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return 0.5 * ((x @ self.A) * x).sum(-1)

    return Quadratic()


def make_discriminator(case: Mapping[str, Any]) -> tuple[Any, dict[str, Any]]:
    """The discriminator a case describes and its parameters by name: ``"linear"`` an
    ``rlkit.imitation.Discriminator`` without hidden layers (D(x) = w.x + b), ``"mlp"`` one with one Tanh
    hidden layer (``W1``, ``b1``, ``w2``, ``b2``), ``"quadratic"`` D(x) = 1/2 x^T A x; float32, weights from
    the case."""
    import torch

    from rlkit.imitation import Discriminator

    kind = case["net"]
    if kind == "quadratic":
        disc = _quadratic(case["A"])
        return disc, {"A": disc.A}
    with torch.random.fork_rng(devices=[]):  # the init is overwritten: leave the kernel's torch RNG alone
        if kind == "linear":
            disc = Discriminator(len(case["w"]), hidden=())
        else:
            disc = Discriminator(len(case["W1"][0]), hidden=(len(case["b1"]),), activation="Tanh")
    layers = [m for m in disc.net if isinstance(m, torch.nn.Linear)]
    values = ([(case["w"], [case["b"]])] if kind == "linear" else
              [(case["W1"], case["b1"]), (case["w2"], [case["b2"]])])
    with torch.no_grad():
        for layer, (weight, bias) in zip(layers, values):
            layer.weight.copy_(_tensor(weight).reshape(layer.weight.shape))
            layer.bias.copy_(_tensor(bias).reshape(layer.bias.shape))
    if kind == "linear":
        return disc, {"w": layers[0].weight, "b": layers[0].bias}
    return disc, {"W1": layers[0].weight, "b1": layers[0].bias, "w2": layers[1].weight, "b2": layers[1].bias}


def penalty_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]], keyword: str = "target_norm",
                    name: str = "gradient_penalty") -> list[dict]:
    """``fn(discriminator, inputs)``, or ``fn(discriminator, inputs, target_norm=c)`` where the case gives a
    ``target_norm`` (as the trainer calls ``gradient_penalty``; ``keyword`` names another, 07's ``w_gp``), per
    case: the discriminator of :func:`make_discriminator`, float32 inputs that do not require grad (as
    interpolates and reference samples come). Returns the penalty, its shape, whether it requires grad and,
    after its backward, the gradient of each of the discriminator's parameters (flattened; None where none
    arrived). An exception is returned (``error_type``, ``error``) instead of raised."""
    out = []
    for case in cases:
        disc, params = make_discriminator(case)
        inputs = _tensor(case["inputs"])
        kwargs = {keyword: float(case[keyword])} if keyword in case else {}
        value, error = _attempt(fn, (disc, inputs), kwargs, True)
        if error:
            out.append(error)
            continue
        penalty = _returned(value, name)
        row: dict[str, Any] = {"value": _numpy(penalty), "shape": list(penalty.shape),
                               "requires_grad": bool(penalty.requires_grad), "param_grads": None}
        if penalty.requires_grad and penalty.numel() == 1:
            disc.zero_grad(set_to_none=True)
            penalty.reshape(()).backward()
            row["param_grads"] = {k: None if p.grad is None else _numpy(p.grad).reshape(-1) for k, p in params.items()}
        out.append(row)
    return out


def make_actor(case: Mapping[str, Any]) -> Any:
    """The rlkit actor a case describes, float32: ``"gaussian"`` (``GaussianActor``, its ``log_std`` from the
    case), ``"categorical"`` (``CategoricalActor``) or ``"deterministic"`` (``DeterministicActor``, its
    ``act_limit`` from the case), the hidden sizes those of ``layers`` (``[[W, b], ...]``, input to output),
    every Linear's weights from the case."""
    import torch

    from rlkit.nets import CategoricalActor, DeterministicActor, GaussianActor

    layers = case["layers"]
    obs_dim, out_dim = len(layers[0][0][0]), len(layers[-1][1])
    hidden = [len(b) for _, b in layers[:-1]]
    activation = case.get("activation", "Tanh")
    with torch.random.fork_rng(devices=[]):  # the init is overwritten: leave the kernel's torch RNG alone
        if case["actor"] == "gaussian":
            actor = GaussianActor(obs_dim, out_dim, hidden, activation=activation)
        elif case["actor"] == "categorical":
            actor = CategoricalActor(obs_dim, out_dim, hidden, activation)
        else:
            actor = DeterministicActor(obs_dim, out_dim, hidden, act_limit=case["act_limit"], activation=activation)
    linears = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for layer, (weight, bias) in zip(linears, layers):
            layer.weight.copy_(_tensor(weight))
            layer.bias.copy_(_tensor(bias))
        if case["actor"] == "gaussian":
            actor.log_std.copy_(_tensor(case["log_std"]))
    return actor


def bc_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]]) -> list[dict]:
    """``fn(actor, obs, actions)`` per case, as behaviour cloning calls ``bc_loss``: the actor of
    :func:`make_actor`, float32 observations, float32 ``(B, act_dim)`` actions (int64 ``(B,)`` for a
    categorical actor). Returns the loss, its shape, whether it requires grad and, after its backward, the
    gradient of the last Linear layer's bias and of ``log_std`` (None where none arrived)."""
    import torch

    out = []
    for case in cases:
        actor = make_actor(case)
        obs = _tensor(case["obs"])
        if case["actor"] == "categorical":
            actions = torch.as_tensor(np.asarray(case["actions"], dtype=np.int64))
        else:
            actions = _tensor(case["actions"])
        loss = _returned(fn(actor, obs, actions), "bc_loss")
        row: dict[str, Any] = {"value": _numpy(loss), "shape": list(loss.shape),
                               "requires_grad": bool(loss.requires_grad), "bias_grad": None, "log_std_grad": None}
        if loss.requires_grad and loss.numel() == 1:
            actor.zero_grad(set_to_none=True)
            loss.reshape(()).backward()
            last = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)][-1]
            row["bias_grad"] = _grad(last.bias)
            if case["actor"] == "gaussian":
                row["log_std_grad"] = _grad(actor.log_std)
        out.append(row)
    return out


# ---------------------------------------------------------------- shared by the verdicts (here and hidden)


def scalar_problem(got: Mapping[str, Any], name: str, label: str) -> str:
    """What is wrong with the form of a returned loss (one number that carries gradient), '' when nothing."""
    if "error_type" in got:
        return f"{label}: {name} raised {error_text(got)}."
    if int(np.prod(got["shape"])) != 1:
        return (f"{label}: {name} must return one number (a scalar loss, the mean over the batch), got shape "
                f"{tuple(got['shape'])}.")
    if not got["requires_grad"]:
        return (f"{label}: the loss does not require grad; compute it with torch operations on the inputs (no "
                ".item(), .detach(), numpy or no_grad in between), or the discriminator cannot learn from it.")
    value = as_array(got["value"])
    if value is None or not np.all(np.isfinite(value)):
        return (f"{label}: the loss is {describe_value(got['value'])}, not a finite number; work with the logits "
                "themselves (softplus, or BCE with logits), never the log of a sigmoid that rounded to 0 or 1.")
    return ""


def reward_problem(got: Mapping[str, Any], want: Any, name: str, label: str, why: str = "",
                   no_grad: bool = True) -> str:
    """What is wrong with a returned reward: an error, its shape (one per sample), NaN or inf, its values
    against ``want`` (``why`` is added to that message), gradient (where ``no_grad``); '' when nothing."""
    want = np.asarray(want, dtype=float)
    n = len(want)
    if "error_type" in got:
        return f"{label}: {name} raised {error_text(got)}."
    if tuple(got["shape"]) != (n,):
        extra = " (drop the last dimension)" if tuple(got["shape"]) == (n, 1) else ""
        return f"{label}: expected one reward per sample, shape ({n},), got {tuple(got['shape'])}{extra}."
    reward = as_array(got["reward"])
    if reward is None or not np.all(np.isfinite(reward)):
        return (f"{label}: the reward holds NaN or inf; work with the logits themselves (softplus), never the log of "
                "a sigmoid that rounded to 0 or 1.")
    if not np.allclose(reward, want, rtol=1e-4, atol=1e-4):
        row = int(np.argmax(np.abs(reward - want)))
        return (f"{label}: expected {describe_value(want)}, got {describe_value(reward)}" if n <= 8 else
                f"{label}: sample {row} should get {want[row]:.5f}, got {reward[row]:.5f}") + f".{why}"
    if no_grad and got["requires_grad"]:
        return (f"{label}: the values are right but the reward requires grad; a reward is data for the policy's "
                "update: compute it without recording gradients (no gradient may flow into the discriminator).")
    return ""


def describe_value(value: Any) -> str:
    arr = as_array(value)
    if arr is None:
        return repr(value)[:60]
    return str(np.round(arr.reshape(-1), 4).tolist()) if arr.size != 1 else f"{float(arr.reshape(-1)[0]):.4f}"


def _scalar(got: Mapping[str, Any]) -> float:
    return float(np.asarray(got["value"], dtype=float).reshape(-1)[0])


# ---------------------------------------------------------------- ex2: the discriminator loss

# expert logits [0, log 3] (D = 1/2, 3/4), policy logits [0, -log 3] (D = 1/2, 1/4), so every sample's loss is
# that of its label: expert softplus(-l) = [log 2, log 4/3], policy softplus(l) = [log 2, log 4/3]:
# L = (2 log 2 + 2 log 4/3) / 4 = log(8/3) / 2 = 0.49041. Labels swapped: [log 2, log 4] twice, L = log(8) / 2.
# d L / d l over the 2B = 4 logits: expert -(1 - D) / 4 = [-1/8, -1/16], policy D / 4 = [1/8, 1/16].
# One confident mistake each, expert logit -150 and policy logit 150: L = (150 + 150) / 2 = 150 (the log of a
# sigmoid is -inf there, and torch's BCE on probabilities clamps it to 100).
BCE_CASES = [{"expert": [0.0, math.log(3.0)], "policy": [0.0, -math.log(3.0)]},
             {"expert": [-150.0], "policy": [150.0]},
             {"expert": [0.0, math.log(3.0)], "policy": [0.0, -math.log(3.0)], "column": True, "catch": True}]
BCE_WANT = [0.5 * math.log(8.0 / 3.0), 150.0, 0.5 * math.log(8.0 / 3.0)]
BCE_GRAD = {"expert": [-0.125, -0.0625], "policy": [0.125, 0.0625]}
BCE_LABELS = ("expert logits [0, log 3], policy logits [0, -log 3]", "expert logit -150, policy logit 150",
              "the first case with (B, 1)-shaped logits")


def _make_bce(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.loss_outputs(discriminator_loss, inputs['cases'], 'discriminator_loss')",
                  {"cases": BCE_CASES})

    def verify(results: list[ProbeResult]) -> Outcome:
        for i, (got, want, label) in enumerate(zip(results[0].value, BCE_WANT, BCE_LABELS)):
            problem = scalar_problem(got, "discriminator_loss", label)
            if problem:
                if i == 2 and "error_type" in got:
                    problem += " A discriminator may return (B, 1): flatten both batches first."
                return Outcome.failed(problem)
            value = _scalar(got)
            if i == 0 and np.isclose(value, 0.5 * math.log(8.0), atol=1e-4):
                return Outcome.failed(f"{label}: got {value:.4f}, the loss with the labels swapped; D = P(expert): "
                                      "expert samples have label 1, policy samples label 0.")
            if not np.isclose(value, want, rtol=1e-4, atol=1e-4):
                n = 2 * len(BCE_CASES[i]["expert"])
                why = (" That is the sum over the samples; take the mean." if np.isclose(value, n * want, rtol=1e-4)
                       else " Did the large logits go through the log of a sigmoid? Use softplus / BCE with logits."
                       if i == 1 else "")
                return Outcome.failed(f"{label}: expected {want:.5f}, got {value:.5f}.{why}")
            if i == 0:
                for side in ("expert", "policy"):
                    grad = as_array(got[f"{side}_grad"])
                    if grad is None or not np.allclose(grad.reshape(-1), BCE_GRAD[side], atol=1e-5):
                        return Outcome.failed(f"{label}: the gradient with respect to the {side} logits should be "
                                              f"{BCE_GRAD[side]} (the mean over all 2B samples), got "
                                              f"{describe_value(grad) if grad is not None else 'none'}.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex3: LSGAN

# expert scores [2, 0]: (d - 1)^2 = [1, 1], mean 1; policy scores [-3, 1]: (d + 1)^2 = [4, 4], mean 4:
# L = (1 + 4) / 2 = 2.5. Targets swapped: (9 + 1) / 2 and (16 + 0) / 2: L = (5 + 8) / 2 = 6.5; no 1/2: 5.
# d L / d d: expert (d - 1) / B = [0.5, -0.5], policy (d + 1) / B = [-1, 1].
LSGAN_CASES = [{"expert": [2.0, 0.0], "policy": [-3.0, 1.0]},
               {"expert": [2.0, 0.0], "policy": [-3.0, 1.0], "column": True, "catch": True}]
LSGAN_WANT = 2.5
LSGAN_GRAD = {"expert": [0.5, -0.5], "policy": [-1.0, 1.0]}
LSGAN_LABEL = "expert scores [2, 0], policy scores [-3, 1]"


def _make_lsgan_loss(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.loss_outputs(lsgan_loss, inputs['cases'], 'lsgan_loss')", {"cases": LSGAN_CASES})

    def verify(results: list[ProbeResult]) -> Outcome:
        for i, got in enumerate(results[0].value):
            label = LSGAN_LABEL if i == 0 else f"{LSGAN_LABEL}, (B, 1)-shaped"
            problem = scalar_problem(got, "lsgan_loss", label)
            if problem:
                return Outcome.failed(problem + (" A discriminator may return (B, 1): flatten both batches first."
                                                 if "error_type" in got else ""))
            value = _scalar(got)
            if np.isclose(value, 6.5, atol=1e-4):
                return Outcome.failed(f"{label}: got 6.5, the loss with the targets swapped; expert scores are pulled "
                                      "to +1, policy scores to -1.")
            if np.isclose(value, 5.0, atol=1e-4):
                return Outcome.failed(f"{label}: got 5, twice the expected 2.5: the loss is half the sum of the two "
                                      "means.")
            if not np.isclose(value, LSGAN_WANT, atol=1e-4):
                return Outcome.failed(f"{label}: expected 1/2 (mean (d_E - 1)^2 + mean (d_pi + 1)^2) = 2.5, got "
                                      f"{value:.4f}.")
            for side in ("expert", "policy"):
                grad = as_array(got[f"{side}_grad"])
                if grad is None or not np.allclose(grad.reshape(-1), LSGAN_GRAD[side], atol=1e-5):
                    return Outcome.failed(f"{label}: the gradient with respect to the {side} scores should be "
                                          f"{LSGAN_GRAD[side]}.")
        return Outcome.passed()

    return [probe], verify


# 1 - (d - 1)^2 / 4 at d = 1, -1, 3, 5, 0, 2, -3: [1, 0, 0, -3, 0.75, 0.75, -3], clipped at 0
LSGAN_REWARD_SCORES = [1.0, -1.0, 3.0, 5.0, 0.0, 2.0, -3.0]
LSGAN_REWARD_WANT = [1.0, 0.0, 0.0, 0.0, 0.75, 0.75, 0.0]


def _make_lsgan_reward(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.reward_outputs(lsgan_reward, inputs['cases'], 'lsgan_reward')",
                  {"cases": [{"scores": LSGAN_REWARD_SCORES}]})

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value[0]
        reward = as_array(got.get("reward"))
        why = (" A reward below 0: it is clipped at 0 (far from the expert target on either side pays nothing)."
               if reward is not None and np.any(reward < -1e-6) else "")
        problem = reward_problem(got, LSGAN_REWARD_WANT, "lsgan_reward", f"scores {LSGAN_REWARD_SCORES}", why)
        return Outcome.failed(problem) if problem else Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex4: the GAIL reward

# logits l = [0, log 3, -log 3, 150, -150] (D = 1/2, 3/4, 1/4, ~1, ~0):
# survival    -log(1 - D) = softplus(l)   = [log 2, log 4, log 4/3, 150, 0]
# termination  log D      = -softplus(-l) = [-log 2, -log 4/3, -log 4, 0, -150]
# airl         log D - log(1 - D) = l
GAIL_LOGITS = [0.0, math.log(3.0), -math.log(3.0), 150.0, -150.0]
GAIL_WANT = {
    "survival": [math.log(2.0), math.log(4.0), math.log(4.0 / 3.0), 150.0, 0.0],
    "termination": [-math.log(2.0), -math.log(4.0 / 3.0), -math.log(4.0), 0.0, -150.0],
    "airl": GAIL_LOGITS,
}
GAIL_CASES = [{"scores": GAIL_LOGITS, "kind": kind} for kind in GAIL_WANT] + [
    {"scores": GAIL_LOGITS},  # the default kind: survival
    {"scores": GAIL_LOGITS, "kind": "bogus", "catch": True},
]


def _make_gail_reward(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.reward_outputs(gail_reward, inputs['cases'], 'gail_reward')", {"cases": GAIL_CASES})

    def verify(results: list[ProbeResult]) -> Outcome:
        rows = results[0].value
        for case, got in zip(GAIL_CASES[:4], rows):
            kind = case.get("kind", "survival")
            label = (f"logits [0, log 3, -log 3, 150, -150], kind={kind!r}" if "kind" in case else
                     "logits [0, log 3, -log 3, 150, -150] without a kind (the default is 'survival')")
            reward = as_array(got.get("reward"))
            why = next((f" That is the {other} reward." for other, values in GAIL_WANT.items() if other != kind and
                        reward is not None and reward.shape == (5,) and np.allclose(reward, values, atol=1e-4)), "")
            problem = reward_problem(got, GAIL_WANT[kind], "gail_reward", label, why)
            if problem:
                return Outcome.failed(problem)
        bad = rows[4]
        if bad.get("error_type") != "ValueError":
            what = f"raised {error_text(bad)}" if bad.get("error_type") else "returned a reward"
            return Outcome.failed(f"kind='bogus': gail_reward {what}; an unknown kind must raise ValueError (a typo "
                                  "must not train on a reward nobody asked for).")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex5: the gradient penalty

# D(x) = w.x + b with w = [3, 4]: grad_x D = w on every row, ||w|| = 5:
# target norm 1 (the default) -> (5 - 1)^2 = 16; target norm 0 -> 25; target norm 2 -> 9.
# Its parameters' gradient at target norm 1: d/dw (||w|| - 1)^2 = 2 (5 - 1) w / 5 = [4.8, 6.4]; d/db = 0.
# D(x) = x^T A x / 2 with A = 2 I: grad_x D = 2 x; rows [1, 0] and [0, 3] have gradient norms 2 and 6:
# target norm 1 -> ((2 - 1)^2 + (6 - 1)^2) / 2 = 13 (their sum, 26, is the mistake).
LINEAR = {"net": "linear", "w": [3.0, 4.0], "b": 1.0, "inputs": [[1.0, 2.0], [-1.0, 0.5]]}
GP_CASES = [LINEAR, {**LINEAR, "target_norm": 0.0}, {**LINEAR, "target_norm": 2.0},
            {"net": "quadratic", "A": [[2.0, 0.0], [0.0, 2.0]], "inputs": [[1.0, 0.0], [0.0, 3.0]],
             "target_norm": 1.0}]
GP_WANT = [16.0, 25.0, 9.0, 13.0]
GP_LABELS = ("D(x) = [3, 4].x + 1 (gradient norm 5), default target norm", "the same D, target_norm=0",
             "the same D, target_norm=2", "D(x) = x^T (2 I) x / 2 on rows [1, 0] and [0, 3], target_norm=1")
GP_W_GRAD = [4.8, 6.4]


def penalty_error(got: Mapping[str, Any], label: str) -> str:
    """The message for a penalty that raised, with what a 'does not require grad' error means."""
    text = f"{label}: gradient_penalty raised {error_text(got)}."
    if "does not require grad" in got.get("error", "") or "not have a grad_fn" in got.get("error", ""):
        text += (" The inputs arrive without gradient (interpolates are data): differentiate with respect to a "
                 "copy of them that requires grad.")
    return text


def _make_gp(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.penalty_outputs(gradient_penalty, inputs['cases'])", {"cases": GP_CASES})

    def verify(results: list[ProbeResult]) -> Outcome:
        for i, (got, want, label) in enumerate(zip(results[0].value, GP_WANT, GP_LABELS)):
            if "error_type" in got:
                return Outcome.failed(penalty_error(got, label))
            if int(np.prod(got["shape"])) != 1:
                return Outcome.failed(f"{label}: expected one number (the mean over the rows), got shape "
                                      f"{tuple(got['shape'])}.")
            value = _scalar(got)
            if not np.isclose(value, want, rtol=1e-4, atol=1e-4):
                why = ""
                if np.isclose(value, 2 * want, atol=1e-3):
                    why = " That is the sum over the rows; the penalty is their mean."
                elif i < 3 and np.isclose(value, (25.0 - [1.0, 0.0, 2.0][i]) ** 2, atol=1e-3):
                    why = " That penalizes the squared norm; the penalty is on the norm itself."
                elif i in (1, 2) and np.isclose(value, 16.0, atol=1e-3):
                    why = " That is the value for target norm 1: use the target_norm you are given."
                return Outcome.failed(f"{label}: expected (||grad_x D|| - c)^2 averaged over rows = {want:g}, got "
                                      f"{value:.4f}.{why}")
            if i == 0:
                grads = got["param_grads"]
                if not got["requires_grad"] or grads is None or grads["w"] is None:
                    return Outcome.failed(f"{label}: the value is right but the penalty carries no gradient to the "
                                          "discriminator's weights, so it cannot train them: the input gradient must "
                                          "itself be differentiable (kept in the autograd graph).")
                if not np.allclose(grads["w"], GP_W_GRAD, atol=1e-4):
                    return Outcome.failed(f"{label}: backpropagating the penalty should give w the gradient "
                                          f"2 (||w|| - 1) w / ||w|| = {GP_W_GRAD}, got {describe_value(grads['w'])}.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex6: behaviour cloning

# Networks without hidden layers, weights 0, so the output is the bias for every observation:
# Gaussian: mu = [0, 1], log_std = [0, log 2] (sigma = [1, 2]); actions [1, 1] and [0, 5]: z = [1, 0] and [0, 2]:
#   -log pi = 1/2 |z|^2 + log 2 + log(2 pi) -> L = (1/2 + 2) / 2 + log(4 pi) = 1.25 + log(4 pi) = 3.78106
# categorical: logits [0, 0, log 2] (pi = [1/4, 1/4, 1/2]); actions 0 and 2: L = -(log 1/4 + log 1/2) / 2 = 1.5 log 2
# deterministic (act_limit 2): mu = 2 tanh(b) = [0, 1] with b = [0, atanh(1/2)]; actions [1, 1] and [0, 3]:
#   squared errors summed over the action: [1, 4] -> L = 2.5 (the mean over every element would be 1.25)
BC_CASES = [
    {"actor": "gaussian", "layers": [[[[0.0], [0.0]], [0.0, 1.0]]], "log_std": [0.0, math.log(2.0)],
     "obs": [[0.3], [-1.0]], "actions": [[1.0, 1.0], [0.0, 5.0]]},
    {"actor": "categorical", "layers": [[[[0.0], [0.0], [0.0]], [0.0, 0.0, math.log(2.0)]]],
     "obs": [[0.3], [-1.0]], "actions": [0, 2]},
    {"actor": "deterministic", "act_limit": 2.0, "activation": "ReLU",
     "layers": [[[[0.0], [0.0]], [0.0, math.atanh(0.5)]]], "obs": [[0.3], [-1.0]], "actions": [[1.0, 1.0], [0.0, 3.0]]},
]
BC_WANT = [1.25 + math.log(4.0 * math.pi), 1.5 * math.log(2.0), 2.5]
BC_LABELS = ("GaussianActor with mu = [0, 1], sigma = [1, 2], actions [1, 1] and [0, 5]",
             "CategoricalActor with pi = [1/4, 1/4, 1/2], actions 0 and 2",
             "DeterministicActor with mu = [0, 1], actions [1, 1] and [0, 3]")


def _make_bc(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.bc_outputs(bc_loss, inputs['cases'])", {"cases": BC_CASES})

    def verify(results: list[ProbeResult]) -> Outcome:
        for i, (got, want, label) in enumerate(zip(results[0].value, BC_WANT, BC_LABELS)):
            problem = scalar_problem(got, "bc_loss", label)
            if problem:
                return Outcome.failed(problem)
            value = _scalar(got)
            if not np.isclose(value, want, rtol=1e-4, atol=1e-4):
                why = ""
                if i == 2 and np.isclose(value, 1.25, atol=1e-4):
                    why = " That is the mean over every element; sum the squared error over the action dimensions."
                elif i < 2 and np.isclose(value, -want, atol=1e-4):
                    why = " The sign is flipped: the loss is minus the mean log-likelihood."
                elif np.isclose(value, 2 * want, atol=1e-4):
                    why = " That is the sum over the batch; take the mean."
                return Outcome.failed(f"{label}: expected {want:.5f}, got {value:.5f}.{why}")
            if got["bias_grad"] is None:
                return Outcome.failed(f"{label}: the value is right but no gradient reached the actor's parameters.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex7: the training check

_make_training = preset_training_check(
    "run_gail", "gail", "Pendulum-v1", stop_at=-150.0, judged_from=100_000, floor=-250.0,
    advice="GAIL reaches -150 on Pendulum-v1 within about 130k steps. Look at the logged disc_accuracy (stuck near "
           "0.5 from the start: the discriminator does not learn; near 0: its labels are swapped) and "
           "imitation_reward, then the exercises' self-checks.")


# ---------------------------------------------------------------- ex8: concepts

CHOICES = {
    "q1": ("0.5", "1", "0"),
    "q2": ("falls", "stands", "same"),
    "q3": ("survival", "termination", "airl"),
    "q4": ("scale-differences", "action-differences", "nothing"),
    "q5": ("compounding-error", "overfitting", "reward-bias"),
}
_make_answered = answers_form_check("CONCEPTS", CHOICES, "0.5")


SUITE = Suite("06_gail", [
    *nb03_ppo.your_ppo_checks("ex1_your_ppo"),
    Check("ex2_discriminator_loss", "discriminator_loss", 3, _make_bce,
          hint="binary cross-entropy on the logits with D = P(expert): expert samples have label 1, policy samples "
               "label 0, averaged over all the samples of both batches; work with the logits (softplus, or BCE with "
               "logits), never the log of a sigmoid, which is -inf once the sigmoid rounds to 0 or 1."),
    Check("ex3_lsgan", "lsgan_loss", 2, _make_lsgan_loss,
          hint="half the sum of two means: the squared distance of the expert scores to +1 and of the policy scores "
               "to -1; a scalar that keeps its gradient."),
    Check("ex3_lsgan", "lsgan_reward", 1, _make_lsgan_reward,
          hint="1 - (d - 1)^2 / 4, never below 0 (far from +1 on either side pays nothing), one per sample, computed "
               "without gradient."),
    Check("ex4_gail_reward", "gail_reward", 3, _make_gail_reward,
          hint="survival is -log(1 - D) (never negative), termination is log D (never positive), airl is the logit "
               "itself; write each in terms of the logit so that large logits stay finite; one reward per sample, "
               "computed without gradient, and an unknown kind is an error."),
    Check("ex5_gradient_penalty", "gradient_penalty", 3, _make_gp,
          hint="differentiate the discriminator's outputs with respect to its inputs (a copy that requires grad), "
               "one gradient per row; penalize (its L2 norm - target_norm)^2, averaged over the rows; the "
               "gradient must stay differentiable so the penalty can train the discriminator's weights."),
    Check("ex6_bc_loss", "bc_loss", 2, _make_bc,
          hint="an actor that has log_prob is fitted by maximum likelihood (minus the mean log-probability of the "
               "expert's actions); a deterministic one by the squared error, summed over the action dimensions "
               "and averaged over the batch."),
    Check("ex7_run_gail", "run_gail", 5, _make_training, kind="training",
          hint="run_gail is train_gail with your eight functions handed to it by keyword, and every keyword "
               "argument of run_gail passed on: a piece left out, or a dropped demos/dashboard/logger, is the usual "
               "mistake; if the true return stays low, look at the logged disc_accuracy and imitation_reward."),
    Check("ex8_concepts", "answered", 5, _make_answered,
          hint="each answer is one of the choices listed with its question, as a string."),
])
