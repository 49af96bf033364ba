"""A live training dashboard for notebooks: one matplotlib figure, one panel per metric, redrawn in place.

In Jupyter the figure is shown once (as a PNG) with ``display(..., display_id=True)`` and then replaced
through the display handle at most every ``every_s`` seconds, so a training cell shows one updating figure
instead of a wall of prints or a new figure per update. Outside a notebook kernel (plain python, tests,
CI) nothing is shown: values are recorded and the figure is drawn only by ``close``, ``draw``, ``savefig``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rlkit.plotting import ReferenceBand, draw_reference

REFERENCE_PANEL = "eval_return"


def smooth(values: Sequence[float] | np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over the last ``window`` finite values (NaNs skipped; same length as input).

    Trailing rather than centred, so a smoothed curve never shows a value before the run reached it.
    """
    v = np.asarray(values, dtype=np.float64)
    if window <= 1 or v.size == 0:
        return v.copy()
    finite = np.isfinite(v)
    sums = np.cumsum(np.where(finite, v, 0.0))
    counts = np.cumsum(finite)
    sums[window:] = sums[window:] - sums[:-window]
    counts[window:] = counts[window:] - counts[:-window]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def in_notebook() -> bool:
    """True inside a Jupyter kernel (rich display works), False in plain python or a terminal IPython."""
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and hasattr(shell, "kernel")


def _displayable(fig: Any) -> Any:
    """A PNG ``IPython.display.Image`` of the figure: renders the same under every matplotlib backend
    (inline, Agg as under nbval, widget), which ``display(fig)`` does not."""
    from IPython.display import Image

    from rlkit.plotting import figure_to_png_bytes

    return Image(data=figure_to_png_bytes(fig, dpi=80))


def _normalize_panels(panels: Sequence[str] | Mapping[str, Sequence[str]]) -> dict[str, list[str]]:
    """``["a", "b"]`` -> ``{"a": ["a"], "b": ["b"]}``; a mapping keeps its panel -> keys layout."""
    if isinstance(panels, str):
        panels = [panels]
    if isinstance(panels, Mapping):
        out = {str(name): [str(k) for k in keys] for name, keys in panels.items()}
    else:
        out = {str(name): [str(name)] for name in panels}
    if not out:
        raise ValueError("Dashboard needs at least one panel")
    return out


class Dashboard:
    """Live figure of logged scalars against env steps, one subplot per panel, optional reference bands.

    ``panels``: metric names (one key per panel) or ``{panel_title: [keys...]}``. ``reference``: one band
    (drawn on the ``eval_return`` panel, else the first) or ``{panel_title: band}``. ``live=None`` means
    "redraw in place when running in a Jupyter kernel"; ``smooth_window`` > 1 adds a moving average.
    """

    def __init__(
        self,
        panels: Sequence[str] | Mapping[str, Sequence[str]],
        title: str = "",
        every_s: float = 2.0,
        reference: ReferenceBand | Mapping[str, ReferenceBand] | None = None,
        smooth_window: int = 1,
        live: bool | None = None,
    ) -> None:
        self.panels = _normalize_panels(panels)
        self.title = title
        self.every_s = float(every_s)
        self.smooth_window = int(smooth_window)
        self.live = in_notebook() if live is None else bool(live)
        self.references = self._place_references(reference)
        self.history: dict[str, list[tuple[int, float]]] = {}
        self.last_step: int | None = None
        self._fig: Any | None = None
        self._axes: list[Any] = []
        self._handle: Any | None = None
        self._last_draw = -math.inf
        self._started = time.monotonic()

    @classmethod
    def from_logger(
        cls, logger: Any, panels: Sequence[str] | Mapping[str, Sequence[str]] | None = None, **kwargs: Any
    ) -> Dashboard:
        """A dashboard that starts from ``logger.history`` and follows every later ``logger.log`` call."""
        dash = cls(panels if panels is not None else list(logger.keys), **kwargs)
        for key, points in logger.history.items():
            dash.history[key] = list(points)
        steps = [step for points in dash.history.values() for step, _ in points]
        dash.last_step = max(steps) if steps else None
        logger.subscribe(dash.update)
        return dash

    def _place_references(
        self, reference: ReferenceBand | Mapping[str, ReferenceBand] | None
    ) -> dict[str, ReferenceBand]:
        """Map reference bands to panel titles, checking they are on the env-steps axis the dashboard uses."""
        if reference is None:
            return {}
        if isinstance(reference, ReferenceBand):
            matches = [p for p, keys in self.panels.items() if REFERENCE_PANEL in (p, *keys)]
            target = matches[0] if matches else next(iter(self.panels))
            placed = {target: reference}
        else:
            unknown = set(reference) - set(self.panels)
            if unknown:
                raise KeyError(f"reference bands for unknown panels {sorted(unknown)}; "
                               f"panels: {list(self.panels)}")
            placed = dict(reference)
        for panel, band in placed.items():
            if band.x_key != "env_steps":
                raise ValueError(f"the reference for panel {panel!r} is on {band.x_key!r}; the dashboard's "
                                 "x axis is env steps, so build it with reference_band(..., x='env_steps')")
        return placed

    @property
    def figure(self) -> Any:
        """The matplotlib Figure (a ``matplotlib.figure.Figure``, not managed by pyplot)."""
        if self._fig is None:
            from matplotlib.figure import Figure

            n = len(self.panels)
            ncols = min(n, 3)
            nrows = math.ceil(n / ncols)
            self._fig = Figure(figsize=(4.3 * ncols, 3.0 * nrows + 0.4), layout="constrained")
            self._axes = list(np.atleast_1d(self._fig.subplots(nrows, ncols, squeeze=False)).ravel())
        return self._fig

    def update(self, step: int, **scalars: float) -> None:
        """Record scalars at env step ``step``; when live, redraw if ``every_s`` passed since the last."""
        step = int(step)
        for key, value in scalars.items():
            self.history.setdefault(key, []).append((step, float(value)))
        self.last_step = step if self.last_step is None else max(self.last_step, step)
        if self.live and time.monotonic() - self._last_draw >= self.every_s:
            self.draw()

    def draw(self) -> Any:
        """Redraw every panel from the recorded history (and refresh the notebook output when live)."""
        fig = self.figure
        for ax in self._axes[len(self.panels):]:
            ax.set_visible(False)
        for ax, (panel, keys) in zip(self._axes, self.panels.items()):
            self._draw_panel(ax, panel, keys)
        elapsed = time.monotonic() - self._started
        status = f"step {self.last_step:,}" if self.last_step is not None else "waiting for data"
        prefix = f"{self.title} - " if self.title else ""
        fig.suptitle(f"{prefix}{status} ({elapsed:.0f} s)", fontsize="medium")
        self._last_draw = time.monotonic()
        if self.live:
            self._show()
        return fig

    def _draw_panel(self, ax: Any, panel: str, keys: list[str]) -> None:
        """One subplot: the band (if any), then each key's raw line and optional moving average."""
        ax.cla()
        if panel in self.references:
            draw_reference(ax, self.references[panel])
        latest = []
        for i, key in enumerate(keys):
            points = self.history.get(key, [])
            if not points:
                continue
            xs = np.array([p[0] for p in points], dtype=np.float64)
            ys = np.array([p[1] for p in points], dtype=np.float64)
            color = f"C{i}"
            if self.smooth_window > 1:
                ax.plot(xs, ys, color=color, alpha=0.3, linewidth=0.8)
                ax.plot(xs, smooth(ys, self.smooth_window), color=color, linewidth=1.6, label=key)
            else:
                ax.plot(xs, ys, color=color, linewidth=1.4, label=key, marker="." if len(xs) < 30 else None)
            latest.append(f"{ys[-1]:.4g}")
        ax.set_title(f"{panel}: {', '.join(latest)}" if latest else panel, fontsize="small")
        ax.set_xlabel("env steps", fontsize="small")
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize="small")
        if len(keys) > 1 or panel in self.references:
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize="x-small", loc="best")

    def _show(self) -> None:
        """Show the figure once, then replace it in place through the display handle."""
        from IPython.display import display

        obj = _displayable(self.figure)
        if self._handle is None:
            self._handle = display(obj, display_id=True)
        else:
            self._handle.update(obj)

    def savefig(self, path: str | Path, dpi: int = 100) -> Path:
        """Draw the current state and save it as an image (format from the suffix); returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.draw().savefig(path, dpi=dpi)
        return path

    def close(self) -> None:
        """Draw the final state (in a notebook the output keeps it; elsewhere see ``figure``/``savefig``)."""
        self.draw()

    def __enter__(self) -> Dashboard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
