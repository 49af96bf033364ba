"""`rlkit course build`: turn solutions/ (the source of truth) into the student notebooks/.

Each ``### BEGIN SOLUTION`` ... ``### END SOLUTION`` region becomes a stub that raises NotImplementedError
pointing at its exercise; hidden-test regions and outputs are dropped. The output is a pure function of
the solutions, so ``--check`` can rebuild in memory and compare bytes. What a student reads besides the
notebook must teach, not answer: a public check's hint or a stub's message that spells out its exercise's
solution code is a build problem (:func:`teaching_problems`).
"""

from __future__ import annotations

import copy
import json
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import nbformat

from rlkit.course.notebook import (
    BEGIN_HIDDEN,
    END_HIDDEN,
    NOTEBOOKS_DIR,
    SOLUTIONS_DIR,
    dumps_notebook,
    grade_id,
    is_solution,
    iter_course_notebooks,
    read_notebook,
    solution_regions,
    solution_text,
    validate_metadata,
)
from rlkit.course.timing import course_headings, solution_times, text_file_times
from rlkit.timings import load_record

if TYPE_CHECKING:
    from rlkit.course.exercise import Suite

MARKDOWN_STUB = "YOUR ANSWER HERE"


def stub_line(gid: str, indent: str) -> str:
    """The line a student replaces; it names the exercise so the error says where to go."""
    return (f'{indent}raise NotImplementedError("Exercise {gid}: replace this line with your code '
            f'(instructions in the cell above).")')


def strip_hidden(source: str) -> str:
    """Remove ### BEGIN/END HIDDEN TESTS regions (nbgrader compatibility; rlkit keeps hidden tests outside)."""
    out, hidden = [], False
    for line in source.splitlines():
        if BEGIN_HIDDEN in line:
            hidden = True
        elif END_HIDDEN in line:
            hidden = False
        elif not hidden:
            out.append(line)
    return "\n".join(out)


def stub_source(source: str, gid: str) -> str:
    """Replace every solution region of a code cell with the stub (keeping the marker's indentation)."""
    lines = source.splitlines()
    regions = solution_regions(source, gid)
    if not regions:  # nbgrader: a solution cell without markers is replaced whole
        return "# YOUR CODE HERE\n" + stub_line(gid, "")
    out, prev = [], 0
    for begin, end in regions:
        out.extend(lines[prev:begin])
        indent = lines[begin][: len(lines[begin]) - len(lines[begin].lstrip())]
        out.append(f"{indent}# YOUR CODE HERE")
        out.append(stub_line(gid, indent))
        prev = end + 1
    out.extend(lines[prev:])
    return "\n".join(out)


def student_notebook(solution: nbformat.NotebookNode, name: str) -> nbformat.NotebookNode:
    """The student version of one solution notebook (new object; the input is not modified)."""
    validate_metadata(solution, name)
    nb = copy.deepcopy(solution)
    for cell in nb.cells:
        cell.source = strip_hidden(cell.source)
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
            if is_solution(cell):
                cell.source = stub_source(cell.source, grade_id(cell) or name)
        elif is_solution(cell):
            cell.source = MARKDOWN_STUB
        cell.metadata.pop("execution", None)
    nb.metadata.pop("widgets", None)
    return nb


@dataclass
class BuildReport:
    written: list[Path]
    problems: list[str]


def outside_solution_text(solution: nbformat.NotebookNode) -> str:
    """Everything in a solution notebook except the solution regions (what students may legitimately see)."""
    parts = []
    for cell in solution.cells:
        lines = cell.source.splitlines()
        inside = {i for b, e in (solution_regions(cell.source) if is_solution(cell) and cell.cell_type == "code"
                                 else []) for i in range(b, e + 1)}
        parts.extend(line for i, line in enumerate(lines) if i not in inside)
    return "\n".join(parts)


def leaked_solution_lines(solution: nbformat.NotebookNode, student_text: str) -> list[str]:
    """Solution lines that appear in a student text more often than outside the solution regions."""
    outside = outside_solution_text(solution)
    leaked = []
    for cell in solution.cells:
        if cell.cell_type == "code" and is_solution(cell):
            for line in solution_text(cell.source):
                s = json.dumps(line.strip())[1:-1]  # as it appears inside the notebook's JSON
                if len(s) >= 12 and not s.startswith("#") and student_text.count(s) > outside.count(line.strip()):
                    leaked.append(line.strip())
    return leaked


# ---------------------------------------------------------------- what a student reads must teach, not answer

MIN_LINE = 12  # a solution line this long (code only, stripped) may not appear in a hint or a stub message
MIN_SPAN = 25  # nor any stretch of the solution this long (whitespace removed, quotes unified)
TRIVIAL_LINE = re.compile(r"^(return\s+|yield\s+)?[\w.,\s\[\]]*$")  # names only: `return out`, `return a, b`


def code_part(line: str) -> str:
    """A line without its comment (a ``#`` outside a string literal), stripped."""
    quote, escaped = "", False
    for i, ch in enumerate(line):
        if quote:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif ch == "#":
            return line[:i].strip()
    return line.strip()


def squash(text: str) -> str:
    """Text compared for code: no whitespace, one kind of quote (``a = 'x'`` and ``a="x"`` read the same)."""
    return re.sub(r"\s+", "", text).replace("'", '"')


def exercise_code(solution: nbformat.NotebookNode) -> dict[str, list[str]]:
    """Each exercise's (grade_id's) solution code, line by line, comments and blank lines dropped."""
    out: dict[str, list[str]] = {}
    for cell in solution.cells:
        if cell.cell_type == "code" and is_solution(cell):
            lines = [code_part(line) for line in solution_text(cell.source)]
            out.setdefault(grade_id(cell) or "", []).extend(line for line in lines if line)
    return out


def code_given_away(text: str, code: list[str], visible: str = "") -> list[str]:
    """The pieces of solution ``code`` (its lines, see :func:`exercise_code`) that ``text`` spells out: a whole
    line of at least MIN_LINE characters that is not trivial (``return out``), or any stretch of at least
    MIN_SPAN characters of the solution, whitespace ignored. Pieces that ``visible`` (what students see anyway,
    squashed) holds are not given away."""
    found: list[str] = []
    hint = squash(text)
    where = [i for i, ch in enumerate(text) if not ch.isspace()]  # hint[k] is text[where[k]]
    for line in code:
        s = squash(line)
        if len(line) >= MIN_LINE and not TRIVIAL_LINE.match(line) and s in hint and s not in visible:
            found.append(line)
    block = squash("\n".join(code))
    i = 0
    while i + MIN_SPAN <= len(hint):
        n = MIN_SPAN
        if hint[i:i + n] not in block:
            i += 1
            continue
        while i + n < len(hint) and hint[i:i + n + 1] in block:
            n += 1
        span = hint[i:i + n]
        if span not in visible and not any(squash(f) in span or span in squash(f) for f in found):
            found.append(text[where[i]:where[i + n - 1] + 1])  # as the text writes it
        i += n
    return found


NOT_IMPLEMENTED = re.compile(r"NotImplementedError\((?P<msg>.*)\)")


def teaching_problems(solution: nbformat.NotebookNode, student: nbformat.NotebookNode, name: str,
                      suite: Suite | None) -> list[str]:
    """Hints and stub messages that hand out the solution instead of teaching it: each public check's hint
    (``Check.hint``) and each NotImplementedError message in the student's answer cells, against the solution
    code of its exercise. A hint names the idea and the likely mistake, never the line of code."""
    code = exercise_code(solution)
    visible = squash(outside_solution_text(solution))
    texts: list[tuple[str, str, str]] = []  # (where, exercise, text)
    for check in (suite.checks if suite is not None else []):
        if check.hint:
            texts.append((f"the hint of public check {check.exercise}/{check.name}", check.exercise, check.hint))
    for cell in student.cells:
        if cell.cell_type == "code" and is_solution(cell):
            gid = grade_id(cell) or name
            for m in NOT_IMPLEMENTED.finditer(cell.source):
                texts.append((f"the stub message of {gid}", gid, m["msg"]))
    problems = []
    for where, exercise, text in texts:
        pieces = code_given_away(text, code.get(exercise, []), visible)
        if pieces:
            problems.append(f"{name}: {where} spells out the solution ({', '.join(repr(p) for p in pieces)}); "
                            "a hint names the idea and the likely mistake, never the line of code.")
    return problems


def _public_suite_or_none(assignment: str) -> Suite | None:
    from rlkit.course.suites import public_suite

    try:
        return public_suite(assignment)
    except KeyError:  # a notebook without public checks has no hints
        return None


def build(solutions_dir: Path = SOLUTIONS_DIR, out_dir: Path = NOTEBOOKS_DIR, check: bool = False,
          suites: Callable[[str], Suite | None] = _public_suite_or_none, texts: Sequence[Path] = (),
          record: dict[str, Any] | None = None, refresh: bool = False) -> BuildReport:
    """Write (or with check=True, verify) notebooks/ from solutions/. ``suites(assignment)`` gives the public
    checks whose hints must not spell out the solution (None: the notebook has none). The times the solutions'
    markdown and ``texts`` (the README) state are verified against ``record`` (default: data/timings.json;
    rlkit/timings.py); with refresh=True (`rlkit course build`, not check) they are first rendered from it, in
    place, in solutions/ and in ``texts``."""
    problems: list[str] = []
    written: list[Path] = []
    expected: dict[str, str] = {}
    record = load_record() if record is None else record
    headings = course_headings(solutions_dir)
    for text_path in texts:
        text_written, text_problems = text_file_times(Path(text_path), record, headings, check or not refresh)
        problems.extend(text_problems)
        written.extend([Path(text_path)] if text_written else [])
    for path in iter_course_notebooks(solutions_dir):
        before = path.read_bytes()
        solution, time_problems = solution_times(path, read_notebook(path), record, headings, check or not refresh)
        problems.extend(time_problems)
        written.extend([path] if path.read_bytes() != before else [])
        for i, cell in enumerate(solution.cells):
            if cell.cell_type == "code" and (cell.outputs or cell.execution_count is not None):
                problems.append(f"{path.name} cell {i}: solutions are committed without outputs; clear them "
                                "(Jupyter: Edit > Clear Outputs of All Cells) and save.")
        student = student_notebook(solution, path.stem)
        text = dumps_notebook(student)
        for leaked in leaked_solution_lines(solution, text):
            problems.append(f"{path.name}: solution text reaches students: {leaked!r}")
        problems.extend(teaching_problems(solution, student, path.stem, suites(path.stem)))
        expected[path.name] = text
    if not expected:
        problems.append(f"no course notebooks (NN_name.ipynb) in {solutions_dir}")
    if check:
        for name, text in expected.items():
            target = out_dir / name
            if not target.exists():
                problems.append(f"notebooks/{name} is missing; run `rlkit course build`.")
            elif target.read_text(encoding="utf-8") != text:
                problems.append(f"notebooks/{name} is stale (differs from its build from solutions/{name}); "
                                "run `rlkit course build`.")
        for target in sorted(out_dir.glob("*.ipynb")):
            if target.name not in expected:
                problems.append(f"notebooks/{target.name} has no source in solutions/; delete it.")
            elif any(m in target.read_text(encoding="utf-8") for m in ("BEGIN SOLUTION", "END SOLUTION")):
                problems.append(f"notebooks/{target.name} holds solution markers.")
        return BuildReport(written, problems)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, text in expected.items():
        target = out_dir / name
        if not target.exists() or target.read_text(encoding="utf-8") != text:
            target.write_text(text, encoding="utf-8")
            written.append(target)
    for target in out_dir.glob("*.ipynb"):
        if target.name not in expected:
            target.unlink()
    return BuildReport(written, problems)
