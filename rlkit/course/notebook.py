"""Reading and writing course notebooks: nbgrader v3 cell metadata and the solution markers.

A solution cell carries ``metadata.nbgrader = {schema_version: 3, solution: true, grade: false, locked: false,
grade_id: "ex1_returns"}``; inside it, ``### BEGIN SOLUTION`` / ``### END SOLUTION`` delimit what the
student writes. A self-check cell is an nbgrader test cell (``grade: true, locked: true, points``).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import nbformat

BEGIN_SOLUTION = "### BEGIN SOLUTION"
END_SOLUTION = "### END SOLUTION"
BEGIN_HIDDEN = "### BEGIN HIDDEN TESTS"
END_HIDDEN = "### END HIDDEN TESTS"
SCHEMA_VERSION = 3
GRADE_ID = re.compile(r"^[a-zA-Z0-9_\-]+$")

REPO_ROOT = Path(__file__).resolve().parents[2]
SOLUTIONS_DIR = REPO_ROOT / "solutions"
NOTEBOOKS_DIR = REPO_ROOT / "notebooks"


class NotebookError(ValueError):
    """A course notebook breaks the metadata or marker rules; the message names the cell and the fix."""


def read_notebook(path: str | Path) -> nbformat.NotebookNode:
    """Read a notebook as nbformat v4."""
    return nbformat.read(str(path), as_version=4)


def dumps_notebook(nb: nbformat.NotebookNode) -> str:
    """Serialize deterministically (sorted keys, one-space indent, trailing newline): same input, same bytes."""
    text = nbformat.writes(nb, version=4)
    return text if text.endswith("\n") else text + "\n"


def write_notebook(nb: nbformat.NotebookNode, path: str | Path) -> None:
    """Write a notebook deterministically."""
    Path(path).write_text(dumps_notebook(nb), encoding="utf-8")


def nbgrader_meta(cell: Any) -> dict[str, Any]:
    """The cell's nbgrader metadata ({} when it has none)."""
    meta = cell.get("metadata", {}).get("nbgrader", {})
    return meta if isinstance(meta, dict) else {}


def is_solution(cell: Any) -> bool:
    return bool(nbgrader_meta(cell).get("solution"))


def is_grade(cell: Any) -> bool:
    return bool(nbgrader_meta(cell).get("grade"))


def grade_id(cell: Any) -> str | None:
    gid = nbgrader_meta(cell).get("grade_id")
    return gid if isinstance(gid, str) else None


def solution_cell_meta(gid: str) -> dict[str, Any]:
    """nbgrader v3 metadata of an autograded answer cell."""
    return {"schema_version": SCHEMA_VERSION, "grade": False, "locked": False, "solution": True, "grade_id": gid}


def check_cell_meta(gid: str, points: float) -> dict[str, Any]:
    """nbgrader v3 metadata of an autograder test cell (our one-line self-check)."""
    return {"schema_version": SCHEMA_VERSION, "grade": True, "locked": True, "solution": False,
            "grade_id": gid, "points": points}


def locked_cell_meta(gid: str) -> dict[str, Any]:
    return {"schema_version": SCHEMA_VERSION, "grade": False, "locked": True, "solution": False, "grade_id": gid}


def validate_metadata(nb: nbformat.NotebookNode, name: str) -> None:
    """Enforce nbgrader's v3 rules plus ours: unique grade_ids, markers only in solution cells, no nesting."""
    seen: set[str] = set()
    for i, cell in enumerate(nb.cells):
        meta = nbgrader_meta(cell)
        where = f"{name} cell {i} ({cell.get('id', '?')})"
        has_marker = BEGIN_SOLUTION in cell.source or END_SOLUTION in cell.source
        if has_marker and not meta.get("solution"):
            raise NotebookError(f"{where}: has solution markers but is not a solution cell; set "
                                "metadata.nbgrader.solution = true (or remove the markers).")
        if not meta:
            continue
        if meta.get("schema_version") != SCHEMA_VERSION:
            raise NotebookError(f"{where}: nbgrader schema_version must be {SCHEMA_VERSION}.")
        for key in ("grade", "locked", "solution"):
            if not isinstance(meta.get(key), bool):
                raise NotebookError(f"{where}: nbgrader.{key} must be true or false.")
        gid = meta.get("grade_id")
        if (meta["grade"] or meta["solution"] or meta["locked"]) and not (isinstance(gid, str) and GRADE_ID.match(gid)):
            raise NotebookError(f"{where}: needs a grade_id matching {GRADE_ID.pattern}.")
        if isinstance(gid, str):
            if gid in seen:
                raise NotebookError(f"{where}: duplicate grade_id {gid!r}; grade_ids must be unique.")
            seen.add(gid)
        if meta["grade"] and not isinstance(meta.get("points"), int | float):
            raise NotebookError(f"{where}: a grade cell needs numeric points.")
        if meta["grade"] and cell.cell_type == "markdown" and not meta["solution"]:
            raise NotebookError(f"{where}: a graded markdown cell must also be a solution cell (nbgrader v3).")
        if meta["solution"] and cell.cell_type == "code":
            solution_regions(cell.source, where)  # raises on bad markers


def solution_regions(source: str, where: str = "cell") -> list[tuple[int, int]]:
    """Line index pairs (begin, end) of the ### BEGIN/END SOLUTION regions; raises on nesting or a missing end."""
    regions, start = [], None
    for i, line in enumerate(source.splitlines()):
        if BEGIN_SOLUTION in line:
            if start is not None:
                raise NotebookError(f"{where}: nested {BEGIN_SOLUTION} at line {i + 1}.")
            start = i
        elif END_SOLUTION in line:
            if start is None:
                raise NotebookError(f"{where}: {END_SOLUTION} without {BEGIN_SOLUTION} at line {i + 1}.")
            regions.append((start, i))
            start = None
    if start is not None:
        raise NotebookError(f"{where}: {BEGIN_SOLUTION} at line {start + 1} is never closed.")
    return regions


def solution_text(source: str) -> list[str]:
    """The lines inside solution regions (what must never reach students)."""
    lines = source.splitlines()
    return [line for b, e in solution_regions(source) for line in lines[b + 1 : e]]


def iter_course_notebooks(directory: Path = SOLUTIONS_DIR) -> Iterator[Path]:
    """The course notebooks NN_name.ipynb in order."""
    yield from sorted(p for p in directory.glob("[0-9][0-9]_*.ipynb"))
