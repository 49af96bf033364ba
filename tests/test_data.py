"""rlkit.data: manifest round trip, tamper detection, curves, missing-file messages."""

import json

import numpy as np
import pytest

from rlkit import data


@pytest.fixture()
def data_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("RLKIT_DATA", str(tmp_path))
    return tmp_path


PROV = {"command": "python -m rlkit.reference ppo --seeds 0 1", "seeds": [0, 1], "notes": "test"}


def test_register_verify_round_trip(data_dir):
    (data_dir / "curves").mkdir()
    f = data_dir / "curves" / "a.bin"
    f.write_bytes(b"hello")
    data.register(f, PROV)
    data.verify("curves/a.bin")
    entry = data.manifest()["curves/a.bin"]
    assert entry["bytes"] == 5 and len(entry["sha256"]) == 64
    prov = entry["provenance"]
    assert set(data.PROVENANCE_KEYS) <= set(prov)
    assert prov["seeds"] == [0, 1] and "torch" in prov["versions"] and "CPU" in prov["machine"]
    text = (data_dir / "MANIFEST.json").read_text()
    data.register("curves/a.bin", {**PROV, "created": prov["created"]})
    assert (data_dir / "MANIFEST.json").read_text() == text  # deterministic
    assert text == json.dumps(json.loads(text), indent=2, sort_keys=True) + "\n"


def test_tampered_file_fails_verify(data_dir):
    f = data_dir / "ref.csv"
    f.write_text("seed,eval_return\n0,1\n")
    data.register("ref.csv", PROV)
    f.write_text("seed,eval_return\n0,2\n")
    with pytest.raises(data.DataError, match=r"ref\.csv") as err:
        data.verify("ref.csv")
    assert "python -m rlkit.reference ppo" in str(err.value)
    with pytest.raises(data.DataError):
        data.load_curve("ref.csv")
    assert len(data.verify_all()) == 1


def test_write_and_load_curve(data_dir):
    rows = [{"seed": s, "env_steps": t, "wall_s": t / 10, "eval_return": float(s + t)}
            for s in (0, 1) for t in (0, 100)]
    path = data.write_curve("ppo/ref.csv", rows, PROV)
    assert path == data_dir / "ppo" / "ref.csv"
    cols = data.load_curve("ppo/ref.csv")
    assert list(cols) == ["seed", "env_steps", "wall_s", "eval_return"]
    np.testing.assert_array_equal(cols["eval_return"], [0, 100, 1, 101])
    assert path.read_text().splitlines()[1] == "0,0,0.0,0.0"
    assert data.verify_all() == []


def test_seed_runs_splits_interleaved_seeds_in_file_order():
    # seeds written out of order and interleaved; each seed's rows must come back in the order they were written
    per_seed = {2: [(0, -5.0), (10, 3.0)], 0: [(0, 1.0), (10, 2.0), (20, 4.0)], 1: [(0, 7.0)]}
    order = [(2, 0), (0, 0), (0, 1), (1, 0), (2, 1), (0, 2)]
    curve = {"seed": np.array([s for s, _ in order], dtype=float),
             "env_steps": np.array([per_seed[s][i][0] for s, i in order], dtype=float),
             "eval_return": np.array([per_seed[s][i][1] for s, i in order])}
    runs = data.seed_runs(curve)
    assert list(runs) == [0, 1, 2]
    for seed, rows in per_seed.items():
        np.testing.assert_array_equal(runs[seed]["env_steps"], [t for t, _ in rows])
        np.testing.assert_array_equal(runs[seed]["eval_return"], [r for _, r in rows])
        np.testing.assert_array_equal(runs[seed]["seed"], [seed] * len(rows))
    with pytest.raises(ValueError, match="no 'seed' column"):
        data.seed_runs({"env_steps": np.zeros(2)})


def test_missing_file_names_it_and_its_command(data_dir):
    f = data_dir / "gone.csv"
    f.write_text("x\n1\n")
    data.register("gone.csv", PROV)
    f.unlink()
    with pytest.raises(FileNotFoundError, match=r"gone\.csv.*python -m rlkit\.reference ppo"):
        data.data_path("gone.csv")
    with pytest.raises(FileNotFoundError, match="not listed"):
        data.data_path("never.csv")
    with pytest.raises(ValueError):
        data.register(f.parent.parent / "outside.csv", PROV)


def _curves_command(command: str) -> tuple[str, str, dict, str | None]:
    """An ``rlkit curves ...`` command line, parsed by the CLI's own parser -> (algo, env, overrides, variant)."""
    import shlex

    from rlkit.cli import build_parser, curves_overrides

    args = build_parser().parse_args(shlex.split(command)[1:])
    return args.algo, args.env_id, curves_overrides(args), args.variant


def test_every_shipped_curve_is_remade_by_its_command_from_todays_presets():
    """Each data/curves file made by ``rlkit curves`` carries the command that remakes it: its name is the one that
    command writes, and the preset with its ``--set`` overrides is the config the file records. A preset changed
    after its curve was made (the file no longer reproducible by its command) fails here. A field the file lacks
    was added to the config later and must hold its default (the behaviour the file was made with)."""
    from rlkit.curves import curve_name
    from rlkit.trainers import preset

    checked = 0
    for key, entry in sorted(data.manifest().items()):
        command = entry["provenance"]["command"]
        if not command.startswith("rlkit curves "):
            continue
        algo, env_id, overrides, variant = _curves_command(command)
        written = curve_name(algo, env_id, variant)
        assert written == key, f"{key}: its command writes {written}"
        _assert_config_recorded(key, preset(algo, env_id, **overrides), entry["provenance"]["config"], skip={"seed"})
        checked += 1
    assert checked >= 30  # the course's reference curves, not an empty manifest


def _assert_config_recorded(key: str, cfg, recorded: dict, skip: set[str] = frozenset()) -> None:
    """``cfg`` (today's preset with the command's overrides) equals the config a data file records, field for
    field; a field the file lacks was added later and must hold its dataclass default."""
    from dataclasses import MISSING, asdict, fields

    now = json.loads(json.dumps({k: v for k, v in asdict(cfg).items() if k not in skip}))
    defaults = {f.name: f.default for f in fields(cfg) if f.default is not MISSING}
    for name, value in now.items():
        if name in recorded:
            assert recorded[name] == value, f"{key}: {name} is {recorded[name]!r} in the file, {value!r} now"
        else:
            assert name in defaults and json.loads(json.dumps(defaults[name])) == value, (
                f"{key}: {name} = {value!r} is neither recorded nor the default")


def test_every_shipped_expert_dataset_is_remade_by_its_command_from_todays_presets():
    """``python -m rlkit.imitation.experts ALGO ENV`` trains ``preset(ALGO, ENV)`` with the seed and overrides of
    its ``EXPERTS`` entry: each shipped dataset's recorded policy config must be that config today, or its command
    would record another expert (a preset changed after the dataset was made)."""
    from rlkit.imitation.experts import EXPERTS
    from rlkit.trainers import preset

    checked = 0
    for (algo, env_id), spec in sorted(EXPERTS.items()):
        dataset_id = spec["dataset_id"]
        entry = data.manifest()[f"minari/{dataset_id}/data/metadata.json"]
        assert entry["provenance"]["command"] == f"python -m rlkit.imitation.experts {algo} {env_id}"
        policy = json.loads(data.data_path(f"minari/{dataset_id}/data/metadata.json").read_text())["rlkit"]["policy"]
        assert policy["preset"] == f"{algo}/{env_id}" and policy["train_seed"] == spec["train_seed"], dataset_id
        cfg = preset(algo, env_id, seed=spec["train_seed"], **spec.get("overrides", {}))
        _assert_config_recorded(dataset_id, cfg, policy["config"])
        checked += 1
    assert checked == len(EXPERTS) >= 4


def test_every_shipped_bc_table_names_the_dataset_its_command_fits():
    """``python -m rlkit.imitation.bc ENV ...`` fits the GAIL preset's dataset unless ``--dataset-id`` names
    another (then ``--variant`` names the table): the table's recorded dataset and name must be what the command
    gives today, or the baseline beside GAIL's curve is another expert's."""
    import shlex

    from rlkit.imitation.bc import baseline_name
    from rlkit.trainers import preset

    checked = 0
    for key, entry in sorted(data.manifest().items()):
        command = entry["provenance"]["command"]
        if not command.startswith("python -m rlkit.imitation.bc "):
            continue
        tokens = shlex.split(command)
        env_id = tokens[3]
        option = {tokens[i]: tokens[i + 1] for i in range(4, len(tokens) - 1) if tokens[i] in ("--dataset-id",
                                                                                              "--variant")}
        assert baseline_name(env_id, option.get("--variant")) == key
        dataset_id = option.get("--dataset-id", preset("gail", env_id).dataset_id)
        assert entry["provenance"]["config"]["dataset_id"] == dataset_id, key
        checked += 1
    assert checked >= 4  # Pendulum, HalfCheetah, Hopper and Hopper's expert-v0
