"""Public self-checks for 07_amp: small hand-derived cases a student can verify on paper.

The helpers ``amp_observations``, ``loss_outputs``, ``penalty_outputs``, ``reward_outputs`` and
``combined_outputs`` run inside the student's kernel (the self-checks and the grader's probes both call them):
they rebuild Go2 states from plain data (see :func:`rlkit.course.public.nb09_go2_lab.state_dict`), build torch
tensors and small discriminators from plain numbers, call the student's function the way ``train_amp`` does
(discriminator scores as float32 tensors that carry gradient, reference samples that do not, the weights of
the penalty and of the reward by keyword), and hand back plain numbers plus what the call did (its shape,
gradient or not, the gradients it gave, the state fields it changed).

Notebook 07's conventions: the discriminator scores a transition d = D(phi(s), phi(s')) with targets +1
(reference motion) and -1 (policy), LSGAN-style; the style reward is max(0, 1 - (d - 1)^2 / 4); the AMP
observation phi(s) is the 43-D layout of :data:`AMP_BLOCKS`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Check, Outcome, Probe, ProbeResult, Suite, answers_form_check, as_array, describe
from rlkit.course.public import nb03_ppo
from rlkit.course.public import nb06_gail as gail_checks
from rlkit.course.public import nb09_go2_lab as go2_checks
from rlkit.course.public.amp_training import amp_run_check
from rlkit.course.public.nb06_gail import _numpy, _returned, _tensor, error_text

HELPERS = "__import__('rlkit.course.public.nb07_amp', fromlist=['amp_observations'])"

# the 43-D AMP observation of exercise 2, block by block: (name, width), and what the longer names mean
AMP_BLOCKS: tuple[tuple[str, int], ...] = (
    ("joint_pos", 12), ("feet in the base frame", 12), ("base_lin_vel", 3), ("base_ang_vel", 3), ("joint_vel", 12),
    ("base height", 1),
)
BLOCK_MEANING = {
    "feet in the base frame": "the feet in the base frame, R(q)^T (foot_pos - base_pos), foot by foot (FR, FL, RR, "
                              "RL) x (x, y, z)",
    "base height": "the base height (base_pos[:, 2])",
}
AMP_DIM = sum(width for _, width in AMP_BLOCKS)  # 43


def layout_text() -> str:
    """The layout as a student reads it: ``joint_pos (0-11), feet in the base frame (12-23), ...``."""
    parts, start = [], 0
    for name, width in AMP_BLOCKS:
        parts.append(f"{name} ({start}-{start + width - 1})" if width > 1 else f"{name} ({start})")
        start += width
    return ", ".join(parts)


# ---------------------------------------------------------------- helpers that run in the student's kernel


def _same(a: Any, b: Any) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))


def amp_observations(fn: Callable[[Any], Any], states: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """``fn(state)`` for each state (a ``Go2State`` rebuilt from its dict): the features as float64
    (``value``; the dtype as returned in ``dtype``), and the names of the state's fields that differ after
    the call from what they were before (``modified``)."""
    out = []
    for d in states:
        state = go2_checks.state_from(d)
        value = fn(state)
        if type(value).__module__.startswith("torch") and hasattr(value, "detach"):
            value = value.detach().cpu().numpy()
        dtype = str(value.dtype) if isinstance(value, np.ndarray) else type(value).__name__
        try:
            features: Any = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            features = None
        modified = [f.name for f in fields(state) if not _same(getattr(state, f.name), d[f.name])]
        out.append({"value": features, "dtype": dtype, "modified": modified})
    return out


def loss_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]],
                 name: str = "amp_discriminator_loss") -> list[dict[str, Any]]:
    """``fn(reference_scores, policy_scores)`` per case: 06's :func:`~rlkit.course.public.nb06_gail.loss_outputs`
    on the cases' ``"reference"`` and ``"policy"`` scores (gradients ``reference_grad``, ``policy_grad``)."""
    return gail_checks.loss_outputs(fn, cases, name, sides=("reference", "policy"))


def penalty_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """``fn(discriminator, reference_inputs)``, or with ``w_gp=w`` where the case gives one (as ``train_amp``
    calls ``amp_gradient_penalty``): 06's :func:`~rlkit.course.public.nb06_gail.penalty_outputs`."""
    return gail_checks.penalty_outputs(fn, cases, keyword="w_gp", name="amp_gradient_penalty")


def _as_tensor(value: Any, name: str) -> Any:
    import torch

    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":  # the trainer accepts numpy too
        value = torch.from_numpy(value)
    return _returned(value, name)


def reward_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]],
                   name: str = "amp_style_reward") -> list[dict[str, Any]]:
    """``fn(scores)`` per case, on float32 scores that carry gradient (as a discriminator's outputs outside
    ``no_grad`` would), shape ``(B,)`` or ``(B, 1)`` where the case says ``"column"``. Returns the reward, its
    shape and whether it requires grad."""
    out = []
    for case in cases:
        scores = _tensor(case["scores"], requires_grad=True, column=bool(case.get("column")))
        reward = _as_tensor(fn(scores), name)
        out.append({"reward": _numpy(reward), "shape": list(reward.shape), "requires_grad": bool(reward.requires_grad)})
    return out


def combined_outputs(fn: Callable[..., Any], cases: Sequence[Mapping[str, Any]],
                     name: str = "combined_reward") -> list[dict[str, Any]]:
    """``fn(task, style, **weights)`` per case (the weights by keyword, as ``train_amp`` passes them; none
    where the case gives none): float32 ``(B,)`` tensors, the style ``(B, 1)`` where the case says
    ``"column"``, both carrying gradient where it says ``"grad"``. Returns the reward, its shape and whether it
    requires grad."""
    out = []
    for case in cases:
        grad = bool(case.get("grad"))
        task = _tensor(case["task"], requires_grad=grad)
        style = _tensor(case["style"], requires_grad=grad, column=bool(case.get("column")))
        reward = _as_tensor(fn(task, style, **dict(case.get("weights") or {})), name)
        out.append({"reward": _numpy(reward), "shape": list(reward.shape), "requires_grad": bool(reward.requires_grad)})
    return out


# ---------------------------------------------------------------- shared by the verdicts (here and hidden)


def describe_value(value: Any) -> str:
    arr = as_array(value)
    if arr is None:
        return repr(value)[:60]
    return str(np.round(arr.reshape(-1), 4).tolist()) if arr.size != 1 else f"{float(arr.reshape(-1)[0]):.4f}"


def observation_problem(got: Mapping[str, Any], want: np.ndarray, label: str,
                        candidates: Mapping[str, np.ndarray] | None = None) -> str:
    """'' when the features match ``want`` (robots, 43); else which block of the layout is off, and what it
    holds where one of ``candidates`` ({what: (robots, width) array}) matches it."""
    arr = as_array(got.get("value"))
    n = len(want)
    if arr is None:
        return f"{label}: amp_observation must return an array of numbers, got {got.get('dtype')}."
    if arr.ndim != 2 or arr.shape[0] != n:
        extra = (" Keep one row per robot, also for a single robot (no squeeze)." if arr.ndim == 1 else
                 " Concatenate the blocks along axis 1 (features), one row per robot." if arr.ndim == 2 else "")
        return f"{label}: expected shape ({n}, {AMP_DIM}), one row of features per robot, got {arr.shape}.{extra}"
    if not np.all(np.isfinite(arr)):
        return f"{label}: the features hold NaN or inf."
    start = 0
    for name, width in AMP_BLOCKS:
        cols = f"columns {start}-{start + width - 1}" if width > 1 else f"column {start}"
        meaning = BLOCK_MEANING.get(name, name)
        if arr.shape[1] < start + width:
            return (f"{label}: expected {AMP_DIM} columns ({layout_text()}), got {arr.shape[1]}: the blocks before "
                    f"{cols} match, and {meaning} is missing there.")
        block, expected = arr[:, start:start + width], want[:, start:start + width]
        if not np.allclose(block, expected, rtol=1e-5, atol=1e-5):
            row = int(np.argmax(np.abs(block - expected).max(axis=1)))
            why = next((f" They hold {what}." for what, alt in (candidates or {}).items()
                        if np.shape(alt) == block.shape and np.allclose(block, alt, rtol=1e-5, atol=1e-5)), "")
            size = "" if arr.shape[1] == AMP_DIM else f" There are {arr.shape[1]} columns, not {AMP_DIM}."
            return (f"{label}: {cols} should hold {meaning}: expected {describe(expected[row])} for robot {row}, got "
                    f"{describe(block[row])}.{why}{size} The layout: {layout_text()}.")
        start += width
    if arr.shape[1] != AMP_DIM:
        return (f"{label}: the {AMP_DIM} columns of the layout match, but there are {arr.shape[1]}: nothing comes "
                "after the base height.")
    return ""


def state_problem(got: Mapping[str, Any], label: str) -> str:
    """'' when the call left the state as it was; else which fields it changed."""
    modified = got.get("modified") or []
    if not modified:
        return ""
    return (f"{label}: the values are right, but amp_observation changed the state's {', '.join(modified)}: "
            "compute new arrays (foot_pos - base_pos[:, None, :] is one) instead of editing the state in place; "
            "the env reads the same state for the policy's observation and the rewards, and the reference "
            "clip's frames would change under the discriminator.")


def loss_problem(got: Mapping[str, Any], name: str, label: str) -> str:
    """What is wrong with the form of a returned loss or penalty (one finite number that carries gradient)."""
    if "error_type" in got:
        return f"{label}: {name} raised {error_text(got)}."
    if int(np.prod(got["shape"])) != 1:
        return f"{label}: {name} must return one number (the mean over the batch), got shape {tuple(got['shape'])}."
    value = as_array(got["value"])
    if value is None or not np.all(np.isfinite(value)):
        return f"{label}: {name} returned {describe_value(got['value'])}, not a finite number."
    if not got["requires_grad"]:
        return (f"{label}: the loss does not require grad; compute it with torch operations on the inputs (no "
                ".item(), .detach(), numpy or no_grad in between), or the discriminator cannot learn from it.")
    return ""


def per_sample_problem(got: Mapping[str, Any], want: Any, name: str, label: str, why: str = "",
                       no_grad: bool = True) -> str:
    """What is wrong with a returned reward: its shape (one per sample), NaN or inf, its values against
    ``want`` (``why`` is added to that message), gradient (where ``no_grad``); '' when nothing."""
    want = np.asarray(want, dtype=float)
    n = len(want)
    if "error_type" in got:
        return f"{label}: {name} raised {error_text(got)}."
    if tuple(got["shape"]) != (n,):
        extra = (" (drop the last dimension: flatten the inputs first)" if tuple(got["shape"]) in ((n, 1), (n, n))
                 else "")
        return f"{label}: expected one reward per sample, shape ({n},), got {tuple(got['shape'])}{extra}."
    reward = as_array(got["reward"])
    if reward is None or not np.all(np.isfinite(reward)):
        return f"{label}: the reward holds NaN or inf."
    if not np.allclose(reward, want, rtol=1e-4, atol=1e-5):
        row = int(np.argmax(np.abs(reward - want)))
        return (f"{label}: expected {describe_value(want)}, got {describe_value(reward)}" if n <= 8 else
                f"{label}: sample {row} should get {want[row]:.5f}, got {reward[row]:.5f}") + f".{why}"
    if no_grad and got["requires_grad"]:
        return (f"{label}: the values are right but the reward requires grad; a reward is data for the policy's "
                "update: compute it without recording gradients (no gradient may flow into the discriminator).")
    return ""


def penalty_error(got: Mapping[str, Any], label: str) -> str:
    """The message for a penalty that raised, with what a 'does not require grad' error means."""
    text = f"{label}: amp_gradient_penalty raised {error_text(got)}."
    if "does not require grad" in got.get("error", "") or "not have a grad_fn" in got.get("error", ""):
        text += (" The reference samples arrive without gradient (they are data): differentiate with respect to a "
                 "copy of them that requires grad, x = reference_inputs.detach().requires_grad_(True).")
    return text


def _scalar(got: Mapping[str, Any]) -> float:
    return float(np.asarray(got["value"], dtype=float).reshape(-1)[0])


# ---------------------------------------------------------------- ex1: your pieces from notebooks 03 and 09


def your_pieces_checks(exercise: str) -> list[Check]:
    """The public checks of notebook 03's three PPO pieces and of notebook 09's observation and tracking terms,
    one point each (train_amp trains with all six)."""
    return [
        *nb03_ppo.your_ppo_checks(exercise),
        Check(exercise, "observation", 1, go2_checks._make_observation,
              hint="paste your observation from notebook 09 (its exercise 2): the 48-D policy observation."),
        *[Check(exercise, term, 1, go2_checks._make_term(term),
                hint=f"paste your {term} from notebook 09 (its exercise 3).") for term in
          ("tracking_lin_vel", "tracking_ang_vel")],
    ]


# ---------------------------------------------------------------- ex2: the AMP observation on hand-built robots

# Robot 0 is yawed +90 degrees, q = (cos 45, 0, 0, sin 45): its body x axis points along world y, so
# R(q) (x, y, z) = (-y, x, z) and R(q)^T (a, b, c) = (b, -a, c). Robot 1 is yawed 180 degrees, q = (0, 0, 0, 1):
# R(q) = R(q)^T, (x, y, z) -> (-x, -y, z). The feet are placed at the base-frame offsets BODY_FEET:
# foot_pos = base_pos + R(q) BODY_FEET, written out in FOOT_POS, so the feet block must give BODY_FEET back.
_H = math.sqrt(0.5)
BASE_POS = [[1.0, 2.0, 0.30], [-0.5, 0.4, 0.25]]
BASE_QUAT = [[_H, 0.0, 0.0, _H], [0.0, 0.0, 0.0, 1.0]]
BODY_FEET = [[[0.20, -0.15, -0.28], [0.20, 0.15, -0.29], [-0.18, -0.16, -0.27], [-0.19, 0.14, -0.30]],
             [[0.21, -0.13, -0.24], [0.19, 0.12, -0.25], [-0.20, -0.14, -0.23], [-0.17, 0.16, -0.22]]]
FOOT_POS = [[[1.15, 2.20, 0.02], [0.85, 2.20, 0.01], [1.16, 1.82, 0.03], [0.86, 1.81, 0.00]],
            [[-0.71, 0.53, 0.01], [-0.69, 0.28, 0.00], [-0.30, 0.54, 0.02], [-0.33, 0.24, 0.03]]]
# R(q)^T base_pos: (2, -1, 0.3) for robot 0, (0.5, -0.4, 0.25) for robot 1 (the feet of R^T foot_pos, unsubtracted)
BASE_IN_BODY = [[2.0, -1.0, 0.30], [0.5, -0.4, 0.25]]
# R(q) (foot_pos - base_pos): robot 0 turned twice, (-x, -y, z); robot 1 turned 360 degrees, BODY_FEET again
TURNED_TWICE = [[[-0.20, 0.15, -0.28], [-0.20, -0.15, -0.29], [0.18, 0.16, -0.27], [0.19, -0.14, -0.30]],
                BODY_FEET[1]]
JOINT_POS = [[-0.05, 0.85, -1.45, 0.12, 0.75, -1.60, -0.15, 1.10, -1.40, 0.08, 0.95, -1.55],
             [0.00, 0.70, -1.30, 0.20, 0.90, -1.70, -0.20, 1.20, -1.60, 0.05, 0.85, -1.35]]
JOINT_VEL = [[0.5, -1.0, 1.5, -0.5, 1.0, -1.5, 0.25, -0.75, 1.25, -0.25, 0.75, -1.25],
             [-2.0, -1.9, -1.8, -1.7, -1.6, -1.5, -1.4, -1.3, -1.2, -1.1, -1.0, -0.9]]
LIN_VEL = [[0.5, 0.1, -0.02], [-0.3, 0.2, 0.01]]
ANG_VEL = [[0.05, -0.04, 0.3], [0.0, 0.1, -0.6]]


def _hand_state(rows: Sequence[int]) -> dict[str, Any]:
    from rlkit.envs.go2 import Go2State

    pick = lambda values: np.asarray(values, dtype=np.float64)[list(rows)]
    n = len(rows)
    state = Go2State.blank(n, base_pos=pick(BASE_POS), base_quat=pick(BASE_QUAT), base_lin_vel=pick(LIN_VEL),
                           base_ang_vel=pick(ANG_VEL), joint_pos=pick(JOINT_POS), joint_vel=pick(JOINT_VEL),
                           foot_pos=pick(FOOT_POS), command=np.tile([0.5, 0.0, 0.0], (n, 1)),
                           action=np.full((n, 12), 0.3), last_action=np.full((n, 12), -0.3))
    return go2_checks.state_dict(state)


def _hand_expected(rows: Sequence[int]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The features of the hand-built robots, from the numbers above (data for these states, not a function
    of states: the release holds no function that computes exercise 2's answer), and the usual mistakes."""
    from rlkit.envs.go2 import DEFAULT_POSES

    pick = lambda values: np.asarray(values, dtype=np.float64)[list(rows)]
    n = len(rows)
    body, feet = pick(BODY_FEET), pick(FOOT_POS)
    height = pick(BASE_POS)[:, 2:3]
    want = np.hstack([pick(JOINT_POS), body.reshape(n, 12), pick(LIN_VEL), pick(ANG_VEL), pick(JOINT_VEL), height])
    relative = feet - pick(BASE_POS)[:, None, :]
    candidates = {
        "the feet in the world frame, foot_pos - base_pos not rotated: rotate them into the base frame by R(q)^T":
            relative.reshape(n, 12),
        "R(q) (foot_pos - base_pos): the rotation the wrong way round; into the base frame is R(q)^T":
            pick(TURNED_TWICE).reshape(n, 12),
        "R(q)^T foot_pos: subtract base_pos before rotating": (body + pick(BASE_IN_BODY)[:, None, :]).reshape(n, 12),
        "the world-frame foot_pos as it is": feet.reshape(n, 12),
        "the base-frame feet flattened coordinate by coordinate; flatten foot by foot (FR x, y, z, then FL, RR, RL)":
            body.transpose(0, 2, 1).reshape(n, 12),
        "joint_pos - default_pose (notebook 09's observation); AMP compares the joint positions themselves":
            pick(JOINT_POS) - np.asarray(DEFAULT_POSES["legged_gym"]),
        "joint_vel": pick(JOINT_VEL), "base_lin_vel": pick(LIN_VEL), "base_ang_vel": pick(ANG_VEL),
    }
    return want, candidates


OBS_STATES = ((0, 1), (0,))
OBS_LABELS = ("two hand-built robots (yawed +90 and 180 degrees)", "robot 0 alone (one robot: shape (1, 43))")


def _make_amp_observation(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.amp_observations(amp_observation, inputs['states'])",
                  {"states": [_hand_state(rows) for rows in OBS_STATES]})

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value
        if not isinstance(got, list) or len(got) != len(OBS_STATES):
            return Outcome.failed("amp_observation did not return one array per state.")
        for rows, label, row in zip(OBS_STATES, OBS_LABELS, got):
            want, candidates = _hand_expected(rows)
            problem = observation_problem(row, want, label, candidates) or state_problem(row, label)
            if problem:
                return Outcome.failed(problem)
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex3: the discriminator loss

# reference scores [2, 0]: (d - 1)^2 = [1, 1], mean 1; policy scores [-3, 1]: (d + 1)^2 = [4, 4], mean 4:
# L = (1 + 4) / 2 = 2.5. Targets swapped: (9 + 1) / 2 and (16 + 0) / 2: L = (5 + 8) / 2 = 6.5; no 1/2: 5.
# Four reference scores [2, 0, 1, 1]: mean (d - 1)^2 = 2 / 4 = 0.5, L = (0.5 + 4) / 2 = 2.25; the mean over the
# six scores together is (2 + 8) / 6 = 1.667: the two batches are averaged as two means, whatever their sizes.
# d L / d d: reference (d - 1) / B = [0.5, -0.5], policy (d + 1) / B = [-1, 1].
LOSS_CASES = [{"reference": [2.0, 0.0], "policy": [-3.0, 1.0]},
              {"reference": [2.0, 0.0, 1.0, 1.0], "policy": [-3.0, 1.0]},
              {"reference": [2.0, 0.0], "policy": [-3.0, 1.0], "column": True, "catch": True}]
LOSS_WANT = [2.5, 2.25, 2.5]
LOSS_GRAD = {"reference": [0.5, -0.5], "policy": [-1.0, 1.0]}
LOSS_LABELS = ("reference scores [2, 0], policy scores [-3, 1]", "reference scores [2, 0, 1, 1], policy scores [-3, 1]",
               "reference scores [2, 0], policy scores [-3, 1], (B, 1)-shaped")
LOSS_WRONG = [{6.5: "the loss with the targets swapped: reference scores go to +1, policy scores to -1",
               5.0: "twice the loss: it is half the sum of the two means"},
              {10.0 / 6.0: "the mean over the six scores together; the loss averages the two batches' means, "
                           "whatever their sizes", 4.5: "twice the loss: it is half the sum of the two means"},
              {}]


def _make_loss(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.loss_outputs(amp_discriminator_loss, inputs['cases'])", {"cases": LOSS_CASES})

    def verify(results: list[ProbeResult]) -> Outcome:
        for i, (got, want, label) in enumerate(zip(results[0].value, LOSS_WANT, LOSS_LABELS)):
            problem = loss_problem(got, "amp_discriminator_loss", label)
            if problem:
                return Outcome.failed(problem + (" A discriminator may return (B, 1): flatten both batches first."
                                                 if "error_type" in got else ""))
            value = _scalar(got)
            if not np.isclose(value, want, atol=1e-4):
                why = next((f" That is {what}." for alt, what in LOSS_WRONG[i].items()
                            if np.isclose(value, alt, atol=1e-4)), "")
                if i == 2:
                    why += " A discriminator may return (B, 1): flatten both batches first."
                return Outcome.failed(f"{label}: expected 1/2 (mean (d_M - 1)^2 + mean (d_pi + 1)^2) = {want:g}, got "
                                      f"{value:.4f}.{why}")
            if i == 0:
                for side in ("reference", "policy"):
                    grad = as_array(got[f"{side}_grad"])
                    if grad is None or not np.allclose(grad.reshape(-1), LOSS_GRAD[side], atol=1e-5):
                        return Outcome.failed(f"{label}: the gradient with respect to the {side} scores should be "
                                              f"{LOSS_GRAD[side]}.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex4: the gradient penalty on reference samples

# D(x) = [3, 4].x + 1: grad_x D = [3, 4] on every row, ||.||^2 = 25: the default w_gp = 10 gives 10 / 2 x 25 = 125,
# w_gp = 2 gives 25. Its gradient with respect to w: d/dw (w_gp / 2) ||w||^2 = w_gp w = [30, 40] (w_gp = 10).
# D(x) = x^T (2 I) x / 2 on the rows [1, 0], [0, 3], [1, 1]: grad_x D = 2 x, squared norms [4, 36, 8], mean 16:
# 10 / 2 x 16 = 80.
_LINEAR = {"net": "linear", "w": [3.0, 4.0], "b": 1.0, "inputs": [[1.0, 2.0], [-1.0, 0.5], [0.0, -2.0]]}
GP_CASES = [_LINEAR, {**_LINEAR, "w_gp": 2.0},
            {"net": "quadratic", "A": [[2.0, 0.0], [0.0, 2.0]], "inputs": [[1.0, 0.0], [0.0, 3.0], [1.0, 1.0]]}]
GP_WANT = [125.0, 25.0, 80.0]
GP_LABELS = ("D(x) = [3, 4].x + 1 on 3 rows (gradient norm 5), the default w_gp",
             "the same D, w_gp=2", "D(x) = x^T (2 I) x / 2 on rows [1, 0], [0, 3], [1, 1], the default w_gp")
GP_W_GRAD = [30.0, 40.0]
_R8 = math.sqrt(8.0)
GP_WRONG = [  # per case: {a wrong value: the mistake}
    {25.0: "the norm, not its square", 250.0: "w_gp times the mean; the weight is w_gp / 2",
     375.0: "the sum over the rows; take their mean", 80.0: "notebook 06's (||grad|| - 1)^2; AMP penalizes "
     "the squared norm itself, pulling the gradient to 0 on the reference data"},
    {5.0: "the norm, not its square", 50.0: "w_gp times the mean; the weight is w_gp / 2",
     75.0: "the sum over the rows; take their mean", 125.0: "the value for w_gp = 10: use the w_gp you are given"},
    {5.0 * (2.0 + 6.0 + _R8) / 3.0: "the norm, not its square", 160.0: "w_gp times the mean; the weight is w_gp / 2",
     240.0: "the sum over the rows; take their mean",
     5.0 * (1.0 + 25.0 + (_R8 - 1.0) ** 2) / 3.0: "notebook 06's (||grad|| - 1)^2; AMP penalizes the squared norm "
     "itself"},
]


def _make_gp(rng: np.random.Generator, budget: Budget):
    from rlkit.imitation.functions import GRADIENT_PENALTY_FIX

    probe = Probe(f"{HELPERS}.penalty_outputs(amp_gradient_penalty, inputs['cases'])", {"cases": GP_CASES})

    def verify(results: list[ProbeResult]) -> Outcome:
        for i, (got, want, label) in enumerate(zip(results[0].value, GP_WANT, GP_LABELS)):
            if "error_type" in got:
                return Outcome.failed(penalty_error(got, label))
            if int(np.prod(got["shape"])) != 1:
                return Outcome.failed(f"{label}: expected one number (the mean over the rows), got shape "
                                      f"{tuple(got['shape'])}.")
            value = _scalar(got)
            if not np.isclose(value, want, rtol=1e-4, atol=1e-4):
                why = next((f" That is {what}." for alt, what in GP_WRONG[i].items()
                            if np.isclose(value, alt, rtol=1e-4, atol=1e-4)), "")
                return Outcome.failed(f"{label}: expected (w_gp / 2) x the mean over the rows of ||grad_x D||^2 = "
                                      f"{want:g}, got {value:.4f}.{why}")
            if i == 0:
                grads = got["param_grads"]
                if not got["requires_grad"] or grads is None or grads["w"] is None:
                    return Outcome.failed(f"{label}: the value is right but the penalty carries no gradient to the "
                                          f"discriminator's weights, so it cannot train them: {GRADIENT_PENALTY_FIX}.")
                if not np.allclose(grads["w"], GP_W_GRAD, atol=1e-4):
                    return Outcome.failed(f"{label}: backpropagating the penalty should give w the gradient "
                                          f"w_gp w = {GP_W_GRAD}, got {describe_value(grads['w'])}.")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex5: the style reward

# 1 - (d - 1)^2 / 4 at d = 1, -1, 3, 0, 2, 5, -3, 0.5: [1, 0, 0, 0.75, 0.75, -3, -3, 0.9375], clipped at 0
STYLE_CASES = [{"scores": [1.0, -1.0, 3.0, 0.0, 2.0, 5.0, -3.0, 0.5]}, {"scores": [1.0, 0.0, 2.0], "column": True}]
STYLE_WANT = [[1.0, 0.0, 0.0, 0.75, 0.75, 0.0, 0.0, 0.9375], [1.0, 0.75, 0.75]]
STYLE_LABELS = ("scores [1, -1, 3, 0, 2, 5, -3, 0.5]", "scores [1, 0, 2] shaped (B, 1), as a discriminator may return")
STYLE_NO_QUARTER = [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.75], [1.0, 0.0, 0.0]]  # max(0, 1 - (d - 1)^2)


def _make_style(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.reward_outputs(amp_style_reward, inputs['cases'])", {"cases": STYLE_CASES})

    def verify(results: list[ProbeResult]) -> Outcome:
        for got, want, no_quarter, label in zip(results[0].value, STYLE_WANT, STYLE_NO_QUARTER, STYLE_LABELS):
            reward = as_array(got.get("reward"))
            why = ""
            if reward is not None and np.any(reward < -1e-6):
                why = " A reward below 0: it is clipped at 0 (far from +1 on either side pays nothing)."
            elif reward is not None and reward.shape == (len(want),) and np.allclose(reward, no_quarter, atol=1e-5):
                why = " That is 1 - (d - 1)^2: the factor 1/4 is missing (D = -1 and D = 3 earn 0)."
            problem = per_sample_problem(got, want, "amp_style_reward", label, why)
            if problem:
                return Outcome.failed(problem)
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex6: task and style combined

# task [1, 0, 0.4], style [0, 1, 0.8]: the defaults 0.5 / 0.5 give [0.5, 0.5, 0.6]; w_task=0.25, w_style=0.75 give
# [0.25, 0.75, 0.7] (the weights swapped: [0.75, 0.25, 0.5]); the style (B, 1) and with gradient: [0.5, 0.5, 0.6]
_TASK, _STYLE = [1.0, 0.0, 0.4], [0.0, 1.0, 0.8]
COMBINED_CASES = [{"task": _TASK, "style": _STYLE}, {"task": _TASK, "style": _STYLE,
                                                      "weights": {"w_task": 0.25, "w_style": 0.75}},
                  {"task": _TASK, "style": _STYLE, "column": True, "grad": True}]
COMBINED_WANT = [[0.5, 0.5, 0.6], [0.25, 0.75, 0.7], [0.5, 0.5, 0.6]]
COMBINED_LABELS = ("task [1, 0, 0.4], style [0, 1, 0.8], the default weights",
                   "the same rewards, w_task=0.25, w_style=0.75",
                   "the same rewards with gradient, the style shaped (B, 1), the default weights")
COMBINED_WRONG = {(0.75, 0.25, 0.5): " The weights are swapped: w_task weighs the task reward.",
                  (0.5, 0.5, 0.6): " Those are the default weights: use the w_task and w_style you are given.",
                  (1.0, 1.0, 1.2): " That is task + style: the defaults are w_task = w_style = 0.5."}


def _make_combined(rng: np.random.Generator, budget: Budget):
    probe = Probe(f"{HELPERS}.combined_outputs(combined_reward, inputs['cases'])", {"cases": COMBINED_CASES})

    def verify(results: list[ProbeResult]) -> Outcome:
        for got, want, label in zip(results[0].value, COMBINED_WANT, COMBINED_LABELS):
            reward = as_array(got.get("reward"))
            why = next((text for alt, text in COMBINED_WRONG.items() if reward is not None and reward.shape == (3,)
                        and np.allclose(reward, alt, atol=1e-5)), "")
            problem = per_sample_problem(got, want, "combined_reward", label, why)
            if problem:
                return Outcome.failed(problem)
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex7: the training check

_make_training = amp_run_check("run_amp")


# ---------------------------------------------------------------- ex8: concepts

CHOICES = {
    "q1": ("0.5", "1", "0", "-1"),
    "q2": ("smaller-input", "markov", "no-actions", "faster"),
    "q3": ("normalization", "smooth", "faster-training", "higher-accuracy"),
    "q4": ("exploration-noise", "fewer-falls-at-eval", "later-phases", "normalizer"),
    "q5": ("trot", "stand", "no-gait", "fall"),
}
_make_answered = answers_form_check("CONCEPTS", CHOICES, "0.5")


SUITE = Suite("07_amp", [
    *your_pieces_checks("ex1_your_pieces"),
    Check("ex2_amp_observation", "amp_observation", 3, _make_amp_observation,
          hint="the layout's blocks side by side along axis 1, one row per robot (also for one robot): the joint "
               "positions as they are; the feet relative to the base (foot_pos - base_pos) rotated into the base "
               "frame by R(q)^T (rlkit.envs.go2.quat_rotate_inverse does it for (M, 3) rows), flattened foot by "
               "foot; the two body-frame velocities; the joint velocities; the base height. Read the state, never "
               "edit it."),
    Check("ex3_amp_discriminator_loss", "amp_discriminator_loss", 3, _make_loss,
          hint="half the sum of two means: the squared distance of the reference scores to +1 and of the policy "
               "scores to -1, each batch averaged on its own (they may differ in size); flatten (B, 1) scores; a "
               "scalar that keeps its gradient."),
    Check("ex4_amp_gradient_penalty", "amp_gradient_penalty", 3, _make_gp,
          hint="differentiate the discriminator's outputs with respect to a copy of the reference samples that "
               "requires grad (torch.autograd.grad with create_graph=True, so the penalty trains the weights); one "
               "squared L2 norm per row, averaged over the rows, times w_gp / 2."),
    Check("ex5_amp_style_reward", "amp_style_reward", 2, _make_style,
          hint="1 - (d - 1)^2 / 4, never below 0, one per sample (flatten (B, 1) scores), computed without "
               "gradient."),
    Check("ex6_combined_reward", "combined_reward", 2, _make_combined,
          hint="w_task x task + w_style x style, per sample (flatten both), with the defaults 0.5 and 0.5, computed "
               "without gradient."),
    Check("ex7_run_amp", "run_amp", 5, _make_training, kind="training",
          hint="run_amp is train_amp with all your functions handed to it by keyword (the three PPO pieces, "
               "notebook 09's observation as observation_fn and its two tracking terms as reward_fns, the five of "
               "this notebook), and every keyword argument of run_amp passed on."),
    Check("ex8_concepts", "answered", 5, _make_answered,
          hint="each answer is one of the choices listed with its question, as a string."),
])
