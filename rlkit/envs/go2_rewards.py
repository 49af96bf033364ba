"""The Go2 reward-term library: one small numpy function per term, over the whole batch of robots.

Each term ``r_k(s, p)`` maps a :class:`~rlkit.envs.go2.Go2State` ``s`` (arrays with a leading batch axis N)
and :class:`RewardParams` ``p`` to an ``(N,)`` array. A reward config is a dict ``{term name: weight}``; the
env computes (legged_gym / MuJoCo Playground convention: weights are *per second*, so they are multiplied
by the control period dt = 0.02 s)

    r_t = max(dt * sum_k w_k r_k, 0)  +  dt * w_termination * r_termination      (only_positive_rewards)
    r_t =     dt * sum_k w_k r_k                                                   (otherwise)

and logs every weighted term ``dt * w_k * r_k`` separately. Penalties are positive quantities given
negative weights. Notation: c = command (vx, vy, yaw rate), v_b / w_b = base linear / angular velocity in
the body frame, g_b = gravity projected into the body frame, q0 = default pose, sigma = tracking_sigma.

Sources of the formulas and scales (see ../shared/reference/go2_and_reward_design.md): legged_gym /
unitree_rl_gym ``legged_robot.py`` and ``go2_config.py`` (LG), MuJoCo Playground ``go1/joystick.py`` (PG),
Genesis ``go2_train.py`` and mjlab's velocity task.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from rlkit.envs.go2 import Go2State

__all__ = [
    "DEFAULT_REWARD_WEIGHTS",
    "REWARD_PRESETS",
    "REWARD_TERMS",
    "RewardParams",
    "combine_rewards",
    "reward_weights",
    "update_air_time",
]


@dataclass(frozen=True)
class RewardParams:
    """Shape parameters of the terms (not weights).

    tracking_sigma: sigma of the tracking kernels exp(-err^2 / sigma) (LG/PG 0.25; a small command
        under-tracked still earns exp(-c^2/sigma): 0.85 of the reward for standing at 0.2 m/s).
    base_height_target: z* of ``base_height`` (LG Go2 0.25 m; this model stands at about 0.26 m at kp 20).
    air_time_target: T of ``feet_air_time`` (LG 0.5 s, PG 0.1 s): swings longer than T earn, shorter cost.
    foot_clearance_target: swing-foot height target of ``foot_clearance`` and ``feet_height`` (PG 0.1 m).
    command_threshold: |c| below which a command counts as "stand still" (LG 0.1).
    soft_limit_factor: fraction of each joint range beyond which ``dof_pos_limits`` penalizes (LG 0.9).
    pose_weights: per-joint weights (hip, thigh, calf) of the ``pose`` kernel (PG 1, 1, 0.1).
    upright_sigma: sigma of ``upright`` = exp(-|g_b,xy|^2 / sigma) (mjlab 0.2).
    """

    tracking_sigma: float = 0.25
    base_height_target: float = 0.25
    air_time_target: float = 0.5
    foot_clearance_target: float = 0.1
    command_threshold: float = 0.1
    soft_limit_factor: float = 0.9
    pose_weights: tuple[float, float, float] = (1.0, 1.0, 0.1)
    upright_sigma: float = 0.2


# -- helpers ------------------------------------------------------------------------------------------


def _moving(s: Go2State, p: RewardParams) -> np.ndarray:
    """1 where the commanded planar speed |c_xy| exceeds the threshold, else 0 (LG's gate)."""
    return (np.linalg.norm(s.command[:, :2], axis=1) > p.command_threshold).astype(np.float64)


def update_air_time(
    air_time: np.ndarray, contact: np.ndarray, last_contact: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of legged_gym's feet air-time bookkeeping, for (N, 4) arrays.

    ``contact_filt = contact | last_contact`` (a touchdown counts if it was seen in this or the previous
    step, which hides one-step bounces); ``first_contact = (air_time > 0) & contact_filt``; the clock
    advances by dt and is zeroed for feet on the ground. Returns ``(new_air_time, first_contact,
    touchdown_air_time)`` where ``touchdown_air_time`` is the length of the swing that just ended (0 where
    there was no touchdown).
    """
    contact_filt = contact | last_contact
    first_contact = (air_time > 0.0) & contact_filt
    air_time = air_time + dt
    touchdown = np.where(first_contact, air_time, 0.0)
    air_time = np.where(contact_filt, 0.0, air_time)
    return air_time, first_contact, touchdown


# -- the terms ------------------------------------------------------------------------------------------


def tracking_lin_vel(s: Go2State, p: RewardParams) -> np.ndarray:
    """exp(-|c_xy - v_b,xy|^2 / sigma): 1 at perfect planar velocity tracking (LG, PG; +1.0)."""
    err = np.sum(np.square(s.command[:, :2] - s.base_lin_vel[:, :2]), axis=1)
    return np.exp(-err / p.tracking_sigma)


def tracking_ang_vel(s: Go2State, p: RewardParams) -> np.ndarray:
    """exp(-(c_yaw - w_b,z)^2 / sigma): 1 at perfect yaw-rate tracking (LG, PG; +0.5)."""
    return np.exp(-np.square(s.command[:, 2] - s.base_ang_vel[:, 2]) / p.tracking_sigma)


def lin_vel_z(s: Go2State, p: RewardParams) -> np.ndarray:
    """v_b,z^2: vertical bouncing of the base (LG -2.0, PG -0.5)."""
    return np.square(s.base_lin_vel[:, 2])


def ang_vel_xy(s: Go2State, p: RewardParams) -> np.ndarray:
    """|w_b,xy|^2: roll and pitch rates (LG, PG -0.05)."""
    return np.sum(np.square(s.base_ang_vel[:, :2]), axis=1)


def orientation(s: Go2State, p: RewardParams) -> np.ndarray:
    """|g_b,xy|^2: 0 when the trunk is level, sin^2(tilt) otherwise (PG, LG flat -5.0)."""
    return np.sum(np.square(s.projected_gravity[:, :2]), axis=1)


def upright(s: Go2State, p: RewardParams) -> np.ndarray:
    """exp(-|g_b,xy|^2 / sigma_up): a bounded, positive version of ``orientation`` (mjlab +1.0)."""
    return np.exp(-np.sum(np.square(s.projected_gravity[:, :2]), axis=1) / p.upright_sigma)


def base_height(s: Go2State, p: RewardParams) -> np.ndarray:
    """(z - z*)^2: base height error (Genesis -50 with z* 0.3; 0 in LG)."""
    return np.square(s.base_pos[:, 2] - p.base_height_target)


def torques(s: Go2State, p: RewardParams) -> np.ndarray:
    """sum tau^2 over the 12 joints, in Nm^2 (LG Go2 -2e-4)."""
    return np.sum(np.square(s.torques), axis=1)


def energy(s: Go2State, p: RewardParams) -> np.ndarray:
    """sum |q_dot| |tau|: mechanical power, in W (PG -0.001)."""
    return np.sum(np.abs(s.joint_vel) * np.abs(s.torques), axis=1)


def dof_acc(s: Go2State, p: RewardParams) -> np.ndarray:
    """sum ((q_dot - q_dot_prev) / dt)^2: joint accelerations over one control step (LG -2.5e-7)."""
    return np.sum(np.square((s.joint_vel - s.last_joint_vel) / s.dt), axis=1)


def dof_vel(s: Go2State, p: RewardParams) -> np.ndarray:
    """sum q_dot^2 (LG, off by default)."""
    return np.sum(np.square(s.joint_vel), axis=1)


def dof_pos_limits(s: Go2State, p: RewardParams) -> np.ndarray:
    """sum of how far each joint is beyond its soft limits (the central soft_limit_factor of its range)."""
    lo, hi = s.joint_range[:, 0], s.joint_range[:, 1]
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * p.soft_limit_factor
    q = s.joint_pos
    return np.sum(np.clip((mid - half) - q, 0.0, None) + np.clip(q - (mid + half), 0.0, None), axis=1)


def action_rate(s: Go2State, p: RewardParams) -> np.ndarray:
    """|a_t - a_{t-1}|^2: jerky actions (LG, PG -0.01)."""
    return np.sum(np.square(s.action - s.last_action), axis=1)


def feet_air_time(s: Go2State, p: RewardParams) -> np.ndarray:
    """sum over feet touching down now of (swing time - T), only while |c_xy| > threshold (LG +1.0, T 0.5 s).

    Rewards long steps; with T = 0.5 a swing shorter than 0.5 s costs. See :func:`update_air_time`.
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


def feet_height(s: Go2State, p: RewardParams) -> np.ndarray:
    """sum over touchdowns of (swing peak height / h* - 1)^2, while moving (PG -0.2)."""
    err = np.square(s.touchdown_peak_height / p.foot_clearance_target - 1.0) * s.first_contact
    return np.sum(err, axis=1) * _moving(s, p)


def foot_slip(s: Go2State, p: RewardParams) -> np.ndarray:
    """sum over feet in contact of |v_foot,xy|^2: feet sliding on the ground (PG, mjlab -0.1)."""
    speed2 = np.sum(np.square(s.foot_vel[:, :, :2]), axis=2)
    return np.sum(speed2 * s.foot_contact, axis=1)


def collision(s: Go2State, p: RewardParams) -> np.ndarray:
    """Number of thighs and calves (shins) touching the floor, 0..8 (LG -1.0)."""
    return np.sum(s.leg_contact, axis=1).astype(np.float64)


def pose(s: Go2State, p: RewardParams) -> np.ndarray:
    """exp(-sum w_j (q_j - q0_j)^2), w = (hip, thigh, calf) weights per leg: stay near the default pose (PG +0.5)."""
    w = np.tile(np.asarray(p.pose_weights, dtype=np.float64), 4)
    return np.exp(-np.sum(w * np.square(s.joint_pos - s.default_pose), axis=1))


def similar_to_default(s: Go2State, p: RewardParams) -> np.ndarray:
    """sum |q - q0| (Genesis -0.1)."""
    return np.sum(np.abs(s.joint_pos - s.default_pose), axis=1)


def stand_still(s: Go2State, p: RewardParams) -> np.ndarray:
    """sum |q - q0| when the whole command is ~zero (|c| < threshold), else 0: keep still when told to (PG -1.0)."""
    still = np.linalg.norm(s.command, axis=1) < p.command_threshold
    return np.sum(np.abs(s.joint_pos - s.default_pose), axis=1) * still


def termination(s: Go2State, p: RewardParams) -> np.ndarray:
    """1 where the robot fell this step (a termination, not a time limit). Added after the >= 0 clip."""
    return s.fell.astype(np.float64)


def alive(s: Go2State, p: RewardParams) -> np.ndarray:
    """1 every step (Ant-v5's healthy reward): invites "stand still and collect", use with care."""
    return np.ones(s.base_pos.shape[0])


RewardTerm = Callable[["Go2State", RewardParams], np.ndarray]

REWARD_TERMS: dict[str, RewardTerm] = {
    fn.__name__: fn
    for fn in (
        tracking_lin_vel, tracking_ang_vel, lin_vel_z, ang_vel_xy, orientation, upright, base_height,
        torques, energy, dof_acc, dof_vel, dof_pos_limits, action_rate, feet_air_time, foot_clearance,
        feet_height, foot_slip, collision, pose, similar_to_default, stand_still, termination, alive,
    )
}

REWARD_PRESETS: dict[str, dict[str, float]] = {
    # unitree_rl_gym go2_config.py over legged_gym's base config (nonzero scales only)
    "legged_gym": {
        "tracking_lin_vel": 1.0, "tracking_ang_vel": 0.5, "lin_vel_z": -2.0, "ang_vel_xy": -0.05,
        "torques": -2e-4, "dof_acc": -2.5e-7, "action_rate": -0.01, "feet_air_time": 1.0, "collision": -1.0,
        "dof_pos_limits": -10.0,
    },
    # MuJoCo Playground Go1 joystick (the Go2 community ports use the same scales). PG's ``torques`` is
    # sqrt(sum tau^2) + sum |tau|; here it is sum tau^2, so its scale is LG's.
    "playground": {
        "tracking_lin_vel": 1.0, "tracking_ang_vel": 0.5, "lin_vel_z": -0.5, "ang_vel_xy": -0.05,
        "orientation": -5.0, "dof_pos_limits": -1.0, "pose": 0.5, "termination": -1.0, "stand_still": -1.0,
        "torques": -2e-4, "action_rate": -0.01, "energy": -0.001, "foot_clearance": -2.0, "feet_height": -0.2,
        "foot_slip": -0.1, "feet_air_time": 0.1,
    },
    # Genesis go2_train.py: the minimal 6-term walking recipe (a fixed forward command; it shuffles)
    "minimal": {
        "tracking_lin_vel": 1.0, "tracking_ang_vel": 0.2, "lin_vel_z": -1.0, "base_height": -50.0,
        "action_rate": -0.005, "similar_to_default": -0.1,
    },
}

DEFAULT_REWARD_WEIGHTS: dict[str, float] = dict(REWARD_PRESETS["legged_gym"])


def reward_weights(weights: str | Mapping[str, float] | None = None, known: Mapping[str, Any] | None = None,
                   **changes: float) -> dict[str, float]:
    """A validated weights dict: a preset name (default ``"legged_gym"``) or a dict, with ``changes`` applied.

    ``reward_weights("playground", feet_air_time=1.0, energy=0.0)``; unknown term names raise ValueError.
    """
    base = REWARD_PRESETS["legged_gym" if weights is None else weights] if (
        weights is None or isinstance(weights, str)) else weights
    out = {**dict(base), **changes}
    names = REWARD_TERMS if known is None else known
    unknown = sorted(set(out) - set(names))
    if unknown:
        raise ValueError(f"unknown reward terms {unknown}; known: {sorted(names)} (pass your own functions "
                         "as reward_fns={name: fn} to add a term)")
    return {k: float(v) for k, v in out.items()}


def combine_rewards(
    s: Go2State,
    weights: Mapping[str, float],
    params: RewardParams,
    dt: float,
    only_positive: bool = True,
    terms_fns: Mapping[str, RewardTerm] | None = None,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``(reward, terms)``: the per-step reward of the batch and each weighted term ``dt * w_k * r_k``.

    With ``only_positive`` the sum of all terms but ``termination`` is clipped at 0 and the termination
    term is added afterwards (legged_gym's ``only_positive_rewards``; a penalty inside the clip would be
    lost whenever the other terms are negative). ``terms_fns`` (default ``REWARD_TERMS``) maps names to
    the functions computing them.
    """
    fns = REWARD_TERMS if terms_fns is None else terms_fns
    n = s.base_pos.shape[0]
    terms: dict[str, np.ndarray] = {}
    total = np.zeros(n)
    for name, w in weights.items():
        if w == 0.0:
            continue
        value = dt * w * np.asarray(fns[name](s, params), dtype=np.float64)  # dt * w_k * r_k
        terms[name] = value
        if name != "termination":
            total += value
    if only_positive:
        total = np.maximum(total, 0.0)  # r = max(sum_k dt w_k r_k, 0)
    if "termination" in terms:
        total += terms["termination"]
    return total, terms
