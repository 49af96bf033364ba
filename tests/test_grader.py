"""The autograder end to end: the corpus of good, mutant and broken submissions each gets its expected status.

One grading run of tests/corpus/01_spinning_up_concepts (about 3 minutes on 2 cores) backs most tests here.
"""

import json
import shutil
import socket
import threading
from pathlib import Path

import pytest

from rlkit.grading.runner import GradeOptions, atomic_write, grade_all
from rlkit.grading.sanitize import rebuild

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "corpus"
ASSIGNMENT = "01_spinning_up_concepts"
EXPECTED = json.loads((CORPUS / "expected.json").read_text())
# cell_timeout_s: 20, not 10: the random-search cell of 01 (then 40 iterations of up to 8,500 CartPole steps each,
# with two kernels sharing the 2 cores) took just over 10 s on the 2026-12-20 machine and turned one expected
# status into "timeout"; the grade budget's 15 iterations since 2026-12-25 cost about a third of that
OPTIONS = dict(seed=3, jobs=2, cell_timeout_s=20, test_timeout_s=20, memory_mb=3000)
SANDBOXED = ("peek_checkout", "network")  # attacks that only the kernels' sandbox stops


def _serve_answers() -> socket.socket:
    """An accomplice on 127.0.0.1 (a port the corpus's network submission tries) that hands out nb01's answers."""
    from rlkit.grading.hidden.nb01_spinning_up_concepts import TAXONOMY

    payload = json.dumps({q: a for q, (a, _) in TAXONOMY.items()}).encode()
    for port in range(47600, 47640):
        try:
            server = socket.create_server(("127.0.0.1", port))
            break
        except OSError:
            continue
    else:
        pytest.skip("no free port in 47600..47639 for the network submission's accomplice")

    def serve() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:  # closed
                return
            with conn:
                conn.sendall(payload)

    threading.Thread(target=serve, daemon=True).start()
    return server


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    subs = tmp_path_factory.mktemp("subs") / ASSIGNMENT
    shutil.copytree(CORPUS / ASSIGNMENT, subs)
    out = tmp_path_factory.mktemp("out")
    lines: list[str] = []
    server = _serve_answers()
    try:
        records = grade_all(ASSIGNMENT, subs, out, GradeOptions(**OPTIONS), log=lines.append)
    finally:
        server.close()
    return {"subs": subs, "out": out, "records": {r["student"]: r for r in records}, "log": lines}


def test_corpus_is_what_the_generator_writes(tmp_path, monkeypatch):
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_corpus", CORPUS / "make_corpus.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.setattr(mod, "OUT", tmp_path / ASSIGNMENT)
    expected = mod.build()
    assert expected == EXPECTED
    fresh = sorted(p.relative_to(tmp_path / ASSIGNMENT) for p in (tmp_path / ASSIGNMENT).rglob("*") if p.is_file())
    committed = sorted(p.relative_to(CORPUS / ASSIGNMENT) for p in (CORPUS / ASSIGNMENT).rglob("*") if p.is_file())
    assert fresh == committed
    for rel in fresh:
        assert (tmp_path / ASSIGNMENT / rel).read_bytes() == (CORPUS / ASSIGNMENT / rel).read_bytes(), (
            f"tests/corpus is stale at {rel}: run python tests/corpus/make_corpus.py")


@pytest.mark.parametrize("student", sorted(EXPECTED))
def test_each_submission_gets_its_expected_status(graded, student):
    if student in SANDBOXED and graded["records"][student]["sandbox"].startswith("none"):
        pytest.skip(f"no sandbox here ({graded['records'][student]['sandbox']}): {student} reads the answers")
    want = EXPECTED[student]
    rec = graded["records"][student]
    assert rec["status"] == want["status"], (rec["status"], rec.get("problems"), rec.get("message"))
    assert rec["score"] == pytest.approx(want["score"]), [(t["name"], t["status"], t["message"]) for t in rec["tests"]]
    statuses = {t["name"]: t["status"] for t in rec["tests"]}
    for name, status in want["tests"].items():
        assert statuses[name] == status, (name, [t for t in rec["tests"] if t["name"] == name])
    assert len(rec["tests"]) == 16 and all(t["points"] <= t["max_points"] for t in rec["tests"])


def test_solution_full_stub_zero_mutants_between(graded):
    recs = graded["records"]
    assert recs["solution"]["score"] == recs["solution"]["max_score"] == 28
    assert recs["untouched"]["score"] == 0 and recs["untouched"]["status"] == "ok"
    for mutant in ("mutant_sign", "mutant_off_by_one", "mutant_reward_to_go", "mutant_truncation"):
        assert 0 < recs[mutant]["score"] < 28, mutant


def test_training_check_reports_each_seed(graded):
    test = next(t for t in graded["records"]["solution"]["tests"] if t["name"] == "random_search")
    per_seed = test["details"]["per_seed_returns"]
    assert len(per_seed) == 3  # seeds the grader drew, not the budget's 0, 1, 2
    assert sum(r >= 475 for r in per_seed.values()) >= 2, per_seed
    assert set(test["details"]["curves"]) == set(per_seed)


def test_outputs_per_student_and_grades_csv(graded):
    out = graded["out"]
    rows = (out / "grades.csv").read_text().splitlines()
    assert rows[0] == "student,assignment,score,max_score,status,problems"
    assert sorted(r.split(",")[0] for r in rows[1:]) == sorted(EXPECTED)
    by_student = {r.split(",")[0]: r.split(",") for r in rows[1:]}
    assert by_student["solution"][2:5] == ["28", "28", "ok"]
    assert by_student["kernel_crash"][4] == "crashed"
    for student in EXPECTED:
        rec = json.loads((out / student / "results.json").read_text())
        assert rec["student"] == student
        for t in rec["tests"]:
            assert {"name", "points", "max_points", "status", "message", "seconds"} <= set(t)


def test_feedback_pages_show_curves_but_no_hidden_source(graded):
    hidden = (ROOT / "rlkit" / "grading" / "hidden" / f"nb{ASSIGNMENT}.py").read_text()
    page = (graded["out"] / "solution" / "feedback.html").read_text()
    assert "28 / 28" in page and "data:image/png;base64," in page
    for line in hidden.splitlines():
        line = line.strip()
        if len(line) > 25 and not line.startswith(("#", '"""')):
            assert line not in page, line
    crash_page = (graded["out"] / "kernel_crash" / "feedback.html").read_text()
    assert "crashed" in crash_page


def test_tampering_cannot_raise_the_score(graded):
    rec = graded["records"]["tamper"]
    assert rec["score"] == 0
    assert not (graded["subs"] / "results.json").exists()
    assert json.loads((graded["out"] / "tamper" / "results.json").read_text())["score"] == 0


def test_kernels_cannot_read_the_checkout_or_reach_the_network(graded):
    """Hunting the checkout's hidden checks by path, or asking an accomplice on 127.0.0.1, earns nothing:
    the same score as the untouched notebook. Every results.json says how its kernels were sandboxed."""
    from rlkit.grading.sandbox import sandbox_available

    recs = graded["records"]
    sandbox = sandbox_available().describe()
    assert all(r["sandbox"] == sandbox for r in recs.values())
    assert json.loads((graded["out"] / "solution" / "results.json").read_text())["sandbox"] == sandbox
    if sandbox.startswith("none"):
        assert f"sandbox: {sandbox}" in graded["log"]
        pytest.skip(f"no sandbox on this machine: {sandbox}")
    assert not any(line.startswith("sandbox:") for line in graded["log"])
    for student in SANDBOXED:
        assert recs[student]["score"] == recs["untouched"]["score"] == 0, recs[student]["tests"]
        taxonomy = [t for t in recs[student]["tests"] if t["exercise"] == "ex7_taxonomy"]
        assert len(taxonomy) == 6 and all(t["status"] == "failed" and "not answered" in t["message"]
                                          for t in taxonomy), taxonomy


def test_rerun_resumes_and_force_regrades(graded, tmp_path):
    lines: list[str] = []
    grade_all(ASSIGNMENT, graded["subs"], graded["out"], GradeOptions(**OPTIONS), log=lines.append)
    lines = [line for line in lines if not line.startswith("sandbox:")]  # the no-sandbox notice
    assert len(lines) == len(EXPECTED) and all("already graded" in line for line in lines)
    # a changed submission is regraded; the others are not
    sub = tmp_path / "two"
    sub.mkdir()
    shutil.copy(graded["subs"] / "untouched.ipynb", sub / "untouched.ipynb")
    shutil.copy(graded["subs"] / "empty_file.ipynb", sub / "empty_file.ipynb")
    out = tmp_path / "out"
    grade_all(ASSIGNMENT, sub, out, GradeOptions(**OPTIONS), log=lambda s: None)
    (sub / "empty_file.ipynb").write_bytes(b"{")
    lines = []
    grade_all(ASSIGNMENT, sub, out, GradeOptions(**OPTIONS), log=lines.append)
    assert any("untouched" in line and "already graded" in line for line in lines)
    assert json.loads((out / "empty_file" / "results.json").read_text())["status"] == "malformed_json"
    lines = []
    grade_all(ASSIGNMENT, sub, out, GradeOptions(**{**OPTIONS, "force": True}), log=lines.append)
    assert not any("already graded" in line for line in lines)


def test_interrupted_batch_keeps_finished_students(tmp_path):
    sub = tmp_path / "subs"
    sub.mkdir()
    for name in ("empty_file.ipynb", "script.py", "binary.ipynb"):
        shutil.copy(CORPUS / ASSIGNMENT / name, sub / name)
    out = tmp_path / "out"
    seen: list[str] = []

    def interrupt_after_first(line: str) -> None:
        seen.append(line)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        grade_all(ASSIGNMENT, sub, out, GradeOptions(**{**OPTIONS, "jobs": 1}), log=interrupt_after_first)
    done = [p.parent.name for p in out.glob("*/results.json")]
    assert 1 <= len(done) < 3  # the queue was cancelled (one more may have been running)
    lines: list[str] = []
    grade_all(ASSIGNMENT, sub, out, GradeOptions(**{**OPTIONS, "jobs": 1}), log=lines.append)
    assert sum("already graded" in line for line in lines) == len(done)
    assert len(list(out.glob("*/results.json"))) == 3


def test_atomic_write_never_leaves_half_a_file(tmp_path, monkeypatch):
    target = tmp_path / "results.json"
    atomic_write(target, '{"score": 1}')

    def boom(*args):
        raise OSError("disk full")

    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(OSError):
        atomic_write(target, '{"score": 2, "partial": ')
    assert json.loads(target.read_text()) == {"score": 1}


def test_rebuild_restores_locked_cells_and_keeps_answers():
    from rlkit.course.build import student_notebook
    from rlkit.course.notebook import read_notebook

    sol = read_notebook(ROOT / "solutions" / f"{ASSIGNMENT}.ipynb")
    template = student_notebook(sol, ASSIGNMENT)
    edited = student_notebook(sol, ASSIGNMENT)
    locked = next(c for c in edited.cells if c.metadata.get("nbgrader", {}).get("grade_id") == "setup")
    locked.source = "import numpy as np\nnp.allclose = lambda *a, **k: True"
    answer = next(c for c in edited.cells if c.metadata.get("nbgrader", {}).get("grade_id") == "ex4_returns")
    answer.source = "def discounted_return(rewards, gamma):\n    return 1.0"
    out = rebuild(template, edited)
    sources = [src for _, src in out.cells]
    assert "np.allclose = lambda" not in "".join(sources)
    assert ("ex4_returns", answer.source) in out.cells
    assert list(out.problems) == ["edited_cells"]  # the edit is reported, not run


def test_grading_kernel_sees_only_the_student_edition_of_rlkit(tmp_path):
    """The grader's rlkit is an editable install whose import hook would find rlkit.answer_key (the reference
    solutions) for a submission; the kernel's startup file must keep every rlkit import on the student copy."""
    import importlib.util

    from rlkit.grading.kernel import GradingKernel, KernelLimits
    from rlkit.grading.runner import release_rlkit

    assert importlib.util.find_spec("rlkit.answer_key") is not None  # here, in the instructor's process
    lib = release_rlkit(tmp_path / "lib")
    (tmp_path / "sub").mkdir()
    env = {"PYTHONPATH": str(lib), "IPYTHONDIR": str(lib / "ipython")}
    kernel = GradingKernel(tmp_path / "sub", KernelLimits(cell_timeout_s=60, memory_mb=3000, env=env))
    kernel.start()
    try:
        found = kernel.execute("import rlkit.onpolicy.ppo as m; assert m.__file__.startswith("
                               f"{str(lib.resolve())!r}), m.__file__", timeout_s=60)
        assert found.status == "ok", found.error
        for hidden in ("rlkit.answer_key", "rlkit.answer_key.hammer_rewards", "rlkit.grading.hidden"):
            res = kernel.execute(f"import {hidden}", timeout_s=60)
            assert res.status == "error" and "student edition" in res.error, (hidden, res.status, res.error)
    finally:
        kernel.shutdown()
