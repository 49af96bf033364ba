"""Grading 08_reward_design_hammer end to end with the real grader: the solution gets full marks, the untouched
student notebook gets 0 without crashing, and mutants (one bug each) land strictly in between.

Two grading runs: the ``grade`` budget for the solution, the untouched notebook and a mutant whose PPO
cannot learn (the grader trains each submission's pieces on 2 seeds at once, at most 200k steps, stopping a
seed once it drives the nail from 80 % of the eval start states; the mutant trains for all 200k), and the
``smoke`` budget for the mutants, so that their training checks do not spend the grade budget (in smoke every
training check fails, 4k steps are far too few to drive a nail; only their unit checks count).
"""

import json

import pytest
from grading_support import ROOT, grade, mutant, why
from grading_support import statuses as check_statuses

pytestmark = pytest.mark.slow

ASSIGNMENT = "08_reward_design_hammer"
FULL = 21.0
OPTIONS = dict(seed=5, jobs=2, cell_timeout_s=120, test_timeout_s=60, memory_mb=3000)
TRAINING = "ppo_hammer"
TERM_CHECKS = {"align_reward", "grasp_reward", "lift_reward", "move_reward", "overshoot_penalty", "slow_penalty",
               "redundant_penalty"}
QUESTIONS = {"q1", "q2", "q3", "q4"}
PPO_CHECKS = {"ppo_surrogate", "ppo_value_loss", "ppo_gae"}
UNIT_CHECKS = PPO_CHECKS | TERM_CHECKS | {"weights"} | QUESTIONS

# name -> (answer cell, text in the solution, replacement): one bug a student could make
MUTANTS = {
    # the V instead of the bowl: a linear lift term
    "mutant_lift_linear": ("ex1_progress_terms", "return 1.0 - min(off, 1.0) ** 2", "return 1.0 - min(off, 1.0)"),
    # the grasp paid in full for a pinch on the table (the drag-it-along loophole)
    "mutant_grasp_pinch_pays_all": ("ex1_progress_terms",
                                    "return 0.5 * float(bool(pinched)) + 0.5 * float(bool(lifted))",
                                    "return float(bool(pinched))"),
    # the overshoot margin forgotten
    "mutant_overshoot_no_margin": ("ex2_penalty_terms", "past = (face_x - nail_x - OVERSHOOT_MARGIN) / OVERSHOOT_RANGE",
                                   "past = (face_x - nail_x) / OVERSHOOT_RANGE"),
    # nearly everything on move: the hacked weighting handed in as the answer to exercise 3
    "mutant_bad_weights": ("ex3_weights", '"move": 2.5,', '"move": 100.0,'),
    # the value loss without its 1/2 (notebook 03's exercise 2, pasted wrong)
    "mutant_value_loss_no_half": ("ex4_your_ppo", "return 0.5 * unclipped.mean()", "return unclipped.mean()"),
    # the return taken for the measure of the task
    "mutant_q3_return": ("ex6_hacking", '"q3": "success_rate"', '"q3": "return"'),
    # the PPO surrogate minimized instead of maximized: trained for the whole grade budget, no seed drives the nail
    "mutant_surrogate_sign": ("ex4_your_ppo", "loss = -surrogate.mean()", "loss = surrogate.mean()"),
}


def _mutant(name: str):
    return mutant(ASSIGNMENT, MUTANTS, name)


def _grade(tmp_path_factory, submissions: dict, budget: str) -> dict:
    return grade(tmp_path_factory, ASSIGNMENT, submissions, budget, OPTIONS)


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    return _grade(tmp_path_factory, {"solution": ROOT / "solutions" / f"{ASSIGNMENT}.ipynb",
                                     "untouched": ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb",
                                     "mutant_surrogate_sign": _mutant("mutant_surrogate_sign")}, "grade")


@pytest.fixture(scope="module")
def graded_smoke(tmp_path_factory):
    return _grade(tmp_path_factory, {name: _mutant(name) for name in MUTANTS if name != "mutant_surrogate_sign"},
                  "smoke")


def test_solution_gets_full_marks(graded):
    rec = graded["records"]["solution"]
    assert rec["status"] == "ok" and not rec["problems"], rec["problems"]
    assert rec["score"] == rec["max_score"] == FULL, why(rec)
    assert set(check_statuses(rec).values()) == {"passed"}
    assert set(check_statuses(rec)) == UNIT_CHECKS | {TRAINING}


def test_training_check_reports_each_seeds_success_rate(graded):
    test = next(t for t in graded["records"]["solution"]["tests"] if t["name"] == TRAINING)
    assert test["kind"] == "training"
    details = test["details"]
    assert len(details["per_seed_returns"]) == 2  # seeds the grader drew; both must drive the nail
    assert all(r >= 0.5 for r in details["per_seed_returns"].values()), details["per_seed_returns"]
    assert details["threshold"] == 0.5 and details["y_label"] == "success rate"
    page = (graded["out"] / "solution" / "feedback.html").read_text()
    assert f"{FULL:g} / {FULL:g}" in page


def test_a_mutant_that_breaks_learning_fails_the_training_check(graded):
    rec = graded["records"]["mutant_surrogate_sign"]
    statuses = check_statuses(rec)
    assert {n for n, s in statuses.items() if s != "passed"} == {"ppo_surrogate", TRAINING}, why(rec)
    test = next(t for t in rec["tests"] if t["name"] == TRAINING)
    assert all(r < 0.5 for r in test["details"]["per_seed_returns"].values()), test["message"]
    assert rec["score"] == FULL - 1 - 5


def test_untouched_student_notebook_scores_zero_without_crashing(graded):
    rec = graded["records"]["untouched"]
    assert rec["status"] == "ok" and rec["score"] == 0, (rec["status"], rec["problems"])
    statuses = check_statuses(rec)
    assert {statuses[n] for n in TERM_CHECKS | PPO_CHECKS} == {"not_implemented"}, why(rec)
    assert statuses[TRAINING] in ("not_implemented", "failed", "exception"), why(rec)


@pytest.mark.parametrize("name, failing, lost", [
    ("mutant_lift_linear", {"lift_reward"}, 1),
    ("mutant_grasp_pinch_pays_all", {"grasp_reward"}, 1),
    ("mutant_overshoot_no_margin", {"overshoot_penalty"}, 1),
    ("mutant_bad_weights", {"weights"}, 2),
    ("mutant_q3_return", {"q3"}, 1),
    ("mutant_value_loss_no_half", {"ppo_value_loss"}, 1),
])
def test_each_mutant_loses_exactly_its_points(graded_smoke, name, failing, lost):
    rec = graded_smoke["records"][name]
    assert rec["status"] == "ok", rec["problems"]
    statuses = check_statuses(rec)
    assert {n for n, s in statuses.items() if s != "passed"} == failing | {TRAINING}, why(rec)
    assert rec["score"] == FULL - lost - 5  # the smoke budget trains too briefly for anyone to pass
    assert 0 < rec["score"] < FULL


def test_grades_csv_lists_every_submission(graded, graded_smoke):
    for run in (graded, graded_smoke):
        rows = (run["out"] / "grades.csv").read_text().splitlines()
        assert rows[0] == "student,assignment,score,max_score,status,problems"
        assert sorted(r.split(",")[0] for r in rows[1:]) == sorted(run["records"])
        for student in run["records"]:
            assert json.loads((run["out"] / student / "results.json").read_text())["max_score"] == FULL
