"""Evaluating a Go2 walking policy: per-axis tracking error, falls, foot clearance, gait diagram, power.

``evaluate_go2(policy)`` runs 12 robots side by side, each holding one fixed command (by default
``EVAL_COMMANDS``: four speeds on each of vx, vy and yaw rate, the other two axes at zero), from the
default pose without reset noise, with a deterministic ``policy`` (an (N, D) observation batch -> (N, 12)
actions). A robot that falls stops being recorded. Everything is seeded, so the same policy gives the
same numbers.

The policy sees the robots through ``observation_fn``, the observation it was trained on: your 48-D
``observation`` from notebook 09 for the course's policies (``data/go2/joystick_policy.npz``, what
``train_go2`` trains). Left out, it is an error that asks for yours, in every install; the answer key's 48-D
observation (instructor-only) only where asked for (``observation_fn="reference"`` or the switch
``RLKIT_REFERENCE_ANSWERS=1``, see :mod:`rlkit.resolve`). No reward is computed (the evaluation
measures tracking, not the return), so no reward term is needed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rlkit.envs.go2 import Go2Config, Go2VecEnv, ObservationFn

__all__ = ["AXES", "EVAL_COMMANDS", "Go2EvalResult", "batch_policy", "evaluate_go2"]

AXES = ("vx", "vy", "yaw")
_SPEEDS = (-1.0, -0.5, 0.5, 1.0)
EVAL_COMMANDS = np.array(
    [[v, 0.0, 0.0] for v in _SPEEDS] + [[0.0, v, 0.0] for v in _SPEEDS] + [[0.0, 0.0, v] for v in _SPEEDS]
)


@dataclass
class Go2EvalResult:
    """What :func:`evaluate_go2` measured, per robot i (its command ``commands[i]``).

    ``measured`` (N, 3): mean body-frame (vx, vy, yaw rate) after the warm-up while upright;
    ``tracking_error`` (N, 3): mean |command - measured velocity| per axis over the same steps;
    ``fell`` (N,) bool, ``fall_time`` (N,) seconds (nan if it did not fall); ``foot_clearance`` (N,) mean
    peak height of the swings that ended (m, nan if no step); ``power`` (N,) mean mechanical power
    sum |tau q_dot| (W); ``contacts`` (T, N, 4) bool feet on the ground (legs FR, FL, RR, RL) and ``times``
    (T,) s: the gait diagram; ``base_velocity`` (T, N, 3) the body-frame (vx, vy, yaw rate); ``alive``
    (T, N) bool, False from a robot's fall on; ``warmup_steps`` the first steps left out of the means.
    """

    commands: np.ndarray
    measured: np.ndarray
    tracking_error: np.ndarray
    fell: np.ndarray
    fall_time: np.ndarray
    foot_clearance: np.ndarray
    power: np.ndarray
    contacts: np.ndarray
    times: np.ndarray
    base_velocity: np.ndarray
    alive: np.ndarray
    warmup_steps: int = 0

    @property
    def fall_rate(self) -> float:
        """Fraction of robots that fell."""
        return float(np.mean(self.fell))

    def axis_error(self, axis: str) -> float:
        """Mean tracking error on ``axis`` over the robots whose command is nonzero on that axis (nan if none)."""
        k = AXES.index(axis)
        rows = self.commands[:, k] != 0.0
        return float(np.mean(self.tracking_error[rows, k])) if rows.any() else float("nan")

    def duty_factor(self) -> np.ndarray:
        """(N, 4) fraction of the recorded steps each foot was on the ground."""
        alive = self.alive[:, :, None]
        return (self.contacts & alive).sum(0) / np.maximum(alive.sum(0), 1)

    def tracking_score(self) -> float:
        """The course's tracking score in percent, 100 (1 - e / |c|): e the mean over the robots of |c_xy - v_xy|,
        v_xy a robot's mean planar velocity after the warm-up, a robot that fell counted as standing still; 100
        is perfect tracking, 0 standing (or falling), 80 at 0.5 m/s is 0.1 m/s off on average."""
        v = np.where(self.fell[:, None], 0.0, self.measured[:, :2])
        c = self.commands[:, :2]
        error = float(np.mean(np.linalg.norm(c - v, axis=1)))
        return 100.0 * (1.0 - error / float(np.mean(np.linalg.norm(c, axis=1))))

    def summary(self) -> dict[str, float]:
        """Scalars for a table: fall rate, per-axis tracking error, mean foot clearance (m), mean power (W)."""
        out = {"fall_rate": self.fall_rate}
        out.update({f"error_{axis}": self.axis_error(axis) for axis in AXES})
        out["foot_clearance"] = float(np.nanmean(self.foot_clearance)) if np.isfinite(self.foot_clearance).any() \
            else float("nan")
        out["power"] = float(np.mean(self.power))
        return out


def batch_policy(actor: Any, obs_normalizer: Any = None) -> Callable[[np.ndarray], np.ndarray]:
    """A deterministic batch policy from an rlkit actor: (N, D) observations -> (N, 12) mean actions.

    Applies a frozen ``obs_normalizer`` (``RunningMeanStd``) first, as training did.
    """
    import torch

    def policy(obs: np.ndarray) -> np.ndarray:
        x = obs if obs_normalizer is None else obs_normalizer.normalize(obs)
        with torch.no_grad():
            return actor.act(torch.as_tensor(np.asarray(x, dtype=np.float32)), deterministic=True).numpy()

    return policy


def evaluate_go2(
    policy: Callable[[np.ndarray], np.ndarray],
    config: Go2Config | None = None,
    commands: np.ndarray | None = None,
    seconds: float = 10.0,
    warmup_seconds: float = 1.0,
    seed: int = 0,
    observation_fn: ObservationFn | None = None,
    reset_noise: bool = False,
) -> Go2EvalResult:
    """Run ``policy`` on one robot per row of ``commands`` (default ``EVAL_COMMANDS``, 12 robots) for ``seconds``.

    ``config`` is the training config (its gains, timestep, reset noise); ``observation_fn`` the observation
    the policy was trained on (see the module docstring). The evaluation holds commands fixed, starts at the
    default pose facing +x (with ``reset_noise``, plus the config's joint and velocity noise drawn from
    ``seed``, so that robots with the same command differ), computes no reward and never truncates.
    """
    cmds = EVAL_COMMANDS if commands is None else np.asarray(commands, dtype=np.float64).reshape(-1, 3)
    base = config if config is not None else Go2Config()
    steps = round(seconds / base.control_dt)
    noise = {} if reset_noise else {"reset_joint_noise": 0.0, "reset_velocity_noise": 0.0}
    cfg = replace(base, resample_seconds=None, random_yaw=False, reward={},
                  episode_seconds=max(base.episode_seconds, seconds + 1.0), **noise)
    env = Go2VecEnv(len(cmds), cfg, observation_fn=observation_fn, seed=seed)
    env.set_commands(cmds)
    obs, _ = env.reset(seed=seed)
    n = len(cmds)
    warmup = round(warmup_seconds / cfg.control_dt)
    alive = np.ones(n, bool)
    fall_time = np.full(n, np.nan)
    contacts = np.zeros((steps, n, 4), bool)
    base_vel = np.zeros((steps, n, 3))
    alive_log = np.zeros((steps, n), bool)
    power = np.zeros(n)
    peaks_sum, peaks_n = np.zeros(n), np.zeros(n)
    try:
        for t in range(steps):
            obs, _, terminated, _, _ = env.step(np.asarray(policy(obs), dtype=np.float64))
            s = env.last_state  # the state this step reached, before any reset
            assert s is not None
            alive &= ~terminated
            fall_time[terminated & np.isnan(fall_time)] = (t + 1) * cfg.control_dt
            alive_log[t] = alive
            contacts[t] = s.foot_contact
            base_vel[t] = np.column_stack([s.base_lin_vel[:, :2], s.base_ang_vel[:, 2]])
            power += alive * np.sum(np.abs(s.torques * s.joint_vel), axis=1)
            touch = s.first_contact & alive[:, None]
            peaks_sum += np.sum(s.touchdown_peak_height * touch, axis=1)
            peaks_n += touch.sum(1)
    finally:
        env.close()
    counted = alive_log.copy()
    counted[:warmup] = False
    k = np.maximum(counted.sum(0), 1)[:, None]
    measured = (base_vel * counted[:, :, None]).sum(0) / k
    error = (np.abs(cmds[None] - base_vel) * counted[:, :, None]).sum(0) / k
    with np.errstate(invalid="ignore", divide="ignore"):
        clearance = np.where(peaks_n > 0, peaks_sum / peaks_n, np.nan)
    return Go2EvalResult(
        commands=cmds, measured=measured, tracking_error=error, fell=~alive, fall_time=fall_time,
        foot_clearance=clearance, power=power / np.maximum(alive_log.sum(0), 1), contacts=contacts,
        times=(np.arange(steps) + 1) * cfg.control_dt, base_velocity=base_vel, alive=alive_log,
        warmup_steps=warmup,
    )
