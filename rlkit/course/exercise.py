"""How an exercise is checked: a probe runs student code, a verdict is computed elsewhere.

A ``Check`` builds, from a random generator and the budget, one or more ``Probe``s (a Python expression
evaluated in the student's namespace, with ``inputs`` bound) and a ``verify`` function that turns what the
probes returned into an ``Outcome``. Public checks (shipped to students, run by the in-notebook self-check)
and hidden checks (the grader's, never released) are written the same way.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.serialize import is_opaque


@dataclass(frozen=True)
class Harness:
    """Where a training probe runs when the grader, not the notebook, must do the training: a fresh kernel that
    holds only the student's ``pieces`` (names defined by the answer cells, see :mod:`rlkit.course.pieces`),
    then the grader's ``setup`` code (its recipe: which trainer, which config); ``workers`` probes of one
    check may train at once, each in its own kernel (1 for envs that use both cores themselves)."""

    pieces: tuple[str, ...]
    setup: str = ""
    workers: int = 1


@dataclass
class Probe:
    """An expression the grader evaluates in the student's namespace; ``inputs`` is bound to ``inputs``.
    With a ``harness`` the namespace is the harness kernel's (the student's pieces only)."""

    code: str
    inputs: dict[str, Any] = field(default_factory=dict)
    label: str = ""
    harness: Harness | None = None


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


# An Outcome detail: the notebook's self-check prints the message of this pass, not only "PASS" (a pass that
# says something a student must not miss: only the form was checked, or the number a run reached).
SHOW_ON_PASS = "show_on_pass"
# The pass message of a self-check that checks only the form of multiple-choice answers.
FORM_ONLY = "answers well formed; correctness is graded"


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


def all_of(*makes: Make) -> Make:
    """One check that passes when every one of ``makes`` passes (their probes run one after the other); the
    first failing part's outcome is the check's. For reusing another notebook's checks as one exercise."""

    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Verify]:
        parts = [m(rng, budget) for m in makes]

        def verify(results: list[ProbeResult]) -> Outcome:
            start, messages = 0, []
            for probes, part_verify in parts:
                outcome = part_verify(results[start:start + len(probes)])
                start += len(probes)
                if outcome.score < 1.0:
                    return outcome
                messages.append(outcome.message)
            return Outcome.passed("; ".join(messages))

        return [p for probes, _ in parts for p in probes], verify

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


def seeds_training_check(
    probe_code: str,
    inputs: Callable[[Budget, int], dict[str, Any]],
    to_policy: Callable[[Any], tuple[Callable[[np.ndarray], Any], dict[str, list[float]] | None]],
    env_id: str,
    threshold: float,
    reference: str | Mapping[str, str] | None,
    seeds: Callable[[Budget], Sequence[int]],
    n_eval: int = 10,
    condition: str = "",
    evaluator: Callable[[Callable[[np.ndarray], Any], list[int]], float] | None = None,
    score_label: str = "mean eval return",
    harness: Harness | None = None,
    **details: Any,
) -> Make:
    """A training check: train on several seeds in the student's kernel, evaluate each policy here.

    One probe per seed runs ``probe_code`` with ``inputs(budget, seed)``; ``to_policy(value)`` turns what it
    returned into ``(policy, curve)`` (``curve`` a dict with ``x`` and ``y``, or None) and raises
    ValueError/TypeError/KeyError with the reason when it cannot. Each policy is evaluated on ``n_eval``
    episodes with seeds from the grader's generator, so the verdict never depends on the student's numbers;
    full marks when two thirds of the seeds (rounded up) reach ``threshold``, partial credit below.
    ``evaluator(policy, eval_seeds) -> score`` replaces the mean return on ``env_id`` (e.g. a Go2 walking
    speed); ``score_label`` names the score in the feedback. With a ``harness`` the probes train in the
    grader's kernel from the student's pieces alone (``probe_code`` is then the grader's recipe), never in the
    notebook's. Two seeds that return the same policy bit for bit get no credit: it did not come from
    training on those seeds.
    """
    from rlkit.evaluation import evaluate

    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Verify]:
        # as many training seeds as the budget says, drawn by the grader (the student cannot tune for them)
        seed_list = [int(s) for s in rng.integers(1, 10**6, size=len(list(seeds(budget))))]
        probes = [Probe(probe_code, inputs(budget, s), label=f"seed {s}", harness=harness) for s in seed_list]
        eval_seeds = [int(s) for s in rng.integers(10**6, 10**7, size=n_eval)]
        required = max(1, -(-2 * len(seed_list) // 3))  # ceil(2n / 3)

        def verify(results: list[ProbeResult]) -> Outcome:
            per_seed: dict[str, float] = {}
            curves: dict[str, dict[str, list[float]]] = {}
            notes = []
            errors = {res.error_line for res in results if not res.ok}
            if len(errors) == 1 and all(not res.ok for res in results):  # one cause (a stub, a rule): say it once
                res = results[0]
                not_started = res.error_type == "NotImplementedError"
                message = ("not answered yet (the stub still raises NotImplementedError)" if not_started
                           else f"training failed on every seed: {res.error_line}")
                nan_seeds = {str(s): float("nan") for s in seed_list}
                return Outcome(0.0, message, {"per_seed_returns": nan_seeds, "curves": {}, "reference": reference,
                                              "threshold": threshold})
            fingerprints: dict[int, int] = {}
            for seed, res in zip(seed_list, results):
                per_seed[str(seed)] = float("nan")
                if not res.ok:
                    notes.append(f"seed {seed}: {res.error_line}")
                    continue
                twin = fingerprints.get(policy_fingerprint(res.value))
                if twin is not None:
                    notes.append(f"seed {seed} returned the very policy of seed {twin}, bit for bit: a policy that "
                                 "does not depend on the seed did not come from training on it (no credit)")
                    per_seed[str(twin)] = float("nan")
                    continue
                fingerprints[policy_fingerprint(res.value)] = seed
                try:
                    policy, curve = to_policy(res.value)
                    if evaluator is not None:
                        score = float(evaluator(policy, eval_seeds))
                    else:
                        score = float(evaluate(policy, env_id, n_episodes=len(eval_seeds), seeds=eval_seeds).mean)
                except (ValueError, TypeError, KeyError, IndexError, RuntimeError) as exc:
                    notes.append(f"seed {seed}: the policy could not be evaluated ({exc})")
                    continue
                per_seed[str(seed)] = score
                if curve is not None:
                    curves[str(seed)] = curve
            passing = sum(1 for r in per_seed.values() if r >= threshold)
            over = "" if evaluator is not None else f" over {len(eval_seeds)} grader episodes"
            msg = (f"{passing}/{len(seed_list)} seeds reach {score_label} >= {threshold:g}{over}{condition} "
                   f"(need {required}): "
                   + ", ".join(f"seed {s}: {r:.1f}" for s, r in per_seed.items()))
            if notes:
                msg += ". " + "; ".join(notes)
            return Outcome(min(1.0, passing / required), msg,
                           {"per_seed_returns": per_seed, "curves": curves, "reference": reference,
                            "threshold": threshold, "x_label": "env steps", "y_label": "eval return", **details})

        return probes, verify

    return make


def policy_fingerprint(value: Any) -> int:
    """A hash of the policy's parameters in what a training probe returned (an export's ``state_dict``, else
    the first element of a pair, else the value), to spot seeds that returned the same policy."""
    import hashlib

    from rlkit.course.serialize import encode

    if isinstance(value, dict) and "state_dict" in value:
        value = value["state_dict"]
    elif isinstance(value, list | tuple) and value:
        value = value[0]
    text = repr(encode(value)).encode()
    return int(hashlib.sha256(text).hexdigest()[:15], 16)


def exported_policy(value: Any, producer: str = "the training function") -> tuple[Any, dict[str, list[float]] | None]:
    """``(policy, curve)`` from an :func:`rlkit.export.export_policy` dict that crossed from a kernel."""
    from rlkit.export import policy_from_export

    if not isinstance(value, dict) or is_opaque(value):
        raise TypeError(f"{producer} must return the trainer's result .export() (a dict), got {describe(value, 60)}")
    policy = policy_from_export(value)
    history = value.get("history") if isinstance(value.get("history"), dict) else {}
    x, y = as_array(history.get("env_steps", [])), as_array(history.get("eval_return", []))
    curve = None
    if x is not None and y is not None and x.ndim == 1 and x.shape == y.shape and len(x):
        curve = {"x": x.tolist(), "y": y.tolist()}
    return policy, curve


def answers_form_check(variable: str, choices: Mapping[str, Sequence[str]], example: str) -> Make:
    """The public check of a multiple-choice exercise: ``variable`` is a dict answering every question of
    ``choices`` ({question: allowed answers}) with an allowed answer; whether they are right is the grader's."""

    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Verify]:
        def verify(results: list[ProbeResult]) -> Outcome:
            answers = results[0].value
            if not isinstance(answers, dict):
                return Outcome.failed(f"{variable} must be a dict like {{'q1': {example!r}, ...}}.")
            missing = [q for q in choices if not isinstance(answers.get(q), str)]
            if missing:
                return Outcome.failed(f"not answered yet: {', '.join(missing)}.")
            bad = [q for q, allowed in choices.items() if answers[q].strip().lower() not in allowed]
            if bad:
                return Outcome.failed("; ".join(f"{q}: answer with one of {list(choices[q])}" for q in bad) + ".")
            return Outcome.passed(FORM_ONLY, **{SHOW_ON_PASS: True})  # PASS must not read as "right"

        return [Probe(variable)], verify

    return make
