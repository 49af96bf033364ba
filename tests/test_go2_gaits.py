"""The Go2's leg kinematics against MuJoCo, the generated gaits against their definition, and the env's AMP hooks."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from rlkit.envs.go2 import DEFAULT_POSES, FOOT_RADIUS, LEGS, Go2VecEnv, go2_config, load_model
from rlkit.envs.go2_gaits import (
    GAITS,
    GaitParams,
    MotionClip,
    contact_synchrony,
    gait_match,
    leg_fk,
    leg_ik,
    load_clip,
    make_clip,
)

POSE = np.asarray(DEFAULT_POSES["legged_gym"])


def mujoco_feet(joint_pos: np.ndarray, base_pos=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Feet sites from MuJoCo's own forward kinematics, (4, 3) world, for a level trunk at ``base_pos``."""
    model = load_model()
    data = mujoco.MjData(model)
    data.qpos[:3] = base_pos
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    data.qpos[7:] = joint_pos
    mujoco.mj_kinematics(model, data)
    return np.array([data.site_xpos[model.site(f"{leg}_foot").id] for leg in LEGS])


def test_forward_kinematics_matches_mujoco():
    rng = np.random.default_rng(0)
    for q in POSE + rng.uniform(-0.4, 0.4, (20, 12)):
        np.testing.assert_allclose(leg_fk(q), mujoco_feet(q), atol=1e-12)


def test_inverse_kinematics_inverts_forward_kinematics():
    rng = np.random.default_rng(1)
    q = POSE + rng.uniform(-0.4, 0.4, (200, 12))  # knees stay bent backwards (calf < 0)
    np.testing.assert_allclose(leg_ik(leg_fk(q)), q, atol=1e-10)
    # and a target the IK produces is reached: feet placed by hand, checked by MuJoCo
    feet = leg_fk(POSE) + np.array([0.05, -0.02, 0.04])
    np.testing.assert_allclose(mujoco_feet(leg_ik(feet)), feet, atol=1e-10)


def test_unreachable_foot_is_a_clear_error():
    feet = leg_fk(POSE)
    feet[0, 2] -= 0.5  # half a metre below the front right hip's reach
    with pytest.raises(ValueError, match="beyond the leg's reach"):
        leg_ik(feet)


@pytest.mark.parametrize("gait", sorted(GAITS))
def test_clip_follows_its_definition(gait):
    p = GaitParams(gait=gait, speed=0.5, period=0.5, duty=0.5, step_height=0.08, cycles=2, dt=0.02)
    clip = make_clip(p)
    assert len(clip) == 50  # 2 cycles of 25 frames
    # the clip's joint angles put the feet where it says, by MuJoCo's kinematics
    for t in (0, 7, 31):
        np.testing.assert_allclose(mujoco_feet(clip.joint_pos[t], clip.base_pos[t]), clip.foot_pos[t], atol=1e-10)
    # a foot on the ground does not move in the world; one in the air is above it, as high as step_height
    both = clip.foot_contact[:-1] & clip.foot_contact[1:]
    moved = np.linalg.norm(clip.foot_pos[1:] - clip.foot_pos[:-1], axis=2)
    assert moved[both].max() < 1e-12
    height = clip.foot_pos[:, :, 2] - FOOT_RADIUS
    np.testing.assert_allclose(height[clip.foot_contact], 0.0, atol=1e-12)
    assert height[~clip.foot_contact].min() > 0 and height.max() == pytest.approx(0.08, abs=2e-3)
    # the trunk moves forward at the speed, and each leg is down duty of the time, at its own phase
    np.testing.assert_allclose(np.diff(clip.base_pos[:, 0]) / clip.dt, 0.5)
    np.testing.assert_allclose(clip.foot_contact.mean(0), 0.5, atol=1 / 25 + 1e-9)  # 12 or 13 of 25 frames
    offsets = np.asarray(GAITS[gait])
    for leg in range(4):
        touchdown = np.flatnonzero(clip.foot_contact[:, leg] & ~np.roll(clip.foot_contact[:, leg], 1))
        phase = (touchdown[0] * clip.dt / p.period + offsets[leg]) % 1.0
        assert min(phase, 1 - phase) < clip.dt / p.period + 1e-9  # a foot lands at phase 0
    # joint velocities: central differences around the periodic cycle
    q = clip.joint_pos
    np.testing.assert_allclose(clip.joint_vel[5], (q[6] - q[4]) / (2 * clip.dt))
    np.testing.assert_allclose(clip.joint_vel[0], (q[1] - q[-1]) / (2 * clip.dt))


def test_contact_synchrony_of_each_gait_and_a_hand_made_pattern():
    expected = {"trot": (1, -1, -1), "pace": (-1, 1, -1), "bound": (-1, -1, 1)}
    for gait, (diag, side, fr) in expected.items():
        sync = contact_synchrony(make_clip(gait=gait).foot_contact)
        assert (sync["diagonal"], sync["same_side"], sync["front_rear"]) == (diag, side, fr)
    # hand-computed: FR and RL always down, FL and RR down half of the time, together
    c = np.array([[1, 1, 1, 1], [1, 0, 0, 1]], bool)
    sync = contact_synchrony(c)
    assert sync["diagonal"] == pytest.approx(1.0)  # FR=RL always, FL=RR always
    assert sync["same_side"] == pytest.approx(0.0)  # FR-RR same half the time, FL-RL too
    assert sync["front_rear"] == pytest.approx(0.0)
    trot = make_clip(gait="trot").foot_contact
    assert gait_match(trot, trot) == 1.0
    assert gait_match(np.ones_like(trot), trot) == pytest.approx(1 / 3)  # standing still
    assert gait_match(make_clip(gait="pace").foot_contact, trot) == pytest.approx(1 / 3)
    with pytest.raises(ValueError, match="FR, FL, RR, RL"):
        contact_synchrony(np.ones((10, 3), bool))


def test_clip_save_load_and_bad_clips(tmp_path):
    clip = make_clip(gait="pace", cycles=1)
    back = load_clip(clip.save(tmp_path / "pace.npz"))
    for key in ("joint_pos", "joint_vel", "foot_pos", "foot_contact", "base_lin_vel"):
        np.testing.assert_array_equal(getattr(back, key), getattr(clip, key))
    assert back.meta["params"]["gait"] == "pace" and back.dt == clip.dt
    with pytest.raises(ValueError, match="at least two"):
        MotionClip(name="one", dt=0.02, base_pos=clip.base_pos[:1], base_quat=clip.base_quat[:1],
                   base_lin_vel=clip.base_lin_vel[:1], base_ang_vel=clip.base_ang_vel[:1],
                   joint_pos=clip.joint_pos[:1], joint_vel=clip.joint_vel[:1], foot_pos=clip.foot_pos[:1],
                   foot_contact=clip.foot_contact[:1])
    with pytest.raises(ValueError, match="joint_pos has shape"):
        MotionClip(name="bad", dt=0.02, base_pos=clip.base_pos, base_quat=clip.base_quat,
                   base_lin_vel=clip.base_lin_vel, base_ang_vel=clip.base_ang_vel, joint_pos=clip.joint_pos[:, :11],
                   joint_vel=clip.joint_vel, foot_pos=clip.foot_pos, foot_contact=clip.foot_contact)
    with pytest.raises(FileNotFoundError, match="make_clip"):
        load_clip(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="whole number"):
        make_clip(period=0.51)
    with pytest.raises(ValueError, match="unknown gait"):
        make_clip(gait="gallop")


def _features(s):
    return np.concatenate([s.joint_pos, s.base_lin_vel, s.base_pos[:, 2:]], axis=1)


def test_env_gives_each_steps_amp_features_and_starts_at_the_clip():
    clip = make_clip(gait="trot")
    cfg = go2_config("legged_gym", "forward", reward={})
    env = Go2VecEnv(16, cfg, observation_fn=_features, amp_observation_fn=_features, reference_motion=clip,
                    reference_init_prob=1.0, seed=3)
    env.reset(seed=3)
    s = env.last_state
    # every robot starts at one of the clip's frames: its joints, trunk height and body-frame velocity
    frame = np.abs(s.joint_pos[:, None, :] - clip.joint_pos[None]).max(2).argmin(1)
    np.testing.assert_allclose(s.joint_pos, clip.joint_pos[frame], atol=1e-12)
    np.testing.assert_allclose(s.base_pos[:, 2], clip.base_pos[frame, 2])
    np.testing.assert_allclose(s.base_lin_vel, clip.base_lin_vel[frame], atol=1e-12)
    before = _features(s)
    ended_before = np.zeros(16, bool)
    rng = np.random.default_rng(0)
    for _ in range(120):
        _, _, term, trunc, infos = env.step(rng.uniform(-1, 1, (16, 12)))
        np.testing.assert_allclose(infos["amp_prev_obs"], before, atol=1e-6)
        # s' is the state the step reached, before any reset: the true last state of an episode that ended
        np.testing.assert_allclose(infos["amp_obs"], _features(env.last_state), atol=1e-6)
        before = infos["amp_obs"].copy()
        done = term | trunc
        if done.any():  # the next step starts from the reset state of those robots
            ended_before |= done
            before[done] = _features(env._state(np.flatnonzero(done)))
    assert ended_before.any()  # random actions topple some robots: the reset rows were exercised
    with pytest.raises(ValueError, match="env's dt"):
        Go2VecEnv(2, cfg, observation_fn=_features, reference_motion=make_clip(dt=0.01, period=0.5))
    with pytest.raises(ValueError, match="needs a reference_motion"):
        Go2VecEnv(2, cfg, observation_fn=_features, reference_init_prob=0.5)
    bad = Go2VecEnv(2, cfg, observation_fn=_features, amp_observation_fn=lambda s: np.full((2, 3), np.nan))
    with pytest.raises(ValueError, match="NaN"):
        bad.reset(seed=0)
