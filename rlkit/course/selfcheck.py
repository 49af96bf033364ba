"""The one-line self-check in student notebooks: ``check("ex1_returns")`` prints pass or fail with a hint.

It runs the exercise's *public* checks in the student's own kernel. They are advisory: the grader runs hidden
checks in its own process, and skips these while it grades. Failures print one line and a hint, never a wall
of traceback. With RLKIT_STRICT_CHECKS=1 (CI over the solutions) a failing check raises instead, so a broken
solution fails the build.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from rlkit.budget import budget
from rlkit.course.exercise import Outcome, ProbeResult
from rlkit.course.harness import evaluate_probe
from rlkit.course.serialize import decode
from rlkit.course.suites import public_suite


class SelfCheckError(AssertionError):
    """Raised by a failing self-check when RLKIT_STRICT_CHECKS=1."""


def run_public(assignment: str, exercise: str, namespace: dict[str, Any]) -> list[tuple[str, Outcome]]:
    """Run the public checks of one exercise against ``namespace``; returns (check name, outcome) pairs."""
    suite = public_suite(assignment)
    checks = suite.for_exercise(exercise)
    if not checks:
        known = ", ".join(suite.exercises())
        raise KeyError(f"{assignment} has no exercise {exercise!r}; exercises: {known}")
    b = budget(assignment)
    results = []
    for check in checks:
        probes, verify = check.make(np.random.default_rng(0), b)
        records = []
        for probe in probes:
            rec = evaluate_probe(probe.code, decode(probe.inputs) if probe.inputs else {}, namespace)
            records.append(ProbeResult(**{**rec, "value": decode(rec.get("value"))}))
        errors = [r for r in records if not r.ok]
        if errors:
            e = errors[0]
            if e.error_type == "NotImplementedError":
                outcome = Outcome.failed("not started yet: " + e.error)
            else:
                outcome = Outcome.failed(f"your code raised {e.error_line}")
        else:
            try:
                outcome = verify(records)
            except Exception as exc:  # a verify that chokes on a malformed answer
                outcome = Outcome.failed(f"could not check the result: {type(exc).__name__}: {exc}")
        results.append((check.name, outcome))
    return results


def checker(assignment: str) -> Callable[[str], bool]:
    """Build the notebook's ``check(exercise)`` function for one assignment."""

    def check(exercise: str) -> bool:
        if os.environ.get("NBGRADER_EXECUTION") == "autograde":
            print(f"(self-check of {exercise} skipped while grading: the grader runs its own checks)")
            return True
        namespace = sys._getframe(1).f_globals
        results = run_public(assignment, exercise, namespace)
        failed = [(n, o) for n, o in results if o.score < 1.0]
        hints = {c.name: c.hint for c in public_suite(assignment).for_exercise(exercise)}
        if not failed:
            print(f"PASS  {exercise}: {len(results)}/{len(results)} public checks pass.")
            return True
        name, outcome = failed[0]
        print(f"FAIL  {exercise}: {len(results) - len(failed)}/{len(results)} public checks pass.")
        print(f"      {name}: {outcome.message}")
        if hints.get(name):
            print(f"      hint: {hints[name]}")
        if os.environ.get("RLKIT_STRICT_CHECKS") == "1":
            raise SelfCheckError(f"{exercise}: {name}: {outcome.message}")
        return False

    return check
