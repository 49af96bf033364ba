"""Seeding and RNG-state capture for reproducible runs and exactly resumable checkpoints.

``seed_everything`` seeds every global generator an RL script touches (python ``random``, numpy's global
generator, torch) plus an environment and its spaces. ``rng_state`` / ``set_rng_state`` snapshot and restore
those global generators in a form ``torch.load(weights_only=True)`` accepts (tensors, ints, floats, dicts).
"""

from __future__ import annotations

import os
import random
from typing import Any

import gymnasium as gym
import numpy as np
import torch

__all__ = ["generator_state", "rng_state", "seed_everything", "set_generator_state", "set_rng_state"]


def seed_everything(
    seed: int,
    env: gym.Env | gym.vector.VectorEnv | None = None,
    deterministic_torch: bool = False,
) -> np.random.Generator:
    """Seed python, numpy's global RNG, torch and optionally an env and its spaces; return a new Generator.

    A vector env's ``reset(seed=seed)`` seeds sub-env i with ``seed + i``. ``deterministic_torch=True`` also
    switches torch to deterministic kernels (slower; it only turns the setting on, never off).
    """
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    if deterministic_torch:
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")  # required by deterministic cuBLAS
        torch.use_deterministic_algorithms(True)
        torch.backends.cudnn.deterministic = True
        torch.backends.cudnn.benchmark = False
    if env is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
        env.observation_space.seed(seed)
        if isinstance(env, gym.vector.VectorEnv):
            env.single_action_space.seed(seed)
            env.single_observation_space.seed(seed)
    return np.random.default_rng(seed)


def _python_state() -> dict[str, Any]:
    version, internal, gauss_next = random.getstate()
    return {
        "version": int(version),
        "internal": torch.tensor(internal, dtype=torch.int64),
        "gauss_next": gauss_next,
    }


def _set_python_state(state: dict[str, Any]) -> None:
    internal = tuple(int(v) for v in torch.as_tensor(state["internal"]).tolist())
    random.setstate((int(state["version"]), internal, state["gauss_next"]))


def _numpy_state() -> dict[str, Any]:
    name, keys, pos, has_gauss, cached_gaussian = np.random.get_state(legacy=True)
    return {
        "bit_generator": str(name),
        "keys": torch.from_numpy(keys.astype(np.int64)),
        "pos": int(pos),
        "has_gauss": int(has_gauss),
        "cached_gaussian": float(cached_gaussian),
    }


def _set_numpy_state(state: dict[str, Any]) -> None:
    keys = torch.as_tensor(state["keys"]).numpy().astype(np.uint32)
    np.random.set_state(
        (
            state["bit_generator"],
            keys,
            int(state["pos"]),
            int(state["has_gauss"]),
            float(state["cached_gaussian"]),
        )
    )


def rng_state() -> dict[str, Any]:
    """Snapshot python, numpy-global and torch (CPU and CUDA) RNG states as a weights_only-safe dict."""
    state: dict[str, Any] = {
        "python": _python_state(),
        "numpy": _numpy_state(),
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["torch_cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore a snapshot from :func:`rng_state`, so the next random draws repeat those after the snapshot."""
    missing = {"python", "numpy", "torch"} - set(state)
    if missing:
        raise KeyError(
            f"RNG state is missing {sorted(missing)}; pass a dict produced by rlkit.seeding.rng_state()"
        )
    _set_python_state(state["python"])
    _set_numpy_state(state["numpy"])
    torch.set_rng_state(torch.as_tensor(state["torch"], dtype=torch.uint8))
    if "torch_cuda" in state and torch.cuda.is_available():
        cuda_states = list(state["torch_cuda"])
        if len(cuda_states) == torch.cuda.device_count():
            torch.cuda.set_rng_state_all(cuda_states)


def generator_state(rng: np.random.Generator) -> dict[str, Any]:
    """The state of a numpy ``Generator`` (e.g. from ``seed_everything``) as a weights_only-safe dict."""
    return dict(rng.bit_generator.state)


def set_generator_state(rng: np.random.Generator, state: dict[str, Any]) -> None:
    """Restore a numpy ``Generator`` in place from :func:`generator_state`."""
    expected = type(rng.bit_generator).__name__
    if state.get("bit_generator") != expected:
        raise ValueError(
            f"state is for bit generator {state.get('bit_generator')!r}, this Generator uses {expected!r}"
        )
    rng.bit_generator.state = state
