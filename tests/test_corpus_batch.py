"""Grading a whole class over shards: `rlkit grade ... --shard 1/2`, `--shard 2/2`, then `rlkit grade collect`
give the grades of one unsharded run, with done/total, ETA and the time per submission printed.

Only cheap submissions of tests/corpus/01_spinning_up_concepts: a mutant graded in full (partial points,
so the fixed seed matters; about 16 s), the untouched notebook (a few seconds) and files rejected before any
kernel starts.
"""

import re
import shutil
from pathlib import Path

import pytest

from rlkit.cli import main
from rlkit.grading.batch import shard_of
from rlkit.grading.runner import GradeOptions, grade_all
from rlkit.grading.summary import collect, load_records

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "corpus" / "01_spinning_up_concepts"
ASSIGNMENT = "01_spinning_up_concepts"
OPTIONS = dict(seed=3, jobs=2, cell_timeout_s=10, test_timeout_s=20, memory_mb=3000)
CHEAP = ("mutant_sign.ipynb", "untouched.ipynb", "empty_file.ipynb", "not_a_notebook.ipynb", "binary.ipynb",
         "script.py", "malformed_json.ipynb")
PLOTS = ("score histogram", "pass rate per check", "slowest submissions")


# ---------------------------------------------------------------------- a real (small) class


@pytest.fixture(scope="module")
def small_class(tmp_path_factory):
    subs = tmp_path_factory.mktemp("class") / "subs"
    subs.mkdir()
    for name in CHEAP:
        shutil.copy(CORPUS / name, subs / name)
    out = tmp_path_factory.mktemp("unsharded")
    lines: list[str] = []
    records = grade_all(ASSIGNMENT, subs, out, GradeOptions(**OPTIONS), log=lines.append)
    return {"subs": subs, "out": out, "records": records, "log": lines}


def test_unsharded_run_prints_progress_timing_and_writes_the_summary(small_class):
    lines, n = small_class["log"], len(CHEAP)
    per_submission = [line for line in lines if line.startswith("  [")]
    assert len(per_submission) == n and all("ETA" in line for line in per_submission)
    assert {re.match(r"  \[(\d+)/(\d+)\]", line).groups() for line in per_submission} == {
        (str(k), str(n)) for k in range(1, n + 1)}
    assert re.fullmatch(rf"time per submission: median \d+\.\d s, max \d+\.\d s \({n} graded in this run\)",
                        lines[-1]), lines[-1]
    out = small_class["out"]
    page = (out / "summary.html").read_text()
    assert all(f"alt='{alt}'" in page for alt in PLOTS)
    # collect reproduces the run's own grades.csv byte for byte
    before = (out / "grades.csv").read_bytes()
    collect(out)
    assert (out / "grades.csv").read_bytes() == before
    # a rerun grades nothing: no timing line (already-graded submissions do not count)
    again: list[str] = []
    grade_all(ASSIGNMENT, small_class["subs"], out, GradeOptions(**OPTIONS), log=again.append)
    assert len(again) == n and all("already graded" in line for line in again)


def test_two_shards_then_collect_give_the_unsharded_grades(small_class, tmp_path, capsys):
    subs, out = small_class["subs"], tmp_path / "sharded"
    cli = ["grade", ASSIGNMENT, str(subs), "--out", str(out), "--seed", "3", "-j", "2", "--cell-timeout", "10",
           "--test-timeout", "20", "--memory-mb", "3000"]
    students = {Path(name).stem for name in CHEAP}
    first = {s for s in students if shard_of(s, 2) == 1}
    assert first and first != students  # both shards have work

    assert main([*cli, "--shard", "1/2"]) == 0
    printed = capsys.readouterr().out
    assert {p.parent.name for p in out.glob("*/results.json")} == first
    assert not (out / "grades.csv").exists()  # a shard never writes a partial grades.csv
    assert f"rlkit grade collect {out}" in printed and f"[{len(first)}/{len(first)}]" in printed

    assert main([*cli, "--shard", "2/2"]) == 0
    printed = capsys.readouterr().out
    assert {p.parent.name for p in out.glob("*/results.json")} == students  # union = all, shards disjoint
    assert "time per submission: median" in printed
    assert (out / "grades.csv").exists()  # the last shard to finish sees everyone and writes it
    (out / "grades.csv").unlink()
    (out / "summary.html").unlink()

    assert main(["grade", "collect", str(out)]) == 0
    sharded = (out / "grades.csv").read_text()
    unsharded = (small_class["out"] / "grades.csv").read_text()
    assert sharded == unsharded  # byte for byte: grades.csv holds grades only
    assert "\nmutant_sign,01_spinning_up_concepts,26,28,ok," in sharded  # partial points, the same in both runs
    assert len(sharded.splitlines()) == len(CHEAP) + 1
    assert all(f"alt='{alt}'" in (out / "summary.html").read_text() for alt in PLOTS)
    assert [r["student"] for r in load_records(out)] == sorted(students)
