"""rlkit.progress: tqdm wrapper with postfix, disabled by RLKIT_PROGRESS=0."""

from rlkit.progress import progress


def test_progress_counts_and_sets_postfix(monkeypatch, capsys):
    monkeypatch.setenv("RLKIT_PROGRESS", "1")
    with progress(100, desc="train") as bar:
        bar.update(10, ret=12.34567)
        bar.update(5)
        assert bar.n == 15
        assert not bar.disabled
        assert "ret=12.35" in str(bar._bar)
        assert "train" in str(bar._bar)


def test_progress_disabled_by_env(monkeypatch, capsys):
    monkeypatch.setenv("RLKIT_PROGRESS", "0")
    with progress(10) as bar:
        bar.update(3, loss=0.5)
        assert bar.disabled
    assert capsys.readouterr().err == ""
