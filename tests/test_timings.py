"""Stated times come from data/timings.json: rendering the markers, `course build --check` on drift and on a
missing record (synthetic records, nothing executed), and per-section timing of a tiny notebook run for real."""

import json

import pytest
from nbformat import v4

from rlkit import timings
from rlkit.course.build import build
from rlkit.course.notebook import read_notebook, write_notebook
from rlkit.course.timing import resolve_notebooks, section_of_cells, section_starts, time_notebook, write_run
from rlkit.timings import NOT_MEASURED, check_text, render_text, strip_markers


def record(seconds=126.0, sections=None, notebook="02_policy_gradient", budget="full"):
    secs = [{"section": n, "title": f"{n}.", "cell_id": f"h{n}", "seconds": s} for n, s in (sections or {}).items()]
    return {"format": 1, "runs": {notebook: {budget: {"seconds": seconds, "sections": secs}}}}


def test_format_and_parse_round_trip():
    assert timings.format_seconds(45.4) == "45 s" and timings.format_seconds(0.2) == "1 s"
    assert timings.format_seconds(126.0) == "2.1 min" and timings.format_seconds(780) == "13.0 min"
    for s in (3, 45, 89, 95, 126, 780):
        assert abs(timings.parse_stated(timings.format_seconds(s)) - s) <= 3
    assert timings.parse_stated("about 3½ minutes") is None


def test_placeholder_renders_into_a_marker_and_students_read_the_value():
    rec = record(126.0, {5: 14.2})
    text = "full: {{time 02_policy_gradient full}}; section 5: {{time 02_policy_gradient full section=5}}; " \
           "03: {{time 03_ppo full}}."
    out = render_text(text, rec)
    assert out == ("full: <!--time 02_policy_gradient full-->2.1 min<!--/time-->; section 5: "
                   "<!--time 02_policy_gradient full section=5-->14 s<!--/time-->; "
                   f"03: <!--time 03_ppo full-->{NOT_MEASURED}<!--/time-->.")
    assert render_text(out, rec) == out  # idempotent
    assert strip_markers(out) == f"full: 2.1 min; section 5: 14 s; 03: {NOT_MEASURED}."
    # a new measurement refreshes the value between the markers
    assert "2.5 min" in render_text(out, record(150.0, {5: 14.2}))
    assert check_text(out, rec, "x") == []


def test_check_fails_on_drift_beyond_the_tolerance():
    stated = "<!--time 02_policy_gradient full-->2.0 min<!--/time-->"
    assert check_text(stated, record(100.0), "x") == []  # 120 s vs 100 s: within 30 s
    assert check_text(stated, record(150.0), "x") == []  # 120 s vs 150 s: within 30 s (25 % would be 37.5 s)
    problems = check_text(stated, record(200.0), "cell 0")  # 120 s vs 200 s: more than 25 % (50 s)
    assert len(problems) == 1 and "2.0 min" in problems[0] and "3.3 min" in problems[0] and "cell 0" in problems[0]
    long = "<!--time 02_policy_gradient full-->10.0 min<!--/time-->"
    assert check_text(long, record(700.0), "x") == []  # 600 vs 700: within 25 % (175 s)
    assert check_text(long, record(900.0), "x")  # 600 vs 900: 300 s off
    assert check_text("<!--time 02_policy_gradient full-->about 2 minutes<!--/time-->", record(120.0), "x")


def test_check_fails_on_a_time_the_record_lacks_or_contradicts():
    empty = {"format": 1, "runs": {}}
    stated = "<!--time 03_ppo full-->13.0 min<!--/time-->"
    problems = check_text(stated, empty, "03_ppo.ipynb cell 0")
    assert len(problems) == 1 and "does not hold" in problems[0] and "rlkit course time 03_ppo --budget full" \
        in problems[0]
    missing_section = "<!--time 02_policy_gradient full section=9-->14 s<!--/time-->"
    assert check_text(missing_section, record(126.0, {5: 14.0}), "x")
    honest = f"<!--time 03_ppo full-->{NOT_MEASURED}<!--/time-->"
    assert check_text(honest, empty, "x") == []
    stale = f"<!--time 02_policy_gradient full-->{NOT_MEASURED}<!--/time-->"
    assert "does" not in check_text(stale, record(126.0), "x")[0] and check_text(stale, record(126.0), "x")
    assert "not rendered" in check_text("{{time 02_policy_gradient full}}", record(), "x")[0]


def test_check_fails_when_a_timed_section_moved():
    stated = "<!--time 02_policy_gradient full section=5-->14 s<!--/time-->"
    rec = record(126.0, {5: 14.0})
    assert check_text(stated, rec, "x", {"02_policy_gradient": {5: "h5"}}) == []
    assert "moved" in check_text(stated, rec, "x", {"02_policy_gradient": {5: "other"}})[0]
    assert "moved" in check_text(stated, rec, "x", {"02_policy_gradient": {4: "h4"}})[0]


def _tiny_solution(path, markdown):
    nb = v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.cells = [v4.new_markdown_cell(markdown, id="t-001"), v4.new_code_cell("x = 1", id="t-002")]
    write_notebook(nb, path)


def test_build_renders_solutions_and_readme_and_check_verifies(tmp_path):
    sol, out = tmp_path / "solutions", tmp_path / "notebooks"
    sol.mkdir()
    _tiny_solution(sol / "02_policy_gradient.ipynb", "# 02\n\nWall time: {{time 02_policy_gradient full}}; "
                   "03: {{time 03_ppo full}}.")
    readme = tmp_path / "README.md"
    readme.write_text("| 02 | {{time 02_policy_gradient full}} |\n", encoding="utf-8")
    rec = record(126.0)
    kw = {"suites": lambda name: None, "texts": [readme]}
    unrefreshed = build(sol, out, record=rec, **kw)  # build() alone never rewrites its sources
    assert unrefreshed.problems and all("not rendered" in p for p in unrefreshed.problems)
    assert "{{time" in readme.read_text(encoding="utf-8")
    report = build(sol, out, record=rec, refresh=True, **kw)
    assert report.problems == []
    source = read_notebook(sol / "02_policy_gradient.ipynb").cells[0].source
    assert source == (f"# 02\n\nWall time: <!--time 02_policy_gradient full-->2.1 min<!--/time-->; "
                      f"03: <!--time 03_ppo full-->{NOT_MEASURED}<!--/time-->.")
    assert read_notebook(out / "02_policy_gradient.ipynb").cells[0].source == source  # markers render invisibly
    assert readme.read_text(encoding="utf-8") == "| 02 | <!--time 02_policy_gradient full-->2.1 min<!--/time--> |\n"
    assert build(sol, out, check=True, record=rec, **kw).problems == []
    assert build(sol, out, check=True, record=record(140.0), **kw).problems == []  # within the tolerance
    drift = build(sol, out, check=True, record=record(300.0), **kw).problems
    assert len(drift) == 2 and any("README.md" in p for p in drift) and any("02_policy_gradient.ipynb cell 0" in p
                                                                              for p in drift)
    missing = build(sol, out, check=True, record={"format": 1, "runs": {}}, **kw).problems
    assert len(missing) == 2 and all("does not hold" in p for p in missing)
    contradicted = build(sol, out, check=True, record={"runs": {**record(126.0)["runs"],
                                                                  **record(500.0, notebook="03_ppo")["runs"]}}, **kw)
    assert len(contradicted.problems) == 1 and NOT_MEASURED in contradicted.problems[0]


def test_sections_are_the_cells_under_each_level_two_heading():
    nb = v4.new_notebook()
    nb.cells = [v4.new_markdown_cell("# title"), v4.new_code_cell("0"), v4.new_markdown_cell("## 1. one", id="s1"),
                v4.new_code_cell("1"), v4.new_markdown_cell("### sub"), v4.new_code_cell("1b"),
                v4.new_markdown_cell("text\n\n## 2. two\nmore", id="s2"), v4.new_code_cell("2")]
    assert section_of_cells(nb) == [0, 0, 1, 1, 1, 1, 2, 2]
    assert section_starts(nb) == {0: ("(before the first ## heading)", None), 1: ("1. one", "s1"), 2: ("2. two", "s2")}


def test_resolve_notebooks_by_name_or_number(tmp_path):
    for name in ("00_setup", "03_ppo"):
        _tiny_solution(tmp_path / f"{name}.ipynb", "# x")
    assert [p.stem for p in resolve_notebooks(["03", "00_setup"], tmp_path)] == ["03_ppo", "00_setup"]
    assert len(resolve_notebooks([], tmp_path)) == 2
    with pytest.raises(KeyError):
        resolve_notebooks(["04"], tmp_path)


def test_time_notebook_records_each_section_executed_for_real(tmp_path, monkeypatch):
    monkeypatch.setenv("RLKIT_DATA", str(tmp_path / "data"))
    nb = v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.cells = [
        v4.new_code_cell("import os, time", id="c0"),
        v4.new_markdown_cell("## 1. Quick", id="h1"),
        v4.new_code_cell("x = 1 + 1", id="c1"),
        v4.new_markdown_cell("## 2. Slow", id="h2"),
        v4.new_code_cell("time.sleep(1.5)", id="c2"),
        v4.new_code_cell("assert os.environ['RLKIT_BUDGET'] == 'smoke' and os.environ['MPLBACKEND'] == 'Agg'\n"
                         "assert os.environ['RLKIT_PROGRESS'] == '0'", id="c3"),
    ]
    path = tmp_path / "99_tiny.ipynb"
    write_notebook(nb, path)
    run = time_notebook(path, "smoke", cell_timeout=60)
    by = {s["section"]: s for s in run["sections"]}
    assert set(by) == {0, 1, 2} and by[2]["title"] == "2. Slow" and by[2]["cell_id"] == "h2"
    assert 1.5 <= by[2]["seconds"] < 10 and by[1]["seconds"] < 1.0
    assert run["seconds"] >= run["cells_seconds"] >= by[2]["seconds"]
    assert [c["id"] for c in run["cells"]] == ["c0", "c1", "c2", "c3"]
    assert run["machine"]["cores"] >= 1 and run["machine"]["cpu"] and "torch" in run["versions"]
    written = write_run("99_tiny", "smoke", run, "rlkit course time 99_tiny --budget smoke")
    saved = json.loads(written.read_text(encoding="utf-8"))
    assert saved["runs"]["99_tiny"]["smoke"]["seconds"] == run["seconds"]
    manifest = json.loads((tmp_path / "data" / "MANIFEST.json").read_text(encoding="utf-8"))
    assert manifest["timings.json"]["provenance"]["command"] == "rlkit course time 99_tiny --budget smoke"
    assert timings.recorded_seconds(timings.load_record(), "99_tiny", "smoke", section=2) == by[2]["seconds"]
    assert timings.recorded_minutes("99_tiny", "smoke") >= 0.1
