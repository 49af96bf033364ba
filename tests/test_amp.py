"""AMP on the Go2: the discriminator as PPO's reward model on (phi(s), phi(s')), the reward it gives, the gait
measures, checkpoints with the discriminator and its replay, and clear errors."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from rlkit.answer_key.go2 import amp_observation
from rlkit.answer_key.imitation_math import combined_reward, lsgan_reward
from rlkit.envs.go2 import Go2State, quat_rotate_inverse
from rlkit.envs.go2_eval import Go2EvalResult
from rlkit.envs.go2_gaits import make_clip
from rlkit.imitation.amp import AMPConfig, amp_score, gait_metrics, reference_transitions, train_amp
from rlkit.logger import Logger


def _tiny(**fields) -> AMPConfig:
    small = {"num_envs": 8, "num_steps": 8, "total_steps": 256, "eval_every": 128, "eval_seconds": 0.3,
             "disc_steps": 2, "disc_batch_size": 32, "replay_capacity": 500, "update_epochs": 1,
             "num_minibatches": 2, "checkpoint_every": 64, "seed": 2}
    return replace(AMPConfig(), **{**small, **fields})


def test_reference_transitions_pair_each_frame_with_the_next_and_wrap_the_periodic_clip():
    clip = make_clip(gait="trot", cycles=1)
    x = reference_transitions(clip, amp_observation)
    phi = amp_observation(clip.states())
    assert x.shape == (len(clip), 86)
    np.testing.assert_array_equal(x[3], np.concatenate([phi[3], phi[4]]))
    np.testing.assert_array_equal(x[-1], np.concatenate([phi[-1], phi[0]]))  # the cycle closes
    # the features of the clip: feet in the base frame are the IK's targets, the trunk at its height and speed
    np.testing.assert_allclose(phi[:, 12:24].reshape(-1, 4, 3), clip.base_frame_feet(), atol=1e-6)
    np.testing.assert_allclose(phi[:, 42], clip.meta["base_height"], atol=1e-6)
    np.testing.assert_allclose(phi[:, 24], 0.5, atol=1e-6)
    with pytest.raises(ValueError, match="one row of features per frame"):
        reference_transitions(clip, lambda s: np.zeros((3, 43)))


def test_amp_observation_reads_the_feet_in_the_trunks_frame():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    state = Go2State.blank(5, base_quat=q, base_pos=rng.normal(size=(5, 3)), foot_pos=rng.normal(size=(5, 4, 3)))
    phi = amp_observation(state)
    for i in range(5):
        w, x, y, z = q[i]
        rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        want = (state.foot_pos[i] - state.base_pos[i]) @ rot  # R^T (p - p_base), row by row
        np.testing.assert_allclose(phi[i, 12:24].reshape(4, 3), want, atol=1e-5)
    np.testing.assert_allclose(quat_rotate_inverse(q, state.foot_pos[:, 0] - state.base_pos),
                               phi[:, 12:15], atol=1e-5)


def _result(contacts: np.ndarray, measured_vx: float, fell: bool = False) -> Go2EvalResult:
    t, n = contacts.shape[:2]
    return Go2EvalResult(
        commands=np.tile([0.5, 0.0, 0.0], (n, 1)), measured=np.tile([measured_vx, 0.0, 0.0], (n, 1)),
        tracking_error=np.zeros((n, 3)), fell=np.full(n, fell), fall_time=np.full(n, np.nan),
        foot_clearance=np.full(n, 0.05), power=np.zeros(n), contacts=contacts, times=np.arange(t) * 0.02,
        base_velocity=np.zeros((t, n, 3)), alive=np.ones((t, n), bool), warmup_steps=0)


def test_gait_metrics_and_amp_score_judge_the_contact_pattern_and_the_speed():
    trot, pace = make_clip(gait="trot"), make_clip(gait="pace")
    trotting = np.repeat(trot.foot_contact[:, None, :], 3, axis=1)
    m = gait_metrics(_result(trotting, 0.5), trot)
    assert (m["sync_diagonal"], m["sync_same_side"], m["sync_front_rear"], m["gait_match"]) == (1, -1, -1, 1)
    assert amp_score(_result(trotting, 0.5), trot) == pytest.approx(100.0)
    assert amp_score(_result(trotting, 0.45), trot) == pytest.approx(90.0)  # 0.05 m/s off: tracking 90 %
    assert amp_score(_result(trotting, 0.5), pace) == pytest.approx(100 / 3)  # trotting where a pace is asked
    standing = np.ones_like(trotting)
    assert amp_score(_result(standing, 0.5), trot) == pytest.approx(100 / 3)
    assert amp_score(_result(trotting, 0.5, fell=True), trot) == pytest.approx(0.0)  # fallen: standing still


def test_notebook_09s_forward_score_is_the_shared_tracking_score_on_its_own_command():
    from dataclasses import replace

    from rlkit.course.public.nb09_go2_lab import forward_score

    walking = _result(np.ones((4, 3, 4), bool), 0.4)  # 0.1 m/s slow: 80 %
    assert forward_score(walking) == walking.tracking_score() == pytest.approx(80.0)
    sideways = replace(walking, commands=np.tile([0.0, 0.4, 0.0], (3, 1)))  # asked 0.4 m/s left, went forward
    assert sideways.tracking_score() == pytest.approx(100 * (1 - np.hypot(0.4, 0.4) / 0.4))
    with pytest.raises(ValueError, match="forward command"):
        forward_score(sideways)


def test_amp_trains_the_discriminator_on_each_rollout_and_pays_task_plus_style(reference_answers):
    logger = Logger(None)
    rows: list[dict] = []
    logger.subscribe(lambda step, **scalars: rows.append(scalars))
    run = train_amp(_tiny(), logger=logger, progress=False)
    trainer = run.extras["discriminator"]
    updates = [r for r in rows if "style_reward" in r]
    assert len(updates) == 256 // 64  # one discriminator round per PPO update
    assert trainer.updates == 2 * len(updates)
    assert len(trainer.replay) == 256  # every policy transition kept as a past negative
    for r in updates:  # the reward PPO trained on: the paper's 0.5 task + 0.5 style, per step
        assert r["amp_reward"] == pytest.approx(0.5 * r["task_reward"] + 0.5 * r["style_reward"], rel=1e-5)
        assert 0.0 <= r["style_reward"] <= 1.0
    # the style reward is the clipped LSGAN reward of the trained discriminator's scores on policy rows
    policy = trainer.replay.data[:64]
    want = lsgan_reward(trainer.outputs(policy)).numpy()
    np.testing.assert_allclose(trainer.reward(policy), want, rtol=1e-6)
    for key in ("amp_score", "gait_match", "sync_diagonal", "foot_clearance", "speed_error"):
        assert len(run.history[key]) == len(run.history["env_steps"])  # every evaluation measures the gait
    torch.testing.assert_close(combined_reward(torch.ones(3), torch.zeros(3)), torch.full((3,), 0.5))


class _InterruptError(Exception):
    pass


def test_an_interrupted_amp_run_resumes_with_its_discriminator_and_replay(reference_answers, tmp_path):
    full = train_amp(_tiny(), checkpoint_dir=tmp_path / "a", progress=False)
    logger = Logger(None)

    def crash(step, **scalars):
        if step >= 160 and "policy_loss" in scalars:
            raise _InterruptError

    logger.subscribe(crash)
    with pytest.raises(_InterruptError):
        train_amp(_tiny(), logger=logger, checkpoint_dir=tmp_path / "b", progress=False)
    resumed = train_amp(_tiny(), checkpoint_dir=tmp_path / "b", progress=False)
    a, b = full.extras["discriminator"], resumed.extras["discriminator"]
    for p, q in zip(a.discriminator.parameters(), b.discriminator.parameters()):
        torch.testing.assert_close(p, q, rtol=0, atol=0)
    np.testing.assert_array_equal(a.normalizer.mean, b.normalizer.mean)
    np.testing.assert_array_equal(a.replay.data[: len(a.replay)], b.replay.data[: len(b.replay)])
    for p, q in zip(full.actor.parameters(), resumed.actor.parameters()):
        torch.testing.assert_close(p, q, rtol=0, atol=0)
    assert full.history["amp_score"] == resumed.history["amp_score"]


def test_bad_amp_input_gets_a_clear_error(reference_answers, tmp_path):
    with pytest.raises(ValueError, match="env's dt"):
        train_amp(_tiny(), clip=make_clip(dt=0.01, period=0.5), progress=False)
    with pytest.raises(ValueError, match="NaN"):
        train_amp(_tiny(), amp_observation=lambda s: np.full((len(s.base_pos), 43), np.nan), progress=False)
    with pytest.raises(FileNotFoundError, match="make_clip"):
        train_amp(_tiny(clip=str(tmp_path / "missing.npz")), progress=False)
    with pytest.raises(TypeError, match="AMPConfig"):
        train_amp(AMPConfig.__mro__[1](), progress=False)
