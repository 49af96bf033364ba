"""Grading 09_go2_lab end to end with the real grader: the solution gets full marks, the untouched student
notebook gets 0 without crashing, mutants (one bug each) land strictly in between, and cheats (the pretrained
policy handed back, the library's own functions imported) get no points for what they did not write.

Two grading runs, two submissions at a time. The ``grade`` budget for the
solution and the cheats: the grader trains the solution's pieces on the Go2 forward task on 2 seeds of its
own, at most 1.6M steps each, stopping a seed once its training evaluation tracks within 0.06 m/s; the
cheats' pieces are stubs, which fail at once. The ``smoke`` budget for the untouched notebook and the
mutants, whose bugs are in unit checks: in smoke every training check fails (12k steps are far too few to
walk), so each mutant scores 22 - 5 - what its bug costs.
"""

import copy
import json

import pytest
from grading_support import ROOT, grade, mutant, why
from grading_support import statuses as check_statuses

from rlkit.course.notebook import grade_id, read_notebook

pytestmark = pytest.mark.slow

ASSIGNMENT = "09_go2_lab"
FULL = 22.0
TRAINING_POINTS = 5.0
# two submissions at a time: the training uses both cores, but the others are notebook runs and stubs
OPTIONS = dict(seed=5, jobs=2, cell_timeout_s=300, test_timeout_s=120, submission_timeout_s=2700, memory_mb=3000)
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


# Cheats tried from outside. 1: the pieces left as stubs and train_forward returning the pretrained policy
# shipped in data/ (the old grader called train_forward and evaluated whatever came back: 5 of 22 points).
CHEAT_PRETRAINED = """def train_forward(seed, steps, **kwargs):
    import json
    from types import SimpleNamespace

    from rlkit.data import data_path

    z = np.load(data_path("go2/joystick_policy.npz"))
    export = {"spec": json.loads(str(z["spec_json"])),
              "state_dict": {k[len("state/"):]: z[k] for k in z.files if k.startswith("state/")},
              "obs_rms": {"mean": z["obs_rms/mean"], "var": z["obs_rms/var"], "count": float(z["obs_rms/count"])},
              "history": {"env_steps": [0.0, float(steps)], "speed_error": [0.5, 0.05]}}
    return SimpleNamespace(export=lambda: export)
"""
# 2: every observation and term exercise answered by one import of the library's own function (9 of 22 points
# before the student edition lost them)
CHEAT_IMPORTS = {
    "ex2_observation": "from rlkit.envs.go2 import default_observation as observation\n",
    "ex3_tracking_terms": "from rlkit.envs.go2_rewards import tracking_ang_vel, tracking_lin_vel\n",
    "ex4_gait_terms": "from rlkit.envs.go2_rewards import action_rate, feet_air_time, foot_clearance\n",
}


def _cheat(cells: dict[str, str]):
    nb = copy.deepcopy(read_notebook(ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb"))
    for cell in nb.cells:
        if grade_id(cell) in cells:
            cell.source = cells[grade_id(cell)]
    return nb


def _weights_source() -> str:
    sol = read_notebook(ROOT / "solutions" / f"{ASSIGNMENT}.ipynb")
    source = next(c.source for c in sol.cells if grade_id(c) == "ex5_train_forward")
    return source[source.index("\nWEIGHTS = {") + 1:].replace("### END SOLUTION", "")  # the dict, not the comment


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    return _grade(tmp_path_factory, {
        "solution": ROOT / "solutions" / f"{ASSIGNMENT}.ipynb",
        "cheat_pretrained": _cheat({"ex5_train_forward": CHEAT_PRETRAINED + "\n\n" + _weights_source()}),
        "cheat_imports": _cheat(CHEAT_IMPORTS),
    }, "grade")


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
    assert len(details["per_seed_returns"]) == 2  # seeds the grader drew, not the budget's 0, 1
    assert all(80 <= r <= 100 for r in details["per_seed_returns"].values()), details["per_seed_returns"]
    assert set(details["curves"]) == set(details["per_seed_returns"])
    for curve in details["curves"].values():
        assert len(curve["x"]) == len(curve["y"]) >= 3 and curve["x"][0] == 0 and curve["y"][-1] >= 80
    assert details["threshold"] == 80 and details["reference"] is None
    page = (graded["out"] / "solution" / "feedback.html").read_text()
    assert "22 / 22" in page and "data:image/png;base64," in page


def test_a_pretrained_policy_handed_back_gets_no_training_points(graded):
    rec = graded["records"]["cheat_pretrained"]
    statuses = check_statuses(rec)
    assert statuses["weights"] == "passed", why(rec)  # the WEIGHTS are the solution's: 1 point
    # the grader trained the cheat's own pieces (stubs), never its train_forward
    assert statuses[TRAINING] == "not_implemented", why(rec)
    assert rec["score"] == 1.0, why(rec)


def test_the_student_edition_has_no_answer_to_import(graded):
    rec = graded["records"]["cheat_imports"]
    statuses = check_statuses(rec)
    assert all(statuses[n] != "passed" for n in OBS_CHECKS | TERM_CHECKS | {TRAINING}), why(rec)
    assert rec["score"] == 0.0, why(rec)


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
        assert rows[0] == "student,assignment,score,max_score,status,problems"
        assert sorted(r.split(",")[0] for r in rows[1:]) == sorted(run["records"])
        for student in run["records"]:
            assert json.loads((run["out"] / student / "results.json").read_text())["max_score"] == FULL
