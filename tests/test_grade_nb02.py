"""Grading 02_policy_gradient end to end with the real grader: the solution gets full marks, the untouched
student notebook gets 0 without crashing, and mutants (one bug each) land strictly in between.

Two grading runs (about 2 minutes together on 2 cores): the ``grade`` budget for the solution, the student
notebook and a mutant whose bug leaves training intact (so its training check passes, as the solution's does);
the ``smoke`` budget for mutants whose bug would also break training, so that their failing training check
does not spend the whole grade budget (in smoke every training check fails; only their unit checks count).
"""

import json

import pytest
from grading_support import ROOT, grade, mutant, why
from grading_support import statuses as check_statuses

pytestmark = pytest.mark.slow

ASSIGNMENT = "02_policy_gradient"
FULL = 20.0
OPTIONS = dict(seed=11, jobs=2, cell_timeout_s=120, test_timeout_s=60, memory_mb=3000)
UNIT_CHECKS = {"pg_loss_categorical", "pg_loss_gaussian", "pg_loss_constant_weights", "reward_to_go",
               "reinforce_targets", "gae_advantages", "gae_lambda0_td_error", "gae_lambda1_discounted_return"}
GAE_CHECKS = {"gae_advantages", "gae_lambda0_td_error", "gae_lambda1_discounted_return"}
PG_CHECKS = {"pg_loss_categorical", "pg_loss_gaussian", "pg_loss_constant_weights"}

# name -> (answer cell, text in the solution, replacement): one bug a student could make
MUTANTS = {
    # a time limit treated like a termination: V(final obs) is dropped from the TD error
    "mutant_gae_truncation": ("ex5_gae", "gamma * (1.0 - terminated[t]) * next_values[t]",
                              "gamma * (1.0 - ends[t]) * next_values[t]"),
    # gradient ascent on -J: the sign of the surrogate is flipped
    "mutant_pg_sign": ("ex1_pg_loss", "return -(log_prob * weights).mean()", "return (log_prob * weights).mean()"),
    # off by one: R_t is stored before r_t is added, so every return is shifted one step
    "mutant_rtg_off_by_one": ("ex2_reward_to_go",
                              "        future = rewards[t] + gamma * (1.0 - dones[t]) * future  "
                              "# R_t = r_t + gamma (1 - d_t) R_{t+1}\n        returns[t] = future",
                              "        returns[t] = future\n        future = rewards[t] + gamma * (1.0 - dones[t]) "
                              "* future"),
}


def _mutant(name: str):
    return mutant(ASSIGNMENT, MUTANTS, name)


def _grade(tmp_path_factory, submissions: dict, budget: str) -> dict:
    return grade(tmp_path_factory, ASSIGNMENT, submissions, budget, OPTIONS)


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    return _grade(tmp_path_factory, {"solution": ROOT / "solutions" / f"{ASSIGNMENT}.ipynb",
                                     "untouched": ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb",
                                     "mutant_gae_truncation": _mutant("mutant_gae_truncation")}, "grade")


@pytest.fixture(scope="module")
def graded_smoke(tmp_path_factory):
    return _grade(tmp_path_factory, {name: _mutant(name) for name in ("mutant_pg_sign", "mutant_rtg_off_by_one")},
                  "smoke")


def test_solution_gets_full_marks(graded):
    rec = graded["records"]["solution"]
    assert rec["status"] == "ok" and not rec["problems"], rec["problems"]
    assert rec["score"] == rec["max_score"] == FULL, why(rec)
    assert set(check_statuses(rec).values()) == {"passed"}
    assert set(check_statuses(rec)) == UNIT_CHECKS | {"reinforce_cartpole"}


def test_training_check_reports_each_seed_against_the_reference(graded):
    test = next(t for t in graded["records"]["solution"]["tests"] if t["name"] == "reinforce_cartpole")
    assert test["kind"] == "training"
    details = test["details"]
    assert sorted(details["per_seed_returns"]) == ["0", "1", "2"]
    assert all(r >= 475 for r in details["per_seed_returns"].values()), details["per_seed_returns"]
    assert set(details["curves"]) == {"0", "1", "2"}
    for curve in details["curves"].values():
        assert len(curve["x"]) == len(curve["y"]) >= 2 and curve["x"][0] == 0
    assert details["reference"] == "curves/vpg_CartPole-v1.csv" and details["threshold"] == 475
    page = (graded["out"] / "solution" / "feedback.html").read_text()
    assert "20 / 20" in page and "data:image/png;base64," in page


def test_untouched_student_notebook_scores_zero_without_crashing(graded):
    rec = graded["records"]["untouched"]
    assert rec["status"] == "ok" and rec["score"] == 0, (rec["status"], rec["problems"])
    assert set(check_statuses(rec).values()) == {"not_implemented"}, why(rec)


def test_gae_mutant_loses_exactly_the_gae_points(graded):
    rec = graded["records"]["mutant_gae_truncation"]
    assert rec["status"] == "ok"
    assert 0 < rec["score"] < FULL
    statuses = check_statuses(rec)
    assert {n for n, s in statuses.items() if s != "passed"} == GAE_CHECKS, why(rec)
    assert rec["score"] == FULL - 5
    msg = next(t["message"] for t in rec["tests"] if t["name"] == "gae_advantages")
    assert "time-limit step" in msg  # the feedback points at the kind of step that is wrong


def test_sign_mutant_fails_the_loss_checks_only(graded_smoke):
    rec = graded_smoke["records"]["mutant_pg_sign"]
    assert rec["status"] == "ok" and 0 < rec["score"] < FULL, why(rec)
    statuses = check_statuses(rec)
    assert all(statuses[n] == "failed" for n in PG_CHECKS), why(rec)
    assert all(statuses[n] == "passed" for n in UNIT_CHECKS - PG_CHECKS), why(rec)
    assert statuses["reinforce_cartpole"] == "failed"  # the smoke budget trains too briefly for anyone
    assert rec["score"] == FULL - 3 - 6
    msg = next(t["message"] for t in rec["tests"] if t["name"] == "pg_loss_categorical")
    assert "wrong way" in msg


def test_off_by_one_mutant_fails_reward_to_go_and_what_uses_it(graded_smoke):
    rec = graded_smoke["records"]["mutant_rtg_off_by_one"]
    assert rec["status"] == "ok" and 0 < rec["score"] < FULL, why(rec)
    statuses = check_statuses(rec)
    failing = {n for n, s in statuses.items() if s != "passed"}
    assert failing == {"reward_to_go", "reinforce_targets", "reinforce_cartpole"}, why(rec)
    assert rec["score"] == FULL - 4 - 2 - 6


def test_grades_csv_lists_every_submission(graded, graded_smoke):
    for run in (graded, graded_smoke):
        rows = (run["out"] / "grades.csv").read_text().splitlines()
        assert rows[0] == "student,assignment,score,max_score,status,problems,seconds"
        assert sorted(r.split(",")[0] for r in rows[1:]) == sorted(run["records"])
        for student in run["records"]:
            assert json.loads((run["out"] / student / "results.json").read_text())["max_score"] == FULL
