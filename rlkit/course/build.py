"""`rlkit course build`: turn solutions/ (the source of truth) into the student notebooks/.

Each ``### BEGIN SOLUTION`` ... ``### END SOLUTION`` region becomes a stub that raises NotImplementedError
pointing at its exercise; hidden-test regions and outputs are dropped. The output is a pure function of
the solutions, so ``--check`` can rebuild in memory and compare bytes.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass
from pathlib import Path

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


def build(solutions_dir: Path = SOLUTIONS_DIR, out_dir: Path = NOTEBOOKS_DIR, check: bool = False) -> BuildReport:
    """Write (or with check=True, verify) notebooks/ from solutions/."""
    problems: list[str] = []
    written: list[Path] = []
    expected: dict[str, str] = {}
    for path in iter_course_notebooks(solutions_dir):
        solution = read_notebook(path)
        for i, cell in enumerate(solution.cells):
            if cell.cell_type == "code" and (cell.outputs or cell.execution_count is not None):
                problems.append(f"{path.name} cell {i}: solutions are committed without outputs; clear them "
                                "(Jupyter: Edit > Clear Outputs of All Cells) and save.")
        text = dumps_notebook(student_notebook(solution, path.stem))
        for leaked in leaked_solution_lines(solution, text):
            problems.append(f"{path.name}: solution text reaches students: {leaked!r}")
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
