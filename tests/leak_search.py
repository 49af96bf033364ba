"""Search a student edition of rlkit for a public function that passes a graded exercise's hidden checks.

The text searches of test_release.py find solution lines and hidden checks copied into the bundle; this one
looks at behaviour. For every unit check of every notebook (``kind == "unit"``; training checks train, and
multiple-choice answers are not functions) it takes the probes that the grader would run in a student's
kernel and evaluates them, in a subprocess that imports only the student edition of rlkit, with the
exercise's function name bound to each public function of that edition whose signature accepts the call
the probe makes. The grader's own ``verify`` (instructor side, here) then judges each candidate's results:
a candidate that passes is a function a student could import instead of writing the exercise.

:func:`find_leaks` runs the search; run this file as a script only as that subprocess does.
"""

from __future__ import annotations

import ast
import builtins
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
# names a notebook's namespace holds besides the student's answers (probes may use them)
NOTEBOOK_GLOBALS = ("np", "torch")
# modules whose functions are not searched: the command line (it parses sys.argv and exits)
SKIP_MODULES = ("rlkit.__main__", "rlkit.cli")
CANDIDATE_SECONDS = 5.0  # a candidate that runs longer on a probe is stopped (and does not pass)


@dataclass
class Task:
    """One unit check: the exercise's function name, the probes (code, encoded inputs) and the verdict."""

    key: str  # "09_go2_lab/foot_clearance"
    function: str
    probes: list[tuple[str, Any]]
    verify: Any


def exercise_names(code: str) -> list[str]:
    """The names a probe expression takes from the student's namespace: free names that are not builtins,
    ``inputs`` or the notebook's imports (``np``, ``torch``)."""
    tree = ast.parse(code, mode="eval")
    loads, bound = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            (loads if isinstance(node.ctx, ast.Load) else bound).add(node.id)
        elif isinstance(node, ast.arg):
            bound.add(node.arg)
    return sorted(loads - bound - set(dir(builtins)) - {"inputs", *NOTEBOOK_GLOBALS})


def function_tasks(notebooks: list[str], budget_name: str = "grade", seed: int = 0) -> tuple[list[Task], list[str]]:
    """The hidden unit checks of ``notebooks`` whose probes call one student function, and the keys of the
    checks left out (answers and weights: their probes read constants such as ``ANSWERS`` or ``WEIGHTS``)."""
    import numpy as np

    from rlkit.budget import budget
    from rlkit.course.serialize import encode
    from rlkit.course.suites import hidden_suite

    tasks, skipped = [], []
    for notebook in notebooks:
        try:
            suite = hidden_suite(notebook)
        except KeyError:
            continue  # a notebook without checks
        for check in suite.checks:
            key = f"{notebook}/{check.name}"
            if check.kind == "training":
                continue
            probes, verify = check.make(np.random.default_rng(seed), budget(notebook, budget_name))
            names = sorted({n for p in probes for n in exercise_names(p.code)})
            functions = [n for n in names if not n.isupper()]
            if not functions:
                skipped.append(key)
                continue
            if len(functions) > 1:
                raise AssertionError(f"{key}: the probes call several student functions {functions}; the leak "
                                     "search binds one name at a time (extend it to bind several)")
            tasks.append(Task(key, functions[0], [(p.code, encode(p.inputs)) for p in probes], verify))
    return tasks, skipped


def run_search(edition: Path, tasks: list[Task], timeout_s: float = 300.0) -> dict[str, Any]:
    """Evaluate the tasks' probes on every fitting public function of the student edition at ``edition``
    (a folder holding ``rlkit/``), in a subprocess that sees only that edition of rlkit."""
    request = edition / "leak_search_request.json"
    result = edition / "leak_search_result.json"
    request.write_text(json.dumps({"tasks": [{"key": t.key, "function": t.function, "probes": t.probes}
                                             for t in tasks]}), encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    env.update(PYTHONPATH=str(edition), PYTHONDONTWRITEBYTECODE="1", MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, str(Path(__file__).resolve()), str(edition), str(request), str(result)],
                         cwd=edition, env=env, capture_output=True, text=True, timeout=timeout_s)
    if res.returncode != 0:
        raise RuntimeError(f"the leak search failed (exit {res.returncode}):\n{res.stdout[-3000:]}\n"
                           f"{res.stderr[-3000:]}")
    return json.loads(result.read_text(encoding="utf-8"))


def find_leaks(edition: Path, notebooks: list[str]) -> dict[str, Any]:
    """``{"leaks": [(check key, candidate, verdict message)], "import_errors", "candidates", "tried",
    "skipped", "tasks"}`` for the student edition at ``edition``: each leak is a public function that passes a
    hidden unit check."""
    from rlkit.course.exercise import ProbeResult
    from rlkit.course.serialize import decode

    tasks, skipped = function_tasks(notebooks)
    out = run_search(edition, tasks)
    leaks = []
    for task in tasks:
        for candidate, records in out["results"].get(task.key, {}).items():
            results = [ProbeResult(**{**rec, "value": decode(rec.get("value"))}) for rec in records]
            try:
                outcome = task.verify(results)
            except Exception:  # a verify that chokes on a strange value: not a pass
                continue
            if outcome.score >= 1.0:
                leaks.append((task.key, candidate, outcome.message))
    return {"leaks": leaks, "import_errors": out["import_errors"], "candidates": out["candidates"],
            "tried": out["tried"], "uncalled": out["uncalled"], "skipped": skipped, "tasks": [t.key for t in tasks]}


# ------------------------------------------------------------------ the subprocess (student edition only)


class _CalledError(Exception):
    """Raised by the recorder once it has seen the call a probe makes."""


class _Recorder:
    def __init__(self) -> None:
        self.call: tuple[tuple[Any, ...], dict[str, Any]] | None = None

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        self.call = (args, kwargs)
        raise _CalledError


def _child(edition: str, request_path: str, result_path: str) -> None:
    import importlib
    import inspect
    import pkgutil
    import signal

    sys.path.insert(0, edition)
    from rlkit.grading.student_imports import install

    install(Path(edition))  # every rlkit module from the edition; a module it leaves out does not exist
    import numpy as np
    import torch

    import rlkit

    assert Path(rlkit.__file__).resolve().is_relative_to(Path(edition).resolve()), rlkit.__file__
    from rlkit.course.harness import evaluate_probe
    from rlkit.course.serialize import decode

    modules, errors = [], {}
    for info in pkgutil.walk_packages(rlkit.__path__, "rlkit.", onerror=lambda name: errors.setdefault(name, "?")):
        if info.name in SKIP_MODULES:
            continue
        try:
            modules.append(importlib.import_module(info.name))
        except Exception as exc:  # reported: every module of the edition should import
            errors[info.name] = f"{type(exc).__name__}: {exc}"
    candidates: dict[str, Any] = {}
    for module in modules:
        for name, obj in vars(module).items():
            if not name.startswith("_") and inspect.isfunction(obj) and obj.__module__ == module.__name__:
                candidates[f"{module.__name__}.{name}"] = obj
    signatures = {}
    for key, fn in candidates.items():
        try:
            signatures[key] = inspect.signature(fn)
        except (TypeError, ValueError):
            continue

    def on_alarm(signum: int, frame: Any) -> None:
        raise TimeoutError(f"stopped after {CANDIDATE_SECONDS} s")

    signal.signal(signal.SIGALRM, on_alarm)
    base = {"np": np, "torch": torch}
    request = json.loads(Path(request_path).read_text(encoding="utf-8"))
    results: dict[str, dict[str, list[dict[str, Any]]]] = {}
    tried: dict[str, int] = {}
    uncalled: list[str] = []
    for task in request["tasks"]:
        name, probes = task["function"], task["probes"]
        calls = []
        for code, inputs in probes:  # the call each probe makes, to keep only functions that accept it
            recorder = _Recorder()
            evaluate_probe(code, decode(inputs), {**base, name: recorder})
            calls.append(recorder.call)
        if all(call is None for call in calls):
            uncalled.append(task["key"])
            continue
        fitting = []
        for key, sig in signatures.items():
            try:
                for call in calls:
                    if call is not None:
                        sig.bind(*call[0], **call[1])
            except TypeError:
                continue
            fitting.append(key)
        tried[task["key"]] = len(fitting)
        for key in fitting:
            records = []
            for code, inputs in probes:
                signal.setitimer(signal.ITIMER_REAL, CANDIDATE_SECONDS)
                try:
                    records.append(evaluate_probe(code, decode(inputs), {**base, name: candidates[key]}))
                finally:
                    signal.setitimer(signal.ITIMER_REAL, 0)
                if not records[-1]["ok"]:
                    break  # a probe that raised: the candidate does not pass
            else:
                results.setdefault(task["key"], {})[key] = records
    Path(result_path).write_text(json.dumps({"results": results, "import_errors": errors,
                                             "candidates": len(candidates), "tried": tried, "uncalled": uncalled}),
                                 encoding="utf-8")


if __name__ == "__main__":
    _child(*sys.argv[1:4])
