"""The Go2 velocity-tracking env: model parameters, gymnasium conventions, autoreset, rewards, eval, bench."""

from __future__ import annotations

import re
import warnings
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rlkit.answer_key import go2 as ref
from rlkit.envs import go2 as go2_module
from rlkit.envs import go2_rewards as rw
from rlkit.envs.go2 import (
    ASSET_PATH,
    JOINT_NAMES,
    Go2Config,
    Go2Env,
    Go2State,
    Go2VecEnv,
    go2_config,
    load_model,
    make_go2_env,
    make_go2_vec_env,
    parse_go2_id,
    projected_gravity,
    quat_rotate_inverse,
)
from rlkit.envs.go2_bench import go2_throughput
from rlkit.envs.go2_eval import EVAL_COMMANDS, evaluate_go2

# These tests exercise the shared env and trainer code in the instructor's install: what they leave out comes
# from the answer key, asked for with the switch (conftest.py's reference_answers; see rlkit.resolve).
pytestmark = pytest.mark.usefixtures("reference_answers")

P = rw.RewardParams()
QUIET = replace(Go2Config(), reset_joint_noise=0.0, reset_velocity_noise=0.0, random_yaw=False, nthread=1)


# -- the model ---------------------------------------------------------------------------------------------


def test_model_matches_the_published_go2_parameters():
    m = load_model()
    assert mujoco.mj_getTotalmass(m) == pytest.approx(15.206, abs=0.01)  # Menagerie go2.xml
    assert m.body("base").mass[0] == pytest.approx(6.921)
    for leg in ("FR", "FL", "RR", "RL"):
        assert m.body(f"{leg}_hip").mass[0] + m.body(f"{leg}_thigh").mass[0] + m.body(f"{leg}_calf").mass[0] == \
            pytest.approx(2.0714, abs=1e-3)
        assert m.body(f"{leg}_calf").pos[2] == pytest.approx(-0.213)  # thigh length
        assert m.geom(f"{leg}_foot").pos[2] == pytest.approx(-0.213)  # calf length to the foot centre
        assert m.geom(f"{leg}_foot").size[0] == pytest.approx(0.022)
        np.testing.assert_allclose(m.joint(f"{leg}_hip_joint").range, [-1.0472, 1.0472])
        np.testing.assert_allclose(m.joint(f"{leg}_calf_joint").range, [-2.7227, -0.83776])
        thigh = [-1.5708, 3.4907] if leg[0] == "F" else [-0.5236, 4.5379]
        np.testing.assert_allclose(m.joint(f"{leg}_thigh_joint").range, thigh)
    limits = np.abs(m.actuator_forcerange[:, 1])
    np.testing.assert_allclose(limits, [23.7, 23.7, 45.43] * 4)
    # qpos, qvel and actuators share one order (FR, FL, RR, RL x hip, thigh, calf)
    assert tuple(m.joint(j).name for j in m.actuator_trnid[:, 0]) == JOINT_NAMES
    np.testing.assert_array_equal(m.jnt_qposadr[m.actuator_trnid[:, 0]], np.arange(7, 19))


def test_loading_through_mjspec_gives_the_same_model():
    # the path a Menagerie scene.xml takes (sensors added only where missing): same sizes for our file
    direct, via_spec = load_model(), load_model(ASSET_PATH)
    assert (via_spec.nq, via_spec.nu, via_spec.nsensordata) == (direct.nq, direct.nu, direct.nsensordata)
    feet_only = load_model(collisions="feet")
    colliding = [feet_only.geom(g).name for g in range(feet_only.ngeom) if feet_only.geom_conaffinity[g]]
    assert sorted(colliding) == ["FL_foot", "FR_foot", "RL_foot", "RR_foot"]


def _menagerie_like(tmp_path) -> str:
    """Our MJCF rewritten the way Menagerie's go2.xml differs: bodies (so qpos) in the order FL, FR, RL, RR,
    torque motors, foot geoms named FR..RL, no sites or sensors, elliptic cone; plus a scene.xml."""
    text = re.sub(r"<sensor>.*?</sensor>|\s*<site name=\"\w\w_foot\"[^>]*/>", "", ASSET_PATH.read_text(), flags=re.S)
    legs = {}
    for leg in ("FR", "FL", "RR", "RL"):
        text = text.replace(f'name="{leg}_foot" class="foot"', f'name="{leg}" class="foot"')
        start = text.index(f'      <body name="{leg}_hip"')
        end = text.find("\n\n      <body name=", start + 1)
        legs[leg] = (start, end if end >= 0 else text.index("\n    </body>\n  </worldbody>", start))
    first, last = min(a for a, _ in legs.values()), max(b for _, b in legs.values())
    body = "\n\n".join(text[slice(*legs[leg])] for leg in ("FL", "FR", "RL", "RR"))
    text = text[:first] + body + text[last:]
    text = re.sub(r'<position name="(\w+)_(hip|thigh|calf)" joint="(\w+)" class="\w+"/>',
                  lambda m: f'<motor name="{m[1]}_{m[2]}" joint="{m[3]}" ctrlrange="'
                  f'{"-45.43 45.43" if m[2] == "calf" else "-23.7 23.7"}"/>', text)
    text = text.replace('cone="pyramidal" impratio="1"', 'cone="elliptic" impratio="100"')
    text = re.sub(r'\s*ctrl="[^"]*"', "", text)
    (tmp_path / "go2.xml").write_text(text)
    (tmp_path / "scene.xml").write_text('<mujoco model="scene"><include file="go2.xml"/></mujoco>')
    return str(tmp_path / "scene.xml")


def test_a_menagerie_style_model_gets_servos_sensors_and_the_actuator_order(tmp_path):
    path = _menagerie_like(tmp_path)
    raw = mujoco.MjModel.from_xml_path(path)
    assert raw.joint(1).name == "FL_hip_joint" and raw.nsensor == 0  # qpos order differs from actuator order
    env = Go2VecEnv(2, replace(QUIET, model_path=path), seed=0)
    env.reset(seed=0)
    for _ in range(50):
        _, _, terminated, _, _ = env.step(np.zeros((2, 12)))
    s = env.last_state
    assert not terminated.any() and s.foot_contact.all() and 0.22 < s.base_pos[0, 2] < 0.32
    np.testing.assert_allclose(np.abs(env.model.actuator_forcerange[:, 1]), [23.7, 23.7, 45.43] * 4)
    hips = [0, 3, 6, 9]  # right hips sit at -0.1, left ones at +0.1: a leg in the wrong slot shows
    np.testing.assert_array_equal(np.sign(s.joint_pos[:, hips]), np.sign(np.tile(s.default_pose[hips], (2, 1))))
    np.testing.assert_allclose(s.joint_pos, np.tile(s.default_pose, (2, 1)), atol=0.5)  # the knees sag under load


def test_pd_standing_pose_holds_for_two_seconds():
    env = Go2VecEnv(4, QUIET, seed=0)
    env.reset(seed=0)
    heights = []
    for _ in range(100):  # 2 s at 50 Hz
        _, _, terminated, truncated, _ = env.step(np.zeros((4, 12)))
        assert not terminated.any() and not truncated.any()
        heights.append(env.last_state.base_pos[:, 2])
    s = env.last_state
    assert 0.22 < np.min(heights[-50:]) and np.max(heights[-50:]) < 0.32
    assert np.all(-s.projected_gravity[:, 2] > np.cos(0.1))  # tilt under 0.1 rad
    assert s.foot_contact.all() and np.abs(s.base_lin_vel).max() < 0.05
    assert np.all(s.foot_force.sum(1) == pytest.approx(15.206 * 9.81, rel=0.1))  # the feet carry the weight


# -- gymnasium conventions ---------------------------------------------------------------------------------


def test_single_robot_env_passes_gymnasium_env_checker():
    env = Go2Env(QUIET)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning either, but the one every MuJoCo env gets:
        warnings.filterwarnings("ignore", message=".*observation space (minimum|maximum) value is")
        check_env(env, skip_render_check=True)
    env.close()


def test_vector_env_shapes_and_dtypes():
    env = Go2VecEnv(3, go2_config(nthread=1), seed=0)
    obs, info = env.reset(seed=1)
    assert env.single_observation_space.shape == (48,) and env.single_action_space.shape == (12,)
    assert obs.shape == (3, 48) and obs.dtype == np.float32 and info["command"].shape == (3, 3)
    assert env.metadata["autoreset_mode"].name == "SAME_STEP"
    obs, reward, terminated, truncated, infos = env.step(env.action_space.sample())
    assert obs.shape == (3, 48) and obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert reward.shape == (3,) and reward.dtype == np.float64
    assert terminated.dtype == bool and truncated.dtype == bool and terminated.shape == truncated.shape == (3,)
    assert set(infos["reward_terms"]) == {k for k, w in rw.DEFAULT_REWARD_WEIGHTS.items() if w}
    assert all(v.shape == (3,) for v in infos["reward_terms"].values())


def test_custom_observation_function_sets_the_space():
    env = Go2VecEnv(2, QUIET, observation_fn=lambda s: np.column_stack([s.command, s.base_pos[:, 2]]))
    obs, _ = env.reset(seed=0)
    assert env.single_observation_space.shape == (4,) and obs.shape == (2, 4)


def _trajectory(seed: int, steps: int = 15, nthread: int = 2) -> np.ndarray:
    env = Go2VecEnv(3, go2_config(nthread=nthread), seed=seed)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    out = [obs]
    for _ in range(steps):
        out.append(env.step(rng.uniform(-1, 1, (3, 12)))[0])
    return np.stack(out)


def test_seeds_make_runs_repeat():
    a, b, c = _trajectory(0), _trajectory(0, nthread=1), _trajectory(1)
    np.testing.assert_array_equal(a, b)  # bit-identical, also across thread counts
    assert not np.allclose(a, c)
    env = Go2VecEnv(2, QUIET)
    first = env.reset(seed=[5, 6])[0]
    np.testing.assert_array_equal(first, env.reset(seed=[5, 6])[0])  # a list of per-robot seeds, as rlkit passes


def test_time_limit_truncates_with_final_obs_and_episode_stats():
    env = Go2VecEnv(2, replace(QUIET, episode_seconds=0.2), seed=0)  # 10 control steps
    env.reset(seed=0)
    for t in range(1, 11):
        obs, _, terminated, truncated, infos = env.step(np.zeros((2, 12)))
        if t < 10:
            assert not truncated.any() and "_final_obs" not in infos
    assert truncated.all() and not terminated.any()
    assert infos["_final_obs"].all() and infos["_episode"].all()
    np.testing.assert_array_equal(infos["episode"]["l"], [10, 10])
    assert infos["final_obs"].shape == obs.shape and not np.allclose(infos["final_obs"], obs)
    np.testing.assert_allclose(obs[:, 6:9], [[0, 0, -1]] * 2, atol=1e-6)  # the new episode starts level
    assert env.episode_step.tolist() == [0, 0]
    assert set(infos["episode_reward_terms"]) == set(infos["reward_terms"])


def test_a_fall_terminates_and_never_also_truncates():
    env = Go2VecEnv(3, replace(QUIET, episode_seconds=0.1), seed=0)
    env.reset(seed=0)
    roll = np.pi / 2  # robot 1 lies on its side
    env._qpos[1, 3:7] = [np.cos(roll / 2), np.sin(roll / 2), 0.0, 0.0]
    _, _, terminated, truncated, infos = env.step(np.zeros((3, 12)))
    assert terminated.tolist() == [False, True, False] and not truncated.any()
    assert infos["_final_obs"].tolist() == [False, True, False]
    np.testing.assert_allclose(infos["final_obs"][1, 6:9], [0, -1, 0], atol=0.05)  # on its side: g_b = (0, -1, 0)
    rng = np.random.default_rng(0)
    for _ in range(30):  # short episodes under random actions: each end is one or the other
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, (3, 12)))
        assert not (terminated & truncated).any()


def test_rlkit_collect_rollout_runs_on_the_go2_env():
    import torch

    from rlkit.onpolicy.rollout import collect_rollout, make_actor_critic, make_buffer

    torch.manual_seed(0)
    envs = Go2VecEnv(4, replace(QUIET, episode_seconds=0.1), seed=0)
    obs, _ = envs.reset(seed=[0, 1, 2, 3])
    actor, critic = make_actor_critic(envs, (16,), "Tanh", 0.0)
    buffer = make_buffer(envs, 12)
    _, episodes = collect_rollout(envs, obs, actor, critic, buffer)
    assert len(episodes) == 8 and all(length == 5 for _, length in episodes)  # 2 time limits x 4 robots


# -- commands ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("preset", "axis"), [("x", 0), ("y", 1), ("yaw", 2)])
def test_command_presets_isolate_one_axis(preset, axis):
    env = Go2VecEnv(64, go2_config(commands=preset, nthread=1), seed=0)
    cmds = np.concatenate([env.reset(seed=s)[1]["command"] for s in range(3)])
    others = [k for k in range(3) if k != axis]
    assert np.all(cmds[:, others] == 0.0)
    assert cmds[:, axis].min() < -0.5 and cmds[:, axis].max() > 0.5 and np.all(np.abs(cmds[:, axis]) <= 1.0)


def test_commands_resample_at_the_interval():
    env = Go2VecEnv(2, replace(QUIET, resample_seconds=0.1), seed=0)  # every 5 control steps
    _, info = env.reset(seed=0)
    seen = [info["command"]]
    for _ in range(10):
        seen.append(env.step(np.zeros((2, 12)))[4]["command"])
    changed = [not np.array_equal(seen[t], seen[t - 1]) for t in range(1, 11)]
    assert changed == [False, False, False, False, True] * 2


def test_go2_env_ids():
    assert parse_go2_id("go2:x") == {"commands": "x", "physics": "legged_gym"}
    assert parse_go2_id("go2:omni:fast") == {"commands": "omni", "physics": "fast"}
    with pytest.raises(ValueError, match="unknown Go2 env id"):
        parse_go2_id("go2:sideways")
    envs = make_go2_vec_env("go2:yaw:fast", 2, seed=3)
    assert envs.config.control_dt == pytest.approx(0.02) and envs.config.decimation == 2
    assert np.all(envs.command[:, :2] == 0) and envs.single_action_space.shape == (12,)
    env = make_go2_env("go2:forward", seed=0)
    assert env.reset(seed=0)[1]["command"].tolist() == [0.5, 0.0, 0.0]


def test_go2_config_rejects_unknown_fields_and_bad_ranges():
    with pytest.raises(ValueError, match="unknown Go2Config"):
        go2_config(kpp=3)
    with pytest.raises(ValueError, match="three"):
        go2_config(commands=[(0, 1)])
    with pytest.raises(ValueError, match="unknown reward terms"):
        rw.reward_weights({"walk_nicely": 1.0})


# -- reward terms, each against a hand-derived case --------------------------------------------------------


def test_tracking_kernels_are_one_at_zero_error_and_fall_with_error():
    s = Go2State.blank(3, command=[[0.5, 0, 0.3]] * 3,
                       base_lin_vel=[[0.5, 0, 0], [0.0, 0, 0], [-0.5, 0, 0]],
                       base_ang_vel=[[0, 0, 0.3], [0, 0, 0.8], [0, 0, -0.7]])
    np.testing.assert_allclose(ref.tracking_lin_vel(s, P), [1.0, np.exp(-0.25 / 0.25), np.exp(-1.0 / 0.25)])
    np.testing.assert_allclose(ref.tracking_ang_vel(s, P), [1.0, np.exp(-0.25 / 0.25), np.exp(-1.0 / 0.25)])


def test_base_motion_and_orientation_penalties():
    tilt = 0.3
    s = Go2State.blank(1, base_lin_vel=[[0.1, 0.2, 0.5]], base_ang_vel=[[1.0, -2.0, 3.0]],
                       projected_gravity=[[np.sin(tilt), 0.0, -np.cos(tilt)]], base_pos=[[0, 0, 0.35]])
    assert rw.lin_vel_z(s, P)[0] == pytest.approx(0.25)
    assert rw.ang_vel_xy(s, P)[0] == pytest.approx(5.0)
    assert rw.orientation(s, P)[0] == pytest.approx(np.sin(tilt) ** 2)
    assert rw.upright(s, P)[0] == pytest.approx(np.exp(-np.sin(tilt) ** 2 / 0.2))
    assert rw.base_height(s, P)[0] == pytest.approx((0.35 - 0.25) ** 2)


def test_joint_and_action_penalties():
    tau = np.arange(1.0, 13.0)
    s = Go2State.blank(1, torques=[tau], joint_vel=[np.full(12, 2.0)], last_joint_vel=[np.zeros(12)],
                       action=[np.full(12, 0.5)], last_action=[np.zeros(12)])
    assert rw.torques(s, P)[0] == pytest.approx(650.0)  # sum tau^2 = 1 + 4 + ... + 144
    assert rw.energy(s, P)[0] == pytest.approx(2.0 * 78.0)
    assert rw.dof_acc(s, P)[0] == pytest.approx(12 * (2.0 / 0.02) ** 2)
    assert ref.action_rate(s, P)[0] == pytest.approx(3.0)
    pose = s.default_pose.copy()
    q = pose.copy()
    q[0] += 0.2  # hip off by 0.2 (weight 1), calf off by 0.5 (weight 0.1)
    q[2] += 0.5
    s = Go2State.blank(2, joint_pos=[pose, q], command=[[0, 0, 0], [0, 0, 0]])
    np.testing.assert_allclose(rw.pose(s, P), [1.0, np.exp(-(0.04 + 0.1 * 0.25))])
    np.testing.assert_allclose(rw.similar_to_default(s, P), [0.0, 0.7])
    np.testing.assert_allclose(rw.stand_still(s, P), [0.0, 0.7])
    s.command = np.array([[0, 0, 0], [0.5, 0, 0]])
    np.testing.assert_allclose(rw.stand_still(s, P), [0.0, 0.0])  # moving: no stand-still penalty


def test_dof_pos_limits_counts_only_beyond_the_soft_range():
    s = Go2State.blank(1, joint_range=np.tile([-1.0, 1.0], (12, 1)), joint_pos=[[0.95, -0.5] + [0.0] * 10])
    assert rw.dof_pos_limits(s, P)[0] == pytest.approx(0.05)  # soft limit 0.9


def test_air_time_on_a_scripted_contact_sequence():
    # one foot: on the ground for 2 steps, in the air for 5, lands, stays down
    pattern = [1, 1, 0, 0, 0, 0, 0, 1, 1]
    air = np.zeros((1, 4))
    last = np.zeros((1, 4), bool)
    firsts, touchdowns = [], []
    for c in pattern:
        contact = np.array([[bool(c), True, True, True]])
        air, first, touchdown = rw.update_air_time(air, contact, last, dt=0.02)
        last = contact
        firsts.append(bool(first[0, 0]))
        touchdowns.append(float(touchdown[0, 0]))
    assert firsts == [False] * 7 + [True, False]
    assert touchdowns[7] == pytest.approx(5 * 0.02)  # the swing lasted 5 steps
    s = Go2State.blank(2, first_contact=[[True, False, False, False]] * 2, touchdown_air_time=[[0.1, 0, 0, 0]] * 2,
                       command=[[0.5, 0, 0], [0.0, 0, 0]])
    np.testing.assert_allclose(ref.feet_air_time(s, P), [0.1 - 0.5, 0.0])  # gated off under a zero command
    s.touchdown_air_time = np.array([[0.7, 0, 0, 0]] * 2)
    assert ref.feet_air_time(s, P)[0] == pytest.approx(0.2)


def test_foot_clearance_slip_height_and_collisions():
    s = Go2State.blank(1, foot_height=[[0.1, 0.0, 0.0, 0.05]],
                       foot_vel=[[[1.0, 0, 0], [0.0, 0, 0], [4.0, 0, 0], [0.0, 0, 0.0]]],
                       foot_contact=[[False, True, True, False]], leg_contact=[[1, 0, 0, 0, 1, 1, 0, 0]])
    # at target and moving: 0; planted (v = 0): 0; dragged at h 0 with 4 m/s: 0.1 * 2; swing at rest: 0
    assert ref.foot_clearance(s, P)[0] == pytest.approx(0.2)
    assert rw.foot_slip(s, P)[0] == pytest.approx(16.0)  # only the sliding foot in contact
    assert rw.collision(s, P)[0] == 3
    s = Go2State.blank(1, first_contact=[[True, True, False, False]], touchdown_peak_height=[[0.1, 0.05, 0.3, 0]],
                       command=[[1.0, 0, 0]])
    assert rw.feet_height(s, P)[0] == pytest.approx(0.25)  # (0.1/0.1 - 1)^2 + (0.05/0.1 - 1)^2


def test_combine_rewards_scales_by_dt_clips_and_adds_termination_after():
    s = Go2State.blank(2, command=[[0, 0, 0]] * 2, base_lin_vel=[[0, 0, 0], [0, 0, 3.0]], fell=[False, True])
    weights = {"tracking_lin_vel": 1.0, "lin_vel_z": -2.0, "termination": -10.0}
    reward, terms = rw.combine_rewards(s, weights, P, dt=0.02, only_positive=True)
    np.testing.assert_allclose(terms["tracking_lin_vel"], [0.02, 0.02])
    np.testing.assert_allclose(terms["lin_vel_z"], [0.0, -0.02 * 2 * 9])
    np.testing.assert_allclose(reward, [0.02, 0.0 - 0.2])  # robot 1: max(0.02 - 0.36, 0) - 0.2
    reward, _ = rw.combine_rewards(s, weights, P, dt=0.02, only_positive=False)
    np.testing.assert_allclose(reward, [0.02, 0.02 - 0.36 - 0.2])


def test_every_term_returns_a_finite_batch():
    env = Go2VecEnv(3, QUIET, seed=0)
    env.reset(seed=0)
    env.step(np.random.default_rng(0).uniform(-1, 1, (3, 12)))
    for name, term in {**rw.REWARD_TERMS, **ref.REWARD_FNS}.items():
        value = term(env.last_state, P)
        assert value.shape == (3,) and np.isfinite(value).all(), name


def test_the_library_ships_every_term_but_the_five_students_write():
    assert set(rw.REWARD_TERMS).isdisjoint(rw.STUDENT_TERMS)
    assert set(rw.REWARD_TERMS) | set(ref.REWARD_FNS) == set(rw.TERM_NAMES)
    assert set(ref.REWARD_FNS) == set(rw.STUDENT_TERMS)
    assert not hasattr(rw, "tracking_lin_vel") and not hasattr(go2_module, "default_observation")
    env = Go2VecEnv(2, QUIET, seed=0)  # the switch is on (pytestmark): the answer key fills what is not given
    assert env.observation_fn is ref.observation and env.reward_fns["feet_air_time"] is ref.feet_air_time
    env = Go2VecEnv(2, QUIET, seed=0, observation_fn="reference", reward_fns=dict.fromkeys(ref.REWARD_FNS, "reference"))
    assert env.observation_fn is ref.observation and env.reward_fns["feet_air_time"] is ref.feet_air_time
    mine = lambda s, p: np.zeros(len(s.base_pos))
    assert Go2VecEnv(2, QUIET, seed=0, reward_fns={"feet_air_time": mine}).reward_fns["feet_air_time"] is mine


@pytest.mark.parametrize("edition", ["instructor", "student"])
def test_without_the_switch_the_env_asks_for_the_observation_and_the_terms(monkeypatch, edition):
    """With the switch off the env names the function to pass, and runs with yours: in the student release
    (no answer key) and in the instructor's install alike, with the same messages."""
    monkeypatch.delenv("RLKIT_REFERENCE_ANSWERS")
    if edition == "student":
        monkeypatch.setattr(rw, "REFERENCE_MODULE", "rlkit.answer_key.not_shipped")
        monkeypatch.setattr(go2_module, "OBSERVATION_REFERENCE", "rlkit.answer_key.not_shipped")
    with pytest.raises(TypeError, match=r"notebook 09 \(exercise 2\); pass observation_fn=observation"):
        Go2VecEnv(2, QUIET, seed=0)
    with pytest.raises(TypeError, match=r"'tracking_lin_vel', 'tracking_ang_vel', 'feet_air_time', 'action_rate' "
                                        r"are ones you write in notebook 09"):
        Go2VecEnv(2, QUIET, seed=0, observation_fn=ref.observation)
    weights = {**rw.DEFAULT_REWARD_WEIGHTS, "foot_clearance": -1.0}
    with pytest.raises(TypeError, match=r"term 'foot_clearance' is one you write in notebook 09 \(exercises 3 "
                                        r"and 4\): pass reward_fns=\{'foot_clearance': foot_clearance, ...\}"):
        Go2VecEnv(2, replace(QUIET, reward=weights), observation_fn=ref.observation, reward_fns={
            k: fn for k, fn in ref.REWARD_FNS.items() if k != "foot_clearance"})
    env = Go2VecEnv(2, replace(QUIET, reward=weights), seed=0, observation_fn=ref.observation,
                    reward_fns=ref.REWARD_FNS)
    env.reset(seed=0)
    assert set(env.step(np.zeros((2, 12)))[4]["reward_terms"]) == set(weights)
    library_only = {k: w for k, w in weights.items() if k in rw.REWARD_TERMS}
    assert Go2VecEnv(2, replace(QUIET, reward=library_only), observation_fn=ref.observation).weights == library_only
    # evaluation computes no reward: it needs only the observation the policy was trained on
    zero = lambda obs: np.zeros((len(obs), 12))
    with pytest.raises(TypeError, match="observation_fn=observation"):
        evaluate_go2(zero, seconds=0.1)
    assert evaluate_go2(zero, seconds=0.1, warmup_seconds=0.0, observation_fn=ref.observation).fall_rate == 0.0


def test_quat_rotate_inverse_matches_mujoco():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v = rng.normal(size=(5, 3))
    expected = np.zeros((5, 3))
    for i in range(5):
        qinv = np.zeros(4)
        mujoco.mju_negQuat(qinv, q[i])
        mujoco.mju_rotVecQuat(expected[i], v[i], qinv)
    np.testing.assert_allclose(quat_rotate_inverse(q, v), expected, atol=1e-12)
    np.testing.assert_allclose(projected_gravity(q), quat_rotate_inverse(q, np.tile([0.0, 0, -1], (5, 1))), atol=1e-12)


# -- evaluation and benchmark -------------------------------------------------------------------------------


def test_evaluate_go2_is_deterministic_and_measures_a_standing_policy():
    zero = lambda obs: np.zeros((len(obs), 12))
    a = evaluate_go2(zero, seconds=1.0, warmup_seconds=0.5)
    b = evaluate_go2(zero, seconds=1.0, warmup_seconds=0.5)
    np.testing.assert_array_equal(a.measured, b.measured)
    assert a.contacts.shape == (50, 12, 4) and a.fall_rate == 0.0
    # standing still, the error on each commanded axis is the commanded speed: mean |c| = 0.75
    for axis in ("vx", "vy", "yaw"):
        assert a.axis_error(axis) == pytest.approx(0.75, abs=0.05)
    assert a.duty_factor().min() > 0.9 and np.all(a.power >= 0)
    assert set(a.summary()) == {"fall_rate", "error_vx", "error_vy", "error_yaw", "foot_clearance", "power"}
    assert len(EVAL_COMMANDS) == 12


def test_go2_throughput_reports_rates():
    lines: list[str] = []
    out = go2_throughput(num_envs=4, steps=40, rounds=1, variants={"1 thread": {"nthread": 1}}, log=lines.append)
    assert out["1 thread"]["steps_per_s"] > 0 and 0 < out["1 thread"]["physics_fraction"] <= 1
    assert any("env steps/s" in line for line in lines)
