"""Hidden checks for 07_amp (instructor only; left out of the student release).

Exercise 1 reuses notebook 03's and notebook 09's hidden checks (the student's PPO pieces, 48-D observation and
tracking terms, on fresh random inputs and Go2 states). Everything else comes from the grader's generator
and every expected value is computed here independently, in numpy: the AMP features of random Go2 states
(level, yawed and arbitrarily oriented trunks at random positions, feet placed around them) through a rotation
matrix built here from the quaternion, never rlkit's ``quat_rotate_inverse``; the LSGAN loss and its gradient
on random scores (equal and unequal batch sizes); the input gradient of each discriminator in closed form (w
for a linear one, W1^T (w2 (1 - h^2)) for a Tanh net with one hidden layer, S x for D(x) = x^T A x / 2, S the
symmetric part of A), the penalty (w_gp / 2) E ||grad||^2 and the gradient it gives their weights (w_gp w;
w_gp mean_i d_i (W1 W1^T (w2 d_i)) for w2, d_i = 1 - h_i^2; w_gp (S C + C S) / 2 for A, C = E x x^T); the
clipped style reward; the weighted sum of task and style. Nothing is imported from the reference solutions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Check, Outcome, Probe, ProbeResult, Suite, all_of, answers_check, as_array
from rlkit.course.public.nb07_amp import (
    HELPERS,
    describe_value,
    loss_problem,
    observation_problem,
    penalty_error,
    per_sample_problem,
    state_problem,
)
from rlkit.grading.hidden import nb03_ppo as ppo_checks
from rlkit.grading.hidden.amp_training import amp_training_check as _make_training
from rlkit.grading.hidden.nb09_go2_lab import _make_observation as _go2_observation
from rlkit.grading.hidden.nb09_go2_lab import _make_term as _go2_term

# ---------------------------------------------------------------- independent numpy math


def _f32(x: Any) -> np.ndarray:
    """What the student's function receives: the case's numbers as float32."""
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def _value(got: dict[str, Any]) -> float:
    return float(np.asarray(got["value"], dtype=float).reshape(-1)[0])


def _grad_problem(got: dict[str, Any], key: str, want: np.ndarray, label: str, what: str) -> str:
    grad = as_array(got.get(key))
    if grad is None:
        return f"{label}: no gradient reached the {what}."
    grad = grad.reshape(-1)
    if grad.shape != want.shape or not np.all(np.isfinite(grad)):
        return f"{label}: the gradient with respect to the {what} is {describe_value(grad)}, not {len(want)} numbers."
    if not np.allclose(grad, want, rtol=1e-3, atol=1e-5):
        i = int(np.argmax(np.abs(grad - want)))
        return (f"{label}: the gradient with respect to the {what} should be {want[i]:.6f} at index {i}, got "
                f"{grad[i]:.6f}.")
    return ""


# ---------------------------------------------------------------- ex1: your pieces from notebooks 03 and 09


def your_pieces_checks(exercise: str) -> list[Check]:
    """Notebook 03's hidden checks of the three PPO pieces and notebook 09's of the observation (on states the
    env reaches and on random ones) and of the two tracking terms, one point each."""
    return [
        *ppo_checks.your_ppo_checks(exercise),
        Check(exercise, "observation", 1, all_of(_go2_observation("rollout"), _go2_observation("random")),
              timeout_s=60),
        Check(exercise, "tracking_lin_vel", 1, _go2_term("tracking_lin_vel"), timeout_s=60),
        Check(exercise, "tracking_ang_vel", 1, _go2_term("tracking_ang_vel"), timeout_s=60),
    ]


# ---------------------------------------------------------------- ex2: the AMP observation

# where the feet of a standing Go2 are, roughly, in its base frame (FR, FL, RR, RL); each state scatters them
FEET_IN_BASE = np.array([[0.19, -0.14, -0.27], [0.19, 0.14, -0.27], [-0.19, -0.14, -0.27], [-0.19, 0.14, -0.27]])


def _rotation(q: np.ndarray) -> np.ndarray:
    """R(q), base to world, (N, 3, 3) from unit quaternions (N, 4) in (w, x, y, z) order."""
    w, x, y, z = (q[:, k] for k in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1),
    ], axis=1)


def _to_base(rot: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R^T v for each of the K vectors of each robot: rot (N, 3, 3), v (N, K, 3)."""
    return np.einsum("nij,nki->nkj", rot, v)


def _to_world(rot: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R v for each of the K vectors of each robot."""
    return np.einsum("nij,nkj->nki", rot, v)


def _quaternions(rng: np.random.Generator, n: int, orientation: str) -> np.ndarray:
    if orientation == "level":  # facing +x: R = I
        return np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    if orientation == "yaw":  # headings as the env's resets draw them, level trunks
        yaw = rng.uniform(-math.pi, math.pi, n)
        yaw[0] = rng.uniform(0.5, 2.5) * rng.choice([-1.0, 1.0])  # never close to 0 or to 180 degrees
        return np.stack([np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)], axis=1)
    q = rng.normal(0.0, 1.0, (n, 4))  # uniform over rotations: tilts of every size, upside down too
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _amp_state(rng: np.random.Generator, n: int, orientation: str) -> dict[str, Any]:
    """A Go2 state of ``n`` robots at random positions (metres away from the origin) with the given kind of
    orientation, the feet scattered around their base-frame spots, every other field random."""
    from rlkit.course.public.nb09_go2_lab import state_dict
    from rlkit.envs.go2 import DEFAULT_POSES, Go2State

    q = _quaternions(rng, n, orientation)
    rot = _rotation(q)
    base = np.column_stack([rng.uniform(-6, 6, n), rng.uniform(-6, 6, n), rng.uniform(0.12, 0.4, n)])
    feet = base[:, None, :] + _to_world(rot, FEET_IN_BASE + rng.normal(0, 0.05, (n, 4, 3)))
    pose = np.asarray(DEFAULT_POSES["legged_gym"])
    contact = rng.random((n, 4)) < 0.5
    state = Go2State.blank(
        n, base_pos=base, base_quat=q, base_lin_vel=rng.normal(0, 0.6, (n, 3)), base_ang_vel=rng.normal(0, 1.0, (n, 3)),
        projected_gravity=_to_base(rot, np.tile([0.0, 0.0, -1.0], (n, 1, 1)))[:, 0],
        joint_pos=pose + rng.normal(0, 0.3, (n, 12)), joint_vel=rng.normal(0, 3.0, (n, 12)),
        last_joint_vel=rng.normal(0, 3.0, (n, 12)), torques=rng.normal(0, 5.0, (n, 12)),
        command=rng.uniform([-1, -0.5, -1], [1, 0.5, 1], (n, 3)), action=rng.uniform(-1, 1, (n, 12)),
        last_action=rng.uniform(-1, 1, (n, 12)), foot_pos=feet, foot_vel=rng.normal(0, 0.6, (n, 4, 3)),
        foot_height=np.where(contact, 0.0, rng.uniform(0, 0.12, (n, 4))), foot_contact=contact,
        air_time=np.where(contact, 0.0, rng.uniform(0, 0.5, (n, 4))), episode_step=rng.integers(0, 1000, n),
    )
    return state_dict(state)


def _amp_reference(d: dict[str, Any]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The 43 features of each robot of state ``d``, and the usual mistakes ({what: (N, width)})."""
    base, q, feet = (np.asarray(d[k], dtype=np.float64) for k in ("base_pos", "base_quat", "foot_pos"))
    joint_pos, joint_vel = np.asarray(d["joint_pos"], dtype=np.float64), np.asarray(d["joint_vel"], dtype=np.float64)
    lin, ang = np.asarray(d["base_lin_vel"], dtype=np.float64), np.asarray(d["base_ang_vel"], dtype=np.float64)
    n = len(base)
    rot = _rotation(q)
    rel = feet - base[:, None, :]
    body = _to_base(rot, rel)
    want = np.hstack([joint_pos, body.reshape(n, 12), lin, ang, joint_vel, base[:, 2:3]])
    w, x, y, z = (q[:, k] for k in range(4))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    heading = _rotation(np.stack([np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)], axis=1))
    flat = lambda v: v.reshape(n, 12)
    candidates = {
        "the feet in the world frame, foot_pos - base_pos not rotated: rotate them into the base frame by R(q)^T":
            flat(rel),
        "R(q) (foot_pos - base_pos): the rotation the wrong way round; into the base frame is R(q)^T (the inverse "
        "rotation, quat_rotate_inverse)": flat(_to_world(rot, rel)),
        "R(q)^T foot_pos: subtract base_pos before rotating": flat(_to_base(rot, feet)),
        "the world-frame foot_pos as it is": flat(feet),
        "the feet rotated by the heading (yaw) alone; the base frame tilts with roll and pitch too: rotate by the "
        "whole quaternion": flat(_to_base(heading, rel)),
        "the feet rotated by the quaternion read as (x, y, z, w); rlkit's base_quat is (w, x, y, z)":
            flat(_to_base(_rotation(q[:, [3, 0, 1, 2]]), rel)),
        "the base-frame feet flattened coordinate by coordinate; flatten foot by foot (FR x, y, z, then FL, RR, RL)":
            body.transpose(0, 2, 1).reshape(n, 12),
        "joint_pos - default_pose (notebook 09's observation); AMP compares the joint positions themselves":
            joint_pos - np.asarray(d["default_pose"], dtype=np.float64),
        "joint_vel": joint_vel, "joint_pos": joint_pos, "base_lin_vel": lin, "base_ang_vel": ang,
        "projected_gravity": np.asarray(d["projected_gravity"], dtype=np.float64),
        "the base position base_pos": base,
    }
    return want, candidates


OBS_KINDS = {  # kind -> (orientation, robots per state, what the label says)
    "layout": ("level", None, "level trunks facing +x at random positions"),
    "rotation": ("any", None, "random 3-D orientations at random positions"),
    "batch": ("yaw", (1, None, 32), "random headings"),
}


def _make_amp_observation(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        orientation, sizes, what = OBS_KINDS[kind]
        sizes = sizes or (None, None, None)
        ns = [int(rng.integers(3, 12)) if s is None else s for s in sizes]
        states = [_amp_state(rng, n, orientation) for n in ns]
        probe = Probe(f"{HELPERS}.amp_observations(amp_observation, inputs['states'])", {"states": states})

        def verify(results: list[ProbeResult]) -> Outcome:
            got = results[0].value
            if not isinstance(got, list) or len(got) != len(states):
                return Outcome.failed("amp_observation did not return one array per state.")
            for i, (d, row) in enumerate(zip(states, got)):
                want, candidates = _amp_reference(d)
                label = f"state {i + 1}/{len(states)} ({len(want)} robot{'s' if len(want) > 1 else ''}, {what})"
                problem = observation_problem(row, want, label, candidates)
                if not problem and kind == "batch":
                    problem = state_problem(row, label)
                if problem:
                    return Outcome.failed(problem)
            return Outcome.passed(f"{len(states)} states match the 43-D layout")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex3: the discriminator loss


def _loss_case(rng: np.random.Generator, sizes: tuple[int, int] | None = None, column: bool = False) -> dict[str, Any]:
    b_ref, b_pol = sizes or (int(rng.integers(4, 40)),) * 2
    case: dict[str, Any] = {"reference": rng.normal(0.5, 1.5, b_ref).tolist(),
                            "policy": rng.normal(-0.5, 1.5, b_pol).tolist()}
    if column:
        case.update(column=True, catch=True)
    return case


def _lsgan(r: np.ndarray, p: np.ndarray, t_ref: float = 1.0, t_pol: float = -1.0) -> float:
    return 0.5 * (float(np.mean((r - t_ref) ** 2)) + float(np.mean((p - t_pol) ** 2)))


def _loss_why(r: np.ndarray, p: np.ndarray, value: float) -> str:
    want = _lsgan(r, p)
    both = np.concatenate([r - 1.0, p + 1.0])
    candidates = [
        (_lsgan(r, p, -1.0, 1.0), " That is the loss with the targets swapped: reference scores go to +1, policy "
                                  "scores to -1."),
        (2.0 * want, " That is twice the loss: it is half the sum of the two means."),
        (float(np.mean(both**2)), " That is the mean over both batches together; the loss averages the two "
                                  "batches' means, whatever their sizes."),
        (0.5 * float(np.sum(both**2)), " That is a sum over the samples; take the means."),
        (float(np.sum(both**2)), " That is a sum over the samples; take the means."),
        (_lsgan(r, p, 1.0, 0.0), " Those are the targets 1 and 0; AMP's LSGAN pulls policy scores to -1."),
    ]
    return next((why for alt, why in candidates if np.isclose(value, alt, rtol=1e-4, atol=1e-6)), "")


def _make_loss(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        if kind == "value":
            cases = [_loss_case(rng) for _ in range(3)]
        elif kind == "gradient":
            cases = [_loss_case(rng), _loss_case(rng), _loss_case(rng, column=True)]
        else:  # unequal: the reference batch larger, then the policy batch
            cases = [_loss_case(rng, (int(rng.integers(30, 60)), int(rng.integers(4, 16)))),
                     _loss_case(rng, (int(rng.integers(4, 16)), int(rng.integers(30, 60))))]
        probe = Probe(f"{HELPERS}.loss_outputs(amp_discriminator_loss, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(cases):
                return Outcome.failed("amp_discriminator_loss did not return one loss per call.")
            for i, (case, got) in enumerate(zip(cases, values)):
                r, p = _f32(case["reference"]), _f32(case["policy"])
                label = (f"batch {i + 1}/{len(cases)} ({len(r)} reference and {len(p)} policy scores"
                         f"{', (B, 1)-shaped' if case.get('column') else ''})")
                flatten = (" A discriminator may return (B, 1): flatten both batches first." if case.get("column")
                           else "")
                problem = loss_problem(got, "amp_discriminator_loss", label)
                if problem:
                    return Outcome.failed(problem + (flatten if "error_type" in got else ""))
                want, value = _lsgan(r, p), _value(got)
                if not np.isclose(value, want, rtol=1e-4, atol=1e-6):
                    why = _loss_why(r, p, value) or flatten
                    return Outcome.failed(f"{label}: expected 1/2 (mean (d_M - 1)^2 + mean (d_pi + 1)^2) = {want:.5f}, "
                                          f"got {value:.5f}.{why}")
                if kind == "gradient":
                    for key, grad, side in (("reference_grad", (r - 1.0) / len(r), "reference"),
                                            ("policy_grad", (p + 1.0) / len(p), "policy")):
                        problem = _grad_problem(got, key, grad, label, f"{side} scores")
                        if problem:
                            return Outcome.failed(problem + " The gradient of 1/2 mean (d - t)^2 with respect to a "
                                                  "score is (d - t) / B, B the size of its own batch.")
            return Outcome.passed(f"{len(cases)} batches match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex4: the gradient penalty on reference samples


def _with_w_gp(case: dict[str, Any], w_gp: float | None) -> dict[str, Any]:
    if w_gp is not None:
        case["w_gp"] = float(w_gp)
    return case


def _linear_case(rng: np.random.Generator, w_gp: float | None) -> dict[str, Any]:
    d, b = int(rng.integers(2, 8)), int(rng.integers(4, 32))
    w = rng.normal(0.0, 1.0, d)
    w *= rng.uniform(0.3, 3.0) / np.linalg.norm(w)
    return _with_w_gp({"net": "linear", "w": w.tolist(), "b": float(rng.normal()),
                       "inputs": rng.normal(0, 1.5, (b, d)).tolist()}, w_gp)


def _mlp_case(rng: np.random.Generator, w_gp: float | None) -> dict[str, Any]:
    d, h, b = int(rng.integers(2, 7)), int(rng.integers(3, 17)), int(rng.integers(4, 32))
    return _with_w_gp({"net": "mlp", "W1": (1.5 * rng.normal(0, 1 / math.sqrt(d), (h, d))).tolist(),
                       "b1": rng.normal(0, 0.5, h).tolist(),
                       "w2": (2.0 * rng.normal(0, 1 / math.sqrt(h), (1, h))).tolist(),
                       "b2": float(rng.normal()), "inputs": rng.normal(0, 1.5, (b, d)).tolist()}, w_gp)


def _quadratic_case(rng: np.random.Generator, w_gp: float | None) -> dict[str, Any]:
    d, b = int(rng.integers(2, 7)), int(rng.integers(4, 32))
    m = rng.normal(0, 1, (d, d))
    return _with_w_gp({"net": "quadratic", "A": (0.5 * (m + m.T)).tolist(),
                       "inputs": rng.normal(0, 1.0, (b, d)).tolist()}, w_gp)


def _input_grads(case: dict[str, Any]) -> np.ndarray:
    """grad_x D(x) per row, in closed form."""
    x = _f32(case["inputs"])
    if case["net"] == "linear":
        return np.broadcast_to(_f32(case["w"]), x.shape)
    if case["net"] == "quadratic":
        a = _f32(case["A"])
        return x @ (0.5 * (a + a.T))  # rows: S x, S = (A + A^T) / 2
    w1, b1, w2 = _f32(case["W1"]), _f32(case["b1"]), _f32(case["w2"]).reshape(-1)
    h = np.tanh(x @ w1.T + b1)
    return (w2 * (1.0 - h**2)) @ w1  # rows: W1^T (w2 * (1 - h^2))


def _w_gp(case: dict[str, Any]) -> float:
    return float(case.get("w_gp", 10.0))


def _penalty(case: dict[str, Any], w_gp: float | None = None) -> float:
    w_gp = _w_gp(case) if w_gp is None else w_gp
    return 0.5 * w_gp * float(np.mean(np.sum(_input_grads(case) ** 2, axis=1)))


def _param_grads(case: dict[str, Any]) -> dict[str, np.ndarray]:
    """The gradient of the penalty with respect to the weights it depends on (b and b2: none)."""
    w_gp, x = _w_gp(case), _f32(case["inputs"])
    if case["net"] == "linear":  # (w_gp / 2) ||w||^2
        return {"w": w_gp * _f32(case["w"]), "b": np.zeros(1)}
    if case["net"] == "quadratic":  # (w_gp / 2) tr(S S C), C = E x x^T
        a = _f32(case["A"])
        s, c = 0.5 * (a + a.T), x.T @ x / len(x)
        return {"A": (0.5 * w_gp * (s @ c + c @ s)).reshape(-1)}
    w1, b1, w2 = _f32(case["W1"]), _f32(case["b1"]), _f32(case["w2"]).reshape(-1)
    d = 1.0 - np.tanh(x @ w1.T + b1) ** 2  # (B, h); ||g_i||^2 = (w2 d_i)^T W1 W1^T (w2 d_i)
    return {"w2": w_gp * np.mean(d * ((w2 * d) @ (w1 @ w1.T)), axis=0), "b2": np.zeros(1)}


def _gp_label(i: int, n: int, case: dict[str, Any]) -> str:
    x = np.asarray(case["inputs"])
    net = {"linear": "D(x) = w.x + b", "mlp": "a Tanh net with one hidden layer", "quadratic": "D(x) = x^T A x / 2"}
    weight = f"w_gp={case['w_gp']:.3g}" if "w_gp" in case else "the default w_gp"
    return f"batch {i + 1}/{n} ({net[case['net']]}, {x.shape[0]} reference rows of {x.shape[1]} features, {weight})"


def _gp_why(case: dict[str, Any], value: float) -> str:
    """The likely mistake behind a wrong penalty value, '' when none fits."""
    g = _input_grads(case)
    w_gp, b = _w_gp(case), len(g)
    sq, norms = np.sum(g**2, axis=1), np.linalg.norm(g, axis=1)
    want = _penalty(case)
    candidates = [
        (b * want, " That is the sum over the rows; take their mean."),
        (0.5 * w_gp * float(np.mean(norms)), " That is the norm; the penalty is on its square."),
        (2.0 * want, " That is w_gp times the mean; the weight is w_gp / 2."),
        (float(np.mean(sq)), " The weight w_gp / 2 is missing."),
        (0.5 * w_gp * float(np.mean((norms - 1.0) ** 2)),
         " That is notebook 06's (||grad|| - 1)^2; AMP penalizes the squared norm itself, pulling the gradient to 0 "
         "on the reference data."),
        (w_gp * float(np.mean((norms - 1.0) ** 2)),
         " That is notebook 06's (||grad|| - 1)^2 (weighted by w_gp); AMP penalizes the squared norm itself."),
        (float(np.mean((norms - 1.0) ** 2)), " That is notebook 06's (||grad|| - 1)^2; AMP penalizes the squared "
                                             "norm itself, times w_gp / 2."),
        (want / g.shape[1], " That is the mean over every element; sum the squares over the features of a row."),
    ]
    if w_gp != 10.0:
        candidates.append((_penalty(case, 10.0), " That is the value for w_gp = 10: use the w_gp you are given."))
    return next((why for alt, why in candidates if np.isclose(value, alt, rtol=1e-4, atol=1e-6)), "")


def _make_gp(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        # only the first check varies w_gp (the default, and two others): ignoring it costs that point alone
        if kind == "linear":
            cases = [_linear_case(rng, None), _linear_case(rng, float(rng.uniform(0.5, 4.0))),
                     _linear_case(rng, float(rng.uniform(15.0, 40.0)))]
        elif kind == "per_row":
            cases = [_mlp_case(rng, None), _mlp_case(rng, 10.0), _quadratic_case(rng, None), _quadratic_case(rng, 10.0)]
        else:
            cases = [_linear_case(rng, None), _quadratic_case(rng, None), _mlp_case(rng, 10.0)]
        probe = Probe(f"{HELPERS}.penalty_outputs(amp_gradient_penalty, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            from rlkit.imitation.functions import GRADIENT_PENALTY_FIX

            for i, (case, got) in enumerate(zip(cases, results[0].value)):
                label = _gp_label(i, len(cases), case)
                if "error_type" in got:
                    return Outcome.failed(penalty_error(got, label))
                if int(np.prod(got["shape"])) != 1:
                    return Outcome.failed(f"{label}: expected one number (the mean over the rows), got shape "
                                          f"{tuple(got['shape'])}.")
                want, value = _penalty(case), _value(got)
                if not np.isfinite(value) or not np.isclose(value, want, rtol=1e-4, atol=1e-6):
                    return Outcome.failed(f"{label}: expected (w_gp / 2) x the mean over the rows of "
                                          f"||grad_x D(x)||^2 = {want:.5f}, got {value:.5f}.{_gp_why(case, value)}")
                if kind != "gradient":
                    continue
                grads = got["param_grads"]
                if not got["requires_grad"] or grads is None or all(v is None for v in grads.values()):
                    return Outcome.failed(f"{label}: the value is right but the penalty carries no gradient to the "
                                          f"discriminator's weights, so it cannot train them: {GRADIENT_PENALTY_FIX}.")
                for name, want_grad in _param_grads(case).items():
                    got_grad = grads.get(name)
                    if got_grad is None and not np.any(want_grad):
                        continue  # a bias: the penalty does not depend on it
                    if got_grad is None or not np.allclose(got_grad, want_grad, rtol=1e-3, atol=1e-5):
                        return Outcome.failed(f"{label}: backpropagating the penalty gives {name} the gradient "
                                              f"{describe_value(got_grad) if got_grad is not None else 'none'}, "
                                              f"expected {describe_value(want_grad)}.")
            return Outcome.passed(f"{len(cases)} penalties match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex5: the style reward


def _style(d: np.ndarray) -> np.ndarray:
    return np.maximum(0.0, 1.0 - 0.25 * (d - 1.0) ** 2)


def _style_scores(rng: np.random.Generator, b: int, kind: str) -> np.ndarray:
    if kind == "inside":  # inside [-1, 3], where nothing is clipped, with D = 1, 0 and 2 (rewards 1, 0.75, 0.75)
        scores = rng.uniform(-1.0, 3.0, b)
        scores[:3] = [1.0, 0.0, 2.0]
    else:  # mostly outside: clipped at 0 on both sides, with the edges -1 and 3, d = 5 (1 - 4 = -3) and d = 1
        scores = np.concatenate([rng.uniform(-8.0, -1.0, b // 2), rng.uniform(3.0, 10.0, b - b // 2)])
        scores[:4] = [-1.0, 3.0, 5.0, 1.0]
    return rng.permutation(scores)


def _make_style(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        if kind == "values":  # scores where nothing is clipped: (B,), then (B, 1) as a discriminator may return
            cases = [{"scores": _style_scores(rng, int(rng.integers(6, 50)), "inside").tolist(), "column": column}
                     for column in (False, False, True)]
            cases.append({"scores": [float(rng.uniform(-1.0, 3.0))], "column": True})  # a single sample, (1, 1)
        else:  # (B,) scores clipped on both sides
            cases = [{"scores": _style_scores(rng, int(rng.integers(6, 50)), "outside").tolist()} for _ in range(3)]
        probe = Probe(f"{HELPERS}.reward_outputs(amp_style_reward, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            for i, (case, got) in enumerate(zip(cases, results[0].value)):
                d = _f32(case["scores"])
                reward = as_array(got.get("reward"))
                why = ""
                if reward is not None and reward.shape == d.shape:
                    if np.any(reward < -1e-6):
                        why = " A reward below 0: it is clipped at 0 (far from +1 on either side pays nothing)."
                    elif np.allclose(reward, np.maximum(0.0, 1.0 - (d - 1.0) ** 2), atol=1e-5):
                        why = " That is 1 - (d - 1)^2: the factor 1/4 is missing (D = -1 and D = 3 earn 0)."
                shape = ", (B, 1)-shaped" if case.get("column") else ""
                label = f"batch {i + 1}/{len(cases)} ({len(d)} scores in [{d.min():.2f}, {d.max():.2f}]{shape})"
                problem = per_sample_problem(got, _style(d), "amp_style_reward", label, why, no_grad=kind == "clip")
                if problem:
                    return Outcome.failed(problem)
            return Outcome.passed(f"{len(cases)} batches match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex6: task and style combined


def _combined_case(rng: np.random.Generator, weights: dict[str, float] | None = None, **flags: bool) -> dict[str, Any]:
    b = int(rng.integers(6, 50))
    case: dict[str, Any] = {"task": rng.uniform(0.0, 1.0, b).tolist(), "style": rng.uniform(0.0, 1.0, b).tolist(),
                            **flags}
    if weights is not None:
        case["weights"] = weights
    return case


def _make_combined(kind: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        if kind == "weights":  # the defaults, then two weight pairs far from them and from each other
            w1 = {"w_task": float(rng.uniform(0.05, 0.3)), "w_style": float(rng.uniform(0.7, 1.5))}
            w2 = {"w_task": float(rng.uniform(1.0, 2.0)), "w_style": float(rng.uniform(0.1, 0.4))}
            cases = [_combined_case(rng), _combined_case(rng, w1), _combined_case(rng, w2)]
        else:  # the default weights; inputs with gradient, a (B, 1) style
            cases = [_combined_case(rng, grad=True), _combined_case(rng, column=True),
                     _combined_case(rng, column=True, grad=True)]
        probe = Probe(f"{HELPERS}.combined_outputs(combined_reward, inputs['cases'])", {"cases": cases})

        def verify(results: list[ProbeResult]) -> Outcome:
            for i, (case, got) in enumerate(zip(cases, results[0].value)):
                task, style = _f32(case["task"]), _f32(case["style"])
                weights = case.get("weights")
                w_task, w_style = (weights["w_task"], weights["w_style"]) if weights else (0.5, 0.5)
                want = w_task * task + w_style * style
                reward = as_array(got.get("reward"))
                why = ""
                if reward is not None and reward.shape == want.shape:
                    mistakes = [(w_style * task + w_task * style, " The weights are swapped: w_task weighs the task "
                                                                  "reward, w_style the style reward."),
                                (task + style, " That is task + style: the defaults are w_task = w_style = 0.5."),
                                (0.5 * (task + style), " Those are the default weights: use the w_task and w_style "
                                                       "you are given.")]
                    why = next((text for alt, text in mistakes if np.allclose(reward, alt, rtol=1e-4, atol=1e-5)), "")
                what = (f"w_task={w_task:.3f}, w_style={w_style:.3f}" if weights else "the default weights") + (
                    ", the style (B, 1)-shaped" if case.get("column") else "") + (
                    ", inputs with gradient" if case.get("grad") else "")
                label = f"batch {i + 1}/{len(cases)} ({len(task)} samples, {what})"
                problem = per_sample_problem(got, want, "combined_reward", label, why)
                if problem:
                    return Outcome.failed(problem)
            return Outcome.passed(f"{len(cases)} batches match")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex8: concepts

CONCEPTS = {  # question -> (answer, why)
    "q1": ("0", "1 - (d - 1)^2 / 4 at d = -1 is 1 - 4 / 4 = 0: a transition the discriminator is sure comes from "
                "the policy earns no style reward at all."),
    "q2": ("no-actions", "the reference clip is kinematic (as motion capture is): it holds states, never the "
                         "torques or joint targets that produced them, so the discriminator can only compare "
                         "transitions (s, s')."),
    "q3": ("smooth", "penalizing ||grad D||^2 on the reference data keeps the discriminator flat around it, so "
                     "the style reward changes smoothly near the motion and gives the policy a slope to climb "
                     "instead of a cliff between 'reference' and 'policy'."),
    "q4": ("later-phases", "starting episodes at random frames of the clip puts the robot in every phase of the "
                           "gait from the first update, so it is rewarded there long before it could reach those "
                           "phases by itself."),
    "q5": ("no-gait", "velocity tracking alone says nothing about how to move: the run of section 8 tracks the "
                      "speed (0.045 m/s off), but in none of the clips' contact patterns (synchrony -0.05 / +0.03 / "
                      "+0.36, an irregular hop), with one robot in 12 falling and at 270 W against the trot's 47 W."),
}


SUITE = Suite("07_amp", [
    *your_pieces_checks("ex1_your_pieces"),
    Check("ex2_amp_observation", "amp_obs_layout", 1, _make_amp_observation("layout")),
    Check("ex2_amp_observation", "amp_obs_rotation", 1, _make_amp_observation("rotation")),
    Check("ex2_amp_observation", "amp_obs_batch_state_untouched", 1, _make_amp_observation("batch")),
    Check("ex3_amp_discriminator_loss", "amp_loss_value", 1, _make_loss("value")),
    Check("ex3_amp_discriminator_loss", "amp_loss_gradient_and_shapes", 1, _make_loss("gradient")),
    Check("ex3_amp_discriminator_loss", "amp_loss_unequal_batches", 1, _make_loss("unequal")),
    Check("ex4_amp_gradient_penalty", "amp_gp_linear_weights", 1, _make_gp("linear")),
    Check("ex4_amp_gradient_penalty", "amp_gp_per_row_norms", 1, _make_gp("per_row")),
    Check("ex4_amp_gradient_penalty", "amp_gp_parameter_gradient", 1, _make_gp("gradient")),
    Check("ex5_amp_style_reward", "style_reward_values_and_shape", 1, _make_style("values")),
    Check("ex5_amp_style_reward", "style_reward_clip_no_gradient", 1, _make_style("clip")),
    Check("ex6_combined_reward", "combined_reward_weights", 1, _make_combined("weights")),
    Check("ex6_combined_reward", "combined_reward_shape_no_gradient", 1, _make_combined("shape")),
    Check("ex7_run_amp", "amp_trot", 5, _make_training, kind="training", timeout_s=660),
    *[Check("ex8_concepts", q, 1, answers_check("CONCEPTS", q, a, why)) for q, (a, why) in CONCEPTS.items()],
])
