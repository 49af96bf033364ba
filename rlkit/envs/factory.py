"""One entry point, ``make_env``, for Gymnasium ids and dm_control suite tasks (``"dmc:<domain>-<task>"``)."""

from __future__ import annotations

import difflib
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym

__all__ = ["DMC_PREFIX", "make_env", "parse_dmc_id", "quiet_settotalmass"]

GO2_PREFIX = "go2:"
DMC_PREFIX = "dmc:"

# MuJoCo 4 warns at every compile that the compiler attribute `settotalmass` is deprecated. gymnasium's
# half_cheetah.xml and dm_control's cheetah.xml still set it, so every HalfCheetah env printed the warning
# (27 times in notebook 03). MuJoCo writes it from C (mju_warning: stderr and MUJOCO_LOG.TXT in the working
# directory), where no Python filter sees it; while make_env builds an env, MuJoCo's warning hook drops exactly
# this message and passes every other one on as MuJoCo would. The model is the original one: masses unchanged.
SILENCED_MUJOCO_WARNINGS = ("compiler attribute 'settotalmass' is deprecated",)


@contextmanager
def quiet_settotalmass() -> Iterator[None]:
    """While inside, MuJoCo's ``settotalmass`` deprecation warning is dropped; every other warning still shows."""
    import mujoco

    previous: Callable[[str], None] | None = mujoco.get_mju_user_warning()

    def warn(msg: str) -> None:
        if msg.startswith(SILENCED_MUJOCO_WARNINGS):
            return
        if previous is not None:
            previous(msg)
            return
        mujoco.mju_writeLog("WARNING", msg)  # what MuJoCo does without a hook
        sys.stderr.write(f"WARNING: {msg}\n\n")
        sys.stderr.flush()

    mujoco.set_mju_user_warning(warn)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def _compiles_mujoco(env_id: str) -> bool:
    """Whether creating ``env_id`` may compile a MuJoCo model (without importing MuJoCo for CartPole)."""
    if env_id.startswith(DMC_PREFIX) or "mujoco" in sys.modules:
        return True
    try:
        entry_point = gym.spec(env_id).entry_point
    except Exception:  # an unknown id: gym.make raises the real error below
        return False
    return isinstance(entry_point, str) and "mujoco" in entry_point


_UNKNOWN_ID_ERRORS = (
    gym.error.NameNotFound,
    gym.error.VersionNotFound,
    gym.error.NamespaceNotFound,
    gym.error.UnregisteredEnv,
)


def _dmc_task_ids() -> list[str]:
    from rlkit.envs.dmc import suite_tasks  # via rlkit.envs.dmc, which sets MUJOCO_GL before dm_control loads

    return [f"{DMC_PREFIX}{domain}-{task}" for domain, task in suite_tasks()]


def _unknown_id_error(env_id: str, reason: str = "") -> ValueError:
    """A ValueError that names ``env_id``, suggests close matches and explains how valid ids are spelled."""
    candidates = [*gym.registry.keys(), *_dmc_task_ids()]
    matches = difflib.get_close_matches(env_id, candidates, n=3, cutoff=0.5)
    if not matches:  # e.g. "cartpole-swingup" without the prefix: match case-insensitively too
        lowered = {c.lower(): c for c in candidates}
        matches = [
            lowered[m] for m in difflib.get_close_matches(env_id.lower(), list(lowered), n=3, cutoff=0.5)
        ]
    hint = f" Did you mean {' or '.join(repr(m) for m in matches)}?" if matches else ""
    detail = f" ({reason})" if reason else ""
    return ValueError(
        f"Unknown environment id {env_id!r}{detail}.{hint} Gymnasium ids are written like 'CartPole-v1' or "
        f"'HalfCheetah-v5' (see gymnasium.pprint_registry()); dm_control suite tasks are written "
        f"'{DMC_PREFIX}<domain>-<task>', e.g. '{DMC_PREFIX}cartpole-swingup' (see dm_control.suite.ALL_TASKS)"
        "."
    )


def parse_dmc_id(env_id: str) -> tuple[str, str]:
    """Split ``"dmc:<domain>-<task>"`` into ``(domain, task)``; ValueError if it is not a suite task."""
    from rlkit.envs.dmc import suite_tasks

    body = env_id[len(DMC_PREFIX) :]
    domain, sep, task = body.partition("-")
    if not sep or (domain, task) not in set(suite_tasks()):
        raise _unknown_id_error(env_id, "not a dm_control suite task")
    return domain, task


def make_env(env_id: str, seed: int | None = None, render_mode: str | None = None, **kwargs: Any) -> gym.Env:
    """Create an env from a Gymnasium id or ``"dmc:<domain>-<task>"``; seed it when ``seed`` is given.

    Extra ``kwargs`` go to ``gym.make`` (e.g. ``max_episode_steps``) or to :class:`~rlkit.envs.dmc.DMCEnv`
    (e.g. ``time_limit``, ``height``, ``width``). Seeding resets the env and seeds its spaces.
    """
    if env_id.startswith(GO2_PREFIX):  # the bundled Go2 robot, one env (the batched one is make_vec_env's)
        from rlkit.envs.go2 import make_go2_env

        return make_go2_env(env_id, seed=seed, render_mode=render_mode, **kwargs)
    if _compiles_mujoco(env_id):
        with quiet_settotalmass():
            env = _make(env_id, seed, render_mode, kwargs)
    else:
        env = _make(env_id, seed, render_mode, kwargs)
    if seed is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
        env.observation_space.seed(seed)
    return env


def _make(env_id: str, seed: int | None, render_mode: str | None, kwargs: dict[str, Any]) -> gym.Env:
    """A dm_control task (seeded) or ``gym.make`` with rlkit's error messages; ``make_env`` seeds the rest."""
    if env_id.startswith(DMC_PREFIX):
        from rlkit.envs.dmc import DMCEnv

        domain, task = parse_dmc_id(env_id)
        return DMCEnv(domain, task, seed=seed, render_mode=render_mode, **kwargs)
    try:
        return gym.make(env_id, render_mode=render_mode, **kwargs)
    except _UNKNOWN_ID_ERRORS as err:
        raise _unknown_id_error(env_id) from err
    except ModuleNotFoundError as err:  # "<module>:<Env>" ids import <module> first, e.g. a "dmx:" typo
        module = env_id.partition(":")[0]
        missing = err.name or getattr(err.__cause__, "name", None)
        if ":" not in env_id or missing != module:
            raise
        raise _unknown_id_error(env_id, f"no module named {module!r} to register it") from err
