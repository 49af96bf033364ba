"""Reference solutions of the hammer lab's seven reward terms (notebook 08; instructor-only).

The public half, :mod:`rlkit.envs.hammer_rewards`, holds the term names, weights, constants and the weighted
sum; the env calls these functions unless it is given the student's (``HammerEnv(reward_fns=...)``). Each
term is in [0, 1]; see the table in :mod:`rlkit.envs.hammer_rewards` for the formulas.
"""

from __future__ import annotations

import math

from rlkit.envs.hammer_rewards import (
    ALIGN_SCALE,
    HIT_SPEED,
    LINE_WEIGHT,
    MOVE_RANGE,
    OVERSHOOT_MARGIN,
    OVERSHOOT_RANGE,
    Vec,
)

__all__ = [
    "REWARD_FNS",
    "align_reward",
    "grasp_reward",
    "lift_reward",
    "move_reward",
    "overshoot_penalty",
    "redundant_penalty",
    "slow_penalty",
]


def _clip01(x: float) -> float:
    return min(max(float(x), 0.0), 1.0)


def align_reward(grip_pos: Vec, handle_pos: Vec, scale: float = ALIGN_SCALE) -> float:
    """1 when the grip point (between the pads) is at the handle, 1/2 at ``scale`` metres, -> 0 far away.

    A long-tailed tolerance (Meta-World's ``long_tail`` sigmoid), so it pulls from any distance: the hand
    has to come down to the hammer's height, not just hover above it.
    """
    return 1.0 / (1.0 + (math.dist(grip_pos, handle_pos) / scale) ** 2)


def grasp_reward(left_touch: bool, right_touch: bool, between_pads: bool, lifted: bool) -> float:
    """How well the hammer is held: 1/2 for pinching the handle (between the pads, both pads touching it)
    and 1/2 for holding it off the table (between the pads and lifted; contacts can flicker for a step
    while the hand moves, so a lifted hammer between the pads also counts as pinched).

    A push with one pad, or with a closed fist whose pads both touch the handle from one side, is 0. Paying
    the whole term for a pinch on the table makes dragging the hammer along the table to the nail a good
    enough policy that PPO stops there and never lifts."""
    if not between_pads:
        return 0.0
    return 0.5 * float((left_touch and right_touch) or lifted) + 0.5 * float(lifted)


def lift_reward(face_z: float, nail_z: float, rest_z: float) -> float:
    """1 when the head's face is at the nail's height, 0 at the hammer's resting height (and as far above
    the nail): ``1 - clip(|face_z - nail_z| / (nail_z - rest_z), 0, 1)^2``.

    A smooth bowl: steepest low down, flat at the nail's height. (A V, ``1 - |dz| / range``, pulls just as
    hard 1 mm off the nail's height as 5 cm off it; the policy then bangs the hand up and down around it.)"""
    return 1.0 - _clip01(abs(face_z - nail_z) / (nail_z - rest_z)) ** 2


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


def slow_penalty(depth: float, success_depth: float) -> float:
    """Too slow to drive the nail: every step, the part of the job still undone,
    ``1 - clip(depth / success_depth, 0, 1)`` (1 until the head reaches the nail, falling to 0 as the blow
    drives it to the success depth, 0 after).

    A time penalty that only a complete blow ends, and that a faster blow ends sooner. Variants that look
    at the head's speed all fail in training: counted only near the nail (within 1.5 or 5 cm),
    ``1 - clip(v / 0.05, 0, 1)`` is a wall and the policy hovers just outside it; measured along x only it
    punishes lifting, and the policy drags the hammer along the table; counted everywhere it is gamed
    (a clipped penalty costs at most 1 per step, so the policy creeps forward for a few steps, free, and
    jumps back in one). A constant 1 until the nail is driven lets the policy lean on the nail and push it
    a millimetre per step: the nail gets half-way and the episode ends.
    """
    return 1.0 - _clip01(depth / success_depth)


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


REWARD_FNS = {"align": align_reward, "grasp": grasp_reward, "lift": lift_reward, "move": move_reward,
              "overshoot": overshoot_penalty, "slow": slow_penalty, "redundant": redundant_penalty}
