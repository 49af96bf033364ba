"""Grading a whole class, without grading: shards (`--shard K/N`), batch progress, the class summary and
`rlkit grade collect` on synthetic results records. The sharded grading runs are in test_corpus_batch.py.
"""

import csv
import json
import re
from pathlib import Path

import pytest

from rlkit.cli import main
from rlkit.grading.batch import BatchProgress, Shard, parse_shard, shard_of, timing_line
from rlkit.grading.summary import check_pass_rates, collect, score_histogram, slowest_submissions

ASSIGNMENT = "01_spinning_up_concepts"
PLOTS = ("score histogram", "pass rate per check", "slowest submissions")


# ---------------------------------------------------------------------- shards


def test_shards_partition_any_class_and_never_move_a_student():
    students = [f"student{i:03d}" for i in range(200)] + ["ada", "Ünïcode", "a b"]
    for count in (1, 2, 3, 7):
        shards = [{s for s in students if Shard(k, count).contains(s)} for k in range(1, count + 1)]
        assert set().union(*shards) == set(students)
        assert sum(len(s) for s in shards) == len(students)  # disjoint
        if count > 1:
            assert all(len(s) > 0.5 * len(students) / count for s in shards)  # roughly balanced
    # a function of the id and N only (sha256, not Python's salted hash): the same on every machine and
    # whoever else is in the class, so students added later move nobody
    assert shard_of("untouched", 2) == 2 and shard_of("empty_file", 2) == 1
    assert [shard_of("student007", n) for n in (1, 2, 3, 7)] == [1, 1, 3, 3]


@pytest.mark.parametrize("bad", ["0/2", "3/2", "a/b", "1/0", "2", "", "1/2/3", "-1/2"])
def test_bad_shard_values_give_one_line_naming_the_fix(bad, tmp_path, capsys):
    with pytest.raises(ValueError):
        parse_shard(bad)
    subs = Path(__file__).resolve().parent / "corpus" / ASSIGNMENT
    code = main(["grade", ASSIGNMENT, str(subs), "--out", str(tmp_path / "out"), f"--shard={bad}"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: --shard") and "--shard 1/" in err, err
    assert not (tmp_path / "out").exists()  # nothing graded


def test_good_shard_values_parse():
    assert parse_shard("1/2") == Shard(1, 2)
    assert parse_shard(" 4/4 ") == Shard(4, 4)
    assert str(parse_shard("1/1")) == "1/1"


# ---------------------------------------------------------------------- progress


def test_batch_progress_lines_have_done_total_eta_and_timing():
    lines: list[str] = []
    progress = BatchProgress(total=3, to_grade=2, log=lines.append)
    progress.skipped("old                      already graded: 1/2 (ok)")
    progress.graded("a                        2/2  ok  (3 s)", 3.0)
    progress.graded("b                        0/2  ok  (9 s)", 9.0)
    progress.close()
    assert lines[0].startswith("  [1/3] old") and "ETA" not in lines[0]
    assert lines[1].startswith("  [2/3] a") and re.search(r"ETA \d+:\d\d$", lines[1])
    assert lines[2].startswith("  [3/3] b") and lines[2].endswith("ETA 0:00")
    assert lines[3] == "time per submission: median 6.0 s, max 9.0 s (2 graded in this run)"


def test_on_a_terminal_a_bar_counts_and_lines_print_above_it(monkeypatch, capsys):
    monkeypatch.setenv("RLKIT_PROGRESS", "1")
    progress = BatchProgress(total=2, to_grade=2, log=print, bar=True)
    progress.graded("a  2/2  ok  (1 s)", 1.0)
    assert progress._bar is not None and progress._bar.n == 1
    progress.graded("b  2/2  ok  (3 s)", 3.0)
    progress.close()
    captured = capsys.readouterr()
    assert "[1/2] a" in captured.out and "[2/2] b" in captured.out
    assert "time per submission: median 2.0 s, max 3.0 s" in captured.out
    assert "grading" in captured.err and "2/2" in captured.err  # tqdm's bar, with its own rate and ETA


def test_nothing_graded_prints_no_timing_line():
    lines: list[str] = []
    progress = BatchProgress(total=1, to_grade=0, log=lines.append)
    progress.skipped("x already graded")
    progress.close()
    assert lines == ["  [1/1] x already graded"]
    assert timing_line([]) == "time per submission: none graded in this run"


# ---------------------------------------------------------------------- summary on synthetic records


def _record(student: str, points: dict[str, float], seconds: float, status: str = "ok") -> dict:
    checks = [("ex1", "a", 2.0), ("ex1", "b", 1.0), ("ex2", "c", 3.0)]
    tests = [{"exercise": ex, "name": name, "kind": "unit", "points": points.get(name, 0.0), "max_points": mx,
              "status": "passed" if points.get(name, 0.0) >= mx else "failed", "message": "", "seconds": 0.1}
             for ex, name, mx in checks]
    return {"student": student, "assignment": "01_x", "score": sum(t["points"] for t in tests), "max_score": 6.0,
            "status": status, "problems": {}, "tests": tests, "seconds": seconds}


SYNTHETIC = [
    _record("ann", {"a": 2, "b": 1, "c": 3}, 12.0),
    _record("bob", {"a": 2, "c": 1.5}, 30.0),
    _record("cyd", {"b": 1}, 4.0, status="exception"),
    {"student": "dan", "assignment": "01_x", "score": 0.0, "max_score": 6.0, "status": "empty_file",
     "problems": {}, "tests": [], "seconds": 0.0},
]


def test_summary_numbers_from_synthetic_records():
    rates = {(r.exercise, r.check): r for r in check_pass_rates(SYNTHETIC)}
    assert list(rates) == [("ex1", "a"), ("ex1", "b"), ("ex2", "c")]
    assert (rates["ex1", "a"].full_points, rates["ex1", "a"].students) == (2, 4)
    assert rates["ex1", "b"].pass_rate == 0.5
    assert rates["ex2", "c"].full_points == 1 and rates["ex2", "c"].mean_points == pytest.approx(4.5 / 4)
    bins = score_histogram(SYNTHETIC)
    assert [(lo, hi) for lo, hi, _ in bins] == [(i, i + 1) for i in range(6)]
    assert [n for _, _, n in bins] == [1, 1, 0, 1, 0, 1]  # 0, 1, 3.5 and 6 (the last bin holds the maximum)
    assert [r["student"] for r in slowest_submissions(SYNTHETIC, 2)] == ["bob", "ann"]


def test_collect_writes_grades_csv_and_summary(tmp_path, capsys):
    for rec in SYNTHETIC:
        (tmp_path / rec["student"]).mkdir()
        (tmp_path / rec["student"] / "results.json").write_text(json.dumps(rec))
    (tmp_path / "eve").mkdir()
    (tmp_path / "eve" / "results.json").write_text("{half a fi")  # unreadable: left out
    assert main(["grade", "collect", str(tmp_path)]) == 0
    assert "collected 4 students" in capsys.readouterr().out
    grades = list(csv.DictReader((tmp_path / "grades.csv").open()))
    assert [g["student"] for g in grades] == ["ann", "bob", "cyd", "dan"]
    assert grades[1]["score"] == "3.5" and grades[3]["status"] == "empty_file"
    checks = list(csv.DictReader((tmp_path / "summary_checks.csv").open()))
    assert [(c["exercise"], c["check"], c["pass_rate"]) for c in checks] == [
        ("ex1", "a", "0.500"), ("ex1", "b", "0.500"), ("ex2", "c", "0.250")]
    scores = list(csv.DictReader((tmp_path / "summary_scores.csv").open()))
    assert sum(int(s["students"]) for s in scores) == 4
    slowest = list(csv.DictReader((tmp_path / "summary_slowest.csv").open()))
    assert [s["student"] for s in slowest] == ["bob", "ann", "cyd", "dan"] and slowest[0]["seconds"] == "30.0"
    page = (tmp_path / "summary.html").read_text()
    for alt in PLOTS:
        assert re.search(f"<img alt='{alt}' src='data:image/png;base64,[A-Za-z0-9+/=]{{100,}}'>", page), alt
    assert "href='bob/feedback.html'" in page and "ex2" in page


def test_collect_of_a_missing_folder_is_one_line(tmp_path, capsys):
    assert main(["grade", "collect", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and err.count("\n") == 1
    with pytest.raises(FileNotFoundError):
        collect(tmp_path / "nope")
