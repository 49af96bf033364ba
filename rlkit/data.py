"""The ``data/`` registry: reference files with checksums and provenance, listed in ``data/MANIFEST.json``.

Each manifest entry maps a path relative to the data directory to ``{"sha256", "bytes", "provenance"}``,
where provenance records how the file was made (``command``, ``seeds``, ``versions``, ``machine``,
``created``, ``notes``) so anyone can regenerate it. The manifest is written atomically with sorted keys
and a fixed layout, so registering the same files twice gives the same bytes (clean diffs).
"""

from __future__ import annotations

import csv
import datetime as _dt
import hashlib
import json
import os
import platform
import sys
from collections.abc import Iterable, Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from rlkit.atomic import atomic_open, atomic_write_text

DATA_DIR = Path(os.environ.get("RLKIT_DATA") or Path(__file__).resolve().parents[1] / "data")
MANIFEST = "MANIFEST.json"
PROVENANCE_KEYS = ("command", "seeds", "versions", "machine", "created", "notes")


class DataError(ValueError):
    """A data file that is unregistered, or whose checksum no longer matches MANIFEST.json."""


def data_dir() -> Path:
    """The data directory now: ``$RLKIT_DATA`` when set (read on every call), else the repo's ``data/``."""
    env = os.environ.get("RLKIT_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1] / "data"


def _key(name: str | Path) -> str:
    """Manifest key for a file: its POSIX path relative to the data directory."""
    path = Path(name)
    root = data_dir().resolve()
    if not path.is_absolute() and not (root / path).exists() and path.exists():
        path = path.resolve()  # a path relative to the working directory, e.g. data/x.csv from the repo root
    if path.is_absolute():
        try:
            path = path.resolve().relative_to(root)
        except ValueError as err:
            raise ValueError(f"{path} is outside the data directory {root}") from err
    key = path.as_posix()
    if key.startswith("../") or key == MANIFEST:
        raise ValueError(f"{name!r} is not a data file under {root}")
    return key


def manifest() -> dict[str, Any]:
    """The parsed MANIFEST.json ({} when there is none yet)."""
    path = data_dir() / MANIFEST
    if not path.exists():
        return {}
    return json.loads(path.read_text(encoding="utf-8"))


def _write_manifest(entries: Mapping[str, Any]) -> None:
    """Write MANIFEST.json atomically (temp file + rename), sorted keys, 2-space indent, final newline."""
    root = data_dir()
    root.mkdir(parents=True, exist_ok=True)
    text = json.dumps(entries, indent=2, sort_keys=True, ensure_ascii=False) + "\n"
    atomic_write_text(root / MANIFEST, text)


def _sha256(path: Path) -> str:
    """Hex SHA-256 of a file, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _regenerate_hint(key: str) -> str:
    """How to remake a file, from its provenance command (or how to register one)."""
    entry = manifest().get(key)
    if entry is None:
        return (f"It is not listed in {data_dir() / MANIFEST} either; create it and record it with "
                "rlkit.data.register(path, provenance) or rlkit.data.write_curve(...).")
    command = entry.get("provenance", {}).get("command", "")
    return f"Regenerate it with: {command}" if command else "Its manifest entry has no provenance command."


def data_path(name: str | Path) -> Path:
    """Absolute path of a data file; a missing file raises FileNotFoundError saying how to regenerate it."""
    key = _key(name)
    path = data_dir() / key
    if not path.is_file():
        raise FileNotFoundError(f"data file {key!r} not found at {path}. {_regenerate_hint(key)}")
    return path


def verify(name: str | Path) -> None:
    """Check a file's size and SHA-256 against MANIFEST.json; a DataError naming the file if they differ."""
    key = _key(name)
    path = data_path(key)
    entry = manifest().get(key)
    if entry is None:
        raise DataError(f"data file {key!r} is not registered in {data_dir() / MANIFEST}; record it with "
                        "rlkit.data.register(path, provenance).")
    actual = _sha256(path)
    size = path.stat().st_size
    if actual != entry["sha256"] or size != entry["bytes"]:
        raise DataError(
            f"data file {key!r} does not match MANIFEST.json: sha256 {actual[:12]}... ({size} bytes), "
            f"expected {entry['sha256'][:12]}... ({entry['bytes']} bytes). It was changed or corrupted; "
            f"restore it (git checkout -- data/{key}) or regenerate it. {_regenerate_hint(key)}"
        )


def versions() -> dict[str, str]:
    """Versions of what decides the numbers: python, torch, numpy, gymnasium, mujoco."""
    out = {"python": platform.python_version()}
    for dist in ("torch", "numpy", "gymnasium", "mujoco"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def machine() -> str:
    """A one-line description of this machine, e.g. ``Linux 6.8.0 x86_64, 2 CPUs``."""
    return f"{platform.system()} {platform.release()} {platform.machine()}, {os.cpu_count() or 1} CPUs"


def _full_provenance(provenance: Mapping[str, Any]) -> dict[str, Any]:
    """Provenance with every standard key: ``command`` required, the others default to this run's values."""
    prov = dict(provenance)
    if not str(prov.get("command", "")).strip():
        raise ValueError("provenance needs a 'command' that regenerates the file")
    prov.setdefault("seeds", [])
    prov["seeds"] = [int(s) for s in prov["seeds"]]
    prov.setdefault("versions", versions())
    prov.setdefault("machine", machine())
    prov.setdefault("created", _dt.date.today().isoformat())
    prov.setdefault("notes", "")
    return prov


def register(path: str | Path, provenance: Mapping[str, Any]) -> None:
    """Record a file under the data directory in MANIFEST.json with its sha256, size and provenance."""
    key = _key(path)
    file = data_dir() / key
    if not file.is_file():
        raise FileNotFoundError(f"cannot register {key!r}: no file at {file}")
    entries = manifest()
    entries[key] = {"sha256": _sha256(file), "bytes": file.stat().st_size,
                    "provenance": _full_provenance(provenance)}
    _write_manifest(entries)


def load_curve(name: str | Path) -> dict[str, np.ndarray]:
    """A registered CSV's columns as arrays (numeric columns as float64), after verifying its checksum."""
    from rlkit.logger import read_csv

    verify(name)
    return read_csv(data_path(name))


def seed_runs(curve: Mapping[str, np.ndarray]) -> dict[int, dict[str, np.ndarray]]:
    """A multi-seed curve split by its ``seed`` column: ``{seed: {column: that seed's rows}}``, seeds ascending,
    each seed's rows in file order (how every table of the notebooks reads a curve of 3 seeds)."""
    if "seed" not in curve:
        raise ValueError(f"seed_runs: the curve has no 'seed' column (columns: {sorted(curve)}); "
                         "pass a curve written by `rlkit curves` or data.history_rows")
    seeds = np.asarray(curve["seed"])
    return {int(s): {k: np.asarray(v)[seeds == s] for k, v in curve.items()} for s in np.unique(seeds)}


def _cell(value: Any) -> str:
    """Deterministic CSV text for a value: integers as integers, floats by shortest round-trip repr."""
    if isinstance(value, (bool, np.bool_)):
        return str(int(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


def history_rows(history: Mapping[str, Sequence[Any]], seed: int) -> list[dict[str, Any]]:
    """A run's evaluation history as curve rows for :func:`write_curve`: one per evaluation, the seed first."""
    return [{"seed": seed, "env_steps": int(step), **{k: history[k][i] for k in history if k != "env_steps"}}
            for i, step in enumerate(history["env_steps"])]


def write_curve(name: str | Path, rows: Iterable[Mapping[str, Any]], provenance: Mapping[str, Any]) -> Path:
    """Write rows (dicts, e.g. seed/env_steps/wall_s/eval_return) as a CSV under data/ and register it."""
    rows = list(rows)
    if not rows:
        raise ValueError("write_curve: no rows")
    columns: list[str] = []
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    key = _key(name)
    path = data_dir() / key
    with atomic_open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_cell(row[c]) if c in row else "" for c in columns])
    register(key, provenance)
    return path


def verify_all() -> list[str]:
    """Verify every file in MANIFEST.json; one message per missing or mismatched file ([] = all good)."""
    problems = []
    for key in sorted(manifest()):
        try:
            verify(key)
        except (DataError, FileNotFoundError) as exc:
            problems.append(str(exc))
    return problems


if __name__ == "__main__":  # `python -m rlkit.data` checks every registered file
    failures = verify_all()
    print("\n".join(failures) or f"all {len(manifest())} data files match {data_dir() / MANIFEST}")
    sys.exit(1 if failures else 0)
