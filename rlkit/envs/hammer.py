"""``HammerEnv``: pick up a hammer and drive a nail into a block (notebook 08, reward design).

A pincer hand (3 slide joints, 2 fingers) above a table, a hammer lying on it, and a nail sticking out of a
wooden block, its head 17 cm further along +x and 5 cm higher than the hammer's face (MJCF and physics:
``assets/hammer.xml``). The nail moves only when pushed harder than its friction (1.5 N), which a resting or
leaning hammer never does, and only the hammer's head can touch it; it counts as driven
(``info["success"]``) once it is ``SUCCESS_DEPTH`` (4 cm of its 5 cm) into the block.

The nail starts 0 to ``NAIL_START_DEPTH`` (1 cm) in. With a nail that always starts all the way out, its
depth (and its head's x) are constants until the first blow: the running observation normalizer's std of
them shrinks to ~0 and the first touch sends those inputs to its clip of +-10, far outside anything the
networks have seen. PPO then learned to carry the hammer's face to 4 mm from the nail and hover there,
never striking (4 of 5 training runs, 0.6M-1.5M steps); with the start depth varied it strikes within
0.2M-0.3M steps.

The hand starts open and low (``HAND_START_HEIGHT``), its pads either side of the handle: closing it grasps
the hammer, and moving it along +x pushes the hammer with the rear pad. Started 6 cm above the handle, PPO
under ``BAD_WEIGHTS`` never found the push (a random bump knocks the hammer off the nail's line, which
costs ``move``, and the policy learned to keep its hand away: return flat at the untouched hammer's 273,
2 seeds x 1M steps), so the reward hack this env exists to show was never learned; from the straddle it is
learned within 150k steps, and the good weights still drive the nail.

``expert_policy`` (grasp, lift, hit) and ``pushing_policy`` (shove the hammer along the table with the open
hand: the reward hack) are scripted baselines to evaluate any weighting with ``evaluate_hammer`` before training.

The reward is a weighted sum of seven named terms (:mod:`rlkit.envs.hammer_rewards`); the weights are a
dict given to the env, and so are the term functions (``reward_fns``: notebook 08's; the reference ones of
the instructor-only ``rlkit.answer_key.hammer_rewards`` only where asked for, see :mod:`rlkit.resolve`).
``info["reward_terms"]`` holds the raw terms, ``info["weighted_terms"]`` the signed weighted ones (they sum
to the reward), plus ``success``, ``nail_depth`` and ``is_success``.

Registered ids (``rlkit.envs.make_env`` / ``gym.make``): ``rlkit/Hammer-v0`` (``GOOD_WEIGHTS``) and
``rlkit/HammerBadWeights-v0`` (``BAD_WEIGHTS``); ``register_hammer(id, weights)`` registers your own.

Observation (float32, 33): positions in metres in the world frame, velocities in m/s.

    0:3    grip        the point between the pads
    3:6    grip_vel
    6      opening     distance between the pads (0 .. 0.08)
    7:10   handle      the handle's grasp point (site "handle")
    10:14  hammer_quat hammer orientation (w, x, y, z); (1, 0, 0, 0) lying as at the start
    14:17  face        centre of the head's striking face
    17:20  face_vel
    20:23  nail        centre of the nail's head (its front)
    23     nail_depth  0 .. 0.05
    24:27  handle - grip
    27:30  goal - face (goal: the nail's head once driven in flush)
    30:32  pad_l, pad_r touching the handle (0/1)
    32     grip_effort the fingers' squeeze command, -1 (open) .. +1 (closed)

Action (4, in [-1, 1]): hand velocity x, y, z (times ``hand_speed`` m/s), and the grip: the squeeze
command moves by ``grip_rate`` times it per step (+1 closes, from open to a full 25 N squeeze in 4 steps;
-1 opens), so the Gaussian exploration noise of a policy that holds the hammer does not open the hand.
Episodes last ``max_episode_steps`` control steps of 0.04 s (``frame_skip`` physics steps), are never
terminated and are truncated at the time limit.
"""

from __future__ import annotations

import os
import sys

if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must be set before mujoco is imported

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from rlkit.envs import hammer_rewards as rw
from rlkit.envs.registration import register_hammer

__all__ = [
    "NAIL_START_DEPTH", "NAIL_TRAVEL", "OBS_LAYOUT", "SUCCESS_DEPTH", "HammerEnv", "evaluate_hammer", "expert_policy",
    "hammer_eval_fn", "pushing_policy", "register_hammer",
]

ASSET = Path(__file__).resolve().parent / "assets" / "hammer.xml"

SUCCESS_DEPTH = 0.04  # m the nail must be driven in to count as driven (success)
NAIL_TRAVEL = 0.05  # m: the nail's full travel (flush with the block), nail_slide's range
FLUSH_TOL = 0.001  # m: within this of NAIL_TRAVEL the nail is flush
MAX_OPENING = 0.08  # m between the pads, fully open
OBS_LAYOUT: dict[str, slice] = {
    "grip": slice(0, 3), "grip_vel": slice(3, 6), "opening": slice(6, 7), "handle": slice(7, 10),
    "hammer_quat": slice(10, 14), "face": slice(14, 17), "face_vel": slice(17, 20), "nail": slice(20, 23),
    "nail_depth": slice(23, 24), "handle_to_grip": slice(24, 27), "face_to_goal": slice(27, 30),
    "pad_touch": slice(30, 32), "grip_effort": slice(32, 33),
}
OBS_DIM = 33

# Start state: the hammer lies at (0, 0) give or take HAMMER_JITTER in x and y; the hand starts above its
# handle, give or take HAND_JITTER; the nail's y is jittered by NAIL_JITTER (its height is fixed), and it
# starts 0 .. NAIL_START_DEPTH deep.
HAMMER_JITTER = 0.02
HAND_JITTER = 0.01
NAIL_JITTER = 0.015
NAIL_START_DEPTH = 0.01  # m: the nail starts driven in 0 .. this (so its depth and x vary before any blow)
HAND_START_HEIGHT = 0.02  # m above the table: the open pads straddle the handle (its centre is at 0.0125)
LIFTED = 0.01  # m: the hammer counts as off the table this much above its resting height


class HammerEnv(gym.Env[np.ndarray, np.ndarray]):
    """Pick up the hammer, lift its head to the nail and drive the nail in; reward = weighted named terms.

    ``weights``: a dict over ``rlkit.envs.hammer_rewards.TERMS`` (missing terms weigh 0; default
    ``GOOD_WEIGHTS``). ``reward_fns``: the seven term functions by term name (notebook 08's; ``"reference"``
    or the switch ``RLKIT_REFERENCE_ANSWERS=1`` takes the answer key's, where installed;
    ``rlkit.envs.hammer_rewards.TERM_SIGNATURES`` lists their arguments).
    ``hand_speed``: m/s at action 1. ``grip_rate``: change of the squeeze command per step at grip action 1.
    ``frame_skip``: physics steps per action.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}  # noqa: RUF012

    def __init__(
        self,
        weights: Mapping[str, float] | None = None,
        reward_fns: Mapping[str, Callable[..., float]] | None = None,
        max_episode_steps: int = 100,
        frame_skip: int = 8,
        hand_speed: float = 0.5,
        grip_rate: float = 0.5,
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
        camera: str = "side",
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.weights = rw.check_weights(rw.GOOD_WEIGHTS if weights is None else weights)
        self.reward_fns = rw.resolve_reward_fns(reward_fns)
        self.max_episode_steps = int(max_episode_steps)
        self.frame_skip = int(frame_skip)
        self.hand_speed = float(hand_speed)
        self.grip_rate = float(grip_rate)
        self._grip = -1.0  # the squeeze command: -1 open .. +1 closed
        self.render_mode, self._size, self._camera = render_mode, (height, width), camera
        self._renderer: Any = None

        self.model = mujoco.MjModel.from_xml_path(str(ASSET))
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep * self.frame_skip
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        m = self.model
        qadr = {n: int(m.jnt_qposadr[m.joint(n).id]) for n in ("hand_x", "finger_l", "finger_r", "nail_slide")}
        vadr = {n: int(m.jnt_dofadr[m.joint(n).id]) for n in ("hand_x", "nail_slide")}
        self._hand_q = slice(qadr["hand_x"], qadr["hand_x"] + 3)
        self._hand_v = slice(vadr["hand_x"], vadr["hand_x"] + 3)
        self._finger_l, self._finger_r = qadr["finger_l"], qadr["finger_r"]
        self._nail_q = qadr["nail_slide"]
        self._hammer_q = int(m.jnt_qposadr[m.joint("hammer").id])
        self._site = {n: m.site(n).id for n in ("grip", "handle", "face", "nail_head")}
        self._geom = {n: m.geom(n).id for n in ("pad_l", "pad_r", "handle", "handle_grip", "head", "nail_head")}
        # the handle in the hammer's frame: a capsule along y, then the flat grip section next to the head
        cap, box = self._geom["handle"], self._geom["handle_grip"]
        self._handle_radius = float(m.geom_size[cap][0])
        self._handle_y = (float(m.geom_pos[cap][1] - m.geom_size[cap][1] - m.geom_size[cap][0]),
                          float(m.geom_pos[box][1] + m.geom_size[box][1]))
        self._hammer_body = m.body("hammer").id
        self._hammer_rest_z = float(m.body_pos[m.body("hammer").id][2])
        self._face_rest_z = float(self._hammer_rest_z + m.site_pos[self._site["face"]][2])
        self._nail_start = m.body_pos[m.body("nail").id] + m.site_pos[self._site["nail_head"]]
        self._vel6 = np.zeros(6)
        self._obs_buf = np.zeros(OBS_DIM, dtype=np.float32)

        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        self._steps = 0
        self._nail_y = float(self._nail_start[1])

    # -- the simulator state, read out ------------------------------------------------------------------

    @property
    def nail_depth(self) -> float:
        """How far the nail is driven in (m)."""
        return float(self.data.qpos[self._nail_q])

    @property
    def goal(self) -> np.ndarray:
        """Where the nail's head is once the nail is driven in flush (``NAIL_TRAVEL``)."""
        return np.array([self._nail_start[0] + NAIL_TRAVEL, self._nail_y, self._nail_start[2]])

    def _read(self) -> dict[str, Any]:
        """Everything the observation and the reward need, read once from ``data`` (after a step/forward)."""
        m, d, s = self.model, self.data, self._site
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, s["face"], self._vel6, 0)  # [angular, linear]
        g = self._geom
        pairs = {(a, b) if a < b else (b, a) for a, b in d.contact.geom[: d.ncon].tolist()}
        q = self._hammer_q
        return {
            "grip": d.site_xpos[s["grip"]].copy(), "handle": d.site_xpos[s["handle"]].copy(),
            "face": d.site_xpos[s["face"]].copy(), "nail": d.site_xpos[s["nail_head"]].copy(),
            "face_vel": self._vel6[3:].copy(), "grip_vel": d.qvel[self._hand_v].copy(),
            "opening": float(d.qpos[self._finger_r] - d.qpos[self._finger_l]),
            "hammer_z": float(d.qpos[q + 2]), "hammer_quat": d.qpos[q + 3 : q + 7].copy(),
            "depth": float(d.qpos[self._nail_q]),
            "pad_l": self._pair(g["pad_l"], g["handle"]) in pairs or self._pair(g["pad_l"], g["handle_grip"]) in pairs,
            "pad_r": self._pair(g["pad_r"], g["handle"]) in pairs or self._pair(g["pad_r"], g["handle_grip"]) in pairs,
            "head_on_nail": self._pair(g["head"], g["nail_head"]) in pairs,
        }

    @staticmethod
    def _pair(a: int, b: int) -> tuple[int, int]:
        return (a, b) if a < b else (b, a)

    def _handle_between_pads(self, grip: np.ndarray, opening: float) -> bool:
        """The pads are open to the handle's diameter, give or take 1 cm, and the grip point lies within the
        handle (a pad's thickness of slack across it, 1 cm above or below it), in the hammer's frame."""
        radius, (y_min, y_max) = self._handle_radius, self._handle_y
        if abs(opening - 2 * radius) >= 0.01:
            return False
        body = self._hammer_body
        local = self.data.xmat[body].reshape(3, 3).T @ (grip - self.data.xpos[body])
        return bool(abs(local[0]) < radius + 0.005 and y_min < local[1] < y_max and abs(local[2]) < radius + 0.01)

    def reward_terms(self, state: dict[str, Any] | None = None) -> dict[str, float]:
        """The seven raw terms in the current state (see :mod:`rlkit.envs.hammer_rewards`)."""
        st = self._read() if state is None else state
        face, nail, face_vx = st["face"], st["nail"], float(st["face_vel"][0])
        lifted = st["hammer_z"] > self._hammer_rest_z + LIFTED
        between = self._handle_between_pads(st["grip"], st["opening"])
        f = self.reward_fns
        return {
            "align": float(f["align"](st["grip"], st["handle"])),
            "grasp": float(f["grasp"](st["pad_l"], st["pad_r"], between, lifted)),
            "lift": float(f["lift"](float(face[2]), float(nail[2]), self._face_rest_z)),
            "move": float(f["move"](face, self.goal)),
            "overshoot": float(f["overshoot"](float(face[0]), float(nail[0]))),
            "slow": float(f["slow"](st["depth"], SUCCESS_DEPTH)),
            "redundant": float(f["redundant"](st["depth"] >= NAIL_TRAVEL - FLUSH_TOL, st["head_on_nail"], face_vx)),
        }

    def _obs(self, st: dict[str, Any]) -> np.ndarray:
        obs = self._obs_buf
        obs[0:3], obs[3:6], obs[6], obs[7:10] = st["grip"], st["grip_vel"], st["opening"], st["handle"]
        obs[10:14], obs[14:17], obs[17:20], obs[20:23] = st["hammer_quat"], st["face"], st["face_vel"], st["nail"]
        obs[23], obs[24:27], obs[27:30] = st["depth"], st["handle"] - st["grip"], self.goal - st["face"]
        obs[30], obs[31], obs[32] = float(st["pad_l"]), float(st["pad_r"]), self._grip
        return obs.copy()

    # -- the gymnasium API ---------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Hammer at (0, 0) +- 2 cm, hand 6 cm above its handle (+- 1 cm), fingers open, nail out."""
        super().reset(seed=seed)
        rng = self.np_random
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        hammer_xy = rng.uniform(-HAMMER_JITTER, HAMMER_JITTER, 2)
        q = self._hammer_q
        d.qpos[q : q + 3] = [hammer_xy[0], hammer_xy[1], self._hammer_rest_z]
        d.qpos[q + 3 : q + 7] = [1.0, 0.0, 0.0, 0.0]
        handle = np.array([hammer_xy[0], hammer_xy[1] + m.site_pos[self._site["handle"]][1]])
        hand_xy = handle + rng.uniform(-HAND_JITTER, HAND_JITTER, 2)
        d.qpos[self._hand_q] = [hand_xy[0], hand_xy[1], HAND_START_HEIGHT]
        d.qpos[self._finger_l], d.qpos[self._finger_r] = -MAX_OPENING / 2, MAX_OPENING / 2
        self._grip = -1.0
        d.ctrl[:] = [0.0, 0.0, 0.0, self._grip, self._grip]
        # the nail (and block) are fixed in the model; only the nail's y is jittered, by moving its body
        self._nail_y = float(self._nail_start[1] + rng.uniform(-NAIL_JITTER, NAIL_JITTER))
        nail_body = m.body("nail").id
        m.body_pos[nail_body][1] = self._nail_y
        d.qpos[self._nail_q] = rng.uniform(0.0, NAIL_START_DEPTH)
        mujoco.mj_forward(m, d)
        self._steps = 0
        return self._obs(self._read()), {"nail_depth": 0.0, "success": False}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        d = self.data
        d.ctrl[:3] = a[:3] * self.hand_speed
        self._grip = min(max(self._grip + self.grip_rate * float(a[3]), -1.0), 1.0)  # + closes, - opens
        d.ctrl[3] = d.ctrl[4] = self._grip  # finger motors: 25 N times the squeeze command
        mujoco.mj_step(self.model, d, nstep=self.frame_skip)
        self._steps += 1

        st = self._read()
        terms = self.reward_terms(st)
        weighted = rw.weighted_terms(terms, self.weights)
        reward = float(sum(weighted.values()))
        success = st["depth"] >= SUCCESS_DEPTH
        info = {"reward_terms": terms, "weighted_terms": weighted, "success": success, "is_success": success,
                "nail_depth": st["depth"]}
        truncated = self._steps >= self.max_episode_steps
        return self._obs(st), reward, False, truncated, info

    def render(self) -> np.ndarray | None:
        """An RGB frame from camera ``camera`` (render_mode "rgb_array"), else None."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, *self._size)
        self._renderer.update_scene(self.data, camera=self._camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def evaluate_hammer(
    policy: Callable[[np.ndarray], Any],
    weights: Mapping[str, float] | None = None,
    seeds: Sequence[int] | None = None,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """Run ``policy`` (raw observation -> action, e.g. ``result.policy()``) for one episode per seed under
    ``weights`` (default ``GOOD_WEIGHTS``) and report what happened.

    Returns ``return`` (mean shaped return), ``returns``, ``success_rate`` (nail driven at the episode's
    end), ``successes``, ``nail_depth`` (mean final depth), ``terms`` (mean per-episode sum of each raw
    term) and ``weighted_terms`` (the same, weighted and signed: they sum to ``return``).
    Seeds default to ``rlkit.evaluation.EVAL_SEEDS``.
    """
    from rlkit.evaluation import EVAL_SEEDS

    seeds = tuple(EVAL_SEEDS if seeds is None else seeds)
    env = HammerEnv(weights=weights, **env_kwargs)
    returns, successes, depths = [], [], []
    term_sums = {k: 0.0 for k in rw.TERMS}
    weighted_sums = {k: 0.0 for k in rw.TERMS}
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=int(seed))
            total, done, info = 0.0, False, {}
            while not done:
                obs, reward, terminated, truncated, info = env.step(np.asarray(policy(obs), dtype=np.float32))
                total += reward
                for k in rw.TERMS:
                    term_sums[k] += info["reward_terms"][k]
                    weighted_sums[k] += info["weighted_terms"][k]
                done = terminated or truncated
            returns.append(total)
            successes.append(bool(info["success"]))
            depths.append(float(info["nail_depth"]))
    finally:
        env.close()
    n = len(seeds)
    return {
        "return": float(np.mean(returns)),
        "returns": [float(r) for r in returns],
        "success_rate": float(np.mean(successes)),
        "successes": successes,
        "nail_depth": float(np.mean(depths)),
        "terms": {k: v / n for k, v in term_sums.items()},
        "weighted_terms": {k: v / n for k, v in weighted_sums.items()},
        "seeds": seeds,
    }


def hammer_eval_fn(
    weights: Mapping[str, float] | None = None,
    seeds: Sequence[int] | None = None,
    **env_kwargs: Any,
) -> Callable[[Any, Any], dict[str, float]]:
    """An ``eval_fn`` for ``train_ppo``: at every evaluation, the deterministic policy's ``success_rate``,
    ``nail_depth``, and per term ``term_<name>`` (mean per-episode sum of the raw term) and ``return_<name>``
    (the same, weighted and signed: they add up to the return) under ``weights`` (``evaluate_hammer``)."""
    from rlkit.evaluation import torch_policy

    def eval_fn(actor: Any, obs_rms: Any) -> dict[str, float]:
        act = torch_policy(actor, deterministic=True)
        policy = act if obs_rms is None else (lambda obs: act(obs_rms.normalize(obs)))
        res = evaluate_hammer(policy, weights, seeds, **env_kwargs)
        return {"success_rate": res["success_rate"], "nail_depth": res["nail_depth"],
                **{f"term_{k}": v for k, v in res["terms"].items()},
                **{f"return_{k}": v for k, v in res["weighted_terms"].items()}}

    return eval_fn


# -- scripted policies: what a reward rewards, before any training ------------------------------------------


def _toward(target: np.ndarray, grip: np.ndarray, gain: float = 30.0) -> np.ndarray:
    """Hand velocity action (in [-1, 1]) that moves the grip point towards ``target``: a P controller."""
    return np.clip((target - grip) * gain, -1.0, 1.0)


def expert_policy(obs: np.ndarray) -> np.ndarray:
    """A scripted hammerer (reads only the observation): reach the handle, close, lift the head to the
    nail's height, then drive it in and hold still. Drives the nail on every start state."""
    o = np.asarray(obs, dtype=np.float64)
    grip, handle, face, nail = o[0:3], o[7:10], o[14:17], o[20:23]
    held = o[30] > 0.5 and o[31] > 0.5 and o[32] > 0.9  # both pads on the handle, squeezing
    action = np.zeros(4)
    if o[23] >= SUCCESS_DEPTH + 0.005:  # driven: hold the head still just off the nail, at its height
        action[:3] = _toward(grip + np.array([nail[0] - face[0] - 0.005, 0.0, nail[2] - face[2]]), grip)
        action[3] = 1.0
    elif not held:  # reach: hover over the handle, go down, then close
        over = float(np.linalg.norm(grip[:2] - handle[:2])) < 0.006
        target = handle + np.array([0.0, 0.0, 0.0 if over else 0.03])
        action[:3] = _toward(target, grip)
        action[3] = 1.0 if float(np.linalg.norm(grip - handle)) < 0.008 else -1.0
    else:  # carry: head to the nail's height and y first, then forward through the nail
        offset = np.array([0.0, nail[1] - face[1], nail[2] - face[2]])
        if abs(offset[2]) < 0.02:
            offset[0] = o[27] + 0.01  # goal - face, a little past it
        action[:3] = _toward(grip + offset, grip)
        action[3] = 1.0
    return action.astype(np.float32)


def pushing_policy(obs: np.ndarray) -> np.ndarray:
    """A scripted reward hacker: never grasps; keeps the hand open and low, so that its rear pad pushes the
    handle, and shoves the hammer along the table until its head is under the nail at the block, steering it
    onto the nail's line. Earns most of ``move`` and never drives the nail."""
    o = np.asarray(obs, dtype=np.float64)
    grip, face, nail = o[0:3], o[14:17], o[20:23]
    action = np.zeros(4)
    action[:3] = _toward(grip + np.array([0.05, nail[1] - face[1], 0.02 - grip[2]]), grip)
    action[3] = -1.0  # fingers open: the handle is pushed, never pinched
    return action.astype(np.float32)
