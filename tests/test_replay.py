"""rlkit.offpolicy replay storage: ring buffer, n-step adder and prioritized replay against brute force."""

import io
import math

import numpy as np
import pytest
import torch

from rlkit.offpolicy.nstep import NStepAdder
from rlkit.offpolicy.prioritized import PrioritizedReplayBuffer, SumTree
from rlkit.offpolicy.replay import ReplayBatch, ReplayBuffer


def _rows(ids, obs_dim=3, act_dim=2):
    """Transitions whose every field encodes its id, so a stored or sampled row can be checked field by field."""
    ids = np.asarray(ids, dtype=np.float64)
    return {
        "obs": np.repeat(ids[:, None], obs_dim, axis=1),
        "action": np.repeat(-ids[:, None], act_dim, axis=1),
        "reward": ids * 0.5,
        "next_obs": np.repeat(ids[:, None] + 1000.0, obs_dim, axis=1),
        "terminated": (ids.astype(np.int64) % 3 == 0),
        "discount": 0.9 ** (1 + ids.astype(np.int64) % 4),
    }


def _filled(capacity, n_items, cls=ReplayBuffer, **kw):
    buf = cls(capacity, 3, 2, **kw)
    buf.add(**_rows(np.arange(n_items)))
    return buf


def _chi2(counts, expected):
    return float(((counts - expected) ** 2 / expected).sum())


def _chi2_bound(df):
    """A loose upper bound (about 5 sigma) for a chi-square statistic with df degrees of freedom."""
    return df + 5.0 * math.sqrt(2.0 * df)


def _roundtrip(state):
    """``state`` through torch.save / torch.load(weights_only=True), as a checkpoint stores it."""
    f = io.BytesIO()
    torch.save(state, f)
    f.seek(0)
    return torch.load(f, weights_only=True)


# ---------------------------------------------------------------- ReplayBuffer


def test_ring_wraparound_keeps_the_last_capacity_items_in_order():
    cap = 7
    buf = ReplayBuffer(cap, 3, 2)
    seen = []
    next_id = 0
    for n in (3, 4, 5, 1, 10, 2, 0, 6):  # batches smaller than, equal to and larger than the capacity
        ids = np.arange(next_id, next_id + n)
        next_id += n
        rows = buf.add(**_rows(ids))
        seen.extend(ids.tolist())
        assert len(rows) == min(n, cap)
        np.testing.assert_array_equal(buf.obs[rows, 0], ids[len(ids) - len(rows) :])  # add returns the rows written
        assert len(buf) == min(len(seen), cap)
        assert buf.full == (len(seen) >= cap)
        oldest = buf.pos if buf.full else 0
        chronological = (oldest + np.arange(len(buf))) % cap
        expected = np.asarray(seen[-cap:], dtype=np.float64)
        np.testing.assert_array_equal(buf.obs[chronological, 0], expected)
        np.testing.assert_array_equal(buf.next_obs[chronological, 0], expected + 1000)
        np.testing.assert_array_equal(buf.action[chronological, 1], -expected)
        np.testing.assert_array_equal(buf.terminated[chronological], expected.astype(int) % 3 == 0)
    assert buf.capacity == cap and len(seen) == 31


def test_add_stores_dtypes_and_scalar_discount():
    buf = ReplayBuffer(5, (2, 2), (), obs_dtype=np.uint8)
    obs = np.arange(12, dtype=np.float64).reshape(3, 2, 2)
    buf.add(obs, np.array([0.5, 1.5, 2.5]), [1.0, 2.0, 3.0], obs + 1, [0.0, 1.0, 0.0], 0.99)
    assert buf.obs.dtype == np.uint8 and buf.action.dtype == np.float32
    assert buf.terminated.dtype == bool and buf.discount.dtype == np.float32
    np.testing.assert_array_equal(buf.discount[:3], np.float32(0.99))
    np.testing.assert_array_equal(buf.terminated[:3], [False, True, False])
    batch = buf.sample(3, np.random.default_rng(0))
    assert batch.obs.dtype == torch.float32 and batch.obs.shape == (3, 2, 2) and batch.action.shape == (3,)
    np.testing.assert_array_equal(batch.obs.numpy(), obs[batch.indices].astype(np.uint8))


def test_sample_rows_are_whole_transitions_as_float32_tensors():
    buf = _filled(50, 37)
    batch = buf.sample(32, np.random.default_rng(1))
    assert isinstance(batch, ReplayBatch) and len(batch) == 32
    assert batch.indices.dtype == np.int64 and batch.indices.max() < 37
    for name in ("obs", "action", "reward", "next_obs", "terminated", "discount", "weights"):
        assert getattr(batch, name).dtype == torch.float32, name
    ids = batch.indices.astype(np.float64)
    expected = _rows(ids)
    np.testing.assert_array_equal(batch.obs.numpy()[:, 0], ids)
    np.testing.assert_array_equal(batch.action.numpy()[:, 0], -ids)
    np.testing.assert_allclose(batch.reward.numpy(), expected["reward"])
    np.testing.assert_array_equal(batch.next_obs.numpy()[:, 2], ids + 1000)
    np.testing.assert_array_equal(batch.terminated.numpy(), expected["terminated"].astype(np.float32))
    np.testing.assert_allclose(batch.discount.numpy(), expected["discount"], rtol=1e-6)
    np.testing.assert_array_equal(batch.weights.numpy(), np.ones(32))
    assert set(np.unique(batch.terminated.numpy())) <= {0.0, 1.0}
    moved = batch.to("cpu")
    assert torch.equal(moved.obs, batch.obs) and moved.indices is batch.indices


def test_uniform_sampling_frequencies_cover_only_the_stored_items():
    buf = _filled(40, 26)  # 26 of 40 rows filled: the 14 empty ones must never be drawn
    rng = np.random.default_rng(2)
    idx = np.concatenate([buf.sample(26, rng).indices for _ in range(2000)])
    counts = np.bincount(idx, minlength=40)
    assert counts[26:].sum() == 0
    assert _chi2(counts[:26], np.full(26, len(idx) / 26)) < _chi2_bound(25)
    buf.add(**_rows(np.arange(26, 70)))  # wrapped: all 40 rows are live
    idx = np.concatenate([buf.sample(40, rng).indices for _ in range(1300)])
    counts = np.bincount(idx, minlength=40)
    assert _chi2(counts, np.full(40, len(idx) / 40)) < _chi2_bound(39)


@pytest.mark.parametrize("n_items", [9, 30])  # partly filled, and wrapped around
def test_state_dict_round_trip_samples_identically(n_items):
    buf = _filled(16, n_items)
    state = _roundtrip(buf.state_dict())
    for key, value in state.items():
        assert isinstance(value, (torch.Tensor, int)), key
        if isinstance(value, torch.Tensor):
            assert len(value) == len(buf), key  # only the filled part
    restored = ReplayBuffer(16, 3, 2)
    restored.load_state_dict(state)
    assert (len(restored), restored.pos, restored.full) == (len(buf), buf.pos, buf.full)
    a, b = buf.sample(9, np.random.default_rng(3)), restored.sample(9, np.random.default_rng(3))
    np.testing.assert_array_equal(a.indices, b.indices)
    for name in ("obs", "action", "reward", "next_obs", "terminated", "discount"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    more = _rows(np.arange(100, 105))  # and both go on writing to the same rows
    np.testing.assert_array_equal(buf.add(**more), restored.add(**more))
    np.testing.assert_array_equal(buf.obs, restored.obs)


def test_state_dict_is_a_snapshot_and_checks_the_target():
    buf = _filled(8, 5)
    state = buf.state_dict()
    buf.add(**_rows([50, 51]))
    assert state["obs"][:, 0].tolist() == [0, 1, 2, 3, 4] and state["size"] == 5
    with pytest.raises(ValueError, match="capacity 8, this one 9"):
        ReplayBuffer(9, 3, 2).load_state_dict(state)
    with pytest.raises(ValueError, match="obs_shape"):
        ReplayBuffer(8, 4, 2).load_state_dict(state)


def test_clear_errors():
    with pytest.raises(ValueError, match="capacity must be at least 1"):
        ReplayBuffer(0, 3, 2)
    buf = _filled(300, 12)
    with pytest.raises(
        RuntimeError, match=r"holds 12 transitions and a batch needs 256.*learning_starts >= batch_size"
    ):
        buf.sample(256, np.random.default_rng(0))
    rows = _rows([1, 2])
    with pytest.raises(ValueError, match=r"obs has shape \(2, 4\).*\(n, \*\(3,\)\)"):
        buf.add(**{**rows, "obs": np.zeros((2, 4))})
    with pytest.raises(ValueError, match=r"single transition pass obs\[None\]"):
        buf.add(**{**rows, "obs": np.zeros(3)})
    with pytest.raises(ValueError, match=r"action has shape \(2, 3\), expected \(2, 2\)"):
        buf.add(**{**rows, "action": np.zeros((2, 3))})
    with pytest.raises(ValueError, match=r"reward has shape \(3,\), expected \(2,\)"):
        buf.add(**{**rows, "reward": np.zeros(3)})
    with pytest.raises(ValueError, match=r"NaN reward from the env at row 1.*check the env / reward function"):
        buf.add(**{**rows, "reward": np.array([0.0, np.nan])})
    with pytest.raises(ValueError, match=r"inf obs from the env at row 0.*check the env"):
        buf.add(**{**rows, "obs": np.array([[np.inf, 0, 0], [0, 0, 0]])})
    with pytest.raises(ValueError, match=r"NaN next_obs from the env at row 1"):
        buf.add(**{**rows, "next_obs": np.array([[0, 0, 0], [0, np.nan, 0]])})
    with pytest.raises(ValueError, match=r"terminated must be booleans or 0/1"):
        buf.add(**{**rows, "terminated": np.array([0.5, 0.0])})
    with pytest.raises(ValueError, match=r"discount must lie in \(0, 1\].*terminated=True"):
        buf.add(**{**rows, "discount": np.array([0.0, 0.9])})
    assert len(buf) == 12  # nothing of a rejected batch was written


# ---------------------------------------------------------------- NStepAdder


def _episode_streams(seed, num_envs, steps, max_len=8):
    """Per env, a stream of ``steps`` steps cut into episodes of random lengths 1..max_len, each ending
    terminated or truncated (the last one may be unfinished); a few steps are both (terminated wins)."""
    rng = np.random.default_rng(seed)
    streams = []
    for e in range(num_envs):
        term = np.zeros(steps, dtype=bool)
        trunc = np.zeros(steps, dtype=bool)
        t = 0
        while True:
            t += int(rng.integers(1, max_len + 1))
            if t > steps:
                break
            u = rng.random()
            term[t - 1], trunc[t - 1] = u < 0.5, u >= 0.45  # 5%: both
        ids = 10_000 * e + np.arange(steps)
        streams.append({"id": ids, "reward": rng.normal(size=steps), "term": term, "trunc": trunc})
    return streams


def _brute_nstep(stream, n, gamma):
    """The n-step transition of every step, by definition (dict: start id -> fields); unfinished
    episodes at the end of the stream end as truncations (flush)."""
    out = {}
    steps = len(stream["id"])
    ends = np.flatnonzero(stream["term"] | stream["trunc"]).tolist()
    if not ends or ends[-1] != steps - 1:
        ends.append(steps - 1)  # the flushed tail
    begin = 0
    for end in ends:
        terminated_ep = bool(stream["term"][end])
        for t in range(begin, end + 1):
            m = min(n, end - t + 1)
            last = t + m - 1
            ret = 0.0
            for k in range(m):
                ret += gamma**k * stream["reward"][t + k]
            out[int(stream["id"][t])] = {
                "reward": ret,
                "next_id": float(stream["id"][last]) + 0.5,  # next_obs of step `last`
                "terminated": terminated_ep and last == end,
                "discount": gamma**m,
                "m": m,
            }
        begin = end + 1
    return out


@pytest.mark.parametrize("n", [1, 3, 5])
def test_nstep_matches_brute_force_over_random_episodes(n):
    gamma, num_envs, steps = 0.9, 3, 120
    streams = _episode_streams(seed=n, num_envs=num_envs, steps=steps)
    adder = NStepAdder(n, gamma, num_envs, "reference")
    got = []
    for t in range(steps):
        ids = np.array([s["id"][t] for s in streams], dtype=np.float64)
        out = adder.add(
            obs=np.stack([ids, -ids], axis=1),
            action=ids[:, None] * 2,
            reward=np.array([s["reward"][t] for s in streams]),
            next_obs=np.stack([ids + 0.5, -ids], axis=1),
            terminated=np.array([s["term"][t] for s in streams]),
            truncated=np.array([s["trunc"][t] for s in streams]),
        )
        assert np.all(adder.pending < n)
        if out is not None:
            got.append(out)
    tail = adder.flush_as_truncated()
    if tail is not None:
        got.append(tail)
    assert adder.pending.sum() == 0 and adder.flush_as_truncated() is None
    merged = {k: np.concatenate([o[k] for o in got]) for k in got[0]}

    expected = {}
    for s in streams:
        expected.update(_brute_nstep(s, n, gamma))
    start_ids = merged["obs"][:, 0].astype(np.int64)
    assert len(start_ids) == num_envs * steps  # every step of every episode yields exactly one transition
    assert sorted(start_ids.tolist()) == sorted(expected)
    want = [expected[i] for i in start_ids]
    np.testing.assert_array_equal(merged["action"][:, 0], start_ids * 2)
    np.testing.assert_allclose(merged["reward"], [w["reward"] for w in want], rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(merged["next_obs"][:, 0], [w["next_id"] for w in want])
    np.testing.assert_array_equal(merged["terminated"], [w["terminated"] for w in want])
    np.testing.assert_allclose(merged["discount"], [w["discount"] for w in want], rtol=1e-6)
    assert merged["reward"].dtype == np.float32 and merged["discount"].dtype == np.float32
    assert merged["terminated"].dtype == bool
    # the cases under test really occur: short windows at terminations and at truncations, full windows
    ms = np.array([w["m"] for w in want])
    term = np.array([w["terminated"] for w in want])
    if n > 1:
        assert (term & (ms < n)).sum() > 5 and (~term & (ms < n)).sum() > 5 and (ms == n).sum() > 5
    assert term.sum() > 5


def test_nstep_hand_derived_window():
    gamma = 0.5
    adder = NStepAdder(3, gamma, 1, "reference")

    def step(i, r, term=False, trunc=False):
        return adder.add([[i]], [[i]], [r], [[i + 0.5]], [term], [trunc])

    assert step(0, 1.0) is None and step(1, 2.0) is None
    out = step(2, 4.0)  # window full: the transition of step 0
    assert out["reward"].tolist() == [1.0 + 0.5 * 2 + 0.25 * 4]  # 3
    assert out["next_obs"].tolist() == [[2.5]] and out["discount"].tolist() == [0.125]
    assert out["terminated"].tolist() == [False]
    out = step(3, 8.0, trunc=True)  # time limit: the windows of steps 1, 2, 3 end and bootstrap from s_4
    assert out["obs"].tolist() == [[1], [2], [3]]
    assert out["reward"].tolist() == [2 + 0.5 * 4 + 0.25 * 8, 4 + 0.5 * 8, 8.0]
    assert out["discount"].tolist() == [0.125, 0.25, 0.5]  # gamma^m, m = 3, 2, 1
    assert out["terminated"].tolist() == [False, False, False]
    assert out["next_obs"].tolist() == [[3.5]] * 3
    assert step(10, 1.0) is None
    out = step(11, 2.0, term=True, trunc=True)  # both flags: a termination
    assert out["reward"].tolist() == [2.0, 2.0] and out["terminated"].tolist() == [True, True]
    assert out["discount"].tolist() == [0.25, 0.5]
    assert step(20, 3.0) is None
    out = adder.flush_as_truncated()
    assert out["reward"].tolist() == [3.0] and out["terminated"].tolist() == [False]
    assert out["next_obs"].tolist() == [[20.5]] and out["discount"].tolist() == [0.5]


def test_nstep_n1_is_the_one_step_transition():
    rng = np.random.default_rng(5)
    adder = NStepAdder(1, 0.97, 4)
    for _ in range(30):
        obs, act, nxt = rng.normal(size=(4, 3)), rng.normal(size=(4, 2)), rng.normal(size=(4, 3))
        rew, term, trunc = rng.normal(size=4), rng.random(4) < 0.2, rng.random(4) < 0.2
        out = adder.add(obs, act, rew, nxt, term, trunc)
        np.testing.assert_array_equal(out["obs"], obs)
        np.testing.assert_array_equal(out["action"], act)
        np.testing.assert_array_equal(out["next_obs"], nxt)
        np.testing.assert_array_equal(out["reward"], rew.astype(np.float32))
        np.testing.assert_array_equal(out["terminated"], term)
        np.testing.assert_array_equal(out["discount"], np.full(4, 0.97, dtype=np.float32))
    assert adder.flush_as_truncated() is None


def test_nstep_output_feeds_the_replay():
    adder, buf = NStepAdder(3, 0.99, 2, "reference"), ReplayBuffer(32, 3, 2)
    rng = np.random.default_rng(6)
    for t in range(10):
        out = adder.add(
            rng.normal(size=(2, 3)),
            rng.normal(size=(2, 2)),
            rng.normal(size=2),
            rng.normal(size=(2, 3)),
            np.array([t == 6, False]),
            np.array([False, t == 8]),
        )
        if out is not None:
            buf.add(**out)
    buf.add(**adder.flush_as_truncated())
    assert len(buf) == 20
    m = np.log(buf.discount[:20].astype(np.float64)) / np.log(0.99)  # discount = gamma^m, m in {1, 2, 3}
    np.testing.assert_allclose(m, np.round(m), atol=1e-4)
    assert set(np.round(m).astype(int).tolist()) == {1, 2, 3}


def test_nstep_errors():
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        NStepAdder(0, 0.99, 2)
    for gamma in (0.0, 1.5, -0.1):
        with pytest.raises(ValueError, match=r"gamma must lie in \(0, 1\]"):
            NStepAdder(3, gamma, 2, "reference")
    NStepAdder(3, 1.0, 2, "reference")  # gamma = 1 is allowed
    adder = NStepAdder(3, 0.99, 2, "reference")
    ok = dict(
        obs=np.zeros((2, 3)),
        action=np.zeros((2, 1)),
        reward=np.zeros(2),
        next_obs=np.zeros((2, 3)),
        terminated=np.zeros(2, bool),
        truncated=np.zeros(2, bool),
    )
    with pytest.raises(ValueError, match=r"obs has shape \(3, 3\), expected \(2, \.\.\.\).*2-env"):
        adder.add(**{**ok, "obs": np.zeros((3, 3))})
    adder.add(**ok)
    with pytest.raises(ValueError, match=r"obs has shape \(2, 4\), expected \(2, 3\)"):
        adder.add(**{**ok, "obs": np.zeros((2, 4))})
    with pytest.raises(ValueError, match=r"reward has shape \(2, 1\), expected \(2,\)"):
        adder.add(**{**ok, "reward": np.zeros((2, 1))})
    with pytest.raises(ValueError, match=r"non-finite reward.*env 1.*reward function"):
        adder.add(**{**ok, "reward": np.array([0.0, np.nan])})
    assert adder.pending.tolist() == [1, 1]  # rejected steps are not stored


# ---------------------------------------------------------------- SumTree and PrioritizedReplayBuffer


@pytest.mark.parametrize("capacity", [1, 13, 64])
def test_sumtree_total_and_find_match_cumsum_searchsorted(capacity):
    rng = np.random.default_rng(capacity)
    tree = SumTree(capacity)
    leaves = np.zeros(capacity)
    for _ in range(20):
        idx = rng.integers(0, capacity, size=rng.integers(1, 2 * capacity + 1))  # with repeats
        val = rng.random(idx.size) * (rng.random(idx.size) > 0.2)  # some zeros
        tree.update(idx, val)
        for i, v in zip(idx, val):  # brute force: sequential assignment, the last value wins
            leaves[i] = v
        np.testing.assert_allclose(tree.total, leaves.sum(), rtol=1e-12)
        np.testing.assert_array_equal(tree[np.arange(capacity)], leaves)
        if leaves.sum() == 0:
            continue
        values = rng.random(200) * leaves.sum()
        expected = np.searchsorted(np.cumsum(leaves), values, side="right")
        np.testing.assert_array_equal(tree.find(values), expected)
        assert np.all(leaves[tree.find(values)] > 0)
    assert tree[0] == leaves[0]


def test_sumtree_edges():
    tree = SumTree(5)
    tree.update([0, 2, 4], [1.0, 0.0, 2.0])
    assert tree.find([0.0, 0.999, 1.0, 2.999]).tolist() == [0, 0, 4, 4]
    assert tree.find([3.0, 3.5]).tolist() == [4, 4]  # at / past the total: the last non-zero leaf, never padding
    with pytest.raises(ValueError, match="finite and >= 0"):
        tree.update([1], [-1.0])
    with pytest.raises(IndexError):
        tree.update([5], [1.0])


def _per_with_priorities(priorities, alpha=0.6, beta=0.4, eps=1e-6):
    buf = _filled(len(priorities) + 3, len(priorities), cls=PrioritizedReplayBuffer, importance_weights="reference",
                  alpha=alpha, beta=beta, eps=eps)
    buf.update_priorities(np.arange(len(priorities)), priorities)
    return buf


def test_per_sampling_frequencies_follow_p_alpha():
    pri = np.array([0.1, 0.5, 1.0, 2.0, 4.0, 0.0, 8.0, 0.3, 1.5, 3.0])
    alpha, eps = 0.6, 1e-6
    buf = _per_with_priorities(pri, alpha=alpha, eps=eps)
    rng = np.random.default_rng(7)
    idx = np.concatenate([buf.sample(10, rng).indices for _ in range(5000)])
    probs = (pri + eps) ** alpha / ((pri + eps) ** alpha).sum()  # P(i) = p_i^alpha / sum p^alpha
    counts = np.bincount(idx, minlength=len(pri) + 3)
    assert counts[len(pri) :].sum() == 0  # empty rows are never drawn
    live = probs > 1e-3  # the eps-only item has P ~ 1e-5: compare the others, and that it is rare
    assert _chi2(counts[: len(pri)][live], len(idx) * probs[live]) < _chi2_bound(live.sum() - 1)
    assert counts[5] <= 10
    np.testing.assert_allclose(counts[: len(pri)] / len(idx), probs, atol=0.01)


def test_per_importance_weights_match_the_formula():
    pri = np.array([0.2, 1.0, 3.0, 0.7, 5.0, 0.05])
    alpha, beta, eps = 0.7, 0.5, 1e-6
    buf = _per_with_priorities(pri, alpha=alpha, beta=beta, eps=eps)
    batch = buf.sample(6, np.random.default_rng(8))
    probs = (pri + eps) ** alpha / ((pri + eps) ** alpha).sum()
    w = (len(pri) * probs[batch.indices]) ** -beta  # w_i = (N P(i))^-beta
    np.testing.assert_allclose(batch.weights.numpy(), w / w.max(), rtol=1e-5)
    assert batch.weights.max().item() == pytest.approx(1.0) and batch.weights.min().item() < 0.9
    buf.beta = 0.0  # the annealed attribute is used by the next sample
    assert torch.all(buf.sample(6, np.random.default_rng(8)).weights == 1.0)
    buf.beta = 1.0
    b1 = buf.sample(6, np.random.default_rng(8))
    w1 = 1.0 / (len(pri) * probs[b1.indices])
    np.testing.assert_allclose(b1.weights.numpy(), w1 / w1.max(), rtol=1e-5)


def test_per_stratified_draws_one_per_segment():
    buf = _per_with_priorities(np.array([1.0, 1.0, 1.0, 1.0]), alpha=1.0)
    for seed in range(5):  # equal mass, 4 segments: each leaf exactly once per batch of 4
        assert sorted(buf.sample(4, np.random.default_rng(seed)).indices.tolist()) == [0, 1, 2, 3]


def test_new_items_enter_at_max_priority():
    alpha, eps = 0.6, 1e-6
    buf = _filled(10, 3, cls=PrioritizedReplayBuffer, importance_weights="reference", alpha=alpha, eps=eps)
    np.testing.assert_array_equal(buf.tree[np.arange(3)], 1.0)  # max starts at 1.0
    buf.update_priorities([0, 1, 2], [0.1, 7.0, 0.2])
    assert buf.max_priority == pytest.approx(7.0 + eps)
    rows = buf.add(**_rows([3, 4]))
    np.testing.assert_allclose(buf.tree[rows], (7.0 + eps) ** alpha)
    buf.update_priorities([1], [0.5])  # lowering an item does not lower the max
    rows = buf.add(**_rows([5]))
    np.testing.assert_allclose(buf.tree[rows], (7.0 + eps) ** alpha)
    np.testing.assert_allclose(buf.tree[1], (0.5 + eps) ** alpha)
    buf.update_priorities(torch.tensor([2, 2]), torch.tensor([0.3, 0.9]))  # repeats: the last one wins
    np.testing.assert_allclose(buf.tree[2], (0.9 + eps) ** alpha)


def test_per_state_dict_round_trip():
    buf = _per_with_priorities(np.array([0.3, 2.0, 0.1, 9.0, 1.0]))
    buf.add(**_rows([5, 6, 7, 8, 9]))  # wraps (capacity 8)
    buf.update_priorities([6, 7], [4.0, 12.0])
    state = _roundtrip(buf.state_dict())
    assert all(isinstance(v, (torch.Tensor, int)) for v in state.values())
    restored = PrioritizedReplayBuffer(8, 3, 2, importance_weights="reference")
    restored.load_state_dict(state)
    assert restored.max_priority == buf.max_priority
    np.testing.assert_array_equal(restored.tree.tree, buf.tree.tree)
    a, b = buf.sample(8, np.random.default_rng(9)), restored.sample(8, np.random.default_rng(9))
    np.testing.assert_array_equal(a.indices, b.indices)
    assert torch.equal(a.weights, b.weights) and torch.equal(a.obs, b.obs)
    with pytest.raises(ValueError, match=r"alpha=0\.6, this one alpha=0\.5"):
        PrioritizedReplayBuffer(8, 3, 2, alpha=0.5, importance_weights="reference").load_state_dict(state)


def test_per_errors():
    with pytest.raises(ValueError, match="alpha must be >= 0"):
        PrioritizedReplayBuffer(8, 3, 2, alpha=-0.1)
    for beta in (-0.1, 1.5):
        with pytest.raises(ValueError, match=r"beta must lie in \[0, 1\]"):
            PrioritizedReplayBuffer(8, 3, 2, beta=beta)
    buf = _filled(8, 4, cls=PrioritizedReplayBuffer, importance_weights="reference")
    with pytest.raises(ValueError, match=r"beta must lie in \[0, 1\]"):
        buf.beta = 1.2
    with pytest.raises(ValueError, match=r"non-finite priorities.*check the loss"):
        buf.update_priorities([0, 1], [1.0, np.nan])
    with pytest.raises(ValueError, match=r"negative priorities.*TD error"):
        buf.update_priorities([0], [-0.5])
    with pytest.raises(ValueError, match="2 indices and 1 priorities"):
        buf.update_priorities([0, 1], [0.5])
    with pytest.raises(IndexError, match="4 stored transitions"):
        buf.update_priorities([5], [0.5])
    with pytest.raises(RuntimeError, match="holds 4 transitions and a batch needs 5"):
        buf.sample(5, np.random.default_rng(0))
