"""rlkit.plotting: reference bands from long-format seeds, learning-curve axes, PNG/base64 export."""

import base64

import matplotlib

matplotlib.use("Agg")

import numpy as np
from matplotlib.figure import Figure

from rlkit.plotting import (
    figure_to_base64,
    figure_to_png_bytes,
    plot_learning_curve,
    reference_band,
)


def _curves():
    rows = {"seed": [], "env_steps": [], "wall_s": [], "eval_return": []}
    for seed, scale in enumerate([1.0, 2.0, 3.0]):
        for step in range(0, 1001, 100):
            rows["seed"].append(seed)
            rows["env_steps"].append(step + seed)  # seeds evaluated at slightly different steps
            rows["wall_s"].append(step / 100)
            rows["eval_return"].append(scale * (step + seed))
    return {k: np.asarray(v, dtype=float) for k, v in rows.items()}


def test_reference_band_quantiles_and_minmax():
    band = reference_band(_curves(), n_points=50)
    assert band.x.shape == band.low.shape == band.high.shape == band.median.shape == (50,)
    assert band.x[0] == 2 and band.x[-1] == 1000  # overlap of all seeds only
    assert np.all(band.low <= band.median) and np.all(band.median <= band.high)
    mm = reference_band(_curves(), quantiles="minmax")
    np.testing.assert_allclose(mm.median[-1], 2000.0, rtol=1e-3)
    np.testing.assert_allclose(mm.low[-1], 1000.0, rtol=1e-3)
    np.testing.assert_allclose(mm.high[-1], 3000.0, rtol=1e-3)
    assert mm.high[-1] > band.high[-1]  # q90 is inside the max
    wall = reference_band(_curves(), x="wall_s")
    assert wall.x_key == "wall_s" and wall.x[-1] == 10.0


def test_reference_band_from_csv_path(tmp_path):
    cols = _curves()
    lines = ["seed,env_steps,wall_s,eval_return"]
    lines += [",".join(str(cols[k][i]) for k in cols) for i in range(len(cols["seed"]))]
    path = tmp_path / "ref.csv"
    path.write_text("\n".join(lines) + "\n")
    band = reference_band(path)
    np.testing.assert_allclose(band.median, reference_band(cols).median)


def test_plot_learning_curve_and_export():
    fig = Figure()
    ax = fig.add_subplot()
    band = reference_band(_curves())
    out = plot_learning_curve(ax, {"mine": ([0, 500, 1000], [0, 900, 2100])}, reference=band, title="PPO")
    assert out is ax
    assert [line.get_label() for line in ax.get_lines()] == ["reference median", "mine"]
    assert len(ax.collections) == 1  # the shaded band
    assert ax.get_title() == "PPO"
    png = figure_to_png_bytes(fig)
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000
    assert base64.b64decode(figure_to_base64(fig))[:8] == png[:8]
    ax2 = plot_learning_curve(None, [np.arange(5.0), np.column_stack([np.arange(3), [1, 2, 3]])], None)
    assert [line.get_label() for line in ax2.get_lines()] == ["seed 0", "seed 1"]
    import matplotlib.pyplot as plt

    plt.close(ax2.figure)
