"""The checks of 07_amp, run in-process on plain functions (no notebook, no kernel): with the answer key's
functions (and notebook 03's reference PPO pieces, notebook 09's observation and tracking terms) every public
and hidden check passes, and each planted bug below (one mistake a student could make) fails the hidden
checks it should, and only those, with a message that names the mistake, while its exercise's other checks
still pass.

Each probe runs as the grader runs it (:func:`rlkit.course.harness.evaluate_probe` over the namespace, the
inputs and the result through the JSON encoding); a probe that raises fails its check, as in the grader.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import torch

import rlkit.answer_key.imitation_math as key
from rlkit.answer_key import go2 as go2_key
from rlkit.answer_key import pg_math
from rlkit.budget import budget
from rlkit.course.exercise import Outcome, ProbeResult, Suite
from rlkit.course.harness import evaluate_probe
from rlkit.course.serialize import decode, encode
from rlkit.course.suites import hidden_suite, public_suite
from rlkit.envs.go2 import quat_rotate_inverse

ASSIGNMENT = "07_amp"
FUNCTIONS = ("amp_discriminator_loss", "amp_gradient_penalty", "amp_style_reward", "combined_reward")
PIECES = "ex1_your_pieces"  # notebook 03's and 09's checks, run here on the reference only (their own tests plant bugs)
MATH_POINTS = {PIECES: 6, "ex2_amp_observation": 3, "ex3_amp_discriminator_loss": 3,
               "ex4_amp_gradient_penalty": 3, "ex5_amp_style_reward": 2, "ex6_combined_reward": 2}
EXERCISE_POINTS = {**MATH_POINTS, "ex7_run_amp": 5, "ex8_concepts": 5}  # ex7 trains, ex8 asks
BUDGET = budget(ASSIGNMENT, "smoke")


def reference_namespace(**overrides: Callable[..., Any]) -> dict[str, Any]:
    """What a finished notebook's kernel holds: the five AMP functions, notebook 09's observation and tracking
    terms, and the three PPO pieces from notebook 03."""
    ns: dict[str, Any] = {"np": np, "torch": torch}
    ns.update({name: getattr(key, name) for name in FUNCTIONS})
    ns.update(amp_observation=go2_key.amp_observation, observation=go2_key.observation,
              tracking_lin_vel=go2_key.tracking_lin_vel, tracking_ang_vel=go2_key.tracking_ang_vel)
    ns.update(advantages_and_returns=pg_math.gae_targets, clipped_surrogate_loss=pg_math.clipped_surrogate_loss,
              value_loss=pg_math.value_loss)
    ns.update(overrides)
    return ns


def _roundtrip(x: Any) -> Any:
    return decode(json.loads(json.dumps(encode(x))))


def run_checks(suite: Suite, ns: dict[str, Any], exercise: str | None = None, seed: int = 0) -> dict[str, Outcome]:
    """{check name: outcome} of the suite's checks (of ``exercise``, or all), each probe evaluated as the
    grader's kernel evaluates it."""
    out = {}
    checks = suite.for_exercise(exercise) if exercise else [c for c in suite.checks if c.exercise in MATH_POINTS]
    for check in checks:
        probes, verify = check.make(np.random.default_rng(seed), BUDGET)
        results = []
        for probe in probes:
            record = json.loads(json.dumps(evaluate_probe(probe.code, _roundtrip(probe.inputs), ns)))
            results.append(ProbeResult(**{**record, "value": decode(record.get("value"))}))
        failed = next((r for r in results if not r.ok), None)
        out[check.name] = (Outcome.failed(f"your code raised {failed.error_line}") if failed is not None
                           else verify(results))
    return out


def failing(outcomes: dict[str, Outcome]) -> dict[str, str]:
    return {name: o.message for name, o in outcomes.items() if o.score < 1.0}


# ------------------------------------------------------------------ the suites' shape


def test_both_suites_grade_the_same_exercises_with_the_hidden_points():
    hidden, public = hidden_suite(ASSIGNMENT), public_suite(ASSIGNMENT)
    assert hidden.assignment == public.assignment == ASSIGNMENT
    assert hidden.exercises() == public.exercises() == list(EXERCISE_POINTS)
    for exercise, points in EXERCISE_POINTS.items():
        assert hidden.points(exercise) == public.points(exercise) == points, exercise
    assert {c.exercise for c in hidden.checks if c.kind == "training"} == {"ex7_run_amp"}
    (training,) = [c for c in hidden.checks if c.kind == "training"]
    assert (training.name, training.points, training.timeout_s) == ("amp_trot", 5, 660)
    assert all(c.hint for c in public.checks)
    assert len({c.name for c in hidden.checks}) == len(hidden.checks)
    assert len({c.name for c in public.checks}) == len(public.checks)
    assert {c.name for c in hidden.for_exercise(PIECES)} == {
        "ppo_surrogate", "ppo_value_loss", "ppo_gae", "observation", "tracking_lin_vel", "tracking_ang_vel"}


def test_each_hidden_probe_calls_one_student_function():
    """The release's leak search binds one function name per check: a probe may call only one."""
    from leak_search import exercise_names

    for check in hidden_suite(ASSIGNMENT).checks:
        if check.exercise not in MATH_POINTS:
            continue
        probes, _ = check.make(np.random.default_rng(0), BUDGET)
        names = {n for p in probes for n in exercise_names(p.code) if not n.isupper()}
        assert len(names) == 1, (check.name, names)


def test_the_concepts_answers_are_among_the_public_choices():
    from rlkit.course.public.nb07_amp import CHOICES
    from rlkit.grading.hidden.nb07_amp import CONCEPTS

    assert set(CONCEPTS) == set(CHOICES)
    assert {q: a for q, (a, _) in CONCEPTS.items()} == {"q1": "0", "q2": "no-actions", "q3": "smooth",
                                                         "q4": "later-phases", "q5": "no-gait"}
    assert all(answer in CHOICES[q] for q, (answer, _) in CONCEPTS.items())


def test_the_hidden_features_agree_with_rlkits_rotation():
    """The hidden checks' own rotation matrix is R(q): on random orientations R^T v is what
    quat_rotate_inverse computes (the answer key's way), so both conventions are the same."""
    from rlkit.grading.hidden.nb07_amp import _rotation, _to_base

    rng = np.random.default_rng(3)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v = rng.normal(size=(50, 3))
    np.testing.assert_allclose(_to_base(_rotation(q), v[:, None, :])[:, 0], quat_rotate_inverse(q, v), atol=1e-12)


# ------------------------------------------------------------------ the reference passes everything


def test_the_reference_passes_every_public_check():
    assert failing(run_checks(public_suite(ASSIGNMENT), reference_namespace())) == {}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_reference_passes_every_hidden_check(seed):
    outcomes = run_checks(hidden_suite(ASSIGNMENT), reference_namespace(), seed=seed)
    assert failing(outcomes) == {}
    assert set(outcomes) == {c.name for c in hidden_suite(ASSIGNMENT).checks if c.exercise in MATH_POINTS}


def test_float64_features_pass():
    def amp_observation_float64(state):
        return go2_key.amp_observation(state).astype(np.float64)

    ns = reference_namespace(amp_observation=amp_observation_float64)
    for suite in (hidden_suite(ASSIGNMENT), public_suite(ASSIGNMENT)):
        assert failing(run_checks(suite, ns, "ex2_amp_observation")) == {}


# ------------------------------------------------------------------ planted bugs


def _flat(x: torch.Tensor) -> torch.Tensor:
    return x.reshape(-1)


# ex2: the AMP observation


def _rotation_matrices(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def _features(s, feet: np.ndarray, joint_pos: np.ndarray | None = None) -> np.ndarray:
    n = len(s.base_pos)
    jp = s.joint_pos if joint_pos is None else joint_pos
    return np.concatenate([jp, feet.reshape(n, 12), s.base_lin_vel, s.base_ang_vel, s.joint_vel,
                           s.base_pos[:, 2:3]], axis=1).astype(np.float32)


def _relative(s) -> np.ndarray:
    return s.foot_pos - s.base_pos[:, None, :]


def _base_frame(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q)^T v for (N, 4, 3) vectors."""
    n = len(q)
    return quat_rotate_inverse(np.repeat(q, 4, axis=0), v.reshape(n * 4, 3)).reshape(n, 4, 3)


def obs_world_frame_feet(s):
    return _features(s, _relative(s))


def obs_rotation_not_inverse(s):
    return _features(s, np.einsum("nij,nkj->nki", _rotation_matrices(s.base_quat), _relative(s)))


def obs_base_not_subtracted(s):
    return _features(s, _base_frame(s.base_quat, s.foot_pos))


def obs_joint_offsets(s):
    return _features(s, _base_frame(s.base_quat, _relative(s)), joint_pos=s.joint_pos - s.default_pose)


def obs_no_height(s):
    return go2_key.amp_observation(s)[:, :42]


def obs_velocities_swapped(s):
    out = go2_key.amp_observation(s)
    return np.concatenate([out[:, :24], out[:, 27:30], out[:, 24:27], out[:, 30:]], axis=1)


def obs_feet_coordinate_major(s):
    return _features(s, _base_frame(s.base_quat, _relative(s)).transpose(0, 2, 1))


def obs_heading_only(s):
    w, x, y, z = s.base_quat.T
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    heading = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=1)
    return _features(s, _base_frame(heading, _relative(s)))


def obs_quaternion_xyzw(s):
    return _features(s, _base_frame(s.base_quat[:, [3, 0, 1, 2]], _relative(s)))


def obs_edits_state(s):
    s.foot_pos -= s.base_pos[:, None, :]  # in place: the state's own array
    return _features(s, _base_frame(s.base_quat, s.foot_pos))


def obs_squeezed(s):
    return go2_key.amp_observation(s).squeeze()


# ex3: the discriminator loss


def loss_swapped_targets(reference_scores, policy_scores):
    return key.amp_discriminator_loss(policy_scores, reference_scores)


def loss_no_half(reference_scores, policy_scores):
    return 2.0 * key.amp_discriminator_loss(reference_scores, policy_scores)


def loss_sum(reference_scores, policy_scores):
    r, p = _flat(reference_scores), _flat(policy_scores)
    return 0.5 * ((r - 1).square().sum() + (p + 1).square().sum())


def loss_concatenated_mean(reference_scores, policy_scores):
    r, p = _flat(reference_scores), _flat(policy_scores)
    return (torch.cat([r, p]) - torch.cat([torch.ones_like(r), -torch.ones_like(p)])).square().mean()


def loss_concatenated_not_flattened(reference_scores, policy_scores):
    targets = torch.cat([torch.ones(len(reference_scores)), -torch.ones(len(policy_scores))])
    return (torch.cat([reference_scores, policy_scores]) - targets).square().mean()


def loss_targets_one_zero(reference_scores, policy_scores):
    r, p = _flat(reference_scores), _flat(policy_scores)
    return 0.5 * ((r - 1).square().mean() + p.square().mean())


def loss_no_gradient(reference_scores, policy_scores):
    return torch.tensor(key.amp_discriminator_loss(reference_scores, policy_scores).item())


# ex4: the gradient penalty


def _input_grad(discriminator, inputs, create_graph=True):
    x = inputs.detach().requires_grad_(True)
    (grad,) = torch.autograd.grad(discriminator(x).sum(), x, create_graph=create_graph)
    return grad


def gp_norm_not_squared(discriminator, reference_inputs, w_gp=10.0):
    return 0.5 * w_gp * _input_grad(discriminator, reference_inputs).norm(dim=-1).mean()


def gp_one_centred(discriminator, reference_inputs, w_gp=10.0):
    return 0.5 * w_gp * (_input_grad(discriminator, reference_inputs).norm(dim=-1) - 1.0).square().mean()


def gp_w_gp_not_halved(discriminator, reference_inputs, w_gp=10.0):
    return w_gp * _input_grad(discriminator, reference_inputs).square().sum(-1).mean()


def gp_without_create_graph(discriminator, reference_inputs, w_gp=10.0):
    grad = _input_grad(discriminator, reference_inputs, create_graph=False)
    return 0.5 * w_gp * grad.square().sum(-1).mean()


def gp_sum_over_batch(discriminator, reference_inputs, w_gp=10.0):
    return 0.5 * w_gp * _input_grad(discriminator, reference_inputs).square().sum()


def gp_w_gp_ignored(discriminator, reference_inputs, w_gp=10.0):
    return 5.0 * _input_grad(discriminator, reference_inputs).square().sum(-1).mean()


def gp_inputs_as_given(discriminator, reference_inputs, w_gp=10.0):
    (grad,) = torch.autograd.grad(discriminator(reference_inputs).sum(), reference_inputs, create_graph=True)
    return 0.5 * w_gp * grad.square().sum(-1).mean()


# ex5: the style reward


def style_unclipped(scores):
    with torch.no_grad():
        return 1.0 - 0.25 * (_flat(scores) - 1.0) ** 2


def style_with_gradient(scores):
    return torch.clamp(1.0 - 0.25 * (_flat(scores) - 1.0) ** 2, min=0.0)


def style_not_flattened(scores):
    with torch.no_grad():
        return torch.clamp(1.0 - 0.25 * (scores - 1.0) ** 2, min=0.0)


def style_no_quarter(scores):
    with torch.no_grad():
        return torch.clamp(1.0 - (_flat(scores) - 1.0) ** 2, min=0.0)


# ex6: task and style combined


def combined_swapped_weights(task, style, w_task=0.5, w_style=0.5):
    return key.combined_reward(task, style, w_task=w_style, w_style=w_task)


def combined_unweighted_sum(task, style, w_task=0.5, w_style=0.5):
    return key.combined_reward(task, style, w_task=1.0, w_style=1.0)


def combined_weights_ignored(task, style, w_task=0.5, w_style=0.5):
    return key.combined_reward(task, style)


def combined_with_gradient(task, style, w_task=0.5, w_style=0.5):
    return w_task * _flat(task) + w_style * _flat(style)


def combined_not_flattened(task, style, w_task=0.5, w_style=0.5):
    with torch.no_grad():
        return w_task * task + w_style * style


ALL_OBS = {"amp_obs_layout", "amp_obs_rotation", "amp_obs_batch_state_untouched"}
ALL_LOSS = {"amp_loss_value", "amp_loss_gradient_and_shapes", "amp_loss_unequal_batches"}
ALL_GP = {"amp_gp_linear_weights", "amp_gp_per_row_norms", "amp_gp_parameter_gradient"}
# name -> (function, mutant, the hidden checks it fails (all of its exercise's others pass), a phrase of the
# failing checks' messages, whether the public self-check catches it too)
MUTANTS: dict[str, tuple[str, Callable[..., Any], set[str], str, bool]] = {
    "obs_world_frame_feet": ("amp_observation", obs_world_frame_feet,
                             {"amp_obs_rotation", "amp_obs_batch_state_untouched"}, "in the world frame", True),
    "obs_rotation_not_inverse": ("amp_observation", obs_rotation_not_inverse,
                                 {"amp_obs_rotation", "amp_obs_batch_state_untouched"}, "wrong way round", True),
    "obs_base_not_subtracted": ("amp_observation", obs_base_not_subtracted, ALL_OBS, "subtract base_pos", True),
    "obs_joint_offsets": ("amp_observation", obs_joint_offsets, ALL_OBS, "joint_pos - default_pose", True),
    "obs_no_height": ("amp_observation", obs_no_height, ALL_OBS, "base height (base_pos[:, 2]) is missing", True),
    "obs_velocities_swapped": ("amp_observation", obs_velocities_swapped, ALL_OBS, "They hold base_ang_vel", True),
    "obs_feet_coordinate_major": ("amp_observation", obs_feet_coordinate_major, ALL_OBS, "coordinate by coordinate",
                                  True),
    "obs_heading_only": ("amp_observation", obs_heading_only, {"amp_obs_rotation"}, "heading (yaw) alone", False),
    "obs_quaternion_xyzw": ("amp_observation", obs_quaternion_xyzw, ALL_OBS, "read as (x, y, z, w)", True),
    "obs_edits_state": ("amp_observation", obs_edits_state, {"amp_obs_batch_state_untouched"},
                        "changed the state's foot_pos", True),
    "obs_squeezed": ("amp_observation", obs_squeezed, {"amp_obs_batch_state_untouched"}, "no squeeze", True),
    "loss_swapped_targets": ("amp_discriminator_loss", loss_swapped_targets, ALL_LOSS, "targets swapped", True),
    "loss_no_half": ("amp_discriminator_loss", loss_no_half, ALL_LOSS, "twice the loss", True),
    "loss_sum": ("amp_discriminator_loss", loss_sum, ALL_LOSS, "sum over the samples", True),
    "loss_concatenated_mean": ("amp_discriminator_loss", loss_concatenated_mean, {"amp_loss_unequal_batches"},
                               "both batches together", True),
    "loss_concatenated_not_flattened": ("amp_discriminator_loss", loss_concatenated_not_flattened,
                                        {"amp_loss_gradient_and_shapes", "amp_loss_unequal_batches"}, "flatten", True),
    "loss_targets_one_zero": ("amp_discriminator_loss", loss_targets_one_zero, ALL_LOSS, "targets 1 and 0", True),
    "loss_no_gradient": ("amp_discriminator_loss", loss_no_gradient, ALL_LOSS, "does not require grad", True),
    "gp_norm_not_squared": ("amp_gradient_penalty", gp_norm_not_squared, ALL_GP, "on its square", True),
    "gp_one_centred": ("amp_gradient_penalty", gp_one_centred, ALL_GP, "notebook 06's (||grad|| - 1)^2", True),
    "gp_w_gp_not_halved": ("amp_gradient_penalty", gp_w_gp_not_halved, ALL_GP, "the weight is w_gp / 2", True),
    "gp_without_create_graph": ("amp_gradient_penalty", gp_without_create_graph, {"amp_gp_parameter_gradient"},
                                "create_graph=True", True),
    "gp_sum_over_batch": ("amp_gradient_penalty", gp_sum_over_batch, ALL_GP, "sum over the rows", True),
    "gp_w_gp_ignored": ("amp_gradient_penalty", gp_w_gp_ignored, {"amp_gp_linear_weights"}, "w_gp = 10", True),
    "gp_inputs_as_given": ("amp_gradient_penalty", gp_inputs_as_given, ALL_GP, "copy of them that requires grad",
                           True),
    "style_unclipped": ("amp_style_reward", style_unclipped, {"style_reward_clip_no_gradient"}, "clipped at 0", True),
    "style_with_gradient": ("amp_style_reward", style_with_gradient, {"style_reward_clip_no_gradient"},
                            "requires grad", True),
    "style_not_flattened": ("amp_style_reward", style_not_flattened, {"style_reward_values_and_shape"},
                            "drop the last dimension", True),
    "style_no_quarter": ("amp_style_reward", style_no_quarter, {"style_reward_values_and_shape"},
                         "factor 1/4 is missing", True),
    "combined_swapped_weights": ("combined_reward", combined_swapped_weights, {"combined_reward_weights"},
                                 "weights are swapped", True),
    "combined_unweighted_sum": ("combined_reward", combined_unweighted_sum,
                                {"combined_reward_weights", "combined_reward_shape_no_gradient"}, "task + style",
                                True),
    "combined_weights_ignored": ("combined_reward", combined_weights_ignored, {"combined_reward_weights"},
                                 "default weights", True),
    "combined_with_gradient": ("combined_reward", combined_with_gradient, {"combined_reward_shape_no_gradient"},
                               "requires grad", True),
    "combined_not_flattened": ("combined_reward", combined_not_flattened, {"combined_reward_shape_no_gradient"},
                               "flatten the inputs", True),
}
EXERCISE_OF = {"amp_observation": "ex2_amp_observation", "amp_discriminator_loss": "ex3_amp_discriminator_loss",
               "amp_gradient_penalty": "ex4_amp_gradient_penalty", "amp_style_reward": "ex5_amp_style_reward",
               "combined_reward": "ex6_combined_reward"}


@pytest.mark.parametrize("name", sorted(MUTANTS))
def test_a_planted_bug_fails_its_hidden_checks(name):
    function, mutant, expected, phrase, _ = MUTANTS[name]
    outcomes = run_checks(hidden_suite(ASSIGNMENT), reference_namespace(**{function: mutant}), EXERCISE_OF[function])
    bad = failing(outcomes)
    assert set(bad) == expected, bad
    assert any(phrase in message for message in bad.values()), bad
    assert all(o.score == 0.0 for n, o in outcomes.items() if n in expected)


@pytest.mark.parametrize("name", sorted(n for n, m in MUTANTS.items() if m[4]))
def test_a_planted_bug_fails_the_public_self_check(name):
    function, mutant, _, _, _ = MUTANTS[name]
    suite = public_suite(ASSIGNMENT)
    outcomes = run_checks(suite, reference_namespace(**{function: mutant}), EXERCISE_OF[function])
    assert set(failing(outcomes)) == {function}, failing(outcomes)


def test_a_stub_fails_every_check_of_its_exercise_as_not_implemented():
    def stub(*args, **kwargs):
        raise NotImplementedError("write me")

    for function, exercise in EXERCISE_OF.items():
        outcomes = run_checks(hidden_suite(ASSIGNMENT), reference_namespace(**{function: stub}), exercise)
        own = {n for n, o in outcomes.items() if "NotImplementedError" in o.message}
        assert own and own == set(failing(outcomes)), (function, failing(outcomes))
