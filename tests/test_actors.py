"""rlkit.offpolicy.actors: D4PG's parallel actors as spawned processes and as Ray actors, on Pendulum-v1."""

from __future__ import annotations

import math
import os
import signal
import sys
import time

import numpy as np
import pytest
import torch

from rlkit.nets import DeterministicActor
from rlkit.offpolicy.actors import ActorPool, ActorSpec, Chunk, actor_seed

LOW, HIGH = np.array([-2.0], np.float32), np.array([2.0], np.float32)
EPISODE = 200  # Pendulum-v1's time limit
T = 50  # steps per chunk


def noisy_action(mu: torch.Tensor, sigma: float, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """The reference exploration, written here: clip(mu + sigma * eps * scale, low, high)."""
    scale = (high - low) / 2
    return torch.clamp(mu + sigma * torch.randn_like(mu) * scale, low, high)


def raising_noisy_action(mu: torch.Tensor, sigma: float, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """A student's bug."""
    raise ValueError("student bug: noisy_action got an unexpected sigma")


def make_net(seed: int = 0) -> DeterministicActor:
    torch.manual_seed(seed)
    return DeterministicActor(3, 1, (16,), HIGH.tolist())


def make_spec(noise: float = 0.1, fn=noisy_action, envs: int = 2) -> ActorSpec:
    return ActorSpec("Pendulum-v1", {}, envs, make_net().spec, noise, LOW, HIGH, fn, steps_per_chunk=T)


def collect_until(pool: ActorPool, done, limit_s: float = 15.0) -> list[Chunk]:
    """Chunks until ``done(chunks)``; a test failure (not a hang) after ``limit_s``."""
    chunks: list[Chunk] = []
    start = time.monotonic()
    while not done(chunks):
        assert time.monotonic() - start < limit_s, f"only {len(chunks)} chunks in {limit_s} s"
        chunks += pool.collect(max_wait_s=1.0)
    return chunks


def pendulum_successor(obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pendulum-v1's dynamics: the next angular velocity and the reward from obs [cos, sin, thdot] and torque."""
    th = np.arctan2(obs[..., 1].astype(np.float64), obs[..., 0])
    thdot, u = obs[..., 2].astype(np.float64), np.clip(action[..., 0].astype(np.float64), -2, 2)
    reward = -(((th + np.pi) % (2 * np.pi) - np.pi) ** 2 + 0.1 * thdot**2 + 0.001 * u**2)
    new_thdot = np.clip(thdot + (3 * 10.0 / 2 * np.sin(th) + 3.0 * u) * 0.05, -8, 8)
    return new_thdot, reward


def test_process_actors_hand_back_true_transitions_and_episode_returns():
    net = make_net(1)
    with ActorPool(make_spec(), num_actors=2, seed=3) as pool:
        pool.publish(net.state_dict(), None, random=False)
        chunks = collect_until(pool, lambda cs: all(sum(c.actor == a for c in cs) >= 5 for a in (0, 1)))
        assert pool.steps_collected == sum(c.reward.size for c in chunks)
    assert {c.actor for c in chunks} == {0, 1}
    for c in chunks:
        assert c.obs.shape == c.next_obs.shape == (T, 2, 3) and c.obs.dtype == np.float32
        assert c.action.shape == (T, 2, 1) and c.reward.shape == c.terminated.shape == c.truncated.shape == (T, 2)
        assert c.terminated.dtype == bool and c.truncated.dtype == bool
        assert np.all(c.action >= LOW) and np.all(c.action <= HIGH)
        assert not c.terminated.any()  # Pendulum only truncates
    for actor in (0, 1):
        mine = [c for c in chunks if c.actor == actor]
        obs, nxt = np.concatenate([c.obs for c in mine]), np.concatenate([c.next_obs for c in mine])
        act, rew = np.concatenate([c.action for c in mine]), np.concatenate([c.reward for c in mine])
        trunc = np.concatenate([c.truncated for c in mine])
        steps = len(obs)
        # both sub-envs start together, so they truncate together every 200 steps
        ends = np.flatnonzero(trunc[:, 0])
        np.testing.assert_array_equal(ends, np.arange(EPISODE - 1, steps, EPISODE))
        np.testing.assert_array_equal(trunc[:, 0], trunc[:, 1])
        # next_obs is the obs of the following step, except at a truncation, where the next obs is a reset one
        cont = ~trunc[:-1]
        np.testing.assert_array_equal(nxt[:-1][cont], obs[1:][cont])
        assert np.all(np.abs(nxt[:-1][~cont] - obs[1:][~cont]).max(axis=-1) > 1e-3)
        # ... and next_obs is always the true successor (also at a truncation: the final obs, not the reset one)
        new_thdot, reward = pendulum_successor(obs, act)
        np.testing.assert_allclose(nxt[..., 2], new_thdot, atol=1e-4)
        np.testing.assert_allclose(rew, reward, atol=1e-4)
        # the first episode of each sub-env: its reported return is the sum of its rewards
        first = next(c for c in mine if c.episodes)
        assert [n for _, n in first.episodes] == [EPISODE, EPISODE]
        np.testing.assert_allclose([r for r, _ in first.episodes], rew[:EPISODE].sum(axis=0), rtol=1e-4)
        assert sum(len(c.episodes) for c in mine) == 2 * len(ends)
    # the two actors run on different seeds: different starts
    assert not np.allclose(chunks[0].obs[0], next(c for c in chunks if c.actor != chunks[0].actor).obs[0])


def test_publish_changes_the_actions_normalizer_included():
    net = make_net(2)
    mean, var = np.array([0.1, -0.2, 0.5]), np.array([0.5, 2.0, 9.0])
    with ActorPool(make_spec(noise=0.0, envs=1), num_actors=1, seed=0, queue_chunks=2) as pool:
        pool.publish(net.state_dict(), (mean, var), random=False)
        v1 = [c for c in collect_until(pool, lambda cs: any(c.version == 1 for c in cs)) if c.version == 1]
        const = make_net(3)
        with torch.no_grad():
            for p in const.parameters():
                p.zero_()
            const.mu_net[-2].bias.fill_(math.atanh(0.6))  # mu = 2 * tanh(atanh(0.6)) = 1.2 whatever the obs
        pool.publish(const.state_dict(), None, random=False)
        chunks = collect_until(pool, lambda cs: sum(c.version == 2 for c in cs) >= 2)
        # back-pressure: a learner that stops collecting stops the actor (2 chunks in flight, not ~100 a second)
        time.sleep(1.0)
        assert len(pool.collect(max_wait_s=0)) <= 10
    versions = [c.version for c in chunks]
    assert versions == sorted(versions) and set(versions) <= {1, 2}
    # version 1: mu(normalized obs) exactly (noise 0)
    with torch.no_grad():
        z = np.clip((v1[0].obs[:, 0] - mean) / np.sqrt(var + 1e-8), -10, 10)
        expected = net(torch.as_tensor(z, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(v1[0].action[:, 0], expected, atol=1e-5)
    for c in chunks:
        if c.version == 2:
            np.testing.assert_allclose(c.action, 1.2, atol=1e-5)
        else:
            assert np.ptp(c.action) > 1e-3  # the random net's actions vary with the obs


def test_a_killed_actor_is_restarted_then_gives_up():
    with ActorPool(make_spec(envs=1), num_actors=1, seed=5, max_restarts=1, timeout_s=15.0) as pool:
        pool.publish(make_net().state_dict(), None, random=False)
        collect_until(pool, lambda cs: len(cs) > 0)
        first_pid = pool.pids()[0]
        os.kill(first_pid, signal.SIGKILL)
        start, restarted = time.monotonic(), []
        while not restarted:
            assert time.monotonic() - start < 5, "the kill was not noticed"
            pool.collect(max_wait_s=0.2)
            restarted = pool.restarted_since_last_collect()
        assert restarted == [0] and pool.restarts == {0: 1}
        assert pool.pids()[0] != first_pid
        after = collect_until(pool, lambda cs: len(cs) > 0)  # data keeps arriving from the new run
        assert after[0].actor == 0 and pool.restarted_since_last_collect() == []
        os.kill(pool.pids()[0], signal.SIGKILL)
        with pytest.raises(RuntimeError, match=r"actor 0 died \(exit code -9, SIGKILL.*max_restarts=1"):
            collect_until(pool, lambda cs: False)
    assert actor_seed(5, 0, 0) != actor_seed(5, 0, 1)  # the restarted run explored with a new seed


def test_an_actor_that_raises_reports_its_traceback_quickly():
    start = time.monotonic()
    with ActorPool(make_spec(fn=raising_noisy_action), num_actors=1, seed=0) as pool:
        pool.publish(make_net().state_dict(), None, random=False)
        with pytest.raises(RuntimeError, match="student bug: noisy_action got an unexpected sigma") as info:
            collect_until(pool, lambda cs: False)
        assert "actor 0 raised" in str(info.value) and "raising_noisy_action" in str(info.value)
        assert pool.restarts == {0: 0}
    assert time.monotonic() - start < 10


# ------------------------------------------------------------------ ray


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray for the module (its start-up is the slow part)."""
    import ray
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    yield ray
    ray.shutdown()


def test_ray_actor_collects_and_takes_published_weights(local_ray):
    const = make_net(4)
    with torch.no_grad():
        for p in const.parameters():
            p.zero_()
        const.mu_net[-2].bias.fill_(math.atanh(-0.25))  # mu = -0.5
    with ActorPool(make_spec(noise=0.0), num_actors=1, seed=0, engine="ray", timeout_s=30.0) as pool:
        pool.publish(const.state_dict(), None, random=False)
        chunks = collect_until(pool, lambda cs: sum(c.version == 1 for c in cs) >= 2, limit_s=19.0)
        assert pool.pids() == {0: None}
    assert local_ray.is_initialized()  # the pool used the Ray it found and left it running
    for c in chunks:
        assert c.actor == 0 and c.obs.shape == c.next_obs.shape == (T, 2, 3) and c.action.shape == (T, 2, 1)
        assert c.reward.shape == c.truncated.shape == (T, 2)
        assert np.all(c.action >= LOW) and np.all(c.action <= HIGH)
        if c.version == 1:
            np.testing.assert_allclose(c.action, -0.5, atol=1e-5)


def test_ray_missing_is_a_clear_import_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    with pytest.raises(ImportError, match=r"pip install 'rlkit\[ray\]' \(or ray==2\.61\.0\)"):
        ActorPool(make_spec(), num_actors=1, seed=0, engine="ray")


def test_ray_bad_address_is_a_quick_connection_error():
    import ray  # noqa: F401  (ray is in requirements.lock: CI tests the engine)
    start = time.monotonic()
    with pytest.raises(ConnectionError, match=r"127\.0\.0\.1:1.*ray start --head"):
        ActorPool(make_spec(), num_actors=1, seed=0, engine="ray", address="127.0.0.1:1")
    assert time.monotonic() - start < 20
