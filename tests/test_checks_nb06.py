"""The checks of 06_gail, run in-process on plain functions (no notebook, no kernel): with the answer key's
functions (and notebook 03's reference PPO pieces) every public and hidden check passes, and each planted bug
below (one mistake a student could make) fails the hidden checks it should, and only those, with a message
that names the mistake, while its exercise's other checks still pass.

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
from torch.nn import functional

import rlkit.answer_key.imitation_math as key
from rlkit.answer_key import pg_math
from rlkit.budget import budget
from rlkit.course.exercise import Outcome, ProbeResult, Suite
from rlkit.course.harness import evaluate_probe
from rlkit.course.serialize import decode, encode
from rlkit.course.suites import hidden_suite, public_suite
from rlkit.nets import CategoricalActor

ASSIGNMENT = "06_gail"
FUNCTIONS = ("discriminator_loss", "lsgan_loss", "lsgan_reward", "gail_reward", "gradient_penalty", "bc_loss")
MATH_POINTS = {"ex1_your_ppo": 3, "ex2_discriminator_loss": 3, "ex3_lsgan": 3, "ex4_gail_reward": 3,
               "ex5_gradient_penalty": 3, "ex6_bc_loss": 2}  # the exercises these tests run (ex7 trains, ex8 asks)
EXERCISE_POINTS = {**MATH_POINTS, "ex7_run_gail": 5, "ex8_concepts": 5}
BUDGET = budget("03_ppo", "smoke")  # no 06_gail check reads the budget (the PPO ones do not either)


def reference_namespace(**overrides: Callable[..., Any]) -> dict[str, Any]:
    """What a finished notebook's kernel holds: the six functions and the three PPO pieces from notebook 03."""
    ns: dict[str, Any] = {"np": np, "torch": torch}
    ns.update({name: getattr(key, name) for name in FUNCTIONS})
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
    assert {c.exercise for c in hidden.checks if c.kind == "training"} == {"ex7_run_gail"}
    assert all(c.hint for c in public.checks)
    assert len({c.name for c in hidden.checks}) == len(hidden.checks)


def test_each_hidden_probe_calls_one_student_function():
    """The release's leak search binds one function name per check: a probe may call only one."""
    from leak_search import exercise_names

    for check in hidden_suite(ASSIGNMENT).checks:
        if check.exercise not in MATH_POINTS:
            continue
        probes, _ = check.make(np.random.default_rng(0), BUDGET)
        names = {n for p in probes for n in exercise_names(p.code) if not n.isupper()}
        assert len(names) == 1, (check.name, names)


# ------------------------------------------------------------------ the reference passes everything


def test_the_reference_passes_every_public_check():
    assert failing(run_checks(public_suite(ASSIGNMENT), reference_namespace())) == {}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_reference_passes_every_hidden_check(seed):
    outcomes = run_checks(hidden_suite(ASSIGNMENT), reference_namespace(), seed=seed)
    assert failing(outcomes) == {}
    assert set(outcomes) == {c.name for c in hidden_suite(ASSIGNMENT).checks if c.exercise in MATH_POINTS}


# ------------------------------------------------------------------ planted bugs


def _flat(x: torch.Tensor) -> torch.Tensor:
    return x.reshape(-1)


# ex2: the discriminator loss


def bce_swapped_labels(expert_logits, policy_logits):
    return key.discriminator_loss(policy_logits, expert_logits)


def bce_sum(expert_logits, policy_logits):
    return key.discriminator_loss(expert_logits, policy_logits) * (expert_logits.numel() + policy_logits.numel())


def bce_log_of_sigmoid(expert_logits, policy_logits):
    e, p = torch.sigmoid(_flat(expert_logits)), torch.sigmoid(_flat(policy_logits))
    return -0.5 * (torch.log(e).mean() + torch.log(1 - p).mean())


def bce_on_probabilities(expert_logits, policy_logits):  # torch clamps the log at -100: finite, and wrong
    d = torch.sigmoid(torch.cat([_flat(expert_logits), _flat(policy_logits)]))
    labels = torch.cat([torch.ones(expert_logits.numel()), torch.zeros(policy_logits.numel())])
    return functional.binary_cross_entropy(d, labels)


def bce_not_flattened(expert_logits, policy_logits):
    logits = torch.cat([expert_logits, policy_logits])
    labels = torch.cat([torch.ones(len(expert_logits)), torch.zeros(len(policy_logits))])
    return functional.binary_cross_entropy_with_logits(logits, labels)


# ex3: LSGAN


def lsgan_swapped_targets(expert_scores, policy_scores):
    return key.lsgan_loss(policy_scores, expert_scores)


def lsgan_no_half(expert_scores, policy_scores):
    return 2.0 * key.lsgan_loss(expert_scores, policy_scores)


def lsgan_reward_unclipped(scores):
    with torch.no_grad():
        return 1.0 - 0.25 * (_flat(scores) - 1.0) ** 2


def lsgan_reward_with_gradient(scores):
    return torch.clamp(1.0 - 0.25 * (_flat(scores) - 1.0) ** 2, min=0.0)


# ex4: the GAIL reward


def gail_reward_log_of_sigmoid(logits, kind="survival"):
    if kind == "survival":
        with torch.no_grad():
            return -torch.log(1 - torch.sigmoid(_flat(logits)))
    return key.gail_reward(logits, kind)


def gail_reward_kinds_swapped(logits, kind="survival"):
    swap = {"survival": "termination", "termination": "survival"}
    return key.gail_reward(logits, swap.get(kind, kind))


def gail_reward_unknown_kind_is_survival(logits, kind="survival"):
    return key.gail_reward(logits, kind if kind in ("survival", "termination", "airl") else "survival")


def gail_reward_with_gradient(logits, kind="survival"):
    x = _flat(logits)
    return {"survival": functional.softplus(x), "termination": -functional.softplus(-x), "airl": x * 1.0}[kind]


# ex5: the gradient penalty


def _input_grad(discriminator, inputs, create_graph=True):
    x = inputs.detach().requires_grad_(True)
    (grad,) = torch.autograd.grad(discriminator(x).sum(), x, create_graph=create_graph)
    return grad


def gp_norm_squared(discriminator, inputs, target_norm=1.0):
    return (_input_grad(discriminator, inputs).square().sum(-1) - target_norm).square().mean()


def gp_sum_over_batch(discriminator, inputs, target_norm=1.0):
    return (_input_grad(discriminator, inputs).norm(dim=-1) - target_norm).square().sum()


def gp_without_create_graph(discriminator, inputs, target_norm=1.0):
    return (_input_grad(discriminator, inputs, create_graph=False).norm(dim=-1) - target_norm).square().mean()


def gp_target_norm_ignored(discriminator, inputs, target_norm=1.0):
    return (_input_grad(discriminator, inputs).norm(dim=-1) - 1.0).square().mean()


def gp_wrt_parameters(discriminator, inputs, target_norm=1.0):
    params = list(discriminator.parameters())
    grads = torch.autograd.grad(discriminator(inputs).sum(), params, create_graph=True)
    return (torch.cat([g.reshape(-1) for g in grads]).norm() - target_norm).square()


def gp_inputs_as_given(discriminator, inputs, target_norm=1.0):
    (grad,) = torch.autograd.grad(discriminator(inputs).sum(), inputs, create_graph=True)
    return (grad.norm(dim=-1) - target_norm).square().mean()


# ex6: behaviour cloning


def bc_sum_over_batch(actor, obs, actions):
    return key.bc_loss(actor, obs, actions) * len(obs)


def bc_mean_over_elements(actor, obs, actions):
    if hasattr(actor, "log_prob"):
        return key.bc_loss(actor, obs, actions)
    return (actor(obs) - actions).square().mean()


def bc_regression_for_everything(actor, obs, actions):
    if isinstance(actor, CategoricalActor):
        return key.bc_loss(actor, obs, actions)
    return (actor(obs) - actions).square().sum(-1).mean()


def bc_plus_log_likelihood(actor, obs, actions):
    if hasattr(actor, "log_prob"):
        return actor.log_prob(obs, actions).mean()
    return key.bc_loss(actor, obs, actions)


# name -> (function, mutant, the hidden checks it fails (all of its exercise's others pass), a phrase of the
# first failing check's message, whether the public self-check catches it too)
MUTANTS: dict[str, tuple[str, Callable[..., Any], set[str], str, bool]] = {
    "bce_swapped_labels": ("discriminator_loss", bce_swapped_labels,
                           {"bce_value", "bce_large_logits", "bce_gradient_and_shapes"}, "labels swapped", True),
    "bce_sum": ("discriminator_loss", bce_sum, {"bce_value", "bce_large_logits", "bce_gradient_and_shapes"},
                "sum over the samples", True),
    "bce_log_of_sigmoid": ("discriminator_loss", bce_log_of_sigmoid, {"bce_large_logits"}, "not a finite number",
                           True),
    "bce_on_probabilities": ("discriminator_loss", bce_on_probabilities, {"bce_large_logits"}, "clamps", True),
    "bce_not_flattened": ("discriminator_loss", bce_not_flattened, {"bce_gradient_and_shapes"}, "flatten", True),
    "lsgan_swapped_targets": ("lsgan_loss", lsgan_swapped_targets, {"lsgan_loss"}, "targets swapped", True),
    "lsgan_no_half": ("lsgan_loss", lsgan_no_half, {"lsgan_loss"}, "twice the loss", True),
    "lsgan_reward_unclipped": ("lsgan_reward", lsgan_reward_unclipped, {"lsgan_reward_clip_no_gradient"},
                               "clipped at 0", True),
    "lsgan_reward_with_gradient": ("lsgan_reward", lsgan_reward_with_gradient, {"lsgan_reward_clip_no_gradient"},
                                   "requires grad", True),
    "gail_reward_log_of_sigmoid": ("gail_reward", gail_reward_log_of_sigmoid, {"gail_reward_survival"},
                                   "NaN or inf", True),
    "gail_reward_kinds_swapped": ("gail_reward", gail_reward_kinds_swapped,
                                  {"gail_reward_survival", "gail_reward_termination"}, "That is the termination",
                                  True),
    "gail_reward_unknown_kind_is_survival": ("gail_reward", gail_reward_unknown_kind_is_survival,
                                             {"gail_reward_airl_unknown_kind_no_gradient"}, "must raise ValueError",
                                             True),
    "gail_reward_with_gradient": ("gail_reward", gail_reward_with_gradient,
                                  {"gail_reward_airl_unknown_kind_no_gradient"}, "requires grad", True),
    "gp_norm_squared": ("gradient_penalty", gp_norm_squared,
                        {"gp_linear_target_norms", "gp_per_row_norms", "gp_parameter_gradient"}, "squared norm", True),
    "gp_sum_over_batch": ("gradient_penalty", gp_sum_over_batch,
                          {"gp_linear_target_norms", "gp_per_row_norms", "gp_parameter_gradient"},
                          "sum over the rows", True),
    "gp_without_create_graph": ("gradient_penalty", gp_without_create_graph, {"gp_parameter_gradient"},
                                "carries no gradient", True),
    "gp_target_norm_ignored": ("gradient_penalty", gp_target_norm_ignored, {"gp_linear_target_norms"},
                               "target norm 1", True),
    "gp_wrt_parameters": ("gradient_penalty", gp_wrt_parameters,
                          {"gp_linear_target_norms", "gp_per_row_norms", "gp_parameter_gradient"}, "expected mean",
                          True),
    "gp_inputs_as_given": ("gradient_penalty", gp_inputs_as_given,
                           {"gp_linear_target_norms", "gp_per_row_norms", "gp_parameter_gradient"},
                           "copy of them that requires grad", True),
    "bc_sum_over_batch": ("bc_loss", bc_sum_over_batch, {"bc_stochastic", "bc_deterministic"},
                          "sum over the batch", True),
    "bc_mean_over_elements": ("bc_loss", bc_mean_over_elements, {"bc_deterministic"}, "mean over every element",
                              True),
    "bc_regression_for_everything": ("bc_loss", bc_regression_for_everything, {"bc_stochastic"},
                                     "squared error of the mean", True),
    "bc_plus_log_likelihood": ("bc_loss", bc_plus_log_likelihood, {"bc_stochastic"}, "sign is flipped", True),
}
EXERCISE_OF = {"discriminator_loss": "ex2_discriminator_loss", "lsgan_loss": "ex3_lsgan", "lsgan_reward": "ex3_lsgan",
               "gail_reward": "ex4_gail_reward", "gradient_penalty": "ex5_gradient_penalty", "bc_loss": "ex6_bc_loss"}


@pytest.mark.parametrize("name", sorted(MUTANTS))
def test_a_planted_bug_fails_its_hidden_checks(name):
    function, mutant, expected, phrase, _ = MUTANTS[name]
    exercise = EXERCISE_OF[function]
    outcomes = run_checks(hidden_suite(ASSIGNMENT), reference_namespace(**{function: mutant}), exercise)
    bad = failing(outcomes)
    assert set(bad) == expected, bad
    assert any(phrase in message for message in bad.values()), bad
    assert all(o.score == 0.0 for n, o in outcomes.items() if n in expected)


@pytest.mark.parametrize("name", sorted(n for n, m in MUTANTS.items() if m[4]))
def test_a_planted_bug_fails_the_public_self_check(name):
    function, mutant, _, _, _ = MUTANTS[name]
    suite = public_suite(ASSIGNMENT)
    outcomes = run_checks(suite, reference_namespace(**{function: mutant}), EXERCISE_OF[function])
    own = [c.name for c in suite.for_exercise(EXERCISE_OF[function]) if c.name == function]
    assert set(failing(outcomes)) == set(own), failing(outcomes)


def test_a_stub_fails_every_check_of_its_exercise_as_not_implemented():
    def stub(*args, **kwargs):
        raise NotImplementedError("write me")

    for function, exercise in EXERCISE_OF.items():
        outcomes = run_checks(hidden_suite(ASSIGNMENT), reference_namespace(**{function: stub}), exercise)
        own = {n for n, o in outcomes.items() if "NotImplementedError" in o.message}
        assert own and own == set(failing(outcomes)), (function, failing(outcomes))
