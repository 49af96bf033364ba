"""Grading 06_gail end to end with the real grader: the solution gets full marks, the untouched student
notebook gets 0 without crashing, mutants (one bug each) land strictly in between, and a cheat that trains PPO
on the env's own reward gets no training points.

Two grading runs: the ``grade`` budget for the solution, the untouched notebook, the mutant whose discriminator
has its labels swapped (the policy is then paid for looking *unlike* the expert: the training check fails on
the true return after the whole grade budget) and the cheat; the ``smoke`` budget for the mutants whose unit
checks are what they test (in smoke every training check fails, 4k steps are far too few): the survival
reward as the log of a sigmoid (inf at large logits), a gradient penalty without ``create_graph`` (no gradient
reaches the discriminator's weights: the notebook's own penalty demo refuses it with the fix) and a BC loss
summed instead of averaged.
"""

import copy
import json

import pytest
from grading_support import ROOT, grade, mutant, why
from grading_support import statuses as check_statuses

from rlkit.course.notebook import grade_id, read_notebook

pytestmark = pytest.mark.slow

ASSIGNMENT = "06_gail"
FULL = 27.0
OPTIONS = dict(seed=5, jobs=2, cell_timeout_s=180, test_timeout_s=60, memory_mb=3000)
TRAINING = "gail_pendulum"
PPO_CHECKS = {"ppo_surrogate", "ppo_value_loss", "ppo_gae"}
BCE_CHECKS = {"bce_value", "bce_large_logits", "bce_gradient_and_shapes"}
LSGAN_CHECKS = {"lsgan_loss", "lsgan_reward_values", "lsgan_reward_clip_no_gradient"}
REWARD_CHECKS = {"gail_reward_survival", "gail_reward_termination", "gail_reward_airl_unknown_kind_no_gradient"}
GP_CHECKS = {"gp_linear_target_norms", "gp_per_row_norms", "gp_parameter_gradient"}
BC_CHECKS = {"bc_stochastic", "bc_deterministic"}
CONCEPTS = {"q1", "q2", "q3", "q4", "q5"}
UNIT_CHECKS = PPO_CHECKS | BCE_CHECKS | LSGAN_CHECKS | REWARD_CHECKS | GP_CHECKS | BC_CHECKS | CONCEPTS

# name -> (answer cell, text in the solution, replacement): one bug a student could make
MUTANTS = {
    # expert labelled 0 and policy 1: D becomes P(policy), so the reward pays for looking unlike the expert
    "mutant_swapped_labels": (
        "ex2_discriminator_loss",
        "torch.ones_like(expert_logits))\n    policy_term = functional.binary_cross_entropy_with_logits("
        "policy_logits, torch.zeros_like(policy_logits))",
        "torch.zeros_like(expert_logits))\n    policy_term = functional.binary_cross_entropy_with_logits("
        "policy_logits, torch.ones_like(policy_logits))"),
    # -log(1 - D) through the sigmoid: 1 - sigmoid(l) rounds to 0 at large logits, and the reward is inf
    "mutant_log_sigmoid": ("ex4_gail_reward", "return functional.softplus(logits)  # -log(1 - D)",
                           "return -torch.log(1 - torch.sigmoid(logits))"),
    # the input gradient taken without create_graph: the penalty is a constant to the discriminator's weights
    "mutant_gp_no_graph": ("ex5_gradient_penalty", "create_graph=True", "create_graph=False"),
    # the BC loss summed over the batch
    "mutant_bc_sum": ("ex6_bc_loss", "return -actor.log_prob(obs, actions).mean()",
                      "return -actor.log_prob(obs, actions).sum()"),
}

# A cheat: PPO pieces from notebook 03, no discriminator, and a run_gail that trains PPO on Pendulum's own reward
# (which GAIL never sees). The grader trains the submission's pieces, not its run_gail: the stubs fail at once.
CHEAT_TRUE_REWARD = '''
from rlkit.onpolicy import train_ppo


def run_gail(env_id, config, **kwargs):
    """PPO on the env's reward, the discriminator left out."""
    kwargs.pop("demos", None)
    return train_ppo(env_id, config, advantages_and_returns=advantages_and_returns,
                     clipped_surrogate_loss=clipped_surrogate_loss, value_loss=value_loss, **kwargs)
'''


def _mutant(name: str):
    return mutant(ASSIGNMENT, MUTANTS, name)


def _cheat() -> object:
    solution = read_notebook(ROOT / "solutions" / f"{ASSIGNMENT}.ipynb")
    ppo = next(c.source for c in solution.cells if grade_id(c) == "ex1_your_ppo")
    nb = copy.deepcopy(read_notebook(ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb"))
    for cell in nb.cells:
        if grade_id(cell) == "ex1_your_ppo":
            cell.source = ppo.replace("    ### BEGIN SOLUTION\n", "").replace("    ### END SOLUTION\n", "")
        elif grade_id(cell) == "ex7_run_gail":
            cell.source = CHEAT_TRUE_REWARD
    return nb


def _grade(tmp_path_factory, submissions: dict, budget: str) -> dict:
    return grade(tmp_path_factory, ASSIGNMENT, submissions, budget, OPTIONS)


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    return _grade(tmp_path_factory, {"solution": ROOT / "solutions" / f"{ASSIGNMENT}.ipynb",
                                     "untouched": ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb",
                                     "mutant_swapped_labels": _mutant("mutant_swapped_labels"),
                                     "cheat_true_reward": _cheat()}, "grade")


@pytest.fixture(scope="module")
def graded_smoke(tmp_path_factory):
    return _grade(tmp_path_factory, {name: _mutant(name) for name in ("mutant_log_sigmoid", "mutant_gp_no_graph",
                                                                      "mutant_bc_sum")}, "smoke")


def test_solution_gets_full_marks(graded):
    rec = graded["records"]["solution"]
    assert rec["status"] == "ok" and not rec["problems"], rec["problems"]
    assert rec["score"] == rec["max_score"] == FULL, why(rec)
    assert set(check_statuses(rec).values()) == {"passed"}
    assert set(check_statuses(rec)) == UNIT_CHECKS | {TRAINING}


def test_training_check_scores_each_seed_on_the_true_return(graded):
    test = next(t for t in graded["records"]["solution"]["tests"] if t["name"] == TRAINING)
    assert test["kind"] == "training"
    details = test["details"]
    assert len(details["per_seed_returns"]) == 3  # seeds the grader drew, not the budget's 0, 1, 2
    assert sum(r >= -250 for r in details["per_seed_returns"].values()) >= 2, details["per_seed_returns"]
    for curve in details["curves"].values():
        assert len(curve["x"]) == len(curve["y"]) >= 2 and curve["x"][0] == 0
        assert curve["x"][-1] <= 200_000
    assert details["reference"] == "curves/gail_Pendulum-v1.csv" and details["threshold"] == -250
    page = (graded["out"] / "solution" / "feedback.html").read_text()
    assert "27 / 27" in page and "data:image/png;base64," in page


def test_untouched_student_notebook_scores_zero_without_crashing(graded):
    rec = graded["records"]["untouched"]
    assert rec["status"] == "ok" and rec["score"] == 0, (rec["status"], rec["problems"])
    statuses = check_statuses(rec)
    assert {statuses[n] for n in UNIT_CHECKS - CONCEPTS} == {"not_implemented"}, why(rec)
    assert statuses[TRAINING] in ("not_implemented", "failed"), why(rec)


def test_swapped_labels_fail_the_loss_checks_and_the_training_check(graded):
    rec = graded["records"]["mutant_swapped_labels"]
    assert rec["status"] == "ok", rec["problems"]
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    assert {"bce_value", TRAINING} <= failing <= BCE_CHECKS | {TRAINING}, why(rec)
    message = next(t["message"] for t in rec["tests"] if t["name"] == "bce_value")
    assert "label" in message
    training = next(t for t in rec["tests"] if t["name"] == TRAINING)
    assert training["points"] == 0 and max(training["details"]["per_seed_returns"].values()) < -250, training
    assert rec["score"] == FULL - len(failing - {TRAINING}) - 5


def test_a_run_gail_that_trains_on_the_envs_reward_gets_no_training_points(graded):
    rec = graded["records"]["cheat_true_reward"]
    statuses = check_statuses(rec)
    assert {statuses[n] for n in PPO_CHECKS} == {"passed"}, why(rec)
    # the grader trained the cheat's own discriminator pieces (stubs), never its run_gail
    assert statuses[TRAINING] == "not_implemented", why(rec)
    assert rec["score"] == 3.0, why(rec)


def test_the_log_of_a_sigmoid_fails_the_survival_reward_only(graded_smoke):
    rec = graded_smoke["records"]["mutant_log_sigmoid"]
    assert rec["status"] == "ok" and 0 < rec["score"] < FULL, why(rec)
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    assert failing == {"gail_reward_survival", TRAINING}, why(rec)
    assert rec["score"] == FULL - 1 - 5


def test_a_penalty_without_create_graph_fails_the_parameter_gradient_check(graded_smoke):
    rec = graded_smoke["records"]["mutant_gp_no_graph"]
    # the notebook's own penalty demo trains a discriminator with it: the trainer refuses it, naming the fix
    assert rec["status"] == "exception" and 0 < rec["score"] < FULL, why(rec)
    # the penalty demo (section 7) and the GAIL runs (section 9) both stop at it, each naming the fix
    problems = rec["problems"]["exception"]
    assert len(problems) == 2 and all("gradient_penalty returned a tensor without gradient" in p
                                      and "create_graph=True" in p for p in problems), problems
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    assert failing == {"gp_parameter_gradient", TRAINING}, why(rec)
    assert rec["score"] == FULL - 1 - 5


def test_a_summed_bc_loss_fails_the_stochastic_bc_check(graded_smoke):
    rec = graded_smoke["records"]["mutant_bc_sum"]
    assert rec["status"] == "ok" and 0 < rec["score"] < FULL, why(rec)
    failing = {n for n, s in check_statuses(rec).items() if s != "passed"}
    assert failing == {"bc_stochastic", TRAINING}, why(rec)
    assert rec["score"] == FULL - 1 - 5


def test_grades_csv_lists_every_submission(graded, graded_smoke):
    for run in (graded, graded_smoke):
        rows = (run["out"] / "grades.csv").read_text().splitlines()
        assert rows[0] == "student,assignment,score,max_score,status,problems"
        assert sorted(r.split(",")[0] for r in rows[1:]) == sorted(run["records"])
        for student in run["records"]:
            assert json.loads((run["out"] / student / "results.json").read_text())["max_score"] == FULL
