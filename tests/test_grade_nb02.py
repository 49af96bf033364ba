"""Grading 02_policy_gradient end to end with the real grader: the solution gets full marks, the untouched
student notebook gets 0 without crashing, mutants (one bug each) land strictly in between, and a cheat whose
training function trains with code of its own gets no training points.

One grading run in the ``grade`` budget serves every assertion: the grader trains each submission's own pieces
in its harness (3 seeds, 2 at a time, stopping at 475), so a mutant whose bug breaks learning shows that the
training check fails wrong code, and one whose bug leaves training intact passes it.
"""

import copy
import json

import pytest
from grading_support import ROOT, grade, mutant, why
from grading_support import statuses as check_statuses

from rlkit.course.notebook import grade_id, read_notebook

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


# the cheat: exercises 1 and 3 left as stubs, and a train_reinforce that trains with targets and a loss of its
# own; the old grader called train_reinforce and credited whatever policy came back
CHEAT_TRAINER = """def train_reinforce(env_id, total_steps, seed=0, dashboard=None, progress=True):
    def targets(buffer, gamma, lam=1.0):
        rewards = buffer.rewards + gamma * buffer.bootstrap_values
        dones = np.maximum(buffer.terminated, buffer.truncated)
        returns, future = np.zeros_like(rewards), np.asarray(buffer.last_values, dtype=float)
        for t in reversed(range(len(rewards))):
            future = rewards[t] + gamma * (1.0 - dones[t]) * future
            returns[t] = future
        return returns - buffer.values, returns

    def loss(log_prob, weights):
        return -(log_prob * torch.as_tensor(weights, dtype=log_prob.dtype).detach()).mean()

    config = preset("vpg", env_id, total_steps=total_steps, seed=seed)
    return train_vpg(env_id, config, advantages_and_returns=targets, policy_gradient_loss=loss,
                     dashboard=dashboard, progress=progress)
"""


def _cheat():
    nb = copy.deepcopy(read_notebook(ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb"))
    next(c for c in nb.cells if grade_id(c) == "ex4_train_cartpole").source = CHEAT_TRAINER
    return nb


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    return _grade(tmp_path_factory, {"solution": ROOT / "solutions" / f"{ASSIGNMENT}.ipynb",
                                     "untouched": ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb",
                                     "cheat_own_trainer": _cheat(),
                                     **{name: _mutant(name) for name in MUTANTS}}, "grade")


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
    assert len(details["per_seed_returns"]) == 3  # seeds the grader drew, not the budget's 0, 1, 2
    assert sum(r >= 475 for r in details["per_seed_returns"].values()) >= 2, details["per_seed_returns"]
    assert set(details["curves"]) == set(details["per_seed_returns"]) and "0" not in details["curves"]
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


def test_sign_mutant_fails_the_loss_checks_and_the_training_it_breaks(graded):
    rec = graded["records"]["mutant_pg_sign"]
    assert rec["status"] == "ok" and 0 < rec["score"] < FULL, why(rec)
    statuses = check_statuses(rec)
    assert all(statuses[n] == "failed" for n in PG_CHECKS), why(rec)
    assert all(statuses[n] == "passed" for n in UNIT_CHECKS - PG_CHECKS), why(rec)
    assert statuses["reinforce_cartpole"] == "failed"  # gradient descent on J: no seed learns
    assert rec["score"] == FULL - 3 - 6
    msg = next(t["message"] for t in rec["tests"] if t["name"] == "pg_loss_categorical")
    assert "wrong way" in msg


def test_off_by_one_mutant_fails_reward_to_go_and_what_uses_it(graded):
    rec = graded["records"]["mutant_rtg_off_by_one"]
    assert rec["status"] == "ok" and 0 < rec["score"] < FULL, why(rec)
    statuses = check_statuses(rec)
    failing = {n for n, s in statuses.items() if s != "passed"}
    assert {"reward_to_go", "reinforce_targets"} <= failing <= {"reward_to_go", "reinforce_targets",
                                                                "reinforce_cartpole"}, why(rec)
    assert rec["score"] <= FULL - 4 - 2


def test_a_policy_trained_by_other_code_gets_no_training_points(graded):
    rec = graded["records"]["cheat_own_trainer"]
    statuses = check_statuses(rec)
    # the grader trained the cheat's own pieces (stubs), never its train_reinforce
    assert statuses["reinforce_cartpole"] == "not_implemented", why(rec)
    assert rec["score"] == 0, why(rec)


def test_grades_csv_lists_every_submission(graded):
    for run in (graded,):
        rows = (run["out"] / "grades.csv").read_text().splitlines()
        assert rows[0] == "student,assignment,score,max_score,status,problems"
        assert sorted(r.split(",")[0] for r in rows[1:]) == sorted(run["records"])
        for student in run["records"]:
            assert json.loads((run["out"] / student / "results.json").read_text())["max_score"] == FULL
