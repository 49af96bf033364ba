"""Ornstein-Uhlenbeck exploration noise (Lillicrap et al. 2016), the original DDPG's alternative to Gaussian.

DDPG explored with temporally correlated noise, the Euler step of an Ornstein-Uhlenbeck process per env and
action dimension,

    x_{t+1} = x_t + theta (0 - x_t) dt + sigma sqrt(dt) eps_t,    eps_t ~ N(0, 1),

so that a physical system (a pendulum, a leg) is pushed in one direction for a while rather than shaken.
This discrete process is AR(1) with coefficient ``rho = 1 - theta dt``: its stationary variance is
``sigma^2 dt / (1 - rho^2)`` and its autocorrelation at lag k is ``rho^k``. The paper used theta = 0.15,
sigma = 0.2, dt = 1e-2 (x then wanders for hundreds of steps). Later work (TD3, and Spinning Up) found plain
Gaussian noise works as well; it is here so that can be checked. The state starts at 0 and is reset to 0
where an episode ended.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

__all__ = ["OrnsteinUhlenbeckNoise"]


class OrnsteinUhlenbeckNoise:
    """One OU process per env and action dimension: ``sample()`` advances it one step and returns the state."""

    def __init__(self, num_envs: int, act_dim: int, sigma: float, theta: float = 0.15, dt: float = 1e-2,
                 rng: np.random.Generator | None = None) -> None:
        if not (sigma >= 0 and theta > 0 and dt > 0 and theta * dt < 2):
            raise ValueError(f"OU noise needs sigma >= 0, theta > 0, dt > 0 and theta * dt < 2 (else it diverges); got "
                             f"sigma={sigma}, theta={theta}, dt={dt} (the DDPG paper: 0.2, 0.15, 1e-2)")
        self.sigma, self.theta, self.dt = float(sigma), float(theta), float(dt)
        self.x = np.zeros((int(num_envs), int(act_dim)))
        self.rng = rng if rng is not None else np.random.default_rng()  # a run passes its own (checkpointed) one

    @property
    def stationary_std(self) -> float:
        """The std the process settles to: sigma sqrt(dt / (1 - rho^2)), rho = 1 - theta dt."""
        rho = 1.0 - self.theta * self.dt
        return self.sigma * float(np.sqrt(self.dt / (1.0 - rho * rho)))

    def sample(self) -> np.ndarray:
        """One Euler step of every process; the new states, ``(num_envs, act_dim)`` float32."""
        eps = self.rng.standard_normal(self.x.shape)
        self.x = self.x - self.theta * self.x * self.dt + self.sigma * np.sqrt(self.dt) * eps  # theta(0 - x)dt
        return self.x.astype(np.float32)

    def reset(self, ended: Any = None) -> None:
        """Set the state of the envs whose episode ended (a bool per env; None: every env) back to 0."""
        if ended is None:
            self.x[:] = 0.0
        else:
            self.x[np.asarray(ended, dtype=bool)] = 0.0

    def state_dict(self) -> dict[str, Any]:
        """The states (a weights_only-safe tensor); the generator is the run's, which its checkpoint saves."""
        return {"x": torch.from_numpy(self.x.copy())}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        x = torch.as_tensor(state["x"]).numpy()
        if x.shape != self.x.shape:
            raise ValueError(f"the saved OU state has shape {x.shape}, this noise {self.x.shape}: same num_envs and "
                             "action dimension needed")
        self.x = x.astype(np.float64).copy()
