"""The functions students write, resolved by name: yours where given, the answer key's only where asked for.

Shared code (the trainers of :mod:`rlkit.onpolicy`, the hammer env, the Go2 env and its evaluation) takes
the functions that notebooks ask students to write as arguments. Where one is left out, :func:`resolve`
raises a TypeError that says which function to pass and where it is written, in every install: also in an
instructor's, which has the answer key (``rlkit.answer_key.*``, left out of the student release), so that a
notebook run there trains on the student's functions or fails exactly as it does for a student.

The answer key is used only where the caller asks for it:

- per function, with the string ``"reference"`` (``train_ppo(..., advantages_and_returns="reference")``,
  ``Go2VecEnv(observation_fn="reference")``, ``reward_fns={"align": "reference", ...}``);
- for everything left out, with the one switch ``RLKIT_REFERENCE_ANSWERS=1`` (in the environment, so that
  worker processes inherit it), or the context manager :func:`use_reference_answers` that sets it. The
  instructor-side commands set it themselves: ``rlkit curves``, ``rlkit go2 train|eval|lessons``, ``rlkit
  bench`` and ``rlkit course reference``; so do the tests that need the reference answers.

Either way, an install without the answer key (the student edition) raises a TypeError that says so.
Callers keep the name of their reference module in a module-level constant and pass it at each call, so a
test can point it at a module that does not exist to see the student edition's error.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = [
    "REFERENCE",
    "SWITCH",
    "answer_key_available",
    "from_answer_key",
    "missing_functions_message",
    "reference_answers_on",
    "resolve",
    "use_reference_answers",
]

REFERENCE = "reference"  # given in place of a function: take this one from the answer key
SWITCH = "RLKIT_REFERENCE_ANSWERS"  # =1: take every function left out from the answer key
ANSWER_KEY = "rlkit.answer_key"
_ANSWER_KEY_DIR = Path(__file__).resolve().parent / "answer_key"  # found without importing it (may be absent)


def reference_answers_on() -> bool:
    """Whether the switch ``RLKIT_REFERENCE_ANSWERS`` is on (``1``, ``true``, ``yes`` or ``on``)."""
    return os.environ.get(SWITCH, "").strip().lower() in ("1", "true", "yes", "on")


@contextmanager
def use_reference_answers(on: bool = True) -> Iterator[None]:
    """Within the block, functions left out come from the answer key (``on=False``: they never do). It sets
    ``RLKIT_REFERENCE_ANSWERS`` in ``os.environ`` (worker processes started inside inherit it) and restores
    the previous value afterwards."""
    before = os.environ.get(SWITCH)
    os.environ[SWITCH] = "1" if on else "0"
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(SWITCH, None)
        else:
            os.environ[SWITCH] = before


def from_answer_key(fn: Any) -> bool:
    """Whether ``fn`` is (or wraps, or is a partial or bound method of) a function of the answer key: its
    ``__module__`` is ``rlkit.answer_key`` or below, or its code lives in a file under ``rlkit/answer_key/``."""
    seen = 0
    while fn is not None and seen < 10:
        seen += 1
        module = getattr(fn, "__module__", None)
        if isinstance(module, str) and (module == ANSWER_KEY or module.startswith(ANSWER_KEY + ".")):
            return True
        code = getattr(fn, "__code__", None)
        filename = getattr(code, "co_filename", None)
        if isinstance(filename, str) and filename:
            try:
                if Path(filename).resolve().is_relative_to(_ANSWER_KEY_DIR):
                    return True
            except (OSError, ValueError):
                pass
        inner = getattr(fn, "__wrapped__", None) or getattr(fn, "func", None) or getattr(fn, "__func__", None)
        fn = inner if inner is not fn else None
    return False


def _reference(module: str) -> ModuleType | None:
    """The answer-key module, or None where it is not installed (the student edition)."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is not None and exc.name != module and not module.startswith(exc.name + "."):
            raise  # the module exists but something it imports is missing: not the student edition
        return None


def answer_key_available(reference_module: str) -> bool:
    """Whether ``reference_module`` (e.g. ``"rlkit.answer_key.go2"``) is importable: an instructor's install."""
    return _reference(reference_module) is not None


def resolve(
    names: Iterable[str],
    given: Mapping[str, Callable[..., Any] | None],
    reference_module: str,
    where: str,
    *,
    reference_names: Mapping[str, str] | None = None,
    explain: Callable[[list[str]], str] | None = None,
) -> dict[str, Callable[..., Any]]:
    """``{name: function}`` for each of ``names``: ``given[name]`` where it is a function; the attribute
    ``reference_names.get(name, name)`` of ``reference_module`` where it is ``"reference"``, and where it is
    left out (None) while the switch is on (:func:`reference_answers_on`).

    where: who needs the functions, for the messages (e.g. ``"train_ppo"``, ``"the hammer env"``).
    explain: the error message for the missing names, which says what to pass (default: ``"<where> needs the
        functions you write in the notebook; pass name=<your function>, ..."``).

    Raises TypeError when a given value is neither a function nor ``"reference"``; when functions are left
    out and the switch is off (in every install, with or without the answer key: the message names the
    missing functions and how to pass them); and when the answer key is asked for where it is not installed
    (the student edition).
    """
    names = list(dict.fromkeys(names))
    for name in names:
        fn = given.get(name)
        if fn is not None and not callable(fn) and not _is_reference(fn):
            raise TypeError(f"{where}: {name} must be a function, got {type(fn).__name__}")
    missing = [name for name in names if given.get(name) is None]
    asked = [name for name in names if _is_reference(given.get(name))]
    out: dict[str, Callable[..., Any]] = {name: given[name] for name in names  # type: ignore[misc]
                                          if given.get(name) is not None and name not in asked}
    if missing and not reference_answers_on():
        if explain is not None:
            raise TypeError(explain(missing))
        wanted = ", ".join(f"{name}=<your function>" for name in missing)
        raise TypeError(f"{where} needs the functions you write in the notebook; pass {wanted}")
    if missing or asked:
        reference = _reference(reference_module)
        if reference is None:
            if asked:
                raise TypeError(f"{where}: {', '.join(asked)}={REFERENCE!r} asks for the reference answers, and this "
                                f"install has none ({reference_module} is instructor-only); pass your own function")
            message = explain(missing) if explain is not None else (
                f"{where} needs the functions you write in the notebook; pass "
                + ", ".join(f"{name}=<your function>" for name in missing))
            raise TypeError(f"{message} ({SWITCH} is set, but this install has no {reference_module}: the answer "
                            "key is instructor-only)")
        for name in (*missing, *asked):
            out[name] = getattr(reference, (reference_names or {}).get(name, name))
    return {name: out[name] for name in names}


def missing_functions_message(trainer: str, notebook: Mapping[str, str]) -> Callable[[list[str]], str]:
    """The ``explain`` of :func:`resolve` for a trainer: each missing function with the notebook it is written in
    (``notebook`` maps a function's name to it)."""

    def explain(missing: list[str]) -> str:
        wanted = ", ".join(f"{name}=<your function from {notebook.get(name, 'the notebook')}>" for name in missing)
        return f"{trainer} needs the functions you write in the notebook; pass {wanted}"

    return explain


def _is_reference(value: Any) -> bool:
    return isinstance(value, str) and value.strip().lower() == REFERENCE
