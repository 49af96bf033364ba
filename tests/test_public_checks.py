"""The public self-checks catch the common mistakes: each mutant below (one wrong line a student could write)
FAILs its exercise's public checks, and the solution PASSes them. The namespace plays the student's kernel:
the solution notebook's setup cell and answer cells, executed in one dict as the notebook runs them.

Also: what the self-check prints on a PASS (multiple-choice checks say only the form was checked; 09's
training check says its score), and the build rule that hints and stub messages teach rather than answer.
"""

from pathlib import Path

import nbformat
import pytest
from nbformat import v4

from rlkit.course import build as build_module
from rlkit.course.build import build, code_given_away, exercise_code, student_notebook, teaching_problems
from rlkit.course.exercise import FORM_ONLY, SHOW_ON_PASS, Check, Outcome, Probe, Suite
from rlkit.course.notebook import grade_id, is_solution, read_notebook
from rlkit.course.selfcheck import checker, run_public
from rlkit.course.suites import public_suite

ROOT = Path(__file__).resolve().parents[1]
GO2 = "09_go2_lab"


pytestmark = pytest.mark.usefixtures("selfcheck_env")


def solution_namespace(assignment: str, mutations: dict[str, tuple[str, str]] | None = None,
                       extra_cells: tuple[str, ...] = ()) -> dict:
    """The solution notebook's parameters and setup cells, then its answer cells (and the locked cells named in
    ``extra_cells``) in order, executed in one dict; ``mutations`` {grade_id: (text, replacement)} edits an
    answer cell first (the text must be there)."""
    nb = read_notebook(ROOT / "solutions" / f"{assignment}.ipynb")
    ns: dict = {"__name__": "__main__"}
    todo = dict(mutations or {})
    for cell in nb.cells:
        gid = grade_id(cell)
        if cell.cell_type != "code" or not (gid in ("parameters", "setup") or gid in extra_cells or is_solution(cell)):
            continue
        source = cell.source
        if gid in todo:
            old, new = todo.pop(gid)
            assert source.count(old) == 1, (gid, old)
            source = source.replace(old, new)
        exec(compile(source, f"<{assignment} {gid}>", "exec"), ns)
    assert not todo, f"no answer cell {sorted(todo)}"
    return ns


def go2_namespace(mutations: dict[str, tuple[str, str]] | None = None) -> dict:
    ns = solution_namespace(GO2, mutations, extra_cells=("ppo_pieces",))
    ns["REWARD_FNS"] = {name: ns[name] for name in ("tracking_lin_vel", "tracking_ang_vel", "feet_air_time",
                                                    "foot_clearance", "action_rate")}  # as the notebook builds it
    return ns


def failed(assignment: str, exercise: str, ns: dict) -> dict[str, str]:
    """{check name: message} of the exercise's public checks that fail."""
    return {name: o.message for name, o in run_public(assignment, exercise, ns) if o.score < 1.0}


# ------------------------------------------------------------------ 09: the mutants fail, the solution passes

# name -> (exercise, answer cell edit, the check that must fail, a word its message must hold)
GO2_MUTANTS = {
    "clearance_without_sqrt": ("ex4_gait_terms", ("(height_error * np.sqrt(planar_speed)).sum(axis=1)",
                                                  "(height_error * planar_speed).sum(axis=1)"),
                               "foot_clearance", "expected 0.245"),
    "lin_sigma_hard_coded": ("ex3_tracking_terms", ("sum(axis=1) / params.tracking_sigma)", "sum(axis=1) / 0.25)"),
                             "tracking_lin_vel", "sigma 0.1"),
    "ang_sigma_hard_coded": ("ex3_tracking_terms", ("(yaw_error**2) / params.tracking_sigma)",
                                                    "(yaw_error**2) / 0.25)"), "tracking_ang_vel", "tracking_sigma"),
    "air_time_target_hard_coded": ("ex4_gait_terms", ("touchdown_air_time - params.air_time_target)",
                                                      "touchdown_air_time - 0.5)"), "feet_air_time", "target 0.2"),
    "float64_observation": ("ex2_observation", ("np.hstack(blocks).astype(np.float32)", "np.hstack(blocks)"),
                            "observation", "float32"),
}


@pytest.fixture(scope="module")
def go2_solution():
    return go2_namespace()


@pytest.mark.parametrize("exercise", ["ex2_observation", "ex3_tracking_terms", "ex4_gait_terms"])
def test_go2_solution_passes(go2_solution, exercise):
    assert failed(GO2, exercise, go2_solution) == {}


@pytest.mark.parametrize("name", sorted(GO2_MUTANTS))
def test_go2_mutant_fails_its_public_check(name):
    exercise, edit, check, word = GO2_MUTANTS[name]
    bad = failed(GO2, exercise, go2_namespace({exercise: edit}))
    assert list(bad) == [check], bad  # that check, and only that one
    assert word in bad[check], bad[check]


def test_the_float64_message_names_the_dtype_the_env_uses():
    exercise, edit, check, _ = GO2_MUTANTS["float64_observation"]
    message = failed(GO2, exercise, go2_namespace({exercise: edit}))[check]
    assert "float64" in message and "float32" in message and "env" in message and "policy" in message


TRAIN_WITHOUT_OBSERVATION = ("ex5_train_forward", ("observation_fn=observation, ", ""))


@pytest.fixture()
def student_edition(monkeypatch):
    """The Go2 env as the student edition has it: no answer key, so no default observation."""
    import rlkit.envs.go2 as go2

    monkeypatch.setattr(go2, "OBSERVATION_REFERENCE", "rlkit.no_answer_key_in_the_student_edition")


def test_training_without_observation_fn_fails_in_the_student_edition(student_edition):
    exercise, edit = TRAIN_WITHOUT_OBSERVATION
    bad = failed(GO2, exercise, go2_namespace({exercise: edit}))
    assert list(bad) == ["training_runs"], bad
    assert "TypeError" in bad["training_runs"] and "observation_fn=observation" in bad["training_runs"]


def test_training_without_observation_fn_fails_in_the_instructors_install_too():
    """The answer key is installed here: the env still asks for the student's observation (rlkit.resolve)."""
    exercise, edit = TRAIN_WITHOUT_OBSERVATION
    bad = failed(GO2, exercise, go2_namespace({exercise: edit}))
    assert list(bad) == ["training_runs"], bad
    assert "TypeError" in bad["training_runs"] and "observation_fn=observation" in bad["training_runs"]


# ------------------------------------------------------------------ no self-check passes on the reference answers

REFUSED = "this is the reference implementation from rlkit.answer_key, not yours"


@pytest.mark.parametrize(("assignment", "exercise", "imports"), [
    ("03_ppo", "ex1_clipped_surrogate", "from rlkit.answer_key.pg_math import clipped_surrogate_loss"),
    ("03_ppo", "ex3_truncation_bug", "from rlkit.answer_key.pg_math import gae_targets as advantages_and_returns"),
    ("04_ddpg", "ex1_critic_target", "from rlkit.answer_key.dpg_math import critic_target"),
    ("04_ddpg", "ex5_td3", "from rlkit.answer_key.dpg_math import smoothed_target_action"),
    ("05_d4pg", "ex2_projection", "from rlkit.answer_key.dpg_math import projected_distribution"),
    ("05_d4pg", "ex4_n_step", "from rlkit.answer_key.dpg_math import n_step_return"),
    ("06_gail", "ex2_discriminator_loss", "from rlkit.answer_key.imitation_math import discriminator_loss"),
    ("06_gail", "ex5_gradient_penalty", "from rlkit.answer_key.imitation_math import gradient_penalty"),
    ("07_amp", "ex4_amp_gradient_penalty", "from rlkit.answer_key.imitation_math import amp_gradient_penalty"),
    (GO2, "ex2_observation", "from rlkit.answer_key.go2 import observation"),
    (GO2, "ex4_gait_terms", "from rlkit.answer_key.go2 import foot_clearance"),
    ("08_reward_design_hammer", "ex1_progress_terms", "from rlkit.answer_key.hammer_rewards import lift_reward"),
])
def test_a_self_check_refuses_the_answer_keys_function(assignment, exercise, imports, capsys):
    """The solution with one answer replaced by the answer key's (which an instructor's install has): the
    exercise's self-check FAILs, whatever the function returns, and says why."""
    ns = go2_namespace() if assignment == GO2 else solution_namespace(assignment)
    exec(imports, ns)
    bad = failed(assignment, exercise, ns)
    assert bad and all(REFUSED in message for message in bad.values()), bad
    name = imports.split()[-1]
    assert any(message.startswith(f"{name} is rlkit.answer_key.") for message in bad.values()), bad
    ns["check"] = checker(assignment)
    capsys.readouterr()
    exec(f"__result = check({exercise!r})", ns)
    out = capsys.readouterr().out
    assert ns["__result"] is False and out.startswith(f"FAIL  {exercise}") and REFUSED in out, out


def test_a_function_defined_in_a_file_of_the_answer_key_is_refused_too():
    """A copy of the reference compiled from its file (its __module__ says nothing) is the answer key's too."""
    import rlkit.answer_key.go2 as key

    ns = go2_namespace()
    source = Path(key.__file__).read_text()
    exec(compile(source, key.__file__, "exec"), ns)  # observation() and the terms, defined "in the notebook"
    assert ns["observation"].__module__ == "__main__"
    bad = failed(GO2, "ex2_observation", ns)
    assert REFUSED in bad.get("observation", ""), bad


@pytest.mark.slow
def test_go2_training_self_check_passes_and_prints_its_score(student_edition, capsys):
    """The solution trains (the self-check's short run) in the student edition, and the PASS shows the score."""
    ns = go2_namespace()
    ns["check"] = checker(GO2)
    capsys.readouterr()  # what the setup cell printed
    exec("__result = check('ex5_train_forward')", ns)
    out = capsys.readouterr().out
    assert ns["__result"] is True, out
    lines = out.splitlines()
    assert lines[0] == "PASS  ex5_train_forward: 2/2 public checks pass.", out
    assert len(lines) == 2 and lines[1].strip().startswith("training_runs: PPO trains on your terms"), out
    assert "grader's 2-s score" in lines[1] and "%" in lines[1]


# ------------------------------------------------------------------ what a PASS says

# (assignment, exercise, variable, a wrong answer to q1 that is one of its allowed choices)
FORM_CHECKS = [("01_spinning_up_concepts", "ex7_taxonomy", "ANSWERS", "model-based"),
               ("03_ppo", "ex5_diagnoses", "DIAGNOSES", "healthy"),
               ("04_ddpg", "ex7_concepts", "CONCEPTS", "reward-only"),
               ("05_d4pg", "ex7_concepts", "CONCEPTS", "half"),
               ("06_gail", "ex8_concepts", "CONCEPTS", "1"),
               ("07_amp", "ex8_concepts", "CONCEPTS", "0.5"),
               ("08_reward_design_hammer", "ex6_hacking", "HACKING", "align"),
               (GO2, "ex6_hacking", "HACKING", "healthy")]


@pytest.mark.parametrize(("assignment", "exercise", "variable", "wrong_q1"), FORM_CHECKS)
def test_a_wrong_multiple_choice_answer_passes_saying_only_the_form_was_checked(assignment, exercise, variable,
                                                                                 wrong_q1, capsys):
    (right,) = [cell.source for cell in read_notebook(ROOT / "solutions" / f"{assignment}.ipynb").cells
                if grade_id(cell) == exercise]
    ns: dict = {}
    exec(right, ns)
    right = dict(ns[variable])
    assert right["q1"] != wrong_q1
    (check,) = public_suite(assignment).for_exercise(exercise)
    for answers in (right, {**right, "q1": wrong_q1}):
        ns = {variable: answers, "check": checker(assignment)}
        exec(f"__result = check({exercise!r})", ns)
        out = capsys.readouterr().out
        assert ns["__result"] is True, out
        assert out.splitlines() == [f"PASS  {exercise}: 1/1 public checks pass.",
                                    f"      {check.name}: {FORM_ONLY}"], out


def test_other_passes_stay_one_line(capsys):
    ns = solution_namespace("01_spinning_up_concepts")
    ns["check"] = checker("01_spinning_up_concepts")
    capsys.readouterr()  # what the setup cell printed
    exec("__result = check('ex4_returns')", ns)
    assert capsys.readouterr().out == "PASS  ex4_returns: 2/2 public checks pass.\n"


def test_the_printer_shows_a_pass_message_only_when_the_outcome_asks(monkeypatch, capsys):
    def make(message, **details):
        return lambda rng, budget: ([Probe("1")], lambda results: Outcome.passed(message, **details))

    suite = Suite("99_demo", [Check("ex1", "quiet", 1, make("says nothing")),
                              Check("ex1", "loud", 1, make("the number is 42", **{SHOW_ON_PASS: True}))])
    import rlkit.course.selfcheck as selfcheck

    monkeypatch.setattr(selfcheck, "public_suite", lambda assignment: suite)
    monkeypatch.setattr(selfcheck, "budget", lambda assignment: None)
    ns = {"check": checker("99_demo")}
    exec("__result = check('ex1')", ns)
    assert capsys.readouterr().out == "PASS  ex1: 2/2 public checks pass.\n      loud: the number is 42\n"


# ------------------------------------------------------------------ hints teach: the build rule

def _demo_notebook() -> nbformat.NotebookNode:
    meta = {"nbgrader": {"schema_version": 3, "grade": False, "locked": False, "solution": True, "grade_id": "ex1"}}
    source = ("def policy_gradient_loss(log_prob, weights):\n"
              "    ### BEGIN SOLUTION\n"
              "    weights = weights.detach()  # data: no gradient into it\n"
              "    return -(log_prob * weights).mean()\n"
              "    ### END SOLUTION\n")
    return v4.new_notebook(cells=[v4.new_markdown_cell("# Demo"), v4.new_code_cell(source, metadata=meta)])


def _demo_suite(hint: str) -> Suite:
    return Suite("99_demo", [Check("ex1", "loss", 1, lambda rng, budget: ([], lambda r: Outcome.passed()),
                                   hint=hint)])


LEAKY_HINTS = [
    "return -(log_prob * weights).mean(): minus, because optimizers minimize.",  # a solution line
    "use -( log_prob*weights ).mean()",  # a long stretch of it, spaced differently
    "first weights = weights.detach(), then the loss",  # another line, its comment left out
]


@pytest.mark.parametrize("hint", LEAKY_HINTS)
def test_a_hint_that_spells_out_the_solution_fails_the_build(tmp_path, hint):
    sols = tmp_path / "solutions"
    sols.mkdir()
    nbformat.write(_demo_notebook(), str(sols / "99_demo.ipynb"))
    report = build(sols, tmp_path / "notebooks", suites=lambda name: _demo_suite(hint))
    assert report.problems, hint
    assert all("99_demo" in p and "ex1/loss" in p and "spells out the solution" in p for p in report.problems)
    check = build(sols, tmp_path / "notebooks", check=True, suites=lambda name: _demo_suite(hint))
    assert any("ex1/loss" in p for p in check.problems)


def test_a_hint_that_teaches_passes_the_build(tmp_path):
    sols = tmp_path / "solutions"
    sols.mkdir()
    nbformat.write(_demo_notebook(), str(sols / "99_demo.ipynb"))
    hint = ("the loss is minus the mean of log-prob times weight; the weights are data: no gradient may flow into "
            "them (weights.detach()).")  # a short piece of code that names the idea is fine
    assert build(sols, tmp_path / "notebooks", suites=lambda name: _demo_suite(hint)).problems == []
    assert build(sols, tmp_path / "notebooks", check=True, suites=lambda name: _demo_suite(hint)).problems == []


def test_a_stub_message_that_spells_out_the_solution_is_reported():
    sol = _demo_notebook()
    stu = student_notebook(sol, "99_demo")
    assert teaching_problems(sol, stu, "99_demo", None) == []  # the built stub names the exercise only
    stu.cells[1].source = stu.cells[1].source.replace(
        "replace this line with your code", "return -(log_prob * weights).mean()")
    (problem,) = teaching_problems(sol, stu, "99_demo", None)
    assert "stub message of ex1" in problem and "return -(log_prob * weights).mean()" in problem


def test_trivial_lines_comments_and_visible_text_are_not_leaks():
    code = exercise_code(_demo_notebook())["ex1"]
    assert code == ["weights = weights.detach()", "return -(log_prob * weights).mean()"]  # comments dropped
    assert code_given_away("no gradient into it", code) == []  # the solution's comment is not code
    assert code_given_away("return out", ["return out"]) == []
    assert code_given_away("return -(log_prob * weights).mean()", code,
                           visible=build_module.squash("return -(log_prob * weights).mean()")) == []


def test_the_course_hints_and_stubs_teach():
    problems = [p for p in build(check=True).problems if "spells out the solution" in p]
    assert problems == []
