"""Load a submission and rebuild it on the assignment's template, so edits outside the answers don't count.

Every locked cell (instructions, setup, self-checks) comes from the template; from the submission we take
only the answer cells (matched by nbgrader grade_id, else by cell id) and cells the student added. What
was deleted, reordered, duplicated or had its metadata edited is recorded as a problem, not a crash.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import nbformat

from rlkit.course.notebook import grade_id, is_solution, nbgrader_meta


class SubmissionError(Exception):
    """The submission cannot be graded at all; ``status`` says why (e.g. malformed_json)."""

    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


@dataclass
class Rebuilt:
    """The notebook to execute: code cells in order, each tagged with the exercise it answers (if any)."""

    cells: list[tuple[str | None, str]]  # (exercise grade_id or None, source)
    problems: dict[str, list[str]] = field(default_factory=dict)  # problem -> details
    missing: set[str] = field(default_factory=set)  # exercises whose answer cell is gone

    def note(self, problem: str, detail: str) -> None:
        self.problems.setdefault(problem, []).append(detail)


def find_notebook(path: Path, assignment: str) -> Path:
    """The notebook file of a submission: the file itself, or the assignment's notebook inside a folder."""
    if path.is_dir():
        exact = path / f"{assignment}.ipynb"
        if exact.is_file():
            return exact
        found = sorted(p for p in path.rglob("*.ipynb") if ".ipynb_checkpoints" not in p.parts)
        if len(found) == 1:
            return found[0]
        if not found:
            raise SubmissionError("no_notebook", f"the folder holds no .ipynb file (expected {assignment}.ipynb).")
        raise SubmissionError("no_notebook", f"the folder holds {len(found)} notebooks and none is named "
                                             f"{assignment}.ipynb.")
    if path.suffix != ".ipynb":
        raise SubmissionError("wrong_file_type", f"{path.name} is not a Jupyter notebook (.ipynb).")
    return path


def load_submission(path: Path) -> nbformat.NotebookNode:
    """Parse a submitted notebook, or raise SubmissionError with a clear status."""
    raw = path.read_bytes()
    if not raw.strip():
        raise SubmissionError("empty_file", f"{path.name} is empty.")
    try:
        data = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise SubmissionError("wrong_file_type", f"{path.name} is not text (a binary file renamed .ipynb?).") from None
    except json.JSONDecodeError as exc:
        raise SubmissionError("malformed_json", f"{path.name} is not valid JSON (line {exc.lineno}: {exc.msg}); "
                                                "the notebook file was damaged.") from None
    if not isinstance(data, dict) or not isinstance(data.get("cells"), list):
        raise SubmissionError("malformed_notebook", f"{path.name} is JSON but not a notebook (no cell list).")
    try:
        nb = nbformat.reads(json.dumps(data), as_version=4)
    except Exception as exc:
        raise SubmissionError("malformed_notebook", f"{path.name} is not a valid notebook: {exc}") from None
    for cell in nb.cells:
        if not isinstance(cell.get("source", ""), str):
            raise SubmissionError("malformed_notebook", f"{path.name}: a cell's source is not text.")
    return nb


def rebuild(template: nbformat.NotebookNode, submission: nbformat.NotebookNode) -> Rebuilt:
    """The code to execute: the template's cells, with the student's answer cells and added cells spliced in."""
    tmpl_by_gid = {grade_id(c): c for c in template.cells if grade_id(c)}
    tmpl_ids = {c.get("id"): c for c in template.cells if c.get("id")}
    answers: dict[str, str] = {}
    added_after: dict[str | None, list[str]] = {}  # template cell id -> added code cells that follow it
    out = Rebuilt(cells=[])
    order: list[str] = []
    anchor: str | None = None
    for cell in submission.cells:
        gid = grade_id(cell)
        tmpl = tmpl_by_gid.get(gid) if gid else None
        if tmpl is None and cell.get("id") in tmpl_ids:
            tmpl = tmpl_ids[cell.get("id")]
        if tmpl is not None:
            tgid = grade_id(tmpl)
            if nbgrader_meta(cell) != nbgrader_meta(tmpl):
                out.note("edited_metadata", f"cell {tgid or tmpl.get('id')}: its nbgrader metadata was changed "
                                            "(the template's was used)")
            if cell.cell_type != tmpl.cell_type:
                out.note("edited_metadata", f"cell {tgid or tmpl.get('id')}: its type was changed")
            if tgid and is_solution(tmpl) and tmpl.cell_type == "code":
                if tgid in answers:
                    out.note("duplicated_cells", f"answer cell {tgid} appears more than once (the first was used)")
                    continue
                answers[tgid] = cell.source
                order.append(tgid)
            anchor = tmpl.get("id")
        elif cell.cell_type == "code" and cell.source.strip():
            added_after.setdefault(anchor, []).append(cell.source)
    expected = [grade_id(c) for c in template.cells if is_solution(c) and c.cell_type == "code"]
    if order != [g for g in expected if g in answers]:
        out.note("reordered_cells", "answer cells were moved (the template's order was used)")
    for cell in template.cells:
        gid = grade_id(cell)
        if cell.cell_type == "code":
            if gid and is_solution(cell):
                if gid in answers:
                    out.cells.append((gid, answers[gid]))
                else:
                    out.missing.add(gid)
                    out.note("deleted_cells", f"answer cell {gid} is missing")
            else:
                out.cells.append((None, cell.source))
        for src in added_after.get(cell.get("id"), []):
            out.cells.append((None, src))
    for src in added_after.get(None, []):  # added before any template cell
        out.cells.insert(0, (None, src))
    return out
