"""The hammer lab env (rlkit.envs.hammer): API, reward terms on constructed states, nail physics, determinism."""

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rlkit.envs import hammer_rewards as rw
from rlkit.envs import make_env
from rlkit.envs.hammer import (
    NAIL_TRAVEL,
    OBS_LAYOUT,
    SUCCESS_DEPTH,
    HammerEnv,
    evaluate_hammer,
    expert_policy,
    pushing_policy,
    register_hammer,
)


def _hand_q(env: HammerEnv) -> slice:
    return env._hand_q


def _place_hammer(env: HammerEnv, face_pos, face_vel=(0.0, 0.0, 0.0)) -> None:
    """Put the (unrotated) hammer so that its face is at ``face_pos``, moving at ``face_vel``; forward."""
    m, d = env.model, env.data
    q = env._hammer_q
    offset = m.site_pos[m.site("face").id]
    d.qpos[q : q + 3] = np.asarray(face_pos) - offset
    d.qpos[q + 3 : q + 7] = [1.0, 0.0, 0.0, 0.0]
    dof = m.jnt_dofadr[m.joint("hammer").id]
    d.qvel[dof : dof + 6] = [*face_vel, 0.0, 0.0, 0.0]
    mujoco.mj_forward(m, d)


def _park_hand(env: HammerEnv) -> None:
    """Move the hand out of the way (far back and up), fingers open; forward."""
    env.data.qpos[_hand_q(env)] = [-0.14, -0.15, 0.25]
    mujoco.mj_forward(env.model, env.data)


def _nail_head(env: HammerEnv) -> np.ndarray:
    return env.data.site_xpos[env.model.site("nail_head").id].copy()


# -- API ---------------------------------------------------------------------------------------------------


def test_check_env_spaces_and_time_limit():
    env = make_env("rlkit/Hammer-v0", seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "Box bound is infinite" warnings for the observation space
        check_env(env.unwrapped)
    assert env.observation_space.shape == (33,) and env.observation_space.dtype == np.float32
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    assert env.spec.max_episode_steps == 100
    assert max(s.stop for s in OBS_LAYOUT.values()) == 33
    env.reset(seed=1)
    for t in range(1, 101):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (t == 100)


def test_registered_weights_and_register_hammer():
    assert make_env("rlkit/Hammer-v0").unwrapped.weights == rw.GOOD_WEIGHTS
    assert make_env("rlkit/HammerBadWeights-v0").unwrapped.weights == rw.BAD_WEIGHTS
    env_id = register_hammer("rlkit/HammerTestOnlyMove-v0", {"move": 1.0}, max_episode_steps=20)
    env = make_env(env_id)
    assert env.unwrapped.weights == {**{k: 0.0 for k in rw.TERMS}, "move": 1.0}
    assert env.spec.max_episode_steps == 20 and env.unwrapped.max_episode_steps == 20
    assert register_hammer(env_id, {"move": 1.0}, max_episode_steps=20) == env_id  # same again: no-op
    with pytest.raises(KeyError, match="unknown reward terms"):
        HammerEnv(weights={"speed": 1.0})


def test_determinism_under_seeds():
    def rollout(seed):
        env = HammerEnv()
        obs, _ = env.reset(seed=seed)
        actions = np.random.default_rng(123).uniform(-1, 1, (40, 4)).astype(np.float32)
        out = [obs]
        for a in actions:
            obs, r, *_ = env.step(a)
            out.append(np.append(obs, r))
        return out

    a, b, c = rollout(7), rollout(7), rollout(8)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


def test_info_carries_every_term_and_the_weighted_sum_is_the_reward():
    weights = {"align": 0.3, "grasp": 1.0, "lift": 2.0, "move": 4.0, "overshoot": 1.5, "slow": 0.7, "redundant": 3.0}
    env = HammerEnv(weights=weights)
    obs, _ = env.reset(seed=3)
    for t in range(30):
        obs, reward, _, _, info = env.step(expert_policy(obs) if t % 3 else env.action_space.sample())
        assert set(info["reward_terms"]) == set(rw.TERMS) == set(info["weighted_terms"])
        assert all(0.0 <= v <= 1.0 for v in info["reward_terms"].values())
        for k in rw.TERMS:
            sign = 1.0 if k in rw.PROGRESS_TERMS else -1.0
            assert info["weighted_terms"][k] == pytest.approx(sign * weights[k] * info["reward_terms"][k])
        assert reward == pytest.approx(sum(info["weighted_terms"].values()))
        assert info["nail_depth"] == pytest.approx(float(obs[OBS_LAYOUT["nail_depth"]][0]))
        assert info["success"] == (info["nail_depth"] >= SUCCESS_DEPTH)


# -- reward terms as functions ------------------------------------------------------------------------------


def test_reward_functions_on_hand_constructed_values():
    p = np.array([0.1, 0.2, 0.0125])
    assert rw.align_reward(p, p) == 1.0
    assert rw.align_reward(p + np.array([0, 0, rw.ALIGN_SCALE]), p) == pytest.approx(0.5)
    assert rw.align_reward(p + np.array([0, 0, 0.06]), p) < rw.align_reward(p + np.array([0, 0, 0.01]), p)

    assert rw.grasp_reward(True, True, True, False) == 1.0  # pinched
    assert rw.grasp_reward(False, False, True, True) == 1.0  # between the pads, off the table
    assert rw.grasp_reward(True, False, True, False) == 0.0  # one pad on the table: not held yet
    assert rw.grasp_reward(True, True, False, False) == 0.0  # a closed fist pushing it: both pads, one side
    assert rw.grasp_reward(False, False, True, False) == 0.0  # between the pads but on the table, untouched

    assert rw.lift_reward(0.07, 0.07, 0.0175) == 1.0
    assert rw.lift_reward(0.0175, 0.07, 0.0175) == 0.0
    assert rw.lift_reward((0.07 + 0.0175) / 2, 0.07, 0.0175) == pytest.approx(0.5)
    assert rw.lift_reward(0.2, 0.07, 0.0175) == 0.0

    goal = np.array([0.27, 0.13, 0.07])
    assert rw.move_reward(goal, goal) == 1.0
    assert rw.move_reward(goal - np.array([0, 0, 0.05]), goal) == 1.0  # horizontal only: under the goal counts fully
    assert rw.move_reward(goal - np.array([0.15, 0, 0]), goal) == pytest.approx(0.5)
    assert rw.move_reward(goal - np.array([1.0, 0, 0]), goal) == 0.0
    assert rw.move_reward(goal - np.array([0, 0.15 / rw.LINE_WEIGHT, 0]), goal) == pytest.approx(0.5)  # off the line

    assert rw.overshoot_penalty(0.20, 0.22) == 0.0  # behind the nail
    assert rw.overshoot_penalty(0.22, 0.22) == 0.0  # at it (driving it)
    assert rw.overshoot_penalty(0.22 + 0.01 + 0.03, 0.22) == 1.0  # past it
    assert 0.0 < rw.overshoot_penalty(0.245, 0.22) < 1.0

    assert rw.slow_penalty(driven=False) == 1.0  # every step before the nail is driven
    assert rw.slow_penalty(driven=True) == 0.0  # and none after

    assert rw.redundant_penalty(True, True, 0.5) == 1.0  # hitting a flush nail
    assert rw.redundant_penalty(True, True, 0.0) == 0.0  # resting on it
    assert rw.redundant_penalty(False, True, 0.5) == 0.0  # the nail is not driven yet
    assert rw.redundant_penalty(True, False, 0.5) == 0.0  # not touching it

    assert rw.weighted_terms(dict.fromkeys(rw.TERMS, 1.0), rw.GOOD_WEIGHTS)["overshoot"] == -3.0


# -- reward terms in simulated states ----------------------------------------------------------------------


def test_align_is_maximal_with_the_hand_at_the_handle():
    env = HammerEnv()
    env.reset(seed=0)
    start = env.reward_terms()["align"]
    handle = env.data.site_xpos[env.model.site("handle").id].copy()
    env.data.qpos[_hand_q(env)] = [handle[0], handle[1], 0.015]  # grip point at the handle (its lowest height)
    mujoco.mj_forward(env.model, env.data)
    at_handle = env.reward_terms()["align"]
    assert at_handle > 0.99 > 0.5 > start


def test_grasp_only_when_the_handle_is_held():
    env = HammerEnv()
    obs, _ = env.reset(seed=0)
    assert env.reward_terms()["grasp"] == 0.0
    grasped_at = None
    for t in range(30):
        obs, _, _, _, info = env.step(expert_policy(obs))
        if info["reward_terms"]["grasp"] == 1.0 and grasped_at is None:
            grasped_at = t
            assert obs[OBS_LAYOUT["pad_touch"]].tolist() == [1.0, 1.0]
    assert grasped_at is not None and grasped_at < 12
    assert obs[OBS_LAYOUT["handle"]][2] > 0.03  # ... and lifted with it

    env.reset(seed=0)  # pushing with a closed fist never counts as a grasp
    obs, _ = env.reset(seed=0)
    for _ in range(40):
        obs, _, _, _, info = env.step(pushing_policy(obs))
        assert info["reward_terms"]["grasp"] == 0.0


def test_overshoot_only_with_the_head_past_the_nail():
    env = HammerEnv()
    env.reset(seed=0)
    _park_hand(env)
    nail = _nail_head(env)
    assert env.reward_terms()["overshoot"] == 0.0
    _place_hammer(env, [nail[0] - 0.02, nail[1], nail[2]])  # in front of the nail
    assert env.reward_terms()["overshoot"] == 0.0
    _place_hammer(env, [nail[0] + 0.045, nail[1], 0.0175])  # on the table, under and past the nail
    terms = env.reward_terms()
    assert terms["overshoot"] == 1.0 and terms["move"] > 0.9 and terms["lift"] == 0.0


def test_redundant_only_when_the_nail_is_already_driven():
    def hit(depth):
        env = HammerEnv()
        env.reset(seed=0)
        _park_hand(env)
        env.data.qpos[env._nail_q] = depth
        mujoco.mj_forward(env.model, env.data)
        nail = _nail_head(env)
        _place_hammer(env, nail + np.array([0.0005, 0, 0]), face_vel=(0.3, 0, 0))  # touching it, moving into it
        return env.reward_terms()

    flush, fresh = hit(NAIL_TRAVEL), hit(0.0)
    assert flush["redundant"] == 1.0 and flush["slow"] == 0.0
    assert fresh["redundant"] == 0.0 and fresh["slow"] == 1.0  # a hit on a fresh nail: not redundant, not yet driven


# -- nail physics -------------------------------------------------------------------------------------------


def test_nail_resists_rest_leaning_and_the_hand_but_moves_under_an_impact():
    env = HammerEnv()
    env.reset(seed=0)
    for _ in range(25):  # 1 s of nothing (fingers half open): gravity alone
        env.step(np.zeros(4, dtype=np.float32))
    assert env.nail_depth == 0.0

    env.reset(seed=0)  # the hammer dropped with its face against the nail's head: it leans, then falls
    _park_hand(env)
    _place_hammer(env, _nail_head(env) - np.array([0.001, 0, 0]))
    mujoco.mj_step(env.model, env.data, nstep=200)
    assert env.nail_depth < 1e-3

    env.reset(seed=0)  # the hand alone can't touch the nail (collision bits)
    nail = _nail_head(env)
    env.data.qpos[_hand_q(env)] = [nail[0] - 0.05, nail[1], nail[2]]
    mujoco.mj_forward(env.model, env.data)
    for _ in range(10):
        env.step(np.array([1.0, 0.0, 0.0, 1.0], dtype=np.float32))
    assert env.nail_depth == 0.0

    env.reset(seed=0)  # a swing: the free hammer's face hits the nail's head at 1 m/s
    _park_hand(env)
    _place_hammer(env, _nail_head(env) - np.array([0.01, 0, 0]), face_vel=(1.0, 0, 0))
    mujoco.mj_step(env.model, env.data, nstep=40)
    assert env.nail_depth > 0.005


# -- the lesson, scripted -----------------------------------------------------------------------------------


def test_scripted_expert_drives_the_nail_and_the_pusher_hacks_bad_weights():
    seeds = range(4)
    expert_good = evaluate_hammer(expert_policy, rw.GOOD_WEIGHTS, seeds)
    pusher_good = evaluate_hammer(pushing_policy, rw.GOOD_WEIGHTS, seeds)
    expert_bad = evaluate_hammer(expert_policy, rw.BAD_WEIGHTS, seeds)
    pusher_bad = evaluate_hammer(pushing_policy, rw.BAD_WEIGHTS, seeds)
    assert expert_good["success_rate"] == 1.0 and pusher_good["success_rate"] == 0.0
    assert expert_good["return"] > 5 * pusher_good["return"]  # good weights: hammering pays, shoving doesn't
    assert pusher_bad["return"] > 0.95 * expert_bad["return"]  # bad weights: shoving pays as well as hammering
    assert pusher_bad["terms"]["move"] > 85  # of at most 100 (one per step)
    assert sum(expert_good["weighted_terms"].values()) == pytest.approx(expert_good["return"])
