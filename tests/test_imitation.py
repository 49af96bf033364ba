"""rlkit.imitation: Minari round trip and loader errors, the answer key's GAIL/AMP/BC math against independent
computations, the discriminator trainer's bookkeeping, and behaviour cloning on a known linear policy."""

import json
import math
import shutil

import gymnasium as gym
import h5py
import numpy as np
import pytest
import torch
from torch import nn

from rlkit.answer_key import imitation_math as im
from rlkit.data import DataError, manifest
from rlkit.imitation.bc import behaviour_cloning
from rlkit.imitation.demos import Demos, DemosError, load_demos, record_dataset, register_dataset
from rlkit.imitation.discriminator import Discriminator, DiscriminatorTrainer, amp_features, gail_features

ENV = "Pendulum-v1"
KW = {"max_episode_steps": 15}  # short episodes: 3 x 15 steps
DS = "test/pendulum/random-v0"
SEED = 7
REF = "reference"


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Small MLPs: one torch thread, as the trainers use (two threads on a shared 2-core machine are slower)."""
    from rlkit.run import torch_settings

    with torch_settings(1):
        yield


def _expected_random_episodes(n=3, seed=SEED):
    """The episodes record_dataset(policy="random") should store, computed with gymnasium alone."""
    env = gym.make(ENV, **KW)
    env.action_space.seed(seed)
    episodes = []
    for i in range(n):
        obs, _ = env.reset(seed=seed + i)
        observations, actions, rewards, done = [obs], [], [], False
        while not done:
            a = np.clip(env.action_space.sample(), env.action_space.low, env.action_space.high)
            obs, r, term, trunc, _ = env.step(a)
            observations.append(obs)
            actions.append(a)
            rewards.append(r)
            done = term or trunc
        episodes.append((np.array(observations), np.array(actions), np.array(rewards)))
    env.close()
    return episodes


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """A Minari root holding a 3-episode random-policy Pendulum dataset (recorded once for the module)."""
    path = tmp_path_factory.mktemp("minari")
    record_dataset(DS, ENV, "random", 3, SEED, path=path, env_kwargs=KW, metadata={"note": "test"})
    return path


def _copy(root, tmp_path):
    dest = tmp_path / "copy"
    shutil.copytree(root, dest)
    return dest


def _episode_file(root, dataset_id=DS):
    return root / dataset_id / "data" / "main_data.hdf5"


# ------------------------------------------------------------------ Minari round trip


def test_round_trip_gives_the_recorded_arrays_and_minari_reads_it(root, monkeypatch):
    import minari

    demos = load_demos(DS, ENV, path=root, env_kwargs=KW)
    expected = _expected_random_episodes()
    obs = np.concatenate([o[:-1] for o, _, _ in expected])
    next_obs = np.concatenate([o[1:] for o, _, _ in expected])
    np.testing.assert_array_equal(demos.obs, obs)
    np.testing.assert_array_equal(demos.next_obs, next_obs)
    np.testing.assert_array_equal(demos.actions, np.concatenate([a for _, a, _ in expected]))
    np.testing.assert_allclose(demos.rewards, np.concatenate([r for _, _, r in expected]), rtol=1e-6)
    np.testing.assert_allclose(demos.episode_returns, [r.sum() for _, _, r in expected], rtol=1e-12)
    assert demos.episode_lengths.tolist() == [15, 15, 15] and len(demos) == 45
    assert not demos.terminated.any()  # Pendulum never terminates; the time limit truncates the last step
    assert np.flatnonzero(demos.truncated).tolist() == [14, 29, 44]
    assert demos.episode_starts.tolist() == [0, 15, 30]
    assert demos.metadata["seeds"] == [7, 8, 9] and demos.metadata["note"] == "test"
    # a real Minari dataset: Minari itself loads it, with the same step count and the per-episode seeds
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    ds = minari.load_dataset(DS)
    assert ds.total_steps == 45 == len(demos) and ds.total_episodes == 3
    assert ds.env_spec.id == ENV and ds.env_spec.max_episode_steps == 15
    meta = list(ds.storage.get_episode_metadata([0, 1, 2]))
    assert [m["seed"] for m in meta] == [7, 8, 9]
    np.testing.assert_allclose([m["rewards_sum"] for m in meta], demos.episode_returns, rtol=1e-6)


def test_n_episodes_takes_the_first_ones_and_is_checked(root):
    demos = load_demos(DS, ENV, 2, path=root, env_kwargs=KW)
    assert demos.n_episodes == 2 and len(demos) == 30
    with pytest.raises(DemosError, match="from 1 to 3"):
        load_demos(DS, ENV, 4, path=root, env_kwargs=KW)


def test_the_loader_looks_in_the_users_path_then_in_rlkits(root, tmp_path, monkeypatch):
    monkeypatch.setenv("RLKIT_DATA", str(tmp_path / "data"))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    assert len(load_demos(DS, ENV, env_kwargs=KW)) == 45  # the user's MINARI_DATASETS_PATH
    monkeypatch.delenv("MINARI_DATASETS_PATH")
    shutil.copytree(root, tmp_path / "data" / "minari")
    assert len(load_demos(DS, ENV, env_kwargs=KW)) == 45  # rlkit's data/minari
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "elsewhere"))
    assert len(load_demos(DS, ENV, env_kwargs=KW)) == 45  # not in the user's: rlkit's still
    with pytest.raises(FileNotFoundError, match="minari download") as err:
        load_demos("test/pendulum/missing-v0", ENV)
    assert "elsewhere" in str(err.value) and str(tmp_path / "data" / "minari") in str(err.value)


def test_discrete_actions_and_terminations_round_trip(tmp_path):
    record_dataset("test/cartpole/random-v0", "CartPole-v1", "random", 3, 0, path=tmp_path)
    demos = load_demos("test/cartpole/random-v0", "CartPole-v1", path=tmp_path)
    assert demos.actions.dtype == np.int64 and demos.actions.shape == (len(demos),)
    assert set(np.unique(demos.actions)) <= {0, 1}
    ends = np.cumsum(demos.episode_lengths) - 1
    assert np.flatnonzero(demos.terminated).tolist() == ends.tolist()  # a random pole falls: terminated, at the end
    assert demos.variable_horizon
    np.testing.assert_array_equal(demos.obs[1:][~demos.terminated[:-1]], demos.next_obs[:-1][~demos.terminated[:-1]])


def test_record_refuses_to_overwrite_unless_asked(root, tmp_path):
    dest = _copy(root, tmp_path)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        record_dataset(DS, ENV, "random", 1, 0, path=dest, env_kwargs=KW)
    record_dataset(DS, ENV, lambda obs: np.array([5.0]), 1, 0, path=dest, env_kwargs=KW, overwrite=True)
    demos = load_demos(DS, ENV, path=dest, env_kwargs=KW)
    assert len(demos) == 15 and np.all(demos.actions == 2.0)  # replaced; the action clipped to the bound


def test_registered_dataset_files_carry_checksums_and_are_verified(root, tmp_path, monkeypatch):
    monkeypatch.setenv("RLKIT_DATA", str(tmp_path / "data"))
    shutil.copytree(root, tmp_path / "data" / "minari")
    keys = register_dataset(DS, {"command": "pytest", "seeds": [7, 8, 9]})
    assert keys == ["minari/test/namespace_metadata.json", "minari/test/pendulum/namespace_metadata.json",
                    f"minari/{DS}/data/main_data.hdf5", f"minari/{DS}/data/metadata.json"]
    entries = manifest()
    assert set(keys) <= set(entries) and all(len(entries[k]["sha256"]) == 64 for k in keys)
    assert len(load_demos(DS, ENV, env_kwargs=KW)) == 45
    with h5py.File(_episode_file(tmp_path / "data" / "minari"), "a") as f:
        f["episode_0/rewards"][0] = 0.0  # a changed file no longer matches its checksum
    with pytest.raises(DataError, match="does not match MANIFEST"):
        load_demos(DS, ENV, env_kwargs=KW)


# ------------------------------------------------------------------ loader errors


def test_a_dataset_of_another_env_is_refused(root):
    with pytest.raises(DemosError, match="recorded on Pendulum-v1, not MountainCarContinuous-v0"):
        load_demos(DS, "MountainCarContinuous-v0", path=root)


def _hand_made(root, dataset_id, episodes, obs_space, act_space):
    """A Minari dataset without an env spec, from Minari's own writer (only the spaces can be checked)."""
    import warnings

    import minari
    from minari.data_collector import EpisodeBuffer

    from rlkit.imitation.demos import datasets_path

    buffers = [EpisodeBuffer(id=i, observations=list(o), actions=list(a), rewards=list(r),
                             terminations=[False] * len(a), truncations=[False] * (len(a) - 1) + [True], infos={})
               for i, (o, a, r) in enumerate(episodes)]
    with datasets_path(root), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no env spec and no eval env: on purpose
        minari.create_dataset_from_buffers(dataset_id, buffers, observation_space=obs_space, action_space=act_space,
                                           algorithm_name="hand", author="t", author_email="t", code_permalink="t",
                                           description="t")


def test_a_dataset_whose_spaces_differ_from_the_env_is_refused(tmp_path):
    env = gym.make(ENV)
    wide = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    ep = (np.zeros((3, 4), np.float32), np.zeros((2, 1), np.float32), np.zeros(2))
    _hand_made(tmp_path, "test/wide-v0", [ep], wide, env.action_space)
    with pytest.raises(DemosError, match=r"observation space does not match Pendulum-v1's \(shape \(4,\)"):
        load_demos("test/wide-v0", ENV, path=tmp_path)
    loose = gym.spaces.Box(-5.0, 5.0, (1,), np.float32)
    ep = (np.zeros((3, 3), np.float32), np.zeros((2, 1), np.float32), np.zeros(2))
    _hand_made(tmp_path, "test/loose-v0", [ep], env.observation_space, loose)
    with pytest.raises(DemosError, match=r"action space does not match.*bounds differ"):
        load_demos("test/loose-v0", ENV, path=tmp_path)


def test_an_empty_dataset_is_refused(tmp_path):
    env = gym.make(ENV)
    _hand_made(tmp_path, "test/empty-v0", [], env.observation_space, env.action_space)
    with pytest.raises(DemosError, match="is empty"):
        load_demos("test/empty-v0", ENV, path=tmp_path)


def _rewrite(file, episode, name, fn):
    with h5py.File(file, "a") as f:
        data = f[f"episode_{episode}/{name}"][()]
        del f[f"episode_{episode}/{name}"]
        f[f"episode_{episode}"].create_dataset(name, data=fn(data))


def test_an_episode_without_its_extra_observation_is_refused(root, tmp_path):
    dest = _copy(root, tmp_path)
    _rewrite(_episode_file(dest), 1, "observations", lambda obs: obs[:-1])  # T observations for T actions
    with pytest.raises(DemosError, match=r"episode 1 .* 15 observations and 15 actions; Minari stores T \+ 1"):
        load_demos(DS, ENV, path=dest, env_kwargs=KW)


def test_an_episode_that_ends_before_its_last_step_is_refused(root, tmp_path):
    dest = _copy(root, tmp_path)
    _rewrite(_episode_file(dest), 2, "terminations", lambda t: np.where(np.arange(len(t)) == 4, True, t))
    with pytest.raises(DemosError, match=r"episode 2 .* ends at step 4 of 15"):
        load_demos(DS, ENV, path=dest, env_kwargs=KW)


def test_an_episode_with_nan_observations_is_refused(root, tmp_path):
    dest = _copy(root, tmp_path)
    _rewrite(_episode_file(dest), 0, "observations", lambda o: np.where(np.arange(len(o))[:, None] == 6, np.nan, o))
    with pytest.raises(DemosError, match=r"episode 0 .* NaN or inf observations at step 6"):
        load_demos(DS, ENV, path=dest, env_kwargs=KW)


def test_record_checks_its_arguments_before_running_anything(tmp_path):
    with pytest.raises(ValueError, match="3 seeds for 2 episodes"):
        record_dataset(DS, ENV, "random", 2, [1, 2, 3], path=tmp_path)
    with pytest.raises(ValueError, match="distinct"):
        record_dataset(DS, ENV, "random", 2, [1, 1], path=tmp_path)
    with pytest.raises(ValueError, match="Malformed dataset ID"):
        record_dataset("no version here", ENV, "random", 1, 0, path=tmp_path)
    with pytest.raises(TypeError, match="JSON"):
        record_dataset(DS, ENV, "random", 1, 0, path=tmp_path, metadata={"x": object()})
    assert not (tmp_path / DS).exists()


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def test_bce_loss_matches_the_hand_formula_with_expert_label_one():
    le = torch.tensor([2.0, -1.0, 0.5, 3.0], dtype=torch.float64)
    lp = torch.tensor([-2.0, 0.3, -0.7, 1.5], dtype=torch.float64)
    e, p = le.numpy(), lp.numpy()
    hand = -0.5 * (np.mean(np.log(_sigmoid(e))) + np.mean(np.log(1.0 - _sigmoid(p))))
    assert im.discriminator_loss(le, lp).item() == pytest.approx(hand, rel=1e-12)
    swapped = -0.5 * (np.mean(np.log(_sigmoid(p))) + np.mean(np.log(1.0 - _sigmoid(e))))
    assert im.discriminator_loss(lp, le).item() == pytest.approx(swapped, rel=1e-12)
    assert im.discriminator_loss(le, lp).item() < im.discriminator_loss(lp, le).item()  # expert high = lower loss
    big = torch.tensor([200.0]), torch.tensor([-200.0])
    assert math.isfinite(im.discriminator_loss(*big).item()) and im.discriminator_loss(*big).item() < 1e-30


def test_lsgan_targets_are_exactly_plus_and_minus_one():
    one, minus = torch.ones(5, requires_grad=True), torch.full((5,), -1.0, requires_grad=True)
    loss = im.lsgan_loss(one, minus)
    loss.backward()
    assert loss.item() == 0.0 and one.grad.abs().max() == 0 and minus.grad.abs().max() == 0
    e, p = torch.tensor([0.5, 2.0, 1.0]), torch.tensor([-3.0, 0.0])
    hand = 0.5 * (np.mean((e.numpy() - 1) ** 2) + np.mean((p.numpy() + 1) ** 2))
    assert im.lsgan_loss(e, p).item() == pytest.approx(hand, rel=1e-6)
    assert im.amp_discriminator_loss(e, p).item() == pytest.approx(hand, rel=1e-6)
    for shift in (1e-2, -1e-2):  # the minimum is at the targets, not near them
        assert im.lsgan_loss(torch.full((3,), 1.0 + shift), torch.full((3,), -1.0)).item() > 0


def test_gail_reward_sign_conventions_and_monotone_in_the_logit():
    logits = torch.linspace(-30.0, 30.0, 601, dtype=torch.float64)
    d = _sigmoid(logits.numpy())
    survival, termination = im.gail_reward(logits, "survival"), im.gail_reward(logits, "termination")
    airl = im.gail_reward(logits, "airl")
    assert (survival >= 0).all() and (termination <= 0).all()
    for r in (survival, termination, airl):
        assert (torch.diff(r) > 0).all()  # a more expert-like sample earns more
    mid = slice(250, 351)  # |l| <= 5: where 1 - D is representable enough for the naive formulas
    np.testing.assert_allclose(survival.numpy()[mid], -np.log(1.0 - d[mid]), rtol=1e-9)
    np.testing.assert_allclose(termination.numpy()[mid], np.log(d[mid]), rtol=1e-9)
    np.testing.assert_allclose(airl.numpy()[mid], (np.log(d) - np.log1p(-d))[mid], atol=1e-9)
    assert im.gail_reward(logits).equal(survival)  # the default is the survival bias
    with_grad = torch.zeros(3, requires_grad=True)
    assert not im.gail_reward(with_grad * 2).requires_grad  # no gradient flows from the reward
    with pytest.raises(ValueError, match="kind must be one of"):
        im.gail_reward(logits, "positive")


def test_gradient_penalty_of_a_linear_discriminator_is_the_analytic_norm_term():
    torch.manual_seed(0)
    lin = nn.Linear(4, 1).double()
    w = lin.weight.detach().reshape(-1)
    disc = lambda x: lin(x).squeeze(-1)
    x = torch.randn(16, 4, dtype=torch.float64)
    norm = w.norm().item()
    assert im.gradient_penalty(disc, x).item() == pytest.approx((norm - 1.0) ** 2, rel=1e-10)
    assert im.gradient_penalty(disc, x, target_norm=0.0).item() == pytest.approx(norm**2, rel=1e-10)
    amp = im.amp_gradient_penalty(disc, x, w_gp=10.0)
    assert amp.item() == pytest.approx(5.0 * norm**2, rel=1e-10)
    amp.backward()  # create_graph=True: the penalty trains the weights, d/dw (w_gp/2 ||w||^2) = w_gp w
    np.testing.assert_allclose(lin.weight.grad.reshape(-1).numpy(), 10.0 * w.numpy(), rtol=1e-10)
    assert x.grad is None  # the caller's inputs are left alone (the penalty differentiates a detached copy)


def test_gradient_penalty_is_per_sample():
    """D(x) = sum x^2 has grad 2x: the penalty is the mean of per-row norms, not the norm of a batch gradient."""
    disc = lambda x: x.square().sum(-1)
    x = torch.tensor([[1.0, 0.0], [0.0, 3.0], [0.6, 0.8]], dtype=torch.float64)
    norms = 2.0 * np.linalg.norm(x.numpy(), axis=1)
    assert im.gradient_penalty(disc, x).item() == pytest.approx(np.mean((norms - 1.0) ** 2), rel=1e-10)
    assert im.amp_gradient_penalty(disc, x, 2.0).item() == pytest.approx(np.mean(norms**2), rel=1e-10)


def test_amp_style_reward_values_and_bounds():
    d = torch.tensor([1.0, -1.0, 3.0, 0.0, 2.0, -5.0, 10.0])
    expected = [1.0, 0.0, 0.0, 0.75, 0.75, 0.0, 0.0]
    for fn in (im.amp_style_reward, im.lsgan_reward):
        np.testing.assert_allclose(fn(d).numpy(), expected, atol=1e-7)
    grid = torch.linspace(-10, 10, 2001, requires_grad=True)
    r = im.amp_style_reward(grid)
    assert (r >= 0).all() and (r <= 1).all() and not r.requires_grad


def test_combined_reward_weights():
    task, style = torch.tensor([2.0, -1.0]), torch.tensor([0.5, 1.0])
    np.testing.assert_allclose(im.combined_reward(task, style).numpy(), [1.25, 0.0])
    np.testing.assert_allclose(im.combined_reward(task, style, w_task=0.3, w_style=0.7).numpy(), [0.95, 0.4])


def test_bc_loss_is_the_gaussian_likelihood_or_the_squared_error():
    from rlkit.nets import DeterministicActor, GaussianActor

    torch.manual_seed(1)
    obs, act = torch.randn(8, 3), torch.randn(8, 2)
    g = GaussianActor(3, 2, hidden=(8,), log_std_init=-0.3)
    mu, std = g(obs).detach().numpy(), math.exp(-0.3)
    nll = 0.5 * ((act.numpy() - mu) / std) ** 2 + math.log(std) + 0.5 * math.log(2 * math.pi)
    assert im.bc_loss(g, obs, act).item() == pytest.approx(nll.sum(-1).mean(), rel=1e-5)
    det = DeterministicActor(3, 2, hidden=(8,), act_limit=2.0)
    sq = ((det(obs).detach().numpy() - act.numpy()) ** 2).sum(-1).mean()
    assert im.bc_loss(det, obs, act).item() == pytest.approx(sq, rel=1e-5)


# ------------------------------------------------------------------ the discriminator trainer


def _gaussian_features(n, dim, mean, seed):
    return np.random.default_rng(seed).normal(mean, 1.0, size=(n, dim)).astype(np.float32)


def test_perfect_imitation_leaves_the_discriminator_at_one_half():
    """Expert and policy batches from the same data: D -> 1/2 and a constant reward. An unequal split of the
    batch (or a loss that weighs one side more) moves the optimum away from 1/2 (2/3 for a 2:1 split). The
    penalty is zero-centred here: one-centred (WGAN-GP's ||grad|| -> 1) forbids the constant D = 1/2."""
    torch.manual_seed(0)
    data = _gaussian_features(2_000, 4, 0.0, seed=1)
    trainer = DiscriminatorTrainer(Discriminator(4, hidden=(32, 32)), "gail", discriminator_loss=REF,
                                   gradient_penalty=REF, gail_reward=REF, gp_target_norm=0.0, lr=1e-3,
                                   batch_size=64, seed=0)
    trainer.update(data, data, n_steps=100)
    fresh = _gaussian_features(2_000, 4, 0.0, seed=2)
    d = torch.sigmoid(trainer.outputs(fresh)).numpy()
    assert abs(d.mean() - 0.5) < 0.03 and d.std() < 0.03
    assert 0.4 < trainer.metrics(fresh, _gaussian_features(2_000, 4, 0.0, seed=3))["accuracy"] < 0.6
    reward = trainer.reward(fresh)
    assert reward.std() < 0.05 and abs(reward.mean() - math.log(2.0)) < 0.05  # -log(1 - 1/2)


def test_separable_data_is_learned_and_rewarded_in_the_right_direction():
    torch.manual_seed(0)
    expert, policy = _gaussian_features(1_000, 3, 1.5, 1), _gaussian_features(1_000, 3, -1.5, 2)
    trainer = DiscriminatorTrainer(Discriminator(3, hidden=(32, 32)), "gail", discriminator_loss=REF,
                                   gradient_penalty=REF, gail_reward=REF, lr=3e-3, batch_size=128)
    stats = trainer.update(expert, policy, n_steps=100)
    assert set(stats) >= {"loss", "penalty", "accuracy", "expert_accuracy", "policy_accuracy"}
    assert trainer.metrics(expert, policy)["accuracy"] > 0.95
    assert trainer.reward(expert).mean() > trainer.reward(policy).mean() + 1.0
    amp = DiscriminatorTrainer(Discriminator(3, hidden=(32, 32)), "amp", amp_discriminator_loss=REF,
                               amp_gradient_penalty=REF, amp_style_reward=REF, lr=3e-3, batch_size=128,
                               replay_capacity=5_000)
    amp.update(expert, policy, n_steps=100)
    scores_e, scores_p = amp.outputs(expert).numpy(), amp.outputs(policy).numpy()
    assert abs(np.median(scores_e) - 1.0) < 0.3 and abs(np.median(scores_p) + 1.0) < 0.3  # LSGAN targets +-1
    assert amp.reward(expert).mean() > 0.8 and amp.reward(policy).mean() < 0.3


def test_policy_batches_mix_in_the_replay_and_match_the_expert_batch_size():
    trainer = DiscriminatorTrainer(Discriminator(2, hidden=(8,)), "amp", amp_discriminator_loss=REF,
                                   amp_style_reward=REF, gp_weight=0.0, batch_size=200, replay_capacity=100,
                                   replay_fraction=0.25)
    assert trainer._policy_batch(np.zeros((5, 2), np.float32)).shape == (200, 2)  # empty replay: all fresh
    trainer.add_policy_samples(np.full((150, 2), 7.0))
    assert len(trainer.replay) == 100  # a ring: the last capacity rows
    batch = trainer._policy_batch(np.zeros((5, 2), np.float32))
    assert batch.shape == (200, 2) and int((batch[:, 0] == 7.0).sum()) == 50
    trainer.update(np.ones((10, 2)), np.full((30, 2), 3.0))
    assert int((trainer.replay.data[: len(trainer.replay), 0] == 3.0).sum()) == 30  # update keeps the policy rows


def test_the_normalizer_is_applied_to_both_sides_and_never_updated_by_training():
    from rlkit.normalizer import RunningMeanStd

    rms = RunningMeanStd((2,))
    rms.update(np.array([[10.0, -4.0], [12.0, -2.0]]))
    mean, var = rms.mean.copy(), rms.var.copy()
    trainer = DiscriminatorTrainer(Discriminator(2, hidden=(8,)), "gail", discriminator_loss=REF,
                                   gail_reward=REF, gp_weight=0.0, normalizer=rms, batch_size=16)
    trainer.update(np.full((20, 2), 11.0), np.zeros((20, 2)), n_steps=5)
    assert np.array_equal(rms.mean, mean) and np.array_equal(rms.var, var)
    x = np.array([[11.0, -3.0], [0.0, 0.0]], np.float32)
    with torch.no_grad():
        direct = trainer.discriminator(torch.as_tensor(rms.normalize(x)))
    assert torch.equal(trainer.outputs(x), direct)


def test_wrong_sized_or_nan_features_get_clear_errors():
    trainer = DiscriminatorTrainer(Discriminator(6, hidden=(8,)), "gail", discriminator_loss=REF,
                                   gradient_penalty=REF, gail_reward=REF)
    obs, act = np.zeros((4, 3)), np.zeros((4, 1))
    with pytest.raises(ValueError, match=r"policy features have shape \(4, 4\); the discriminator takes \(n, 6\)"):
        trainer.update(amp_features(obs, obs), gail_features(obs, act))
    bad = amp_features(obs, obs)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"expert features hold NaN or inf .*row 2"):
        trainer.update(bad, amp_features(obs, obs))


def test_the_student_functions_are_asked_for_by_name_and_checked(monkeypatch):
    disc = Discriminator(2, hidden=(8,))
    with pytest.raises(TypeError, match=r"discriminator_loss=<your function from 06_gail>.*gail_reward="):
        DiscriminatorTrainer(disc, "gail")
    with pytest.raises(TypeError, match="amp_style_reward=<your function from 07_amp>"):
        DiscriminatorTrainer(disc, "amp", amp_discriminator_loss=REF, amp_gradient_penalty=REF)
    with pytest.raises(ValueError, match="objective must be one of"):
        DiscriminatorTrainer(disc, "wgan")
    data = np.random.default_rng(0).normal(size=(10, 2))
    detached = DiscriminatorTrainer(disc, "gail", discriminator_loss=lambda e, p: (e.mean() - p.mean()).detach(),
                                    gail_reward=REF, gp_weight=0.0)
    with pytest.raises(ValueError, match="discriminator_loss returned a tensor without gradient"):
        detached.update(data, data)
    graded = DiscriminatorTrainer(disc, "gail", discriminator_loss=REF, gp_weight=0.0,
                                  gail_reward=lambda logits, kind: logits.detach().requires_grad_(True))
    with pytest.raises(ValueError, match="requires grad"):
        graded.reward(data)
    column = DiscriminatorTrainer(disc, "gail-lsgan", lsgan_loss=REF, gp_weight=0.0,
                                  lsgan_reward=lambda d: d[:, None].clone())
    with pytest.raises(ValueError, match=r"shape \(10, 1\); expected \(10,\).*squeeze"):
        column.reward(data)
    monkeypatch.setattr("rlkit.imitation.functions.REFERENCE_MODULE", "rlkit.answer_key.not_shipped")
    with pytest.raises(TypeError, match="this install has none"):
        DiscriminatorTrainer(disc, "gail", discriminator_loss=REF, gradient_penalty=REF, gail_reward=REF)


def test_trainer_state_round_trips():
    data = np.random.default_rng(0).normal(size=(50, 2)).astype(np.float32)
    make = lambda: DiscriminatorTrainer(Discriminator(2, hidden=(8,)), "amp", amp_discriminator_loss=REF,
                                        amp_gradient_penalty=REF, amp_style_reward=REF, replay_capacity=64)
    a = make()
    a.fit_normalizer(data)
    a.update(data, data + 1.0, n_steps=3)
    b = make()
    b.load_state_dict(a.state_dict())
    assert torch.equal(a.outputs(data), b.outputs(data))
    assert len(b.replay) == 50 and np.array_equal(b.normalizer.mean, a.normalizer.mean)
    assert Discriminator.from_spec(a.discriminator.spec).spec == a.discriminator.spec


# ------------------------------------------------------------------ behaviour cloning


def _linear_demos(n=4_000, seed=0):
    rng = np.random.default_rng(seed)
    w = np.array([[0.5, -0.3, 0.2, 0.0], [0.1, 0.4, -0.2, 0.3]], np.float32)
    obs = rng.normal(size=(n, 4)).astype(np.float32)
    actions = obs @ w.T
    obs_space = gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)
    act_space = gym.spaces.Box(-3.0, 3.0, (2,), np.float32)
    zeros = np.zeros(n, bool)
    demos = Demos(obs=obs, actions=actions, next_obs=obs, rewards=np.zeros(n, np.float32), terminated=zeros,
                  truncated=zeros, episode_returns=np.zeros(1), episode_lengths=np.array([n]), dataset_id="synthetic",
                  env_id="none", observation_space=obs_space, action_space=act_space)
    return demos, w


@pytest.mark.parametrize("kind", ["gaussian", "deterministic"])
def test_behaviour_cloning_recovers_a_linear_policy(kind):
    demos, w = _linear_demos()
    losses = []
    actor = behaviour_cloning(demos, kind, bc_loss=REF, n_steps=400, batch_size=128, lr=3e-3, seed=0, history=losses)
    test_obs = np.random.default_rng(1).normal(size=(500, 4)).astype(np.float32)
    with torch.no_grad():
        pred = actor.act(torch.as_tensor(test_obs), deterministic=True).numpy()
    target = test_obs @ w.T
    assert np.mean((pred - target) ** 2) < 0.01 * np.mean(target**2)  # under 1% of the actions' power
    assert len(losses) == 400 and np.mean(losses[-50:]) < np.mean(losses[:50])
    untrained = behaviour_cloning(demos, kind, bc_loss=REF, n_steps=0, seed=0)
    with torch.no_grad():
        before = untrained.act(torch.as_tensor(test_obs), deterministic=True).numpy()
    assert np.mean((before - target) ** 2) > 0.5 * np.mean(target**2)  # the fit, not the initialization


def test_behaviour_cloning_asks_for_the_students_loss():
    demos, _ = _linear_demos(n=10)
    with pytest.raises(TypeError, match="bc_loss=<your function from 06_gail>"):
        behaviour_cloning(demos)
    with pytest.raises(ValueError, match="bc_loss returned shape"):
        behaviour_cloning(demos, bc_loss=lambda actor, o, a: (actor(o) - a).square(), n_steps=1)


def test_demo_normalizer_has_the_demonstrations_moments():
    demos, _ = _linear_demos(n=1_000)
    from rlkit.imitation.bc import demo_normalizer

    rms = demo_normalizer(demos)
    np.testing.assert_allclose(rms.mean, demos.obs.mean(axis=0), atol=1e-5)
    np.testing.assert_allclose(rms.var, demos.obs.var(axis=0), rtol=1e-3)


def test_the_bc_baseline_command_writes_its_table_with_provenance(tmp_path, monkeypatch, capsys):
    """``python -m rlkit.imitation.bc``: BC from 25 of the Pendulum expert's episodes balances (a random policy
    scores about -1,200, the expert -146), from 1 it does not; the table is registered with its command."""
    from rlkit.data import load_curve
    from rlkit.imitation.bc import baseline_name, main
    from rlkit.imitation.demos import minari_dir
    from rlkit.resolve import use_reference_answers

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_dir()))  # the shipped expert, outside the tmp data dir
    monkeypatch.setenv("RLKIT_DATA", str(tmp_path))
    with use_reference_answers():
        assert main([ENV, "--episodes", "1", "25", "--seeds", "0", "--n-steps", "1500"]) == 0
    table = load_curve(baseline_name(ENV))
    by_k = dict(zip(table["expert_episodes"].tolist(), table["eval_return"].tolist()))
    assert set(by_k) == {1, 25} and np.all(table["eval_length"] == 200)
    assert by_k[25] > -300 and by_k[1] < by_k[25] - 300
    prov = manifest()[baseline_name(ENV)]["provenance"]
    assert prov["command"] == "python -m rlkit.imitation.bc Pendulum-v1 --episodes 1 25 --seeds 0 --n-steps 1500"
    assert prov["config"]["dataset_id"] == "rlkit/pendulum/expert-v0"
    assert "25 expert episodes" in capsys.readouterr().out
    # another dataset than the preset's is a variant, in a table of its own beside the preset's baseline
    with pytest.raises(SystemExit):
        main([ENV, "--dataset-id", "rlkit/pendulum/expert-v0"])
    assert "--dataset-id needs --variant" in capsys.readouterr().err
    with use_reference_answers():
        assert main([ENV, "--episodes", "25", "--seeds", "0", "--n-steps", "100", "--dataset-id",
                     "rlkit/pendulum/expert-v0", "--variant", "other"]) == 0
    assert baseline_name(ENV, "other") == f"imitation/bc-other_{ENV}.csv" != baseline_name(ENV)
    assert manifest()[baseline_name(ENV, "other")]["provenance"]["command"].endswith(
        "--dataset-id rlkit/pendulum/expert-v0 --variant other")
    assert len(load_curve(baseline_name(ENV))["eval_return"]) == 2  # the preset's table is untouched


# (dataset, env, its episodes' length when none ends early, the return above which it is an expert: a random
# policy scores about -1,200 on Pendulum, -280 on HalfCheetah and -20 on Hopper (D4RL); the algorithm that made it)
SHIPPED = [("rlkit/pendulum/expert-v0", "Pendulum-v1", 200, -200.0, "td3"),
           ("rlkit/halfcheetah/expert-v0", "HalfCheetah-v5", 1000, 4_000.0, "td3"),
           ("rlkit/hopper/expert-v0", "Hopper-v5", 1000, 2_000.0, "ppo"),
           ("rlkit/hopper/expert-v1", "Hopper-v5", 1000, 3_000.0, "td3")]


@pytest.mark.parametrize(("dataset_id", "env_id", "length", "expert_above", "algorithm"), SHIPPED)
def test_rlkits_expert_datasets_load_and_match_their_provenance(dataset_id, env_id, length, expert_above, algorithm):
    from rlkit.imitation.demos import find_dataset, minari_dir
    from rlkit.imitation.experts import EXPERTS

    root = find_dataset(dataset_id, minari_dir())  # shipped in data/: missing is a failure
    demos = load_demos(dataset_id, env_id, path=root)  # checksums verified against MANIFEST.json
    assert demos.n_episodes == 25 and len(demos) == int(demos.episode_lengths.sum()) <= 25 * length
    assert demos.mean_return == pytest.approx(demos.metadata["mean_return"], rel=1e-9)
    assert demos.mean_return > expert_above
    meta = json.loads((root / dataset_id / "data/metadata.json").read_text())
    assert meta["total_steps"] == len(demos) and meta["rlkit"]["policy"]["algorithm"] == algorithm
    assert EXPERTS[(algorithm, env_id)]["dataset_id"] == dataset_id  # and the command that remakes it


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "HalfCheetah-v5", "Hopper-v5"])
def test_each_gail_preset_names_a_shipped_dataset_of_its_env(env_id):
    from rlkit.trainers import preset

    cfg = preset("gail", env_id)
    assert cfg.dataset_id in {d for d, e, *_ in SHIPPED if e == env_id}
    assert load_demos(cfg.dataset_id, env_id).n_episodes >= cfg.expert_episodes
