"""The one-line self-check in student notebooks: ``check("ex1_returns")`` prints pass or fail with a hint.

It runs the exercise's *public* checks in the student's own kernel. They are advisory: the grader runs hidden
checks in its own process, and skips these while it grades. Failures print one line and a hint, never a wall
of traceback. With RLKIT_STRICT_CHECKS=1 (CI over the solutions) a failing check raises instead, so a broken
solution fails the build.

A self-check never passes on the reference answers: where a name the exercise's probes use holds a function
of the instructor-only answer key (``rlkit.answer_key``, which an instructor's install has), the check fails
without running, whatever the function would return.
"""

from __future__ import annotations

import ast
import os
import sys
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from rlkit.budget import budget
from rlkit.course.exercise import SHOW_ON_PASS, Outcome, ProbeResult
from rlkit.course.harness import evaluate_probe
from rlkit.course.serialize import decode
from rlkit.course.suites import public_suite
from rlkit.resolve import from_answer_key

REFERENCE_REFUSED = "this is the reference implementation from rlkit.answer_key, not yours"


class SelfCheckError(AssertionError):
    """Raised by a failing self-check when RLKIT_STRICT_CHECKS=1."""


def probe_names(codes: Iterable[str]) -> list[str]:
    """The names the probe expressions ``codes`` read (in order, once each; a probe that does not parse reads
    none)."""
    names: list[str] = []
    for code in codes:
        try:
            tree = ast.parse(code, mode="eval")
        except SyntaxError:
            continue
        names += [node.id for node in ast.walk(tree) if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load)]
    return list(dict.fromkeys(names))


def answer_key_functions(names: Iterable[str], namespace: dict[str, Any]) -> list[tuple[str, Any]]:
    """``(label, function)`` for those of ``names`` in ``namespace`` that hold a function of the answer key:
    the function itself (label ``name``), or one among the values of a dict, list or tuple such as
    ``REWARD_FNS`` (label ``name['key']``)."""
    found: list[tuple[str, Any]] = []
    for name in names:
        if name == "inputs" or name not in namespace:
            continue
        value = namespace[name]
        if callable(value) and from_answer_key(value):
            found.append((name, value))
        elif isinstance(value, dict):
            found += [(f"{name}[{k!r}]", v) for k, v in value.items() if callable(v) and from_answer_key(v)]
        elif isinstance(value, list | tuple):
            found += [(f"{name}[{i}]", v) for i, v in enumerate(value) if callable(v) and from_answer_key(v)]
    return found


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
        borrowed = answer_key_functions(probe_names(p.code for p in probes), namespace)
        if borrowed:  # refused before it runs: a check must never pass on the reference answers
            label, fn = borrowed[0]
            where = f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', getattr(fn, '__name__', '?'))}"
            results.append((check.name, Outcome.failed(
                f"{label} is {where}: {REFERENCE_REFUSED}. Write your own in the notebook (and do not import it "
                "from rlkit.answer_key).")))
            continue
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
            for name, outcome in results:  # what a pass must say (form only, a score), one line each
                if outcome.details.get(SHOW_ON_PASS) and outcome.message:
                    print(f"      {name}: {outcome.message}")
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
