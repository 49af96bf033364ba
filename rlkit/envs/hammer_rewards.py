"""The hammer lab's reward: seven named terms, each in [0, 1], weighted by a dict (notebook 08).

The env (:mod:`rlkit.envs.hammer`) computes every term from the simulator state each step and returns

    reward = sum_k  w_k * term_k   over the progress terms   (align, grasp, lift, move)
           - sum_k  w_k * term_k   over the penalty terms    (overshoot, slow, redundant)

with ``info["reward_terms"]`` (the raw terms) and ``info["weighted_terms"]`` (signed, they sum to the reward).
The structure follows Meta-World's hammer-v3 (reach/cage -> grab -> lift flag -> head-to-goal tolerance),
split into named terms so that a student can read, reweight and plot them one by one.

Geometry: x is the strike direction (towards the block), z is up. "face" is the centre of the hammer head's
striking face; the "goal" is where the nail's head is once the nail is driven in flush (5 cm). The nail
counts as driven (success) at 4 cm. v_x is the face's velocity along +x.

    term       formula (d = distance)                                                 in words
    align      1 / (1 + (d(grip, handle) / 0.03)^2)                                   hand at the handle
    grasp      (1[pinched] + 1[held off the table]) / 2                               hammer held
    lift       1 - clip(|face_z - nail_z| / (nail_z - face_z_rest), 0, 1)^2           head at nail height
    move       1 - clip(sqrt(dx^2 + (4 dy)^2) / 0.3, 0, 1), (dx, dy) = goal - face     head at the goal in x, y
    overshoot  clip((face_x - nail_x - 0.01) / 0.03, 0, 1)                            head past the nail
    slow       1 - clip(depth / 0.04, 0, 1)                                           nail not yet driven
    redundant  1[flush] 1[head touches nail] clip((v_x - 0.02) / 0.08, 0, 1)          hitting a driven nail

``move`` looks only at the horizontal distance: it is what a hurried designer writes for "bring the head to
the nail", and what a policy can satisfy by shoving the hammer along the table under the nail. ``lift``
and ``overshoot`` are what close that loophole, if their weights are large enough.

The term functions themselves are what students write in notebook 08; the reference ones live in the
instructor-only ``rlkit.answer_key.hammer_rewards``. This module holds what both share: the names, the weights,
the constants of the formulas, the call each term gets (``TERM_SIGNATURES``), ``resolve_reward_fns`` and
the weighted sum. The env never falls back on the reference terms silently (see :mod:`rlkit.resolve`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from rlkit.resolve import REFERENCE, resolve

Vec = Sequence[float]  # a 3-vector: a tuple, list or numpy array

__all__ = [
    "BAD_WEIGHTS",
    "GOOD_WEIGHTS",
    "PENALTY_TERMS",
    "PROGRESS_TERMS",
    "TERMS",
    "TERM_SIGNATURES",
    "check_weights",
    "resolve_reward_fns",
    "weighted_terms",
]

PROGRESS_TERMS: tuple[str, ...] = ("align", "grasp", "lift", "move")  # added, times their weight
PENALTY_TERMS: tuple[str, ...] = ("overshoot", "slow", "redundant")  # subtracted, times their weight
TERMS: tuple[str, ...] = PROGRESS_TERMS + PENALTY_TERMS

# Weights that teach the task: every stage pays, and the loopholes of `move` cost more than they earn.
GOOD_WEIGHTS: dict[str, float] = {
    "align": 1.0, "grasp": 2.0, "lift": 1.5, "move": 2.5, "overshoot": 3.0, "slow": 2.0, "redundant": 5.0,
}
# Weights that invite reward hacking: nearly all of the reward is horizontal progress of the head.
BAD_WEIGHTS: dict[str, float] = {
    "align": 0.1, "grasp": 0.1, "lift": 0.1, "move": 10.0, "overshoot": 0.0, "slow": 0.0, "redundant": 0.0,
}

ALIGN_SCALE = 0.03  # m: align is 1/2 at this distance from the handle
MOVE_RANGE = 0.3  # m: move falls linearly from 1 at the goal to 0 at this (weighted) horizontal distance
LINE_WEIGHT = 4.0  # how much more an offset across the strike (y) counts than one along it (x)
OVERSHOOT_MARGIN = 0.01  # m past the nail's head before overshoot starts
OVERSHOOT_RANGE = 0.03  # m over which overshoot ramps from 0 to 1
HIT_SPEED = (0.02, 0.1)  # m/s towards a flush nail: from pressing (free) to hitting (the full penalty)

# term -> (function name, the arguments the env calls it with, in order)
TERM_SIGNATURES: dict[str, tuple[str, tuple[str, ...]]] = {
    "align": ("align_reward", ("grip_pos", "handle_pos")),
    "grasp": ("grasp_reward", ("left_touch", "right_touch", "between_pads", "lifted")),
    "lift": ("lift_reward", ("face_z", "nail_z", "rest_z")),
    "move": ("move_reward", ("face_pos", "goal_pos")),
    "overshoot": ("overshoot_penalty", ("face_x", "nail_x")),
    "slow": ("slow_penalty", ("depth", "success_depth")),
    "redundant": ("redundant_penalty", ("flush", "head_touches_nail", "face_vx")),
}
REFERENCE_MODULE = "rlkit.answer_key.hammer_rewards"

RewardFn = Callable[..., float]


def resolve_reward_fns(reward_fns: Mapping[str, RewardFn | str] | str | None = None) -> dict[str, RewardFn]:
    """The seven term functions, by term name: ``reward_fns`` (the student's, all seven). The answer key's
    (instructor-only) only where asked for: ``"reference"`` for all seven or as a term's value, or left out
    with the switch ``RLKIT_REFERENCE_ANSWERS=1`` (:mod:`rlkit.resolve`); left out otherwise, a TypeError
    that says what to pass."""
    if isinstance(reward_fns, str):
        if reward_fns.strip().lower() != REFERENCE:
            raise TypeError(f"reward_fns must be a dict {{term name: function}} or {REFERENCE!r}, got {reward_fns!r}")
        reward_fns = dict.fromkeys(TERMS, REFERENCE)
    if reward_fns is not None:
        missing = [k for k in TERMS if k not in reward_fns]
        unknown = sorted(set(reward_fns) - set(TERMS))
        if missing or unknown:
            raise KeyError(f"reward_fns needs exactly the terms {list(TERMS)}; missing {missing}, unknown {unknown}")
        for k in TERMS:
            if not callable(reward_fns[k]) and reward_fns[k] != REFERENCE:
                raise TypeError(f"reward_fns[{k!r}] must be a function, got {type(reward_fns[k]).__name__}")
    return resolve(TERMS, reward_fns or {}, REFERENCE_MODULE, "the hammer env",
                   reference_names={k: fn for k, (fn, _) in TERM_SIGNATURES.items()},
                   explain=lambda missing: "the hammer env needs your reward terms from notebook 08: pass "
                                           "reward_fns={'align': align_reward, 'grasp': grasp_reward, ...} "
                                           "(all seven, by term name)")


def check_weights(weights: Mapping[str, float]) -> dict[str, float]:
    """A full weight dict: ``weights`` over the defaults of 0; KeyError on an unknown term name."""
    unknown = set(weights) - set(TERMS)
    if unknown:
        raise KeyError(f"unknown reward terms {sorted(unknown)}; the terms are {list(TERMS)}")
    return {k: float(weights.get(k, 0.0)) for k in TERMS}


def weighted_terms(terms: Mapping[str, float], weights: Mapping[str, float]) -> dict[str, float]:
    """Each term times its weight, with penalties negative: the values sum to the step's reward."""
    return {k: (1.0 if k in PROGRESS_TERMS else -1.0) * float(weights.get(k, 0.0)) * float(terms[k]) for k in TERMS}
