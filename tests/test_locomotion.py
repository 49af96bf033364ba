"""Go2 training plumbing: KL-adaptive learning rate, eval_fn history, your own reward terms, saved policies,
the tracking measures, and the velocity arrows of the video."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rlkit.envs import go2_rewards as rw
from rlkit.envs.go2 import Go2VecEnv, go2_config
from rlkit.envs.go2_eval import Go2EvalResult
from rlkit.locomotion import (
    GO2_PPO,
    JOYSTICK_EVAL_COMMANDS,
    LESSONS,
    go2_metrics,
    go2_video_frames,
    load_go2_policy,
    save_go2_policy,
    train_go2,
    train_lesson,
)
from rlkit.onpolicy.ppo import adaptive_learning_rate

# These tests exercise the shared env and trainer code in the instructor's install: what they leave out comes
# from the answer key, asked for with the switch (conftest.py's reference_answers; see rlkit.resolve).
pytestmark = pytest.mark.usefixtures("reference_answers")

TINY = replace(GO2_PPO, num_envs=8, num_steps=24, total_steps=8 * 24 * 2, eval_every=8 * 24)


def test_adaptive_learning_rate_follows_rsl_rl_rule():
    assert adaptive_learning_rate(1e-3, 0.05, 0.01) == pytest.approx(1e-3 / 1.5)  # KL > 2 x desired
    assert adaptive_learning_rate(1e-3, 0.001, 0.01) == pytest.approx(1.5e-3)  # KL < desired / 2
    assert adaptive_learning_rate(1e-3, 0.012, 0.01) == 1e-3  # in the band: unchanged
    assert adaptive_learning_rate(1.2e-5, 1.0, 0.01) == 1e-5  # clamped below
    assert adaptive_learning_rate(9e-3, 0.0, 0.01) == 1e-2  # and above
    assert adaptive_learning_rate(1e-3, float("nan"), 0.01) == 1e-3  # no step taken: unchanged


def test_train_go2_records_the_tracking_measures_at_every_evaluation():
    result, cfg = train_go2("forward", "legged_gym", config=TINY, progress=False, eval_seconds=2.0)
    h = result.history
    assert h["env_steps"] == [0.0, 192.0, 384.0]
    for key in ("lin_vel_error", "speed_error", "fall_rate", "foot_clearance", "power"):
        assert len(h[key]) == 3 and all(np.isfinite(h[key]))
    assert cfg.command_ranges == ((0.5, 0.5), (0.0, 0.0), (0.0, 0.0))
    assert result.config.desired_kl == 0.01 and result.history["lin_vel_error"][0] > 0.3  # untrained: ~0.5


def test_your_own_reward_term_replaces_the_library_one():
    calls = []

    def tracking_lin_vel(s, p):  # a student's version: counts its calls, pays 1 for everything
        calls.append(len(s.base_pos))
        return np.ones(len(s.base_pos))

    weights = {"tracking_lin_vel": 1.0}
    cfg = go2_config("legged_gym", "forward", weights)
    env = Go2VecEnv(4, cfg, seed=0, reward_fns={"tracking_lin_vel": tracking_lin_vel})
    env.reset(seed=0)
    _, reward, *_ = env.step(np.zeros((4, 12)))
    assert calls == [4] and np.allclose(reward, env.dt * 1.0)
    with pytest.raises(ValueError, match="unknown reward terms"):
        go2_config("legged_gym", "forward", {"my_term": 1.0})
    cfg = go2_config("legged_gym", "forward", {"my_term": 2.0}, known_terms={**rw.REWARD_TERMS, "my_term": None})
    env = Go2VecEnv(2, cfg, seed=0, reward_fns={"my_term": lambda s, p: np.full(len(s.base_pos), 3.0)})
    env.reset(seed=0)
    _, reward, *_ = env.step(np.zeros((2, 12)))
    assert np.allclose(reward, env.dt * 2.0 * 3.0)


def test_saved_policy_loads_without_the_trainer_and_acts_the_same(tmp_path):
    result, cfg = train_go2("joystick", "legged_gym", config=replace(TINY, eval_every=None), progress=False)
    path = save_go2_policy(tmp_path / "p.npz", result, cfg, {"note": "test"})
    policy, loaded_cfg, meta = load_go2_policy(path)
    assert loaded_cfg == cfg and meta == {"note": "test"}
    obs = np.random.default_rng(0).normal(size=(5, 48)).astype(np.float32)
    import torch

    with torch.no_grad():
        want = result.actor.act(torch.as_tensor(result.obs_normalizer.normalize(obs), dtype=torch.float32),
                                deterministic=True).numpy()
    np.testing.assert_allclose(policy(obs), want, rtol=1e-6, atol=1e-6)
    with pytest.raises(FileNotFoundError, match="rlkit go2 train"):
        load_go2_policy(tmp_path / "missing.npz")


def test_a_second_stage_resumes_from_the_first_stages_final_checkpoint(tmp_path, monkeypatch):
    from rlkit.checkpoint import latest_checkpoint
    from rlkit.data import manifest
    from rlkit.locomotion import train_go2_reference

    monkeypatch.setenv("RLKIT_DATA", str(tmp_path / "data"))
    batch = GO2_PPO.num_envs * GO2_PPO.num_steps
    quiet = dict(seeds=[0], eval_every=batch, log=lambda _: None)
    train_go2_reference("joystick", name="stage1", steps=batch, checkpoint_dir=tmp_path / "s1", **quiet)
    stage1 = latest_checkpoint(tmp_path / "s1" / "seed0")
    train_go2_reference("joystick", name="stage2", steps=3 * batch, checkpoint_dir=tmp_path / "s2",
                        reward_changes={"foot_clearance": -1.0}, init_checkpoint=stage1, init_note="one update",
                        **quiet)
    _, _, meta = load_go2_policy(tmp_path / "data" / "go2" / "stage2_policy.npz")
    assert meta["env_steps"] == 3 * batch  # went on past the finished stage 1 instead of stopping at its step
    entry = manifest()["go2/stage2_policy.npz"]
    assert "--init-checkpoint" in entry["provenance"]["command"] and "one update" in entry["provenance"]["notes"]


def test_saved_policy_evaluation_over_several_noise_seeds(tmp_path):
    from rlkit.locomotion import evaluate_saved_policy

    result, cfg = train_go2("joystick", "legged_gym", config=replace(TINY, eval_every=None), progress=False)
    path = save_go2_policy(tmp_path / "p.npz", result, cfg, {"commands": "joystick"})
    lines: list[str] = []
    one = evaluate_saved_policy(path, seconds=3.0, seeds=[3], log=lines.append)
    two = evaluate_saved_policy(path, seconds=3.0, seeds=[3, 4], log=lines.append)
    assert one["trials"] == 12 and two["trials"] == 24
    other = evaluate_saved_policy(path, seconds=3.0, seeds=[4], log=lines.append)
    for m in ("lin_vel_error", "fall_rate"):  # the mean over seeds of the per-seed metrics
        assert two[m] == pytest.approx((one[m] + other[m]) / 2)
    assert two["falls"] == one["falls"] + other["falls"]
    assert one["lin_vel_error"] != other["lin_vel_error"]  # another seed is another draw of start states
    assert any(line.startswith("mean of 2 seeds") for line in lines)


def _result(commands, velocity, alive, warmup=0):
    t, n = alive.shape
    return Go2EvalResult(
        commands=commands, measured=velocity.mean(0), tracking_error=np.abs(commands[None] - velocity).mean(0),
        fell=~alive[-1], fall_time=np.full(n, np.nan), foot_clearance=np.array([0.05, np.nan]),
        power=np.array([10.0, 30.0]), contacts=np.zeros((t, n, 4), bool), times=np.arange(t) * 0.02,
        base_velocity=velocity, alive=alive, warmup_steps=warmup)


def test_go2_metrics_on_a_hand_made_evaluation():
    commands = np.array([[0.5, 0.0, 0.0], [0.0, 0.3, 0.0]])
    velocity = np.zeros((4, 2, 3))
    velocity[:, 0, 0] = [9.0, 0.5, 0.3, 0.7]  # robot 0: step 0 is warm-up; then errors 0, 0.2, 0.2
    velocity[:, 1, :2] = [[0.0, 0.0], [0.3, 0.3], [0.0, 0.3], [0.0, 0.3]]  # robot 1: errors 0.3, 0, (fell)
    alive = np.ones((4, 2), bool)
    alive[3, 1] = False
    m = go2_metrics(_result(commands, velocity, alive, warmup=1))
    assert m["lin_vel_error"] == pytest.approx(((0 + 0.2 + 0.2) / 3 + (0.3 + 0.0) / 2) / 2)
    assert m["fall_rate"] == 0.5 and m["foot_clearance"] == pytest.approx(0.05) and m["power"] == 20.0


def test_video_draws_the_command_and_velocity_arrows():
    cfg = go2_config("legged_gym", "forward")
    frames = go2_video_frames(lambda obs: np.zeros((len(obs), 12)), cfg, [[1.0, 0.0, 0.0]], seconds_each=0.1, every=1)
    assert len(frames) == 5 and frames[0].shape == (360, 480, 3)
    green = (frames[-1][..., 1] > 150) & (frames[-1][..., 0] < 80) & (frames[-1][..., 2] < 80)
    assert green.sum() > 200  # the green command arrow
    env = Go2VecEnv(1, cfg, seed=0)
    env.reset(seed=0)
    plain = env.render(0, width=480, height=360, arrows=False)
    assert ((plain[..., 1] > 150) & (plain[..., 0] < 80) & (plain[..., 2] < 80)).sum() < 20
    env.close()


def test_lessons_train_their_own_task_and_name_unknown_ones():
    assert {"baseline", "no_air_time", "wide_sigma", "small_commands", "alive_bonus"} <= set(LESSONS)
    assert "feet_air_time" not in LESSONS["no_air_time"].reward and LESSONS["alive_bonus"].reward["alive"] > 0
    result, cfg = train_lesson("wide_sigma", steps=256 * 24, progress=False)
    assert cfg.reward_params.tracking_sigma == 1.0 and cfg.command_ranges == ((-1.0, 1.0), (0.0, 0.0), (0.0, 0.0))
    assert np.isfinite(result.history["speed_error"]).all()
    with pytest.raises(KeyError, match="unknown lesson"):
        train_lesson("no_such_lesson")
    assert JOYSTICK_EVAL_COMMANDS.shape == (12, 3) and np.abs(JOYSTICK_EVAL_COMMANDS[:, 1]).max() == 0.5
