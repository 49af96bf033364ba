"""PPO and the rollout machinery it shares with VPG: storage, sampling, truncation bootstrapping, learning
signals over seeds, and checkpoint/resume reproducing an uninterrupted run exactly.

Measured on the course's 2-core reference machine (shared): PPO with the default PPOConfig reaches a mean
eval return >= 475 on CartPole-v1 after 10-16k env steps (1.5-3.5 s per seed); InvertedPendulum-v5 goes
from ~26 (initial policy) to 1000 within 20-30k steps (5-6 s).
"""

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from torch import nn

from rlkit.buffers import RolloutBuffer
from rlkit.envs import make_vec_env
from rlkit.evaluation import evaluate
from rlkit.logger import Logger
from rlkit.nets import CategoricalActor, GaussianActor
from rlkit.normalizer import RunningMeanStd
from rlkit.onpolicy.ppo import PPOConfig, train_ppo
from rlkit.onpolicy.rollout import collect_rollout, make_actor_critic, make_buffer, sample_actions, torch_settings

# -- RolloutBuffer ------------------------------------------------------------------------------------


def _filled_buffer(num_steps=4, num_envs=3):
    buf = RolloutBuffer(num_steps, num_envs, obs_shape=(2,), act_shape=(1,))
    for t in range(num_steps):
        base = np.arange(num_envs) + 10 * t  # every transition gets a unique id: 10 t + env
        buf.add(
            obs=np.stack([base, -base], axis=1),
            actions=base[:, None],
            log_probs=base,
            rewards=base,
            values=base,
            terminated=np.zeros(num_envs, bool),
            truncated=np.ones(num_envs, bool),
        )
    return buf


def test_buffer_add_full_reset_and_shapes():
    buf = RolloutBuffer(3, 2, obs_shape=4, act_shape=())
    assert buf.discrete and buf.actions.dtype == np.int64 and buf.obs.shape == (3, 2, 4)
    for _ in range(3):
        assert not buf.full
        buf.add(np.ones((2, 4)), np.array([0, 1]), np.zeros(2), np.ones(2), np.zeros(2), [False, True], [0, 0])
    assert buf.full and buf.batch_size == 6
    with pytest.raises(RuntimeError, match="full"):
        buf.add(np.ones((2, 4)), np.array([0, 1]), np.zeros(2), np.ones(2), np.zeros(2), [0, 0], [0, 0])
    assert buf.terminated[:, 1].tolist() == [1.0, 1.0, 1.0] and buf.terminated.dtype == np.float32
    assert np.all(buf.bootstrap_values == 0)
    buf.reset()
    assert buf.pos == 0 and not buf.full


def test_buffer_tensors_share_memory_with_the_arrays():
    buf = _filled_buffer()
    tensors = buf.tensors()
    buf.rewards[1, 2] = 123.0
    assert tensors["rewards"][1, 2] == 123.0  # a view, not a copy
    assert tensors["obs"].shape == (4, 3, 2) and tensors["actions"].dtype == torch.float32


def test_minibatches_cover_every_transition_once_and_stay_aligned():
    buf = _filled_buffer()
    extra = buf.rewards * 2  # e.g. advantages, shaped (T, N)
    seen = []
    for mb in buf.minibatches(5, np.random.default_rng(0), advantages=extra):
        ids = mb["rewards"]
        torch.testing.assert_close(mb["obs"][:, 0], ids)
        torch.testing.assert_close(mb["actions"][:, 0], ids)
        torch.testing.assert_close(mb["advantages"], 2 * ids)
        t, n = mb["indices"] // 3, mb["indices"] % 3
        torch.testing.assert_close(ids, (10 * t + n).float())  # flat index = t * num_envs + env
        seen += ids.tolist()
    assert sorted(seen) == sorted(buf.rewards.reshape(-1).tolist())  # 12 = 5 + 5 + 2, each exactly once
    only = next(buf.minibatches(4, np.random.default_rng(0), fields=("obs",)))
    assert set(only) == {"indices", "obs"}
    # the Generator alone decides the order
    a = [mb["indices"] for mb in buf.minibatches(4, np.random.default_rng(7))]
    b = [mb["indices"] for mb in buf.minibatches(4, np.random.default_rng(7))]
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    with pytest.raises(ValueError):
        next(buf.minibatches(4, np.random.default_rng(0), advantages=np.zeros(5)))


# -- sampling and rollout collection ------------------------------------------------------------------


def test_sample_actions_fast_paths_match_the_actor_distributions():
    torch.manual_seed(0)
    gauss = GaussianActor(3, 2, log_std_init=-0.3)
    obs = torch.randn(1, 3).expand(20_000, 3)
    with torch.no_grad():
        action, log_prob = sample_actions(gauss, obs)
        torch.testing.assert_close(log_prob, gauss.log_prob(obs, action), atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(action.mean(0), gauss(obs[:1])[0], atol=0.03, rtol=0)
        torch.testing.assert_close(action.std(0), torch.full((2,), math.exp(-0.3)), atol=0.02, rtol=0)

        cat = CategoricalActor(3, 4)
        cat.logits_net[-2].weight.mul_(100.0)  # far from uniform
        action, log_prob = sample_actions(cat, obs)
        torch.testing.assert_close(log_prob, cat.log_prob(obs, action))
        freq = torch.bincount(action, minlength=4).double() / len(action)
        torch.testing.assert_close(freq, cat.distribution(obs[:1]).probs[0].double(), atol=0.015, rtol=0)


class _CartPositionCritic(nn.Module):
    """V(s) = cart position, so V(final_obs) can be predicted from the previous observation."""

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return obs[:, 0]


def test_collect_rollout_bootstraps_time_limits_with_the_true_final_observation():
    torch.manual_seed(0)
    envs = make_vec_env("CartPole-v1", 3, seed=0, max_episode_steps=12)
    obs, _ = envs.reset(seed=[0, 1, 2])
    actor, _ = make_actor_critic(envs, (8,), "Tanh", 0.0)
    critic = _CartPositionCritic()
    buf = make_buffer(envs, 60)
    next_obs, episodes = collect_rollout(envs, obs, actor, critic, buf)
    truncated = (buf.truncated > 0) & (buf.terminated == 0)
    assert truncated.sum() >= 3 and buf.terminated.sum() >= 1  # both kinds of episode end occur
    # CartPole's Euler step: x' = x + tau * x_dot, so V(final_obs) = x_t + 0.02 x_dot_t on truncated steps ...
    expected = buf.obs[..., 0] + 0.02 * buf.obs[..., 1]
    np.testing.assert_allclose(buf.bootstrap_values[truncated], expected[truncated], atol=1e-6)
    # ... which is NOT the next stored observation (the reset obs of the new episode) ...
    t, n = np.argwhere(truncated)[0]
    if t + 1 < buf.num_steps:
        assert not np.isclose(buf.obs[t + 1, n, 0], buf.bootstrap_values[t, n])
    # ... and zero wherever the episode did not hit its time limit.
    assert np.all(buf.bootstrap_values[~truncated] == 0)
    np.testing.assert_allclose(buf.last_values, next_obs[:, 0], atol=1e-6)
    assert all(length <= 12 for _, length in episodes)
    assert len(episodes) == int((buf.truncated + buf.terminated > 0).sum())
    np.testing.assert_array_equal(buf.rewards, 1.0)  # no reward scaler: raw rewards
    envs.close()


def test_collect_rollout_normalizes_observations_and_clips_continuous_actions():
    torch.manual_seed(0)
    envs = make_vec_env("Pendulum-v1", 2, seed=0)
    obs, _ = envs.reset(seed=[0, 1])
    actor, critic = make_actor_critic(envs, (8,), "Tanh", log_std_init=1.5)  # wide: many samples out of bounds
    rms = RunningMeanStd(envs.single_observation_space.shape)
    buf = make_buffer(envs, 50)
    collect_rollout(envs, obs, actor, critic, buf, obs_rms=rms)
    assert rms.count == pytest.approx(100, abs=1e-3)  # every raw observation folded in once
    assert np.abs(buf.actions).max() > 2.0  # the buffer keeps the unclipped sample (its log-prob is stored)
    with torch.no_grad():
        lp = actor.log_prob(torch.from_numpy(buf.obs.reshape(100, 3)), torch.from_numpy(buf.actions.reshape(100, 1)))
    np.testing.assert_allclose(lp.numpy(), buf.log_probs.reshape(-1), atol=1e-5)
    envs.close()


def test_torch_settings_restores_threads():
    before = torch.get_num_threads()
    with torch_settings(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before


# -- training -----------------------------------------------------------------------------------------


def _seeds_reaching(train, env_id, make_config, threshold, seeds=(0, 1, 2), needed=2):
    """Train on seeds in order until ``needed`` reached ``threshold`` or that became impossible."""
    reached, results = 0, []
    for i, seed in enumerate(seeds):
        result = train(env_id, make_config(seed), progress=False)
        results.append((seed, result.solved_at(threshold), result.history["eval_return"]))
        reached += result.solved_at(threshold) is not None
        if reached >= needed or reached + len(seeds) - i - 1 < needed:
            break
    return reached, results


@pytest.mark.slow
def test_ppo_solves_cartpole_on_two_of_three_seeds(reference_answers):
    def config(seed):
        return PPOConfig(total_steps=60_000, eval_every=5_000, stop_at_return=475, seed=seed)

    reached, results = _seeds_reaching(train_ppo, "CartPole-v1", config, 475)
    assert reached >= 2, results


@pytest.mark.slow
def test_ppo_learns_inverted_pendulum(reference_answers):
    cfg = PPOConfig(total_steps=40_960, eval_every=10_240, stop_at_return=1000, seed=0)
    result = train_ppo("InvertedPendulum-v5", cfg, progress=False)
    initial, best = result.history["eval_return"][0], max(result.history["eval_return"])
    assert initial < 100 and best >= 500, result.history  # random-ish policy: ~5-30 steps balanced
    assert isinstance(result.actor, GaussianActor)
    assert result.final_eval.mean == result.history["eval_return"][-1]


def test_ppo_logs_every_metric_and_respects_minibatch_and_kl_settings(reference_answers):
    logger = Logger(None)
    cfg = PPOConfig(num_envs=2, num_steps=32, total_steps=256, minibatch_size=16, update_epochs=3, target_kl=1e-9,
                    eval_every=None, eval_episodes=1)
    result = train_ppo("CartPole-v1", cfg, logger=logger, progress=False)
    for key in ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction", "explained_variance",
                "learning_rate", "steps_per_s", "eval_return"):
        assert key in logger.history, key
    # a tiny target_kl stops each update after its first minibatch (the KL is 0 only before any step)
    assert all(v == 1.0 for _, v in logger.history["gradient_steps"])
    lrs = [v for _, v in logger.history["learning_rate"]]
    assert lrs[0] == pytest.approx(3e-4) and lrs == sorted(lrs, reverse=True)  # linear annealing
    assert result.env_steps == 256 and torch.get_num_threads() >= 1
    assert result.steps_per_s > 0 and set(result.timings) >= {"env", "policy", "update", "eval"}


def test_a_trainer_without_the_students_functions_fails_in_the_instructors_install_unless_asked(monkeypatch):
    """The answer key is installed here, yet a call without the functions fails as in the student edition;
    with the switch on (or "reference" by name) the trainer takes the answer key's."""
    from rlkit.onpolicy.vpg import VPGConfig, train_vpg
    from rlkit.resolve import use_reference_answers

    cfg = PPOConfig(num_envs=2, num_steps=32, total_steps=64, eval_every=None, eval_episodes=1)
    with pytest.raises(TypeError, match=r"train_ppo needs the functions you write in the notebook; pass "
                                        r"advantages_and_returns=<your function from 02_policy_gradient / 03_ppo>, "
                                        r"clipped_surrogate_loss=<your function from 03_ppo>, value_loss="):
        train_ppo("CartPole-v1", cfg, progress=False)
    with pytest.raises(TypeError, match="train_vpg needs the functions you write in the notebook; pass "
                                        "advantages_and_returns="):
        train_vpg("CartPole-v1", VPGConfig(num_envs=2, num_steps=32, total_steps=64, eval_every=None,
                                           eval_episodes=1), progress=False)
    assert train_ppo("CartPole-v1", cfg, progress=False, advantages_and_returns="reference",
                     clipped_surrogate_loss="reference", value_loss="reference").env_steps == 64
    with use_reference_answers():
        assert train_ppo("CartPole-v1", cfg, progress=False).env_steps == 64


def test_trained_policy_applies_the_frozen_normalizer(reference_answers):
    cfg = PPOConfig(num_envs=2, num_steps=64, total_steps=256, eval_every=None, eval_episodes=2)
    result = train_ppo("CartPole-v1", cfg, progress=False)
    assert result.obs_normalizer is not None and result.obs_normalizer.count > 256
    direct = evaluate(result.policy(), "CartPole-v1", n_episodes=2)
    np.testing.assert_array_equal(direct.returns, result.final_eval.returns)


class _InterruptError(Exception):
    pass


def test_checkpoint_resume_matches_an_uninterrupted_run(reference_answers, tmp_path):
    def config():
        return PPOConfig(num_envs=2, num_steps=64, total_steps=1024, checkpoint_every=256, eval_every=256,
                         eval_episodes=2, seed=3)

    full = train_ppo("CartPole-v1", config(), checkpoint_dir=tmp_path / "a", progress=False)

    logger = Logger(None)

    def crash(step, **scalars):
        if step >= 640 and "policy_loss" in scalars:
            raise _InterruptError  # killed mid-run, after the checkpoint at step 512

    logger.subscribe(crash)
    with pytest.raises(_InterruptError):
        train_ppo("CartPole-v1", config(), logger=logger, checkpoint_dir=tmp_path / "b", progress=False)
    resumed = train_ppo("CartPole-v1", config(), checkpoint_dir=tmp_path / "b", progress=False)

    for a, b in zip([*full.actor.parameters(), *full.critic.parameters()],
                    [*resumed.actor.parameters(), *resumed.critic.parameters()]):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert full.history["env_steps"] == resumed.history["env_steps"]
    assert full.history["eval_return"] == resumed.history["eval_return"]
    np.testing.assert_array_equal(full.obs_normalizer.mean, resumed.obs_normalizer.mean)
    np.testing.assert_array_equal(full.final_eval.returns, resumed.final_eval.returns)
    assert resumed.env_steps == full.env_steps == 1024

    # calling it again on a finished run trains nothing more and returns the same policy
    again = train_ppo("CartPole-v1", config(), checkpoint_dir=tmp_path / "b", progress=False)
    assert again.history == resumed.history
    torch.testing.assert_close(next(again.actor.parameters()), next(full.actor.parameters()), rtol=0, atol=0)


def test_a_curriculum_stage_goes_on_from_a_finished_runs_final_checkpoint(reference_answers, tmp_path):
    from rlkit.checkpoint import latest_checkpoint, start_stage_from

    def config(total_steps):
        return PPOConfig(num_envs=2, num_steps=64, total_steps=total_steps, checkpoint_every=256, eval_every=256,
                         eval_episodes=2, seed=3)

    stage1 = train_ppo("CartPole-v1", config(512), checkpoint_dir=tmp_path / "stage1", progress=False)
    start_stage_from(latest_checkpoint(tmp_path / "stage1"), tmp_path / "stage2")
    stage2 = train_ppo("CartPole-v1", config(1024), checkpoint_dir=tmp_path / "stage2", progress=False)
    assert stage2.env_steps == 1024  # without the reset "finished" flag it would stop at once, at 512
    assert stage2.history["env_steps"][: len(stage1.history["env_steps"])] == stage1.history["env_steps"]
    assert stage2.history["env_steps"][-1] == 1024
    assert not torch.equal(next(stage2.actor.parameters()), next(stage1.actor.parameters()))


def test_export_round_trip_rebuilds_the_same_policy_without_the_trainer(reference_answers):
    from rlkit.course.serialize import decode, encode
    from rlkit.export import policy_from_export

    cfg = PPOConfig(num_envs=2, num_steps=64, total_steps=256, eval_every=None, eval_episodes=2)
    result = train_ppo("InvertedPendulum-v5", cfg, progress=False)
    exported = decode(encode(result.export()))  # what crosses from the student's kernel to the grader
    rebuilt, original = policy_from_export(exported), result.policy()
    obs = np.random.default_rng(0).normal(size=(20, 4))
    for o in obs:
        np.testing.assert_allclose(rebuilt(o), original(o), rtol=1e-6, atol=1e-6)
    assert exported["history"]["env_steps"] == result.history["env_steps"]
    bad = {**exported, "state_dict": {k: np.zeros(3) for k in exported["state_dict"]}}
    with pytest.raises(ValueError, match="do not fit"):
        policy_from_export(bad)
    with pytest.raises(ValueError, match="spec"):
        policy_from_export({"weights": 1})


def test_presets_return_fresh_configs_and_name_unknown_pairs():
    from rlkit.onpolicy.presets import preset

    a = preset("ppo", "HalfCheetah-v5", seed=3)
    b = preset("ppo", "HalfCheetah-v5")
    assert a.seed == 3 and b.seed == 0 and a is not b
    with pytest.raises(KeyError, match=r"known: .*ppo/HalfCheetah-v5"):
        preset("ppo", "Humanoid-v5")


def test_curves_writes_a_registered_csv_with_provenance(reference_answers, tmp_path, monkeypatch):
    from rlkit.curves import make_curves
    from rlkit.data import load_curve, manifest
    from rlkit.logger import read_csv

    monkeypatch.setenv("RLKIT_DATA", str(tmp_path))
    name = make_curves("vpg", "CartPole-v1", [0, 1], log=lambda *_: None, total_steps=4000, eval_every=2000,
                       eval_episodes=2, log_dir=str(tmp_path / "logs"))
    curve = load_curve(name)
    assert sorted(set(curve["seed"].tolist())) == [0, 1]
    assert curve["env_steps"].max() == 4000 and np.all(np.isfinite(curve["eval_return"]))
    # CartPole's episodes end when the pole falls: the mean eval length is a whole number of steps in [1, 500]
    # per episode, and with a return of +1 per step it equals the eval return
    assert np.all((curve["eval_length"] >= 1) & (curve["eval_length"] <= 500))
    np.testing.assert_allclose(curve["eval_length"], curve["eval_return"], atol=0.01)
    for seed in (0, 1):  # each seed's rows were written as it trained, its evaluations among them
        rows = read_csv(tmp_path / "logs" / f"seed{seed}" / "progress.csv")
        evals = rows["eval_return"][np.isfinite(rows["eval_return"])]
        np.testing.assert_allclose(evals, curve["eval_return"][curve["seed"] == seed], atol=0.01)
    prov = manifest()[name]["provenance"]
    assert prov["command"].startswith("rlkit curves vpg CartPole-v1 --seeds 0 1") and prov["seeds"] == [0, 1]
    assert prov["config"]["total_steps"] == 4000 and "mean" in prov["notes"]


def test_curves_with_a_checkpoint_dir_resume_where_a_seed_stopped(reference_answers, tmp_path, monkeypatch, capsys):
    """`rlkit curves --checkpoint-dir`: the same command again resumes each seed from its newest checkpoint (here
    the 2k one, the newer deleted as if the run had died after it), and a different command refuses the dir."""
    from rlkit.cli import main
    from rlkit.curves import CheckpointMismatchError, make_curves
    from rlkit.data import load_curve

    monkeypatch.setenv("RLKIT_DATA", str(tmp_path))
    ckpt = tmp_path / "ckpt"
    settings = dict(total_steps=4000, eval_every=2000, eval_episodes=2, checkpoint_every=2000)
    whole = load_curve(make_curves("vpg", "CartPole-v1", [0], log=lambda *_: None, checkpoint_dir=str(ckpt),
                                   **settings))
    files = sorted((ckpt / "seed0").glob("ckpt_*.pt"))
    assert [f.name for f in files] == ["ckpt_0000002000.pt", "ckpt_0000004000.pt"], files
    files[-1].unlink()  # the run "died" after its 2k checkpoint
    resumed = load_curve(make_curves("vpg", "CartPole-v1", [0], log=lambda *_: None, checkpoint_dir=str(ckpt),
                                     **settings))
    assert resumed["env_steps"].tolist() == whole["env_steps"].tolist() == [0, 2000, 4000]
    # the evaluations before the checkpoint come back from it, with their wall times; training then goes on
    np.testing.assert_array_equal(resumed["eval_return"][:2], whole["eval_return"][:2])
    np.testing.assert_array_equal(resumed["wall_s"][:2], whole["wall_s"][:2])
    assert resumed["wall_s"][2] > resumed["wall_s"][1]
    with pytest.raises(CheckpointMismatchError, match=r"differing: eval_episodes.*fresh --checkpoint-dir"):
        make_curves("vpg", "CartPole-v1", [0], log=lambda *_: None, checkpoint_dir=str(ckpt),
                    **{**settings, "eval_episodes": 3})
    assert main(["curves", "ppo", "CartPole-v1", "--seeds", "0", "--checkpoint-dir", str(ckpt)]) == 2
    assert "holds the checkpoints of another run (vpg CartPole-v1" in capsys.readouterr().err


def test_stop_at_metric_ends_training_at_the_first_evaluation_that_passes_it(reference_answers):
    """The grader's early stop: an eval_fn measure crossing its bar ends the run at that evaluation."""
    calls = []

    def eval_fn(actor, obs_rms):
        calls.append(len(calls))
        return {"score": float(len(calls))}  # 1 at the start, 2 after the first update's evaluation, ...

    cfg = PPOConfig(num_envs=2, num_steps=64, total_steps=2_048, eval_every=128, eval_episodes=1, seed=0,
                    stop_at_metric=("score", ">=", 3.0))
    run = train_ppo("CartPole-v1", cfg, eval_fn=eval_fn, progress=False)
    assert run.history["score"] == [1.0, 2.0, 3.0] and run.env_steps == 256  # stopped at the third evaluation
    below = train_ppo("CartPole-v1", replace(cfg, total_steps=512, stop_at_metric=("score", "<=", 0.5)),
                      eval_fn=lambda a, r: {"score": 1.0}, progress=False)
    assert below.env_steps == 512  # never passed: trained to total_steps
    with pytest.raises(KeyError, match="no evaluation measures"):
        train_ppo("CartPole-v1", replace(cfg, stop_at_metric=("nope", ">=", 0.0)), progress=False)


def test_keep_best_metric_hands_back_the_policy_of_the_best_evaluation(reference_answers):
    import copy

    seen, scores = [], iter([1.0, 3.0, 2.0, 0.5, 0.0, 0.0])

    def eval_fn(actor, obs_rms):
        seen.append(copy.deepcopy(actor.state_dict()))
        return {"score": next(scores)}

    cfg = PPOConfig(num_envs=2, num_steps=64, total_steps=384, eval_every=128, eval_episodes=1, seed=0,
                    keep_best_metric=("score", "max"))
    run = train_ppo("CartPole-v1", cfg, eval_fn=eval_fn, progress=False)
    assert run.history["score"] == [1.0, 3.0, 2.0, 0.5]  # evaluated at 0, 128, 256, 384 steps
    best, last = seen[1], seen[-1]
    state = run.actor.state_dict()
    assert all(torch.equal(state[k], best[k]) for k in state)  # the policy of the 128-step evaluation
    assert not all(torch.equal(best[k], last[k]) for k in state)
    # and final_eval is that policy's evaluation, not the last one's (what the expert datasets' provenance states)
    assert run.final_eval.mean == run.history["eval_return"][1]
