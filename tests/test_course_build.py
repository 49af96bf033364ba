"""`rlkit course build`: solutions/ -> notebooks/ (stubs, cleared outputs, determinism, --check) and the
consistency of each course notebook with its suites and budgets."""

import ast
import copy
import json
import re
import shutil
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbformat import v4

from rlkit.budget import BUDGET_NAMES, SETTINGS
from rlkit.course.build import build, leaked_solution_lines, outside_solution_text, student_notebook
from rlkit.course.notebook import (
    NotebookError,
    dumps_notebook,
    read_notebook,
    solution_regions,
    solution_text,
    validate_metadata,
)
from rlkit.course.suites import hidden_suite, public_suite

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = ROOT / "solutions"
NOTEBOOKS = ROOT / "notebooks"
NAMES = sorted(p.stem for p in SOLUTIONS.glob("[0-9][0-9]_*.ipynb"))
STUB = re.compile(r'^(?P<indent>[ \t]*)raise NotImplementedError\("Exercise (?P<gid>[A-Za-z0-9_\-]+):')


def nbg(gid, *, solution=False, grade=False, locked=False, points=None, schema=3):
    """nbgrader v3 cell metadata, written out by hand (independent of rlkit's helpers)."""
    meta = {"schema_version": schema, "grade": grade, "solution": solution, "locked": locked, "grade_id": gid}
    if points is not None:
        meta["points"] = points
    return {"nbgrader": meta}


def solution_cell(source, gid, **kw):
    return v4.new_code_cell(source, metadata=nbg(gid, solution=True), **kw)


def check_cell(source, gid, points=1, **kw):
    return v4.new_code_cell(source, metadata=nbg(gid, grade=True, locked=True, points=points), **kw)


def notebook(*cells):
    return v4.new_notebook(cells=list(cells))


def is_code_solution(cell) -> bool:
    return cell.cell_type == "code" and bool(cell.metadata.get("nbgrader", {}).get("solution"))


def code_solution_cells(nb):
    return [c for c in nb.cells if is_code_solution(c)]


@pytest.fixture(scope="module")
def solutions():
    return {name: read_notebook(SOLUTIONS / f"{name}.ipynb") for name in NAMES}


def test_there_are_course_notebooks():
    assert "00_setup" in NAMES and "01_spinning_up_concepts" in NAMES
    assert sorted(p.stem for p in NOTEBOOKS.glob("*.ipynb")) == NAMES


# ------------------------------------------------------------------ student_notebook on the real solutions


@pytest.mark.parametrize("name", NAMES)
def test_every_solution_region_becomes_a_stub_naming_the_exercise(solutions, name):
    sol = solutions[name]
    stu = student_notebook(sol, name)
    pairs = [(s, t) for s, t in zip(sol.cells, stu.cells) if is_code_solution(s)]
    assert pairs, f"{name} has no code solution cells"
    outside = outside_solution_text(sol)
    for s, t in pairs:
        gid = s.metadata["nbgrader"]["grade_id"]
        src_lines, out_lines = s.source.splitlines(), t.source.splitlines()
        regions = solution_regions(s.source)
        assert regions, f"{name}/{gid}: the course's solution cells use markers"
        stubs = [(i, STUB.match(line)) for i, line in enumerate(out_lines) if STUB.match(line)]
        assert len(stubs) == len(regions), (gid, t.source)
        assert all(m["gid"] == gid for _, m in stubs), (gid, t.source)
        # the stub keeps the indentation of its BEGIN marker, and a "# YOUR CODE HERE" line precedes it
        begin_indents = [src_lines[b][: len(src_lines[b]) - len(src_lines[b].lstrip())] for b, _ in regions]
        assert [m["indent"] for _, m in stubs] == begin_indents
        assert all(out_lines[i - 1] == m["indent"] + "# YOUR CODE HERE" for i, m in stubs)
        # everything outside the regions survives, in order; nothing inside does
        inside = {i for b, e in regions for i in range(b, e + 1)}
        kept = [line for i, line in enumerate(src_lines) if i not in inside]
        stub_rows = {i for i, _ in stubs} | {i - 1 for i, _ in stubs}
        assert [line for i, line in enumerate(out_lines) if i not in stub_rows] == kept
        assert "BEGIN SOLUTION" not in t.source and "END SOLUTION" not in t.source
        for line in solution_text(s.source):
            if line.strip() and line.strip() not in outside:
                assert line.strip() not in t.source, (gid, line)
        ast.parse(t.source)  # the student cell is valid Python


def _calls_stub_first(fn: ast.FunctionDef) -> bool:
    body = fn.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]  # the docstring
    return bool(body) and isinstance(body[0], ast.Raise) and "NotImplementedError" in ast.unparse(body[0])


@pytest.mark.parametrize("name", NAMES)
def test_stubbed_exercises_raise_not_implemented_with_their_grade_id(solutions, name):
    import gymnasium

    stu = student_notebook(solutions[name], name)
    called = 0
    for cell in code_solution_cells(stu):
        gid = cell.metadata["nbgrader"]["grade_id"]
        ns = {"np": np, "gym": gymnasium}
        try:
            exec(compile(cell.source, f"<{gid}>", "exec"), ns)
        except NotImplementedError as exc:  # a top-level stub (e.g. ANSWERS = ...)
            assert gid in str(exc)
            called += 1
            continue
        for fn in ast.parse(cell.source).body:
            if isinstance(fn, ast.FunctionDef) and _calls_stub_first(fn):
                n_required = len(fn.args.args) - len(fn.args.defaults)
                with pytest.raises(NotImplementedError, match=re.escape(f"Exercise {gid}:")):
                    ns[fn.name](*([None] * n_required))
                called += 1
    assert called >= len(code_solution_cells(stu))


@pytest.mark.parametrize("name", NAMES)
def test_non_solution_cells_are_unchanged_and_outputs_cleared(solutions, name):
    sol = solutions[name]
    stu = student_notebook(sol, name)
    assert len(stu.cells) == len(sol.cells)
    for s, t in zip(sol.cells, stu.cells):
        assert (t.cell_type, t.get("id"), t.metadata) == (s.cell_type, s.get("id"), s.metadata)
        if not s.metadata.get("nbgrader", {}).get("solution"):
            assert t.source == s.source
        if t.cell_type == "code":
            assert t.outputs == [] and t.execution_count is None


@pytest.mark.parametrize("name", NAMES)
def test_student_notebook_leaves_the_solution_alone(solutions, name):
    sol = solutions[name]
    before = copy.deepcopy(sol)
    stu = student_notebook(sol, name)
    assert sol == before
    assert stu is not sol and stu.cells[0] is not sol.cells[0]


# ------------------------------------------------------------------ student_notebook on hand-made notebooks


def test_indented_region_inside_a_function_keeps_its_indentation():
    src = ("def f(x):\n"
           '    """Twice x plus two."""\n'
           "    y = x + 1\n"
           "    ### BEGIN SOLUTION\n"
           "    return 2 * y\n"
           "    ### END SOLUTION")
    nb = notebook(solution_cell(src, "ex_f"), check_cell('check("ex_f")', "ex_f_check"))
    out = student_notebook(nb, "tmp").cells[0].source.splitlines()
    assert out[:3] == ["def f(x):", '    """Twice x plus two."""', "    y = x + 1"]
    assert out[3] == "    # YOUR CODE HERE"
    assert out[4].startswith('    raise NotImplementedError("Exercise ex_f: ')
    assert len(out) == 5
    ns = {}
    exec("\n".join(out), ns)
    with pytest.raises(NotImplementedError, match="ex_f"):
        ns["f"](1)


def test_two_regions_at_different_depths():
    src = ("def g(xs):\n"
           "    out = []\n"
           "    for x in xs:\n"
           "        ### BEGIN SOLUTION\n"
           "        out.append(x * x)\n"
           "        ### END SOLUTION\n"
           "    ### BEGIN SOLUTION\n"
           "    return out\n"
           "    ### END SOLUTION\n"
           "TAIL = 1")
    out = student_notebook(notebook(solution_cell(src, "ex_g")), "tmp").cells[0].source.splitlines()
    stubs = [(i, STUB.match(line)) for i, line in enumerate(out) if STUB.match(line)]
    assert [(m["indent"], m["gid"]) for _, m in stubs] == [("        ", "ex_g"), ("    ", "ex_g")]
    assert out[:3] == ["def g(xs):", "    out = []", "    for x in xs:"] and out[-1] == "TAIL = 1"
    assert "out.append(x * x)" not in "\n".join(out) and "return out" not in "\n".join(out)
    ns = {}
    exec("\n".join(out), ns)
    with pytest.raises(NotImplementedError):
        ns["g"]([1])  # the stub inside the loop
    with pytest.raises(NotImplementedError):
        ns["g"]([])  # the stub at function level
    assert ns["TAIL"] == 1


def test_solution_cell_without_markers_is_replaced_whole():
    nb = notebook(solution_cell("def h():\n    return 42", "ex_h"))
    out = student_notebook(nb, "tmp").cells[0].source
    assert "return 42" not in out and "def h" not in out
    lines = out.splitlines()
    assert lines[0] == "# YOUR CODE HERE"
    assert STUB.match(lines[1]) and STUB.match(lines[1])["indent"] == "" and STUB.match(lines[1])["gid"] == "ex_h"
    with pytest.raises(NotImplementedError, match="ex_h"):
        exec(out, {})


def test_markdown_solution_cell_becomes_your_answer_here():
    md = v4.new_markdown_cell("The answer is **42** because ...",
                              metadata=nbg("q_md", solution=True, grade=True, points=2))
    out = student_notebook(notebook(md), "tmp").cells[0]
    assert out.cell_type == "markdown" and out.source == "YOUR ANSWER HERE"
    assert out.metadata == md.metadata


def test_outputs_execution_counts_and_hidden_tests_are_dropped():
    plain = v4.new_code_cell("print(1)", execution_count=3,
                             outputs=[v4.new_output("stream", name="stdout", text="1\n")])
    plain.metadata["execution"] = {"iopub.status.busy": "2024-01-01T00:00:00Z"}
    sol = solution_cell("def f():\n    ### BEGIN SOLUTION\n    return 1\n    ### END SOLUTION", "ex1",
                        execution_count=4, outputs=[v4.new_output("execute_result", data={"text/plain": "1"})])
    chk = check_cell('check("ex1")\n### BEGIN HIDDEN TESTS\nassert f() == 1  # secret\n### END HIDDEN TESTS\n'
                     "print('done')", "ex1_check")
    nb = notebook(plain, sol, chk)
    nb.metadata["widgets"] = {"state": {}}
    before = copy.deepcopy(nb)
    out = student_notebook(nb, "tmp")
    assert nb == before  # not modified in place
    for cell in out.cells:
        assert cell.outputs == [] and cell.execution_count is None
        assert "execution" not in cell.metadata
    assert out.cells[0].source == "print(1)"
    assert out.cells[2].source == "check(\"ex1\")\nprint('done')"
    assert "widgets" not in out.metadata


# ------------------------------------------------------------------ validate_metadata


def _bad(cell):
    cell["id"] = "bad-cell"
    return notebook(v4.new_markdown_cell("intro", id="intro-cell"), cell)


BAD_NOTEBOOKS = {
    "markers in a plain cell": _bad(v4.new_code_cell("### BEGIN SOLUTION\nx = 1\n### END SOLUTION")),
    "markers in a locked cell": _bad(v4.new_code_cell("### BEGIN SOLUTION\nx = 1\n### END SOLUTION",
                                                      metadata=nbg("setup", locked=True))),
    "nested BEGIN": _bad(solution_cell("### BEGIN SOLUTION\n### BEGIN SOLUTION\nx = 1\n### END SOLUTION\n"
                                       "### END SOLUTION", "ex1")),
    "unclosed BEGIN": _bad(solution_cell("def f():\n    ### BEGIN SOLUTION\n    return 1", "ex1")),
    "END without BEGIN": _bad(solution_cell("x = 1\n### END SOLUTION", "ex1")),
    "grade cell without points": _bad(v4.new_code_cell('check("ex1")', metadata=nbg("ex1_check", grade=True,
                                                                                   locked=True))),
    "wrong schema_version": _bad(solution_cell("x = 1", "ex1")),
    "solution cell without grade_id": _bad(v4.new_code_cell("x = 1", metadata=nbg(None, solution=True))),
}
BAD_NOTEBOOKS["wrong schema_version"].cells[1].metadata["nbgrader"]["schema_version"] = 1
BAD_NOTEBOOKS["duplicate grade_id"] = notebook(solution_cell("x = 1", "ex1", id="first-cell"),
                                               solution_cell("y = 2", "ex1", id="bad-cell"))


@pytest.mark.parametrize("case", sorted(BAD_NOTEBOOKS))
def test_validate_metadata_rejects_and_names_the_cell(case):
    nb = BAD_NOTEBOOKS[case]
    with pytest.raises(NotebookError) as err:
        validate_metadata(nb, "99_demo")
    msg = str(err.value)
    assert "99_demo" in msg and "cell 1" in msg and "bad-cell" in msg, msg
    with pytest.raises(NotebookError):  # the build refuses it too
        student_notebook(nb, "99_demo")


def test_validate_metadata_messages_say_what_is_wrong():
    msgs = {}
    for case, nb in BAD_NOTEBOOKS.items():
        with pytest.raises(NotebookError) as err:
            validate_metadata(nb, "99_demo")
        msgs[case] = str(err.value)
    assert "not a solution cell" in msgs["markers in a plain cell"]
    assert "duplicate grade_id 'ex1'" in msgs["duplicate grade_id"]
    assert "nested" in msgs["nested BEGIN"] and "line 2" in msgs["nested BEGIN"]
    assert "never closed" in msgs["unclosed BEGIN"] and "line 2" in msgs["unclosed BEGIN"]
    assert "points" in msgs["grade cell without points"]
    assert "schema_version must be 3" in msgs["wrong schema_version"]


def test_validate_metadata_accepts_a_well_formed_notebook():
    nb = notebook(v4.new_markdown_cell("intro"),
                  v4.new_code_cell("import os", metadata=nbg("setup", locked=True)),
                  solution_cell("def f():\n    ### BEGIN SOLUTION\n    return 1\n    ### END SOLUTION", "ex1"),
                  check_cell('check("ex1")', "ex1_check", points=2.5),
                  v4.new_markdown_cell("answer", metadata=nbg("q1", solution=True, grade=True, points=1)))
    validate_metadata(nb, "99_demo")  # no exception


# ------------------------------------------------------------------ build() and build(check=True)


def _files(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.glob("*.ipynb"))}


@pytest.fixture()
def built(tmp_path):
    out = tmp_path / "notebooks"
    report = build(SOLUTIONS, out)
    assert report.problems == []
    assert sorted(p.name for p in report.written) == [f"{n}.ipynb" for n in NAMES]
    return out


def test_build_is_deterministic(built, tmp_path):
    first = _files(built)
    again = build(SOLUTIONS, built)
    assert again.written == [] and again.problems == []  # nothing to rewrite
    other = tmp_path / "other"
    build(SOLUTIONS, other)
    assert _files(other) == first == _files(built)
    for name, data in first.items():  # and it is exactly dumps_notebook of student_notebook
        sol = read_notebook(SOLUTIONS / name)
        assert data.decode("utf-8") == dumps_notebook(student_notebook(sol, Path(name).stem))
        assert nbformat.validate(nbformat.reads(data.decode("utf-8"), as_version=4)) is None


def test_check_on_a_fresh_build_has_no_problems(built):
    assert build(SOLUTIONS, built, check=True).problems == []


def test_check_reports_an_edited_notebook_as_stale(built):
    target = built / f"{NAMES[-1]}.ipynb"
    nb = nbformat.read(str(target), as_version=4)
    nb.cells[0].source += "\n\nan edit made by hand"
    target.write_text(dumps_notebook(nb), encoding="utf-8")
    problems = build(SOLUTIONS, built, check=True).problems
    assert len(problems) == 1 and "stale" in problems[0] and target.name in problems[0], problems


def test_check_reports_a_solution_line_added_to_a_built_notebook(built, solutions):
    name = NAMES[-1]
    sol = solutions[name]
    outside = outside_solution_text(sol)
    cell_index, line = next((i, ln.strip()) for i, c in enumerate(sol.cells) if is_code_solution(c)
                            for ln in solution_text(c.source) if len(ln.strip()) >= 12
                            and not ln.strip().startswith("#") and ln.strip() not in outside)
    target = built / f"{name}.ipynb"
    nb = nbformat.read(str(target), as_version=4)
    nb.cells[cell_index].source += "\n    " + line
    leaky = dumps_notebook(nb)
    target.write_text(leaky, encoding="utf-8")
    problems = build(SOLUTIONS, built, check=True).problems
    assert problems and all(target.name in p for p in problems), problems
    # the leak detector behind the build names the line itself
    assert line in leaked_solution_lines(sol, leaky)
    assert leaked_solution_lines(sol, dumps_notebook(student_notebook(sol, name))) == []


def test_check_reports_solution_markers_in_a_built_notebook(built):
    target = built / f"{NAMES[0]}.ipynb"
    nb = nbformat.read(str(target), as_version=4)
    nb.cells.append(v4.new_code_cell("### BEGIN SOLUTION\n### END SOLUTION"))
    target.write_text(dumps_notebook(nb), encoding="utf-8")
    problems = build(SOLUTIONS, built, check=True).problems
    assert any("solution markers" in p and target.name in p for p in problems), problems


def test_check_reports_missing_and_extra_notebooks(built):
    (built / f"{NAMES[0]}.ipynb").unlink()
    shutil.copy(built / f"{NAMES[-1]}.ipynb", built / "99_orphan.ipynb")
    problems = build(SOLUTIONS, built, check=True).problems
    assert any("missing" in p and f"{NAMES[0]}.ipynb" in p for p in problems), problems
    assert any("99_orphan.ipynb" in p and "no source" in p for p in problems), problems
    assert len(problems) == 2


def test_build_without_check_repairs_and_removes_extras(built):
    (built / f"{NAMES[0]}.ipynb").write_text("{}", encoding="utf-8")
    (built / "99_orphan.ipynb").write_text("{}", encoding="utf-8")
    report = build(SOLUTIONS, built)
    assert [p.name for p in report.written] == [f"{NAMES[0]}.ipynb"]
    assert not (built / "99_orphan.ipynb").exists()
    assert build(SOLUTIONS, built, check=True).problems == []


@pytest.mark.parametrize("what", ["output", "execution_count"])
def test_check_reports_a_solution_committed_with_outputs(built, tmp_path, what):
    sols = tmp_path / "solutions"
    shutil.copytree(SOLUTIONS, sols)
    name = NAMES[-1]
    nb = read_notebook(sols / f"{name}.ipynb")
    index = next(i for i, c in enumerate(nb.cells) if c.cell_type == "code")
    if what == "output":
        nb.cells[index].outputs = [v4.new_output("stream", name="stdout", text="hello\n")]
    else:
        nb.cells[index].execution_count = 7
    (sols / f"{name}.ipynb").write_text(dumps_notebook(nb), encoding="utf-8")
    problems = build(sols, built, check=True).problems
    assert len(problems) == 1, problems  # the student build itself is unchanged: outputs never reach it
    assert f"{name}.ipynb cell {index}" in problems[0] and "without outputs" in problems[0]


def test_check_reports_an_empty_solutions_folder(tmp_path):
    (tmp_path / "sols").mkdir()
    problems = build(tmp_path / "sols", tmp_path / "out", check=True).problems
    assert any("no course notebooks" in p for p in problems)


# ------------------------------------------------------------------ the committed course


def test_committed_notebooks_match_a_fresh_build():
    report = build(check=True)
    assert report.problems == [], "\n".join(report.problems)


@pytest.mark.parametrize("folder", ["solutions", "notebooks"])
def test_committed_notebooks_have_no_outputs(folder):
    paths = sorted((ROOT / folder).glob("*.ipynb"))
    assert paths
    for path in paths:
        raw = json.loads(path.read_text(encoding="utf-8"))
        for i, cell in enumerate(raw["cells"]):
            if cell["cell_type"] == "code":
                assert cell["outputs"] == [] and cell["execution_count"] is None, f"{path.name} cell {i}"
            assert "execution" not in cell.get("metadata", {}), f"{path.name} cell {i}"


@pytest.mark.parametrize("name", NAMES)
def test_solution_cells_and_suites_agree(solutions, name):
    sol = solutions[name]
    code_gids = [c.metadata["nbgrader"]["grade_id"] for c in code_solution_cells(sol)]
    all_gids = [c.metadata["nbgrader"]["grade_id"] for c in sol.cells
                if c.metadata.get("nbgrader", {}).get("solution")]
    hidden, public = hidden_suite(name), public_suite(name)
    assert hidden.assignment == name and public.assignment == name
    for gid in code_gids:
        assert gid in hidden.exercises(), f"{name}: solution cell {gid} has no hidden checks"
        assert gid in public.exercises(), f"{name}: solution cell {gid} has no public self-check"
    for gid in hidden.exercises():
        assert gid in all_gids, f"{name}: hidden checks for {gid}, which has no solution cell"
    for gid in public.exercises():
        assert gid in all_gids, f"{name}: public checks for {gid}, which has no solution cell"


@pytest.mark.parametrize("name", NAMES)
def test_check_cell_points_equal_the_hidden_points(solutions, name):
    cells = {c.metadata.get("nbgrader", {}).get("grade_id"): c for c in solutions[name].cells}
    hidden = hidden_suite(name)
    for gid in hidden.exercises():
        cell = cells.get(f"{gid}_check")
        assert cell is not None, f"{name}: no check cell {gid}_check"
        meta = cell.metadata["nbgrader"]
        assert meta["grade"] is True and meta["locked"] is True
        assert meta["points"] == hidden.points(gid), (gid, meta["points"], hidden.points(gid))
        assert f'check("{gid}")' in cell.source
    graded = [c for c in solutions[name].cells if c.metadata.get("nbgrader", {}).get("grade")]
    assert sum(c.metadata["nbgrader"]["points"] for c in graded) == hidden.points()


@pytest.mark.parametrize("name", NAMES)
def test_one_parameters_cell_reading_the_budget(solutions, name):
    tagged = [c for c in solutions[name].cells if "parameters" in c.metadata.get("tags", [])]
    assert len(tagged) == 1, f"{name}: {len(tagged)} cells tagged parameters"
    assert tagged[0].cell_type == "code" and "RLKIT_BUDGET" in tagged[0].source
    assert name in SETTINGS, f"rlkit/budget.py SETTINGS has no entry for {name}"
    assert set(SETTINGS[name]) == set(BUDGET_NAMES)
    keys = {b: set(params) for b, params in SETTINGS[name].items()}
    assert keys["smoke"] == keys["grade"] == keys["full"], keys


def test_validate_metadata_allows_several_ungraded_nbgrader_cells_without_grade_id():
    # regression test: rlkit/course/notebook.py validate_metadata (fixed)
    plain = {"schema_version": 3, "grade": False, "solution": False, "locked": False}
    nb = notebook(v4.new_code_cell("a = 1", metadata={"nbgrader": dict(plain)}),
                  v4.new_code_cell("b = 2", metadata={"nbgrader": dict(plain)}))
    validate_metadata(nb, "99_demo")
