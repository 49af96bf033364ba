"""What the grader writes for people: grades.csv (one row per student) and an HTML feedback page each.

Feedback shows each check's points, status and message, and for training checks the student's learning
curves against the reference band from data/. It never contains hidden-check source.
"""

from __future__ import annotations

import csv
import html
import io
from pathlib import Path
from typing import Any

GRADES_COLUMNS = ("student", "assignment", "score", "max_score", "status", "problems", "seconds")


def write_grades_csv(path: Path, records: list[dict[str, Any]]) -> None:
    """nbgrader-like grades.csv, written atomically, sorted by student."""
    from rlkit.grading.runner import atomic_write

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(GRADES_COLUMNS)
    for rec in sorted(records, key=lambda r: r["student"]):
        writer.writerow([rec["student"], rec["assignment"], f"{rec['score']:g}", f"{rec['max_score']:g}",
                         rec["status"], ";".join(sorted(rec.get("problems", {}))), f"{rec.get('seconds', 0):.1f}"])
    atomic_write(path, buf.getvalue())


def _curve_figure(test: dict[str, Any]) -> str:
    """A base64 PNG of a training check's per-seed curves over the reference band ('' when none)."""
    details = test.get("details") or {}
    curves = details.get("curves") or {}
    if not curves:
        return ""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from rlkit.plotting import figure_to_base64, plot_learning_curve, reference_band

    band = None
    if details.get("reference"):
        try:
            from rlkit.data import load_curve

            band = reference_band(load_curve(details["reference"]))
        except (FileNotFoundError, ValueError, KeyError):
            band = None
    fig, ax = plt.subplots(figsize=(6, 3.4))
    series = {f"your seed {s}": (np.asarray(c["x"]), np.asarray(c["y"])) for s, c in curves.items()}
    plot_learning_curve(ax, series, reference=band, xlabel=details.get("x_label", "env steps"),
                        ylabel=details.get("y_label", "return"), title=test["name"])
    if details.get("x_log"):
        ax.set_xscale("log")
    if details.get("threshold") is not None:
        ax.axhline(details["threshold"], color="k", ls=":", lw=1, label="threshold")
        ax.legend(fontsize=7)
    data = figure_to_base64(fig)
    plt.close(fig)
    return data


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
            per_seed = (t.get("details") or {}).get("per_seed_returns") or {}
            png = _curve_figure(t)
            seeds = ", ".join(f"seed {s}: {v:.1f}" for s, v in per_seed.items())
            figures.append(f"<h3>{e(t['name'])}</h3><p>{e(seeds)}</p>"
                           + (f"<img alt='learning curve' src='data:image/png;base64,{png}'>" if png else ""))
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
<p style="color:#666">Graded with budget {e(str(rec.get('budget', '')))} at {e(str(rec.get('graded_at', '')))}.
The band is the reference solution's learning curve over several seeds.</p>
</body></html>
"""


def write_feedback(rec: dict[str, Any], path: Path) -> None:
    """Write one student's feedback page atomically."""
    from rlkit.grading.runner import atomic_write

    atomic_write(path, feedback_html(rec))
