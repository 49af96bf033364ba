"""rlkit.logger: CSV with a growing header, resume-by-append, in-memory history, TensorBoard switch."""

import math

import numpy as np
import pytest

from rlkit.logger import Logger, read_csv


def test_csv_header_grows_and_reads_back(tmp_path):
    with Logger(tmp_path, tensorboard=False) as log:
        log.log(0, loss=1.5)
        log.log(10, loss=1.25, eval_return=3.0)
        log.log(20, eval_return=np.float32(4.5))
    cols = read_csv(tmp_path / "progress.csv")
    assert list(cols) == ["step", "loss", "eval_return"]
    np.testing.assert_array_equal(cols["step"], [0, 10, 20])
    np.testing.assert_array_equal(cols["loss"][:2], [1.5, 1.25])
    assert math.isnan(cols["loss"][2]) and math.isnan(cols["eval_return"][0])
    np.testing.assert_array_equal(cols["eval_return"][1:], [3.0, 4.5])
    assert log.history["loss"] == [(0, 1.5), (10, 1.25)]
    assert log.keys == ["loss", "eval_return"]


def test_resume_appends_and_restores_history(tmp_path):
    with Logger(tmp_path, tensorboard=False) as log:
        log.log(0, a=1.0)
        log.log(1, a=2.0)
    with Logger(tmp_path, tensorboard=False) as log:
        assert log.history["a"] == [(0, 1.0), (1, 2.0)]
        log.log(2, a=3.0)
        log.log(3, b=7.0)
    cols = read_csv(tmp_path / "progress.csv")
    np.testing.assert_array_equal(cols["step"], [0, 1, 2, 3])
    np.testing.assert_array_equal(cols["a"][:3], [1.0, 2.0, 3.0])
    assert math.isnan(cols["b"][0]) and cols["b"][3] == 7.0


def test_in_memory_logger_and_subscribers():
    seen = []
    log = Logger(None)
    log.subscribe(lambda step, **kv: seen.append((step, kv)))
    log.log(5, x=1)
    assert log.csv_path is None
    assert seen == [(5, {"x": 1.0})]
    log.close()
    with pytest.raises(RuntimeError):
        log.log(6, x=2)


def test_tensorboard_required_gives_clear_error_when_missing(tmp_path):
    try:
        import tensorboard  # noqa: F401

        has_tb = True
    except ImportError:
        has_tb = False
    if has_tb:
        with Logger(tmp_path, tensorboard=True) as log:
            log.log(0, x=1.0)
        assert any(p.name.startswith("events.out.tfevents") for p in tmp_path.iterdir())
    else:
        with pytest.raises(ImportError, match="pip install tensorboard"):
            Logger(tmp_path, tensorboard=True)
        Logger(tmp_path / "auto").close()  # tensorboard=None: CSV only, no error
        assert (tmp_path / "auto" / "progress.csv").exists()
