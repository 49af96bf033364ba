"""Expert demonstrations in Minari's format: record them from a policy, load them as (s, a, s') arrays.

Nothing is downloaded: the course makes its own expert datasets from its own trained policies and writes them
as real Minari datasets (``data/main_data.hdf5`` + ``data/metadata.json``, Minari's own writer) under
``data/minari/``, the ``MINARI_DATASETS_PATH`` of rlkit, registered with checksums and provenance in
``data/MANIFEST.json``. The loader goes through ``minari.load_dataset``, so the same code reads a Farama dataset
(e.g. ``mujoco/halfcheetah/expert-v0``) that a user downloaded elsewhere with ``minari download``:

    demos = load_demos("rlkit/pendulum/expert-v0", "Pendulum-v1")            # rlkit's data/minari
    demos = load_demos("mujoco/halfcheetah/expert-v0", "HalfCheetah-v5")     # $MINARI_DATASETS_PATH

Where it looks: ``path=`` when given; otherwise ``$MINARI_DATASETS_PATH`` when the user has set it, then
rlkit's ``data/minari``. Minari's layout: episode i holds ``observations`` of length T + 1 (the first one
included) and ``actions``, ``rewards``, ``terminations``, ``truncations`` of length T; ``load_demos`` checks
that, and that the dataset matches the env (id, spaces) and is not empty, and returns per-transition arrays
``obs = observations[:-1]``, ``actions``, ``next_obs = observations[1:]``, ``terminated``.

Recording: Minari's ``DataCollector`` wrapper needs jax (``minari[create]``: jax + jaxlib, about 90 MB, only
for a ``tree_map`` over each step) for its step buffers, so :func:`record_dataset` runs the episodes itself and
writes them with Minari's ``create_dataset_from_buffers``: the same storage, metadata and per-episode
attributes (seed, ``rewards_sum`` ...) as the collector's ``create_dataset``.
"""

from __future__ import annotations

import json
import os
import shutil
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib import metadata as _metadata
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from rlkit.envs.factory import make_env

__all__ = [
    "DATASETS_ENV",
    "Demos",
    "DemosError",
    "dataset_files",
    "datasets_path",
    "find_dataset",
    "load_demos",
    "minari_dir",
    "record_dataset",
    "register_dataset",
]

DATASETS_ENV = "MINARI_DATASETS_PATH"  # where Minari reads and writes datasets
MINARI_SUBDIR = "minari"  # rlkit's MINARI_DATASETS_PATH, under the data directory
RLKIT_METADATA_KEY = "rlkit"  # the provenance record_dataset adds to Minari's metadata.json

Policy = Callable[[np.ndarray], Any]


class DemosError(ValueError):
    """A demonstration dataset that cannot be used as it is: the wrong env, empty, or malformed episodes."""


def minari_dir() -> Path:
    """rlkit's Minari datasets folder: ``data/minari`` under :func:`rlkit.data.data_dir` (``$RLKIT_DATA``)."""
    from rlkit.data import data_dir

    return data_dir() / MINARI_SUBDIR


@contextmanager
def datasets_path(path: str | Path) -> Iterator[Path]:
    """Within the block, ``MINARI_DATASETS_PATH`` is ``path`` (Minari reads it at each call); restored after."""
    before = os.environ.get(DATASETS_ENV)
    os.environ[DATASETS_ENV] = str(Path(path))
    try:
        yield Path(path)
    finally:
        if before is None:
            os.environ.pop(DATASETS_ENV, None)
        else:
            os.environ[DATASETS_ENV] = before


def _roots(path: str | Path | None) -> list[Path]:
    """The Minari roots to search, in order: ``path``; else ``$MINARI_DATASETS_PATH`` (if set), then rlkit's."""
    if path is not None:
        return [Path(path)]
    roots = [Path(os.environ[DATASETS_ENV])] if os.environ.get(DATASETS_ENV) else []
    roots.append(minari_dir())
    unique: list[Path] = []
    for root in roots:
        if all(root.resolve() != r.resolve() for r in unique):
            unique.append(root)
    return unique


def find_dataset(dataset_id: str, path: str | Path | None = None) -> Path:
    """The Minari root (a ``MINARI_DATASETS_PATH``) holding ``dataset_id``, searched as :func:`load_demos` does;
    FileNotFoundError naming the folders searched and how to get the dataset otherwise."""
    roots = _roots(path)
    for root in roots:
        if (root / dataset_id / "data").is_dir():
            return root
    searched = ", ".join(str(r) for r in roots)
    raise FileNotFoundError(
        f"no Minari dataset {dataset_id!r} in {searched}. Record one with "
        f"rlkit.imitation.record_dataset({dataset_id!r}, env_id, policy, n_episodes, seeds), or, for a Farama "
        f"dataset, download it on a machine with internet (`minari download {dataset_id}`) and point "
        f"{DATASETS_ENV} (or path=) at the folder that holds it (nothing is downloaded here)")


def dataset_files(dataset_id: str, path: str | Path | None = None) -> list[Path]:
    """Every file of the dataset ``dataset_id`` (its ``data/`` folder), sorted: what :func:`register_dataset`
    records in the manifest."""
    root = find_dataset(dataset_id, path)
    return sorted(p for p in (root / dataset_id).rglob("*") if p.is_file())


# ------------------------------------------------------------------ recording


def _versions() -> dict[str, str]:
    """rlkit's provenance versions (python, torch, numpy, gymnasium, mujoco) plus minari and h5py."""
    from rlkit.data import versions

    out = versions()
    for dist in ("minari", "h5py"):
        try:
            out[dist] = _metadata.version(dist)
        except _metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _episode_seeds(seeds: int | Sequence[int], n_episodes: int) -> list[int]:
    if isinstance(n_episodes, bool) or int(n_episodes) != n_episodes or n_episodes < 1:
        raise ValueError(f"record_dataset: n_episodes must be a whole number >= 1, got {n_episodes!r}")
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        return [int(seeds) + i for i in range(int(n_episodes))]
    out = [int(s) for s in seeds]
    if len(out) != n_episodes:
        raise ValueError(f"record_dataset: {len(out)} seeds for {n_episodes} episodes; pass one seed per episode, "
                         "or one int (episode i is reset with seed + i)")
    if len(set(out)) != len(out):
        raise ValueError(f"record_dataset: the episode seeds must be distinct, got {out}")
    return out


def _as_policy(policy: Any, env: gym.Env, obs_normalizer: Any) -> Policy:
    """A numpy policy from ``policy``: ``"random"`` (the action space's seeded ``sample``), an rlkit actor
    (anything with ``act(obs, deterministic)``, run deterministically) or a function obs -> action."""
    if isinstance(policy, str):
        if policy != "random":
            raise ValueError(f"record_dataset: policy must be a function, an rlkit actor or 'random', got {policy!r}")
        return lambda obs: env.action_space.sample()
    if callable(getattr(policy, "act", None)):
        from rlkit.evaluation import torch_policy

        fn = torch_policy(policy, deterministic=True)
    elif callable(policy):
        fn = policy
    else:
        raise TypeError(f"record_dataset: policy must be a function obs -> action, an rlkit actor or 'random', "
                        f"got {type(policy).__name__}")
    if obs_normalizer is None:
        return fn
    return lambda obs: fn(obs_normalizer.normalize(obs))  # the dataset keeps the raw observations


def record_dataset(
    dataset_id: str,
    env_id: str,
    policy: Any,
    n_episodes: int,
    seeds: int | Sequence[int],
    *,
    path: str | Path | None = None,
    metadata: Mapping[str, Any] | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    obs_normalizer: Any = None,
    algorithm_name: str = "unknown",
    author: str = "rlkit",
    author_email: str = "rlkit course kit (no email)",
    code_permalink: str = "rlkit/imitation/demos.py (record_dataset)",
    description: str | None = None,
    overwrite: bool = False,
) -> Path:
    """Run ``policy`` for ``n_episodes`` seeded episodes of ``env_id`` and write them as the Minari dataset
    ``dataset_id`` under ``path`` (default rlkit's ``data/minari``); return the dataset's folder.

    policy: a function (one raw observation -> one action), an rlkit actor (run deterministically, with
        ``obs_normalizer`` applied, never updated, when given) or ``"random"`` (the action space's sampler,
        seeded with the first episode seed). Box actions are clipped to the bounds before ``env.step`` (as
        :func:`rlkit.evaluation.evaluate` does) and stored as applied.
    seeds: one reset seed per episode, or an int (episode i gets ``seeds + i``); Minari stores each.
    metadata: JSON-able provenance (the policy, its return, the training seed, ...), stored in the dataset's
        ``metadata.json`` under ``"rlkit"`` beside what this function adds itself (env id, seeds, versions,
        the recorded episodes' returns).
    algorithm_name, author, author_email, code_permalink, description: Minari's own metadata fields.
    overwrite: replace an existing dataset of that id (Minari refuses to overwrite one otherwise).

    Episodes end on termination or on the env's time limit; Minari's ``ref_min_score`` / ``ref_max_score``
    are not computed (Minari would run 100 more episodes for them).
    """
    import minari
    from minari.data_collector import EpisodeBuffer
    from minari.data_collector.callbacks import EpisodeMetadataCallback
    from minari.dataset.minari_dataset import parse_dataset_id

    from rlkit.evaluation import _to_env_action

    parse_dataset_id(dataset_id)  # Minari's ValueError for a malformed id, before any episode is run
    episode_seeds = _episode_seeds(seeds, n_episodes)
    extra = dict(metadata or {})
    try:
        json.dumps(extra)
    except TypeError as err:
        raise TypeError(f"record_dataset: metadata must be JSON-able (str, numbers, lists, dicts): {err}") from err
    root = Path(path) if path is not None else minari_dir()
    target = root / dataset_id
    if target.exists():
        if not overwrite:
            raise FileExistsError(f"a Minari dataset {dataset_id!r} already exists at {target}; pass overwrite=True to "
                                  "replace it, or bump the version (-v1, -v2, ...)")
        shutil.rmtree(target)

    env = make_env(env_id, **dict(env_kwargs or {}))  # rlkit's: MuJoCo's settotalmass warning dropped
    act = _as_policy(policy, env, obs_normalizer)
    env.action_space.seed(episode_seeds[0])
    buffers = []
    try:
        for i, seed in enumerate(episode_seeds):
            obs, _ = env.reset(seed=seed)
            observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
            done = False
            while not done:
                action = _to_env_action(act(obs), env.action_space)
                obs, r, terminated, truncated, _info = env.step(action)
                observations.append(obs)
                actions.append(np.asarray(action))
                rewards.append(float(r))
                terminations.append(bool(terminated))
                truncations.append(bool(truncated))
                done = bool(terminated or truncated)
            buffers.append(EpisodeBuffer(id=i, seed=seed, observations=observations, actions=actions,
                                         rewards=rewards, terminations=terminations, truncations=truncations,
                                         infos={}))
        returns = [float(np.sum(b.rewards)) for b in buffers]
        lengths = [len(b.rewards) for b in buffers]
        extra = {"env_id": env_id, "env_kwargs": dict(env_kwargs or {}), "seeds": episode_seeds,
                 "versions": _versions(), "episode_returns": returns, "episode_lengths": lengths,
                 "mean_return": float(np.mean(returns)), **extra}
        json.dumps(extra)
        root.mkdir(parents=True, exist_ok=True)
        with datasets_path(root), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*is set to None", category=UserWarning)
            dataset = minari.create_dataset_from_buffers(
                dataset_id, buffers, env=env, eval_env=env.spec, algorithm_name=algorithm_name, author=author,
                author_email=author_email, code_permalink=code_permalink,
                description=description or f"{n_episodes} episodes of {env_id} from {algorithm_name}, by rlkit",
                requirements=[f"{name}=={v}" for name, v in _versions().items() if name != "python"],
            )
            storage = dataset.storage  # as DataCollector.create_dataset: per-episode return statistics
            storage.update_episode_metadata(storage.apply(EpisodeMetadataCallback()))
            storage.update_metadata({RLKIT_METADATA_KEY: extra})
    finally:
        env.close()
    return target


def register_dataset(dataset_id: str, provenance: Mapping[str, Any], path: str | Path | None = None) -> list[str]:
    """Record every file of the dataset (under rlkit's data directory), and the ``namespace_metadata.json`` of
    its namespaces, in ``data/MANIFEST.json`` with checksums and ``provenance`` (``command`` required; see
    :func:`rlkit.data.register`); the manifest keys."""
    from rlkit.data import _key, register

    root = Path(path) if path is not None else minari_dir()
    parts = dataset_id.split("/")[:-1]
    namespaces = [root.joinpath(*parts[:i], "namespace_metadata.json") for i in range(1, len(parts) + 1)]
    files = [f for f in namespaces if f.is_file()] + dataset_files(dataset_id, root)
    for file in files:
        register(file, provenance)
    return [_key(f) for f in files]


def _verify_registered(files: Sequence[Path]) -> None:
    """Check the files of a dataset in rlkit's data directory against the manifest where they are listed."""
    from rlkit.data import _key, manifest, verify

    entries = manifest()
    for file in files:
        try:
            key = _key(file)
        except ValueError:
            return  # outside rlkit's data directory: a user's own dataset, nothing registered
        if key in entries:
            verify(key)


# ------------------------------------------------------------------ loading


@dataclass
class Demos:
    """Demonstrations as per-transition numpy arrays (N transitions over E episodes), episode by episode.

    ``obs``, ``next_obs``: ``(N, obs_dim)`` float32, built from each episode's ``observations[:-1]`` and
    ``observations[1:]`` (``next_obs`` is the true next observation, also at a time limit). ``actions``:
    ``(N, act_dim)`` float32 (Box) or ``(N,)`` int64 (Discrete). ``rewards``: ``(N,)`` float32 (the env's,
    unused by imitation). ``terminated`` / ``truncated``: ``(N,)`` bool, True only at an episode's last step.
    ``episode_returns`` ``(E,)`` float64 and ``episode_lengths`` ``(E,)`` int64: per episode.
    """

    obs: np.ndarray
    actions: np.ndarray
    next_obs: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    episode_returns: np.ndarray
    episode_lengths: np.ndarray
    dataset_id: str
    env_id: str
    observation_space: gym.Space
    action_space: gym.Space
    metadata: dict[str, Any] = field(default_factory=dict)  # what record_dataset stored under "rlkit" ({} else)

    def __len__(self) -> int:
        return len(self.obs)

    @property
    def n_episodes(self) -> int:
        return len(self.episode_lengths)

    @property
    def mean_return(self) -> float:
        """The mean episode return of the demonstrations (the expert's score to imitate)."""
        return float(np.mean(self.episode_returns))

    @property
    def episode_starts(self) -> np.ndarray:
        """The index of each episode's first transition, ``(E,)``."""
        return np.concatenate([[0], np.cumsum(self.episode_lengths)[:-1]]).astype(np.int64)

    @property
    def variable_horizon(self) -> bool:
        """Whether episodes end by termination or differ in length: where GAIL's reward sign leaks information
        (``imitation`` refuses such envs unless ``allow_variable_horizon=True``)."""
        return bool(self.terminated.any()) or len(set(self.episode_lengths.tolist())) > 1

    def __repr__(self) -> str:
        return (f"Demos({self.dataset_id!r} on {self.env_id}: {len(self)} transitions in {self.n_episodes} "
                f"episodes, mean return {self.mean_return:.2f})")


def _check_spaces(dataset: Any, env: gym.Env, dataset_id: str, env_id: str) -> None:
    for what, ds_space, env_space in (("observation", dataset.observation_space, env.observation_space),
                                      ("action", dataset.action_space, env.action_space)):
        if ds_space == env_space:
            continue
        detail = f"dataset {ds_space}, env {env_space}"
        if isinstance(ds_space, gym.spaces.Box) and isinstance(env_space, gym.spaces.Box):
            if ds_space.shape != env_space.shape:
                detail = f"shape {ds_space.shape} in the dataset, {env_space.shape} in {env_id}"
            elif ds_space.dtype != env_space.dtype:
                detail = f"dtype {ds_space.dtype} in the dataset, {env_space.dtype} in {env_id}"
            else:
                detail = (f"bounds differ: dataset [{ds_space.low}, {ds_space.high}], "
                          f"env [{env_space.low}, {env_space.high}]")
        raise DemosError(f"{dataset_id}: its {what} space does not match {env_id}'s ({detail}). Load it with the env "
                         "it was recorded on (dataset.env_spec), or record a dataset on this env")
    if not isinstance(env.observation_space, gym.spaces.Box) or len(env.observation_space.shape) != 1:
        raise DemosError(f"{dataset_id}: load_demos handles flat Box observations only, got {env.observation_space}; "
                         "flatten them (gymnasium.wrappers.FlattenObservation) before recording")
    if not isinstance(env.action_space, (gym.spaces.Box, gym.spaces.Discrete)):
        raise DemosError(f"{dataset_id}: load_demos handles Box or Discrete actions, got {env.action_space}")


def _check_episode(episode: Any, k: int, dataset_id: str) -> None:
    """Minari's layout for one episode, or a DemosError naming the episode, the problem and the fix."""
    obs, actions = np.asarray(episode.observations), np.asarray(episode.actions)
    where = f"{dataset_id}: episode {episode.id} (the {k + 1}th loaded)"
    if len(obs) != len(actions) + 1:
        raise DemosError(f"{where} has {len(obs)} observations and {len(actions)} actions; Minari stores T + 1 "
                         "observations (the first one included) for T actions. The episode was written without "
                         "its reset observation or cut after a step: record it again")
    for name in ("rewards", "terminations", "truncations"):
        n = len(np.asarray(getattr(episode, name)))
        if n != len(actions):
            raise DemosError(f"{where} has {n} {name} for {len(actions)} actions; each step has one of each")
    if len(actions) == 0:
        raise DemosError(f"{where} has no steps; drop it (dataset.filter_episodes) or record it again")
    ended = np.asarray(episode.terminations, dtype=bool) | np.asarray(episode.truncations, dtype=bool)
    if ended[:-1].any():
        step = int(np.argmax(ended[:-1]))
        raise DemosError(f"{where} ends at step {step} of {len(actions)} (terminated or truncated before its last "
                         "step): several episodes were written as one, so (s, s') pairs would cross episodes")
    for name, arr in (("observations", obs), ("actions", actions), ("rewards", np.asarray(episode.rewards))):
        if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
            row = int(np.argwhere(~np.isfinite(arr))[0][0])
            raise DemosError(f"{where} has NaN or inf {name} at step {row}: the simulator blew up while recording; "
                             "drop the episode or record it again")


def load_demos(
    dataset_id: str,
    env_id: str,
    n_episodes: int | None = None,
    *,
    path: str | Path | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    verify: bool = True,
) -> Demos:
    """The first ``n_episodes`` (all when None) episodes of the Minari dataset ``dataset_id`` as :class:`Demos`,
    checked against ``env_id``.

    Found as :func:`find_dataset` says (``path``, else ``$MINARI_DATASETS_PATH``, then rlkit's ``data/minari``)
    and read with ``minari.load_dataset`` (never downloading). A dataset whose files are registered in
    ``data/MANIFEST.json`` is checked against its checksums first (``verify``). Raises
    :class:`DemosError` (a ValueError) when the dataset's env id or spaces differ from ``env_id``'s (made with
    ``env_kwargs``), when it has no episodes (or fewer than ``n_episodes``), and when an episode breaks
    Minari's layout (observations not one longer than actions, an end before the last step, NaN).
    """
    import minari

    root = find_dataset(dataset_id, path)
    if verify:
        _verify_registered(sorted(p for p in (root / dataset_id).rglob("*") if p.is_file()))
    with datasets_path(root):
        dataset = minari.load_dataset(dataset_id, download=False)
    spec_id = dataset.env_spec.id if dataset.env_spec is not None else None
    if spec_id is not None and spec_id != env_id:
        raise DemosError(f"{dataset_id} was recorded on {spec_id}, not {env_id}: load it with "
                         f"load_demos({dataset_id!r}, {spec_id!r}), or pick a dataset of {env_id}")
    env = make_env(env_id, **dict(env_kwargs or {}))  # rlkit's: MuJoCo's settotalmass warning dropped
    try:
        _check_spaces(dataset, env, dataset_id, env_id)
    finally:
        env.close()
    total = dataset.total_episodes
    if total == 0 or dataset.total_steps == 0:
        raise DemosError(f"{dataset_id} is empty ({total} episodes, {dataset.total_steps} steps): record episodes "
                         "into it (record_dataset) or pick another dataset")
    if n_episodes is None:
        n_episodes = total
    if isinstance(n_episodes, bool) or int(n_episodes) != n_episodes or not 1 <= n_episodes <= total:
        raise DemosError(f"n_episodes must be a whole number from 1 to {total} (the episodes in {dataset_id}), "
                         f"got {n_episodes!r}")
    discrete = isinstance(dataset.action_space, gym.spaces.Discrete)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "actions", "next_obs", "rewards", "term", "trunc")}
    returns, lengths = [], []
    for k, episode in enumerate(dataset.iterate_episodes(dataset.episode_indices[: int(n_episodes)])):
        _check_episode(episode, k, dataset_id)
        observations = np.asarray(episode.observations)
        rewards = np.asarray(episode.rewards, dtype=np.float64)
        parts["obs"].append(observations[:-1])
        parts["next_obs"].append(observations[1:])
        parts["actions"].append(np.asarray(episode.actions))
        parts["rewards"].append(rewards)
        parts["term"].append(np.asarray(episode.terminations, dtype=bool))
        parts["trunc"].append(np.asarray(episode.truncations, dtype=bool))
        returns.append(float(rewards.sum()))
        lengths.append(len(rewards))
    actions = np.concatenate(parts["actions"])
    actions = actions.astype(np.int64).reshape(-1) if discrete else actions.astype(np.float32).reshape(len(actions), -1)
    extra = dataset.storage.metadata.get(RLKIT_METADATA_KEY, {})
    return Demos(
        obs=np.concatenate(parts["obs"]).astype(np.float32),
        actions=actions,
        next_obs=np.concatenate(parts["next_obs"]).astype(np.float32),
        rewards=np.concatenate(parts["rewards"]).astype(np.float32),
        terminated=np.concatenate(parts["term"]),
        truncated=np.concatenate(parts["trunc"]),
        episode_returns=np.asarray(returns, dtype=np.float64),
        episode_lengths=np.asarray(lengths, dtype=np.int64),
        dataset_id=dataset_id,
        env_id=env_id,
        observation_space=dataset.observation_space,
        action_space=dataset.action_space,
        metadata=dict(extra) if isinstance(extra, Mapping) else {},
    )

