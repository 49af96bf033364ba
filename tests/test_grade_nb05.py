"""Grading 05_d4pg end to end with the real grader: the solution gets full marks, the untouched student
notebook gets 0 without crashing, and mutants (one bug each) land strictly in between.

Two grading runs: the ``grade`` budget for the solution, the student notebook and a mutant with the classic
C51 projection bug (the mass of atoms that land exactly on the grid is lost: the trainer refuses the first
target whose rows do not sum to 1, which ends a seed's run early); the ``smoke`` budget for the
mutants whose unit checks are what they test (in smoke every training check fails, 1.5k steps are far too
few): an n-step return that runs past a truncation into the next episode, and importance weights that are
not divided by their maximum.
"""

import json

import pytest
from grading_support import ROOT, grade, mutant, why
from grading_support import statuses as check_statuses

pytestmark = pytest.mark.slow

ASSIGNMENT = "05_d4pg"
FULL = 25.0
OPTIONS = dict(seed=5, jobs=2, cell_timeout_s=120, test_timeout_s=60, memory_mb=3000)
TRAINING = "d4pg_pendulum"
DDPG_CHECKS = {"ddpg_actor_loss", "ddpg_polyak", "ddpg_noisy_action"}
PROJECTION_CHECKS = {"projection_random", "projection_outside_support", "projection_on_atoms",
                     "projection_per_sample_discount", "projection_no_gradient"}
LOSS_CHECKS = {"critic_loss_value", "critic_loss_gradient"}
N_STEP_CHECKS = {"n_step_no_end", "n_step_terminations", "n_step_truncations"}
WEIGHT_CHECKS = {"weights_formula", "weights_beta_0_and_1"}
CONCEPTS = {"q1", "q2", "q3", "q4", "q5"}
UNIT_CHECKS = DDPG_CHECKS | PROJECTION_CHECKS | LOSS_CHECKS | N_STEP_CHECKS | WEIGHT_CHECKS | CONCEPTS

# name -> (answer cell, text in the solution, replacement): one bug a student could make
MUTANTS = {
    # C51 as first published: an atom hit exactly (floor == ceil) gives both neighbours weight 0
    "mutant_lost_mass": ("ex2_projection",
                         "p * (upper.to(z.dtype) + (lower == upper).to(z.dtype) - b))",
                         "p * (upper.to(z.dtype) - b))"),
    # a time limit not treated as an end of the window: the sum runs on into the next episode
    "mutant_n_step_past_truncation": ("ex4_n_step", "ended = terminated.bool() | truncated.bool()",
                                      "ended = terminated.bool()"),
    # the importance weights not normalized by their maximum
    "mutant_weights_unnormalized": ("ex5_per", "return (w / w.max()).float()", "return w.float()"),
}


def _mutant(name: str):
    return mutant(ASSIGNMENT, MUTANTS, name)


def _grade(tmp_path_factory, submissions: dict, budget: str) -> dict:
    return grade(tmp_path_factory, ASSIGNMENT, submissions, budget, OPTIONS)


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    return _grade(tmp_path_factory, {"solution": ROOT / "solutions" / f"{ASSIGNMENT}.ipynb",
                                     "untouched": ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb",
                                     "mutant_lost_mass": _mutant("mutant_lost_mass")}, "grade")


@pytest.fixture(scope="module")
def graded_smoke(tmp_path_factory):
    return _grade(tmp_path_factory, {name: _mutant(name) for name in ("mutant_n_step_past_truncation",
                                                                      "mutant_weights_unnormalized")}, "smoke")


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
    for curve in details["curves"].values():
        assert len(curve["x"]) == len(curve["y"]) >= 2 and curve["x"][0] == 0
        assert curve["x"][-1] <= 10_000  # the grade budget, stopped early once an evaluation reached -200
    assert details["reference"] == "curves/d4pg-ablation_Pendulum-v1.csv" and details["threshold"] == -200
    page = (graded["out"] / "solution" / "feedback.html").read_text()
    assert "25 / 25" in page and "data:image/png;base64," in page


def test_untouched_student_notebook_scores_zero_without_crashing(graded):
    rec = graded["records"]["untouched"]
    assert rec["status"] == "ok" and rec["score"] == 0, (rec["status"], rec["problems"])
    statuses = check_statuses(rec)
    assert {statuses[n] for n in UNIT_CHECKS - CONCEPTS} == {"not_implemented"}, why(rec)
    assert statuses[TRAINING] in ("not_implemented", "failed"), why(rec)


def test_the_c51_mass_loss_bug_fails_the_projection_and_stops_training(graded):
    rec = graded["records"]["mutant_lost_mass"]
    assert rec["status"] == "ok", rec["problems"]
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    # random supports and rewards almost never land exactly on an atom; the clip at v_min / v_max always does
    assert {"projection_on_atoms", "projection_outside_support", TRAINING} <= failing, why(rec)
    assert failing <= PROJECTION_CHECKS | {TRAINING}, why(rec)
    messages = {t["name"]: t["message"] for t in rec["tests"]}
    assert "l == u" in messages["projection_on_atoms"]  # the feedback names the bug
    # the trainer refuses the first target that lost mass and names the bug; a seed whose targets never hit
    # an atom exactly (rare at Pendulum's [-850, 0] support) may still learn, for partial credit at most
    training = next(t for t in rec["tests"] if t["name"] == TRAINING)
    assert training["status"] in ("failed", "partial") and training["points"] <= 2.5, training
    assert "l == u" in training["message"], training["message"]
    assert rec["score"] == FULL - (len(failing) - 1) - (5 - training["points"])


def test_an_n_step_return_that_runs_past_a_truncation_fails_that_check(graded_smoke):
    rec = graded_smoke["records"]["mutant_n_step_past_truncation"]
    assert rec["status"] == "ok" and 0 < rec["score"] < FULL, why(rec)
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    assert failing == {"n_step_truncations", TRAINING}, why(rec)
    message = next(t["message"] for t in rec["tests"] if t["name"] == "n_step_truncations")
    assert "first end" in message
    assert rec["score"] == FULL - 1 - 5


def test_unnormalized_weights_fail_the_weight_checks_only(graded_smoke):
    rec = graded_smoke["records"]["mutant_weights_unnormalized"]
    # the notebook's own prioritized-replay demo refuses weights above 1, naming the fix: the grader reports it
    assert rec["status"] == "exception" and 0 < rec["score"] < FULL, why(rec)
    (problem,) = rec["problems"]["exception"]
    assert "importance_weights returned weights outside (0, 1]" in problem and "by its maximum" in problem
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    assert failing == WEIGHT_CHECKS | {TRAINING}, why(rec)
    message = next(t["message"] for t in rec["tests"] if t["name"] == "weights_formula")
    assert "not divided by their maximum" in message
    assert rec["score"] == FULL - 2 - 5


def test_grades_csv_lists_every_submission(graded, graded_smoke):
    for run in (graded, graded_smoke):
        rows = (run["out"] / "grades.csv").read_text().splitlines()
        assert rows[0] == "student,assignment,score,max_score,status,problems"
        assert sorted(r.split(",")[0] for r in rows[1:]) == sorted(run["records"])
        for student in run["records"]:
            assert json.loads((run["out"] / student / "results.json").read_text())["max_score"] == FULL
