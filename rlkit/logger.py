"""Scalar logging for training runs: a CSV file always, TensorBoard when installed, history in memory.

``progress.csv`` is *wide*: one row per ``log`` call, a ``step`` column first, then one column per key in
order of first appearance; a row leaves blank the keys it did not log (they read back as NaN). When a new
key shows up, the file is rewritten (atomically) with the union header, so every row always has every
column and any CSV reader (``read_csv`` below, pandas, a spreadsheet) can open it. Opening a directory that
already holds ``progress.csv`` appends to it, so a resumed run continues the same file and history.
"""

from __future__ import annotations

import csv
import math
import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

CSV_NAME = "progress.csv"
STEP = "step"

Listener = Callable[..., Any]


def _format(value: float) -> str:
    """Shortest text that reads back to the same float ('' for NaN, so blanks and NaN agree)."""
    if math.isnan(value):
        return ""
    if value.is_integer() and abs(value) < 2**53:
        return str(int(value))
    return repr(value)


def _parse_column(cells: list[str]) -> np.ndarray:
    """Float array when every non-blank cell is a number (blank -> NaN), else the strings as they are."""
    try:
        return np.array([float(c) if c.strip() != "" else math.nan for c in cells], dtype=np.float64)
    except ValueError:
        return np.array(cells, dtype=str)


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a CSV with a header row into ``{column: array}``; numeric columns become float64 (blank = NaN).

    Used for ``progress.csv`` files and for the reference curves in ``data/``.
    """
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows:
        return {}
    header, body = rows[0], rows[1:]
    body = [r + [""] * (len(header) - len(r)) for r in body if r]
    return {name: _parse_column([r[i] for r in body]) for i, name in enumerate(header)}


def _tensorboard_writer(directory: Path, required: bool) -> Any | None:
    """A ``SummaryWriter`` when torch's TensorBoard support imports; None (or a clear error if required)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as err:
        if required:
            raise ImportError(
                "Logger(tensorboard=True) needs the tensorboard package, which is not installed. "
                "Fix: `pip install tensorboard` (or `pip install -e '.[tensorboard]'`), or pass "
                "tensorboard=None to use it only when installed."
            ) from err
        return None
    return SummaryWriter(log_dir=str(directory))


class Logger:
    """Records ``step -> {key: value}`` scalars to ``directory/progress.csv``, TensorBoard and ``history``.

    ``directory=None`` keeps the history in memory only (handy in tests and quick notebook cells).
    ``tensorboard``: None = write events when TensorBoard is installed, True = required, False = never.
    """

    def __init__(self, directory: str | Path | None, tensorboard: bool | None = None) -> None:
        self.directory = Path(directory) if directory is not None else None
        self.history: dict[str, list[tuple[int, float]]] = {}
        self._columns: list[str] = [STEP]
        self._rows: list[dict[str, str]] = []
        self._file: Any | None = None
        self._writer: Any | None = None
        self._listeners: list[Listener] = []
        self._closed = False
        if self.directory is None:
            if tensorboard:
                raise ValueError("Logger(None, tensorboard=True): TensorBoard needs a directory to write to.")
            return
        self.directory.mkdir(parents=True, exist_ok=True)
        if self.csv_path.exists():
            self._resume()
        else:
            self._rewrite()
        if tensorboard is not False:
            self._writer = _tensorboard_writer(self.directory, required=bool(tensorboard))

    @property
    def csv_path(self) -> Path | None:
        """Where the CSV lives (None for an in-memory logger)."""
        return self.directory / CSV_NAME if self.directory is not None else None

    @property
    def keys(self) -> list[str]:
        """Every key logged so far, in order of first appearance (``step`` not included)."""
        return [c for c in self._columns if c != STEP]

    def subscribe(self, listener: Listener) -> None:
        """Call ``listener(step, **scalars)`` after every ``log`` (how a ``Dashboard`` follows a run)."""
        self._listeners.append(listener)

    def log(self, step: int, **scalars: float) -> None:
        """Record one row of scalars at env step ``step`` (numbers, numpy scalars or 0-d tensors)."""
        if self._closed:
            raise RuntimeError("Logger.log called after close().")
        step = int(step)
        values = {k: float(v) for k, v in scalars.items()}
        for key, value in values.items():
            self.history.setdefault(key, []).append((step, value))
        if self._writer is not None:
            for key, value in values.items():
                self._writer.add_scalar(key, value, step)
        if self.directory is not None:
            row = {STEP: str(step), **{k: _format(v) for k, v in values.items()}}
            self._rows.append(row)
            new_keys = [k for k in values if k not in self._columns]
            if new_keys:
                self._columns.extend(new_keys)
                self._rewrite()
            else:
                self._append(row)
        for listener in self._listeners:
            listener(step, **values)

    def flush(self) -> None:
        """Push buffered CSV and TensorBoard output to disk."""
        if self._file is not None:
            self._file.flush()
        if self._writer is not None:
            self._writer.flush()

    def close(self) -> None:
        """Flush and close the files; the in-memory history stays readable."""
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        self._closed = True

    def __enter__(self) -> Logger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- CSV bookkeeping ---------------------------------------------------------------------------------

    def _resume(self) -> None:
        """Load an existing progress.csv (columns, rows, history) so new rows continue it."""
        assert self.csv_path is not None
        with open(self.csv_path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            header = list(reader.fieldnames or [STEP])
            rows = [{k: (v or "") for k, v in r.items() if k is not None} for r in reader]
        self._columns = [STEP] + [c for c in header if c != STEP]
        self._rows = rows
        for row in rows:
            step = int(float(row[STEP]))
            for key in self.keys:
                cell = row.get(key, "")
                if cell != "":
                    self.history.setdefault(key, []).append((step, float(cell)))
        self._file = open(self.csv_path, "a", newline="", encoding="utf-8")

    def _append(self, row: dict[str, str]) -> None:
        """Add one row at the end of the open file."""
        assert self._file is not None
        csv.writer(self._file).writerow([row.get(c, "") for c in self._columns])
        self._file.flush()

    def _rewrite(self) -> None:
        """Write the whole file with the current (union) header: temp file + rename, never half-written."""
        assert self.directory is not None and self.csv_path is not None
        if self._file is not None:
            self._file.close()
        fd, tmp = tempfile.mkstemp(prefix=".progress.", suffix=".csv", dir=self.directory)
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as f:
            _write_rows(f, self._columns, self._rows)
        os.replace(tmp, self.csv_path)
        self._file = open(self.csv_path, "a", newline="", encoding="utf-8")


def _write_rows(f: Any, columns: list[str], rows: Iterable[dict[str, str]]) -> None:
    """Header plus rows, blanks for missing cells."""
    writer = csv.writer(f)
    writer.writerow(columns)
    for row in rows:
        writer.writerow([row.get(c, "") for c in columns])
