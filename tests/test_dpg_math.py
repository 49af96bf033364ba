"""rlkit.answer_key.dpg_math: every target against an explicit loop, the C51 projection against a brute-force
per-atom one, the losses against torch's own and against the gradient they must produce."""

import copy
import math

import numpy as np
import pytest
import torch
from torch import nn

from rlkit.answer_key import dpg_math
from rlkit.answer_key.dpg_math import (
    actor_loss,
    categorical_critic_loss,
    critic_target,
    noisy_action,
    polyak_update,
    projected_distribution,
    smoothed_target_action,
    td3_target,
)
from rlkit.offpolicy.d4pg import categorical_support, support_bounds
from rlkit.offpolicy.functions import NOTEBOOK, TRAINER_FUNCTIONS, checked_target, resolve_functions

B = 64


def _close(actual, expected, rtol=1e-6, atol=1e-6):
    """np.testing.assert_allclose on tensors (torch.testing's first call imports torch._dynamo: ~1 s)."""
    np.testing.assert_allclose(torch.as_tensor(actual).detach().numpy(), torch.as_tensor(expected).detach().numpy(),
                               rtol=rtol, atol=atol)


def _batch(seed: int, p_term: float = 0.3):
    g = torch.Generator().manual_seed(seed)
    reward = torch.randn(B, generator=g, dtype=torch.float64)
    terminated = (torch.rand(B, generator=g) < p_term).to(torch.float64)
    steps = torch.randint(1, 6, (B,), generator=g)  # an n-step transition of m <= 5 steps carries gamma^m
    assert 5 < terminated.sum() < B - 5  # both kinds of row occur
    return g, reward, terminated, 0.97 ** steps.to(torch.float64)


# --- critic targets -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("per_sample_gamma", [False, True])
def test_critic_and_td3_targets_match_an_explicit_loop(per_sample_gamma):
    g, reward, terminated, gammas = _batch(0)
    q1 = torch.randn(B, generator=g, dtype=torch.float64, requires_grad=True)
    q2 = torch.randn(B, generator=g, dtype=torch.float64, requires_grad=True)
    gamma = gammas if per_sample_gamma else 0.99
    y = critic_target(reward, terminated, q1, gamma)
    y3 = td3_target(reward, terminated, q1, q2, gamma)
    for i in range(B):
        gi = float(gammas[i]) if per_sample_gamma else 0.99
        boot = 0.0 if terminated[i] else 1.0
        a, b = float(q1[i].detach()), float(q2[i].detach())
        smaller = a if a < b else b
        assert math.isclose(float(y[i]), float(reward[i]) + gi * boot * a, abs_tol=1e-12)
        assert math.isclose(float(y3[i]), float(reward[i]) + gi * boot * smaller, abs_tol=1e-12)
    assert y.shape == y3.shape == (B,)
    assert not y.requires_grad and not y3.requires_grad  # a target carries no gradient
    # bool flags work the same as 0/1 floats
    assert torch.equal(critic_target(reward, terminated.bool(), q1, gamma), y)


# --- actions --------------------------------------------------------------------------------------------------

LOW = torch.tensor([-1.0, -2.0, 0.0])
HIGH = torch.tensor([1.0, 2.0, 3.0])
SCALE = (HIGH - LOW) / 2


def test_noisy_action_stays_within_bounds_and_has_std_sigma_times_scale():
    torch.manual_seed(0)
    edge = HIGH.expand(4000, 3).clone()  # on the bound, with large noise: half the samples must be clipped
    out = noisy_action(edge, 2.0, LOW, HIGH)
    assert bool(((out >= LOW) & (out <= HIGH)).all())
    assert bool((out == HIGH).float().mean() > 0.4)
    center = ((LOW + HIGH) / 2).expand(20000, 3).clone()  # far from the bounds: nothing is clipped
    out = noisy_action(center, 0.1, LOW, HIGH)
    std = (out - center).std(0)
    _close(std, 0.1 * SCALE, rtol=0.03, atol=0.0)
    _close((out - center).mean(0), torch.zeros(3), rtol=0.0, atol=0.01)
    # float bounds: the same scale in every dimension
    out = noisy_action(torch.zeros(20000, 2), 0.2, -3.0, 3.0)
    _close(out.std(0), torch.full((2,), 0.6), rtol=0.03, atol=0.0)


def test_smoothed_target_action_clips_the_noise_at_noise_clip_and_the_action_at_the_bounds():
    torch.manual_seed(1)
    center = ((LOW + HIGH) / 2).expand(20000, 3).clone()
    out = smoothed_target_action(center, 0.1, 10.0, LOW, HIGH)  # the clip far away: the noise's own std
    _close((out - center).std(0), 0.1 * SCALE, rtol=0.03, atol=0.0)
    out = smoothed_target_action(center, 1.0, 0.2, LOW, HIGH)  # the clip at 0.2 sigma: most noise is clipped
    dev = (out - center).abs()
    assert bool((dev <= 0.2 * SCALE + 1e-6).all())
    _close(dev.max(0).values, 0.2 * SCALE)  # the clip is reached, in units of the scale
    assert bool((dev > 0.2 * SCALE - 1e-6).float().mean() > 0.7)  # P(|N(0, 1)| > 0.2) ~ 0.84
    edge = LOW.expand(4000, 3).clone()
    out = smoothed_target_action(edge, 0.5, 0.5, LOW, HIGH)
    assert bool(((out >= LOW) & (out <= HIGH)).all()) and bool((out == LOW).any())


# --- Polyak averaging -----------------------------------------------------------------------------------------


def _net(seed: int) -> nn.Module:
    torch.manual_seed(seed)
    net = nn.Sequential(nn.Linear(4, 8), nn.BatchNorm1d(8), nn.ReLU(), nn.Linear(8, 2))
    net(torch.randn(16, 4))  # training mode: the BatchNorm statistics move away from their initial values
    return net


@pytest.mark.parametrize("tau", [0.0, 0.005, 0.3, 1.0])
def test_polyak_update_matches_the_formula_and_copies_buffers(tau):
    online, target = _net(0), _net(1)
    before = copy.deepcopy(target.state_dict())
    polyak_update(target, online, tau)
    online_state = online.state_dict()
    for (name, theta_t), (_, theta) in zip(target.named_parameters(), online.named_parameters()):
        expected = tau * theta.detach() + (1 - tau) * before[name]  # theta' <- tau theta + (1 - tau) theta'
        _close(theta_t.detach(), expected, rtol=1e-6, atol=1e-7)
        assert theta_t.grad_fn is None and theta_t.requires_grad  # still a leaf parameter
        if tau == 0.0:
            assert torch.equal(theta_t.detach(), before[name])
        if tau == 1.0:
            assert torch.equal(theta_t.detach(), theta.detach())
    for name, buf in target.named_buffers():
        assert torch.equal(buf, online_state[name])  # statistics are copied, not averaged
    assert not torch.equal(before["1.running_mean"], online_state["1.running_mean"])  # so the copy was a change


def test_polyak_update_refuses_nets_of_different_shapes():
    with pytest.raises(ValueError, match="deepcopy"):
        polyak_update(nn.Linear(2, 2), nn.Sequential(nn.Linear(2, 2), nn.Linear(2, 2)), 0.5)


# --- actor loss -----------------------------------------------------------------------------------------------


class _QCritic(nn.Module):
    def __init__(self):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(5, 16), nn.Tanh(), nn.Linear(16, 1))

    def forward(self, obs, act):
        return self.net(torch.cat([obs, act], -1)).squeeze(-1)


def test_actor_loss_gradient_reaches_the_actor_and_an_actor_step_raises_q_without_moving_the_critic():
    torch.manual_seed(0)
    actor, critic = nn.Sequential(nn.Linear(3, 2), nn.Tanh()), _QCritic()
    obs = torch.randn(128, 3)
    loss = actor_loss(actor, critic, obs)
    with torch.no_grad():
        q_before = critic(obs, actor(obs)).mean()
    assert math.isclose(float(loss.detach()), -float(q_before), rel_tol=1e-6)
    critic_before = copy.deepcopy(critic.state_dict())
    actor_before = copy.deepcopy(actor.state_dict())
    loss.backward()
    assert all(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in actor.parameters())
    assert all(p.grad is not None for p in critic.parameters())  # the gradient reaches the critic too ...
    with torch.no_grad():  # ... so the trainer steps an optimizer over the actor only: plain SGD, written out
        for p in actor.parameters():  # (torch.optim's first optimizer imports torch._dynamo: ~1 s)
            p -= 0.05 * p.grad
    for name, value in critic.state_dict().items():
        assert torch.equal(value, critic_before[name])
    assert any(not torch.equal(v, actor_before[k]) for k, v in actor.state_dict().items())
    with torch.no_grad():
        assert critic(obs, actor(obs)).mean() > q_before  # gradient *ascent* on Q: the sign is right


# --- the categorical projection -------------------------------------------------------------------------------


def _project_brute(probs, reward, terminated, discount, support):
    """Per sample, per atom: move p_j to Tz_j = clip(r + discount (1 - term) z_j), split it between the two atoms
    that bracket Tz_j in proportion to closeness (all of it to an atom that Tz_j hits exactly); float64."""
    probs, support = np.asarray(probs, np.float64), np.asarray(support, np.float64)
    reward, terminated = np.asarray(reward, np.float64), np.asarray(terminated, np.float64)
    discount = np.broadcast_to(np.asarray(discount, np.float64), reward.shape)
    out = np.zeros_like(probs)
    v_min, v_max, k = support[0], support[-1], len(support)
    for b in range(probs.shape[0]):
        for j in range(k):
            tz = reward[b] + discount[b] * (1.0 - terminated[b]) * support[j]
            tz = min(max(tz, v_min), v_max)
            hit = [i for i in range(k) if support[i] == tz]
            if hit:
                out[b, hit[0]] += probs[b, j]
                continue
            i = max(i for i in range(k) if support[i] < tz)  # the bracket z_i < Tz < z_{i+1}
            frac = (tz - support[i]) / (support[i + 1] - support[i])
            out[b, i] += probs[b, j] * (1.0 - frac)
            out[b, i + 1] += probs[b, j] * frac
    return out


def _random_probs(g, rows, k, dtype=torch.float64):
    return torch.softmax(3.0 * torch.randn(rows, k, generator=g, dtype=dtype), -1)


@pytest.mark.parametrize("seed", range(4))
def test_projection_matches_a_brute_force_loop_on_random_supports(seed):
    g = torch.Generator().manual_seed(seed)
    k = [2, 5, 11, 51][seed]
    v_min = float(-20 * torch.rand(1, generator=g)) - 1.0
    v_max = v_min + 2.0 + float(30 * torch.rand(1, generator=g))
    support = categorical_support(v_min, v_max, k, dtype=torch.float64)
    rows = 32
    probs = _random_probs(g, rows, k)
    width = v_max - v_min
    reward = v_min + width * (1.6 * torch.rand(rows, generator=g, dtype=torch.float64) - 0.3)  # some outside
    terminated = (torch.rand(rows, generator=g) < 0.25).to(torch.float64)
    discount = 0.99 ** torch.randint(1, 6, (rows,), generator=g).to(torch.float64)
    out = projected_distribution(probs, reward, terminated, discount, support)
    expected = _project_brute(probs, reward, terminated, discount, support)
    np.testing.assert_allclose(out.numpy(), expected, rtol=0, atol=1e-10)
    # float32 in: float32 out, close to the float64 truth
    out32 = projected_distribution(probs.float(), reward.float(), terminated.float(), discount.float(), support.float())
    assert out32.dtype == torch.float32
    np.testing.assert_allclose(out32.numpy(), expected, rtol=0, atol=2e-5)
    # the cases under test occur: targets clipped at both ends, terminated rows
    targets = reward[:, None] + discount[:, None] * (1 - terminated[:, None]) * support
    assert bool((targets > v_max).any()) and bool((targets < v_min).any()) and terminated.sum() > 0
    assert bool((out >= 0).all())
    np.testing.assert_allclose(out.sum(-1).numpy(), 1.0, atol=1e-12)


def test_projection_keeps_all_mass_when_targets_land_exactly_on_atoms():
    """b = (Tz - v_min) / dz is an exact integer for every atom: the l == u case of the floor/ceil form."""
    g = torch.Generator().manual_seed(3)
    support = categorical_support(-10.0, 10.0, 21, dtype=torch.float64)  # dz = 1
    probs = _random_probs(g, 8, 21)
    reward = torch.tensor([0.0, 1.0, -2.0, 3.0, 5.0, -7.0, 12.0, 2.0], dtype=torch.float64)  # integers: on atoms
    terminated = torch.tensor([0, 0, 0, 0, 0, 0, 0, 1], dtype=torch.float64)
    out = projected_distribution(probs, reward, terminated, 1.0, support)
    np.testing.assert_allclose(out.sum(-1).numpy(), 1.0, atol=1e-12)  # no mass lost
    np.testing.assert_allclose(out.numpy(), _project_brute(probs, reward, terminated, 1.0, support), atol=1e-12)
    # r = 1, discount 1: the distribution moves one atom right, the top atom collects what falls off the end
    np.testing.assert_allclose(out[1, 1:-1].numpy(), probs[1, :-2].numpy(), atol=1e-12)
    assert math.isclose(float(out[1, 0]), 0.0, abs_tol=1e-15)
    assert math.isclose(float(out[1, -1]), float(probs[1, -2:].sum()), rel_tol=1e-12)
    # with float32 and an integer-valued support, the same
    out32 = projected_distribution(probs.float(), reward.float(), terminated.float(), 1.0, support.float())
    np.testing.assert_allclose(out32.sum(-1).numpy(), 1.0, atol=1e-6)


def test_projection_hand_computed_cases():
    support = torch.tensor([0.0, 1.0, 2.0])
    probs = torch.tensor([[1.0, 0.0, 0.0]] * 4 + [[0.2, 0.3, 0.5]])
    reward = torch.tensor([0.5, 1.0, 5.0, -3.0, 0.0])
    out = projected_distribution(probs, reward, torch.zeros(5), torch.tensor([1.0, 1.0, 1.0, 1.0, 0.5]), support)
    expected = torch.tensor([
        [0.5, 0.5, 0.0],  # Tz = 0.5: split halfway between atoms 0 and 1
        [0.0, 1.0, 0.0],  # Tz = 1 exactly
        [0.0, 0.0, 1.0],  # Tz = 5 > v_max: clipped to the top atom
        [1.0, 0.0, 0.0],  # Tz = -3 < v_min: clipped to the bottom atom
        [0.2 + 0.15, 0.15 + 0.5, 0.0],  # z * 0.5: 0 -> 0, 1 -> 0.5 (split), 2 -> 1
    ])
    _close(out, expected)


def test_projection_of_a_terminated_row_is_a_one_or_two_hot_at_the_reward():
    g = torch.Generator().manual_seed(5)
    support = categorical_support(-5.0, 5.0, 11, dtype=torch.float64)
    probs = _random_probs(g, 5, 11)
    reward = torch.tensor([1.25, -3.0, 7.0, -0.4, 4.9], dtype=torch.float64)
    out = projected_distribution(probs, reward, torch.ones(5), 0.99, support)
    for row, r in zip(out, reward.clamp(-5.0, 5.0)):
        assert int((row > 1e-12).sum()) <= 2
        assert math.isclose(float(row.sum()), 1.0, abs_tol=1e-12)
        assert math.isclose(float((row * support).sum()), float(r), abs_tol=1e-12)  # centred on clip(r)
    assert math.isclose(float(out[1, 2]), 1.0, rel_tol=1e-12)  # r on an atom: a one-hot
    assert math.isclose(float(out[2, -1]), 1.0, rel_tol=1e-12)  # r above v_max: a one-hot on the top atom
    _close(out[0, 6:8], torch.tensor([0.75, 0.25], dtype=torch.float64))


def test_projection_identity_mean_and_no_gradient():
    g = torch.Generator().manual_seed(11)
    support = categorical_support(-10.0, 10.0, 51, dtype=torch.float64)
    probs = _random_probs(g, 16, 51).requires_grad_(True)
    same = projected_distribution(probs, torch.zeros(16), torch.zeros(16), 1.0, support)
    _close(same, probs.detach(), rtol=0, atol=1e-12)  # r = 0, discount 1: the identity
    assert not same.requires_grad
    # nothing clipped (|r| <= 1, discount 0.5: |Tz| <= 6 < 10): the mean is r + discount E[z]
    reward = 2 * torch.rand(16, generator=g, dtype=torch.float64) - 1
    discount = 0.5 * torch.ones(16, dtype=torch.float64)
    out = projected_distribution(probs.detach(), reward, torch.zeros(16), discount, support)
    expected_mean = reward + discount * (probs.detach() * support).sum(-1)
    _close((out * support).sum(-1), expected_mean, rtol=0, atol=1e-10)


# --- the categorical critic loss and the support --------------------------------------------------------------


def test_categorical_critic_loss_is_per_sample_soft_cross_entropy():
    g = torch.Generator().manual_seed(2)
    logits = torch.randn(32, 51, generator=g, dtype=torch.float64, requires_grad=True)
    target = _random_probs(g, 32, 51).requires_grad_(True)
    loss = categorical_critic_loss(logits, target)
    assert loss.shape == (32,)  # per sample: PER's priorities; the caller takes the mean
    expected = torch.nn.functional.cross_entropy(logits, target.detach(), reduction="none")
    _close(loss, expected)
    loss.mean().backward()
    _close(logits.grad, (torch.softmax(logits, -1) - target).detach() / 32)  # d CE / d logits
    assert target.grad is None  # the target is a constant
    big = torch.tensor([[1000.0, -1000.0]], dtype=torch.float32)  # log-softmax, not log of clamped probabilities
    assert math.isclose(float(categorical_critic_loss(big, torch.tensor([[0.0, 1.0]]))[0]), 2000.0, rel_tol=1e-6)


def test_support_and_its_errors():
    z = categorical_support(-150.0, 150.0, 51)
    assert z.shape == (51,) and z.dtype == torch.float32
    assert float(z[0]) == -150.0 and float(z[-1]) == 150.0
    _close(z[1:] - z[:-1], torch.full((50,), 6.0), atol=1e-4)
    with pytest.raises(ValueError, match=r"must be below v_max.*swap them"):
        categorical_support(10.0, -10.0, 51)
    with pytest.raises(ValueError, match="must be below v_max"):
        categorical_support(1.0, 1.0, 51)
    with pytest.raises(ValueError, match=r"num_atoms must be a whole number >= 2.*51"):
        categorical_support(-1.0, 1.0, 1)
    with pytest.raises(ValueError, match="num_atoms"):
        categorical_support(-1.0, 1.0, 2.5)
    v_min, v_max = support_bounds(1.0, 0.99)
    assert math.isclose(v_max, 100.0) and v_min == -v_max  # acme's rule: r_max / (1 - gamma)
    assert math.isclose(support_bounds(2.0, 0.9, horizon=3)[1], 2.0 * (1 + 0.9 + 0.81))
    assert support_bounds(1.0, 1.0, horizon=10) == (-10.0, 10.0)
    with pytest.raises(ValueError, match="gamma must lie in"):
        support_bounds(1.0, 1.0)
    with pytest.raises(ValueError, match="r_max must be positive"):
        support_bounds(0.0, 0.99)


# --- what ships to students: resolve_functions and checked_target -----------------------------------------------


def test_resolve_functions_names_what_is_missing_and_where_it_is_written():
    with pytest.raises(TypeError) as info:
        resolve_functions("train_ddpg")
    message = str(info.value)
    for name in ("critic_target", "noisy_action", "polyak_update", "actor_loss"):
        assert f"{name}=<your function from 04_ddpg>" in message
    with pytest.raises(TypeError, match="projected_distribution=<your function from 05_d4pg>"):
        resolve_functions("train_d4pg")
    mine = lambda *a: None
    with pytest.raises(TypeError) as info:
        resolve_functions("train_td3", td3_target=mine, smoothed_target_action=None, actor_loss=mine)
    message = str(info.value)
    assert message == ("train_td3 needs the functions you write in the notebook; "
                       "pass smoothed_target_action=<your function from 04_ddpg>")
    # names passed are exactly what the trainer needs (no default added): a TD3 without smoothing
    fns = resolve_functions("train_td3", td3_target=mine, noisy_action=mine, polyak_update=mine, actor_loss=mine)
    assert list(fns) == ["td3_target", "noisy_action", "polyak_update", "actor_loss"]


def test_resolve_functions_takes_the_answer_key_with_the_switch_on(reference_answers):
    fns = resolve_functions("train_ddpg")
    assert set(fns) == set(TRAINER_FUNCTIONS["train_ddpg"])
    assert all(fn is getattr(dpg_math, name) for name, fn in fns.items())
    mine = lambda *a: None
    fns = resolve_functions("train_d4pg")
    assert fns["projected_distribution"] is projected_distribution and fns["categorical_critic_loss"] is (
        categorical_critic_loss)
    fns = resolve_functions("train_td3", actor_loss=mine, td3_target=None)
    assert fns == {"actor_loss": mine, "td3_target": td3_target}
    assert set(NOTEBOOK) <= set(dpg_math.__all__)  # every function a notebook asks for has a reference answer


def test_checked_target_converts_or_explains():
    y = checked_target(torch.arange(4, dtype=torch.float64), (4,))
    assert y.dtype == torch.float32 and y.shape == (4,)
    assert checked_target(np.ones(4), (4,), "td3_target").dtype == torch.float32
    with pytest.raises(TypeError, match="critic_target must return a torch tensor of shape \\(4,\\), got list"):
        checked_target([1.0, 2.0, 3.0, 4.0], (4,))
    with pytest.raises(ValueError, match=r"returned shape \(4, 1\); expected \(4,\) \(squeeze"):
        checked_target(torch.zeros(4, 1), (4,))
    with pytest.raises(ValueError, match=r"returned shape \(4, 4\); expected \(4,\)"):
        checked_target(torch.zeros(4, 4), (4,))
    with pytest.raises(ValueError, match="NaN or inf"):
        checked_target(torch.tensor([0.0, math.inf, 0.0, 0.0]), (4,))
    with pytest.raises(ValueError, match=r"detach it / compute under torch.no_grad\(\): the target must not carry"):
        checked_target(torch.zeros(4, requires_grad=True) * 2, (4,))
    probs = torch.full((3, 5), 0.2)
    assert torch.equal(checked_target(probs, (3, 5), "projected_distribution", probabilities=True), probs)
    lost = probs.clone()
    lost[1, 2] = 0.0
    with pytest.raises(ValueError, match=r"row 1 sums to 0\.8.*l == u"):
        checked_target(lost, (3, 5), "projected_distribution", probabilities=True)
    negative = probs.clone()
    negative[2, :2] = torch.tensor([-0.1, 0.5])
    with pytest.raises(ValueError, match="negative probabilities"):
        checked_target(negative, (3, 5), "projected_distribution", probabilities=True)


# --- n-step return and prioritized replay's weights (notebook 05) -----------------------------------------------


def _brute_n_step(rewards, terminated, truncated, gamma):
    """Walk each window step by step until its first end: R, gamma^m, terminated-at-the-end."""
    out = []
    for r, te, tr in zip(rewards.tolist(), terminated.tolist(), truncated.tolist()):
        total, m, done = 0.0, 0, False
        for k in range(len(r)):
            total += gamma**k * r[k]
            m = k + 1
            if te[k] or tr[k]:
                done = bool(te[k])
                break
        out.append((total, gamma**m, done))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_n_step_return_matches_a_step_by_step_walk_with_ends_inside_the_window(seed):
    from rlkit.answer_key.dpg_math import n_step_return

    g = torch.Generator().manual_seed(seed)
    m_rows, n, gamma = 200, 5, 0.97
    rewards = torch.randn(m_rows, n, generator=g)
    terminated = torch.rand(m_rows, n, generator=g) < 0.1  # ends anywhere, and junk flags after the first end
    truncated = torch.rand(m_rows, n, generator=g) < 0.1
    R, discount, done = n_step_return(rewards, terminated, truncated, gamma)
    want = _brute_n_step(rewards, terminated, truncated, gamma)
    _close(R, [w[0] for w in want], rtol=1e-5, atol=1e-5)
    _close(discount, [w[1] for w in want], rtol=1e-6)
    assert done.tolist() == [w[2] for w in want]
    ended = (terminated | truncated).any(1)
    assert 0 < int(ended.sum()) < m_rows and int(done.sum()) > 0  # every kind of window occurred


def test_n_step_return_hand_computed():
    from rlkit.answer_key.dpg_math import n_step_return

    r = torch.tensor([[1.0, 2.0, 4.0], [1.0, 2.0, 4.0], [1.0, 2.0, 4.0]])
    te = torch.tensor([[False, False, False], [False, True, False], [False, False, False]])
    tr = torch.tensor([[False, False, False], [False, False, False], [True, False, True]])
    R, discount, done = n_step_return(r, te, tr, 0.5)
    _close(R, [1 + 1 + 1, 1 + 1, 1])  # 1 + 0.5*2 + 0.25*4; cut after step 1 (terminated); after step 0 (truncated)
    _close(discount, [0.125, 0.25, 0.5])
    assert done.tolist() == [False, True, False]


def test_importance_weights_formula_max_one_and_beta_zero():
    from rlkit.answer_key.dpg_math import importance_weights

    p = torch.tensor([0.5, 0.25, 0.125, 0.125])
    w = importance_weights(p, 8, 1.0)
    _close(w, [0.25, 0.5, 1.0, 1.0])  # (8 P)^-1 = 1/4, 1/2, 1, 1; already max 1
    w = importance_weights(p, 100, 0.5)
    raw = (100 * p.double()) ** -0.5
    _close(w, raw / raw.max(), rtol=1e-6)
    _close(importance_weights(p, 100, 0.0), torch.ones(4))


def test_adder_and_per_buffer_refuse_malformed_student_functions():
    from rlkit.offpolicy.nstep import NStepAdder
    from rlkit.offpolicy.prioritized import PrioritizedReplayBuffer

    obs, act = np.zeros((1, 3)), np.zeros((1, 2))
    adder = NStepAdder(3, 0.9, 1, lambda r, te, tr, g: r.sum(1))  # forgets discount and done
    with pytest.raises(TypeError, match=r"n_step_return must return a tuple \(R, discount, done\)"):
        adder.add(obs, act, [1.0], obs, [True], [False])
    adder = NStepAdder(3, 0.9, 1, lambda r, te, tr, g: (r.sum(), torch.ones(len(r)), te.any(1)))
    with pytest.raises(ValueError, match=r"R of shape \(\); expected \(1,\)"):
        adder.add(obs, act, [1.0], obs, [True], [False])
    buf = PrioritizedReplayBuffer(8, 3, 2, importance_weights=lambda p, n, b: 2 * (n * p) ** -b)  # max is not 1
    buf.add(obs=np.zeros((4, 3)), action=np.zeros((4, 2)), reward=np.zeros(4), next_obs=np.zeros((4, 3)),
            terminated=np.zeros(4, bool), discount=np.full(4, 0.9))
    with pytest.raises(ValueError, match=r"outside \(0, 1\].*divide \(N P\(i\)\)\^-beta by its maximum"):
        buf.sample(4, np.random.default_rng(0))
