"""rlkit.answer_key.pg_math: every estimator against a brute-force sum, every loss against a hand derivation."""

import math

import numpy as np
import pytest
import torch

from rlkit.answer_key.pg_math import (
    clipped_surrogate_loss,
    discount_cumsum,
    gae_advantages,
    gae_targets,
    policy_gradient_loss,
    reinforce_targets,
    reward_to_go,
    value_loss,
)
from rlkit.buffers import RolloutBuffer
from rlkit.onpolicy.functions import checked_targets, resolve_functions
from rlkit.onpolicy.values import explained_variance, next_state_values

T, N = 13, 5


def _rollout(seed: int, p_term: float = 0.12, p_trunc: float = 0.1):
    """Random (T, N) rollout with terminations, truncations (never both on one step) and values."""
    rng = np.random.default_rng(seed)
    rewards = rng.normal(size=(T, N))
    values = rng.normal(size=(T, N))
    u = rng.random((T, N))
    terminated = (u < p_term).astype(np.float64)
    truncated = ((u >= p_term) & (u < p_term + p_trunc)).astype(np.float64)
    bootstrap = np.where(truncated > 0, rng.normal(size=(T, N)), 0.0)  # V(final_obs) on truncated steps
    last_values = rng.normal(size=N)
    assert terminated.sum() > 3 and truncated.sum() > 3  # the cases under test really occur
    return rewards, values, terminated, truncated, bootstrap, last_values


def _next_value_brute(values, terminated, truncated, bootstrap, last_values, t, n):
    """V(s_{t+1}) as the definition says: 0 after termination, V(final_obs) after truncation."""
    if terminated[t, n]:
        return 0.0
    if truncated[t, n]:
        return bootstrap[t, n]
    return last_values[n] if t == T - 1 else values[t + 1, n]


def _gae_brute(rewards, values, terminated, truncated, bootstrap, last_values, gamma, lam):
    """A_t = sum_{k=t}^{end of episode or batch} (gamma lam)^(k-t) delta_k, by a double loop."""
    adv = np.zeros((T, N))
    for n in range(N):
        for t in range(T):
            total = 0.0
            for k in range(t, T):
                nv = _next_value_brute(values, terminated, truncated, bootstrap, last_values, k, n)
                delta = rewards[k, n] + gamma * nv - values[k, n]
                total += (gamma * lam) ** (k - t) * delta
                if terminated[k, n] or truncated[k, n]:
                    break
            adv[t, n] = total
    return adv


def _discounted_return_brute(rewards, values, terminated, truncated, bootstrap, last_values, gamma):
    """sum_k gamma^(k-t) r_k up to the episode's end, plus gamma^(...) V at a truncation or the batch end."""
    ret = np.zeros((T, N))
    for n in range(N):
        for t in range(T):
            total, k = 0.0, t
            while True:
                total += gamma ** (k - t) * rewards[k, n]
                if terminated[k, n]:
                    break
                if truncated[k, n]:
                    total += gamma ** (k - t + 1) * bootstrap[k, n]
                    break
                if k == T - 1:
                    total += gamma ** (k - t + 1) * last_values[n]
                    break
                k += 1
            ret[t, n] = total
    return ret


def _gae(data, gamma, lam):
    rewards, values, terminated, truncated, bootstrap, last_values = data
    next_values = next_state_values(values, last_values, truncated, bootstrap)
    return gae_advantages(rewards, values, next_values, terminated, truncated, gamma, lam)


# -- returns and advantages ---------------------------------------------------------------------------


def test_discount_cumsum_matches_brute_force():
    x = np.random.default_rng(0).normal(size=(9, 3))
    expected = np.array([[sum(0.9 ** (k - t) * x[k, n] for k in range(t, 9)) for n in range(3)] for t in range(9)])
    np.testing.assert_allclose(discount_cumsum(x, 0.9), expected, rtol=1e-12)
    np.testing.assert_allclose(discount_cumsum([1.0, 1.0, 1.0], 0.5), [1.75, 1.5, 1.0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reward_to_go_matches_brute_force_and_restarts_at_episode_ends(seed):
    rewards, _, terminated, truncated, _, _ = _rollout(seed)
    dones = np.maximum(terminated, truncated)
    expected = np.zeros((T, N))
    for n in range(N):
        for t in range(T):
            k = t
            while True:
                expected[t, n] += 0.95 ** (k - t) * rewards[k, n]
                if dones[k, n] or k == T - 1:
                    break
                k += 1
    np.testing.assert_allclose(reward_to_go(rewards, dones, 0.95), expected, rtol=1e-5, atol=1e-5)
    # a single episode is discount_cumsum; bool dones work too
    np.testing.assert_allclose(
        reward_to_go(rewards[:, :1], np.zeros((T, 1), bool), 0.9), discount_cumsum(rewards[:, :1], 0.9), rtol=1e-5
    )


def test_next_state_values_by_hand():
    values = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    truncated = np.array([[0, 1], [0, 0], [1, 0]])
    bootstrap = np.array([[0.0, 20.0], [0.0, 0.0], [50.0, 0.0]])
    out = next_state_values(values, np.array([7.0, 8.0]), truncated, bootstrap)
    np.testing.assert_array_equal(out, [[3.0, 20.0], [5.0, 6.0], [50.0, 8.0]])


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize(("gamma", "lam"), [(0.99, 0.95), (0.9, 0.5), (0.97, 1.0), (0.99, 0.0)])
def test_gae_matches_brute_force_double_sum(seed, gamma, lam):
    data = _rollout(seed)
    adv, ret = _gae(data, gamma, lam)
    expected = _gae_brute(*data, gamma, lam)
    np.testing.assert_allclose(adv, expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, expected + data[1], rtol=1e-5, atol=1e-5)  # returns = A + V
    assert adv.shape == ret.shape == (T, N) and adv.dtype == np.float32


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gae_lambda_one_is_bootstrapped_discounted_return_minus_v(seed):
    data = _rollout(seed)
    _, ret = _gae(data, 0.97, 1.0)
    np.testing.assert_allclose(ret, _discounted_return_brute(*data, 0.97), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("seed", [0, 1])
def test_gae_lambda_zero_is_one_step_td_error(seed):
    rewards, values, terminated, truncated, bootstrap, last_values = data = _rollout(seed)
    adv, _ = _gae(data, 0.9, 0.0)
    for t in range(T):
        for n in range(N):
            nv = _next_value_brute(values, terminated, truncated, bootstrap, last_values, t, n)
            assert adv[t, n] == pytest.approx(rewards[t, n] + 0.9 * nv - values[t, n], abs=1e-5)


def test_truncation_bootstraps_and_termination_does_not():
    # one env, two steps: step 0 ends the episode, step 1 is a new one; only the flag differs.
    rewards, values = np.array([[1.0], [0.0]]), np.array([[0.0], [0.0]])
    boot = np.array([[10.0], [0.0]])
    trunc = np.array([[1.0], [0.0]])
    term = np.array([[1.0], [0.0]])
    nv = next_state_values(values, np.zeros(1), trunc, boot)
    adv_trunc, _ = gae_advantages(rewards, values, nv, np.zeros((2, 1)), trunc, 0.5, 1.0)
    adv_term, _ = gae_advantages(rewards, values, nv, term, np.zeros((2, 1)), 0.5, 1.0)
    assert adv_trunc[0, 0] == pytest.approx(1.0 + 0.5 * 10.0)  # r + gamma V(final_obs)
    assert adv_term[0, 0] == pytest.approx(1.0)  # the episode is over: no bootstrap


def test_accepts_torch_tensors():
    data = _rollout(0)
    adv_np, _ = _gae(data, 0.99, 0.95)
    adv_t, _ = _gae(tuple(torch.as_tensor(x) for x in data), 0.99, 0.95)
    np.testing.assert_array_equal(adv_np, adv_t)


# -- policy-gradient loss -----------------------------------------------------------------------------


def test_policy_gradient_loss_gradient_is_the_score_function_for_a_categorical_policy():
    torch.manual_seed(0)
    batch, n_actions = 64, 4
    logits = torch.randn(batch, n_actions, dtype=torch.float64, requires_grad=True)
    actions = torch.randint(0, n_actions, (batch,))
    weights = torch.randn(batch, dtype=torch.float64)
    log_prob = torch.log_softmax(logits, -1).gather(1, actions[:, None]).squeeze(1)
    policy_gradient_loss(log_prob, weights).backward()
    # d/dlogits [-1/B sum_i w_i log softmax(logits_i)[a_i]] = -w_i / B * (onehot(a_i) - softmax(logits_i))
    onehot = torch.nn.functional.one_hot(actions, n_actions).double()
    analytic = -(weights[:, None] / batch) * (onehot - torch.softmax(logits.detach(), -1))
    torch.testing.assert_close(logits.grad, analytic)


def test_policy_gradient_loss_gradient_matches_finite_differences_for_a_gaussian_mean():
    torch.manual_seed(1)
    actions, weights = torch.randn(32, 2, dtype=torch.float64), torch.randn(32, dtype=torch.float64)
    mu = torch.randn(2, dtype=torch.float64, requires_grad=True)

    def loss_of(m):
        log_prob = torch.distributions.Normal(m, 0.7).log_prob(actions).sum(-1)
        return policy_gradient_loss(log_prob, weights)

    loss_of(mu).backward()
    h, fd = 1e-6, torch.zeros(2, dtype=torch.float64)
    for j in range(2):
        e = torch.zeros(2, dtype=torch.float64)
        e[j] = h
        fd[j] = (loss_of(mu.detach() + e) - loss_of(mu.detach() - e)) / (2 * h)
    torch.testing.assert_close(mu.grad, fd, rtol=1e-6, atol=1e-8)


def test_policy_gradient_loss_treats_weights_as_constants():
    log_prob = torch.randn(5, requires_grad=True)
    weights = torch.randn(5, requires_grad=True)
    policy_gradient_loss(log_prob, weights).backward()
    assert weights.grad is None
    torch.testing.assert_close(log_prob.grad, -weights.detach() / 5)


# -- PPO clipped surrogate ----------------------------------------------------------------------------

EPS = 0.2


def _surrogate_case(ratio: float, advantage: float):
    log_prob = torch.tensor([math.log(ratio)], dtype=torch.float64, requires_grad=True)
    loss, kl, clip_frac = clipped_surrogate_loss(
        log_prob, torch.zeros(1, dtype=torch.float64), torch.tensor([advantage], dtype=torch.float64), EPS
    )
    loss.backward()
    return float(loss.detach()), float(log_prob.grad), float(clip_frac), kl


@pytest.mark.parametrize(
    ("ratio", "adv", "expected_loss", "clipped"),
    [
        (1.1, +1.0, -1.1, False),  # inside [1 - eps, 1 + eps]: plain ratio * A
        (0.9, -1.0, +0.9, False),
        (1.5, +1.0, -1.2, True),  # A > 0, ratio above 1 + eps: clipped to (1 + eps) A, no gradient
        (0.5, -1.0, +0.8, True),  # A < 0, ratio below 1 - eps: clipped to (1 - eps) A, no gradient
        (1.5, -1.0, +1.5, False),  # A < 0, ratio above 1 + eps: min picks the unclipped (worse) term
        (0.5, +1.0, -0.5, False),  # A > 0, ratio below 1 - eps: min picks the unclipped term
    ],
)
def test_clipped_surrogate_hand_cases(ratio, adv, expected_loss, clipped):
    loss, grad, clip_frac, _ = _surrogate_case(ratio, adv)
    assert loss == pytest.approx(expected_loss)
    # d loss / d log pi = -ratio * A when the unclipped term is active (d ratio / d log pi = ratio), else 0
    assert grad == pytest.approx(0.0 if clipped else -ratio * adv)
    assert clip_frac == (1.0 if abs(ratio - 1) > EPS else 0.0)  # outside the band, whichever term the min took


def test_clipped_surrogate_at_ratio_one_is_the_policy_gradient():
    torch.manual_seed(0)
    log_prob = torch.randn(16, requires_grad=True)
    adv = torch.randn(16)
    loss, kl, clip_frac = clipped_surrogate_loss(log_prob, log_prob.detach(), adv, EPS)
    loss.backward()
    torch.testing.assert_close(log_prob.grad, -adv / 16)  # = grad of -(log pi * A).mean() at pi = pi_old
    assert float(kl) == 0.0 and float(clip_frac) == 0.0
    assert not kl.requires_grad and not clip_frac.requires_grad


def test_approx_kl_is_close_to_the_true_kl_for_close_distributions():
    torch.manual_seed(0)
    old_logits = torch.randn(6, dtype=torch.float64)
    new_logits = old_logits + 0.1 * torch.randn(6, dtype=torch.float64)
    old, new = torch.distributions.Categorical(logits=old_logits), torch.distributions.Categorical(logits=new_logits)
    actions = old.sample((400_000,))  # a ~ pi_old, as in a rollout
    _, approx_kl, _ = clipped_surrogate_loss(new.log_prob(actions), old.log_prob(actions), torch.ones(1), EPS)
    true_kl = float(torch.distributions.kl_divergence(old, new))
    assert 1e-4 < true_kl < 0.05
    assert float(approx_kl) == pytest.approx(true_kl, rel=0.05)
    # k3 is never negative sample by sample: (r - 1) - log r >= 0
    log_ratio = new.log_prob(actions[:1000]) - old.log_prob(actions[:1000])
    assert torch.all((log_ratio.exp() - 1) - log_ratio >= 0)


# -- value loss and explained variance ----------------------------------------------------------------


def test_value_loss_unclipped_is_half_mse():
    v, r = torch.tensor([1.0, 2.0, 4.0]), torch.tensor([0.0, 2.0, 1.0])
    assert float(value_loss(v, r)) == pytest.approx(0.5 * (1 + 0 + 9) / 3)


def test_value_loss_clipped_takes_the_pessimistic_term():
    old = torch.tensor([0.0, 0.0, 0.0])
    v = torch.tensor([1.0, 1.0, 0.1], requires_grad=True)
    r = torch.tensor([2.0, -1.0, 0.0])
    loss = value_loss(v, r, old, clip_coef=0.2)
    # v_clip = [0.2, 0.2, 0.1]; per-sample max((v - r)^2, (v_clip - r)^2) = [max(1, 3.24), max(4, 1.44), 0.01]
    assert float(loss.detach()) == pytest.approx(0.5 * (3.24 + 4.0 + 0.01) / 3)
    loss.backward()
    # sample 0 uses the clipped term (flat in v outside the band): no gradient; sample 1 the unclipped one
    torch.testing.assert_close(v.grad, torch.tensor([0.0, (1.0 - -1.0) / 3, 0.1 / 3]))


def test_explained_variance():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert explained_variance(y, y) == pytest.approx(1.0)
    assert explained_variance(np.full(4, y.mean()), y) == pytest.approx(0.0)
    assert explained_variance(-y, y) < 0
    assert math.isnan(explained_variance(y, np.ones(4)))


def _buffer_from(seed: int) -> RolloutBuffer:
    rewards, values, terminated, truncated, bootstrap, last_values = _rollout(seed)
    buf = RolloutBuffer(T, N, (1,), ())
    for t in range(T):
        buf.add(np.zeros((N, 1)), np.zeros(N), np.zeros(N), rewards[t], values[t], terminated[t], truncated[t],
                bootstrap[t])
    buf.last_values[:] = last_values
    return buf


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_buffer_targets_reinforce_equals_gae_lambda_one(seed):
    """R - V with V(final_obs) folded into time-limit rewards is GAE(lambda=1): two derivations agree."""
    buf = _buffer_from(seed)
    adv_r, ret_r = reinforce_targets(buf, 0.97)
    adv_g, ret_g = gae_targets(buf, 0.97, 1.0)
    np.testing.assert_allclose(ret_r, ret_g, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(adv_r, adv_g, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret_g - adv_g, buf.values, atol=1e-5)


def test_resolve_functions_takes_the_reference_only_where_asked_and_rejects_non_callables(monkeypatch):
    from rlkit.resolve import use_reference_answers

    mine = lambda *a: None
    # the instructor's install has the answer key, and still a function left out is the student's error
    with pytest.raises(TypeError, match="pass advantages_and_returns=<your function from 02_policy_gradient / 03_ppo>"):
        resolve_functions("train_ppo", value_loss=mine, advantages_and_returns=None)
    instructor_message = _message(lambda: resolve_functions("train_ppo", clipped_surrogate_loss=None))
    # asked for: by name, or with the switch for everything left out
    fns = resolve_functions("train_ppo", value_loss=mine, advantages_and_returns="reference")
    assert fns["value_loss"] is mine and fns["advantages_and_returns"] is gae_targets
    with use_reference_answers():
        assert resolve_functions("train_ppo", advantages_and_returns=None)["advantages_and_returns"] is gae_targets
    with pytest.raises(TypeError, match="value_loss must be a function"):
        resolve_functions("train_ppo", value_loss=3)
    # without the instructor-only reference (the student release): the very same message
    monkeypatch.setattr("rlkit.onpolicy.functions.REFERENCE_MODULE", "rlkit.answer_key.not_shipped")
    assert _message(lambda: resolve_functions("train_ppo", clipped_surrogate_loss=None)) == instructor_message
    assert "pass clipped_surrogate_loss=<your function from 03_ppo>" in instructor_message
    with pytest.raises(TypeError, match="asks for the reference answers, and this install has none"):
        resolve_functions("train_ppo", clipped_surrogate_loss="reference")
    with use_reference_answers(), pytest.raises(TypeError, match="RLKIT_REFERENCE_ANSWERS is set, but this install"):
        resolve_functions("train_ppo", clipped_surrogate_loss=None)


def _message(call) -> str:
    with pytest.raises(TypeError) as info:
        call()
    return str(info.value)


def test_checked_targets_names_shape_and_type_errors():
    adv, ret = checked_targets((np.zeros((3, 2), np.float64), torch.zeros(3, 2)), (3, 2))
    assert adv.dtype == np.float32 and ret.dtype == np.float32
    with pytest.raises(TypeError, match="pair"):
        checked_targets(np.zeros((3, 2)), (3, 2))
    with pytest.raises(ValueError, match="returns has shape"):
        checked_targets((np.zeros((3, 2)), np.zeros(6)), (3, 2))
    with pytest.raises(ValueError, match="NaN"):
        checked_targets((np.full((3, 2), np.nan), np.zeros((3, 2))), (3, 2))


def test_the_instructor_side_commands_turn_the_switch_on_and_others_do_not():
    """`rlkit curves`, `bench`, `go2 train|eval|lessons` and `course reference` run with RLKIT_REFERENCE_ANSWERS
    on (their workers inherit it); the switch is off again afterwards, and `rlkit grade` never turns it on."""
    import os

    from rlkit.cli import _reference_answers, build_parser
    from rlkit.resolve import SWITCH, reference_answers_on

    assert _reference_answers(lambda args: (reference_answers_on(), os.environ[SWITCH]))(None) == (True, "1")
    assert not reference_answers_on() and SWITCH not in os.environ
    parser = build_parser()
    commands = {("curves", "ppo", "CartPole-v1"): True, ("bench", "go2"): True, ("go2", "train"): True,
                ("go2", "eval", "x.npz"): True, ("go2", "lessons"): True, ("course", "reference", "03_ppo"): True,
                ("grade", "03_ppo", "subs"): False, ("course", "build"): False}
    for argv, switched in commands.items():
        func = parser.parse_args(list(argv)).func
        assert hasattr(func, "__wrapped__") == switched, argv
