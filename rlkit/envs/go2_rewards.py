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

Five terms are what students write in notebook 09 (``STUDENT_TERMS``: ``tracking_lin_vel``,
``tracking_ang_vel``, ``feet_air_time``, ``foot_clearance``, ``action_rate``; their formulas are in the
notebook). This module ships the others (``REWARD_TERMS``) and every term's name (``TERM_NAMES``); the env
takes the five from its ``reward_fns`` (:func:`resolve_reward_terms`): a needed term that is not given is an
error that says what to pass, in every install. The instructor-only ``rlkit.answer_key.go2`` is used only
where asked for (``"reference"`` as a term's value, or the switch ``RLKIT_REFERENCE_ANSWERS=1``; see
:mod:`rlkit.resolve`).

Sources of the formulas and scales (see ../shared/reference/go2_and_reward_design.md): legged_gym /
unitree_rl_gym ``legged_robot.py`` and ``go2_config.py`` (LG), MuJoCo Playground ``go1/joystick.py`` (PG),
Genesis ``go2_train.py`` and mjlab's velocity task.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rlkit.resolve import REFERENCE, answer_key_available, reference_answers_on, resolve

if TYPE_CHECKING:
    from rlkit.envs.go2 import Go2State

__all__ = [
    "DEFAULT_REWARD_WEIGHTS",
    "REWARD_PRESETS",
    "REWARD_TERMS",
    "STUDENT_TERMS",
    "TERM_NAMES",
    "RewardParams",
    "combine_rewards",
    "resolve_reward_terms",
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

# every term's name, in the order of the table of terms; STUDENT_TERMS are the ones notebook 09 asks for
TERM_NAMES: tuple[str, ...] = (
    "tracking_lin_vel", "tracking_ang_vel", "lin_vel_z", "ang_vel_xy", "orientation", "upright", "base_height",
    "torques", "energy", "dof_acc", "dof_vel", "dof_pos_limits", "action_rate", "feet_air_time", "foot_clearance",
    "feet_height", "foot_slip", "collision", "pose", "similar_to_default", "stand_still", "termination", "alive",
)
STUDENT_TERMS: tuple[str, ...] = ("tracking_lin_vel", "tracking_ang_vel", "feet_air_time", "foot_clearance",
                                  "action_rate")
REFERENCE_MODULE = "rlkit.answer_key.go2"  # the reference versions of STUDENT_TERMS (instructor-only)

# the library's own terms: every term but the five students write
REWARD_TERMS: dict[str, RewardTerm] = {
    fn.__name__: fn
    for fn in (
        lin_vel_z, ang_vel_xy, orientation, upright, base_height, torques, energy, dof_acc, dof_vel,
        dof_pos_limits, feet_height, foot_slip, collision, pose, similar_to_default, stand_still, termination,
        alive,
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


def reward_weights(weights: str | Mapping[str, float] | None = None, known: Iterable[str] | None = None,
                   **changes: float) -> dict[str, float]:
    """A validated weights dict: a preset name (default ``"legged_gym"``) or a dict, with ``changes`` applied.

    ``reward_weights("playground", feet_air_time=1.0, energy=0.0)``; unknown term names (not in ``known``,
    default ``TERM_NAMES``) raise ValueError.
    """
    base = REWARD_PRESETS["legged_gym" if weights is None else weights] if (
        weights is None or isinstance(weights, str)) else weights
    out = {**dict(base), **changes}
    names = TERM_NAMES if known is None else known
    unknown = sorted(set(out) - set(names))
    if unknown:
        raise ValueError(f"unknown reward terms {unknown}; known: {sorted(names)} (pass your own functions "
                         "as reward_fns={name: fn} to add a term)")
    return {k: float(v) for k, v in out.items()}


def resolve_reward_terms(weights: Mapping[str, float], reward_fns: Mapping[str, RewardTerm] | None = None,
                         ) -> dict[str, RewardTerm]:
    """The term functions a reward with ``weights`` needs, by name: the library's ``REWARD_TERMS``, your
    ``reward_fns`` over them (replacing or adding terms), and the terms of ``STUDENT_TERMS`` taken from the
    instructor-only answer key where asked for: ``"reference"`` as a term's value, or (every one not given)
    with the switch ``RLKIT_REFERENCE_ANSWERS=1`` on where the answer key is installed.

    Otherwise, in every install, a term of ``STUDENT_TERMS`` with a nonzero weight and no function in
    ``reward_fns`` is a TypeError that names it and says what to pass.
    """
    given = dict(reward_fns or {})
    asked = [t for t in given if isinstance(given[t], str) and given[t].strip().lower() == REFERENCE]
    unknown = [t for t in asked if t not in STUDENT_TERMS]
    if unknown:
        raise TypeError(f"reward_fns: {unknown} {REFERENCE!r}: only the terms you write ({list(STUDENT_TERMS)}) have "
                        "reference versions")
    wanted = [t for t in STUDENT_TERMS if t not in given or t in asked]
    if not (reference_answers_on() and answer_key_available(REFERENCE_MODULE)):
        wanted = [t for t in wanted if t in asked or float(weights.get(t, 0.0)) != 0.0]

    def explain(missing: list[str]) -> str:
        one = len(missing) == 1
        quoted = ", ".join(repr(t) for t in missing)
        example = ", ".join(f"{t!r}: {t}" for t in missing)
        return (f"the Go2 reward term{'' if one else 's'} {quoted} {'is one' if one else 'are ones'} you write in "
                f"notebook 09 (exercises 3 and 4): pass reward_fns={{{example}, ...}} (your functions, by term "
                f"name) to Go2VecEnv, train_go2 or train_lesson, or give {'it' if one else 'them'} weight 0")

    student = resolve(wanted, given, REFERENCE_MODULE, "the Go2 env", explain=explain)
    given = {k: v for k, v in given.items() if k not in asked}  # the "reference" ones are in student now
    library = {**REWARD_TERMS, **student}
    return {**{k: library[k] for k in TERM_NAMES if k in library}, **given}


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
    lost whenever the other terms are negative). ``terms_fns`` (default :func:`resolve_reward_terms` of
    ``weights``) maps names to the functions computing them.
    """
    fns = resolve_reward_terms(weights) if terms_fns is None else terms_fns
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
