"""What a student sees: feedback that draws the band its caption promises, shows the grader's own per-seed
evaluation beside the training curves, names cells as the student finds them, and reports edited locked cells.

All cheap: synthetic results records, small synthetic notebooks, no kernel.
"""

from __future__ import annotations

import html

import nbformat
import numpy as np
import pytest
from matplotlib.figure import Figure

from rlkit.course.notebook import check_cell_meta, locked_cell_meta, solution_cell_meta
from rlkit.grading.report import _draw_curves, feedback_html
from rlkit.grading.sanitize import cell_place, rebuild
from rlkit.plotting import band_from_reference, reference_spec

BAND_TEXT = "reference solution's learning curve"
VERDICT_TEXT = "The verdict uses the grader's numbers, not the curve."


# ---------------------------------------------------------------------- reference bands


@pytest.fixture
def data(tmp_path, monkeypatch):
    """A data/ of its own with one registered reference file holding a return and a success-rate column."""
    from rlkit.data import write_curve

    monkeypatch.setenv("RLKIT_DATA", str(tmp_path))
    rows = [{"seed": s, "env_steps": x, "wall_s": x / 1000, "eval_return": 100.0 * x / 4000 + s,
             "success_rate": min(1.0, x / 3000)} for s in (0, 1, 2) for x in (0, 1000, 2000, 3000, 4000)]
    write_curve("curves/ref.csv", rows, {"command": "test"})
    return tmp_path


def test_reference_spec_names_the_file_and_the_column():
    assert reference_spec("curves/ppo_CartPole-v1.csv") == ("curves/ppo_CartPole-v1.csv", "eval_return")
    assert reference_spec("curves/x.csv:success_rate") == ("curves/x.csv", "success_rate")
    assert reference_spec({"file": "curves/x.csv", "y": "nail_depth"}) == ("curves/x.csv", "nail_depth")


def test_band_is_built_from_the_named_column(data):
    returns = band_from_reference("curves/ref.csv")
    success = band_from_reference("curves/ref.csv:success_rate")
    assert returns.high.max() > 50
    assert 0.0 <= success.low.min() and success.high.max() == pytest.approx(1.0)
    with pytest.raises(KeyError):
        band_from_reference("curves/ref.csv:no_such_column")


def test_the_08_training_check_names_a_success_rate_band():
    """08's y is the success rate: its reference must band the success_rate column of the registered file."""
    from rlkit.budget import budget
    from rlkit.course.exercise import ProbeResult
    from rlkit.grading.hidden.nb08_reward_design_hammer import SUITE

    check = next(c for c in SUITE.checks if c.kind == "training")
    probes, verify = check.make(np.random.default_rng(0), budget("08_reward_design_hammer", "grade"))
    stub = [ProbeResult(ok=False, status="exception", error_type="NotImplementedError", error="x") for _ in probes]
    details = verify(stub).details
    assert reference_spec(details["reference"])[1] == "success_rate"
    band = band_from_reference(details["reference"])
    assert 0.0 <= band.low.min() <= band.high.max() <= 1.0


def _record(reference, curves, scores, y_label="success rate", threshold=0.8):
    test = {"name": "ppo_hammer", "exercise": "ex5_run_hammer", "kind": "training", "points": 2.5,
            "max_points": 5, "status": "partial", "message": "1/2 seeds reach", "seconds": 12.0,
            "details": {"per_seed_returns": scores, "curves": curves, "reference": reference,
                        "threshold": threshold, "x_label": "env steps", "y_label": y_label}}
    return {"student": "s", "assignment": "08_reward_design_hammer", "score": 2.5, "max_score": 5, "status": "ok",
            "problems": {}, "tests": [test], "budget": "grade", "graded_at": "now"}


CURVES = {"7": {"x": [0, 1000, 2000], "y": [0.0, 0.5, 1.0]}, "9": {"x": [0, 1000, 2000, 2500], "y": [0, 0, 0.2, 0.4]}}
SCORES = {"7": 0.9, "9": 0.3}


def _drawn(rec):
    ax = Figure().subplots()
    shown = _draw_curves(ax, rec["tests"][0])
    return ax, shown


def test_band_drawn_and_promised_when_the_check_names_a_reference(data):
    rec = _record("curves/ref.csv:success_rate", CURVES, SCORES)
    ax, shown = _drawn(rec)
    assert shown["band"] and shown["band"].startswith("reference (3 seeds")
    fills = [c for c in ax.collections if c.get_label() == shown["band"]]
    assert len(fills) == 1
    band_y = np.concatenate([p.vertices[:, 1] for p in fills[0].get_paths()])
    assert 0.0 <= band_y.min() and band_y.max() <= 1.0  # the success-rate column, not the return
    page = html.unescape(feedback_html(rec))
    assert BAND_TEXT in page and VERDICT_TEXT in page


def test_no_band_no_promise_without_a_reference(data):
    for reference in (None, "curves/missing.csv"):  # none named, or one that cannot be read
        rec = _record(reference, CURVES, SCORES, y_label="tracking score %", threshold=80)
        ax, shown = _drawn(rec)
        assert shown["band"] is None and not ax.collections
        page = html.unescape(feedback_html(rec))
        assert "band" not in page and VERDICT_TEXT in page
        assert "data:image/png;base64," in page


def test_grader_markers_sit_at_each_curves_last_x(data):
    rec = _record("curves/ref.csv:success_rate", CURVES, {"7": 0.9, "9": float("nan")})
    ax, shown = _drawn(rec)
    assert shown["graded"] == ["7"]  # a seed the grader could not evaluate gets no marker
    markers = [ln for ln in ax.get_lines() if ln.get_label() == "_grader"]
    assert len(markers) == 1
    assert (markers[0].get_xdata()[0], markers[0].get_ydata()[0]) == (2000, 0.9)  # the curve ends at 1.0
    seed_line = next(ln for ln in ax.get_lines() if ln.get_label() == "your seed 7")
    assert markers[0].get_color() == seed_line.get_color()
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend.count("grader's evaluation") == 1 and "_grader" not in legend
    page = html.unescape(feedback_html(rec))
    assert "grader's evaluation of your trained policies: seed 7: 0.9, seed 9: nan" in page
    assert "diamond" in page


def test_failed_training_shows_numbers_but_no_figure():
    rec = _record(None, {}, {"7": float("nan")})
    page = html.unescape(feedback_html(rec))
    assert "data:image/png" not in page and "band" not in page and "seed 7: nan" in page


# ---------------------------------------------------------------------- notebooks: edited cells, cell names


def _code(source, meta=None, cell_id=None):
    cell = nbformat.v4.new_code_cell(source)
    if meta is not None:
        cell.metadata["nbgrader"] = meta
    if cell_id:
        cell.id = cell_id
    return cell


def _template():
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell("# Lab"),
        _code("import numpy as np", locked_cell_meta("setup"), "c-setup"),
        _code("def f(x):\n    raise NotImplementedError", solution_cell_meta("ex1_f"), "c-ex1"),
        _code('check("ex1_f")', check_cell_meta("ex1_f_check", 1), "c-ex1-check"),
        nbformat.v4.new_markdown_cell("Now a demo."),
        _code("demo = f(3)\nprint(demo)", None, "c-demo"),
        _code("def g(x):\n    raise NotImplementedError", solution_cell_meta("ex2_g"), "c-ex2"),
    ]
    return nb


def _submission():
    import copy

    nb = copy.deepcopy(_template())
    nb.cells[2].source = "def f(x):\n    return x"
    nb.cells[6].source = "def g(x):\n    return -x"
    return nb


def test_untouched_locked_cells_are_no_problem():
    sub = _submission()
    sub.cells[5].source = "demo = f(3)   \nprint(demo)\n\n"  # trailing blanks are no edit
    assert rebuild(_template(), sub).problems == {}


def test_an_edited_check_cell_is_reported_and_the_templates_runs():
    sub = _submission()
    sub.cells[3].source = 'print("PASS")'
    out = rebuild(_template(), sub)
    assert list(out.problems) == ["edited_cells"]
    (note,) = out.problems["edited_cells"]
    assert note.startswith("code cell 3 (after exercise ex1_f, starting 'print(\"PASS\")')"), note
    assert "check(\"ex1_f\")" in note and "not run" in note
    assert (None, 'check("ex1_f")') in out.cells and (None, 'print("PASS")') not in out.cells


def test_an_edited_demo_cell_without_metadata_is_reported_too():
    sub = _submission()
    sub.cells[5].source = "demo = f(4)"
    out = rebuild(_template(), sub)
    assert out.problems["edited_cells"][0].startswith("code cell 4 (after exercise ex1_f, starting 'demo = f(4)')")
    assert (None, "demo = f(3)\nprint(demo)") in out.cells


def test_edited_cells_is_listed_but_never_worse_than_edited_metadata():
    from rlkit.grading.runner import SEVERITY

    assert SEVERITY[-1] == "edited_cells"
    sub = _submission()
    sub.cells[3].source = 'print("PASS")'
    sub.cells[3].metadata["nbgrader"]["points"] = 100
    problems = rebuild(_template(), sub).problems
    assert set(problems) == {"edited_metadata", "edited_cells"}
    assert next(p for p in SEVERITY if p in problems) == "edited_metadata"
    assert problems["edited_metadata"][0].startswith("code cell 3 (after exercise ex1_f")


def test_cells_are_named_as_the_student_counts_them():
    sub = _submission()
    sub.cells.insert(4, _code("x = 1 / 0", None, "mine"))  # added after the check cell of ex1
    sub.cells.insert(0, _code("print('first')", None, "top1"))
    sub.cells.insert(1, _code("print('second')", None, "top2"))
    out = rebuild(_template(), sub)
    assert out.problems == {}
    assert [src for _, src in out.cells][:2] == ["print('first')", "print('second')"]  # their order kept
    assert out.where == [
        "code cell 1, one you added (before the first exercise, starting \"print('first')\")",
        "code cell 2, one you added (before the first exercise, starting \"print('second')\")",
        "code cell 3 (before the first exercise, starting 'import numpy as np')",
        "answer cell ex1_f",
        "code cell 5 (after exercise ex1_f, starting 'check(\"ex1_f\")')",
        "code cell 6, one you added (after exercise ex1_f, starting 'x = 1 / 0')",
        "code cell 7 (after exercise ex1_f, starting 'demo = f(3)')",
        "answer cell ex2_g",
    ]
    assert len(out.where) == len(out.cells)


def test_a_deleted_locked_cell_is_named_from_the_template():
    sub = _submission()
    del sub.cells[5]  # the demo cell: the template's runs
    out = rebuild(_template(), sub)
    i = out.cells.index((None, "demo = f(3)\nprint(demo)"))
    assert out.describe(i) == ("a code cell missing from your notebook (the template's was used) "
                               "(after exercise ex1_f, starting 'demo = f(3)')")


def test_the_graders_error_messages_use_those_names():
    from rlkit.grading.kernel import CellResult
    from rlkit.grading.runner import Grader

    sub = _submission()
    sub.cells.insert(4, _code("x = 1 / 0", None, "mine"))
    out = rebuild(_template(), sub)
    i = next(k for k, (_, src) in enumerate(out.cells) if src == "x = 1 / 0")
    problems: dict[str, list[str]] = {}
    bad = CellResult(status="error", error_type="ZeroDivisionError", error="division by zero")
    Grader._exercise_errors(None, out, {i: bad, 1: CellResult()}, problems)
    assert problems == {"exception": ["code cell 4, one you added (after exercise ex1_f, starting 'x = 1 / 0'): "
                                      "ZeroDivisionError: division by zero"]}


def test_cell_place_wording():
    assert cell_place(14, "ex3_weights", "\n\nscripted_mine = scripted_table(WEIGHTS)\n") == (
        "code cell 14 (after exercise ex3_weights, starting 'scripted_mine = scripted_table(WEIGHTS)')")
    long = cell_place(2, None, "y = " + "1 + " * 40)
    assert long.endswith("...')") and len(long) < 120
