"""The one-line self-check `check("ex4_returns")`, run against namespaces that play the student's notebook."""

import math
from pathlib import Path

import nbformat
import numpy as np
import pytest

from rlkit.course.selfcheck import SelfCheckError, checker, run_public
from rlkit.course.suites import public_suite

ROOT = Path(__file__).resolve().parents[1]
ASSIGNMENT = "01_spinning_up_concepts"


pytestmark = pytest.mark.usefixtures("selfcheck_env")


def run_check(ns: dict, exercise: str) -> bool:
    """Call check() the way a notebook cell does: from code whose globals are the student's namespace."""
    ns.setdefault("np", np)
    ns["check"] = checker(ASSIGNMENT)
    exec(f"__result = check({exercise!r})", ns)
    return ns["__result"]


def define(tmp_path: Path, source: str, ns: dict | None = None) -> dict:
    """Define student code as Jupyter does: a file under an ipykernel_* folder, so tracebacks can point into it."""
    cell_dir = tmp_path / "ipykernel_4242"
    cell_dir.mkdir(exist_ok=True)
    path = cell_dir / f"{len(list(cell_dir.iterdir()))}.py"
    path.write_text(source)
    ns = {"np": np} if ns is None else ns
    exec(compile(source, str(path), "exec"), ns)
    return ns


# ------------------------------------------------------------------ independent reference implementations


def discounted_return(rewards, gamma):
    total = 0.0
    for t in range(len(rewards)):
        total += gamma**t * float(rewards[t])
    return total


def reward_to_go(rewards, gamma):
    n = len(rewards)
    return [sum(gamma ** (k - t) * float(rewards[k]) for k in range(t, n)) for t in range(n)]


def categorical_log_prob(logits, actions):
    out = []
    for row, a in zip(np.asarray(logits, dtype=float), np.asarray(actions)):
        m = max(row)
        out.append(row[a] - (m + math.log(sum(math.exp(x - m) for x in row))))
    return out


def sample_categorical(logits, rng):
    logits = np.asarray(logits, dtype=float)
    actions = []
    for row in logits:
        p = np.exp(row - row.max())
        actions.append(int(rng.choice(len(row), p=p / p.sum())))
    return np.array(actions)


def gaussian_log_prob(mean, log_std, actions):
    out = []
    for mu_row, a_row in zip(np.asarray(mean, dtype=float), np.asarray(actions, dtype=float)):
        total = 0.0
        for mu, ls, a in zip(mu_row, np.asarray(log_std, dtype=float), a_row):
            sigma = math.exp(ls)
            total += -0.5 * ((a - mu) / sigma) ** 2 - math.log(sigma) - 0.5 * math.log(2 * math.pi)
        out.append(total)
    return out


def sample_gaussian(mean, log_std, rng):
    mean = np.asarray(mean, dtype=float)
    return mean + np.exp(np.asarray(log_std, dtype=float)) * rng.normal(size=mean.shape)


def bellman_solve(P, R, pi, gamma):
    """Iterative policy evaluation (no linear solve)."""
    P, R, pi = (np.asarray(x, dtype=float) for x in (P, R, pi))
    V = np.zeros(P.shape[0])
    for _ in range(200):
        V = np.array([sum(pi[s, a] * (R[s, a] + gamma * P[s, a] @ V) for a in range(R.shape[1]))
                      for s in range(R.shape[0])])
    Q = R + gamma * P @ V
    return V, Q, Q - V[:, None]


REFERENCE = {
    "ex2_categorical": {"categorical_log_prob": categorical_log_prob, "sample_categorical": sample_categorical},
    "ex3_gaussian": {"gaussian_log_prob": gaussian_log_prob, "sample_gaussian": sample_gaussian},
    "ex4_returns": {"discounted_return": discounted_return, "reward_to_go": reward_to_go},
    "ex5_bellman": {"bellman_solve": bellman_solve},
    "ex7_taxonomy": {"ANSWERS": {"q1": "model-free", "q2": "model-based", "q3": "on-policy", "q4": "off-policy",
                                 "q5": "q-learning", "q6": "both"}},
}


def test_hand_derived_cases():
    """The references agree with values worked out on paper."""
    assert discounted_return([1.0, 1.0, 1.0], 0.5) == 1.75
    assert reward_to_go([0.0, 0.0, 10.0], 0.9) == pytest.approx([8.1, 9.0, 10.0])
    assert categorical_log_prob([[0.0, math.log(3.0)]], [1])[0] == pytest.approx(math.log(0.75))
    assert gaussian_log_prob([[0.0, 0.0]], [0.0, 0.0], [[0.0, 0.0]])[0] == pytest.approx(-math.log(2 * math.pi))
    V, Q, A = bellman_solve(np.ones((1, 1, 1)), np.ones((1, 1)), np.ones((1, 1)), 0.5)
    np.testing.assert_allclose(V, [2.0])
    np.testing.assert_allclose(Q, [[2.0]])
    np.testing.assert_allclose(A, [[0.0]], atol=1e-12)
    # two states that swap, reward 1 in state 0: V0 = 1 + V1 / 2, V1 = V0 / 2, so V = [4/3, 2/3]
    V, _, _ = bellman_solve(np.array([[[0.0, 1.0]], [[1.0, 0.0]]]), np.array([[1.0], [0.0]]), np.ones((2, 1)), 0.5)
    np.testing.assert_allclose(V, [4 / 3, 2 / 3])


# ------------------------------------------------------------------ PASS


@pytest.mark.parametrize("exercise", sorted(REFERENCE))
def test_correct_code_passes(exercise, capsys):
    ns = dict(REFERENCE[exercise])
    assert run_check(ns, exercise) is True
    out = capsys.readouterr().out
    n = len(public_suite(ASSIGNMENT).for_exercise(exercise))
    assert out.startswith(f"PASS  {exercise}: {n}/{n} public checks pass."), out
    assert "FAIL" not in out


def test_run_public_scores_every_check(capsys):
    results = run_public(ASSIGNMENT, "ex4_returns", dict(REFERENCE["ex4_returns"]))
    assert [name for name, _ in results] == ["discounted_return", "reward_to_go"]
    assert all(outcome.score == 1.0 for _, outcome in results)


def test_strict_mode_lets_a_pass_through(monkeypatch, capsys):
    monkeypatch.setenv("RLKIT_STRICT_CHECKS", "1")
    assert run_check(dict(REFERENCE["ex4_returns"]), "ex4_returns") is True


# ------------------------------------------------------------------ FAIL


def _student_cell(gid: str) -> str:
    nb = nbformat.read(str(ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb"), as_version=4)
    (cell,) = [c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade_id") == gid]
    return cell.source


def test_the_untouched_stub_says_not_started(tmp_path, capsys):
    ns = define(tmp_path, _student_cell("ex4_returns"))  # the stub exactly as students get it
    with pytest.raises(NotImplementedError):
        ns["discounted_return"]([1.0], 0.5)
    assert run_check(ns, "ex4_returns") is False
    out = capsys.readouterr().out
    assert out.startswith("FAIL  ex4_returns: 0/2 public checks pass."), out
    assert "not started yet" in out and "Exercise ex4_returns" in out
    assert "Traceback" not in out and 'File "' not in out


def test_one_function_done_one_not(tmp_path, capsys):
    ns = define(tmp_path, _student_cell("ex4_returns"))
    ns["discounted_return"] = discounted_return
    assert run_check(ns, "ex4_returns") is False
    out = capsys.readouterr().out
    assert "1/2 public checks pass" in out and "reward_to_go: not started yet" in out


def test_an_off_by_one_discount_shows_the_case_expected_got_and_hint(tmp_path, capsys):
    ns = define(tmp_path, "def discounted_return(rewards, gamma):\n"
                          "    return float(sum(gamma ** (t + 1) * r for t, r in enumerate(rewards)))\n")
    ns["reward_to_go"] = reward_to_go
    assert run_check(ns, "ex4_returns") is False
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0] == "FAIL  ex4_returns: 1/2 public checks pass."
    # first case: rewards [1, 1, 1], gamma 0.5: 0.5 + 0.25 + 0.125 = 0.875 instead of 1 + 0.5 + 0.25 = 1.75
    assert lines[1].strip().startswith("discounted_return: case 1/4 (rewards=[1.0, 1.0, 1.0], gamma=0.5)")
    assert "expected 1.75" in lines[1] and "got 0.875" in lines[1]
    hint = next(c.hint for c in public_suite(ASSIGNMENT).checks if c.name == "discounted_return")
    assert hint and lines[2].strip() == f"hint: {hint}"
    assert "Traceback" not in out


def test_a_wrong_shape_is_reported(tmp_path, capsys):
    ns = define(tmp_path, "def reward_to_go(rewards, gamma):\n    return sum(rewards)\n")
    ns["discounted_return"] = discounted_return
    assert run_check(ns, "ex4_returns") is False
    out = capsys.readouterr().out
    assert "reward_to_go: case 1/4" in out and "expected shape (3,), got shape ()" in out


def test_an_exception_is_named_without_a_traceback(tmp_path, capsys):
    ns = define(tmp_path, "def discounted_return(rewards, gamma):\n"
                          "    last = rewards[len(rewards)]\n"
                          "    return last\n")
    ns["reward_to_go"] = reward_to_go
    assert run_check(ns, "ex4_returns") is False
    out = capsys.readouterr().out
    assert "FAIL  ex4_returns" in out
    assert "your code raised IndexError" in out
    assert "line 2: last = rewards[len(rewards)]" in out  # the student's own line
    assert "Traceback" not in out and 'File "' not in out


def test_unanswered_questions_are_listed(capsys):
    ns = {"ANSWERS": {"q1": "model-free", "q2": ..., "q3": ..., "q4": "off-policy", "q5": ..., "q6": ...}}
    assert run_check(ns, "ex7_taxonomy") is False
    assert "not answered yet: q2, q3, q5, q6" in capsys.readouterr().out


def test_strict_mode_raises_on_failure(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("RLKIT_STRICT_CHECKS", "1")
    ns = define(tmp_path, _student_cell("ex4_returns"))
    with pytest.raises(SelfCheckError, match="ex4_returns: discounted_return: not started yet"):
        run_check(ns, "ex4_returns")
    assert issubclass(SelfCheckError, AssertionError)
    assert "FAIL" in capsys.readouterr().out  # it still prints the feedback first


def test_strict_mode_only_for_exactly_one(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("RLKIT_STRICT_CHECKS", "0")
    ns = define(tmp_path, _student_cell("ex4_returns"))
    assert run_check(ns, "ex4_returns") is False


def test_skipped_while_the_grader_runs_the_notebook(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NBGRADER_EXECUTION", "autograde")
    monkeypatch.setenv("RLKIT_STRICT_CHECKS", "1")
    ns = define(tmp_path, _student_cell("ex4_returns"))
    assert run_check(ns, "ex4_returns") is True  # the grader's own hidden checks decide
    out = capsys.readouterr().out
    assert "skipped" in out and "FAIL" not in out


def test_unknown_exercise_lists_the_known_ones():
    with pytest.raises(KeyError) as err:
        run_check({}, "ex99_nope")
    msg = str(err.value)
    known = public_suite(ASSIGNMENT).exercises()
    assert "ex99_nope" in msg and "ex4_returns" in known
    assert all(gid in msg for gid in known), msg


def test_unknown_assignment_is_a_key_error():
    check = checker("99_no_such_notebook")
    with pytest.raises(KeyError, match="99_no_such_notebook"):
        check("ex1")
