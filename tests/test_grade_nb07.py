"""Grading 07_amp end to end with the real grader: the solution gets full marks, the untouched student notebook
gets 0 without crashing, and mutants (one bug each) land strictly in between.

Two grading runs: the ``grade`` budget for the solution (the grader trains its pieces on the trot clip and
scores its own evaluation of tracking and gait), the untouched notebook and the mutant whose
``combined_reward`` leaves the style out (it pays for tracking alone: the robot walks on command but in no
clip's contact pattern, and the training check fails after the whole grade budget); the ``smoke`` budget for
the mutants whose unit checks are what they test (in smoke every training check fails, 12k steps are far too
few): feet read in the world frame, a gradient penalty without ``create_graph`` and a style reward that is
not clipped at 0.
"""

import json

import pytest
from grading_support import ROOT, grade, mutant, why
from grading_support import statuses as check_statuses

pytestmark = pytest.mark.slow

ASSIGNMENT = "07_amp"
FULL = 29.0
OPTIONS = dict(seed=7, jobs=2, cell_timeout_s=180, test_timeout_s=60, memory_mb=3000)
TRAINING = "amp_trot"
PIECES_CHECKS = {"ppo_surrogate", "ppo_value_loss", "ppo_gae", "observation", "tracking_lin_vel", "tracking_ang_vel"}
OBS_CHECKS = {"amp_obs_layout", "amp_obs_rotation", "amp_obs_batch_state_untouched"}
LOSS_CHECKS = {"amp_loss_value", "amp_loss_gradient_and_shapes", "amp_loss_unequal_batches"}
GP_CHECKS = {"amp_gp_linear_weights", "amp_gp_per_row_norms", "amp_gp_parameter_gradient"}
STYLE_CHECKS = {"style_reward_values_and_shape", "style_reward_clip_no_gradient"}
COMBINED_CHECKS = {"combined_reward_weights", "combined_reward_shape_no_gradient"}
CONCEPTS = {"q1", "q2", "q3", "q4", "q5"}
UNIT_CHECKS = PIECES_CHECKS | OBS_CHECKS | LOSS_CHECKS | GP_CHECKS | STYLE_CHECKS | COMBINED_CHECKS | CONCEPTS

# name -> (answer cell, text in the solution, replacement): one bug a student could make
MUTANTS = {
    # the style left out: the reward pays for tracking alone, as with none of notebook 09's gait terms
    "mutant_no_style": ("ex6_combined_reward", "return w_task * task + w_style * style", "return w_task * task"),
    # the feet in the world frame: the offsets from the trunk are not rotated into its frame
    "mutant_world_feet": ("ex2_amp_observation",
                          "feet = quat_rotate_inverse(np.repeat(state.base_quat, 4, axis=0), offsets).reshape(robots, "
                          "12)", "feet = offsets.reshape(robots, 12)"),
    # the input gradient taken without create_graph: the penalty is a constant to the discriminator's weights
    "mutant_gp_no_graph": ("ex4_amp_gradient_penalty", "create_graph=True", "create_graph=False"),
    # the parabola not clipped at 0: far from +1 the style reward goes negative
    "mutant_unclipped": ("ex5_amp_style_reward", "return torch.clamp(1.0 - 0.25 * (scores.detach().reshape(-1) - "
                         "1.0) ** 2, min=0.0)", "return 1.0 - 0.25 * (scores.detach().reshape(-1) - 1.0) ** 2"),
}


def _mutant(name: str):
    return mutant(ASSIGNMENT, MUTANTS, name)


def _grade(tmp_path_factory, submissions: dict, budget: str) -> dict:
    return grade(tmp_path_factory, ASSIGNMENT, submissions, budget, OPTIONS)


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    return _grade(tmp_path_factory, {"solution": ROOT / "solutions" / f"{ASSIGNMENT}.ipynb",
                                     "untouched": ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb",
                                     "mutant_no_style": _mutant("mutant_no_style")}, "grade")


@pytest.fixture(scope="module")
def graded_smoke(tmp_path_factory):
    return _grade(tmp_path_factory, {name: _mutant(name) for name in ("mutant_world_feet", "mutant_gp_no_graph",
                                                                      "mutant_unclipped")}, "smoke")


def test_solution_gets_full_marks(graded):
    rec = graded["records"]["solution"]
    assert rec["status"] == "ok" and not rec["problems"], rec["problems"]
    assert rec["score"] == rec["max_score"] == FULL, why(rec)
    assert set(check_statuses(rec).values()) == {"passed"}
    assert set(check_statuses(rec)) == UNIT_CHECKS | {TRAINING}


def test_training_check_scores_the_graders_own_evaluation_of_tracking_and_gait(graded):
    test = next(t for t in graded["records"]["solution"]["tests"] if t["name"] == TRAINING)
    assert test["kind"] == "training"
    details = test["details"]
    assert len(details["per_seed_returns"]) == 1  # a seed the grader drew, not the budget's 0
    assert all(score >= 60 for score in details["per_seed_returns"].values()), details["per_seed_returns"]
    for curve in details["curves"].values():
        assert len(curve["x"]) == len(curve["y"]) >= 2 and curve["x"][0] == 0
        assert curve["x"][-1] <= 2_000_000
    assert details["threshold"] == 60
    page = (graded["out"] / "solution" / "feedback.html").read_text()
    assert "29 / 29" in page


def test_untouched_student_notebook_scores_zero_without_crashing(graded):
    rec = graded["records"]["untouched"]
    assert rec["status"] == "ok" and rec["score"] == 0, (rec["status"], rec["problems"])
    statuses = check_statuses(rec)
    assert {statuses[n] for n in UNIT_CHECKS - CONCEPTS} == {"not_implemented"}, why(rec)
    assert statuses[TRAINING] in ("not_implemented", "failed"), why(rec)


def test_a_reward_without_style_fails_its_checks_and_the_training_check(graded):
    rec = graded["records"]["mutant_no_style"]
    assert rec["status"] == "ok", rec["problems"]
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    assert {"combined_reward_weights", TRAINING} <= failing <= COMBINED_CHECKS | {TRAINING}, why(rec)
    training = next(t for t in rec["tests"] if t["name"] == TRAINING)
    # it walks on command (tracking alone pays for that), but in none of the clips' contact patterns
    assert training["points"] == 0 and max(training["details"]["per_seed_returns"].values()) < 60, training
    assert rec["score"] == FULL - len(failing - {TRAINING}) - 5


def test_feet_in_the_world_frame_fail_the_rotation_checks(graded_smoke):
    rec = graded_smoke["records"]["mutant_world_feet"]
    assert 0 < rec["score"] < FULL, why(rec)
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    assert failing == {"amp_obs_rotation", "amp_obs_batch_state_untouched", TRAINING}, why(rec)
    message = next(t["message"] for t in rec["tests"] if t["name"] == "amp_obs_rotation")
    assert "base frame" in message or "R^T" in message, message


def test_a_penalty_without_create_graph_fails_the_parameter_gradient_check(graded_smoke):
    rec = graded_smoke["records"]["mutant_gp_no_graph"]
    # the notebook's own AMP runs train a discriminator with it: the trainer refuses it, naming the fix
    assert rec["status"] == "exception" and 0 < rec["score"] < FULL, why(rec)
    problems = rec["problems"]["exception"]
    assert problems and all("create_graph=True" in p for p in problems), problems
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    assert failing == {"amp_gp_parameter_gradient", TRAINING}, why(rec)
    assert rec["score"] == FULL - 1 - 5


def test_an_unclipped_style_reward_fails_the_clip_check(graded_smoke):
    rec = graded_smoke["records"]["mutant_unclipped"]
    assert 0 < rec["score"] < FULL, why(rec)
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    assert failing == {"style_reward_clip_no_gradient", TRAINING}, why(rec)
    assert rec["score"] == FULL - 1 - 5


def test_grades_csv_lists_every_submission(graded, graded_smoke):
    for run in (graded, graded_smoke):
        rows = (run["out"] / "grades.csv").read_text().splitlines()
        assert rows[0] == "student,assignment,score,max_score,status,problems"
        assert sorted(r.split(",")[0] for r in rows[1:]) == sorted(run["records"])
        for student in run["records"]:
            assert json.loads((run["out"] / student / "results.json").read_text())["max_score"] == FULL
