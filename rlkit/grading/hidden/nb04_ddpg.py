"""Hidden checks for 04_ddpg (instructor only; left out of the student release).

Inputs come from the grader's generator (random batches, random networks, random bounds, evaluation
seeds), and every expected value is computed here independently: element-wise loops over the target
formulas, the Polyak formula array by array, a numpy forward pass of the actor and the critic with the
gradient taken by torch on a functional copy of those nets written here, the exact moments of a clipped
Gaussian, and the grader's own evaluation of the trained policy. Nothing is imported from the reference
solutions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from rlkit.budget import Budget
from rlkit.course.exercise import (
    Check,
    Outcome,
    Probe,
    ProbeResult,
    Suite,
    all_of,
    answers_check,
    as_array,
)
from rlkit.course.public.nb04_ddpg import HELPERS, repeated
from rlkit.grading.hidden.preset_training import preset_training

# ---------------------------------------------------------------- ex1 and ex5: the targets


def _target_case(rng: np.random.Generator, *, p_term: float = 0.3, per_sample: bool = False,
                 twin: bool = False, n: int | None = None) -> dict[str, Any]:
    n = int(rng.integers(8, 48)) if n is None else n
    terminated = (rng.random(n) < p_term).astype(float)
    if 0 < p_term < 1:  # both kinds of row in every batch
        terminated[0], terminated[1] = 1.0, 0.0
    case: dict[str, Any] = {"reward": rng.normal(0, 2, n), "terminated": terminated,
                            "next_q": rng.normal(0, 10, n)}
    if twin:
        case["next_q2"] = case["next_q"] + rng.normal(0, 3, n)
    if per_sample:  # an n-step transition of m steps carries gamma^m
        case["gamma"] = float(rng.uniform(0.9, 0.999)) ** rng.integers(1, 6, n).astype(float)
    else:
        case["gamma"] = float(rng.uniform(0.9, 0.999))
    return case


def _f32(x: Any) -> np.ndarray:
    """What the student's function receives: the case's numbers as float32."""
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def _ref_target(case: dict[str, Any]) -> np.ndarray:
    """y_i = r_i + gamma_i (1 - d_i) next_q_i (twin: the smaller of the two next_q), sample by sample."""
    r, d, q1 = _f32(case["reward"]), _f32(case["terminated"]), _f32(case["next_q"])
    q2 = _f32(case["next_q2"]) if "next_q2" in case else None
    g = np.broadcast_to(_f32(case["gamma"]), r.shape)
    y = np.zeros(len(r))
    for i in range(len(r)):
        future = q1[i] if q2 is None else (q1[i] if q1[i] < q2[i] else q2[i])
        y[i] = r[i] if d[i] else r[i] + g[i] * future
    return y


def _target_problem(case: dict[str, Any], got: dict[str, Any], label: str, name: str,
                    check_grad: bool = False) -> str | None:
    want = _ref_target(case)
    n = len(want)
    shape = tuple(got["shape"])
    if shape != (n,):
        extra = (" (a (B, 1) and a (B,) tensor broadcast to (B, B): keep every input of shape (B,))"
                 if shape == (n, n) else " (squeeze the last dimension)" if shape == (n, 1) else "")
        return f"{label}: expected shape ({n},), got {shape}{extra}."
    y = as_array(got["y"])
    if y is None or not np.allclose(y, want, rtol=1e-5, atol=1e-4):
        r, d, q1 = _f32(case["reward"]), _f32(case["terminated"]) > 0, _f32(case["next_q"])
        g = np.broadcast_to(_f32(case["gamma"]), r.shape)
        future = q1 if "next_q2" not in case else np.minimum(q1, _f32(case["next_q2"]))
        why = ""
        if y is not None and d.any() and np.allclose(y[d], (r + g * future)[d], rtol=1e-5, atol=1e-4):
            why = " On terminated rows it bootstraps: a terminal state has no future, y = r there."
        elif y is not None and "next_q2" in case:
            for other, what in ((np.maximum(q1, _f32(case["next_q2"])), "the larger"),
                                ((q1 + _f32(case["next_q2"])) / 2, "the mean"), (q1, "Q1' alone")):
                if np.allclose(y, np.where(d, r, r + g * other), rtol=1e-5, atol=1e-4):
                    why = f" It bootstraps from {what} of the two target critics, not the smaller."
        i = int(np.argmax(np.abs((y if y is not None else np.zeros(n)) - want)))
        return (f"{label}: e.g. row {i} (r={r[i]:.3f}, terminated={int(d[i])}, gamma={g[i]:.4f}): expected "
                f"{want[i]:.4f}, got {'non-numbers' if y is None else f'{y[i]:.4f}'}.{why}")
    if check_grad and got["requires_grad"]:
        return (f"{label}: the values are right but the returned target requires grad; it must be a constant "
                f"for the critic's regression ({name} returns it detached).")
    return None


def _make_targets(kind: str, twin: bool = False):
    name = "td3_target" if twin else "critic_target"

    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        if kind == "random":
            cases = [_target_case(rng, twin=twin) for _ in range(5)]
        elif kind == "per_sample":
            cases = [_target_case(rng, per_sample=True, twin=twin) for _ in range(4)]
        elif kind == "terminated":
            cases = [_target_case(rng, p_term=1.0, twin=twin), _target_case(rng, p_term=0.0, twin=twin),
                     {**_target_case(rng, twin=twin), "bool": True},
                     {**_target_case(rng, per_sample=True, twin=twin), "bool": True}]
        elif kind == "no_gradient":
            cases = [_target_case(rng, p_term=0.0, twin=twin), _target_case(rng, p_term=0.0, per_sample=True,
                                                                            twin=twin)]
        else:  # td3: everything at once
            cases = [_target_case(rng, twin=True), _target_case(rng, per_sample=True, twin=True),
                     {**_target_case(rng, per_sample=True, twin=True), "bool": True}]
        twin_arg = ", twin=True" if twin else ""
        probe = Probe(f"{HELPERS}.target_outputs({name}, inputs['cases']{twin_arg})", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(cases):
                return Outcome.failed(f"{name} did not return one target per call.")
            for i, (case, got) in enumerate(zip(cases, values)):
                n = len(case["reward"])
                how = ("per-sample gamma" if np.ndim(case["gamma"]) else f"gamma={case['gamma']:.4f}")
                flags = "bool" if case.get("bool") else "0/1"
                ended = int(np.sum(case["terminated"]))
                label = f"batch {i + 1}/{len(cases)} ({n} samples, {ended} terminated ({flags} flags), {how})"
                problem = _target_problem(case, got, label, name, check_grad=kind in ("no_gradient", "td3"))
                if problem:
                    return Outcome.failed(problem)
            return Outcome.passed(f"{len(cases)} batches match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex2: Polyak averaging


def _polyak_case(rng: np.random.Generator, tau: float, target_requires_grad: bool = False) -> dict[str, Any]:
    sizes = [int(rng.integers(2, 6)), *[int(h) for h in rng.choice([4, 8, 16], int(rng.integers(1, 3)))],
             int(rng.integers(1, 4))]
    shapes = [s for j in range(len(sizes) - 1) for s in ((sizes[j + 1], sizes[j]), (sizes[j + 1],))]
    return {"sizes": sizes, "tau": float(tau), "target_requires_grad": target_requires_grad,
            "target": [rng.normal(0, 1, s) for s in shapes], "online": [rng.normal(0, 1, s) for s in shapes]}


def _make_polyak(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        if kind == "formula":
            cases = [_polyak_case(rng, tau) for tau in (0.005, 0.05, 0.3, float(rng.uniform(0.01, 0.99)))]
        elif kind == "extremes":
            cases = [_polyak_case(rng, 0.0), _polyak_case(rng, 1.0)]
        else:  # in place, without gradient tracking, for frozen and for trainable target nets
            cases = [_polyak_case(rng, float(rng.uniform(0.05, 0.5))),
                     _polyak_case(rng, float(rng.uniform(0.05, 0.5)), target_requires_grad=True)]
        probe = Probe(f"{HELPERS}.polyak_outputs(polyak_update, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(cases):
                return Outcome.failed("polyak_update did not run once per pair of nets.")
            for i, (case, got) in enumerate(zip(cases, values)):
                tau = case["tau"]
                label = f"nets {i + 1}/{len(cases)} (sizes {case['sizes']}, tau={tau:.4g})"
                online = [_f32(a) for a in case["online"]]
                before = [_f32(a) for a in case["target"]]
                if got["online_changed"] or got["online_grads"]:
                    return Outcome.failed(f"{label}: the online net changed (or got gradients); only the target "
                                          "moves, toward the online net.")
                after = [as_array(a) for a in got["target"]]
                if any(a is None for a in after) or [a.shape for a in after] != [b.shape for b in before]:
                    return Outcome.failed(f"{label}: the target's parameters lost their shapes.")
                if kind == "in_place":
                    if not got["same_tensors"]:
                        return Outcome.failed(f"{label}: the target's parameter tensors were replaced; change them "
                                              "in place (the trainer holds the target net, not your copy).")
                    if got["history"] or got["requires_grad_changed"]:
                        grad = "requiring" if case["target_requires_grad"] else "frozen (requires_grad False)"
                        return Outcome.failed(f"{label}, target parameters {grad}: the update was recorded by "
                                              "autograd (a history on the target's parameters, or a changed "
                                              "requires_grad); update under torch.no_grad().")
                    for a, b, o in zip(after, before, online):  # moved toward the online net, not past it
                        lo, hi = np.minimum(b, o) - 1e-5, np.maximum(b, o) + 1e-5
                        if not np.all((a >= lo) & (a <= hi)):
                            return Outcome.failed(f"{label}: the target left the segment between its old value "
                                                  "and the online net's.")
                    if all(np.allclose(a, b, atol=1e-7) for a, b in zip(after, before)):
                        return Outcome.failed(f"{label}: the target did not move.")
                    continue
                want = [tau * o + (1.0 - tau) * b for o, b in zip(online, before)]  # theta' <- tau theta + ...
                if not all(np.allclose(a, w, rtol=1e-5, atol=1e-6) for a, w in zip(after, want)):
                    swapped = [(1.0 - tau) * o + tau * b for o, b in zip(online, before)]
                    why = (" That is (1 - tau) theta + tau theta': tau is the weight of the online net."
                           if tau not in (0.0, 1.0) and all(np.allclose(a, s, rtol=1e-5, atol=1e-6)
                                                             for a, s in zip(after, swapped)) else "")
                    k = next(j for j, (a, w) in enumerate(zip(after, want)) if not np.allclose(a, w, rtol=1e-5,
                                                                                             atol=1e-6))
                    return Outcome.failed(f"{label}: parameter tensor {k} should be tau * online + (1 - tau) * "
                                          f"target, e.g. {np.round(want[k].reshape(-1)[:3], 4).tolist()}, got "
                                          f"{np.round(after[k].reshape(-1)[:3], 4).tolist()}.{why}")
            return Outcome.passed(f"{len(cases)} pairs of nets match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex3: the actor loss


def _actor_case(rng: np.random.Generator) -> dict[str, Any]:
    obs_dim, act_dim, h = int(rng.integers(2, 5)), int(rng.integers(1, 3)), int(rng.choice([4, 8]))
    n = int(rng.integers(8, 40))

    def layers(sizes: list[int], std: float) -> list[np.ndarray]:
        return [a for j in range(len(sizes) - 1)
                for a in (rng.normal(0, std, (sizes[j + 1], sizes[j])), rng.normal(0, 0.3, sizes[j + 1]))]

    return {"obs_dim": obs_dim, "act_dim": act_dim, "hidden": [h], "act_limit": float(rng.uniform(0.5, 3.0)),
            "lr": 0.02, "actor": layers([obs_dim, h, act_dim], 0.8), "critic": layers([obs_dim + act_dim, h, 1], 0.8),
            "obs": rng.normal(0, 1, (n, obs_dim))}


def _net_forward(params: list[Any], x: Any, lib: Any) -> Any:
    """tanh hidden layers, linear output: the rlkit MLP with Tanh activations, written out."""
    for j in range(0, len(params), 2):
        w, b = params[j], params[j + 1]
        x = x @ w.T + b
        if j + 2 < len(params):
            x = lib.tanh(x)
    return x


def _ref_actor(case: dict[str, Any]) -> tuple[float, list[np.ndarray]]:
    """-mean Q(s, mu(s)) in numpy, and its gradient in the actor's parameters from torch on these formulas."""
    obs = _f32(case["obs"])
    limit = float(np.float32(case["act_limit"]))
    actor = [_f32(a) for a in case["actor"]]
    critic = [_f32(a) for a in case["critic"]]
    mu = limit * np.tanh(_net_forward(actor, obs, np))
    q = _net_forward(critic, np.concatenate([obs, mu], axis=1), np)[:, 0]
    loss = -float(q.mean())
    params = [torch.tensor(a, dtype=torch.float64, requires_grad=True) for a in actor]
    obs_t = torch.tensor(obs, dtype=torch.float64)
    mu_t = limit * torch.tanh(_net_forward(params, obs_t, torch))
    q_t = _net_forward([torch.tensor(a, dtype=torch.float64) for a in critic], torch.cat([obs_t, mu_t], 1), torch)
    grads = torch.autograd.grad(-q_t.mean(), params)
    return loss, [g.numpy() for g in grads]


def _make_actor_loss(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        cases = [_actor_case(rng) for _ in range(4)]
        probe = Probe(f"{HELPERS}.actor_loss_outputs(actor_loss, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(cases):
                return Outcome.failed("actor_loss did not return one loss per call.")
            for i, (case, got) in enumerate(zip(cases, values)):
                want, want_grads = _ref_actor(case)
                label = (f"case {i + 1}/{len(cases)} ({len(case['obs'])} states, obs_dim {case['obs_dim']}, act_dim "
                         f"{case['act_dim']}, act_limit {case['act_limit']:.2f})")
                right = math.isclose(got["loss"], want, rel_tol=1e-4, abs_tol=1e-5)
                if kind == "value" and not right:
                    why = (" That is +Q: the loss is minimized, so it must be minus the value."
                           if math.isclose(got["loss"], -want, rel_tol=1e-4, abs_tol=1e-5) else "")
                    return Outcome.failed(f"{label}: expected -mean Q(s, mu(s)) = {want:.6f}, got "
                                          f"{got['loss']:.6f}.{why}")
                if kind == "gradient":
                    grads = got["actor_grads"]
                    if not got["requires_grad"] or grads is None or any(g is None for g in grads):
                        return Outcome.failed(f"{label}: the loss carries no gradient to (all of) the actor's "
                                              "parameters (a detached action, or no_grad?).")
                    arrays = [as_array(g) for g in grads]
                    if any(a is None or a.shape != w.shape or not np.allclose(a, w, rtol=1e-3, atol=1e-6)
                           for a, w in zip(arrays, want_grads)):
                        return Outcome.failed(f"{label}: the gradient with respect to the actor's parameters is not "
                                              "that of -mean Q(s, mu(s)) (it must flow from the critic through "
                                              "the action into the actor).")
                    if not got["q_after"] > got["q_before"]:
                        return Outcome.failed(f"{label}: a small SGD step on the loss lowered Q(s, mu(s)).")
                if kind == "critic":
                    if got["critic_changed_by_call"] or got["critic_frozen_by_call"]:
                        return Outcome.failed(f"{label}: the call changed the critic (its parameters or their "
                                              "requires_grad, which would stop it from learning); only read it.")
                    if got["backward_called"]:
                        return Outcome.failed(f"{label}: gradients existed when actor_loss returned; the trainer "
                                              "calls backward and steps the actor's optimizer itself.")
                    if got["critic_changed_by_step"]:
                        return Outcome.failed(f"{label}: an optimizer over the actor's parameters moved the critic.")
                    if not right:
                        return Outcome.failed(f"{label}: the critic is left alone, but the loss is not -mean "
                                              "Q(s, mu(s)).")
            return Outcome.passed(f"{len(cases)} cases match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex4 and ex5: noisy actions

N = 3000


def _noise_case(rng: np.random.Generator, kind: str) -> list[dict[str, Any]]:
    seed = int(rng.integers(10**6))
    if kind == "bounds":  # actions on and near the bounds, large sigma: the clip must hold everywhere
        limit = float(rng.choice([1.0, 2.0, 3.0]))
        rows = repeated([limit], N // 3) + repeated([-limit + 0.01 * limit], N // 3) + repeated([0.0], N // 3)
        return [{"action": rows, "sigma": float(rng.uniform(1.0, 2.0)), "low": [-limit], "high": [limit],
                 "seed": seed},
                {"action": rows, "sigma": float(rng.uniform(0.5, 1.0)), "low": -limit, "high": limit,
                 "float_bounds": True, "seed": seed + 1}]
    if kind == "std":  # far from the bounds: the noise's std and mean can be read off
        out = []
        for sigma, limit in ((0.1, 1.0), (float(rng.uniform(0.05, 0.3)), float(rng.uniform(0.3, 3.0)))):
            out.append({"action": repeated([0.0, 0.0], N), "sigma": sigma, "low": [-limit, -2 * limit],
                        "high": [limit, 2 * limit], "seed": seed})
            seed += 1
        return out
    # per-dimension asymmetric bounds: scale = (high - low) / 2 per dimension
    low = np.array([-1.0, 0.0, -3.0]) + rng.uniform(-0.5, 0.5, 3)
    high = low + np.array([2.0, 4.0, 1.0]) * rng.uniform(0.8, 1.2, 3)
    centre = (low + high) / 2
    near_low = low + 0.02 * (high - low)
    return [{"action": repeated(centre.tolist(), N) + repeated(near_low.tolist(), N // 2),
             "sigma": float(rng.uniform(0.1, 0.25)), "low": low.tolist(), "high": high.tolist(), "seed": seed}]


def _bounds_problem(out: np.ndarray, low: np.ndarray, high: np.ndarray, label: str) -> str | None:
    below, above = out < low - 1e-5, out > high + 1e-5
    if below.any() or above.any():
        worst = float(np.max(np.maximum(low - out, out - high)))
        return f"{label}: actions leave the bounds by up to {worst:.3f}; clip the noisy action to [low, high]."
    return None


def _make_noisy(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        cases = _noise_case(rng, kind)
        probe = Probe(f"{HELPERS}.action_outputs(noisy_action, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(cases):
                return Outcome.failed("noisy_action did not return one batch per call.")
            for i, (case, got) in enumerate(zip(cases, values)):
                action = np.asarray(case["action"], dtype=float)
                low = np.broadcast_to(np.asarray(case["low"], dtype=float), action.shape[1:])
                high = np.broadcast_to(np.asarray(case["high"], dtype=float), action.shape[1:])
                scale = (high - low) / 2
                out = as_array(got["out"])
                bounds = "Python floats" if case.get("float_bounds") else "tensors"
                label = (f"call {i + 1}/{len(cases)} (sigma={case['sigma']:.3f}, low={np.round(low, 3).tolist()}, "
                         f"high={np.round(high, 3).tolist()} as {bounds})")
                if out is None or out.shape != action.shape:
                    return Outcome.failed(f"{label}: expected an output of shape {action.shape}, got "
                                          f"{None if out is None else out.shape}.")
                problem = _bounds_problem(out, low, high, label)
                if problem:
                    return Outcome.failed(problem)
                margin = 3 * case["sigma"] * scale
                inside = np.all((action > low + margin) & (action < high - margin), axis=1)
                if kind == "bounds":  # the rows at 0 must still be noisy
                    centre = out[np.all(action == 0.0, axis=1)]
                    if centre.size and centre.std() < 0.1 * case["sigma"] * scale.min():
                        return Outcome.failed(f"{label}: the actions are not noisy.")
                    continue
                noise = out[inside] - action[inside]
                want_std = case["sigma"] * scale
                std = noise.std(axis=0)
                if not np.allclose(std, want_std, rtol=0.08):
                    return Outcome.failed(f"{label}: far from the bounds the noise should have std sigma * scale = "
                                          f"{np.round(want_std, 4).tolist()} per dimension, got "
                                          f"{np.round(std, 4).tolist()} (scale = (high - low) / 2).")
                se = want_std / math.sqrt(len(noise))
                if np.any(np.abs(noise.mean(axis=0)) > 5 * se + 1e-6):
                    return Outcome.failed(f"{label}: the noise has mean {np.round(noise.mean(axis=0), 4).tolist()}; "
                                          "it should be centred on the action.")
                if kind == "asymmetric":  # 2 % of the range above each lower bound: about 40 % land on it
                    at_low = np.mean(np.abs(out[~inside] - low) < 1e-5, axis=0)
                    if np.any(at_low < 0.2):
                        return Outcome.failed(f"{label}: started 2 % of the range above each lower bound, "
                                              f"{np.round(100 * at_low, 1).tolist()} % of the actions end on it; "
                                              "clip each dimension to its own bounds.")
            return Outcome.passed(f"{len(cases)} batches in bounds with the right noise")

        return [probe], verify

    return make


def _clipped_normal(k: float) -> tuple[float, float]:
    """For Z ~ N(0, 1) clipped to [-k, k]: P(|Z| >= k) and E[clip(Z)^2] (the mean is 0 by symmetry)."""
    phi = math.exp(-0.5 * k * k) / math.sqrt(2 * math.pi)
    tail = 0.5 * math.erfc(k / math.sqrt(2))  # P(Z > k)
    inner = (1.0 - 2 * tail) - 2 * k * phi  # E[Z^2; |Z| < k]
    return 2 * tail, inner + 2 * k * k * tail


def _make_smoothing(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        seed = int(rng.integers(10**6))
        low = np.array([-1.0, -0.5]) + rng.uniform(-0.3, 0.3, 2)
        high = low + np.array([2.0, 3.0]) * rng.uniform(0.8, 1.2, 2)
        centre = ((low + high) / 2).tolist()
        if kind == "noise_clip":
            cases = [{"action": repeated(centre, N), "sigma": sigma, "noise_clip": clip, "low": low.tolist(),
                      "high": high.tolist(), "seed": seed + j}
                     for j, (sigma, clip) in enumerate(((0.2, 0.5), (1.0, float(rng.uniform(0.2, 0.3))),
                                                        (float(rng.uniform(0.3, 0.5)), 0.5)))]
        else:  # target actions on and near the bounds
            rows = repeated(high.tolist(), N // 2) + repeated((low + 0.05 * (high - low)).tolist(), N // 2)
            cases = [{"action": rows, "sigma": 0.3, "noise_clip": 0.5, "low": low.tolist(), "high": high.tolist(),
                      "seed": seed},
                     {"action": rows, "sigma": 0.2, "noise_clip": 0.5, "low": -1.0, "high": 1.0,
                      "float_bounds": True, "seed": seed + 1}]
            cases[1]["action"] = repeated([1.0, 1.0], N // 2) + repeated([-0.95, -0.95], N // 2)
        probe = Probe(f"{HELPERS}.action_outputs(smoothed_target_action, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(cases):
                return Outcome.failed("smoothed_target_action did not return one batch per call.")
            for i, (case, got) in enumerate(zip(cases, values)):
                action = np.asarray(case["action"], dtype=float)
                lo = np.broadcast_to(np.asarray(case["low"], dtype=float), action.shape[1:])
                hi = np.broadcast_to(np.asarray(case["high"], dtype=float), action.shape[1:])
                scale = (hi - lo) / 2
                sigma, clip = case["sigma"], case["noise_clip"]
                label = (f"call {i + 1}/{len(cases)} (policy_noise={sigma:.3f}, noise_clip={clip:.3f}, "
                         f"low={np.round(lo, 3).tolist()}, high={np.round(hi, 3).tolist()})")
                out = as_array(got["out"])
                if out is None or out.shape != action.shape:
                    return Outcome.failed(f"{label}: expected an output of shape {action.shape}.")
                problem = _bounds_problem(out, lo, hi, label)
                if problem:
                    return Outcome.failed(problem)
                noise = (out - action) / scale  # in units of the action scale
                if np.any(np.abs(noise) > clip + 1e-4):
                    return Outcome.failed(f"{label}: the smoothing moved an action by {np.abs(noise).max():.3f} "
                                          f"action scales; the noise is clipped to +-noise_clip = {clip:.3f} scales.")
                if kind == "bounds":
                    if np.all(np.abs(noise) < 1e-6):
                        return Outcome.failed(f"{label}: no smoothing noise at all.")
                    continue
                on_edge, second = _clipped_normal(clip / sigma)
                frac = np.mean(np.abs(np.abs(noise) - clip) < 1e-4, axis=0)
                if np.any(np.abs(frac - on_edge) > 0.04):
                    return Outcome.failed(f"{label}: {np.round(100 * frac, 1).tolist()} % of the noise sits on the "
                                          f"clip edges; a N(0, policy_noise^2) noise clipped at noise_clip puts "
                                          f"{100 * on_edge:.1f} % there (its std is policy_noise in action scales).")
                want_std = sigma * math.sqrt(second)
                if not np.allclose(noise.std(axis=0), want_std, rtol=0.08):
                    return Outcome.failed(f"{label}: the clipped noise should have std {want_std:.4f} action scales, "
                                          f"got {np.round(noise.std(axis=0), 4).tolist()}.")
                if np.any(np.abs(noise.mean(axis=0)) > 5 * want_std / math.sqrt(len(noise))):
                    return Outcome.failed(f"{label}: the smoothing noise is not centred on 0.")
            return Outcome.passed(f"{len(cases)} batches match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex6: TD3 trained with the student's functions

THRESHOLD = -200.0
REFERENCE_CURVE = "curves/td3_Pendulum-v1.csv"

# The grader trains, in kernels of its own, TD3 with the student's functions (td3_target may use critic_target:
# the pieces bring it along): the Pendulum preset, each seed stopped once an evaluation reaches the bar.
_make_training = preset_training("td3", "Pendulum-v1", THRESHOLD, REFERENCE_CURVE, "run_td3")


# ---------------------------------------------------------------- ex7: concepts

CONCEPTS = {  # question -> (answer, why)
    "q1": ("bootstrap", "a time limit is not part of the MDP: the state still has a future, so the target keeps "
                        "gamma Q'(s', mu'(s')) with s' the true final observation (only terminated drops it)."),
    "q2": ("down", "the minimum of two estimates with independent zero-mean errors is below their mean in "
                   "expectation (E[min] <= min E), so clipped double-Q trades DDPG's overestimation for a slight "
                   "underestimation, which the actor cannot exploit."),
    "q3": ("target-smoothing", "noise on the target action makes the target an average of Q' over a small "
                               "neighbourhood of actions, so a narrow spurious peak of the critic cannot be "
                               "bootstrapped from."),
    "q4": ("200", "each update keeps (1 - tau) of the old gap, so after n updates (1 - tau)^n is left: "
                  "0.995^200 = 0.37, about e^-1; the target averages the online net over ~1/tau = 200 updates."),
}


def your_ddpg_checks(exercise: str) -> list[Check]:
    """This notebook's hidden checks of the three pieces D4PG reuses, one point each, for notebook 05's "your
    DDPG pieces from notebook 04" exercise."""
    return [
        Check(exercise, "ddpg_actor_loss", 1, all_of(_make_actor_loss("value"), _make_actor_loss("gradient"),
                                                     _make_actor_loss("critic"))),
        Check(exercise, "ddpg_polyak", 1, all_of(_make_polyak("formula"), _make_polyak("extremes"),
                                                 _make_polyak("in_place"))),
        Check(exercise, "ddpg_noisy_action", 1, all_of(_make_noisy("bounds"), _make_noisy("std"),
                                                       _make_noisy("asymmetric"))),
    ]


SUITE = Suite("04_ddpg", [
    Check("ex1_critic_target", "critic_target_random", 1, _make_targets("random")),
    Check("ex1_critic_target", "critic_target_per_sample_gamma", 1, _make_targets("per_sample")),
    Check("ex1_critic_target", "critic_target_terminated_rows", 1, _make_targets("terminated")),
    Check("ex1_critic_target", "critic_target_no_gradient", 1, _make_targets("no_gradient")),
    Check("ex2_polyak", "polyak_formula", 1, _make_polyak("formula")),
    Check("ex2_polyak", "polyak_tau_0_and_1", 1, _make_polyak("extremes")),
    Check("ex2_polyak", "polyak_in_place_no_grad", 1, _make_polyak("in_place")),
    Check("ex3_actor_loss", "actor_loss_value", 1, _make_actor_loss("value")),
    Check("ex3_actor_loss", "actor_loss_gradient", 1, _make_actor_loss("gradient")),
    Check("ex3_actor_loss", "actor_loss_leaves_critic", 1, _make_actor_loss("critic")),
    Check("ex4_noisy_action", "noisy_action_bounds", 1, _make_noisy("bounds")),
    Check("ex4_noisy_action", "noisy_action_std", 1, _make_noisy("std")),
    Check("ex4_noisy_action", "noisy_action_asymmetric_bounds", 1, _make_noisy("asymmetric")),
    Check("ex5_td3", "td3_target", 1, _make_targets("td3", twin=True)),
    Check("ex5_td3", "smoothing_noise_clip", 1, _make_smoothing("noise_clip")),
    Check("ex5_td3", "smoothing_bounds", 1, _make_smoothing("bounds")),
    Check("ex6_run_td3", "td3_pendulum", 5, _make_training, kind="training", timeout_s=300),
    *[Check("ex7_concepts", q, 1, answers_check("CONCEPTS", q, a, why)) for q, (a, why) in CONCEPTS.items()],
])
