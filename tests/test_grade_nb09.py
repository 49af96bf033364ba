"""Grading 09_go2_lab end to end with the real grader: the solution gets full marks, the untouched student
notebook gets 0 without crashing, and mutants (one bug each) land strictly in between.

Two grading runs, one submission at a time (the trainings use both cores). The ``grade`` budget for the
solution alone: its training check trains the Go2 forward task on 2 seeds x 1.5M steps (about 4 minutes on
a quiet 2-core machine, about 15 on one shared with two other trainings). The ``smoke`` budget for the
untouched notebook and the mutants, whose bugs are in unit checks: in smoke every training check fails (12k
steps are far too few to walk), so each mutant scores 22 - 5 - what its bug costs (about 1.5 minutes per
submission).
"""

import json

import pytest
from grading_support import ROOT, grade, mutant, why
from grading_support import statuses as check_statuses

pytestmark = pytest.mark.slow

ASSIGNMENT = "09_go2_lab"
FULL = 22.0
TRAINING_POINTS = 5.0
OPTIONS = dict(seed=5, jobs=1, cell_timeout_s=300, test_timeout_s=120, submission_timeout_s=2700, memory_mb=3000)
TRAINING = "ppo_go2_forward"
PPO_CHECKS = {"ppo_surrogate", "ppo_value_loss", "ppo_gae"}
OBS_CHECKS = {"observation_rollout", "observation_random"}
TERM_CHECKS = {"tracking_lin_vel", "tracking_ang_vel", "feet_air_time", "foot_clearance", "action_rate"}
ANSWERS = {"q1", "q2", "q3", "q4"}
UNIT_CHECKS = PPO_CHECKS | OBS_CHECKS | TERM_CHECKS | ANSWERS | {"weights"}

# name -> (answer cell, text in the solution, replacement): one bug a student could make
MUTANTS = {
    # joint positions observed as they are, not relative to the default pose
    "mutant_obs_absolute_joints": ("ex2_observation", "state.joint_pos - state.default_pose,", "state.joint_pos,"),
    # the air-time reward paid while standing too (no command gate)
    "mutant_air_time_no_gate": ("ex4_gait_terms", "return swing_bonus.sum(axis=1) * told_to_move",
                                "return swing_bonus.sum(axis=1)"),
    # an alive bonus in the weights
    "mutant_alive_bonus": ("ex5_train_forward", '"feet_air_time": 1.0,', '"feet_air_time": 1.0, "alive": 5.0,'),
}


def _mutant(name: str):
    return mutant(ASSIGNMENT, MUTANTS, name)


def _grade(tmp_path_factory, submissions: dict, budget: str) -> dict:
    return grade(tmp_path_factory, ASSIGNMENT, submissions, budget, OPTIONS)


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    return _grade(tmp_path_factory, {"solution": ROOT / "solutions" / f"{ASSIGNMENT}.ipynb"}, "grade")


@pytest.fixture(scope="module")
def graded_smoke(tmp_path_factory):
    return _grade(tmp_path_factory, {"untouched": ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb",
                                     **{name: _mutant(name) for name in MUTANTS}}, "smoke")


def test_solution_gets_full_marks(graded):
    rec = graded["records"]["solution"]
    assert rec["status"] == "ok" and not rec["problems"], rec["problems"]
    assert rec["score"] == rec["max_score"] == FULL, why(rec)
    assert set(check_statuses(rec).values()) == {"passed"}
    assert set(check_statuses(rec)) == UNIT_CHECKS | {TRAINING}


def test_training_check_scores_each_seed_by_the_velocity_it_reaches(graded):
    test = next(t for t in graded["records"]["solution"]["tests"] if t["name"] == TRAINING)
    assert test["kind"] == "training"
    details = test["details"]
    assert sorted(details["per_seed_returns"]) == ["0", "1"]
    assert all(80 <= r <= 100 for r in details["per_seed_returns"].values()), details["per_seed_returns"]
    assert set(details["curves"]) == {"0", "1"}
    for curve in details["curves"].values():
        assert len(curve["x"]) == len(curve["y"]) >= 3 and curve["x"][0] == 0 and curve["y"][-1] >= 80
    assert details["threshold"] == 80 and details["reference"] is None
    page = (graded["out"] / "solution" / "feedback.html").read_text()
    assert "22 / 22" in page and "data:image/png;base64," in page


def test_untouched_student_notebook_scores_zero_without_crashing(graded_smoke):
    rec = graded_smoke["records"]["untouched"]
    assert rec["status"] == "ok" and rec["score"] == 0, (rec["status"], rec["problems"])
    statuses = check_statuses(rec)
    assert {statuses[n] for n in UNIT_CHECKS - ANSWERS} == {"not_implemented"}, why(rec)
    assert statuses[TRAINING] in ("not_implemented", "failed"), why(rec)


@pytest.mark.parametrize("name, failing, lost", [
    ("mutant_obs_absolute_joints", OBS_CHECKS, 3.0),
    ("mutant_air_time_no_gate", {"feet_air_time"}, 2.0),
    ("mutant_alive_bonus", {"weights"}, 1.0),
])
def test_mutant_loses_exactly_its_checks(graded_smoke, name, failing, lost):
    rec = graded_smoke["records"][name]
    assert rec["status"] == "ok" and 0 < rec["score"] < FULL, why(rec)
    statuses = check_statuses(rec)
    assert {n for n, s in statuses.items() if s != "passed"} == failing | {TRAINING}, why(rec)
    assert rec["score"] == FULL - TRAINING_POINTS - lost  # the smoke budget trains too briefly for anyone


def test_feedback_names_the_bug(graded_smoke):
    tests = {t["name"]: t["message"] for t in graded_smoke["records"]["mutant_obs_absolute_joints"]["tests"]}
    assert "joint_pos - default_pose" in tests["observation_rollout"]
    tests = {t["name"]: t["message"] for t in graded_smoke["records"]["mutant_alive_bonus"]["tests"]}
    assert "alive bonus" in tests["weights"]


def test_grades_csv_lists_every_submission(graded, graded_smoke):
    for run in (graded, graded_smoke):
        rows = (run["out"] / "grades.csv").read_text().splitlines()
        assert rows[0] == "student,assignment,score,max_score,status,problems,seconds"
        assert sorted(r.split(",")[0] for r in rows[1:]) == sorted(run["records"])
        for student in run["records"]:
            assert json.loads((run["out"] / student / "results.json").read_text())["max_score"] == FULL
