"""The student's graded pieces, taken from the answer cells alone, for the grader's training harness.

A training check must credit only a policy trained from the student's own pieces (their functions, terms,
weights, observation). So the grader never calls the notebook's training function: it starts a fresh
kernel, loads from the answer cells only the *definitions* the check names and what they use (imports,
functions, constant assignments; a demo call or a print is left out), and runs its own recipe through
rlkit's trainer on its own seeds.

The pieces are screened before they run, so that no piece can reach past its arguments into the trainer
(and swap in weights from elsewhere): imports only from an allow-list, no dynamic code or introspection
(``eval``, ``getattr``, ``globals``, private and dunder attributes, a tensor's autograd graph), and no
assignment to a module's attributes (patching the trainer). What a rule stops is named with its line.
"""

from __future__ import annotations

import ast
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["ALLOWED_IMPORTS", "PieceError", "Pieces", "extract_pieces", "load_pieces", "write_pieces"]

# module roots an answer cell may import (the course's own imports; the student edition of rlkit only)
ALLOWED_IMPORTS = frozenset({"math", "numpy", "torch", "gymnasium", "rlkit", "functools", "itertools",
                             "collections", "dataclasses", "typing", "operator", "statistics"})
# builtins that run code from strings, reach into namespaces or touch files
BANNED_NAMES = frozenset({"__import__", "eval", "exec", "compile", "open", "getattr", "setattr", "delattr",
                          "globals", "locals", "vars", "breakpoint", "input", "memoryview", "__builtins__",
                          "exit", "quit", "help"})
# attributes that lead from an argument to the trainer's networks or frames
BANNED_ATTRIBUTES = frozenset({"grad_fn", "next_functions", "variable", "data", "register_hook",
                               "f_back", "f_globals", "f_locals", "f_builtins", "tb_frame", "gi_frame", "cr_frame"})
# calls a kept top-level assignment may make (besides attributes of imported modules, e.g. np.array)
SAFE_CALLS = frozenset({"dict", "list", "tuple", "set", "frozenset", "float", "int", "str", "bool", "range",
                        "sorted", "zip", "enumerate", "abs", "min", "max", "sum", "len", "round"})
DECORATORS = frozenset({"torch.no_grad", "torch.inference_mode", "staticmethod", "classmethod", "dataclass",
                        "dataclasses.dataclass", "functools.cache", "functools.lru_cache"})


class PieceError(Exception):
    """A piece the training check needs is missing, or breaks a harness rule; the message names the line."""


@dataclass
class Pieces:
    """The code the harness runs: trusted context from the template, then the screened answer definitions."""

    context: list[tuple[str, str]] = field(default_factory=list)  # (label, source) of kept template statements
    answers: list[tuple[str, str]] = field(default_factory=list)  # (answer cell, source) of kept definitions
    skipped: list[str] = field(default_factory=list)  # answer-cell statements left out, for the feedback


def _dotted(node: ast.AST) -> str:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    if isinstance(node, ast.Call):
        return _dotted(node.func)
    return ""


def _root(node: ast.AST) -> str:
    while isinstance(node, ast.Attribute | ast.Subscript | ast.Call):
        node = node.func if isinstance(node, ast.Call) else node.value
    return node.id if isinstance(node, ast.Name) else ""


def _imported_names(tree: ast.Module) -> set[str]:
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            names.update(a.asname or a.name for a in node.names)
    return names


def _screen(node: ast.AST, label: str, modules: set[str]) -> None:
    """Raise PieceError for the first construct of ``node`` that breaks a harness rule."""

    def fail(sub: ast.AST, what: str) -> None:
        line = getattr(sub, "lineno", "?")
        raise PieceError(f"{label}, line {line}: {what}. The grader trains only your functions and constants; "
                         "write them with plain numpy/torch math (no introspection, no patching).")

    for sub in ast.walk(node):
        if isinstance(sub, ast.Import | ast.ImportFrom):
            mods = [a.name for a in sub.names] if isinstance(sub, ast.Import) else [sub.module or ""]
            if isinstance(sub, ast.ImportFrom) and sub.level:
                fail(sub, "a relative import")
            for mod in mods:
                if mod.split(".")[0] not in ALLOWED_IMPORTS:
                    fail(sub, f"`import {mod}` (answer cells may import only {', '.join(sorted(ALLOWED_IMPORTS))})")
        elif isinstance(sub, ast.Name) and sub.id in BANNED_NAMES:
            fail(sub, f"`{sub.id}`")
        elif isinstance(sub, ast.Attribute):
            if sub.attr.startswith("_"):
                fail(sub, f"the private attribute `.{sub.attr}`")
            if sub.attr in BANNED_ATTRIBUTES:
                fail(sub, f"the attribute `.{sub.attr}`")
        elif isinstance(sub, ast.Assign | ast.AugAssign | ast.AnnAssign | ast.Delete):
            targets = sub.targets if isinstance(sub, ast.Assign | ast.Delete) else [sub.target]
            for t in targets:
                for leaf in ast.walk(t):
                    if isinstance(leaf, ast.Attribute) and _root(leaf) in modules:
                        fail(sub, f"assigning to `{_dotted(leaf)}`, an attribute of an imported module")
        elif isinstance(sub, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            for dec in sub.decorator_list:
                if _dotted(dec) not in DECORATORS:
                    fail(dec, f"the decorator `@{_dotted(dec) or '...'}`")


def _static_value(value: ast.AST, modules: set[str]) -> bool:
    """True when evaluating ``value`` calls only builtins from SAFE_CALLS or functions of imported modules."""
    for sub in ast.walk(value):
        if isinstance(sub, ast.Call):
            name = _dotted(sub.func)
            if name not in SAFE_CALLS and name.split(".")[0] not in modules - {""}:
                return False
        elif isinstance(sub, ast.Lambda | ast.NamedExpr | ast.Await | ast.Yield | ast.YieldFrom):
            return False
    return True


def _parse(source: str, label: str) -> ast.Module:
    try:
        return ast.parse(source)
    except SyntaxError as exc:
        raise PieceError(f"{label} does not parse (line {exc.lineno}: {exc.msg}).") from None


def _segment(source: str, node: ast.AST) -> str:
    lines = source.splitlines()
    start = node.decorator_list[0].lineno if getattr(node, "decorator_list", None) else node.lineno
    return "\n".join(lines[start - 1:node.end_lineno])


def _uses(node: ast.AST) -> set[str]:
    """The global names a statement may read (every Name it loads; locals too, which is harmless)."""
    return {sub.id for sub in ast.walk(node) if isinstance(sub, ast.Name) and isinstance(sub.ctx, ast.Load)}


def extract_pieces(template_cells: Iterable[str], answer_cells: Iterable[tuple[str, str]],
                   names: Sequence[str]) -> Pieces:
    """The definitions the harness runs to get ``names``: from the template's locked cells (trusted) their
    imports, constant assignments and functions; from the answer cells (``(grade_id, source)``) the imports,
    functions and assignments of plain values that ``names`` need, directly or through each other, each
    screened. Anything else (calls, loops, prints, an unrelated cell that does not parse) is left out."""
    out = Pieces()
    modules: set[str] = set()
    for source in template_cells:
        tree = _parse(source, "a locked cell")
        modules |= _imported_names(tree)
        for node in tree.body:
            keep = isinstance(node, ast.Import | ast.ImportFrom | ast.FunctionDef | ast.ClassDef)
            if isinstance(node, ast.Assign | ast.AnnAssign) and node.value is not None:
                try:
                    ast.literal_eval(node.value)
                    keep = True
                except ValueError:
                    keep = False
            if keep:
                out.context.append(("locked cell", _segment(source, node)))
    candidates: list[tuple[str, str, ast.stmt, set[str]]] = []  # (label, source, statement, names it defines)
    for gid, source in answer_cells:
        label = f"answer cell {gid}"
        try:
            tree = _parse(source, label)
        except PieceError as exc:
            out.skipped.append(str(exc))
            continue
        modules |= _imported_names(tree)
        for node in tree.body:
            if isinstance(node, ast.Import | ast.ImportFrom | ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                keep = True
            elif isinstance(node, ast.Assign | ast.AnnAssign) and node.value is not None:
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                keep = all(isinstance(t, ast.Name) for t in targets) and _static_value(node.value, modules)
            else:
                keep = False
            if keep:
                candidates.append((label, source, node, _defined_names(ast.unparse(node))))
            elif not (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)):  # not a docstring
                out.skipped.append(f"{label}, line {node.lineno}: {ast.unparse(node).splitlines()[0][:80]}")
    wanted, chosen = set(names), set()
    while True:  # the statements that define a wanted name, and then what those use
        new = {i for i, (_, _, _, defines) in enumerate(candidates) if defines & wanted} - chosen
        if not new:
            break
        chosen |= new
        for i in new:
            wanted |= _uses(candidates[i][2])
    for i, (label, source, node, _) in enumerate(candidates):
        if i in chosen:
            _screen(node, label, modules)
            out.answers.append((label, _segment(source, node)))
    return out


def write_pieces(pieces: Pieces, names: Sequence[str], path: Path) -> None:
    """Write what :func:`load_pieces` reads in the harness kernel (plain JSON)."""
    path.write_text(json.dumps({"context": pieces.context, "answers": pieces.answers, "names": list(names),
                                "skipped": pieces.skipped}))


def load_pieces(path: str | Path) -> dict[str, Any]:
    """Run the context and the screened definitions in a fresh namespace (in the harness kernel) and return it;
    raise PieceError when a name the check needs is not defined by the answer cells."""
    spec: Mapping[str, Any] = json.loads(Path(path).read_text())
    namespace: dict[str, Any] = {"__name__": "__pieces__"}
    for label, source in spec["context"]:
        exec(compile(source, f"<{label}>", "exec"), namespace)
    defined: set[str] = set()
    for label, source in spec["answers"]:
        exec(compile(source, f"<{label}>", "exec"), namespace)
        defined |= _defined_names(source)
    missing = [n for n in spec["names"] if n not in defined]
    if missing:
        unparsed = "".join(f" ({s})" for s in spec.get("skipped", []) if "does not parse" in s)
        raise PieceError(f"{', '.join(missing)} {'is' if len(missing) == 1 else 'are'} not defined in your answer "
                         "cells: the grader trains only what the answer cells define (a helper defined in a cell "
                         f"you added is not seen){unparsed}.")
    return {k: v for k, v in namespace.items() if k not in ("__builtins__", "__name__")}


def _defined_names(source: str) -> set[str]:
    tree = ast.parse(source)
    names = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, ast.Import | ast.ImportFrom):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return names
