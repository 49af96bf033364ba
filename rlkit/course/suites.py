"""Where each assignment's checks live: public ones ship to students, hidden ones stay with instructors."""

from __future__ import annotations

import importlib

from rlkit.course.exercise import Suite


def module_name(assignment: str) -> str:
    """``01_spinning_up_concepts`` -> ``nb01_spinning_up_concepts`` (module names cannot start with a digit)."""
    return "nb" + assignment


def public_suite(assignment: str) -> Suite:
    """The checks a student's notebook runs on itself (rlkit/course/public/)."""
    return _load(f"rlkit.course.public.{module_name(assignment)}", assignment, "public")


def hidden_suite(assignment: str) -> Suite:
    """The grader's checks (rlkit/grading/hidden/, left out of the student release)."""
    return _load(f"rlkit.grading.hidden.{module_name(assignment)}", assignment, "hidden")


def _load(module: str, assignment: str, kind: str) -> Suite:
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and module.startswith(exc.name):
            raise KeyError(f"no {kind} checks for assignment {assignment!r} (looked for {module}); "
                           "check the assignment name, e.g. 01_spinning_up_concepts.") from None
        raise
    return mod.SUITE
