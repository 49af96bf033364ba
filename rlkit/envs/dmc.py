"""dm_control suite tasks as Gymnasium environments (flat float32 observations, Box actions).

dm_control ends every suite episode at a time limit, which is a truncation (bootstrap from V(s')), not a
termination; only a task's own termination signal (discount 0) is reported as ``terminated``.
"""

from __future__ import annotations

import os
import sys
from typing import Any

if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must be set before dm_control is imported

import gymnasium as gym
import numpy as np
from dm_control import suite
from gymnasium import spaces

__all__ = ["DMCEnv", "suite_tasks"]


def suite_tasks() -> tuple[tuple[str, str], ...]:
    """All ``(domain, task)`` pairs of the dm_control suite (``suite.ALL_TASKS``)."""
    return tuple(suite.ALL_TASKS)


def _flatten(observation: dict[str, Any]) -> np.ndarray:
    """Concatenate an (ordered) dict of observation arrays into one float32 vector."""
    parts = [np.asarray(v, dtype=np.float64).ravel() for v in observation.values()]
    return np.concatenate(parts).astype(np.float32)


class DMCEnv(gym.Env[np.ndarray, np.ndarray]):
    """A dm_control suite task (``suite.load(domain, task)``) behind the Gymnasium ``Env`` API."""

    # Class-level like every gymnasium env (gym.Env declares it so); __init__ sets the task's own render_fps.
    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}  # noqa: RUF012

    def __init__(
        self,
        domain: str,
        task: str,
        seed: int | None = None,
        render_mode: str | None = None,
        height: int = 240,
        width: int = 320,
        camera_id: int = 0,
        time_limit: float | None = None,
        task_kwargs: dict[str, Any] | None = None,
        environment_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        task_kwargs = {**(task_kwargs or {}), "random": seed}
        if time_limit is not None:  # every suite task function takes time_limit (seconds)
            task_kwargs["time_limit"] = float(time_limit)
        environment_kwargs = dict(environment_kwargs or {})
        self.domain, self.task = domain, task
        self._env = suite.load(domain, task, task_kwargs=task_kwargs, environment_kwargs=environment_kwargs)
        self.render_mode = render_mode
        self.height, self.width, self.camera_id = int(height), int(width), int(camera_id)
        self.metadata = {**type(self).metadata, "render_fps": round(1.0 / self._env.control_timestep())}

        obs_dim = sum(int(np.prod(s.shape)) for s in self._env.observation_spec().values())
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float32)
        spec = self._env.action_spec()
        low = np.broadcast_to(spec.minimum, spec.shape).astype(np.float32)
        high = np.broadcast_to(spec.maximum, spec.shape).astype(np.float32)
        self.action_space = spaces.Box(low=low, high=high, dtype=np.float32)

    @property
    def physics(self) -> Any:
        """The underlying MuJoCo ``Physics`` (for rendering or inspecting state)."""
        return self._env.physics

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; a ``seed`` reseeds the task RNG, so equal seeds give equal initial states."""
        super().reset(seed=seed)
        if seed is not None:
            self._env.task.random.seed(seed)
        time_step = self._env.reset()
        return _flatten(time_step.observation), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` (clipped to the action bounds) for one control step."""
        action = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        time_step = self._env.step(action)
        discount = 1.0 if time_step.discount is None else float(time_step.discount)
        terminated = bool(time_step.last() and discount == 0.0)
        truncated = bool(time_step.last() and not terminated)
        reward = 0.0 if time_step.reward is None else float(time_step.reward)
        return _flatten(time_step.observation), reward, terminated, truncated, {"discount": discount}

    def render(self) -> np.ndarray | None:
        """An ``(height, width, 3)`` uint8 frame from ``camera_id`` when ``render_mode="rgb_array"``."""
        if self.render_mode is None:
            gym.logger.warn("DMCEnv.render() called without a render_mode; pass render_mode='rgb_array'.")
            return None
        return self._env.physics.render(height=self.height, width=self.width, camera_id=self.camera_id)

    def close(self) -> None:
        """Release the physics (safe to call more than once)."""
        env = getattr(self, "_env", None)
        if env is not None:
            env.close()
            self._env = None
        super().close()
