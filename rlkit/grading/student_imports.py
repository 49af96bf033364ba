"""Keep a grading kernel on the student edition of rlkit.

The grader starts each kernel with the student's copy of rlkit (``release_rlkit``) first on ``PYTHONPATH``.
That alone is not enough where the grader's rlkit is an editable install: its import hook still finds
modules the copy leaves out (``rlkit.answer_key``, ``rlkit.grading.hidden``), so a submission would silently run
the reference solutions. :func:`install` (run by the kernel's IPython startup file) makes every ``rlkit``
module come from the copy, and a missing one fail as it does on a student's machine.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

__all__ = ["StudentEditionFinder", "install", "startup_source"]


class StudentEditionFinder(importlib.abc.MetaPathFinder):
    """Finds ``rlkit`` and its submodules under ``root`` only; any other rlkit module does not exist."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    def find_spec(self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None):
        if fullname != "rlkit" and not fullname.startswith("rlkit."):
            return None
        search = [str(self.root)] if fullname == "rlkit" else path
        spec = importlib.machinery.PathFinder.find_spec(fullname, search)
        if spec is None or not str(spec.origin or "").startswith(str(self.root)):
            raise ModuleNotFoundError(f"No module named {fullname!r}: the student edition of rlkit does not have "
                                      "it (the grader runs your notebook as a student's machine would)",
                                      name=fullname)
        return spec


def install(root: Path) -> StudentEditionFinder:
    """Put the finder first on ``sys.meta_path`` (idempotent) and return it."""
    for finder in sys.meta_path:
        if isinstance(finder, StudentEditionFinder):
            return finder
    finder = StudentEditionFinder(root)
    sys.meta_path.insert(0, finder)
    return finder


def startup_source(root: Path) -> str:
    """The IPython startup file that installs the finder for the student copy at ``root``."""
    return ("import sys\n"
            f"sys.path.insert(0, {str(root)!r})\n"
            "from rlkit.grading.student_imports import install\n"
            f"install({str(root)!r})\n")
