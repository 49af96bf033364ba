"""Runs inside the student's kernel: call the student's code on the grader's inputs and write what it returned.

Only plain data leaves the kernel (see serialize). The grader computes every verdict in its own process,
so nothing done in here (patched numpy, redefined asserts, forged files) can raise a score.
"""

from __future__ import annotations

import json
import os
import time
import traceback
from pathlib import Path
from typing import Any

from rlkit.course.serialize import decode, encode


def student_frame(exc: BaseException) -> str:
    """The innermost traceback line that comes from notebook code (not rlkit or a library)."""
    frames = traceback.extract_tb(exc.__traceback__)
    mine = [f for f in frames if "ipykernel" in f.filename or f.filename.startswith("<")]
    frame = (mine or frames or [None])[-1]
    if frame is None:
        return ""
    return f"line {frame.lineno}: {(frame.line or '').strip()}"


def evaluate_probe(code: str, inputs: dict[str, Any], namespace: dict[str, Any]) -> dict[str, Any]:
    """Evaluate the probe expression with ``inputs`` bound, returning an encoded result record."""
    scope = dict(namespace)
    scope["inputs"] = inputs
    t0 = time.perf_counter()
    try:
        value = eval(code, scope)  # the grader's own expression, over the student's namespace
        return {"ok": True, "value": encode(value), "seconds": time.perf_counter() - t0}
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # SystemExit from student code is an error too
        return {"ok": False, "error_type": type(exc).__name__, "error": str(exc)[:2000],
                "where": student_frame(exc), "seconds": time.perf_counter() - t0}


def run_probe(code: str, inputs_path: str, output_path: str, namespace: dict[str, Any]) -> None:
    """Read inputs, evaluate the probe, and write the record atomically to ``output_path``."""
    inputs = decode(json.loads(Path(inputs_path).read_text()))
    record = evaluate_probe(code, inputs, namespace)
    try:
        text = json.dumps(record)
    except (TypeError, ValueError) as exc:  # encode() should make this impossible; never blame the student
        text = json.dumps({"ok": False, "error_type": "UnserializableResult", "error": str(exc)[:500]})
    tmp = output_path + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, output_path)
