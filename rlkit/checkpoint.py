"""Atomic, resumable training checkpoints: weights, optimizer moments, normalizers and RNG state in one file.

A checkpoint is written to a temporary file in the same directory, fsynced and then renamed over the target
(``os.replace``), so a run killed mid-write leaves the previous checkpoint intact. Everything stored is
loadable with ``torch.load(weights_only=True)``: a checkpoint can never execute code when opened.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.optim import Optimizer

from rlkit.atomic import atomic_open
from rlkit.seeding import generator_state, rng_state, set_generator_state, set_rng_state

__all__ = [
    "CHECKPOINT_FORMAT",
    "CheckpointError",
    "Checkpointer",
    "UnreadableCheckpointError",
    "checkpoint_path",
    "latest_checkpoint",
    "load_checkpoint",
    "save_checkpoint",
    "start_stage_from",
]

CHECKPOINT_FORMAT = "rlkit-checkpoint"
CHECKPOINT_VERSION = 1
_NAME_RE = re.compile(r"^ckpt_(\d+)\.pt$")


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable, not an rlkit checkpoint, or doesn't fit the objects given."""


class UnreadableCheckpointError(CheckpointError):
    """The file exists but cannot be used at all (truncated, corrupt, foreign or too new)."""


def checkpoint_path(directory: str | os.PathLike[str], step: int) -> Path:
    """The file name ``Checkpointer`` uses for ``step`` (zero-padded so names sort by step)."""
    return Path(directory) / f"ckpt_{int(step):010d}.pt"


def _check_safe(value: Any, where: str) -> None:
    """Raise TypeError unless ``value`` is made only of types ``torch.load(weights_only=True)`` accepts."""
    if value is None or isinstance(value, (bool, int, float, str, torch.Tensor, torch.Size)):
        return
    if isinstance(value, Mapping):
        for k, v in value.items():
            _check_safe(k, f"{where} key")
            _check_safe(v, f"{where}[{k!r}]")
        return
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_safe(v, f"{where}[{i}]")
        return
    hint = (
        " (convert it with torch.as_tensor(...) or .tolist())"
        if isinstance(value, (np.ndarray, np.generic))
        else ""
    )
    raise TypeError(
        f"{where} has type {type(value).__name__}, which a weights_only checkpoint cannot hold{hint}; "
        "use tensors, numbers, strings, None, lists, tuples and dicts"
    )


def _atomic_torch_save(obj: Any, path: Path) -> None:
    """``torch.save`` to a temp file beside ``path``, fsync, then atomically rename it to ``path``."""
    with atomic_open(path, "wb") as f:
        torch.save(obj, f)


def start_stage_from(checkpoint: str | Path, directory: str | Path) -> Path:
    """Copy ``checkpoint`` into ``directory`` under the checkpointer's name, marked not finished, so a run given
    that directory resumes from it as the next stage of a curriculum (same nets, normalizers, RNG and history),
    also when the checkpoint is the final one of a run that ended."""
    payload = _read(Path(checkpoint))  # weights only, and a clear error for a missing or foreign file
    payload["extra"] = {**payload.get("extra", {}), "finished": False}
    path = checkpoint_path(Path(directory), int(payload["step"]))
    path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_torch_save(payload, path)
    return path


def save_checkpoint(
    path: str | os.PathLike[str],
    *,
    step: int,
    models: Mapping[str, nn.Module],
    optimizers: Mapping[str, Optimizer] | None = None,
    normalizers: Mapping[str, Any] | None = None,
    extra: Mapping[str, Any] | None = None,
    generators: Mapping[str, np.random.Generator] | None = None,
) -> Path:
    """Atomically write models, optimizers, normalizers, numpy Generators, ``extra`` and global RNG state.

    ``normalizers`` holds objects with ``state_dict()``/``load_state_dict()`` (RunningMeanStd, RewardScaler);
    ``extra`` must be weights_only-safe (numbers, strings, tensors, lists, dicts). Returns the path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    extra = dict(extra or {})
    _check_safe(extra, "extra")
    payload = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "step": int(step),
        "models": {name: m.state_dict() for name, m in models.items()},
        "specs": {name: m.spec for name, m in models.items() if isinstance(getattr(m, "spec", None), dict)},
        "optimizers": {name: o.state_dict() for name, o in (optimizers or {}).items()},
        "normalizers": {name: n.state_dict() for name, n in (normalizers or {}).items()},
        "generators": {name: generator_state(g) for name, g in (generators or {}).items()},
        "rng": rng_state(),
        "extra": extra,
    }
    _check_safe({k: payload[k] for k in ("specs", "normalizers")}, "checkpoint")
    _atomic_torch_save(payload, path)
    return path


def _read(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise CheckpointError(
            f"No checkpoint file at {path}. Check the path (latest_checkpoint(directory) finds the newest), "
            "or train first to create it."
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise UnreadableCheckpointError(
            f"Could not read checkpoint {path}: it is truncated, corrupt, or not an rlkit checkpoint "
            f"({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}). "
            "Fix: delete it and resume from an earlier checkpoint, or retrain."
        ) from err
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise UnreadableCheckpointError(
            f"{path} is a torch file but not an rlkit checkpoint (no format={CHECKPOINT_FORMAT!r} tag). "
            "Fix: pass a file written by rlkit.checkpoint.save_checkpoint, or delete it and retrain."
        )
    if payload.get("version", 0) > CHECKPOINT_VERSION:
        raise UnreadableCheckpointError(
            f"{path} was written by a newer rlkit (checkpoint version {payload['version']}); upgrade rlkit."
        )
    return payload


def _match_names(path: Path, kind: str, stored: Mapping[str, Any], given: Mapping[str, Any]) -> None:
    missing = sorted(set(given) - set(stored))
    if missing:
        raise CheckpointError(
            f"Checkpoint {path} has no {kind} named {missing}; it holds {sorted(stored)}. "
            "Fix: use the same names as when saving, or delete the checkpoint and retrain."
        )


def load_checkpoint(
    path: str | os.PathLike[str],
    *,
    models: Mapping[str, nn.Module],
    optimizers: Mapping[str, Optimizer] | None = None,
    normalizers: Mapping[str, Any] | None = None,
    restore_rng: bool = True,
    generators: Mapping[str, np.random.Generator] | None = None,
) -> dict[str, Any]:
    """Load a checkpoint into the given objects in place; return ``{"step": int, "extra": dict}``.

    Raises CheckpointError (naming the file and the fix) if it is missing, corrupt or doesn't match.
    """
    path = Path(path)
    payload = _read(path)
    groups = (
        ("model", payload["models"], models),
        ("optimizer", payload["optimizers"], optimizers or {}),
        ("normalizer", payload["normalizers"], normalizers or {}),
        ("generator", payload.get("generators", {}), generators or {}),
    )
    for kind, stored, given in groups:
        _match_names(path, kind, stored, given)
    loaders = [
        *((name, m.load_state_dict, payload["models"][name]) for name, m in models.items()),
        *((name, o.load_state_dict, payload["optimizers"][name]) for name, o in (optimizers or {}).items()),
        *((name, n.load_state_dict, payload["normalizers"][name]) for name, n in (normalizers or {}).items()),
        *(
            (name, lambda s, g=g: set_generator_state(g, s), payload["generators"][name])
            for name, g in (generators or {}).items()
        ),
    ]
    for name, load, state in loaders:
        try:
            load(state)
        except (RuntimeError, ValueError, KeyError) as err:
            raise CheckpointError(
                f"Checkpoint {path} does not fit {name!r}: {err}. Fix: build it with the same sizes as when "
                "saving (the checkpoint's 'specs' lists network arguments), or delete the file and retrain."
            ) from err
    if restore_rng:
        set_rng_state(payload["rng"])
    return {"step": int(payload["step"]), "extra": payload["extra"]}


def latest_checkpoint(directory: str | os.PathLike[str]) -> Path | None:
    """The ``ckpt_<step>.pt`` file with the highest step in ``directory`` (temp files ignored), or None."""
    directory = Path(directory)
    if not directory.is_dir():
        return None
    found = [
        (int(m.group(1)), p) for p in directory.iterdir() if (m := _NAME_RE.match(p.name)) and p.is_file()
    ]
    return max(found)[1] if found else None


class Checkpointer:
    """Save every ``every_steps`` environment steps and resume an interrupted run from the newest checkpoint.

    Objects are passed by keyword and sorted by type: ``nn.Module`` -> models, ``Optimizer`` -> optimizers,
    ``np.random.Generator`` -> generators, anything with ``state_dict``/``load_state_dict`` -> normalizers;
    ``extra=`` is stored as-is. Only the newest ``keep_last`` checkpoints are kept (None keeps all).
    """

    def __init__(
        self, directory: str | os.PathLike[str], every_steps: int, keep_last: int | None = 3
    ) -> None:
        if every_steps < 1:
            raise ValueError(f"every_steps must be at least 1, got {every_steps}")
        if keep_last is not None and keep_last < 1:
            raise ValueError(f"keep_last must be at least 1 (or None to keep all), got {keep_last}")
        self.directory = Path(directory)
        self.every_steps = int(every_steps)
        self.keep_last = keep_last
        self.last_saved_step = 0
        self.extra: dict[str, Any] = {}  # the resumed checkpoint's extra, set by resume()

    @staticmethod
    def _sort(objs: Mapping[str, Any]) -> dict[str, Any]:
        groups: dict[str, dict[str, Any]] = {
            "models": {},
            "optimizers": {},
            "normalizers": {},
            "generators": {},
        }
        for name, obj in objs.items():
            if isinstance(obj, nn.Module):
                groups["models"][name] = obj
            elif isinstance(obj, Optimizer):
                groups["optimizers"][name] = obj
            elif isinstance(obj, np.random.Generator):
                groups["generators"][name] = obj
            elif callable(getattr(obj, "state_dict", None)) and callable(
                getattr(obj, "load_state_dict", None)
            ):
                groups["normalizers"][name] = obj
            else:
                raise TypeError(
                    f"Checkpointer cannot save {name}={type(obj).__name__}: pass modules, optimizers, numpy "
                    "Generators or objects with state_dict()/load_state_dict(); put plain data in extra={...}"
                )
        return groups

    def save(self, step: int, extra: Mapping[str, Any] | None = None, **objs: Any) -> Path:
        """Write a checkpoint for ``step`` now and prune old ones."""
        path = save_checkpoint(
            checkpoint_path(self.directory, step), step=step, extra=extra, **self._sort(objs)
        )
        self.last_saved_step = int(step)
        self._prune()
        return path

    def maybe_save(self, step: int, extra: Mapping[str, Any] | None = None, **objs: Any) -> Path | None:
        """Save if ``step`` crossed a multiple of ``every_steps`` since the last save; return path or None."""
        if step // self.every_steps > self.last_saved_step // self.every_steps:
            return self.save(step, extra=extra, **objs)
        return None

    def resume(self, restore_rng: bool = True, **objs: Any) -> int:
        """Load the newest readable checkpoint into ``objs``; return its step (0 when there is none).

        An unreadable newest file is skipped with a warning (the older one is used). The checkpoint's
        ``extra`` is available afterwards as ``self.extra``.
        """
        self.extra = {}
        candidates = sorted(
            (int(m.group(1)), p)
            for p in (self.directory.iterdir() if self.directory.is_dir() else [])
            if (m := _NAME_RE.match(p.name))
        )
        for _, path in reversed(candidates):
            try:
                info = load_checkpoint(path, restore_rng=restore_rng, **self._sort(objs))
            except UnreadableCheckpointError as err:  # wrong names/shapes still raise: older files won't fit
                warnings.warn(f"Skipping unreadable checkpoint: {err}", stacklevel=2)
                continue
            self.last_saved_step = info["step"]
            self.extra = info["extra"]
            return info["step"]
        return 0

    def _prune(self) -> None:
        if self.keep_last is None:
            return
        files = sorted(
            (int(m.group(1)), p) for p in self.directory.iterdir() if (m := _NAME_RE.match(p.name))
        )
        for _, path in files[: max(len(files) - self.keep_last, 0)]:
            path.unlink(missing_ok=True)
