"""rlkit.dashboard: records outside notebooks, redraws in place through one display handle inside."""

import matplotlib

matplotlib.use("Agg")

import numpy as np

from rlkit.dashboard import Dashboard, smooth
from rlkit.logger import Logger
from rlkit.plotting import ReferenceBand


def test_smooth_is_trailing_and_skips_nan():
    np.testing.assert_allclose(smooth([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])
    np.testing.assert_allclose(smooth([1, np.nan, 3], 3), [1, 1, 2])
    np.testing.assert_array_equal(smooth([5, 6], 1), [5, 6])


def test_dashboard_offline_records_and_saves(tmp_path):
    band = ReferenceBand(x=np.array([0.0, 100.0]), low=np.zeros(2), high=np.ones(2), median=np.full(2, 0.5))
    dash = Dashboard(["eval_return", "policy_loss", "entropy", "approx_kl"], title="PPO", reference=band,
                     smooth_window=3)
    assert not dash.live
    for step in range(0, 100, 10):
        dash.update(step, eval_return=step / 100, policy_loss=1 / (step + 1), entropy=0.5)
    assert dash._fig is None  # nothing drawn until asked
    path = dash.savefig(tmp_path / "dash.png")
    assert path.stat().st_size > 1000
    axes = dash.figure.axes
    assert axes[0].get_title().startswith("eval_return: 0.9")
    assert len(axes[0].collections) == 1  # reference band on the eval_return panel
    assert axes[3].get_title() == "approx_kl"  # no data yet, still drawn
    assert "step 90" in dash.figure.get_suptitle()


def test_dashboard_live_updates_one_display(monkeypatch):
    import IPython.display

    calls = []

    class Handle:
        def update(self, obj):
            calls.append("update")

    def fake_display(obj, display_id=False):
        calls.append("display")
        assert display_id is True
        return Handle()

    monkeypatch.setattr(IPython.display, "display", fake_display)
    dash = Dashboard({"losses": ["policy_loss", "value_loss"]}, every_s=0.0, live=True)
    for step in range(3):
        dash.update(step, policy_loss=1.0, value_loss=2.0)
    assert calls == ["display", "update", "update"]
    slow = Dashboard(["x"], every_s=3600, live=True)
    calls.clear()
    for step in range(5):
        slow.update(step, x=step)
    slow.close()
    assert calls == ["display", "update"]  # first update shows it, then throttled until close


def test_dashboard_follows_logger():
    log = Logger(None)
    log.log(0, eval_return=1.0)
    dash = Dashboard.from_logger(log, ["eval_return"])
    log.log(10, eval_return=2.0)
    assert dash.history["eval_return"] == [(0, 1.0), (10, 2.0)]
    assert dash.last_step == 10
