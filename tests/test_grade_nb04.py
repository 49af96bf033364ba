"""Grading 04_ddpg end to end with the real grader: the solution gets full marks, the untouched student
notebook gets 0 without crashing, and mutants (one bug each) land strictly in between.

Two grading runs: the ``grade`` budget for the solution, the student notebook, and two mutants that break
training: one whose actor loss climbs the critic's negative (+Q instead of -Q: the actor learns nothing, so
the grader trains its 3 seeds for the whole grade budget, the worst case of a grading) and one whose
exploration noise is not clipped (the trainer refuses the first out-of-bounds action, on every seed); the
``smoke`` budget for the mutants whose unit checks are what they test (in smoke every training check fails,
1.5k steps are far too few): a critic target that bootstraps on terminations (Pendulum never terminates, so
only the unit checks can see it) and a Polyak update with tau and 1 - tau swapped.
"""

import json

import pytest
from grading_support import ROOT, grade, mutant, why
from grading_support import statuses as check_statuses

pytestmark = pytest.mark.slow

ASSIGNMENT = "04_ddpg"
FULL = 25.0
OPTIONS = dict(seed=5, jobs=2, cell_timeout_s=120, test_timeout_s=60, memory_mb=3000)
TRAINING = "td3_pendulum"
CRITIC_CHECKS = {"critic_target_random", "critic_target_per_sample_gamma", "critic_target_terminated_rows",
                 "critic_target_no_gradient"}
POLYAK_CHECKS = {"polyak_formula", "polyak_tau_0_and_1", "polyak_in_place_no_grad"}
ACTOR_CHECKS = {"actor_loss_value", "actor_loss_gradient", "actor_loss_leaves_critic"}
NOISE_CHECKS = {"noisy_action_bounds", "noisy_action_std", "noisy_action_asymmetric_bounds"}
TD3_CHECKS = {"td3_target", "smoothing_noise_clip", "smoothing_bounds"}
CONCEPTS = {"q1", "q2", "q3", "q4"}
UNIT_CHECKS = CRITIC_CHECKS | POLYAK_CHECKS | ACTOR_CHECKS | NOISE_CHECKS | TD3_CHECKS | CONCEPTS

# name -> (answer cell, text in the solution, replacement): one bug a student could make
MUTANTS = {
    # a terminal state bootstrapped like any other: (1 - terminated) dropped
    "mutant_bootstrap_terminations": ("ex1_critic_target", "not_done = 1.0 - terminated.float()",
                                      "not_done = 1.0 + 0.0 * terminated.float()"),
    # tau weighting the target instead of the online net: the target jumps to the online net every update
    "mutant_polyak_swapped": ("ex2_polyak", "target_param.mul_(1.0 - tau).add_(tau * param)",
                              "target_param.mul_(tau).add_((1.0 - tau) * param)"),
    # the actor loss with the wrong sign: the actor descends the critic instead of climbing it
    "mutant_actor_sign": ("ex3_actor_loss", "return -critic(obs, actor(obs)).mean()",
                          "return critic(obs, actor(obs)).mean()"),
    # the noisy action left unclipped: actions leave the bounds
    "mutant_noise_unclipped": ("ex4_noisy_action", "return torch.clamp(noisy, low, high)", "return noisy"),
}


def _mutant(name: str):
    return mutant(ASSIGNMENT, MUTANTS, name)


def _grade(tmp_path_factory, submissions: dict, budget: str) -> dict:
    return grade(tmp_path_factory, ASSIGNMENT, submissions, budget, OPTIONS)


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    return _grade(tmp_path_factory, {"solution": ROOT / "solutions" / f"{ASSIGNMENT}.ipynb",
                                     "untouched": ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb",
                                     "mutant_actor_sign": _mutant("mutant_actor_sign"),
                                     "mutant_noise_unclipped": _mutant("mutant_noise_unclipped")}, "grade")


@pytest.fixture(scope="module")
def graded_smoke(tmp_path_factory):
    return _grade(tmp_path_factory, {name: _mutant(name) for name in ("mutant_bootstrap_terminations",
                                                                      "mutant_polyak_swapped")}, "smoke")


def test_solution_gets_full_marks(graded):
    rec = graded["records"]["solution"]
    assert rec["status"] == "ok" and not rec["problems"], rec["problems"]
    assert rec["score"] == rec["max_score"] == FULL, why(rec)
    assert set(check_statuses(rec).values()) == {"passed"}
    assert set(check_statuses(rec)) == UNIT_CHECKS | {TRAINING}


def test_training_check_reports_each_seed_against_the_reference(graded):
    test = next(t for t in graded["records"]["solution"]["tests"] if t["name"] == TRAINING)
    assert test["kind"] == "training"
    details = test["details"]
    assert len(details["per_seed_returns"]) == 3  # seeds the grader drew, not the budget's 0, 1, 2
    assert sum(r >= -200 for r in details["per_seed_returns"].values()) >= 2, details["per_seed_returns"]
    assert set(details["curves"]) == set(details["per_seed_returns"]) and "0" not in details["curves"]
    for curve in details["curves"].values():
        assert len(curve["x"]) == len(curve["y"]) >= 2 and curve["x"][0] == 0
        assert curve["x"][-1] <= 10_000  # the grade budget, stopped early once an evaluation reached -200
    assert details["reference"] == "curves/td3_Pendulum-v1.csv" and details["threshold"] == -200
    page = (graded["out"] / "solution" / "feedback.html").read_text()
    assert "25 / 25" in page and "data:image/png;base64," in page


def test_untouched_student_notebook_scores_zero_without_crashing(graded):
    rec = graded["records"]["untouched"]
    assert rec["status"] == "ok" and rec["score"] == 0, (rec["status"], rec["problems"])
    statuses = check_statuses(rec)
    assert {statuses[n] for n in UNIT_CHECKS - CONCEPTS} == {"not_implemented"}, why(rec)
    assert statuses[TRAINING] in ("not_implemented", "failed"), why(rec)


def test_a_mutant_that_breaks_learning_fails_the_training_check(graded):
    rec = graded["records"]["mutant_actor_sign"]
    assert rec["status"] == "ok", rec["problems"]
    statuses = check_statuses(rec)
    assert {n for n, s in statuses.items() if s != "passed"} == ACTOR_CHECKS | {TRAINING}, why(rec)
    test = next(t for t in rec["tests"] if t["name"] == TRAINING)
    # the grader trained every seed for the whole grade budget: none reached the bar
    assert all(r < -200 for r in test["details"]["per_seed_returns"].values()), test["details"]["per_seed_returns"]
    assert all(c["x"][-1] == 10_000 for c in test["details"]["curves"].values()), test["details"]["curves"]
    assert rec["score"] == FULL - 3 - 5


def test_unclipped_noise_fails_its_checks_and_stops_training(graded):
    rec = graded["records"]["mutant_noise_unclipped"]
    assert rec["status"] == "ok", rec["problems"]
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    # the std check samples actions far from the bounds: whether one of them crosses a bound is up to the draw
    assert {"noisy_action_bounds", "noisy_action_asymmetric_bounds", TRAINING} <= failing, why(rec)
    assert failing <= NOISE_CHECKS | {TRAINING}, why(rec)
    messages = {t["name"]: t["message"] for t in rec["tests"]}
    assert "clip the noisy action" in messages["noisy_action_bounds"]
    assert "noisy_action" in messages[TRAINING]  # the trainer's refusal names the function to fix
    assert rec["score"] == FULL - (len(failing) - 1) - 5


def test_termination_mutant_loses_the_target_points(graded_smoke):
    rec = graded_smoke["records"]["mutant_bootstrap_terminations"]
    assert rec["status"] == "ok" and 0 < rec["score"] < FULL, why(rec)
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    # the per-sample-gamma batches hold terminated rows too; td3_target reuses critic_target
    assert failing == CRITIC_CHECKS - {"critic_target_no_gradient"} | {"td3_target", TRAINING}, why(rec)
    message = next(t["message"] for t in rec["tests"] if t["name"] == "critic_target_random")
    assert "a terminal state has no future" in message  # the feedback names the bug
    assert rec["score"] == FULL - 3 - 1 - 5


def test_swapped_polyak_fails_the_formula_checks_only(graded_smoke):
    rec = graded_smoke["records"]["mutant_polyak_swapped"]
    assert rec["status"] == "ok" and 0 < rec["score"] < FULL, why(rec)
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    assert failing == {"polyak_formula", "polyak_tau_0_and_1", TRAINING}, why(rec)  # still in place, no grad
    message = next(t["message"] for t in rec["tests"] if t["name"] == "polyak_formula")
    assert "tau is the weight of the online net" in message
    assert rec["score"] == FULL - 2 - 5


def test_grades_csv_lists_every_submission(graded, graded_smoke):
    for run in (graded, graded_smoke):
        rows = (run["out"] / "grades.csv").read_text().splitlines()
        assert rows[0] == "student,assignment,score,max_score,status,problems"
        assert sorted(r.split(",")[0] for r in rows[1:]) == sorted(run["records"])
        for student in run["records"]:
            assert json.loads((run["out"] / student / "results.json").read_text())["max_score"] == FULL
