"""rlkit.checkpoint: exact round trips, crash-safe writes, clear errors, and bit-identical resumption."""

import numpy as np
import pytest
import torch
from torch import nn

import rlkit.checkpoint as ckpt_mod
from rlkit.checkpoint import (
    Checkpointer,
    CheckpointError,
    checkpoint_path,
    latest_checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from rlkit.nets import GaussianActor
from rlkit.normalizer import RunningMeanStd
from rlkit.seeding import seed_everything


def _trained_objects(seed: int = 0):
    torch.manual_seed(seed)
    model = GaussianActor(obs_dim=3, act_dim=2, hidden=(8,))
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(3):
        opt.zero_grad()
        loss = -model.log_prob(torch.randn(16, 3), torch.randn(16, 2)).mean()
        loss.backward()
        opt.step()
    rms = RunningMeanStd(shape=(3,))
    rms.update(np.random.default_rng(seed).normal(size=(50, 3)))
    return model, opt, rms


def test_round_trip_restores_weights_optimizer_normalizer_and_rng(tmp_path):
    model, opt, rms = _trained_objects(0)
    path = save_checkpoint(
        tmp_path / "a.pt",
        step=123,
        models={"pi": model},
        optimizers={"pi": opt},
        normalizers={"obs": rms},
        extra={"lr": 1e-2, "notes": ["x", 1]},
    )
    next_randn = torch.randn(5)
    next_np = np.random.rand()

    model2, opt2, rms2 = _trained_objects(1)  # different weights, moments and statistics
    torch.randn(100)
    info = load_checkpoint(path, models={"pi": model2}, optimizers={"pi": opt2}, normalizers={"obs": rms2})

    assert info == {"step": 123, "extra": {"lr": 1e-2, "notes": ["x", 1]}}
    for key, value in model.state_dict().items():
        assert torch.equal(model2.state_dict()[key], value), key
    state, state2 = opt.state_dict()["state"], opt2.state_dict()["state"]
    assert state.keys() == state2.keys()
    for idx in state:
        for name in ("exp_avg", "exp_avg_sq", "step"):
            assert torch.equal(state[idx][name], state2[idx][name]), (idx, name)
    assert torch.count_nonzero(state[0]["exp_avg"]) > 0  # the moments being compared are real
    np.testing.assert_array_equal(rms2.mean, rms.mean)
    np.testing.assert_array_equal(rms2.var, rms.var)
    assert rms2.count == rms.count
    assert torch.equal(torch.randn(5), next_randn)
    assert np.random.rand() == next_np


def test_restore_rng_false_leaves_rng_alone(tmp_path):
    model, _, _ = _trained_objects(0)
    path = save_checkpoint(tmp_path / "a.pt", step=1, models={"pi": model})
    torch.manual_seed(42)
    expected = torch.randn(3)
    torch.manual_seed(42)
    load_checkpoint(path, models={"pi": model}, restore_rng=False)
    assert torch.equal(torch.randn(3), expected)


def test_checkpoint_holds_specs_and_loads_weights_only(tmp_path):
    model, _, _ = _trained_objects(0)
    path = save_checkpoint(tmp_path / "a.pt", step=5, models={"pi": model})
    payload = torch.load(path, weights_only=True)
    assert payload["specs"]["pi"] == model.spec


def test_unsafe_extra_is_refused_at_save_time(tmp_path):
    model, _, _ = _trained_objects(0)
    with pytest.raises(TypeError, match=r"extra\['arr'\].*ndarray"):
        save_checkpoint(tmp_path / "a.pt", step=1, models={"pi": model}, extra={"arr": np.zeros(3)})
    assert not any(tmp_path.iterdir())


def test_missing_file_error_names_path(tmp_path):
    model, _, _ = _trained_objects(0)
    missing = tmp_path / "nope.pt"
    with pytest.raises(CheckpointError, match="No checkpoint file") as err:
        load_checkpoint(missing, models={"pi": model})
    assert str(missing) in str(err.value)


def test_truncated_and_foreign_files_give_checkpoint_error(tmp_path):
    model, _, _ = _trained_objects(0)
    path = save_checkpoint(tmp_path / "a.pt", step=1, models={"pi": model})
    data = path.read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="delete it") as err:
        load_checkpoint(truncated, models={"pi": model})
    assert str(truncated) in str(err.value)

    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(2)}, foreign)
    with pytest.raises(CheckpointError, match="not an rlkit checkpoint"):
        load_checkpoint(foreign, models={"pi": model})


def test_mismatched_names_and_shapes_give_checkpoint_error(tmp_path):
    model, _, _ = _trained_objects(0)
    path = save_checkpoint(tmp_path / "a.pt", step=1, models={"pi": model})
    with pytest.raises(CheckpointError, match=r"no model named \['actor'\]"):
        load_checkpoint(path, models={"actor": model})
    with pytest.raises(CheckpointError, match="same sizes"):
        load_checkpoint(path, models={"pi": GaussianActor(obs_dim=3, act_dim=2, hidden=(9,))})


def test_interrupted_write_keeps_previous_checkpoint(tmp_path, monkeypatch):
    model, _, _ = _trained_objects(0)
    path = tmp_path / "ckpt.pt"
    save_checkpoint(path, step=1, models={"pi": model})
    before = path.read_bytes()

    def dying_save(obj, f):  # write half a file, then get killed
        f.write(b"PK\x03\x04 partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(ckpt_mod.torch, "save", dying_save)
    with torch.no_grad():
        model.log_std.add_(1.0)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, step=2, models={"pi": model})
    monkeypatch.undo()

    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt.pt"]  # the temp file was cleaned up
    assert load_checkpoint(path, models={"pi": model})["step"] == 1


def test_latest_checkpoint_ignores_temp_files(tmp_path):
    assert latest_checkpoint(tmp_path) is None
    assert latest_checkpoint(tmp_path / "absent") is None
    model, _, _ = _trained_objects(0)
    for step in (5, 20, 100):
        save_checkpoint(checkpoint_path(tmp_path, step), step=step, models={"pi": model})
    (tmp_path / f".{checkpoint_path(tmp_path, 200).name}.abc123.tmp").write_bytes(b"half a file")
    (tmp_path / "notes.txt").write_text("not a checkpoint")
    assert latest_checkpoint(tmp_path) == checkpoint_path(tmp_path, 100)


def test_resume_skips_a_corrupt_newest_checkpoint(tmp_path):
    model, opt, _ = _trained_objects(0)
    ckpt = Checkpointer(tmp_path, every_steps=10)
    ckpt.save(10, pi=model, opt=opt)
    checkpoint_path(tmp_path, 20).write_bytes(b"garbage")
    with pytest.warns(UserWarning, match="Skipping unreadable checkpoint"):
        assert Checkpointer(tmp_path, every_steps=10).resume(pi=model, opt=opt) == 10


def test_maybe_save_cadence_and_pruning(tmp_path):
    model, _, _ = _trained_objects(0)
    ckpt = Checkpointer(tmp_path, every_steps=100, keep_last=2)
    saved = [step for step in range(0, 1000, 64) if ckpt.maybe_save(step, pi=model) is not None]
    # one save each time a multiple of 100 is crossed: 128 (>100), 256 (>200), 320, 448, ...
    assert saved == [128, 256, 320, 448, 512, 640, 704, 832, 960]
    kept = sorted(p.name for p in tmp_path.iterdir())
    assert kept == [checkpoint_path(tmp_path, s).name for s in (832, 960)]
    assert Checkpointer(tmp_path / "fresh", every_steps=5).resume(pi=model) == 0


def _train(directory, total_steps: int, crash_at: int | None = None, init_seed: int = 0) -> nn.Module:
    """Noisy linear regression with SGD+momentum, random minibatches from torch, numpy and a Generator."""
    rng = seed_everything(init_seed)
    model = nn.Linear(3, 1)
    opt = torch.optim.SGD(model.parameters(), lr=0.05, momentum=0.9)
    rms = RunningMeanStd(shape=(3,))
    ckpt = Checkpointer(directory, every_steps=5)
    start = ckpt.resume(model=model, opt=opt, rms=rms, rng=rng)
    data_x = torch.linspace(-1, 1, 60).reshape(20, 3)
    data_y = data_x @ torch.tensor([[1.0], [-2.0], [0.5]])
    for step in range(start, total_steps):
        if step == crash_at:
            return model  # the process dies here; anything since the last checkpoint is lost
        idx = torch.randint(0, 20, (8,))
        x = data_x[idx] + torch.as_tensor(np.random.normal(0, 0.01, size=(8, 3)), dtype=torch.float32)
        rms.update(x.numpy())
        x = torch.as_tensor(rms.normalize(x.numpy()))
        y = data_y[idx] * float(rng.uniform(0.9, 1.1))
        opt.zero_grad()
        nn.functional.mse_loss(model(x), y).backward()
        opt.step()
        ckpt.maybe_save(step + 1, model=model, opt=opt, rms=rms, rng=rng)
    return model


def test_interrupted_training_resumes_to_identical_weights(tmp_path):
    reference = _train(tmp_path / "uninterrupted", total_steps=23)
    crashed = _train(tmp_path / "run", total_steps=23, crash_at=13)
    assert not torch.equal(crashed.weight, reference.weight)
    resumed = _train(tmp_path / "run", total_steps=23, init_seed=999)  # fresh process, different init
    assert torch.equal(resumed.weight, reference.weight)
    assert torch.equal(resumed.bias, reference.bias)
