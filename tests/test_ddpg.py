"""The off-policy run loop and the DDPG/TD3 trainer: time limits, bounds, bad input, checkpoints, learning."""

from __future__ import annotations

import contextlib
import copy
import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from rlkit.evaluation import EVAL_SEEDS
from rlkit.logger import Logger
from rlkit.offpolicy import ddpg as ddpg_module
from rlkit.offpolicy.ddpg import DDPGAgent, DDPGConfig, TD3Config, ddpg_functions, train_ddpg, train_td3
from rlkit.offpolicy.diagnostics import q_bias
from rlkit.offpolicy.loop import OffPolicyRun
from rlkit.offpolicy.replay import ReplayBuffer
from rlkit.trainers import TRAINERS, get_trainer, preset

TINY = {"hidden": (16, 16), "batch_size": 32, "learning_starts": 64, "eval_every": 100, "eval_episodes": 1,
        "buffer_size": 5_000}


def _run(num_envs: int = 2, n_step: int = 1) -> OffPolicyRun:
    run = OffPolicyRun("test", "Pendulum-v1", DDPGConfig(num_envs=num_envs, seed=3), progress=False)
    run.setup_replay(ReplayBuffer(1_000, (3,), (1,)), n_step, 0.9)
    return run


def test_time_limit_stores_final_obs_and_does_not_terminate():
    with _run() as run:
        rows = []  # (obs, next_obs) per env per step, recorded independently of the replay
        for _ in range(205):
            before = run.obs.copy()
            run.collect(lambda obs: obs[:, :1] * 0, random=True)
            rows.append(before)
        r = run.replay
        assert len(r) == 410 and not r.terminated[:410].any()  # Pendulum never terminates
        obs = r.obs[:410].reshape(205, 2, 3)
        next_obs = r.next_obs[:410].reshape(205, 2, 3)
        np.testing.assert_array_equal(obs, np.stack(rows))
        # within an episode s' is the next step's s; at the 200-step limit s' is the true last observation,
        # not the first observation of the next episode (which is what the vector env returned)
        np.testing.assert_array_equal(next_obs[:199], obs[1:200])
        assert not np.allclose(next_obs[199], obs[200])
        np.testing.assert_allclose(np.linalg.norm(next_obs[199, :, :2], axis=-1), 1.0, atol=1e-5)  # (cos, sin)
        np.testing.assert_allclose(r.discount[:410], 0.9)


def test_n_step_transitions_through_the_run(reference_answers):
    with _run(num_envs=1, n_step=3) as run:
        for _ in range(10):
            run.collect(lambda obs: obs[:, :1] * 0, random=True)
        r = run.replay
        assert len(r) == 8  # the windows of the last two steps are still open
        np.testing.assert_allclose(r.discount[:8], 0.9**3)
        np.testing.assert_array_equal(r.next_obs[:5], r.obs[3:8])


def test_actions_outside_the_bounds_are_a_clear_error():
    with _run() as run, pytest.raises(ValueError, match=r"leaves the action bounds.*noisy_action"):
        run.collect(lambda obs: torch.full((2, 1), 3.0), random=False)
    with _run() as run, pytest.raises(ValueError, match="NaN or inf actions"):
        run.collect(lambda obs: torch.full((2, 1), float("nan")), random=False)
    with _run() as run, pytest.raises(ValueError, match=r"shape \(2, 2\); expected \(2, 1\)"):
        run.collect(lambda obs: torch.zeros(2, 2), random=False)


def test_discrete_actions_and_bad_configs_are_clear_errors(reference_answers):
    with pytest.raises(ValueError, match=r"flat Box action space.*PPO or VPG"):
        train_ddpg("CartPole-v1", DDPGConfig(total_steps=10, **TINY), progress=False)
    with pytest.raises(ValueError, match="learning_starts=8 is below batch_size=32"):
        train_ddpg("Pendulum-v1", DDPGConfig(total_steps=10, **{**TINY, "learning_starts": 8}), progress=False)
    with pytest.raises(ValueError, match="train_td3 needs twin_critics=True"):
        train_td3("Pendulum-v1", DDPGConfig(**TINY))


def test_missing_functions_name_the_notebook():
    with pytest.raises(TypeError, match=r"train_td3 needs the functions.*td3_target.*04_ddpg"):
        train_td3("Pendulum-v1", TD3Config(**TINY), progress=False)


class _NaNReward(gym.Wrapper):
    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        return obs, float("nan"), terminated, truncated, info


def test_a_nan_reward_names_the_env(reference_answers):
    gym.register("rlkit-test/NaNPendulum-v0", entry_point=lambda **kw: _NaNReward(gym.make("Pendulum-v1", **kw)),
                 max_episode_steps=200)
    try:
        with pytest.raises(ValueError, match=r"non-finite reward from the env \(nan\).*check the env"), \
                pytest.warns(UserWarning, match="reward is a NaN"):
            train_ddpg("rlkit-test/NaNPendulum-v0", DDPGConfig(total_steps=10, **TINY), progress=False)
    finally:
        gym.registry.pop("rlkit-test/NaNPendulum-v0")


def test_a_student_target_with_the_wrong_shape_is_caught(reference_answers):
    def critic_target(reward, terminated, next_q, gamma):
        return (reward + gamma * (1 - terminated) * next_q).unsqueeze(-1)  # (B, 1): a silent broadcast bug

    with pytest.raises(ValueError, match=r"critic_target returned shape \(32, 1\); expected \(32,\).*squeeze"):
        train_ddpg("Pendulum-v1", DDPGConfig(total_steps=100, **TINY), critic_target=critic_target, progress=False)


class _Interrupt(Logger):
    """Records evaluations; raises KeyboardInterrupt once a row for ``at`` env steps is logged."""

    def __init__(self, at: int | None) -> None:
        super().__init__(None)
        self.at, self.evals = at, {}

    def log(self, step: int, **row: float) -> None:
        if "eval_return" in row:
            self.evals[int(step)] = row["eval_return"]
        if self.at is not None and step >= self.at:
            raise KeyboardInterrupt


@pytest.mark.parametrize("save_replay", [True, False])
def test_an_interrupted_run_resumes_from_its_last_checkpoint(reference_answers, tmp_path, save_replay):
    cfg = DDPGConfig(total_steps=500, checkpoint_every=100, save_replay=save_replay, seed=1, **TINY)
    first = _Interrupt(at=350)
    with pytest.raises(KeyboardInterrupt):
        train_ddpg("Pendulum-v1", cfg, checkpoint_dir=tmp_path, logger=first, progress=False)
    ckpt = torch.load(sorted(tmp_path.glob("ckpt_*.pt"))[-1], weights_only=True)
    assert ckpt["step"] == 300 and ("replay" in ckpt["normalizers"]) == save_replay
    assert ckpt["normalizers"]["counters"]["updates"] > 0
    if save_replay:
        assert int(ckpt["normalizers"]["replay"]["size"]) == 300  # every transition up to the checkpoint
    resumed = train_ddpg("Pendulum-v1", cfg, checkpoint_dir=tmp_path, logger=_Interrupt(at=None), progress=False)
    assert resumed.history["env_steps"] == [0, 100, 200, 300, 400, 500]
    assert resumed.history["eval_return"][:4] == [first.evals[s] for s in (0, 100, 200, 300)]


@pytest.mark.parametrize("config", [TD3Config(hidden=(16, 16), batch_size=32), DDPGConfig(hidden=(16,), batch_size=32)])
def test_the_fast_update_is_the_plain_one(reference_answers, monkeypatch, config):
    """In-place ReLUs and the critic frozen while the actor loss is built change no number: the same steps
    from the same start give the same nets as out-of-place ReLUs and a critic that receives gradients."""
    replay = ReplayBuffer(256, (3,), (1,))
    rng = np.random.default_rng(0)
    replay.add(rng.standard_normal((256, 3)), rng.uniform(-2, 2, (256, 1)), rng.standard_normal(256),
               rng.standard_normal((256, 3)), rng.random(256) < 0.1, 0.99)
    batches = [replay.sample(32, rng) for _ in range(4)]
    torch.manual_seed(0)
    fast = DDPGAgent(3, torch.tensor([-2.0]), torch.tensor([2.0]), config, ddpg_functions(config))
    plain = copy.deepcopy(fast)
    for net in (plain.actor, plain.critic, plain.actor_target, plain.critic_target):
        for m in net.modules():
            if isinstance(m, torch.nn.ReLU):
                assert m.inplace
                m.inplace = False
    runs = {}
    for name, agent in (("fast", fast), ("plain", plain)):
        if name == "plain":
            monkeypatch.setattr(ddpg_module, "frozen_parameters", lambda params: contextlib.nullcontext())
        torch.manual_seed(1)  # the same target-smoothing noise
        runs[name] = [agent.update(b) for b in batches]
    assert [s["critic_loss"] for s in runs["fast"]] == [s["critic_loss"] for s in runs["plain"]]
    assert [s.get("actor_loss") for s in runs["fast"]] == [s.get("actor_loss") for s in runs["plain"]]
    assert "actor_loss" in runs["fast"][-1]
    for a, b in ((fast.actor, plain.actor), (fast.critic, plain.critic), (fast.critic_target, plain.critic_target)):
        for pa, pb in zip(a.parameters(), b.parameters(), strict=True):
            assert torch.equal(pa, pb)
    assert all(p.requires_grad for p in fast.critic.parameters())  # unfrozen after the actor loss


def test_td3_and_ddpg_learn_pendulum_over_seeds(reference_answers):
    """A learning signal over seeds, not a benchmark: from about -1200 (random) to better than -400 within 6k
    steps on at least 2 of 3 runs, and every run better than its random start (measured at 6k steps: DDPG
    seeds 1, 2 about -100; TD3 seed 1 about -210; seeds differ in when the swing-up is found)."""
    runs = []
    for algo, seed in (("td3", 0), ("td3", 1), ("ddpg", 2)):
        cfg = preset(algo, "Pendulum-v1", total_steps=6_000, eval_every=6_000, eval_episodes=5, seed=seed)
        history = get_trainer(algo).train("Pendulum-v1", cfg, progress=False).history["eval_return"]
        runs.append((history[0], history[-1]))
    assert all(start < -900 and final > start + 200 for start, final in runs), runs
    assert sum(final > -400 for _, final in runs) >= 2, runs


def test_registry_and_presets():
    assert set(TRAINERS) == {"vpg", "ppo", "ddpg", "td3", "d4pg", "gail"}
    assert isinstance(preset("td3", "Pendulum-v1"), TD3Config)
    assert preset("ddpg", "Pendulum-v1", seed=4).seed == 4
    with pytest.raises(KeyError, match=r"no preset for td3/Nope-v0; known: .*ddpg/Pendulum-v1"):
        preset("td3", "Nope-v0")
    with pytest.raises(KeyError, match="no trainer 'sac'"):
        get_trainer("sac")


def test_q_bias_compares_q_with_the_discounted_return_that_followed():
    actor = torch.nn.Linear(3, 1)
    constant_q = lambda s, a: torch.full((s.shape[0],), -7.0)
    bias = q_bias(actor, constant_q, "Pendulum-v1", gamma=0.9, n_episodes=2, margin=150)
    assert bias.q.shape == bias.mc_return.shape == (100,)  # 2 episodes x (200 - 150) states
    assert np.all(bias.q == -7.0) and bias.bias == pytest.approx(-7.0 - bias.mc_return.mean())
    # the same first episode rolled out here, its discounted returns summed forward from each state
    env = gym.make("Pendulum-v1")
    obs, _ = env.reset(seed=EVAL_SEEDS[0])
    rewards = []
    for _ in range(200):
        with torch.no_grad():
            obs, r, *_ = env.step(actor(torch.as_tensor(obs, dtype=torch.float32)).numpy())
        rewards.append(r)
    expected = [sum(0.9 ** (k - t) * rewards[k] for k in range(t, 200)) for t in range(50)]
    np.testing.assert_allclose(bias.mc_return[:50], expected, rtol=1e-6)


def test_ou_noise_is_the_ar1_process_its_docstring_states():
    """Stationary std sigma sqrt(dt / (1 - rho^2)) and lag-k autocorrelation rho^k, rho = 1 - theta dt, over
    200,000 steps of 4 independent processes; reset zeroes only the envs whose episode ended."""
    from rlkit.offpolicy.noise import OrnsteinUhlenbeckNoise

    ou = OrnsteinUhlenbeckNoise(4, 1, sigma=0.3, theta=5.0, dt=0.02, rng=np.random.default_rng(0))  # rho = 0.9
    xs = np.stack([ou.sample()[:, 0] for _ in range(200_000)])[1_000:]  # past the transient from 0
    rho = 0.9
    want_std = 0.3 * math.sqrt(0.02 / (1 - rho**2))
    assert math.isclose(ou.stationary_std, want_std)
    np.testing.assert_allclose(xs.std(axis=0), want_std, rtol=0.05)
    for lag in (1, 5):
        corr = np.mean([np.corrcoef(xs[:-lag, i], xs[lag:, i])[0, 1] for i in range(4)])
        assert abs(corr - rho**lag) < 0.03, (lag, corr)
    ou.reset(np.array([True, False, False, True]))
    assert ou.x[0, 0] == ou.x[3, 0] == 0.0 and ou.x[1, 0] != 0.0 and ou.x[2, 0] != 0.0
    with pytest.raises(ValueError, match="theta \\* dt < 2"):
        OrnsteinUhlenbeckNoise(1, 1, 0.2, theta=300.0, dt=0.01)


def test_ddpg_with_ou_noise_explores_in_bounds_and_resets_at_episode_ends(reference_answers, monkeypatch):
    from rlkit.offpolicy.noise import OrnsteinUhlenbeckNoise

    ends = []
    real_reset = OrnsteinUhlenbeckNoise.reset

    def recording_reset(self, ended=None):
        if ended is not None and np.asarray(ended).any():
            ends.append(len(ends))
        real_reset(self, ended)

    monkeypatch.setattr(OrnsteinUhlenbeckNoise, "reset", recording_reset)
    cfg = DDPGConfig(**{**TINY, "total_steps": 450, "exploration": "ou", "exploration_noise": 0.5})
    result = train_ddpg("Pendulum-v1", cfg, progress=False)  # the run's bounds check refuses any action outside
    assert result.env_steps == 450 and len(result.history["eval_return"]) >= 2
    assert len(ends) == 2  # Pendulum's episodes end at steps 200 and 400: the process restarts from 0 there
    with pytest.raises(ValueError, match="exploration='ou' is not available with actors"):
        train_ddpg("Pendulum-v1", DDPGConfig(**{**TINY, "exploration": "ou", "actors": 1}), progress=False)
    with pytest.raises(ValueError, match="exploration='brownian' must be 'gaussian' or 'ou'"):
        train_ddpg("Pendulum-v1", DDPGConfig(**{**TINY, "exploration": "brownian"}), progress=False)
