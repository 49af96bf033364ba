"""Batch grading helpers: shards of a class (`--shard K/N`) and the progress of a batch (done/total, ETA).

A shard is a stable slice of the students: a student belongs to shard ``sha256(student id) mod N + 1``,
whatever machine computes it and whichever other students are in the folder, so students added later never
move the others between shards. Hashing balances large classes; a class of a handful may leave a shard empty.
"""

from __future__ import annotations

import hashlib
import statistics
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Shard:
    """The ``index``-th (1-based) of ``count`` slices of a class."""

    index: int
    count: int

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"

    def contains(self, student: str) -> bool:
        """True when ``student`` (a student id) is graded by this shard."""
        return shard_of(student, self.count) == self.index


def shard_of(student: str, count: int) -> int:
    """The shard (1..count) a student id belongs to: a hash of the id, the same on every machine."""
    digest = hashlib.sha256(student.encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "big") % count + 1


def parse_shard(text: str) -> Shard:
    """``"K/N"`` as a :class:`Shard`; a ValueError whose message names the fix otherwise."""
    index_text, _, count_text = text.strip().partition("/")
    try:
        index, count = int(index_text), int(count_text)
    except ValueError:
        raise ValueError(f"--shard {text!r} is not K/N: give two whole numbers, 1 <= K <= N, "
                         f"e.g. --shard 1/4 ... --shard 4/4 on 4 machines") from None
    if count < 1:
        raise ValueError(f"--shard {text}: N (the number of shards) must be at least 1, e.g. --shard 1/4")
    if not 1 <= index <= count:
        raise ValueError(f"--shard {text}: K must be between 1 and {count}: --shard 1/{count} ... "
                         f"--shard {count}/{count}")
    return Shard(index, count)


def format_duration(seconds: float) -> str:
    """``H:MM:SS`` (``M:SS`` under an hour)."""
    seconds = max(0, round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def timing_line(seconds: list[float]) -> str:
    """The end-of-batch line: time per submission (median, max) over the submissions graded in this run."""
    if not seconds:
        return "time per submission: none graded in this run"
    return (f"time per submission: median {statistics.median(seconds):.1f} s, max {max(seconds):.1f} s "
            f"({len(seconds)} graded in this run)")


def _console_bar_wanted() -> bool:
    from rlkit.progress import enabled

    return enabled() and sys.stderr.isatty()


class BatchProgress:
    """Progress of one batch: ``[done/total]`` and an ETA on each submission's line, and a tqdm bar on a tty.

    ``total`` counts every submission of the batch (shard); ``to_grade`` those that will really be graded
    (already-graded ones are skipped in no time and are left out of the ETA and of the timing line). The
    ETA is the wall time per graded submission so far times the submissions left, so parallel jobs count.
    With ``RLKIT_PROGRESS=0``, when stderr is not a terminal or when ``log`` is not ``print`` (a caller
    collecting lines), there is no bar: each line carries done/total and the ETA.
    """

    def __init__(self, total: int, to_grade: int, log: Callable[[str], None] = print,
                 bar: bool | None = None) -> None:
        self.total = total
        self.to_grade = to_grade
        self.done = 0
        self.graded_seconds: list[float] = []
        self._log = log
        self._lock = threading.Lock()
        self._t0 = time.monotonic()
        show_bar = (log is print and _console_bar_wanted()) if bar is None else bar
        self._bar = None
        if show_bar and to_grade:
            from rlkit.progress import progress

            self._bar = progress(to_grade, desc="grading", unit="submission")

    def eta_seconds(self) -> float | None:
        """Seconds left for the submissions still to grade (None before the first one is graded)."""
        graded = len(self.graded_seconds)
        if not graded:
            return None
        return (time.monotonic() - self._t0) / graded * (self.to_grade - graded)

    def _emit(self, line: str) -> None:
        if self._bar is not None and self._log is print:
            self._bar.write(line)
        else:
            self._log(line)

    def skipped(self, message: str) -> None:
        """Count an already-graded submission (no ETA change) and log ``message`` for it."""
        with self._lock:
            self.done += 1
            self._emit(f"  [{self.done}/{self.total}] {message}")

    def graded(self, message: str, seconds: float) -> None:
        """Count a submission graded in ``seconds`` and log ``message`` with done/total and the ETA."""
        with self._lock:
            self.done += 1
            self.graded_seconds.append(float(seconds))
            eta = self.eta_seconds()
            self._emit(f"  [{self.done}/{self.total}] {message}  ETA {format_duration(eta or 0)}")
            if self._bar is not None:
                self._bar.update(1)

    def close(self) -> None:
        """Close the bar, then log the time per submission when any was graded in this run."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self.graded_seconds:
            self._emit(timing_line(self.graded_seconds))
