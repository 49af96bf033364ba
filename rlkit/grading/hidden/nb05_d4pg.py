"""Hidden checks for 05_d4pg (instructor only; left out of the student release).

Inputs come from the grader's generator (random supports and distributions, random windows of steps with
ends anywhere inside them and junk after them, random sampling probabilities), and every expected value is
computed here independently: the projection atom by atom from its triangular-kernel form
m_i = sum_j p_j [1 - |Tz_j - z_i| / dz]_0^1 (which has no l == u special case to get wrong), the cross-entropy
and its gradient p - m in numpy, each window's return by walking its steps, and the weights from their
formula. Nothing is imported from the reference solutions.
"""

from __future__ import annotations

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
from rlkit.course.public.nb05_d4pg import HELPERS
from rlkit.grading.hidden import nb04_ddpg
from rlkit.grading.hidden.preset_training import preset_training

# ---------------------------------------------------------------- ex2: the projection


def _f32(x: Any) -> np.ndarray:
    """What the student's function receives: the case's numbers as float32."""
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def _support(rng: np.random.Generator, k: int | None = None) -> list[float]:
    k = int(rng.integers(5, 52)) if k is None else k
    v_min = float(rng.uniform(-200, 0))
    return np.linspace(v_min, v_min + float(rng.uniform(10, 300)), k).tolist()


def _projection_case(rng: np.random.Generator, kind: str) -> dict[str, Any]:
    b = int(rng.integers(6, 40))
    if kind == "on_atoms":  # integer grid, dz = 1, gamma = 1, integer rewards: every shifted atom is on an atom
        k = int(rng.integers(8, 30))
        v_min = float(rng.integers(-20, 0))
        support = (v_min + np.arange(k)).tolist()
        reward = rng.integers(-3, 4, b).astype(float)
        terminated = np.zeros(b)
        terminated[: max(1, b // 4)] = 1.0  # terminated rows with an integer reward inside the support
        reward[: max(1, b // 4)] = rng.integers(int(v_min) + 1, int(v_min) + k - 1, max(1, b // 4))
        discount: Any = 1.0
    else:
        support = _support(rng)
        lo, hi = support[0], support[-1]
        span = hi - lo
        reward = rng.uniform(lo - 0.3 * span, hi + 0.3 * span, b) if kind == "outside" else \
            rng.uniform(-0.2 * span, 0.2 * span, b)
        terminated = (rng.random(b) < (0.3 if kind != "outside" else 0.2)).astype(float)
        terminated[0], terminated[1] = 1.0, 0.0
        discount = (float(rng.uniform(0.9, 0.999)) ** rng.integers(1, 6, b).astype(float)).tolist() \
            if kind in ("per_sample", "outside") else float(rng.uniform(0.9, 0.999))
    k = len(support)
    probs = rng.dirichlet(np.full(k, float(rng.choice([0.3, 1.0, 5.0]))), b)
    return {"next_probs": probs.tolist(), "reward": np.asarray(reward).tolist(), "terminated": terminated.tolist(),
            "discount": discount, "support": support, "bool": bool(rng.random() < 0.5)}


def _ref_projection(case: dict[str, Any]) -> np.ndarray:
    """m_i = sum_j p_j * max(0, 1 - |clip(r + g (1 - d) z_j) - z_i| / dz), atom by atom."""
    z = _f32(case["support"])
    p, r, d = _f32(case["next_probs"]), _f32(case["reward"]), _f32(case["terminated"])
    g = np.broadcast_to(_f32(case["discount"]), r.shape)
    dz = (z[-1] - z[0]) / (len(z) - 1)
    m = np.zeros_like(p)
    for row in range(len(r)):
        for j in range(len(z)):
            tz = min(max(r[row] + (0.0 if d[row] else g[row]) * z[j], z[0]), z[-1])
            for i in range(len(z)):
                m[row, i] += p[row, j] * max(0.0, 1.0 - abs(tz - z[i]) / dz)
    return m


def _make_projection(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        n_cases = 3
        kinds = {"random": ["plain"] * n_cases, "outside": ["outside"] * n_cases, "on_atoms": ["on_atoms"] * n_cases,
                 "per_sample": ["per_sample"] * n_cases, "no_gradient": ["plain", "per_sample"]}[kind]
        cases = [_projection_case(rng, k) for k in kinds]
        probe = Probe(f"{HELPERS}.projection_outputs(projected_distribution, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(cases):
                return Outcome.failed("projected_distribution did not return one projection per call.")
            for i, (case, got) in enumerate(zip(cases, values)):
                want = _ref_projection(case)
                b, k = want.shape
                ended = int(np.sum(case["terminated"]))
                how = "per-sample discount" if np.ndim(case["discount"]) else f"discount {case['discount']:.4f}"
                label = (f"batch {i + 1}/{len(cases)} ({b} samples, {k} atoms on [{case['support'][0]:.1f}, "
                         f"{case['support'][-1]:.1f}], {ended} terminated, {how})")
                if tuple(got["shape"]) != (b, k):
                    return Outcome.failed(f"{label}: expected shape ({b}, {k}), got {tuple(got['shape'])}.")
                m = as_array(got["m"])
                if m is None or not np.allclose(m, want, atol=1e-4):
                    sums = np.zeros(b) if m is None else m.sum(1)
                    row = int(np.argmax(np.abs((m if m is not None else np.zeros_like(want)) - want).sum(1)))
                    why = ""
                    if m is not None and np.any(sums < 0.999):
                        why = (f" Row {int(np.argmin(sums))} sums to {sums.min():.4f}: mass was lost, as where a "
                               "shifted atom lands exactly on an atom (l == u) and both weights are 0.")
                    elif m is not None and case["terminated"][row]:
                        why = " That row is terminated: every atom moves to clip(r), with no discounted future."
                    return Outcome.failed(f"{label}: row {row} (r={case['reward'][row]:.3f}, terminated="
                                          f"{int(case['terminated'][row])}) differs from the projection by up to "
                                          f"{np.abs(m[row] - want[row]).max() if m is not None else float('nan'):.4f}."
                                          f"{why}")
                if kind == "no_gradient" and got["requires_grad"]:
                    return Outcome.failed(f"{label}: the values are right but the projection requires grad; the "
                                          "target must be detached.")
            return Outcome.passed(f"{len(cases)} batches match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex3: the critic loss


def _loss_case(rng: np.random.Generator, large: bool = False) -> dict[str, Any]:
    b, k = int(rng.integers(4, 30)), int(rng.integers(3, 52))
    logits = rng.normal(0, 40.0 if large else 2.0, (b, k))  # large: a naive log(softmax) underflows to -inf
    return {"logits": logits.tolist(), "target_probs": rng.dirichlet(np.ones(k), b).tolist()}


def _log_softmax(x: np.ndarray) -> np.ndarray:
    x = x - x.max(axis=1, keepdims=True)
    return x - np.log(np.exp(x).sum(axis=1, keepdims=True))


def _make_critic_loss(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        cases = [_loss_case(rng), _loss_case(rng), _loss_case(rng, large=True)]
        probe = Probe(f"{HELPERS}.critic_loss_outputs(categorical_critic_loss, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            for i, (case, got) in enumerate(zip(cases, values)):
                logits, m = _f32(case["logits"]), _f32(case["target_probs"])
                b, k = logits.shape
                label = f"batch {i + 1}/{len(cases)} ({b} samples, {k} atoms{', logits of scale 40' if i == 2 else ''})"
                if tuple(got["shape"]) != (b,):
                    return Outcome.failed(f"{label}: expected one loss per sample, shape ({b},), got "
                                          f"{tuple(got['shape'])}.")
                want = -(m * _log_softmax(logits)).sum(1)
                loss = as_array(got["loss"])
                if loss is None or not np.all(np.isfinite(loss)):
                    return Outcome.failed(f"{label}: the loss is not finite (take log_softmax of the logits, not "
                                          "the log of a softmax that underflowed to 0).")
                if kind == "value" and not np.allclose(loss, want, rtol=1e-4, atol=1e-4):
                    return Outcome.failed(f"{label}: expected the cross-entropy -sum_i m_i log softmax_i, e.g. "
                                          f"{want[0]:.4f} for sample 0, got {loss[0]:.4f}.")
                if kind == "gradient":
                    grad = as_array(got["logits_grad"])
                    p = np.exp(_log_softmax(logits))
                    if grad is None or not np.allclose(grad, p - m, atol=1e-4):
                        return Outcome.failed(f"{label}: the gradient with respect to the logits should be "
                                              "softmax(logits) - m.")
                    if got["target_grad"]:
                        return Outcome.failed(f"{label}: gradient flowed into the target; detach it.")
            return Outcome.passed(f"{len(cases)} batches match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex4: n-step returns


def _window_case(rng: np.random.Generator, kind: str) -> dict[str, Any]:
    rows, n = int(rng.integers(10, 60)), int(rng.integers(2, 8))
    rewards = rng.normal(0, 3, (rows, n))
    terminated = np.zeros((rows, n), dtype=bool)
    truncated = np.zeros((rows, n), dtype=bool)
    if kind != "no_end":
        ends = rng.integers(0, n, rows)
        has_end = rng.random(rows) < 0.7
        has_end[0] = True
        for i in np.flatnonzero(has_end):
            if kind == "terminated" or (kind == "truncated" and rng.random() < 0.3):
                terminated[i, ends[i]] = True
            else:
                truncated[i, ends[i]] = True
            after = np.arange(n) > ends[i]  # the next episode's steps: junk flags there must not count
            terminated[i] |= after & (rng.random(n) < 0.3)
            truncated[i] |= after & (rng.random(n) < 0.2)
    return {"rewards": rewards.tolist(), "terminated": terminated.astype(int).tolist(),
            "truncated": truncated.astype(int).tolist(), "gamma": float(rng.uniform(0.8, 0.999))}


def _walk(case: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each window's R, gamma^m and done by walking its steps until the first end."""
    g = float(case["gamma"])
    out = []
    for r, te, tr in zip(_f32(case["rewards"]), case["terminated"], case["truncated"]):
        total, m, done = 0.0, 0, 0.0
        for k in range(len(r)):
            total += g**k * r[k]
            m = k + 1
            if te[k] or tr[k]:
                done = float(te[k])
                break
        out.append((total, g**m, done))
    arr = np.array(out)
    return arr[:, 0], arr[:, 1], arr[:, 2]


def _make_n_step(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        cases = [_window_case(rng, kind) for _ in range(3)]
        probe = Probe(f"{HELPERS}.n_step_outputs(n_step_return, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            for i, (case, got) in enumerate(zip(cases, values)):
                rows, n = np.shape(case["rewards"])
                label = f"windows {i + 1}/{len(cases)} ({rows} windows of n={n}, gamma {case['gamma']:.4f})"
                if any(tuple(s) != (rows,) for s in got["shapes"]):
                    return Outcome.failed(f"{label}: R, discount and done must each have shape ({rows},), got "
                                          f"{got['shapes']}.")
                for key, want in zip(("R", "discount", "done"), _walk(case)):
                    value = as_array(got[key])
                    if value is None or not np.allclose(value, want, rtol=1e-4, atol=1e-4):
                        row = int(np.argmax(np.abs((value if value is not None else np.zeros(rows)) - want)))
                        te, tr = case["terminated"][row], case["truncated"][row]
                        return Outcome.failed(
                            f"{label}: window {row} (terminated flags {te}, truncated flags {tr}): expected {key} = "
                            f"{want[row]:.4f}, got {'non-numbers' if value is None else f'{value[row]:.4f}'}. The "
                            "window stops at its first end; what follows belongs to the next episode.")
            return Outcome.passed(f"{len(cases)} sets of windows match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex5: importance weights


def _make_weights(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        cases = []
        for _ in range(3):
            size = int(rng.integers(50, 10**5))
            probs = rng.dirichlet(np.full(size if size < 200 else 200, 0.5))[: int(rng.integers(8, 64))]
            beta = float(rng.uniform(0.3, 1.0)) if kind == "formula" else float(rng.choice([0.0, 1.0]))
            cases.append({"probabilities": probs.tolist(), "size": size, "beta": beta})
        probe = Probe(f"{HELPERS}.weights_outputs(importance_weights, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            for i, (case, got) in enumerate(zip(cases, results[0].value)):
                p = np.asarray(case["probabilities"], dtype=np.float64)
                raw = (case["size"] * p) ** -case["beta"]
                want = raw / raw.max()
                w = as_array(got["w"])
                label = f"batch {i + 1}/{len(cases)} ({len(p)} samples, N = {case['size']}, beta {case['beta']:.3f})"
                if w is None or tuple(got["shape"]) != (len(p),):
                    return Outcome.failed(f"{label}: expected shape ({len(p)},), got {tuple(got['shape'])}.")
                if not np.allclose(w, want, rtol=1e-4, atol=1e-6):
                    why = (" They are not divided by their maximum." if np.allclose(w, raw, rtol=1e-4) else "")
                    return Outcome.failed(f"{label}: expected (N P(i))^-beta / max, e.g. {want[0]:.5f} for sample 0, "
                                          f"got {w[0]:.5f}.{why}")
            return Outcome.passed(f"{len(cases)} batches match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex6: D4PG trained with the student's functions

THRESHOLD = -200.0
REFERENCE_CURVE = "curves/d4pg-ablation_Pendulum-v1.csv"

# The grader trains, in kernels of its own, D4PG with the student's six functions: the Pendulum preset (51 atoms,
# 5-step returns, uniform replay), each seed stopped once an evaluation reaches the bar.
_make_training = preset_training("d4pg", "Pendulum-v1", THRESHOLD, REFERENCE_CURVE, "run_d4pg")


# ---------------------------------------------------------------- ex7: concepts

CONCEPTS = {  # question -> (answer, why)
    "q1": ("none", "with l == u both weights (u - b) and (b - l) are 0, so the classic C51 code drops all of that "
                   "atom's probability; the fix gives the lower atom weight 1 there."),
    "q2": ("two-hot-at-reward", "a terminated transition has no future: every atom moves to clip(R), so the "
                                "target is a one-hot at R, or a two-hot on the atoms either side of it."),
    "q3": ("behaviour", "the rewards after the first step come from the actions the behaviour policy took, so "
                        "without an off-policy correction the n-step part estimates the behaviour policy's "
                        "value (D4PG accepts that bias for the faster propagation)."),
    "q4": ("unbiased", "prioritized sampling changes the distribution the expectation is taken under; only at "
                       "beta = 1 do the weights undo that bias exactly, which matters most as training converges."),
    "q5": ("2", "collection is CPU-bound: two cores run at most two busy processes at once, so a third actor "
                "only shares the same two cores."),
}


SUITE = Suite("05_d4pg", [
    *nb04_ddpg.your_ddpg_checks("ex1_your_ddpg"),
    Check("ex2_projection", "projection_random", 1, _make_projection("random")),
    Check("ex2_projection", "projection_outside_support", 1, _make_projection("outside")),
    Check("ex2_projection", "projection_on_atoms", 1, _make_projection("on_atoms")),
    Check("ex2_projection", "projection_per_sample_discount", 1, _make_projection("per_sample")),
    Check("ex2_projection", "projection_no_gradient", 1, _make_projection("no_gradient")),
    Check("ex3_critic_loss", "critic_loss_value", 1, _make_critic_loss("value")),
    Check("ex3_critic_loss", "critic_loss_gradient", 1, _make_critic_loss("gradient")),
    Check("ex4_n_step", "n_step_no_end", 1, _make_n_step("no_end")),
    Check("ex4_n_step", "n_step_terminations", 1, _make_n_step("terminated")),
    Check("ex4_n_step", "n_step_truncations", 1, _make_n_step("truncated")),
    Check("ex5_per", "weights_formula", 1, _make_weights("formula")),
    Check("ex5_per", "weights_beta_0_and_1", 1, _make_weights("extremes")),
    Check("ex6_run_d4pg", "d4pg_pendulum", 5, _make_training, kind="training", timeout_s=300),
    *[Check("ex7_concepts", q, 1, answers_check("CONCEPTS", q, a, why)) for q, (a, why) in CONCEPTS.items()],
])
