"""The hammer lab's reward terms: one small function per term, each in [0, 1], weighted by a dict.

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
    grasp      1[handle between pads] (1[both pads touch it] or 1[hammer lifted])      hammer held
    lift       1 - clip(|face_z - nail_z| / (nail_z - face_z_rest), 0, 1)             head at nail height
    move       1 - clip(sqrt(dx^2 + (4 dy)^2) / 0.3, 0, 1), (dx, dy) = goal - face     head at the goal in x, y
    overshoot  clip((face_x - nail_x - 0.01) / 0.03, 0, 1)                            head past the nail
    slow       1[not driven]                                                          every step before the blow
    redundant  1[flush] 1[head touches nail] clip((v_x - 0.02) / 0.08, 0, 1)          hitting a driven nail

``move`` looks only at the horizontal distance: it is what a hurried designer writes for "bring the head to
the nail", and what a policy can satisfy by shoving the hammer along the table under the nail. ``lift``
and ``overshoot`` are what close that loophole, if their weights are large enough.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

Vec = Sequence[float]  # a 3-vector: a tuple, list or numpy array

__all__ = [
    "BAD_WEIGHTS",
    "GOOD_WEIGHTS",
    "PENALTY_TERMS",
    "PROGRESS_TERMS",
    "TERMS",
    "align_reward",
    "check_weights",
    "grasp_reward",
    "lift_reward",
    "move_reward",
    "overshoot_penalty",
    "redundant_penalty",
    "slow_penalty",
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


def _clip01(x: float) -> float:
    return min(max(float(x), 0.0), 1.0)


def align_reward(grip_pos: Vec, handle_pos: Vec, scale: float = ALIGN_SCALE) -> float:
    """1 when the grip point (between the pads) is at the handle, 1/2 at ``scale`` metres, -> 0 far away.

    A long-tailed tolerance (Meta-World's ``long_tail`` sigmoid), so it pulls from any distance: the hand
    has to come down to the hammer's height, not just hover above it.
    """
    return 1.0 / (1.0 + (math.dist(grip_pos, handle_pos) / scale) ** 2)


def grasp_reward(left_touch: bool, right_touch: bool, between_pads: bool, lifted: bool) -> float:
    """1 when the hammer is held: the handle is between the pads and both pads touch it, or it is between
    them and off the table (contacts can flicker for a step while the hand moves); else 0.

    A push with one pad, or with a closed fist whose pads both touch the handle from one side, is 0."""
    return 1.0 if between_pads and ((left_touch and right_touch) or lifted) else 0.0


def lift_reward(face_z: float, nail_z: float, rest_z: float) -> float:
    """1 when the head's face is at the nail's height, falling linearly to 0 at the hammer's resting height
    (and as far above the nail): ``1 - clip(|face_z - nail_z| / (nail_z - rest_z), 0, 1)``."""
    return 1.0 - _clip01(abs(face_z - nail_z) / (nail_z - rest_z))


def move_reward(face_pos: Vec, goal_pos: Vec, span: float = MOVE_RANGE, line: float = LINE_WEIGHT) -> float:
    """Horizontal progress of the head towards the goal: ``1 - clip(sqrt(dx^2 + (line dy)^2) / span, 0, 1)``.

    Only x and y count, so the head may be anywhere in height: under the nail counts as much as at it.
    Being off the nail's line (dy) counts ``line`` times as much as being short of it (dx): with plain
    distance, a head parked beside the nail scores as well as one lined up in front of it, and the policy
    learns to park there (pushing on from beside the nail only overshoots).
    """
    d = math.hypot(goal_pos[0] - face_pos[0], line * (goal_pos[1] - face_pos[1]))
    return 1.0 - _clip01(d / span)


def overshoot_penalty(face_x: float, nail_x: float, margin: float = OVERSHOOT_MARGIN,
                      span: float = OVERSHOOT_RANGE) -> float:
    """How far the face is past the nail's head along x (it went beside, over or under the nail instead of
    into it): 0 up to ``margin``, rising linearly to 1 at ``margin + span``. A face pushing the nail sits
    at the nail's head (x within a few mm), so driving the nail costs nothing."""
    return _clip01((face_x - nail_x - margin) / span)


def slow_penalty(driven: bool) -> float:
    """Too slow to the impact: 1 for every step before the nail is driven, 0 after.

    A time penalty that only the blow ends: the longer a policy takes to drive the nail, the more it pays
    (weighted, it is a bonus of ``w_slow`` per step for every step left after the nail is driven). Three
    tempting variants that look at the head's speed all fail in training: counted only near the nail
    (within 1.5 or 5 cm), ``1 - clip(v / 0.05, 0, 1)`` is a wall and the policy hovers just outside it;
    measured along x only it punishes lifting, and the policy drags the hammer along the table; counted
    everywhere it is gamed, because a clipped penalty costs at most 1 per step: the policy wiggles, creeping
    towards the nail for a few steps (free) and jumping back in one (1 step's penalty).
    """
    return 0.0 if driven else 1.0


def redundant_penalty(flush: bool, head_touches_nail: bool, face_vx: float,
                      hit_speed: tuple[float, float] = HIT_SPEED) -> float:
    """Hitting a nail that is already driven in: when the nail is flush with the block (it can go no
    further) and the head touches it, ``clip((v_x - lo) / (hi - lo), 0, 1)`` with ``(lo, hi) = hit_speed``.
    A head resting or pressing on the nail (below ``lo``) costs nothing, and neither does the blow that
    drives it flush (the nail was still moving)."""
    if not (flush and head_touches_nail):
        return 0.0
    lo, hi = hit_speed
    return _clip01((face_vx - lo) / (hi - lo))


def check_weights(weights: Mapping[str, float]) -> dict[str, float]:
    """A full weight dict: ``weights`` over the defaults of 0; KeyError on an unknown term name."""
    unknown = set(weights) - set(TERMS)
    if unknown:
        raise KeyError(f"unknown reward terms {sorted(unknown)}; the terms are {list(TERMS)}")
    return {k: float(weights.get(k, 0.0)) for k in TERMS}


def weighted_terms(terms: Mapping[str, float], weights: Mapping[str, float]) -> dict[str, float]:
    """Each term times its weight, with penalties negative: the values sum to the step's reward."""
    return {k: (1.0 if k in PROGRESS_TERMS else -1.0) * float(weights.get(k, 0.0)) * float(terms[k]) for k in TERMS}
