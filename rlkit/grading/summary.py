"""A class summary of a graded folder: `rlkit grade collect DIR/`.

From every ``DIR/STUDENT/results.json`` on disk it writes ``DIR/grades.csv`` and

- ``DIR/summary_checks.csv``: per check (grouped by exercise) the share of students with full points,
- ``DIR/summary_scores.csv``: the score histogram,
- ``DIR/summary_slowest.csv``: the slowest submissions (grading time per submission),
- ``DIR/summary.html``: a self-contained page with the three plots (base64 PNG) and those tables.

Everything is written atomically, so a reader (or another shard) never sees half a file.
"""

from __future__ import annotations

import csv
import html
import io
import json
import math
import statistics
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlkit.atomic import atomic_write_text

SUMMARY_FILES = ("grades.csv", "summary_checks.csv", "summary_scores.csv", "summary_slowest.csv", "summary.html")
SLOWEST_SHOWN = 15


@dataclass(frozen=True)
class CheckPassRate:
    """How one check went over the class: ``full_points`` of ``students`` got all its points."""

    exercise: str
    check: str
    kind: str
    max_points: float
    students: int
    full_points: int
    mean_points: float

    @property
    def pass_rate(self) -> float:
        """Share of students with full points (0 when there are no students)."""
        return self.full_points / self.students if self.students else 0.0


def load_records(out: Path) -> list[dict[str, Any]]:
    """Every readable ``out/STUDENT/results.json``, sorted by student (unreadable or partial files skipped)."""
    records = []
    for path in sorted(Path(out).glob("*/results.json")):
        try:
            rec = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue
        if isinstance(rec, dict) and "student" in rec:
            records.append(rec)
    return sorted(records, key=lambda r: r["student"])


def check_pass_rates(records: list[dict[str, Any]]) -> list[CheckPassRate]:
    """Per check, in the assignment's order (exercise by exercise), the students with full points.

    Every student counts in every check's denominator: one whose submission could not be graded (or lists
    no such check) did not get its points.
    """
    order: dict[tuple[str, str], dict[str, Any]] = {}
    for rec in records:
        for t in rec.get("tests", []):
            order.setdefault((t["exercise"], t["name"]), t)
    exercises = list(dict.fromkeys(exercise for exercise, _ in order))
    keys = sorted(order, key=lambda k: exercises.index(k[0]))  # stable: check order within an exercise kept
    rates = []
    for exercise, name in keys:
        first = order[(exercise, name)]
        points = []
        full = 0
        for rec in records:
            t = next((t for t in rec.get("tests", []) if t["exercise"] == exercise and t["name"] == name), None)
            got = float(t["points"]) if t else 0.0
            points.append(got)
            full += bool(t) and got >= float(t["max_points"]) - 1e-9
        rates.append(CheckPassRate(exercise, name, str(first.get("kind", "")), float(first["max_points"]),
                                   len(records), full, statistics.fmean(points) if points else 0.0))
    return rates


def score_histogram(records: list[dict[str, Any]]) -> list[tuple[float, float, int]]:
    """``(low, high, students)`` bins of whole-point width from 0 to the maximum score (at most 20 bins;
    each bin holds ``low <= score < high``, the last one also ``score == high``)."""
    max_score = max((float(r.get("max_score", 0)) for r in records), default=0.0)
    if max_score <= 0:
        return [(0.0, 1.0, len(records))] if records else []
    width = max(1, math.ceil(max_score / 20))
    n_bins = math.ceil(max_score / width)
    bins = []
    for i in range(n_bins):
        low, high = float(i * width), float((i + 1) * width)
        last = i == n_bins - 1
        count = sum(1 for r in records
                    if low <= float(r["score"]) < high or (last and float(r["score"]) >= high))
        bins.append((low, high, count))
    return bins


def slowest_submissions(records: list[dict[str, Any]], n: int = SLOWEST_SHOWN) -> list[dict[str, Any]]:
    """The ``n`` records that took longest to grade, slowest first."""
    return sorted(records, key=lambda r: (-float(r.get("seconds", 0.0)), r["student"]))[:n]


def _csv_text(header: tuple[str, ...], rows: list[list[Any]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def checks_csv(rates: list[CheckPassRate]) -> str:
    """summary_checks.csv: one row per check."""
    return _csv_text(("exercise", "check", "kind", "max_points", "students", "full_points", "pass_rate",
                      "mean_points"),
                     [[r.exercise, r.check, r.kind, f"{r.max_points:g}", r.students, r.full_points,
                       f"{r.pass_rate:.3f}", f"{r.mean_points:.3f}"] for r in rates])


def scores_csv(bins: list[tuple[float, float, int]]) -> str:
    """summary_scores.csv: the score histogram."""
    return _csv_text(("score_from", "score_to", "students"), [[f"{lo:g}", f"{hi:g}", n] for lo, hi, n in bins])


def slowest_csv(records: list[dict[str, Any]]) -> str:
    """summary_slowest.csv: the slowest submissions."""
    return _csv_text(("student", "seconds", "status", "score", "max_score"),
                     [[r["student"], f"{float(r.get('seconds', 0.0)):.1f}", r.get("status", ""),
                       f"{float(r['score']):g}", f"{float(r.get('max_score', 0)):g}"] for r in records])


# ---------------------------------------------------------------------- plots


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def histogram_png(bins: list[tuple[float, float, int]], max_score: float) -> str:
    """The score histogram as base64 PNG."""
    from rlkit.plotting import figure_to_base64

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.2))
    if bins:
        ax.bar([lo for lo, _, _ in bins], [n for _, _, n in bins], width=[hi - lo for lo, hi, _ in bins],
               align="edge", color="#4c72b0", edgecolor="white")
    ax.set_xlim(0, max(max_score, bins[-1][1] if bins else 1))
    ax.set_xlabel("score (points)")
    ax.set_ylabel("students")
    ax.set_title("Score histogram")
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.grid(True, axis="y", alpha=0.3)
    data = figure_to_base64(fig)
    plt.close(fig)
    return data


def pass_rates_png(rates: list[CheckPassRate]) -> str:
    """Per-check pass rates as horizontal bars, one colour per exercise, in assignment order, as base64 PNG."""
    from rlkit.plotting import figure_to_base64

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 0.8 + 0.28 * max(1, len(rates))))
    exercises = list(dict.fromkeys(r.exercise for r in rates))
    colors = plt.get_cmap("tab10")
    ys = list(range(len(rates)))[::-1]
    ax.barh(ys, [100 * r.pass_rate for r in rates],
            color=[colors(exercises.index(r.exercise) % 10) for r in rates])
    ax.set_yticks(ys, [f"{r.exercise} · {r.check}" for r in rates], fontsize=7)
    ax.set_xlim(0, 100)
    ax.set_xlabel("students with full points (%)")
    ax.set_title("Pass rate per check, by exercise")
    ax.grid(True, axis="x", alpha=0.3)
    data = figure_to_base64(fig)
    plt.close(fig)
    return data


def slowest_png(records: list[dict[str, Any]]) -> str:
    """Grading time of the slowest submissions as horizontal bars, slowest on top, as base64 PNG."""
    from rlkit.plotting import figure_to_base64

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 0.8 + 0.28 * max(1, len(records))))
    ys = list(range(len(records)))[::-1]
    ax.barh(ys, [float(r.get("seconds", 0.0)) for r in records], color="#dd8452")
    ax.set_yticks(ys, [f"{r['student']} ({r.get('status', '')})" for r in records], fontsize=7)
    ax.set_xlabel("seconds to grade")
    ax.set_title("Slowest submissions")
    ax.grid(True, axis="x", alpha=0.3)
    data = figure_to_base64(fig)
    plt.close(fig)
    return data


# ---------------------------------------------------------------------- the page


def summary_html(records: list[dict[str, Any]]) -> str:
    """The class summary page: counts, score statistics, the three plots and their tables (self-contained)."""
    from rlkit.grading.report import STATUS_COLOR

    e = html.escape
    rates = check_pass_rates(records)
    bins = score_histogram(records)
    slowest = slowest_submissions(records)
    assignments = sorted({str(r.get("assignment", "")) for r in records})
    max_score = max((float(r.get("max_score", 0)) for r in records), default=0.0)
    scores = [float(r["score"]) for r in records]
    seconds = [float(r.get("seconds", 0.0)) for r in records]
    statuses = Counter(str(r.get("status", "")) for r in records)
    stats = (f"mean {statistics.fmean(scores):.1f}, median {statistics.median(scores):g} of {max_score:g} "
             f"points; grading time median {statistics.median(seconds):.1f} s, max {max(seconds):.1f} s, "
             f"total {sum(seconds) / 60:.1f} min" if records else "no results yet")
    status_rows = "".join(f"<tr><td>{e(s)}</td><td>{n}</td></tr>" for s, n in sorted(statuses.items()))
    check_rows = "".join(
        f"<tr><td>{e(r.exercise)}</td><td>{e(r.check)}</td><td>{e(r.kind)}</td><td>{r.max_points:g}</td>"
        f"<td>{r.full_points} / {r.students}</td><td>{100 * r.pass_rate:.0f}%</td><td>{r.mean_points:.2f}</td></tr>"
        for r in rates)
    slow_rows = "".join(
        f"<tr><td><a href='{e(r['student'])}/feedback.html'>{e(r['student'])}</a></td>"
        f"<td>{float(r.get('seconds', 0.0)):.1f} s</td>"
        f"<td style='color:{STATUS_COLOR['passed'] if r.get('status') == 'ok' else '#cf222e'}'>"
        f"{e(str(r.get('status', '')))}</td><td>{float(r['score']):g} / {float(r.get('max_score', 0)):g}</td></tr>"
        for r in slowest)
    plots = ""
    if records:
        plots = (f"<h2>Score histogram</h2><img alt='score histogram' "
                 f"src='data:image/png;base64,{histogram_png(bins, max_score)}'>"
                 f"<h2>Pass rate per check</h2><img alt='pass rate per check' "
                 f"src='data:image/png;base64,{pass_rates_png(rates)}'>"
                 f"<table><tr><th>exercise</th><th>check</th><th>kind</th><th>points</th><th>full points</th>"
                 f"<th>pass rate</th><th>mean points</th></tr>{check_rows}</table>"
                 f"<h2>Slowest submissions</h2><img alt='slowest submissions' "
                 f"src='data:image/png;base64,{slowest_png(slowest)}'>"
                 f"<table><tr><th>student</th><th>time</th><th>status</th><th>score</th></tr>{slow_rows}</table>")
    title = f"{', '.join(assignments) or 'grading'}: class summary"
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>{e(title)}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}td,th{{border-bottom:1px solid #ddd;
padding:4px 8px;text-align:left;vertical-align:top}}table{{border-collapse:collapse}}img{{max-width:100%}}</style>
</head><body>
<h1>{e(title)}</h1>
<p><b>{len(records)}</b> students: {e(stats)}.</p>
<table><tr><th>status</th><th>students</th></tr>{status_rows}</table>
{plots}
<p style="color:#666">Per-student results: <code>STUDENT/results.json</code> and <code>STUDENT/feedback.html</code>;
grades in <code>grades.csv</code>.</p>
</body></html>
"""


def write_class_summary(out: Path, records: list[dict[str, Any]]) -> list[Path]:
    """Write grades.csv, the summary CSVs and summary.html for ``records`` into ``out``; the paths written."""
    from rlkit.grading.report import write_grades_csv

    out = Path(out)
    write_grades_csv(out / "grades.csv", records)
    atomic_write_text(out / "summary_checks.csv", checks_csv(check_pass_rates(records)))
    atomic_write_text(out / "summary_scores.csv", scores_csv(score_histogram(records)))
    atomic_write_text(out / "summary_slowest.csv", slowest_csv(slowest_submissions(records)))
    atomic_write_text(out / "summary.html", summary_html(records))
    return [out / name for name in SUMMARY_FILES]


def collect(out: Path) -> list[Path]:
    """`rlkit grade collect DIR/`: grades.csv and the class summary from every results.json under ``out``."""
    out = Path(out)
    if not out.is_dir():
        raise FileNotFoundError(f"{out} is not a results folder (the --out of `rlkit grade`).")
    return write_class_summary(out, load_records(out))
