"""Shared pieces of the notebook grading tests: mutants of a solution, one grading run, result summaries."""

from __future__ import annotations

import copy
import shutil
from pathlib import Path
from typing import Any

from rlkit.course.notebook import dumps_notebook, grade_id, read_notebook
from rlkit.grading.runner import GradeOptions, grade_all

ROOT = Path(__file__).resolve().parents[1]


def mutant(assignment: str, mutants: dict[str, tuple[str, str, str]], name: str) -> Any:
    """The solution notebook with one bug: ``mutants[name] = (answer cell, text, replacement)``."""
    gid, old, new = mutants[name]
    nb = copy.deepcopy(read_notebook(ROOT / "solutions" / f"{assignment}.ipynb"))
    cell = next(c for c in nb.cells if grade_id(c) == gid)
    assert old in cell.source, f"{name}: the solution no longer contains {old!r}"
    cell.source = cell.source.replace(old, new, 1)
    return nb


def grade(tmp_path_factory: Any, assignment: str, submissions: dict[str, Any], budget: str,
          options: dict[str, Any]) -> dict[str, Any]:
    """Grade ``submissions`` (name -> notebook path or notebook) with the real grader; records by student."""
    subs = tmp_path_factory.mktemp(f"subs-{budget}")
    for name, nb_or_path in submissions.items():
        if isinstance(nb_or_path, Path):
            shutil.copy(nb_or_path, subs / f"{name}.ipynb")
        else:
            (subs / f"{name}.ipynb").write_text(dumps_notebook(nb_or_path), encoding="utf-8")
    out = tmp_path_factory.mktemp(f"out-{budget}")
    lines: list[str] = []
    records = grade_all(assignment, subs, out, GradeOptions(budget=budget, **options), log=lines.append)
    return {"out": out, "records": {r["student"]: r for r in records}, "log": lines}


def statuses(rec: dict[str, Any]) -> dict[str, str]:
    """Check name -> status of one results record."""
    return {t["name"]: t["status"] for t in rec["tests"]}


def why(rec: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(name, status, message) per check: what an assertion prints when a score is off."""
    return [(t["name"], t["status"], t["message"][:200]) for t in rec["tests"]]
