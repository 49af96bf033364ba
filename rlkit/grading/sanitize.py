"""Load a submission and rebuild it on the assignment's template, so edits outside the answers don't count.

Every locked cell (instructions, setup, self-checks) comes from the template; from the submission we take
only the answer cells (matched by nbgrader grade_id, else by cell id) and cells the student added. What
was deleted, reordered, duplicated, had its metadata edited, or is a locked cell whose code was edited (the
template's ran instead) is recorded as a problem, not a crash. Cells are named as the student finds them: an
answer cell by its exercise id, any other by its position among the notebook's code cells, the exercise it
follows and its first line.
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
    where: list[str] = field(default_factory=list)  # how the student finds cells[i] in their notebook

    def note(self, problem: str, detail: str) -> None:
        self.problems.setdefault(problem, []).append(detail)

    def describe(self, i: int) -> str:
        """Cell ``i`` of ``cells`` named as the student sees it (see :func:`cell_place`)."""
        if i < len(self.where):
            return self.where[i]
        gid = self.cells[i][0]
        return f"answer cell {gid}" if gid else f"code cell {i + 1}"


def first_line(source: str, limit: int = 60) -> str:
    """The first non-blank line of a cell, shortened to ``limit`` characters."""
    line = next((ln.strip() for ln in source.splitlines() if ln.strip()), "")
    return line if len(line) <= limit else line[: limit - 3] + "..."


def cell_place(position: int | None, after: str | None, source: str, kind: str = "code", added: bool = False) -> str:
    """A cell that is not an answer cell, as a student finds it: ``code cell 14 (after exercise ex3_weights,
    starting 'scripted_mine = ...')``. ``position`` counts the cells of that ``kind`` in the student's own
    notebook from 1 (None: the cell is not in it, the template's was used); ``after`` is the exercise (answer
    cell grade_id) it follows, None before the first."""
    name = "text" if kind == "markdown" else kind
    if position is None:
        place = f"a {name} cell missing from your notebook (the template's was used)"
    else:
        place = f"{name} cell {position}" + (", one you added" if added else "")
    context = [f"after exercise {after}" if after else "before the first exercise"]
    if first_line(source):
        context.append(f"starting {first_line(source)!r}")
    return f"{place} ({', '.join(context)})"


def _same_code(a: str, b: str) -> bool:
    """Equal sources up to trailing blanks on a line and blank lines at either end."""
    def norm(text: str) -> list[str]:
        return [ln.rstrip() for ln in text.strip("\n").splitlines()]

    return norm(a) == norm(b)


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
    added_after: dict[str | None, list[tuple[str, int]]] = {}  # template cell id -> added code cells after it
    out = Rebuilt(cells=[])
    order: list[str] = []
    anchor: str | None = None
    after: dict[int, str | None] = {}  # template cell (id()) -> the exercise it follows
    last: str | None = None
    for cell in template.cells:
        after[id(cell)] = last
        if is_solution(cell) and cell.cell_type == "code" and grade_id(cell):
            last = grade_id(cell)
    position: dict[int, int] = {}  # template cell (id()) -> its position among the submission's code cells
    counts: dict[str, int] = {}  # cell type -> cells of that type so far in the submission
    edited: set[int] = set()
    for cell in submission.cells:
        counts[cell.cell_type] = counts.get(cell.cell_type, 0) + 1
        gid = grade_id(cell)
        tmpl = tmpl_by_gid.get(gid) if gid else None
        if tmpl is None and cell.get("id") in tmpl_ids:
            tmpl = tmpl_ids[cell.get("id")]
        if tmpl is not None:
            tgid = grade_id(tmpl)
            answer = bool(tgid and is_solution(tmpl) and tmpl.cell_type == "code")
            name = (f"answer cell {tgid}" if answer
                    else cell_place(counts[cell.cell_type], after[id(tmpl)], cell.source, cell.cell_type))
            if nbgrader_meta(cell) != nbgrader_meta(tmpl):
                out.note("edited_metadata", f"{name}: its nbgrader metadata was changed (the template's was used)")
            if cell.cell_type != tmpl.cell_type:
                out.note("edited_metadata", f"{name}: its type was changed")
            if tmpl.cell_type == "code" and cell.cell_type == "code" and not answer:
                position.setdefault(id(tmpl), counts["code"])
                if id(tmpl) not in edited and not _same_code(cell.source, tmpl.source):
                    edited.add(id(tmpl))
                    out.note("edited_cells", f"{name}: not an answer cell, so your edits to it were not run; the "
                                             f"template's version (starting {first_line(tmpl.source)!r}) ran")
            if answer:
                if tgid in answers:
                    out.note("duplicated_cells", f"answer cell {tgid} appears more than once (the first was used)")
                    continue
                answers[tgid] = cell.source
                order.append(tgid)
            anchor = tmpl.get("id")
        elif cell.cell_type == "code" and cell.source.strip():
            added_after.setdefault(anchor, []).append((cell.source, counts["code"]))
    expected = [grade_id(c) for c in template.cells if is_solution(c) and c.cell_type == "code"]
    if order != [g for g in expected if g in answers]:
        out.note("reordered_cells", "answer cells were moved (the template's order was used)")
    last = None
    for cell in template.cells:
        gid = grade_id(cell)
        if cell.cell_type == "code":
            if gid and is_solution(cell):
                last = gid
                if gid in answers:
                    out.cells.append((gid, answers[gid]))
                    out.where.append(f"answer cell {gid}")
                else:
                    out.missing.add(gid)
                    out.note("deleted_cells", f"answer cell {gid} is missing")
            else:
                out.cells.append((None, cell.source))
                out.where.append(cell_place(position.get(id(cell)), last, cell.source))
        for src, pos in added_after.get(cell.get("id"), []):
            out.cells.append((None, src))
            out.where.append(cell_place(pos, last, src, added=True))
    for src, pos in reversed(added_after.get(None, [])):  # added before any template cell
        out.cells.insert(0, (None, src))
        out.where.insert(0, cell_place(pos, None, src, added=True))
    return out
