"""Learning curves against a reference band built from the seeded reference runs in ``data/``.

Reference curves are long-format CSVs with columns ``seed,env_steps,wall_s,eval_return`` (one row per
evaluation, several seeds; another column, e.g. ``success_rate``, may be banded instead of the return).
``reference_band`` puts every seed on one grid and takes across-seed statistics; ``plot_learning_curve``
draws student curves over that band. The PNG/base64 helpers let the grader embed figures in HTML feedback
pages.
"""

from __future__ import annotations

import base64
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

Quantiles = tuple[float, float] | Literal["minmax"]


@dataclass(frozen=True, eq=False)
class ReferenceBand:
    """Across-seed summary of reference runs on a common x grid: shade ``low..high``, draw ``median``."""

    x: np.ndarray
    low: np.ndarray
    high: np.ndarray
    median: np.ndarray
    label: str = "reference"
    x_key: str = "env_steps"

    def at(self, x: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(low, median, high)`` interpolated at ``x`` (clamped to the band's ends): for grading checks."""
        return (np.interp(x, self.x, self.low), np.interp(x, self.x, self.median),
                np.interp(x, self.x, self.high))


def _load_columns(curves: Mapping[str, np.ndarray] | str | Path) -> Mapping[str, np.ndarray]:
    """Columns from a mapping as is, a CSV path, or a registered ``data/`` name (checksum-verified)."""
    if isinstance(curves, Mapping):
        return curves
    path = Path(curves)
    if path.is_file():
        from rlkit.logger import read_csv

        return read_csv(path)
    from rlkit.data import load_curve

    return load_curve(str(curves))


def reference_band(
    curves: Mapping[str, np.ndarray] | str | Path,
    x: Literal["env_steps", "wall_s"] = "env_steps",
    quantiles: Quantiles = (0.1, 0.9),
    n_points: int = 100,
    y: str = "eval_return",
    label: str | None = None,
) -> ReferenceBand:
    """Interpolate each seed's ``y`` onto ``n_points`` x values and take across-seed quantiles and median.

    The grid spans the x range every seed covers (no extrapolation). ``quantiles="minmax"`` shades the full
    across-seed range instead of (q_low, q_high). ``curves`` is ``{column: array}``, a CSV path, or a name
    registered in data/MANIFEST.json.
    """
    cols = _load_columns(curves)
    for key in ("seed", x, y):
        if key not in cols:
            raise KeyError(f"reference curves need a {key!r} column; got {sorted(cols)}")
    seeds_col = np.asarray(cols["seed"])
    xs_all = np.asarray(cols[x], dtype=np.float64)
    ys_all = np.asarray(cols[y], dtype=np.float64)
    per_seed = []
    for seed in np.unique(seeds_col):
        mask = (seeds_col == seed) & np.isfinite(xs_all) & np.isfinite(ys_all)
        if mask.sum() == 0:
            continue
        order = np.argsort(xs_all[mask], kind="stable")
        per_seed.append((xs_all[mask][order], ys_all[mask][order]))
    if not per_seed:
        raise ValueError("reference_band: no finite points in the reference curves")
    lo = max(xs[0] for xs, _ in per_seed)
    hi = min(xs[-1] for xs, _ in per_seed)
    if hi < lo:
        raise ValueError(f"reference_band: the seeds' {x} ranges do not overlap")
    grid = np.linspace(lo, hi, max(int(n_points), 2))
    stacked = np.stack([np.interp(grid, xs, ys) for xs, ys in per_seed])
    if quantiles == "minmax":
        low, high = stacked.min(axis=0), stacked.max(axis=0)
        default_label = f"reference ({len(per_seed)} seeds, min-max)"
    else:
        q_lo, q_hi = quantiles
        if not 0.0 <= q_lo <= q_hi <= 1.0:
            raise ValueError(f"quantiles must satisfy 0 <= low <= high <= 1, got {quantiles}")
        low, high = np.quantile(stacked, [q_lo, q_hi], axis=0)
        default_label = f"reference ({len(per_seed)} seeds, {q_lo:.0%}-{q_hi:.0%})"
    return ReferenceBand(x=grid, low=low, high=high, median=np.median(stacked, axis=0),
                         label=label or default_label, x_key=x)


def reference_spec(spec: str | Mapping[str, str]) -> tuple[str, str]:
    """``(data file, y column)`` of a training check's ``reference``: ``"curves/x.csv"`` (its ``eval_return``),
    ``"curves/x.csv:success_rate"`` or ``{"file": "curves/x.csv", "y": "success_rate"}``. The band is built
    from that column, so it must be the quantity the student's curve plots."""
    if isinstance(spec, Mapping):
        return str(spec["file"]), str(spec.get("y") or "eval_return")
    name, sep, column = str(spec).rpartition(":")
    if sep and name and column and "/" not in column and "." not in column:
        return name, column
    return str(spec), "eval_return"


def band_from_reference(spec: str | Mapping[str, str], **kwargs: Any) -> ReferenceBand:
    """The band of a training check's ``reference`` (see :func:`reference_spec`), from the checksum-verified
    ``data/`` file; ``kwargs`` go to :func:`reference_band`."""
    from rlkit.data import load_curve

    name, column = reference_spec(spec)
    return reference_band(load_curve(name), y=column, **kwargs)


def _as_xy(curve: Any) -> tuple[np.ndarray, np.ndarray]:
    """An ``(x, y)`` pair, an (N, 2) array of rows, or a bare y array (x = 0..N-1) as two 1-D arrays."""
    if isinstance(curve, tuple) and len(curve) == 2:
        return np.asarray(curve[0], dtype=np.float64), np.asarray(curve[1], dtype=np.float64)
    arr = np.asarray(curve, dtype=np.float64)
    if arr.ndim == 2 and arr.shape[1] == 2:
        return arr[:, 0], arr[:, 1]
    if arr.ndim == 1:
        return np.arange(len(arr), dtype=np.float64), arr
    raise ValueError(f"a curve must be (x, y), an (N, 2) array or a 1-D array; got shape {arr.shape}")


def draw_reference(ax: Any, reference: ReferenceBand, color: str = "0.5") -> None:
    """Shade the band and draw its median on ``ax`` (shared with the live dashboard)."""
    ax.fill_between(reference.x, reference.low, reference.high, color=color, alpha=0.25, linewidth=0,
                    label=reference.label)
    ax.plot(reference.x, reference.median, color=color, linestyle="--", linewidth=1.2,
            label="reference median")


def plot_learning_curve(
    ax: Any | None,
    curves: Mapping[str, Any] | Sequence[Any],
    reference: ReferenceBand | None = None,
    xlabel: str = "env steps",
    ylabel: str = "eval return",
    title: str = "",
) -> Any:
    """Draw student curves (``{label: (x, y)}`` or a list of per-seed curves) as lines over a reference band.

    ``ax=None`` opens a new pyplot figure (so it shows in a notebook); pass an Axes from
    ``matplotlib.figure.Figure`` to stay off pyplot, as the grader does. Returns the Axes.
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
    if reference is not None:
        draw_reference(ax, reference)
    items = curves.items() if isinstance(curves, Mapping) else (
        (f"seed {i}", c) for i, c in enumerate(curves))
    for label, curve in items:
        xs, ys = _as_xy(curve)
        ax.plot(xs, ys, linewidth=1.6, label=str(label))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")
    return ax


def figure_to_png_bytes(fig: Any, dpi: int = 100) -> bytes:
    """Render a matplotlib figure to PNG bytes (for files, HTML reports, IPython.display.Image)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return buf.getvalue()


def figure_to_base64(fig: Any, dpi: int = 100) -> str:
    """PNG of the figure as base64 text, ready for ``<img src="data:image/png;base64,...">``."""
    return base64.b64encode(figure_to_png_bytes(fig, dpi=dpi)).decode("ascii")
