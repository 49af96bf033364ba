"""Public self-checks for 04_ddpg: small hand-derived cases a student can verify on paper.

The helpers ``target_outputs``, ``polyak_outputs``, ``actor_loss_outputs`` and ``action_outputs`` run inside
the student's kernel (the self-checks and the grader's probes both call them): they build torch tensors and
small networks from plain arrays, call the student's function the way the trainer does, and hand back plain
numbers plus what the call did to its arguments (in place or not, gradient or not, critic touched or not).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Check, Outcome, Probe, ProbeResult, Suite, answers_form_check, as_array
from rlkit.course.public.preset_training import preset_training_check

HELPERS = "__import__('rlkit.course.public.nb04_ddpg', fromlist=['target_outputs'])"

# ---------------------------------------------------------------- helpers that run in the student's kernel


def _tensor(x: Any, dtype: str = "float32", requires_grad: bool = False) -> Any:
    import torch

    return torch.tensor(np.asarray(x, dtype=np.float64), dtype=getattr(torch, dtype), requires_grad=requires_grad)


def _returned_tensor(value: Any, name: str) -> Any:
    import torch

    if not isinstance(value, torch.Tensor):
        raise TypeError(f"{name} must return a torch tensor, got {type(value).__name__}")
    return value


def target_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]], twin: bool = False) -> list[dict]:
    """``fn(reward, terminated, next_q, gamma)`` (``twin``: ``fn(reward, terminated, next_q1, next_q2, gamma)``)
    per case, on float32 tensors as the trainer passes them. ``next_q`` carry gradient, as a critic's output
    would outside ``torch.no_grad()``; ``terminated`` is 0/1 floats, or bools where the case says ``"bool"``;
    ``gamma`` a float, or a per-sample tensor where the case gives a list. Returns the target, its shape and
    whether it requires grad."""
    out = []
    for case in cases:
        reward = _tensor(case["reward"])
        terminated = _tensor(case["terminated"])
        if case.get("bool"):
            terminated = terminated.bool()
        gamma = case["gamma"]
        gamma = float(gamma) if np.ndim(gamma) == 0 else _tensor(gamma)
        q1 = _tensor(case["next_q"], requires_grad=True)
        if twin:
            y = fn(reward, terminated, q1, _tensor(case["next_q2"], requires_grad=True), gamma)
        else:
            y = fn(reward, terminated, q1, gamma)
        y = _returned_tensor(y, "td3_target" if twin else "critic_target")
        out.append({"y": y.detach().double().numpy(), "shape": list(y.shape), "requires_grad": bool(y.requires_grad)})
    return out


def _mlp(sizes: Sequence[int]) -> Any:
    from torch import nn

    layers: list[Any] = []
    for j in range(len(sizes) - 1):
        layers.append(nn.Linear(int(sizes[j]), int(sizes[j + 1])))
        if j < len(sizes) - 2:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def _load(net: Any, arrays: Sequence[Any]) -> None:
    import torch

    params = list(net.parameters())
    if len(params) != len(arrays):
        raise ValueError(f"expected {len(params)} parameter arrays, got {len(arrays)}")
    with torch.no_grad():
        for p, a in zip(params, arrays):
            p.copy_(torch.as_tensor(np.asarray(a, dtype=np.float64), dtype=p.dtype).reshape(p.shape))


def polyak_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]]) -> list[dict]:
    """``fn(target, online, tau)`` per case, on two MLPs of ``sizes`` loaded with the case's parameter arrays.
    The target's parameters do not require grad (as the trainer's target nets) unless the case says
    ``"target_requires_grad"``. Returns the target's and the online net's parameters after the call, and
    whether the call kept the target's parameter tensors (in place), left them free of autograd history and
    left the online net and its gradients alone."""
    import torch

    out = []
    for case in cases:
        target, online = _mlp(case["sizes"]), _mlp(case["sizes"])
        _load(target, case["target"])
        _load(online, case["online"])
        frozen = not case.get("target_requires_grad", False)
        for p in target.parameters():
            p.requires_grad_(not frozen)
        ids = [id(p) for p in target.parameters()]
        online_before = [p.detach().clone() for p in online.parameters()]
        fn(target, online, float(case["tau"]))
        params = list(target.parameters())
        out.append({
            "target": [p.detach().double().numpy() for p in params],
            "online": [p.detach().double().numpy() for p in online.parameters()],
            "same_tensors": [id(p) for p in params] == ids,
            "history": any(p.grad_fn is not None for p in params),  # built in autograd's graph: not under no_grad
            "requires_grad_changed": any(p.requires_grad == frozen for p in params),
            "online_changed": any(not torch.equal(p.detach(), b) for p, b in zip(online.parameters(), online_before)),
            "online_grads": any(p.grad is not None for p in online.parameters()),
        })
    return out


def actor_loss_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]]) -> list[dict]:
    """``fn(actor, critic, obs)`` per case: the actor an ``rlkit.nets.DeterministicActor`` and the critic a
    ``QCritic`` (Tanh hidden layers) loaded with the case's parameter arrays, ``obs`` float32 ``(B, obs_dim)``.
    After the call (what the call did to the critic is recorded first) the loss's gradient with respect to the
    actor's parameters is taken, and one SGD step of ``lr`` over the actor's parameters only is made; the
    critic's parameters before and after, and Q(s, mu(s)).mean() before and after the step, are returned."""
    import torch

    from rlkit.nets import DeterministicActor, QCritic

    out = []
    for case in cases:
        obs_dim, act_dim, hidden = int(case["obs_dim"]), int(case["act_dim"]), list(case["hidden"])
        actor = DeterministicActor(obs_dim, act_dim, hidden, float(case["act_limit"]), "Tanh")
        critic = QCritic(obs_dim, act_dim, hidden, "Tanh")
        _load(actor, case["actor"])
        _load(critic, case["critic"])
        obs = _tensor(case["obs"])
        critic_before = [p.detach().clone() for p in critic.parameters()]
        with torch.no_grad():
            q_before = float(critic(obs, actor(obs)).mean())
        loss = _returned_tensor(fn(actor, critic, obs), "actor_loss")
        if loss.numel() != 1:
            raise TypeError(f"actor_loss must return a scalar tensor (one number), got shape {tuple(loss.shape)}")
        row: dict[str, Any] = {
            "loss": float(loss.detach()), "requires_grad": bool(loss.requires_grad),
            "critic_changed_by_call": any(not torch.equal(p.detach(), b)
                                          for p, b in zip(critic.parameters(), critic_before)),
            "critic_frozen_by_call": any(not p.requires_grad for p in critic.parameters()),
            "backward_called": any(p.grad is not None for p in (*actor.parameters(), *critic.parameters())),
            "actor_grads": None, "critic_changed_by_step": False, "q_after": q_before, "q_before": q_before,
        }
        if loss.requires_grad and not row["backward_called"]:
            grads = torch.autograd.grad(loss.reshape(()), list(actor.parameters()), allow_unused=True,
                                        retain_graph=True)
            row["actor_grads"] = [None if g is None else g.detach().double().numpy() for g in grads]
            optimizer = torch.optim.SGD(actor.parameters(), lr=float(case["lr"]))  # the actor's parameters only
            optimizer.zero_grad()
            loss.reshape(()).backward()
            optimizer.step()
            row["critic_changed_by_step"] = any(not torch.equal(p.detach(), b)
                                                for p, b in zip(critic.parameters(), critic_before))
            with torch.no_grad():
                row["q_after"] = float(critic(obs, actor(obs)).mean())
        out.append(row)
    return out


def action_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]]) -> list[dict]:
    """An action function per case, under ``torch.no_grad()`` after ``torch.manual_seed(case['seed'])``:
    ``fn(action, sigma, low, high)`` (``noisy_action``), or with ``"noise_clip"`` in the case
    ``fn(action, policy_noise, noise_clip, low, high)`` (``smoothed_target_action``). ``action`` is a
    ``(B, act_dim)`` tensor of the case's ``dtype``; ``low`` and ``high`` are float32 tensors of shape
    ``(act_dim,)`` (as the trainer passes them), or Python floats where the case says ``"float_bounds"``."""
    import torch

    out = []
    for case in cases:
        action = _tensor(case["action"], case.get("dtype", "float32"))
        if case.get("float_bounds"):
            low, high = float(case["low"]), float(case["high"])
        else:
            low, high = _tensor(case["low"]), _tensor(case["high"])
        torch.manual_seed(int(case["seed"]))
        with torch.no_grad():
            if "noise_clip" in case:
                res = fn(action, float(case["sigma"]), float(case["noise_clip"]), low, high)
                name = "smoothed_target_action"
            else:
                res = fn(action, float(case["sigma"]), low, high)
                name = "noisy_action"
        res = _returned_tensor(res, name)
        out.append({"out": res.detach().double().numpy(), "dtype": str(res.dtype).replace("torch.", ""),
                    "shape": list(res.shape)})
    return out


def repeated(row: Sequence[float], n: int) -> list[list[float]]:
    """``n`` copies of one action (a batch whose noise statistics can be read off)."""
    return [list(map(float, row))] * n


# ---------------------------------------------------------------- ex1: the critic target

# r = [1, 2, -1], terminated = [0, 1, 0] (row 2 ended in a terminal state), Q'(s', mu'(s')) = [10, 10, 4],
# gamma 0.5: y = [1 + 0.5 * 10, 2 (no future), -1 + 0.5 * 4] = [6, 2, 1]
TARGET_CASE = {"reward": [1.0, 2.0, -1.0], "terminated": [0.0, 1.0, 0.0], "next_q": [10.0, 10.0, 4.0],
               "gamma": 0.5}
TARGET_WANT = [6.0, 2.0, 1.0]
# the trainer passes gamma per sample (an n-step transition of m steps carries gamma^m): [0.5, 0.25, 0.125]
# gives [1 + 5, 2, -1 + 0.5] = [6, 2, -0.5]
TARGET_CASE_PER_SAMPLE = {**TARGET_CASE, "gamma": [0.5, 0.25, 0.125]}
TARGET_WANT_PER_SAMPLE = [6.0, 2.0, -0.5]


def _check_target(got: Mapping[str, Any], want: Sequence[float], label: str, name: str) -> Outcome | None:
    y = as_array(got["y"])
    if y is None or tuple(got["shape"]) != (len(want),):
        return Outcome.failed(f"{name} must return a tensor of shape ({len(want)},), one target per sample, got "
                              f"shape {tuple(got['shape'])}.")
    if not np.allclose(y, want, atol=1e-5):
        return Outcome.failed(f"{label}: expected {want}, got {np.round(y, 4).tolist()}.")
    if got["requires_grad"]:
        return Outcome.failed(f"{name}: the values are right but the target carries gradient; it is a constant "
                              "the critic regresses on.")
    return None


def _make_critic_target(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.target_outputs(critic_target, inputs['cases'])",
                  {"cases": [TARGET_CASE, TARGET_CASE_PER_SAMPLE]})

    def verify(results: list[ProbeResult]) -> Outcome:
        plain, per_sample = results[0].value
        label = "r = [1, 2, -1], terminated = [0, 1, 0], Q' = [10, 10, 4]"
        bad = (_check_target(plain, TARGET_WANT, f"{label}, gamma 0.5", "critic_target")
               or _check_target(per_sample, TARGET_WANT_PER_SAMPLE, f"{label}, gamma per sample [0.5, 0.25, 0.125]",
                                "critic_target"))
        return bad or Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex2: Polyak averaging

# one Linear(1, 1) layer: target weight 0, bias 0; online weight 1, bias 2; tau 0.25:
# theta' <- 0.25 * theta + 0.75 * theta' = weight 0.25, bias 0.5
POLYAK_CASE = {"sizes": [1, 1], "target": [[[0.0]], [0.0]], "online": [[[1.0]], [2.0]], "tau": 0.25}
POLYAK_WANT = [0.25, 0.5]


def _make_polyak(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.polyak_outputs(polyak_update, inputs['cases'])", {"cases": [POLYAK_CASE]})

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value[0]
        if got["online_changed"]:
            return Outcome.failed("the online net changed: only the target moves (toward the online net).")
        values = [float(np.asarray(a).reshape(-1)[0]) for a in got["target"]]
        if not np.allclose(values, POLYAK_WANT, atol=1e-6):
            return Outcome.failed(f"target (weight 0, bias 0), online (weight 1, bias 2), tau 0.25: expected the "
                                  f"target's weight, bias = {POLYAK_WANT}, got {np.round(values, 4).tolist()}.")
        if not got["same_tensors"]:
            return Outcome.failed("the target's parameters were replaced by new tensors; update them in place.")
        if got["history"] or got["requires_grad_changed"]:
            return Outcome.failed("the update was recorded by autograd (the target's parameters now have a "
                                  "history or changed requires_grad); make it without gradient tracking.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex3: the actor loss

# obs_dim 1, act_dim 1, one hidden unit: actor mu(s) = 2 tanh(w2 tanh(w1 s + b1) + b2) with w1 = 1, b1 = 0,
# w2 = 1, b2 = 0; critic Q(s, a) = v2 tanh(W1 [s, a] + c1) + c2 with W1 = [0, 1], c1 = 0, v2 = 1, c2 = 0,
# i.e. Q = tanh(a). obs [[0], [1]]: mu = [0, 2 tanh(tanh 1)] = [0, 1.2840], Q = [0, tanh(1.2840)] = [0, 0.8576]
_MU1 = 2.0 * math.tanh(math.tanh(1.0))
ACTOR_CASE = {"obs_dim": 1, "act_dim": 1, "hidden": [1], "act_limit": 2.0, "lr": 0.1,
              "actor": [[[1.0]], [0.0], [[1.0]], [0.0]], "critic": [[[0.0, 1.0]], [0.0], [[1.0]], [0.0]],
              "obs": [[0.0], [1.0]]}
ACTOR_WANT = -(0.0 + math.tanh(_MU1)) / 2


def _make_actor_loss(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.actor_loss_outputs(actor_loss, inputs['cases'])", {"cases": [ACTOR_CASE]})

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value[0]
        if got["critic_changed_by_call"] or got["critic_frozen_by_call"]:
            return Outcome.failed("the call changed the critic (its parameters or their requires_grad); the loss "
                                  "only reads it.")
        if got["backward_called"]:
            return Outcome.failed("gradients were already computed when actor_loss returned; return the loss and "
                                  "leave backward and the optimizer step to the trainer.")
        if not math.isclose(got["loss"], ACTOR_WANT, rel_tol=1e-5, abs_tol=1e-6):
            return Outcome.failed(f"mu(s) = 2 tanh(tanh(s)), Q(s, a) = tanh(a), obs [0, 1]: expected the loss "
                                  f"{ACTOR_WANT:.6f}, got {got['loss']:.6f}.")
        grads = got["actor_grads"]
        if grads is None or all(g is None or not np.any(as_array(g)) for g in grads):
            return Outcome.failed("the loss has no gradient with respect to the actor's parameters; the action "
                                  "must come from the actor inside the computation.")
        if got["critic_changed_by_step"]:
            return Outcome.failed("a step over the actor's parameters moved the critic.")
        if not got["q_after"] > got["q_before"]:
            return Outcome.failed(f"a small gradient step on your loss lowered Q(s, mu(s)) (from {got['q_before']:.4f} "
                                  f"to {got['q_after']:.4f}); minimizing the loss must raise it.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex4: exploration noise

# Pendulum's bounds [-2, 2] (scale 2), sigma 0.3, float64 actions: at a = 0 the noise has std 0.3 * 2 = 0.6;
# at a = 1.9 (near the bound) the action must stay within [-2, 2], and the float64 dtype must survive.
N_NOISE = 4000
NOISE_CASE = {"action": repeated([0.0], N_NOISE) + repeated([1.9], N_NOISE), "sigma": 0.3, "low": [-2.0],
              "high": [2.0], "dtype": "float64", "seed": 0}


def _make_noisy_action(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.action_outputs(noisy_action, inputs['cases'])", {"cases": [NOISE_CASE]})

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value[0]
        out = as_array(got["out"])
        if out is None or tuple(got["shape"]) != (2 * N_NOISE, 1):
            return Outcome.failed(f"noisy_action must return the action's shape ({2 * N_NOISE}, 1), got "
                                  f"{tuple(got['shape'])}.")
        if got["dtype"] != "float64":
            return Outcome.failed(f"float64 actions came back as {got['dtype']}; keep the action's dtype.")
        centre, edge = out[:N_NOISE, 0], out[N_NOISE:, 0]
        if out.min() < -2.0 or out.max() > 2.0:
            return Outcome.failed(f"bounds [-2, 2], sigma 0.3: actions reached [{out.min():.3f}, {out.max():.3f}], "
                                  "outside the bounds.")
        std = float(centre.std())
        if not 0.54 < std < 0.66:
            return Outcome.failed(f"bounds [-2, 2], sigma 0.3, action 0: the noise std should be about 0.6 (sigma "
                                  f"times the action scale), got {std:.3f}.")
        if abs(float(centre.mean())) > 0.05:
            return Outcome.failed(f"the noise around action 0 has mean {float(centre.mean()):.3f}; it should be 0.")
        if not (edge > 1.9).any() or not (edge < 1.9).any():
            return Outcome.failed("near the bound (action 1.9) the noise should still move the action both ways.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex5: TD3's target and smoothing

# min(Q1', Q2') = [3, -2, 5] of Q1' = [3, 1, 5], Q2' = [4, -2, 6]; r = [0, 1, 1], terminated = [0, 0, 1],
# gamma 0.5: y = [1.5, 1 - 1, 1] = [1.5, 0, 1]
TD3_CASE = {"reward": [0.0, 1.0, 1.0], "terminated": [0.0, 0.0, 1.0], "next_q": [3.0, 1.0, 5.0],
            "next_q2": [4.0, -2.0, 6.0], "gamma": 0.5}
TD3_WANT = [1.5, 0.0, 1.0]


def _make_td3_target(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.target_outputs(td3_target, inputs['cases'], twin=True)", {"cases": [TD3_CASE]})

    def verify(results: list[ProbeResult]) -> Outcome:
        bad = _check_target(results[0].value[0], TD3_WANT, "r = [0, 1, 1], terminated = [0, 0, 1], Q1' = [3, 1, 5], "
                            "Q2' = [4, -2, 6], gamma 0.5", "td3_target")
        return bad or Outcome.passed()

    return [probe], verify


# bounds [-1, 3] (scale 2), target action 1 (the centre), policy_noise 1.0, noise_clip 0.25: the noise is
# clipped to +-0.25 in units of the scale, so every action lies in [1 - 0.5, 1 + 0.5] and about 80 % of them
# (P(|N(0, 1)| > 0.25)) sit on those two edges; at target action 2.9, the action is also clipped to 3.
SMOOTH_CASE = {"action": repeated([1.0], N_NOISE) + repeated([2.9], N_NOISE), "sigma": 1.0, "noise_clip": 0.25,
               "low": [-1.0], "high": [3.0], "seed": 0}


def _make_smoothing(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.action_outputs(smoothed_target_action, inputs['cases'])", {"cases": [SMOOTH_CASE]})

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value[0]
        out = as_array(got["out"])
        if out is None or tuple(got["shape"]) != (2 * N_NOISE, 1):
            return Outcome.failed(f"smoothed_target_action must return the action's shape ({2 * N_NOISE}, 1).")
        centre, edge = out[:N_NOISE, 0], out[N_NOISE:, 0]
        label = "bounds [-1, 3], target action 1, policy_noise 1, noise_clip 0.25"
        if centre.min() < 0.5 - 1e-5 or centre.max() > 1.5 + 1e-5:
            return Outcome.failed(f"{label}: the smoothed actions reached [{centre.min():.3f}, {centre.max():.3f}]; "
                                  "the noise is clipped to +-noise_clip in units of the action scale (here +-0.5).")
        on_edges = float(np.mean(np.abs(np.abs(centre - 1.0) - 0.5) < 1e-4))
        if not 0.7 < on_edges < 0.9:
            return Outcome.failed(f"{label}: {100 * on_edges:.0f} % of the actions sit on the clip edges 0.5 and 1.5; "
                                  "expected about 80 % (the noise before clipping has std policy_noise times the "
                                  "action scale).")
        if edge.max() > 3.0 + 1e-6 or edge.min() < -1.0:
            return Outcome.failed(f"target action 2.9, bounds [-1, 3]: actions reached {edge.max():.3f}; clip the "
                                  "smoothed action to the bounds too.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex6: TD3 with your functions

_make_training = preset_training_check(
    "run_td3", "td3", "Pendulum-v1", stop_at=-200.0, judged_from=10_000, floor=-400.0,
    advice="TD3 reaches about -150 on Pendulum-v1 within 10k steps. Check the logged critic loss and q_mean, then "
           "the exercises' self-checks.")


# ---------------------------------------------------------------- ex7: concepts

CHOICES = {
    "q1": ("bootstrap", "reward-only"),
    "q2": ("up", "down", "none"),
    "q3": ("clipped-double-q", "delayed-actor", "target-smoothing"),
    "q4": ("1", "200", "5000"),
}

_make_answered = answers_form_check("CONCEPTS", CHOICES, "bootstrap")


def your_ddpg_checks(exercise: str) -> list[Check]:
    """This notebook's public checks of the three pieces D4PG reuses, one point each, for notebook 05's "your
    DDPG pieces from notebook 04" exercise."""
    return [
        Check(exercise, "actor_loss", 1, _make_actor_loss,
              hint="paste your actor_loss from notebook 04 (its exercise 3)."),
        Check(exercise, "polyak_update", 1, _make_polyak,
              hint="paste your polyak_update from notebook 04 (its exercise 2)."),
        Check(exercise, "noisy_action", 1, _make_noisy_action,
              hint="paste your noisy_action from notebook 04 (its exercise 4)."),
    ]


SUITE = Suite("04_ddpg", [
    Check("ex1_critic_target", "critic_target", 4, _make_critic_target,
          hint="the target is the reward plus the discounted value of the next state, and only a real termination "
               "removes that future (a time limit keeps it); gamma may come per sample, so let it broadcast; the "
               "target is a constant for the critic: no gradient may flow through it."),
    Check("ex2_polyak", "polyak_update", 3, _make_polyak,
          hint="each target parameter moves a fraction tau of the way toward its online twin (tau is the weight "
               "of the online net, not of the target); change the target's own tensors in place, inside a block "
               "where autograd records nothing."),
    Check("ex3_actor_loss", "actor_loss", 3, _make_actor_loss,
          hint="the actor climbs the critic: the loss is minus the critic's value of the actor's own action, "
               "averaged over the batch; the action must keep its gradient (no detach, no no_grad), and the "
               "critic is only read: no backward, no step, no freezing inside the function."),
    Check("ex4_noisy_action", "noisy_action", 3, _make_noisy_action,
          hint="Gaussian noise of std sigma in units of the action scale (half the range of each dimension), "
               "drawn like the action (same shape and dtype), added, and the sum clipped to the bounds."),
    Check("ex5_td3", "td3_target", 1, _make_td3_target,
          hint="the smaller of the two target critics, per sample, goes where the one target critic went in "
               "exercise 1; terminations, per-sample gamma and no gradient as there."),
    Check("ex5_td3", "smoothed_target_action", 2, _make_smoothing,
          hint="the noise is Gaussian with std policy_noise, clipped to +-noise_clip, both in units of the action "
               "scale, and only then added; the result is clipped to the bounds as well."),
    Check("ex6_run_td3", "run_td3", 5, _make_training, kind="training",
          hint="run_td3 is train_td3 with your five functions handed to it by keyword, and every keyword argument "
               "of run_td3 passed on: a piece left out, or a dropped dashboard/logger, is the usual mistake; if "
               "the return stays low, look at the logged critic loss and q_mean."),
    Check("ex7_concepts", "answered", 4, _make_answered,
          hint="each answer is one of the choices listed with its question, as a string."),
])
