"""Measured wall times of the course notebooks: the one source of every time the course states.

``rlkit course time [NOTEBOOK ...] --budget smoke grade full`` (rlkit/course/timing.py) executes each solution
notebook as nbval does and writes ``data/timings.json`` (registered in ``data/MANIFEST.json``)::

    {"format": 1, "runs": {"02_policy_gradient": {"full": {"seconds": 126.4, "sections": [...], "machine": {...},
                                                          "versions": {...}, "created": "...", ...}}}}

A run's ``seconds`` is the whole notebook, kernel start included; ``sections`` are the cells under each
markdown ``## `` heading (section 0: the cells before the first one), numbered as the headings are counted.

Text states a time through a marker that ``rlkit course build`` fills from the record (in solutions/, in
the README) and ``rlkit course build --check`` verifies::

    {{time 02_policy_gradient full}}               an author writes this; build renders it into
    <!--time 02_policy_gradient full-->2.1 min<!--/time-->
    <!--time 03_ppo full section=7-->not yet measured on the reference machine<!--/time-->

The check fails when a marker states a time the record lacks, when the record has a time the text says is
not yet measured, or when the stated time drifts from the record by more than ``TOLERANCE`` (25 %) or
``TOLERANCE_S`` (30 s), whichever is larger. This module only reads and renders; it imports nothing heavy
(rlkit.budget uses it to derive each budget's ``minutes``).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

TIMINGS = "timings.json"
FORMAT = 1
NOT_MEASURED = "not yet measured on the reference machine"
TOLERANCE = 0.25  # a stated time may be off the record by 25 % ...
TOLERANCE_S = 30.0  # ... or by 30 s, whichever is larger

# "graded": grading one submission (the solution) with `rlkit grade -j 1`, training checks included
_SPEC = r"(?P<notebook>\d\d_[A-Za-z0-9_]+)\s+(?P<budget>smoke|grade|full|graded)(?:\s+section=(?P<section>\d+))?"
PLACEHOLDER = re.compile(r"\{\{time\s+" + _SPEC + r"\s*\}\}")
MARKER = re.compile(r"<!--time\s+" + _SPEC + r"\s*-->(?P<value>.*?)<!--/time-->", re.S)
STATED = re.compile(r"^(?P<n>\d+(?:\.\d+)?) (?P<unit>s|min)$")


def timings_path() -> Path:
    """``data/timings.json`` (under ``$RLKIT_DATA`` when set)."""
    env = os.environ.get("RLKIT_DATA")
    return (Path(env) if env else Path(__file__).resolve().parents[1] / "data") / TIMINGS


def load_record(path: str | Path | None = None) -> dict[str, Any]:
    """The parsed record (``{"format": 1, "runs": {}}`` when there is none yet)."""
    path = Path(path) if path is not None else timings_path()
    if not path.is_file():
        return {"format": FORMAT, "runs": {}}
    record = json.loads(path.read_text(encoding="utf-8"))
    record.setdefault("runs", {})
    return record


def run_of(record: Mapping[str, Any], notebook: str, budget: str) -> Mapping[str, Any] | None:
    """The recorded run of ``notebook`` under ``budget``, or None."""
    return record.get("runs", {}).get(notebook, {}).get(budget)


def recorded_seconds(record: Mapping[str, Any], notebook: str, budget: str,
                     section: int | None = None) -> float | None:
    """Seconds of a whole notebook (kernel start included) or of one section; None when not recorded."""
    run = run_of(record, notebook, budget)
    if run is None:
        return None
    if section is None:
        return float(run["seconds"])
    for sec in run.get("sections", []):
        if int(sec["section"]) == section:
            return float(sec["seconds"])
    return None


def recorded_minutes(notebook: str, budget: str, record: Mapping[str, Any] | None = None) -> float | None:
    """A notebook's recorded wall time in minutes (one decimal, at least 0.1), or None when not measured."""
    seconds = recorded_seconds(load_record() if record is None else record, notebook, budget)
    return None if seconds is None else max(0.1, round(seconds / 60, 1))


def format_seconds(seconds: float) -> str:
    """How the course writes a time: ``45 s`` under 90 s, else ``2.1 min``."""
    if seconds < 90:
        return f"{max(1, round(seconds))} s"
    return f"{seconds / 60:.1f} min"


def parse_stated(text: str) -> float | None:
    """Seconds of a stated time written by :func:`format_seconds` (None when it is not one)."""
    m = STATED.match(text.strip())
    if m is None:
        return None
    return float(m["n"]) * (60.0 if m["unit"] == "min" else 1.0)


def within_tolerance(stated: float, recorded: float) -> bool:
    return abs(stated - recorded) <= max(TOLERANCE * recorded, TOLERANCE_S)


@dataclass(frozen=True)
class Stated:
    """One time the text states: which run (and section) and what it says."""

    notebook: str
    budget: str
    section: int | None
    value: str

    @property
    def spec(self) -> str:
        return f"{self.notebook} {self.budget}" + (f" section={self.section}" if self.section is not None else "")


def _spec(m: re.Match[str]) -> tuple[str, str, int | None]:
    return m["notebook"], m["budget"], int(m["section"]) if m["section"] is not None else None


def rendered(record: Mapping[str, Any], notebook: str, budget: str, section: int | None = None) -> str:
    """What a marker holds for this run: its formatted time, or NOT_MEASURED."""
    seconds = recorded_seconds(record, notebook, budget, section)
    return NOT_MEASURED if seconds is None else format_seconds(seconds)


def marker(record: Mapping[str, Any], notebook: str, budget: str, section: int | None = None) -> str:
    spec = f"{notebook} {budget}" + (f" section={section}" if section is not None else "")
    return f"<!--time {spec}-->{rendered(record, notebook, budget, section)}<!--/time-->"


def render_text(text: str, record: Mapping[str, Any]) -> str:
    """``text`` with every ``{{time ...}}`` placeholder expanded into a marker and every marker's value
    refreshed from ``record``."""
    text = PLACEHOLDER.sub(lambda m: marker(record, *_spec(m)), text)
    return MARKER.sub(lambda m: marker(record, *_spec(m)), text)


def strip_markers(text: str) -> str:
    """The text as it renders: each marker replaced by the value it holds (HTML comments do not show)."""
    return MARKER.sub(lambda m: m["value"], text)


def stated_times(text: str) -> list[Stated]:
    return [Stated(*_spec(m), m["value"]) for m in MARKER.finditer(text)]


def check_text(text: str, record: Mapping[str, Any], where: str,
               headings: Mapping[str, Mapping[int, str | None]] | None = None) -> list[str]:
    """Problems with the times ``text`` states: an unrendered placeholder, a time the record lacks, a
    'not yet measured' the record contradicts, a drift past the tolerance, or (given ``headings``: notebook
    -> section number -> the id of its heading cell now) a section whose heading moved since it was timed."""
    problems = [f"{where}: placeholder {m[0]!r} is not rendered; run `rlkit course build`."
                for m in PLACEHOLDER.finditer(text)]
    for s in stated_times(text):
        seconds = recorded_seconds(record, s.notebook, s.budget, s.section)
        if s.value == NOT_MEASURED:
            if seconds is not None:
                problems.append(f"{where}: says '{s.spec}' is {NOT_MEASURED}, but data/{TIMINGS} has "
                                f"{format_seconds(seconds)}; run `rlkit course build`.")
            continue
        if seconds is None:
            problems.append(f"{where}: states {s.value!r} for '{s.spec}', which data/{TIMINGS} does not hold; "
                            f"measure it (`rlkit course time {s.notebook} --budget {s.budget}`) or run "
                            f"`rlkit course build` to state it as {NOT_MEASURED!r}.")
            continue
        stated = parse_stated(s.value)
        if stated is None:
            problems.append(f"{where}: {s.value!r} for '{s.spec}' is not a time (`45 s`, `2.1 min`); run "
                            "`rlkit course build`.")
        elif not within_tolerance(stated, seconds):
            problems.append(f"{where}: states {s.value} for '{s.spec}', data/{TIMINGS} has "
                            f"{format_seconds(seconds)} (more than {TOLERANCE:.0%} or {TOLERANCE_S:.0f} s off); "
                            "run `rlkit course build`.")
        if s.section is not None and headings is not None and s.notebook in headings:
            run = run_of(record, s.notebook, s.budget) or {}
            timed = {int(x["section"]): x.get("cell_id") for x in run.get("sections", [])}
            now = headings[s.notebook].get(s.section, "missing")
            if now == "missing" or (timed.get(s.section) and now != timed.get(s.section)):
                problems.append(f"{where}: section {s.section} of {s.notebook} is not the section that was "
                                f"timed (its heading moved); re-time it: `rlkit course time {s.notebook} "
                                f"--budget {s.budget}`.")
    return problems
