"""`rlkit grade ASSIGNMENT SUBMISSIONS/ --out DIR/`: grade every submission, each in a fresh kernel.

Per submission: load and sanitize the notebook on the assignment's template, copy it into a temporary
folder, execute it in a new kernel (student-release rlkit first on its path, budget ``grade``), run the
hidden checks' probes there, and compute every verdict here, in the grader's process. Results are written
atomically; a rerun skips what is already graded (same submission bytes, same checks) unless ``force``.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import importlib
import json
import os
import shutil
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlkit.atomic import atomic_write_text
from rlkit.budget import budget
from rlkit.course.build import student_notebook
from rlkit.course.exercise import Check, Outcome, ProbeResult, Suite
from rlkit.course.notebook import SOLUTIONS_DIR, is_solution, read_notebook
from rlkit.course.serialize import decode
from rlkit.course.suites import hidden_suite, module_name
from rlkit.data import data_dir
from rlkit.grading.batch import BatchProgress, Shard
from rlkit.grading.kernel import CellResult, GradingKernel, KernelLimits
from rlkit.grading.sandbox import sandbox_available
from rlkit.grading.sanitize import SubmissionError, find_notebook, load_submission, rebuild

GRADER_VERSION = "1"
MAX_PROBE_BYTES = 50_000_000
# submission problems, worst first: the status column shows the first that applies
SEVERITY = ("crashed", "memory", "timeout", "huge_output", "syntax_error", "deleted_cells", "exception",
            "duplicated_cells", "reordered_cells", "edited_metadata", "edited_cells")
STATUS_OF_CELL = {"crashed": "crashed", "memory": "memory", "timeout": "timeout", "huge_output": "huge_output"}


@dataclass
class GradeOptions:
    """Knobs of a grading run (see `rlkit grade --help`)."""

    budget: str = "grade"
    jobs: int = 1
    cell_timeout_s: float = 300.0
    test_timeout_s: float = 120.0
    submission_timeout_s: float = 1800.0
    memory_mb: int = 6000
    max_output_bytes: int = 1_000_000
    force: bool = False
    seed: int | None = None  # the grader's generator; None draws fresh inputs each run


@dataclass
class TestResult:
    name: str
    exercise: str
    kind: str
    points: float
    max_points: float
    status: str  # passed | partial | failed | not_implemented | exception | timeout | crashed | ...
    message: str
    seconds: float
    details: dict[str, Any] = field(default_factory=dict)


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` so that readers see the old file or the new one, never half of one."""
    atomic_write_text(path, text)


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for p in files:
        h.update(str(p.relative_to(path) if path.is_dir() else p.name).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def student_id(path: Path) -> str:
    """The file stem, or the folder name."""
    return path.name if path.is_dir() else path.stem


def list_submissions(folder: Path) -> list[Path]:
    """One entry per student: files and folders directly under ``folder`` (hidden ones skipped)."""
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder} is not a folder of submissions (one notebook or folder per student).")
    return sorted(p for p in folder.iterdir() if not p.name.startswith((".", "_")))


def release_rlkit(dest: Path) -> Path:
    """A copy of rlkit as students have it (no hidden checks, no reference solutions), for the kernels, and
    the IPython startup file (under ``dest/ipython``, the kernels' IPYTHONDIR) that keeps every rlkit import
    on that copy (:mod:`rlkit.grading.student_imports`)."""
    from rlkit.course.release import copy_student_rlkit
    from rlkit.grading.student_imports import startup_source

    copy_student_rlkit(dest / "rlkit")
    startup = dest / "ipython" / "profile_default" / "startup"
    startup.mkdir(parents=True, exist_ok=True)
    (startup / "00-student-rlkit.py").write_text(startup_source(dest.resolve()), encoding="utf-8")
    return dest


class Grader:
    """Grades submissions of one assignment with one set of options."""

    def __init__(self, assignment: str, options: GradeOptions) -> None:
        self.assignment = assignment
        self.options = options
        self.suite: Suite = hidden_suite(assignment)
        source = SOLUTIONS_DIR / f"{assignment}.ipynb"
        if not source.exists():
            raise FileNotFoundError(f"no assignment {assignment!r}: {source} does not exist.")
        self.template = student_notebook(read_notebook(source), assignment)
        self.budget = budget(assignment, options.budget)
        hidden_source = Path(importlib.import_module(f"rlkit.grading.hidden.{module_name(assignment)}").__file__)
        settings = {k: v for k, v in asdict(options).items() if k not in ("force", "jobs")}
        self.checks_hash = hashlib.sha256(
            (GRADER_VERSION + json.dumps(settings, sort_keys=True) + hidden_source.read_text()).encode()
        ).hexdigest()[:16]
        self._workdir = Path(tempfile.mkdtemp(prefix="rlkit-grade-"))
        self._student_lib = release_rlkit(self._workdir / "lib")
        self.sandbox = sandbox_available()  # how the kernels are kept from the checkout (rlkit.grading.sandbox)

    def close(self) -> None:
        shutil.rmtree(self._workdir, ignore_errors=True)

    # ------------------------------------------------------------------ one submission
    def grade(self, path: Path) -> dict[str, Any]:
        """Grade one submission and return its results record (nothing is written)."""
        t0 = time.monotonic()
        record: dict[str, Any] = {
            "student": student_id(path), "assignment": self.assignment, "submission": path.name,
            "sha256": sha256_of(path), "checks": self.checks_hash, "budget": self.options.budget,
            "max_score": self.suite.points(), "score": 0.0, "status": "ok", "problems": {}, "tests": [],
            "graded_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "sandbox": self.sandbox.describe(),
        }
        try:
            nb_path = find_notebook(path, self.assignment)
            submission = load_submission(nb_path)
        except SubmissionError as exc:
            record.update(status=exc.status, message=exc.message)
            record["tests"] = [asdict(self._ungraded(c, exc.status, exc.message)) for c in self.suite.checks]
            record["seconds"] = time.monotonic() - t0
            return record
        rebuilt = rebuild(self.template, submission)
        problems = dict(rebuilt.problems)
        work = Path(tempfile.mkdtemp(prefix="sub-", dir=self._workdir))
        try:
            if path.is_dir():
                shutil.copytree(path, work / "submission", dirs_exist_ok=True)
            else:
                (work / "submission").mkdir()
            tests = self._execute(work / "submission", rebuilt, problems, t0)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        for t in tests:  # a check that ran out of time or killed the kernel marks the submission too
            if t.status in STATUS_OF_CELL and not any(t.name in p for p in problems.get(t.status, [])):
                problems.setdefault(t.status, []).append(f"check {t.name}: {t.message}")
        record["tests"] = [asdict(t) for t in tests]
        record["score"] = round(sum(t.points for t in tests), 6)
        record["problems"] = problems
        record["status"] = next((p for p in SEVERITY if p in problems), "ok")
        record["seconds"] = time.monotonic() - t0
        return record

    def _ungraded(self, check: Check, status: str, message: str) -> TestResult:
        return TestResult(check.name, check.exercise, check.kind, 0.0, check.points, status, message, 0.0)

    def _kernel_env(self) -> dict[str, str]:
        lib = str(self._student_lib)
        return {"RLKIT_BUDGET": self.options.budget, "NBGRADER_EXECUTION": "autograde", "MPLBACKEND": "Agg",
                "RLKIT_PROGRESS": "0", "PYTHONPATH": lib, "RLKIT_STRICT_CHECKS": "0",
                "OMP_NUM_THREADS": "1", "RLKIT_DATA": str(data_dir()), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
                "IPYTHONDIR": str(self._student_lib / "ipython")}

    def _sandbox_limits(self) -> dict[str, Any]:
        """The kernels' sandbox: besides their work folder and Python, they see the student edition and data/."""
        return {"sandbox": self.sandbox.mechanism, "readable": [self._student_lib, data_dir()]}

    def _run_cells(self, kernel: GradingKernel, cells: list[tuple[str | None, str]], skip: set[int],
                   deadline: float) -> dict[int, CellResult]:
        results: dict[int, CellResult] = {}
        for i, (_, source) in enumerate(cells):
            if i in skip:
                continue
            left = deadline - time.monotonic()
            if left <= 0:
                results[i] = CellResult(status="timeout", error="the submission ran out of time")
                continue
            res = kernel.execute(source, timeout_s=min(self.options.cell_timeout_s, left))
            results[i] = res
            if res.status in ("crashed", "memory") or not kernel.alive():
                return results  # caller restarts and replays
        return results

    def _execute(self, cwd: Path, rebuilt, problems: dict[str, list[str]], t0: float) -> list[TestResult]:
        opts = self.options
        limits = KernelLimits(cell_timeout_s=opts.cell_timeout_s, max_output_bytes=opts.max_output_bytes,
                              memory_mb=opts.memory_mb, env=self._kernel_env(), **self._sandbox_limits())
        deadline = t0 + self.options.submission_timeout_s
        kernel = GradingKernel(cwd, limits)
        kernel.start()
        cell_results: dict[int, CellResult] = {}
        bad: set[int] = set()  # cells that killed the kernel: skipped on replay
        try:
            for _attempt in range(4):
                run = self._run_cells(kernel, rebuilt.cells, bad, deadline)
                cell_results.update(run)
                dead = [i for i, r in run.items() if r.status in ("crashed", "memory")]
                if not dead and kernel.alive():
                    break
                bad.update(dead or [max(run)])
                kernel.restart()
            exercise_errors = self._exercise_errors(rebuilt, cell_results, problems)
            answers = [(gid, source) for gid, source in rebuilt.cells if gid]
            tests = [self._run_check(kernel, c, cwd, exercise_errors, rebuilt.missing, deadline, answers)
                     for c in self.suite.checks]
        finally:
            kernel.shutdown()
        return tests

    def _exercise_errors(self, rebuilt, cell_results: dict[int, CellResult],
                         problems: dict[str, list[str]]) -> dict[str, tuple[str, str]]:
        """Map each exercise to the (status, message) of the error its answer cell raised, and note problems."""
        errors: dict[str, tuple[str, str]] = {}
        for i, res in cell_results.items():
            if res.status == "ok":
                continue
            exercise = rebuilt.cells[i][0]
            if res.status == "error":
                status = "syntax_error" if res.error_type in ("SyntaxError", "IndentationError", "TabError") \
                    else "exception"
                if res.error_type == "NotImplementedError":
                    continue  # an unanswered exercise (or a demo that calls one): its checks say so
            else:
                status = STATUS_OF_CELL[res.status]
            where = f"answer cell {exercise}" if exercise else rebuilt.describe(i)
            problems.setdefault(status, []).append(f"{where}: {res.error_line}")
            if exercise:
                errors.setdefault(exercise, (status, f"{where} raised {res.error_line}"))
        return errors

    def _run_check(self, kernel: GradingKernel, check: Check, cwd: Path, exercise_errors: dict[str, tuple[str, str]],
                   missing: set[str], deadline: float, answers: list[tuple[str, str]] | None = None) -> TestResult:
        t0 = time.monotonic()
        rng = np.random.default_rng(self._check_seed(check))
        probes, verify = check.make(rng, self.budget)
        timeout_s = check.timeout_s or self.options.test_timeout_s
        results: list[ProbeResult] = []
        if probes and all(p.harness is not None for p in probes):
            results = self._run_harness(probes, answers or [], f"{check.exercise}-{check.name}", timeout_s, deadline)
        for k, probe in enumerate(probes if not results else []):
            if not kernel.alive():
                kernel.restart()
            results.append(self._run_probe(kernel, probe, cwd, f"{check.exercise}-{check.name}-{k}",
                                           timeout_s, deadline))
        seconds = time.monotonic() - t0
        prior = exercise_errors.get(check.exercise)
        failed = next((r for r in results if not r.ok), None)
        if check.kind == "unit" and failed is not None:  # any probe, not only the first: its own message
            r = failed
            if check.exercise in missing:
                status, message = "deleted_cells", f"the answer cell {check.exercise} is missing from the notebook."
            elif prior:
                status, message = prior
            elif r.error_type == "NotImplementedError":
                status, message = "not_implemented", "not answered yet (the stub still raises NotImplementedError)."
            elif r.status != "ok":
                status, message = r.status, r.error_line
            else:
                status, message = "exception", f"your code raised {r.error_line}"
            if len(results) > 1 and status not in ("deleted_cells", "not_implemented") and not prior:
                k = results.index(r)
                label = f": {probes[k].label}" if probes[k].label else ""
                message += f" (in call {k + 1} of {len(results)} the check makes{label})"
            return TestResult(check.name, check.exercise, check.kind, 0.0, check.points, status, message, seconds)
        try:
            outcome = verify(results)
        except Exception as exc:  # the answer had a shape verify did not expect
            outcome = Outcome.failed(f"the result could not be checked ({type(exc).__name__}: {exc}).")
        score = float(np.clip(outcome.score, 0.0, 1.0)) if np.isfinite(outcome.score) else 0.0
        status = "passed" if score >= 1.0 else ("partial" if score > 0 else "failed")
        if status == "failed" and prior:
            status = prior[0]
            outcome.message = f"{prior[1]}; {outcome.message}"
        if status == "failed" and all(r.error_type == "NotImplementedError" for r in results):
            status = "not_implemented"
        return TestResult(check.name, check.exercise, check.kind, round(score * check.points, 6), check.points,
                          status, outcome.message, seconds, outcome.details)

    def _run_harness(self, probes: list, answers: list[tuple[str, str]], tag: str, timeout_s: float,
                     deadline: float) -> list[ProbeResult]:
        """Run training probes in fresh kernels holding only the student's pieces (:mod:`rlkit.course.pieces`),
        never in the notebook's kernel: what the notebook defined or patched does not exist there."""
        from rlkit.course.pieces import PieceError, extract_pieces, write_pieces

        harness = probes[0].harness
        locked = [c.source for c in self.template.cells if c.cell_type == "code" and not is_solution(c)]
        try:
            pieces = extract_pieces(locked, answers, harness.pieces)
        except PieceError as exc:
            return [ProbeResult(ok=False, status="exception", error_type="PieceError", error=str(exc))
                    for _ in probes]
        home = Path(tempfile.mkdtemp(prefix=f"harness-{_safe(tag)}-", dir=self._workdir))
        spec = home / "pieces.json"
        write_pieces(pieces, harness.pieces, spec)
        load = (f"globals().update(__import__('rlkit.course.pieces', fromlist=['load_pieces'])"
                f".load_pieces({str(spec)!r}))\n{harness.setup}")

        def train(k: int, probe) -> ProbeResult:
            cwd = home / f"seed-{k}"
            cwd.mkdir()
            limits = KernelLimits(cell_timeout_s=timeout_s, max_output_bytes=self.options.max_output_bytes,
                                  memory_mb=self.options.memory_mb, env=self._kernel_env(),
                                  **self._sandbox_limits())
            kernel = GradingKernel(cwd, limits)
            try:
                kernel.start()
                loaded = kernel.execute(load, timeout_s=min(120.0, max(1.0, deadline - time.monotonic())))
                if loaded.status != "ok":
                    return ProbeResult(ok=False, status=loaded.status if loaded.status != "error" else "exception",
                                       error_type=loaded.error_type or loaded.status, error=loaded.error)
                return self._run_probe(kernel, probe, cwd, f"{tag}-{k}", timeout_s, deadline)
            finally:
                kernel.shutdown()

        try:
            workers = max(1, min(harness.workers, len(probes)))
            with cf.ThreadPoolExecutor(max_workers=workers) as pool:
                return list(pool.map(train, range(len(probes)), probes))
        finally:
            shutil.rmtree(home, ignore_errors=True)

    def _check_seed(self, check: Check) -> int:
        base = self.options.seed if self.options.seed is not None else int.from_bytes(os.urandom(4), "little")
        return int(hashlib.sha256(f"{base}:{check.exercise}:{check.name}".encode()).hexdigest()[:8], 16)

    def _run_probe(self, kernel: GradingKernel, probe, cwd: Path, tag: str, timeout_s: float,
                   deadline: float) -> ProbeResult:
        from rlkit.course.serialize import encode

        # in the kernel's work folder, the one folder its sandbox shows read-write besides its cwd
        io_dir = Path(tempfile.mkdtemp(prefix=f"probe-{_safe(tag)}-", dir=cwd.parent))
        inputs_path, output_path = io_dir / "inputs.json", io_dir / "output.json"
        inputs_path.write_text(json.dumps(encode(probe.inputs)))
        code = (f"__import__('rlkit.course.harness', fromlist=['run_probe']).run_probe("
                f"{probe.code!r}, {str(inputs_path)!r}, {str(output_path)!r}, globals())")
        left = deadline - time.monotonic()
        if left <= 0:
            return ProbeResult(ok=False, status="timeout", error_type="Timeout",
                               error="the submission ran out of time before this check")
        cell = kernel.execute(code, timeout_s=min(timeout_s, left))
        try:
            if cell.status != "ok" or not output_path.exists():
                status = cell.status if cell.status != "ok" else "exception"
                return ProbeResult(ok=False, status=status, error_type=cell.error_type or status,
                                   error=cell.error or "the check produced no result", seconds=cell.seconds)
            if output_path.stat().st_size > MAX_PROBE_BYTES:
                return ProbeResult(ok=False, status="huge_output", error_type="HugeOutput",
                                   error=f"the result is larger than {MAX_PROBE_BYTES // 10**6} MB")
            try:
                record = json.loads(output_path.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError):
                return ProbeResult(ok=False, status="exception", error_type="BadResult", error="unreadable result")
            if record.get("ok"):
                return ProbeResult(ok=True, value=decode(record.get("value")),
                                   seconds=float(record.get("seconds", cell.seconds)))
            return ProbeResult(ok=False, status="exception", error_type=str(record.get("error_type", "")),
                               error=str(record.get("error", "")), where=str(record.get("where", "")),
                               seconds=float(record.get("seconds", cell.seconds)))
        finally:
            shutil.rmtree(io_dir, ignore_errors=True)


def _safe(tag: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in tag)


# ---------------------------------------------------------------------- a batch


def grade_all(assignment: str, submissions: Path, out: Path, options: GradeOptions,
              log=print, shard: Shard | None = None) -> list[dict[str, Any]]:
    """Grade a folder of submissions into ``out`` (results JSON + feedback HTML per student, grades.csv and
    the class summary of :mod:`rlkit.grading.summary`); return the records of the students graded here.

    ``shard`` grades only its slice of the students (:class:`rlkit.grading.batch.Shard`), so that several
    machines can share ``out``. A shard never writes a partial grades.csv: it writes grades.csv and the
    summary only when every student of the folder has results on disk (the last shard to finish), else it
    leaves them to `rlkit grade collect`. ``log`` gets one line per submission with done/total and the ETA,
    then the time per submission (median, max) when any was graded in this run.
    """
    from rlkit.grading.summary import write_class_summary

    class_entries = list_submissions(submissions)
    entries = [e for e in class_entries if shard is None or shard.contains(student_id(e))]
    out.mkdir(parents=True, exist_ok=True)
    results: list[dict[str, Any]] = []
    if entries:
        grader = Grader(assignment, options)
        if grader.sandbox.mechanism == "none":
            log(f"sandbox: {grader.sandbox.describe()}")
        try:
            results = _grade_entries(grader, entries, class_entries, out, log, shard)
        finally:
            grader.close()
    elif shard is not None:
        log(f"shard {shard}: no student of {submissions} falls in this shard")
    class_records = _all_records(out, class_entries)
    if shard is None or len(class_records) == len(class_entries):
        write_class_summary(out, class_records)
        if shard is not None:
            log(f"shard {shard}: all {len(class_entries)} students have results; wrote {out / 'grades.csv'} "
                f"and {out / 'summary.html'}")
    else:
        log(f"shard {shard}: {len(class_records)}/{len(class_entries)} students have results so far; when every "
            f"shard is done, run `rlkit grade collect {out}` for grades.csv and summary.html")
    return results


def _all_records(out: Path, entries: list[Path]) -> list[dict[str, Any]]:
    """The results on disk of the students in ``entries`` (missing or unreadable ones left out)."""
    recs = []
    for entry in entries:
        p = out / student_id(entry) / "results.json"
        if p.exists():
            try:
                recs.append(json.loads(p.read_text()))
            except (OSError, UnicodeDecodeError, json.JSONDecodeError):
                continue
    return recs


def _grade_entries(grader: Grader, entries: list[Path], class_entries: list[Path], out: Path, log,
                   shard: Shard | None) -> list[dict[str, Any]]:
    """Grade ``entries`` (skipping those already graded) in ``options.jobs`` threads, with progress."""
    from rlkit.grading.report import write_feedback, write_grades_csv

    assignment, options = grader.assignment, grader.options
    lock = threading.Lock()

    def result_path(entry: Path) -> Path:
        return out / student_id(entry) / "results.json"

    def done_already(entry: Path) -> dict[str, Any] | None:
        p = result_path(entry)
        if options.force or not p.exists():
            return None
        try:
            rec = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            return None
        same = rec.get("sha256") == sha256_of(entry) and rec.get("checks") == grader.checks_hash
        return rec if same else None

    previous = {entry: done_already(entry) for entry in entries}
    to_grade = [entry for entry in entries if previous[entry] is None]
    progress = BatchProgress(len(entries), len(to_grade), log=log)
    for entry, rec in previous.items():
        if rec is not None:
            progress.skipped(f"{student_id(entry):<24} already graded: {rec['score']:g}/{rec['max_score']:g} "
                             f"({rec['status']})")

    def work(entry: Path) -> dict[str, Any]:
        t0 = time.monotonic()
        try:
            rec = grader.grade(entry)
        except Exception as exc:  # a grader bug must not stop the batch
            rec = {"student": student_id(entry), "assignment": assignment, "score": 0.0,
                   "max_score": grader.suite.points(), "status": "grader_error", "message": repr(exc), "tests": [],
                   "seconds": time.monotonic() - t0, "sandbox": grader.sandbox.describe()}
        atomic_write(result_path(entry), json.dumps(rec, indent=1, sort_keys=True))
        try:
            write_feedback(rec, out / rec["student"] / "feedback.html")
        except Exception as exc:  # a feedback-page bug must not stop the batch either: the grade is on disk
            log(f"  {rec['student']}: feedback.html not written ({type(exc).__name__}: {exc})")
        with lock:
            if shard is None:  # a shard never writes a partial grades.csv over another's
                write_grades_csv(out / "grades.csv", _all_records(out, class_entries))
        progress.graded(f"{rec['student']:<24} {rec['score']:g}/{rec['max_score']:g}  {rec['status']}  "
                        f"({rec.get('seconds', 0):.0f} s)", rec.get("seconds", time.monotonic() - t0))
        return rec

    pool = cf.ThreadPoolExecutor(max_workers=max(1, options.jobs))
    try:
        futures = {entry: pool.submit(work, entry) for entry in to_grade}
        results = [previous[entry] if previous[entry] is not None else futures[entry].result() for entry in entries]
    except BaseException:  # Ctrl-C or a crash: what finished is on disk; a rerun resumes from there
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        pool.shutdown(wait=True)
    progress.close()
    return results
