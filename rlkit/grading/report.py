"""What the grader writes for people: grades.csv (one row per student) and an HTML feedback page each.

Feedback shows each check's points, status and message, and for training checks the student's learning
curves, each ending in the grader's own evaluation of that seed, against the reference band from data/ when
the check names one. It never contains hidden-check source.
"""

from __future__ import annotations

import csv
import html
import io
from pathlib import Path
from typing import Any

# grades only: the same grades give the same bytes, however the class was split over machines (time per
# submission is in results.json and summary_slowest.csv)
GRADES_COLUMNS = ("student", "assignment", "score", "max_score", "status", "problems")


def write_grades_csv(path: Path, records: list[dict[str, Any]]) -> None:
    """nbgrader-like grades.csv, written atomically, sorted by student."""
    from rlkit.grading.runner import atomic_write

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(GRADES_COLUMNS)
    for rec in sorted(records, key=lambda r: r["student"]):
        writer.writerow([rec["student"], rec["assignment"], f"{rec['score']:g}", f"{rec['max_score']:g}",
                         rec["status"], ";".join(sorted(rec.get("problems", {})))])
    atomic_write(path, buf.getvalue())


def _fmt(value: Any) -> str:
    """A per-seed score for people: 4 significant digits (0.85, 487.2, 1000), nan when it is missing."""
    try:
        return f"{float(value):.4g}"
    except (TypeError, ValueError):
        return "nan"


def _reference_of(details: dict[str, Any]):
    """The reference band a training check's details name (see :func:`rlkit.plotting.reference_spec`), or None
    when they name none or it cannot be built (missing file, checksum mismatch, no such column)."""
    if not details.get("reference"):
        return None
    from rlkit.plotting import band_from_reference

    try:
        return band_from_reference(details["reference"])
    except (FileNotFoundError, ValueError, KeyError, TypeError):
        return None


def _draw_curves(ax: Any, test: dict[str, Any]) -> dict[str, Any]:
    """Draw a training check's per-seed curves on ``ax``: the reference band when the details name one, each
    seed's training-evaluation curve, and at its last x a marker with the grader's own evaluation of that
    seed's policy (``per_seed_returns``). Returns what was drawn: ``band`` (its label or None), ``graded``
    (seeds with a grader marker), so that the caption promises only what the figure shows."""
    import numpy as np

    from rlkit.plotting import plot_learning_curve

    details = test.get("details") or {}
    curves = details.get("curves") or {}
    band = _reference_of(details)
    series = {f"your seed {s}": (np.asarray(c["x"], dtype=float), np.asarray(c["y"], dtype=float))
              for s, c in curves.items()}
    plot_learning_curve(ax, series, reference=band, xlabel=details.get("x_label", "env steps"),
                        ylabel=details.get("y_label", "return"), title=test["name"])
    lines = ax.get_lines()[-len(series):] if series else []
    scores = details.get("per_seed_returns") or {}
    graded = []
    for (seed, (xs, _)), line in zip(zip(curves, series.values()), lines):
        score = scores.get(seed)
        if score is None or not len(xs) or not np.isfinite(float(score)):
            continue
        ax.plot([xs[-1]], [float(score)], marker="D", markersize=7, linestyle="none", color=line.get_color(),
                markeredgecolor="k", label="_grader")
        graded.append(seed)
    if graded:  # one legend entry for all seeds' markers
        ax.plot([], [], marker="D", markersize=7, linestyle="none", color="0.6", markeredgecolor="k",
                label="grader's evaluation")
    if details.get("x_log"):
        ax.set_xscale("log")
    else:
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))  # 2e5 steps, not 6-digit labels that collide
    if not details.get("x_log") and band is not None and series:  # a longer reference: keep the curves readable
        spans = [(float(xs.min()), float(xs.max())) for xs, _ in series.values() if len(xs)]
        left, right = min((a for a, _ in spans), default=0.0), max((b for _, b in spans), default=0.0)
        if right > left and band.x[-1] > 1.5 * right:
            pad = 0.05 * (right - left)
            ax.set_xlim(left - pad, right + pad)
    if details.get("threshold") is not None:
        ax.axhline(details["threshold"], color="k", ls=":", lw=1, label="threshold")
    handles, labels = ax.get_legend_handles_labels()
    keep = [(h, lab) for h, lab in zip(handles, labels) if not lab.startswith("_")]
    if keep:
        ax.legend(*zip(*keep), fontsize=7)
    return {"band": band.label if band is not None else None, "graded": graded}


def _curve_figure(test: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """A base64 PNG of :func:`_draw_curves`'s figure and what it shows (``('', {})`` when there is no curve)."""
    if not (test.get("details") or {}).get("curves"):
        return "", {}
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rlkit.plotting import figure_to_base64

    fig, ax = plt.subplots(figsize=(6, 3.4))
    try:
        shown = _draw_curves(ax, test)
        data = figure_to_base64(fig)
    finally:
        plt.close(fig)
    return data, shown


def _training_section(t: dict[str, Any]) -> str:
    """A training check's figure with a caption that says what it shows, and the grader's per-seed numbers."""
    e = html.escape
    per_seed = (t.get("details") or {}).get("per_seed_returns") or {}
    png, shown = _curve_figure(t)
    seeds = ", ".join(f"seed {s}: {_fmt(v)}" for s, v in per_seed.items())
    parts = [f"<h3>{e(t['name'])}</h3>"]
    if seeds:
        parts.append(f"<p>The grader's evaluation of your trained policies: {e(seeds)}.</p>")
    if png:
        parts.append(f"<img alt='learning curve' src='data:image/png;base64,{png}'>")
        caption = ["Each line is the training evaluation logged while your code trained, one per seed."]
        if shown.get("graded"):
            caption.append("The diamond at a line's end is the grader's evaluation of that seed's trained policy, "
                           "on episodes the grader chose.")
        if shown.get("band"):
            caption.append(f"The grey band is the reference solution's learning curve over several seeds "
                           f"({shown['band']}; dashed: its median).")
        parts.append(f"<p style='color:#666'>{e(' '.join(caption))}</p>")
    if per_seed:
        parts.append("<p style='color:#666'>The verdict uses the grader's numbers, not the curve.</p>")
    return "".join(parts)


STATUS_COLOR = {"passed": "#1a7f37", "partial": "#9a6700"}


def feedback_html(rec: dict[str, Any]) -> str:
    """The feedback page of one student."""
    e = html.escape
    rows, figures = [], []
    for t in rec.get("tests", []):
        color = STATUS_COLOR.get(t["status"], "#cf222e")
        rows.append(f"<tr><td>{e(t['exercise'])}</td><td>{e(t['name'])}</td><td>{t['points']:g} / "
                    f"{t['max_points']:g}</td><td style='color:{color}'>{e(t['status'])}</td>"
                    f"<td>{e(t['message'])}</td><td>{t['seconds']:.1f} s</td></tr>")
        if t.get("kind") == "training":
            figures.append(_training_section(t))
    problems = "".join(f"<li><b>{e(k)}</b>: {e('; '.join(v))}</li>" for k, v in rec.get("problems", {}).items())
    message = f"<p>{e(rec['message'])}</p>" if rec.get("message") else ""
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>{e(rec['assignment'])}: {e(rec['student'])}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}td,th{{border-bottom:1px solid #ddd;
padding:4px 8px;text-align:left;vertical-align:top}}td:last-child{{white-space:nowrap}}
table{{border-collapse:collapse}}</style></head><body>
<h1>{e(rec['assignment'])}</h1>
<p>Student <b>{e(rec['student'])}</b>: <b>{rec['score']:g} / {rec['max_score']:g}</b> points, status
<b>{e(rec['status'])}</b>.</p>{message}
{f'<h2>Problems found</h2><ul>{problems}</ul>' if problems else ''}
<h2>Checks</h2>
<table><tr><th>exercise</th><th>check</th><th>points</th><th>status</th><th>message</th><th>time</th></tr>
{''.join(rows)}</table>
{'<h2>Training checks</h2>' + ''.join(figures) if figures else ''}
<p style="color:#666">Graded with budget {e(str(rec.get('budget', '')))} at {e(str(rec.get('graded_at', '')))}.</p>
</body></html>
"""


def write_feedback(rec: dict[str, Any], path: Path) -> None:
    """Write one student's feedback page atomically."""
    from rlkit.grading.runner import atomic_write

    atomic_write(path, feedback_html(rec))
