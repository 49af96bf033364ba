"""Grading 03_ppo end to end with the real grader: the solution gets full marks, the untouched student
notebook gets 0 without crashing, and mutants (one bug each) land strictly in between.

Two grading runs: the ``grade`` budget for the solution, the student notebook, the mutant that hands in the
notebook's buggy GAE unfixed (InvertedPendulum-v5 rarely truncates, so its training check passes like the
solution's) and one whose flipped surrogate breaks learning (its training check fails: the grader trains it
for the whole grade budget); the ``smoke`` budget for the other mutants, whose unit checks are what they
test (in smoke every training check fails, 4k steps are far too few).
"""

import json

import pytest
from grading_support import ROOT, grade, mutant, why
from grading_support import statuses as check_statuses

pytestmark = pytest.mark.slow

ASSIGNMENT = "03_ppo"
FULL = 20.0
OPTIONS = dict(seed=5, jobs=2, cell_timeout_s=120, test_timeout_s=60, memory_mb=3000)
TRAINING = "ppo_inverted_pendulum"
SURROGATE_CHECKS = {"surrogate_loss", "approx_kl_and_clip_fraction", "surrogate_gradient"}
VALUE_CHECKS = {"value_loss_unclipped", "value_loss_clipped"}
GAE_CHECKS = {"time_limit_bootstrap", "gae_brute_force"}
DIAGNOSES = {"q1", "q2", "q3", "q4"}
UNIT_CHECKS = SURROGATE_CHECKS | VALUE_CHECKS | GAE_CHECKS | DIAGNOSES

# name -> (answer cell, text in the solution, replacement): one bug a student could make
MUTANTS = {
    # the bug of exercise 3 left in: a time limit treated like a termination
    "mutant_truncation": ("ex3_truncation_bug",
                          "delta = rewards[t] + gamma * (1.0 - buffer.terminated[t]) * next_v - values[t]",
                          "delta = rewards[t] + gamma * (1.0 - dones[t]) * next_values - values[t]"),
    # the clip applied the wrong way round: max instead of min, an optimistic bound that rewards large steps
    "mutant_clip_max": ("ex1_clipped_surrogate", "surrogate = torch.minimum(", "surrogate = torch.maximum("),
    # the value clip's pessimism inverted: min of the two errors instead of max
    "mutant_value_clip_min": ("ex2_value_loss", "torch.maximum(unclipped,", "torch.minimum(unclipped,"),
    # the surrogate minimized instead of maximized: every update makes good actions less likely
    "mutant_surrogate_sign": ("ex1_clipped_surrogate", "loss = -surrogate.mean()", "loss = surrogate.mean()"),
}


def _mutant(name: str):
    return mutant(ASSIGNMENT, MUTANTS, name)


def _grade(tmp_path_factory, submissions: dict, budget: str) -> dict:
    return grade(tmp_path_factory, ASSIGNMENT, submissions, budget, OPTIONS)


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    return _grade(tmp_path_factory, {"solution": ROOT / "solutions" / f"{ASSIGNMENT}.ipynb",
                                     "untouched": ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb",
                                     "mutant_truncation": _mutant("mutant_truncation"),
                                     "mutant_surrogate_sign": _mutant("mutant_surrogate_sign")}, "grade")


@pytest.fixture(scope="module")
def graded_smoke(tmp_path_factory):
    return _grade(tmp_path_factory, {name: _mutant(name) for name in ("mutant_clip_max", "mutant_value_clip_min")},
                  "smoke")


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
    assert sum(r >= 950 for r in details["per_seed_returns"].values()) >= 2, details["per_seed_returns"]
    assert set(details["curves"]) == set(details["per_seed_returns"]) and "0" not in details["curves"]
    for curve in details["curves"].values():
        assert len(curve["x"]) == len(curve["y"]) >= 2 and curve["x"][0] == 0 and curve["y"][-1] >= 1000
    assert details["reference"] == "curves/ppo_InvertedPendulum-v5.csv" and details["threshold"] == 950
    page = (graded["out"] / "solution" / "feedback.html").read_text()
    assert "20 / 20" in page and "data:image/png;base64," in page


def test_untouched_student_notebook_scores_zero_without_crashing(graded):
    rec = graded["records"]["untouched"]
    assert rec["status"] == "ok" and rec["score"] == 0, (rec["status"], rec["problems"])
    statuses = check_statuses(rec)
    assert {statuses[n] for n in UNIT_CHECKS - DIAGNOSES} == {"not_implemented"}, why(rec)
    assert statuses[TRAINING] in ("not_implemented", "failed"), why(rec)


def test_truncation_mutant_loses_exactly_the_gae_points(graded):
    rec = graded["records"]["mutant_truncation"]
    assert rec["status"] == "ok", rec["problems"]
    statuses = check_statuses(rec)
    assert {n for n, s in statuses.items() if s != "passed"} == GAE_CHECKS, why(rec)
    assert rec["score"] == FULL - 4
    msg = next(t["message"] for t in rec["tests"] if t["name"] == "time_limit_bootstrap")
    assert "treated as a termination" in msg  # the feedback names the bug


def test_a_mutant_that_breaks_learning_fails_the_training_check(graded):
    rec = graded["records"]["mutant_surrogate_sign"]
    statuses = check_statuses(rec)
    assert statuses["surrogate_loss"] == statuses["surrogate_gradient"] == "failed", why(rec)
    assert statuses[TRAINING] == "failed", why(rec)  # the grader trained it on the grade budget: no seed balances
    assert rec["score"] == FULL - 4 - 5


def test_clip_mutant_fails_the_surrogate_loss_and_gradient(graded_smoke):
    rec = graded_smoke["records"]["mutant_clip_max"]
    assert rec["status"] == "ok" and 0 < rec["score"] < FULL, why(rec)
    statuses = check_statuses(rec)
    assert statuses["surrogate_loss"] == statuses["surrogate_gradient"] == "failed", why(rec)
    assert all(statuses[n] == "passed" for n in UNIT_CHECKS - {"surrogate_loss", "surrogate_gradient"}), why(rec)
    assert statuses[TRAINING] == "failed"  # the smoke budget trains too briefly for anyone
    assert rec["score"] == FULL - 4 - 5


def test_value_clip_mutant_fails_only_the_clipped_value_loss(graded_smoke):
    rec = graded_smoke["records"]["mutant_value_clip_min"]
    assert rec["status"] == "ok" and 0 < rec["score"] < FULL, why(rec)
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    assert failing == {"value_loss_clipped", TRAINING}, why(rec)
    assert rec["score"] == FULL - 1 - 5


def test_grades_csv_lists_every_submission(graded, graded_smoke):
    for run in (graded, graded_smoke):
        rows = (run["out"] / "grades.csv").read_text().splitlines()
        assert rows[0] == "student,assignment,score,max_score,status,problems"
        assert sorted(r.split(",")[0] for r in rows[1:]) == sorted(run["records"])
        for student in run["records"]:
            assert json.loads((run["out"] / student / "results.json").read_text())["max_score"] == FULL
