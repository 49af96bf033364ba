"""`rlkit course time [NOTEBOOK ...] [--budget smoke grade full]`: measure the solution notebooks' wall times.

Each notebook runs as nbval runs it in CI: the solution from solutions/, a fresh kernel, the working
directory solutions/, ``RLKIT_BUDGET`` set, ``MPLBACKEND=Agg``, ``RLKIT_PROGRESS=0``; every code cell is
timed, and its seconds go to its section (the cells under one markdown ``## `` heading; section 0 is what
comes before the first one). Each run is written to ``data/timings.json`` (atomically, then registered in
``data/MANIFEST.json``) as soon as it ends, with the machine it ran on: CPU model, cores, load average at its
start and end, python/torch versions. A run that fails is not recorded. See rlkit/timings.py for how the
course's text states these times.
"""

from __future__ import annotations

import copy
import datetime as _dt
import hashlib
import json
import os
import platform
import re
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import nbformat

from rlkit.course.notebook import SOLUTIONS_DIR, iter_course_notebooks, read_notebook
from rlkit.timings import FORMAT, TIMINGS, load_record, timings_path

HEADING = re.compile(r"^## (?P<title>.+?)\s*$", re.M)
KERNEL_ENV = {"MPLBACKEND": "Agg", "RLKIT_PROGRESS": "0"}


def heading_of(cell: Any) -> str | None:
    """The title of the first ``## `` heading of a markdown cell (None: the cell opens no section)."""
    if cell.get("cell_type") != "markdown":
        return None
    m = HEADING.search(cell.source)
    return m["title"] if m else None


def section_starts(nb: nbformat.NotebookNode) -> dict[int, tuple[str, str | None]]:
    """Section number -> (title, id of its heading cell); section 0 is the part before the first heading."""
    out: dict[int, tuple[str, str | None]] = {0: ("(before the first ## heading)", None)}
    for cell in nb.cells:
        title = heading_of(cell)
        if title is not None:
            out[len(out)] = (title, cell.get("id"))
    return out


def section_headings(nb: nbformat.NotebookNode) -> dict[int, str | None]:
    """Section number -> the id of its heading cell (what rlkit.timings.check_text compares)."""
    return {n: cid for n, (_, cid) in section_starts(nb).items()}


def section_of_cells(nb: nbformat.NotebookNode) -> list[int]:
    """The section number of each cell."""
    out, current = [], 0
    for cell in nb.cells:
        if heading_of(cell) is not None:
            current += 1
        out.append(current)
    return out


def machine_info() -> dict[str, Any]:
    """CPU model, cores (and those this process may use), OS, load average now."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": cpu, "cores": os.cpu_count() or 1, "usable_cores": usable or 1,
            "os": f"{platform.system()} {platform.release()} {platform.machine()}", "load_avg_start": load_avg()}


def load_avg() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (OSError, AttributeError):  # Windows
        return None


def source_digest(nb: nbformat.NotebookNode) -> str:
    """SHA-256 of the cells' types and sources: which version of the notebook was timed."""
    h = hashlib.sha256()
    for cell in nb.cells:
        h.update(f"{cell.cell_type}\0{cell.source}\0".encode())
    return h.hexdigest()


def time_notebook(path: str | Path, budget: str, cell_timeout: float | None = None,
                  env: dict[str, str] | None = None) -> dict[str, Any]:
    """Execute one notebook in a fresh kernel under ``budget``; its record entry (raises on a failing cell)."""
    from nbclient import NotebookClient

    path = Path(path)
    nb = read_notebook(path)
    digest = source_digest(nb)
    cell_seconds: dict[int, float] = {}

    class TimedClient(NotebookClient):
        async def async_execute_cell(self, cell, cell_index, execution_count=None, store_history=True):
            t0 = time.perf_counter()
            try:
                return await super().async_execute_cell(cell, cell_index, execution_count, store_history)
            finally:
                if cell.cell_type == "code":
                    cell_seconds[cell_index] = time.perf_counter() - t0

    kernel_env = {**os.environ, **KERNEL_ENV, "RLKIT_BUDGET": budget, **(env or {})}
    if sys.platform.startswith("linux"):  # as bootstrap.py's course_env: offscreen MuJoCo rendering
        kernel_env.setdefault("MUJOCO_GL", "egl")
    kernel = (nb.metadata.get("kernelspec") or {}).get("name", "python3")
    client = TimedClient(nb, timeout=cell_timeout, kernel_name=kernel, allow_errors=False,
                         resources={"metadata": {"path": str(path.parent)}})
    machine = machine_info()
    created = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")
    t0 = time.perf_counter()
    client.execute(env=kernel_env)
    total = time.perf_counter() - t0
    machine["load_avg_end"] = load_avg()

    starts = section_starts(nb)
    of_cell = section_of_cells(nb)
    per_section = dict.fromkeys(starts, 0.0)
    cells = []
    for i, seconds in sorted(cell_seconds.items()):
        per_section[of_cell[i]] += seconds
        cells.append({"index": i, "id": nb.cells[i].get("id"), "section": of_cell[i], "seconds": round(seconds, 2)})
    from rlkit.data import versions

    return {
        "seconds": round(total, 1),
        "cells_seconds": round(sum(cell_seconds.values()), 1),
        "kernel_and_overhead_seconds": round(total - sum(cell_seconds.values()), 1),
        "sections": [{"section": n, "title": title, "cell_id": cid, "seconds": round(per_section[n], 1)}
                     for n, (title, cid) in starts.items()],
        "cells": cells,
        "machine": machine,
        "versions": versions(),
        "created": created,
        "source_sha256": digest,
        "kernel_env": {k: kernel_env[k] for k in (*KERNEL_ENV, "RLKIT_BUDGET", "MUJOCO_GL") if k in kernel_env},
    }


def time_grading(path: str | Path, seed: int = 0) -> dict[str, Any]:
    """Grade the solution notebook as an instructor would (`rlkit grade -j 1`, budget ``grade``, training checks
    included) and return its record entry: the seconds of the submission and of each check."""
    import tempfile

    from rlkit.grading.runner import GradeOptions, grade_all

    path = Path(path)
    machine = machine_info()
    created = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")
    with tempfile.TemporaryDirectory(prefix="rlkit-time-grade-") as tmp:
        subs = Path(tmp) / "submissions"
        subs.mkdir()
        (subs / "solution.ipynb").write_bytes(path.read_bytes())
        records = grade_all(path.stem, subs, Path(tmp) / "out", GradeOptions(budget="grade", jobs=1, seed=seed),
                            log=lambda line: None)
    rec = records[0]
    if rec["score"] != rec["max_score"]:
        raise RuntimeError(f"the solution of {path.stem} scored {rec['score']}/{rec['max_score']} "
                           f"({rec['status']}): not a timing of a full grading")
    machine["load_avg_end"] = load_avg()
    from rlkit.data import versions

    return {"seconds": round(float(rec["seconds"]), 1), "score": rec["score"], "sandbox": rec.get("sandbox"),
            "checks": [{"name": t["name"], "kind": t["kind"], "seconds": round(float(t["seconds"]), 1)}
                       for t in rec["tests"]],
            "machine": machine, "versions": versions(), "created": created, "grader_seed": seed,
            "source_sha256": source_digest(read_notebook(path))}


def write_run(notebook: str, budget: str, run: dict[str, Any], command: str, path: Path | None = None) -> Path:
    """Add one run to the record (re-read right before the write), write it atomically, register it."""
    from rlkit.atomic import atomic_write_text
    from rlkit.data import register

    path = path or timings_path()
    record = load_record(path)
    record["format"] = FORMAT
    record.setdefault("runs", {}).setdefault(notebook, {})[budget] = run
    record["runs"] = {nb: dict(sorted(b.items())) for nb, b in sorted(record["runs"].items())}
    atomic_write_text(path, json.dumps(record, indent=1, sort_keys=True, ensure_ascii=False) + "\n")
    runs = sorted(f"{nb} {b} {r['created']}" for nb, bs in record["runs"].items() for b, r in bs.items())
    register(path, {"command": command, "notes": (
        f"{TIMINGS}: wall times of the solution notebooks run as nbval runs them (fresh kernel, MPLBACKEND=Agg, "
        "RLKIT_PROGRESS=0, RLKIT_BUDGET set); each run records its own machine, load average and versions "
        "(runs accumulate over invocations; rerun one with `rlkit course time NOTEBOOK --budget B`). Runs: "
        + "; ".join(runs))})
    return path


def resolve_notebooks(names: Iterable[str], solutions_dir: Path = SOLUTIONS_DIR) -> list[Path]:
    """Notebook paths from names (``03_ppo``, ``03``, ``solutions/03_ppo.ipynb``); none given: all of them."""
    available = list(iter_course_notebooks(solutions_dir))
    names = list(names)
    if not names:
        return available
    out = []
    for name in names:
        stem = Path(name).stem
        match = [p for p in available if p.stem == stem] or [p for p in available if p.stem.startswith(stem + "_")]
        if len(match) != 1:
            raise KeyError(f"no single course notebook matches {name!r}; known: "
                           f"{', '.join(p.stem for p in available)}")
        out.append(match[0])
    return out


def time_course(names: Sequence[str], budgets: Sequence[str], cell_timeout: float | None = None,
                log: Callable[[str], None] = print, solutions_dir: Path = SOLUTIONS_DIR,
                record_path: Path | None = None) -> int:
    """Time each notebook in each budget, one at a time, writing each run as it ends; the number of failures."""
    paths = resolve_notebooks(names, solutions_dir)
    command = "rlkit course time " + " ".join([*(p.stem for p in paths), "--budget", *budgets])
    failures = 0
    for path in paths:
        for budget in budgets:
            log(f"{path.stem} [{budget}]: running (load average {load_avg()})")
            try:
                run = (time_grading(path) if budget == "graded"
                       else time_notebook(path, budget, cell_timeout=cell_timeout))
            except Exception as exc:  # a failing cell: report it, record nothing, go on
                failures += 1
                log(f"{path.stem} [{budget}]: FAILED, not recorded: {type(exc).__name__}: {str(exc)[-2000:]}")
                continue
            written = write_run(path.stem, budget, run, command, record_path)
            if budget == "graded":
                slow = ", ".join(f"{c['name']} {c['seconds']:.0f} s" for c in run["checks"] if c["seconds"] >= 5)
                log(f"{path.stem} [graded]: one submission graded in {run['seconds']:.0f} s (checks of 5 s or more: "
                    f"{slow or 'none'}; load average {run['machine']['load_avg_start']} -> "
                    f"{run['machine']['load_avg_end']}); wrote {written}")
                continue
            sections = ", ".join(f"{s['section']}: {s['seconds']:.0f} s" for s in run["sections"])
            log(f"{path.stem} [{budget}]: {run['seconds']:.0f} s ({run['kernel_and_overhead_seconds']:.0f} s kernel "
                f"start and overhead; load average {run['machine']['load_avg_start']} -> "
                f"{run['machine']['load_avg_end']}); sections {sections}; wrote {written}")
    return failures


# ---------------------------------------------------------------- the times the text states (`rlkit course build`)


def course_headings(solutions_dir: Path = SOLUTIONS_DIR) -> dict[str, dict[int, str | None]]:
    """Every course notebook's section number -> heading cell id (to tell a section that moved)."""
    return {p.stem: section_headings(read_notebook(p)) for p in iter_course_notebooks(solutions_dir)}


def _render_markdown(nb: nbformat.NotebookNode, record: dict[str, Any]) -> bool:
    from rlkit.timings import render_text

    changed = False
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            new = render_text(cell.source, record)
            if new != cell.source:
                cell.source, changed = new, True
    return changed


def solution_times(path: Path, solution: nbformat.NotebookNode, record: dict[str, Any],
                   headings: dict[str, dict[int, str | None]], check: bool) -> tuple[nbformat.NotebookNode, list[str]]:
    """The solution with its stated times rendered from the record (written back to ``path`` when they
    changed, unless ``check``; the file is re-read right before the write so that only its markdown markers
    change), and the problems its stated times have."""
    from rlkit.atomic import atomic_write_text
    from rlkit.course.notebook import dumps_notebook
    from rlkit.timings import check_text

    if not check:
        candidate = copy.deepcopy(solution)
        if _render_markdown(candidate, record):
            fresh = read_notebook(path)  # someone may have edited a code cell since it was read
            _render_markdown(fresh, record)
            atomic_write_text(path, dumps_notebook(fresh))
            solution = fresh
    problems = []
    for i, cell in enumerate(solution.cells):
        if cell.cell_type == "markdown":
            problems.extend(check_text(cell.source, record, f"{path.name} cell {i}", headings))
    return solution, problems


def text_file_times(path: Path, record: dict[str, Any], headings: dict[str, dict[int, str | None]],
                    check: bool) -> tuple[bool, list[str]]:
    """Render (unless ``check``) and verify the stated times of a text file such as README.md."""
    from rlkit.atomic import atomic_write_text
    from rlkit.timings import check_text, render_text

    text = path.read_text(encoding="utf-8")
    written = False
    if not check:
        new = render_text(text, record)
        if new != text:
            text = render_text(path.read_text(encoding="utf-8"), record)  # re-read: others edit it too
            atomic_write_text(path, text)
            written = True
    return written, check_text(text, record, path.name, headings)
