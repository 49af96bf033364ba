"""Reference solutions of the Go2 lab's observation and five reward terms (notebook 09; instructor-only).

Students write ``observation(state)`` (the 48-D layout of legged_gym / Playground) and the terms
``tracking_lin_vel``, ``tracking_ang_vel``, ``feet_air_time``, ``foot_clearance`` and ``action_rate``
(and, in notebook 07, AMP's 43-D ``amp_observation`` of the same state). The
public half, :mod:`rlkit.envs.go2_rewards`, holds every other term, the term names (``TERM_NAMES``,
``STUDENT_TERMS``), ``RewardParams``, the presets and the weighted sum; the env takes these functions when it
is not given the student's (``Go2VecEnv(observation_fn=..., reward_fns=...)``) and this module is installed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rlkit.envs.go2_rewards import RewardParams, _moving

if TYPE_CHECKING:
    from rlkit.envs.go2 import Go2State

__all__ = [
    "REWARD_FNS",
    "action_rate",
    "amp_observation",
    "feet_air_time",
    "foot_clearance",
    "observation",
    "tracking_ang_vel",
    "tracking_lin_vel",
]


def observation(s: Go2State) -> np.ndarray:
    """The 48-D policy observation of legged_gym / Playground, in SI units (rlkit's PPO normalizes them):

    base linear velocity (3, body frame), base angular velocity (3, body frame), projected gravity (3),
    command (3), joint positions - default pose (12), joint velocities (12), last action (12).
    """
    return np.concatenate(
        [s.base_lin_vel, s.base_ang_vel, s.projected_gravity, s.command, s.joint_pos - s.default_pose,
         s.joint_vel, s.action],
        axis=1,
    ).astype(np.float32)


def amp_observation(s: Go2State) -> np.ndarray:
    """AMP's 43-D state features of AMP_for_hardware's ``get_amp_observations`` (notebook 07): joint positions
    (12), feet positions in the base frame (12), base linear velocity (3, body frame), base angular velocity
    (3, body frame), joint velocities (12), base height (1)."""
    from rlkit.envs.go2 import quat_rotate_inverse

    n = len(s.base_pos)
    rel = (s.foot_pos - s.base_pos[:, None, :]).reshape(n * 4, 3)  # foot - base, world frame
    feet = quat_rotate_inverse(np.repeat(s.base_quat, 4, axis=0), rel).reshape(n, 12)  # R^T (p_foot - p_base)
    return np.concatenate(
        [s.joint_pos, feet, s.base_lin_vel, s.base_ang_vel, s.joint_vel, s.base_pos[:, 2:3]], axis=1
    ).astype(np.float32)


def tracking_lin_vel(s: Go2State, p: RewardParams) -> np.ndarray:
    """exp(-|c_xy - v_b,xy|^2 / sigma): 1 at perfect planar velocity tracking (LG, PG; +1.0)."""
    err = np.sum(np.square(s.command[:, :2] - s.base_lin_vel[:, :2]), axis=1)
    return np.exp(-err / p.tracking_sigma)


def tracking_ang_vel(s: Go2State, p: RewardParams) -> np.ndarray:
    """exp(-(c_yaw - w_b,z)^2 / sigma): 1 at perfect yaw-rate tracking (LG, PG; +0.5)."""
    return np.exp(-np.square(s.command[:, 2] - s.base_ang_vel[:, 2]) / p.tracking_sigma)


def action_rate(s: Go2State, p: RewardParams) -> np.ndarray:
    """|a_t - a_{t-1}|^2: jerky actions (LG, PG -0.01)."""
    return np.sum(np.square(s.action - s.last_action), axis=1)


def feet_air_time(s: Go2State, p: RewardParams) -> np.ndarray:
    """sum over feet touching down now of (swing time - T), only while |c_xy| > threshold (LG +1.0, T 0.5 s).

    Rewards long steps; with T = 0.5 a swing shorter than 0.5 s costs. See
    :func:`rlkit.envs.go2_rewards.update_air_time`.
    """
    per_foot = (s.touchdown_air_time - p.air_time_target) * s.first_contact
    return np.sum(per_foot, axis=1) * _moving(s, p)


def foot_clearance(s: Go2State, p: RewardParams) -> np.ndarray:
    """sum |h_foot - h*| * sqrt(|v_foot,xy|): moving feet should be at h* above the ground (PG, mjlab -2.0).

    h_foot is the foot's clearance (sphere bottom above the floor), so a planted foot (v = 0) costs nothing
    and a foot dragged along the ground costs h* per sqrt(m/s).
    """
    speed = np.linalg.norm(s.foot_vel[:, :, :2], axis=2)
    return np.sum(np.abs(s.foot_height - p.foot_clearance_target) * np.sqrt(speed), axis=1)


REWARD_FNS = {fn.__name__: fn for fn in (tracking_lin_vel, tracking_ang_vel, feet_air_time, foot_clearance,
                                         action_rate)}
