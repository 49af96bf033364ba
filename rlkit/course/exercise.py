"""How an exercise is checked: a probe runs student code, a verdict is computed elsewhere.

A ``Check`` builds, from a random generator and the budget, one or more ``Probe``s (a Python expression
evaluated in the student's namespace, with ``inputs`` bound) and a ``verify`` function that turns what the
probes returned into an ``Outcome``. Public checks (shipped to students, run by the in-notebook self-check)
and hidden checks (the grader's, never released) are written the same way.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.serialize import is_opaque


@dataclass
class Probe:
    """An expression the grader evaluates in the student's namespace; ``inputs`` is bound to ``inputs``."""

    code: str
    inputs: dict[str, Any] = field(default_factory=dict)
    label: str = ""


@dataclass
class ProbeResult:
    """What came back from one probe: the decoded value, or the error the student code raised."""

    ok: bool
    value: Any = None
    error_type: str = ""
    error: str = ""
    where: str = ""
    seconds: float = 0.0
    status: str = "ok"  # ok | exception | not_implemented | timeout | crashed | memory | huge_output

    @property
    def error_line(self) -> str:
        where = f" ({self.where})" if self.where else ""
        return f"{self.error_type}: {self.error}{where}"


@dataclass
class Outcome:
    """A verdict: ``score`` is the fraction of the check's points earned (0..1)."""

    score: float
    message: str = ""
    details: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def passed(cls, message: str = "passed", **details: Any) -> Outcome:
        return cls(1.0, message, details)

    @classmethod
    def failed(cls, message: str, **details: Any) -> Outcome:
        return cls(0.0, message, details)


Verify = Callable[[list[ProbeResult]], Outcome]
Make = Callable[[np.random.Generator, Budget], tuple[list[Probe], Verify]]


@dataclass
class Check:
    """One graded test of one exercise (``exercise`` is the solution cell's nbgrader grade_id)."""

    exercise: str
    name: str
    points: float
    make: Make
    hint: str = ""
    kind: str = "unit"  # unit | training
    timeout_s: float | None = None


@dataclass
class Suite:
    """All checks of one assignment (notebook)."""

    assignment: str
    checks: list[Check]

    def exercises(self) -> list[str]:
        return list(dict.fromkeys(c.exercise for c in self.checks))

    def points(self, exercise: str | None = None) -> float:
        return float(sum(c.points for c in self.checks if exercise is None or c.exercise == exercise))

    def for_exercise(self, exercise: str) -> list[Check]:
        return [c for c in self.checks if c.exercise == exercise]


def describe(x: Any, limit: int = 160) -> str:
    """A short printable form of an input or output for feedback messages."""
    if isinstance(x, np.ndarray):
        x = np.round(x, 4).tolist() if x.dtype.kind == "f" else x.tolist()
    text = repr(x)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def as_array(value: Any) -> np.ndarray | None:
    """The student's output as a float array, or None when it is not numeric."""
    if is_opaque(value):
        return None
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    return arr


def compare_calls(
    function: str,
    cases: Callable[[np.random.Generator, Budget], Sequence[dict[str, Any]]],
    reference: Callable[..., Any],
    rtol: float = 1e-5,
    atol: float = 1e-6,
    show: Callable[[dict[str, Any]], str] | None = None,
) -> Make:
    """The common check: call ``function(**case)`` for each case and compare to ``reference(**case)``."""

    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Verify]:
        case_list = list(cases(rng, budget))
        probe = Probe(f"[{function}(**case) for case in inputs['cases']]", {"cases": case_list})

        def verify(results: list[ProbeResult]) -> Outcome:
            values = results[0].value
            if not isinstance(values, list) or len(values) != len(case_list):
                return Outcome.failed(f"{function} did not return one value per call.")
            for i, (case, got) in enumerate(zip(case_list, values)):
                want = np.asarray(reference(**case), dtype=float)
                arr = as_array(got)
                label = show(case) if show else ", ".join(f"{k}={describe(v, 60)}" for k, v in case.items())
                if arr is None:
                    return Outcome.failed(f"case {i + 1}/{len(case_list)} ({label}): expected numbers, got "
                                          f"{describe(got)}.")
                if arr.shape != want.shape:
                    return Outcome.failed(f"case {i + 1}/{len(case_list)} ({label}): expected shape "
                                          f"{want.shape}, got shape {arr.shape}.")
                if not np.allclose(arr, want, rtol=rtol, atol=atol, equal_nan=False):
                    return Outcome.failed(f"case {i + 1}/{len(case_list)} ({label}): expected {describe(want)}, "
                                          f"got {describe(arr)}.")
            return Outcome.passed(f"{len(case_list)} cases match")

        return [probe], verify

    return make


def answers_check(variable: str, key: str, correct: Any, explain: str = "") -> Make:
    """A multiple-choice / short-answer question: ``variable[key]`` must equal ``correct`` (case-insensitive)."""

    def norm(x: Any) -> Any:
        return x.strip().lower() if isinstance(x, str) else x

    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Verify]:
        probe = Probe(f"{variable}.get({key!r})")

        def verify(results: list[ProbeResult]) -> Outcome:
            got = results[0].value
            if got is None or got is Ellipsis:
                return Outcome.failed(f"{variable}[{key!r}] is not answered yet.")
            if norm(got) == norm(correct):
                return Outcome.passed("correct")
            return Outcome.failed(f"{variable}[{key!r}] = {describe(got)} is not right. {explain}".strip())

        return [probe], verify

    return make
