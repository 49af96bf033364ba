"""Progress bars for training loops: steps/s, ETA and a short postfix such as ``return=123``.

A tqdm widget in notebooks when ipywidgets is installed, tqdm's text bar otherwise (tqdm.auto would warn
"IProgress not found" in a notebook without ipywidgets, so the choice is made here). ``RLKIT_PROGRESS=0``
turns every bar off (CI logs, graders).
"""

from __future__ import annotations

import importlib.util
import os
from typing import Any


def _tqdm_class() -> type:
    """tqdm.auto's class when ipywidgets can be imported, else the plain text tqdm."""
    if importlib.util.find_spec("ipywidgets") is not None:
        from tqdm.auto import tqdm
    else:
        from tqdm.std import tqdm
    return tqdm


def enabled() -> bool:
    """False when the environment variable RLKIT_PROGRESS is 0/false/off."""
    return os.environ.get("RLKIT_PROGRESS", "1").strip().lower() not in ("0", "false", "off", "no")


def _short(value: Any) -> str:
    """Compact text for a postfix value: 4 significant digits for floats."""
    if isinstance(value, float) or hasattr(value, "item"):
        try:
            return f"{float(value):.4g}"
        except (TypeError, ValueError):
            pass
    return str(value)


class ProgressBar:
    """A tqdm bar whose ``update`` also sets a postfix; usable as a context manager."""

    def __init__(self, total: int, desc: str = "", unit: str = "step") -> None:
        self._bar = _tqdm_class()(
            total=total, desc=desc, unit=unit, unit_scale=total >= 10_000, dynamic_ncols=True,
            mininterval=0.5, disable=not enabled(),
        )

    @property
    def n(self) -> int:
        """Steps counted so far."""
        return int(self._bar.n)

    @property
    def disabled(self) -> bool:
        """True when the bar prints nothing (RLKIT_PROGRESS=0)."""
        return bool(self._bar.disable)

    def update(self, n: int = 1, **postfix: Any) -> None:
        """Advance by ``n`` steps and, if given, replace the postfix (e.g. ``return=..., loss=...``)."""
        if postfix:
            self._bar.set_postfix({k: _short(v) for k, v in postfix.items()}, refresh=False)
        self._bar.update(n)

    def write(self, line: str) -> None:
        """Print ``line`` above the bar without breaking it (tqdm.write); plain print when the bar is off."""
        if self._bar.disable:
            print(line)
        else:
            self._bar.write(line)

    def close(self) -> None:
        """Finish the bar (final rate and elapsed time stay on screen)."""
        self._bar.close()

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress(total: int, desc: str = "", unit: str = "step") -> ProgressBar:
    """A progress bar over ``total`` units showing rate and ETA (off when RLKIT_PROGRESS=0)."""
    return ProgressBar(total, desc=desc, unit=unit)
