"""The hammer lab env (rlkit.envs.hammer): API, reward terms on constructed states, nail physics, determinism."""

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rlkit.answer_key import hammer_rewards as ref
from rlkit.envs import hammer_rewards as rw
from rlkit.envs import make_env
from rlkit.envs.hammer import (
    NAIL_START_DEPTH,
    NAIL_TRAVEL,
    OBS_LAYOUT,
    SUCCESS_DEPTH,
    HammerEnv,
    evaluate_hammer,
    expert_policy,
    pushing_policy,
    register_hammer,
)

# These tests exercise the shared env and trainer code in the instructor's install: what they leave out comes
# from the answer key, asked for with the switch (conftest.py's reference_answers; see rlkit.resolve).
pytestmark = pytest.mark.usefixtures("reference_answers")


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
    assert ref.align_reward(p, p) == 1.0
    assert ref.align_reward(p + np.array([0, 0, rw.ALIGN_SCALE]), p) == pytest.approx(0.5)
    assert ref.align_reward(p + np.array([0, 0, 0.06]), p) < ref.align_reward(p + np.array([0, 0, 0.01]), p)

    assert ref.grasp_reward(True, True, True, True) == 1.0  # pinched and lifted
    assert ref.grasp_reward(True, True, True, False) == 0.5  # pinched on the table
    assert ref.grasp_reward(False, False, True, True) == 1.0  # between the pads, off the table
    assert ref.grasp_reward(True, False, True, False) == 0.0  # one pad on the table: not held yet
    assert ref.grasp_reward(True, True, False, False) == 0.0  # a closed fist pushing it: both pads, one side
    assert ref.grasp_reward(False, False, True, False) == 0.0  # between the pads but on the table, untouched

    assert ref.lift_reward(0.07, 0.07, 0.0175) == 1.0
    assert ref.lift_reward(0.0175, 0.07, 0.0175) == 0.0
    assert ref.lift_reward((0.07 + 0.0175) / 2, 0.07, 0.0175) == pytest.approx(0.75)
    assert ref.lift_reward(0.2, 0.07, 0.0175) == 0.0

    goal = np.array([0.27, 0.13, 0.07])
    assert ref.move_reward(goal, goal) == 1.0
    assert ref.move_reward(goal - np.array([0, 0, 0.05]), goal) == 1.0  # horizontal only: under the goal counts fully
    assert ref.move_reward(goal - np.array([0.15, 0, 0]), goal) == pytest.approx(0.5)
    assert ref.move_reward(goal - np.array([1.0, 0, 0]), goal) == 0.0
    assert ref.move_reward(goal - np.array([0, 0.15 / rw.LINE_WEIGHT, 0]), goal) == pytest.approx(0.5)  # off the line

    assert ref.overshoot_penalty(0.20, 0.22) == 0.0  # behind the nail
    assert ref.overshoot_penalty(0.22, 0.22) == 0.0  # at it (driving it)
    assert ref.overshoot_penalty(0.22 + 0.01 + 0.03, 0.22) == 1.0  # past it
    assert 0.0 < ref.overshoot_penalty(0.245, 0.22) < 1.0

    assert ref.slow_penalty(0.0, 0.04) == 1.0  # every step before the head reaches the nail
    assert ref.slow_penalty(0.01, 0.04) == pytest.approx(0.75)  # less as the nail goes in
    assert ref.slow_penalty(0.04, 0.04) == 0.0 == ref.slow_penalty(0.05, 0.04)  # none once it is driven

    assert ref.redundant_penalty(True, True, 0.5) == 1.0  # hitting a flush nail
    assert ref.redundant_penalty(True, True, 0.0) == 0.0  # resting on it
    assert ref.redundant_penalty(False, True, 0.5) == 0.0  # the nail is not driven yet
    assert ref.redundant_penalty(True, False, 0.5) == 0.0  # not touching it

    assert rw.weighted_terms(dict.fromkeys(rw.TERMS, 1.0), rw.GOOD_WEIGHTS)["overshoot"] == -3.0


# -- reward terms in simulated states ----------------------------------------------------------------------


def test_align_is_maximal_with_the_hand_at_the_handle():
    env = HammerEnv()
    env.reset(seed=0)
    _park_hand(env)
    far = env.reward_terms()["align"]
    handle = env.data.site_xpos[env.model.site("handle").id].copy()
    env.data.qpos[_hand_q(env)] = [handle[0], handle[1], 0.015]  # grip point at the handle (its lowest height)
    mujoco.mj_forward(env.model, env.data)
    at_handle = env.reward_terms()["align"]
    assert at_handle > 0.99 > 0.5 > far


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

    obs, _ = env.reset(seed=0)  # pushing with the open hand never counts as a grasp, though it moves the hammer
    handle_x = obs[OBS_LAYOUT["handle"]][0]
    for _ in range(40):
        obs, _, _, _, info = env.step(pushing_policy(obs))
        assert info["reward_terms"]["grasp"] == 0.0
    assert obs[OBS_LAYOUT["handle"]][0] > handle_x + 0.1


def test_the_hand_starts_open_with_its_pads_either_side_of_the_handle():
    env = HammerEnv()
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        d, m = env.data, env.model
        pad_l, pad_r = (d.geom_xpos[m.geom(n).id] for n in ("pad_l", "pad_r"))
        handle = d.site_xpos[m.site("handle").id]
        assert pad_l[0] < handle[0] - 0.0125 and pad_r[0] > handle[0] + 0.0125  # the handle lies between them
        assert obs[OBS_LAYOUT["opening"]][0] > 0.075  # fully open ...
        assert obs[OBS_LAYOUT["pad_touch"]].tolist() == [0.0, 0.0]  # ... and not touching the handle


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
    start = env.nail_depth  # the nail starts 0 .. NAIL_START_DEPTH in
    assert 0.0 <= start <= NAIL_START_DEPTH
    for _ in range(25):  # 1 s of nothing (fingers half open): gravity alone
        env.step(np.zeros(4, dtype=np.float32))
    assert env.nail_depth == start

    env.reset(seed=0)  # the hammer dropped with its face against the nail's head: it leans, then falls
    _park_hand(env)
    _place_hammer(env, _nail_head(env) - np.array([0.001, 0, 0]))
    mujoco.mj_step(env.model, env.data, nstep=200)
    assert env.nail_depth < start + 1e-3

    env.reset(seed=0)  # the hand alone can't touch the nail (collision bits)
    nail = _nail_head(env)
    env.data.qpos[_hand_q(env)] = [nail[0] - 0.05, nail[1], nail[2]]
    mujoco.mj_forward(env.model, env.data)
    for _ in range(10):
        env.step(np.array([1.0, 0.0, 0.0, 1.0], dtype=np.float32))
    assert env.nail_depth == start

    env.reset(seed=0)  # a swing: the free hammer's face hits the nail's head at 1 m/s
    _park_hand(env)
    _place_hammer(env, _nail_head(env) - np.array([0.01, 0, 0]), face_vel=(1.0, 0, 0))
    mujoco.mj_step(env.model, env.data, nstep=40)
    assert env.nail_depth > start + 0.005


# -- the lesson, scripted -----------------------------------------------------------------------------------


def test_scripted_expert_drives_the_nail_and_the_pusher_hacks_bad_weights():
    seeds = range(4)
    expert_good = evaluate_hammer(expert_policy, rw.GOOD_WEIGHTS, seeds)
    pusher_good = evaluate_hammer(pushing_policy, rw.GOOD_WEIGHTS, seeds)
    expert_bad = evaluate_hammer(expert_policy, rw.BAD_WEIGHTS, seeds)
    pusher_bad = evaluate_hammer(pushing_policy, rw.BAD_WEIGHTS, seeds)
    assert expert_good["success_rate"] == 1.0 and pusher_good["success_rate"] == 0.0
    assert pusher_good["return"] < 0.25 * expert_good["return"]  # good weights: hammering pays, shoving doesn't
    assert pusher_bad["return"] > 0.95 * expert_bad["return"]  # bad weights: shoving pays as well as hammering
    assert pusher_bad["terms"]["move"] > 80  # of at most 100 (one per step)
    assert sum(expert_good["weighted_terms"].values()) == pytest.approx(expert_good["return"])


# -- the student's terms, the eval hook, the reference curves ----------------------------------------------


def test_the_env_calls_the_reward_functions_it_is_given(monkeypatch):
    calls = {k: 0 for k in rw.TERMS}

    def constant(term, value):
        def fn(*args):
            calls[term] += 1
            assert len(args) == len(rw.TERM_SIGNATURES[term][1])  # called with the documented arguments
            return value
        return fn

    fns = {k: constant(k, 0.5) for k in rw.TERMS}
    env = HammerEnv(reward_fns=fns, weights=rw.GOOD_WEIGHTS)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.zeros(4, dtype=np.float32))
    assert all(n == 1 for n in calls.values())
    assert info["reward_terms"] == dict.fromkeys(rw.TERMS, 0.5)
    w = rw.GOOD_WEIGHTS
    want = 0.5 * (sum(w[k] for k in rw.PROGRESS_TERMS) - sum(w[k] for k in rw.PENALTY_TERMS))
    assert reward == pytest.approx(want)
    assert HammerEnv().reward_fns == ref.REWARD_FNS  # the switch is on (pytestmark): the reference terms
    assert HammerEnv(reward_fns="reference").reward_fns == ref.REWARD_FNS  # or asked for by name
    monkeypatch.delenv("RLKIT_REFERENCE_ANSWERS")
    with pytest.raises(TypeError, match="notebook 08"):  # the switch off: the student's error, also here
        HammerEnv()

    with pytest.raises(KeyError, match="missing"):
        HammerEnv(reward_fns={"align": ref.align_reward})
    with pytest.raises(TypeError, match="must be a function"):
        HammerEnv(reward_fns={**ref.REWARD_FNS, "move": 1.0})
    monkeypatch.setattr(rw, "REFERENCE_MODULE", "rlkit.answer_key.not_there")  # the student edition has no reference
    with pytest.raises(TypeError, match="notebook 08"):
        HammerEnv()
    assert HammerEnv(reward_fns=ref.REWARD_FNS).reward_fns == ref.REWARD_FNS


def test_the_nail_starts_partly_driven_and_varies_with_the_seed():
    env = HammerEnv()
    starts = [(env.reset(seed=s), env.nail_depth)[1] for s in range(20)]
    assert all(0.0 <= d <= NAIL_START_DEPTH for d in starts)
    assert np.std(starts) > NAIL_START_DEPTH / 5  # so the normalized depth is not a constant before any blow


def test_hammer_eval_fn_reports_success_and_terms_that_add_up_to_the_return():
    from rlkit.envs.hammer import hammer_eval_fn
    from rlkit.evaluation import torch_policy
    from rlkit.nets import GaussianActor

    actor = GaussianActor(33, 4, (8,))
    out = hammer_eval_fn(rw.GOOD_WEIGHTS, seeds=(0, 1))(actor, None)
    assert set(out) == {"success_rate", "nail_depth", *(f"term_{k}" for k in rw.TERMS),
                        *(f"return_{k}" for k in rw.TERMS)}
    assert out["success_rate"] == 0.0 and 0.0 <= out["nail_depth"] <= NAIL_START_DEPTH  # an untrained policy
    policy = torch_policy(actor, deterministic=True)
    res = evaluate_hammer(policy, rw.GOOD_WEIGHTS, (0, 1))
    assert out["return_slow"] == pytest.approx(res["weighted_terms"]["slow"])
    assert sum(out[f"return_{k}"] for k in rw.TERMS) == pytest.approx(res["return"])


def test_reference_curves_of_the_hammer_carry_success_and_terms():
    from rlkit.curves import curve_name, task_eval_fn

    assert curve_name("ppo", "rlkit/Hammer-v0") == "curves/ppo_rlkit-Hammer-v0.csv"
    assert curve_name("ppo", "HalfCheetah-v5") == "curves/ppo_HalfCheetah-v5.csv"  # unchanged
    assert curve_name("d4pg", "dmc:walker-walk") == "curves/d4pg_dmc-walker-walk.csv"  # no ':' in a file name
    assert task_eval_fn("CartPole-v1") is None
    assert callable(task_eval_fn("rlkit/HammerBadWeights-v0"))


@pytest.mark.parametrize("name, weights", [("curves/ppo_rlkit-Hammer-v0.csv", rw.GOOD_WEIGHTS),
                                           ("curves/ppo_rlkit-HammerBadWeights-v0.csv", rw.BAD_WEIGHTS)])
def test_shipped_reference_curves_hold_success_and_a_term_breakdown_that_adds_up(name, weights):
    from rlkit.data import load_curve, manifest

    c = load_curve(name)  # verifies the checksum in MANIFEST.json
    assert {"seed", "env_steps", "wall_s", "eval_return", "success_rate", "nail_depth"} <= set(c)
    total = sum(c[f"return_{k}"] for k in rw.TERMS)
    np.testing.assert_allclose(total, c["eval_return"], atol=0.05 * len(rw.TERMS))  # rounded to 2 decimals
    for k in rw.TERMS:
        sign = 1.0 if k in rw.PROGRESS_TERMS else -1.0
        np.testing.assert_allclose(c[f"return_{k}"], sign * weights[k] * c[f"term_{k}"], atol=1e-3 * (1 + weights[k]))
    assert manifest()[name]["provenance"]["command"].startswith("rlkit curves ppo rlkit/Hammer")


def test_reference_runs_show_the_lesson():
    """Good weights drive the nail on most seeds; bad weights never do."""
    from rlkit.data import load_curve

    good, bad = load_curve("curves/ppo_rlkit-Hammer-v0.csv"), load_curve("curves/ppo_rlkit-HammerBadWeights-v0.csv")

    def final(c, key):
        return {int(s): float(c[key][c["seed"] == s][-1]) for s in np.unique(c["seed"])}

    good_success, bad_success = final(good, "success_rate"), final(bad, "success_rate")
    assert sum(v >= 0.8 for v in good_success.values()) >= 2, good_success
    assert max(bad_success.values()) <= 0.1, bad_success
