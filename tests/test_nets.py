"""rlkit.nets: distributions against hand-written formulas, deterministic actions, spec round trips."""

import json
import math

import pytest
import torch
from torch import nn

from rlkit.nets import (
    CategoricalActor,
    Critic,
    DeterministicActor,
    GaussianActor,
    QCritic,
    build_from_spec,
    layer_init,
    mlp,
)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


def test_mlp_layout():
    net = mlp([3, 5, 2], activation=nn.ReLU, output_activation=nn.Tanh)
    kinds = [type(m) for m in net]
    assert kinds == [nn.Linear, nn.ReLU, nn.Linear, nn.Tanh]
    assert (net[0].in_features, net[0].out_features, net[2].out_features) == (3, 5, 2)
    out = net(torch.randn(7, 3))
    assert out.shape == (7, 2) and out.abs().max() <= 1.0


def test_layer_init_is_orthogonal_with_gain():
    layer = layer_init(nn.Linear(8, 4), std=2.0, bias=0.3)
    w = layer.weight.detach()
    torch.testing.assert_close(w @ w.T, 4.0 * torch.eye(4), atol=1e-5, rtol=0)  # rows orthogonal, norm 2
    assert torch.all(layer.bias == 0.3)


def test_gaussian_log_prob_matches_diagonal_gaussian_formula():
    actor = GaussianActor(obs_dim=4, act_dim=3, log_std_init=-0.5)
    with torch.no_grad():
        actor.log_std.copy_(torch.tensor([-0.5, 0.2, 1.0]))
    obs, act = torch.randn(6, 4), torch.randn(6, 3)
    mu, log_std = actor(obs), actor.log_std
    by_hand = -0.5 * (((act - mu) / log_std.exp()) ** 2 + 2 * log_std + math.log(2 * math.pi)).sum(-1)
    torch.testing.assert_close(actor.log_prob(obs, act), by_hand)
    assert actor.log_prob(obs, act).shape == (6,)
    entropy_by_hand = (0.5 * math.log(2 * math.pi * math.e) + log_std).sum().expand(6)
    torch.testing.assert_close(actor.distribution(obs).entropy(), entropy_by_hand)


def test_gaussian_log_std_is_a_state_independent_parameter():
    actor = GaussianActor(obs_dim=2, act_dim=5, log_std_init=-0.5)
    assert isinstance(actor.log_std, nn.Parameter) and actor.log_std.shape == (5,)
    assert torch.all(actor.log_std == -0.5)
    std = actor.distribution(torch.randn(3, 2)).stddev
    torch.testing.assert_close(std, torch.full((3, 5), math.exp(-0.5)))


def test_categorical_log_prob_is_log_softmax_gathered():
    actor = CategoricalActor(obs_dim=4, n_actions=3)
    with torch.no_grad():  # make logits far from uniform so a wrong normalization would show
        actor.logits_net[-2].weight.mul_(300.0)
    obs, act = torch.randn(10, 4), torch.randint(0, 3, (10,))
    expected = torch.log_softmax(actor(obs), dim=-1).gather(1, act[:, None]).squeeze(1)
    torch.testing.assert_close(actor.log_prob(obs, act), expected)


def test_deterministic_actions():
    cat = CategoricalActor(obs_dim=4, n_actions=5)
    obs = torch.randn(32, 4)
    assert torch.equal(cat.act(obs, deterministic=True), cat(obs).argmax(-1))
    samples = cat.act(obs)
    assert samples.shape == (32,) and samples.dtype == torch.int64

    gauss = GaussianActor(obs_dim=4, act_dim=2)
    assert torch.equal(gauss.act(obs, deterministic=True), gauss(obs))
    assert not torch.equal(gauss.act(obs), gauss(obs))


def test_deterministic_actor_respects_limits():
    actor = DeterministicActor(obs_dim=3, act_dim=2, hidden=(16,), act_limit=[2.0, 0.5])
    with torch.no_grad():
        actor.mu_net[-2].weight.mul_(100.0)  # saturate tanh
    obs = torch.randn(64, 3) * 10
    mu = actor.act(obs, deterministic=True)
    torch.testing.assert_close(mu, torch.tensor([2.0, 0.5]) * torch.tanh(actor.mu_net[:-1](obs)))
    assert torch.all(mu.abs() <= torch.tensor([2.0, 0.5]))
    noisy = actor.act(obs, noise_scale=5.0)
    assert torch.all(noisy.abs() <= torch.tensor([2.0, 0.5])) and not torch.equal(noisy, mu)


def test_critic_shapes():
    assert Critic(obs_dim=4)(torch.randn(9, 4)).shape == (9,)
    assert QCritic(obs_dim=4, act_dim=2)(torch.randn(9, 4), torch.randn(9, 2)).shape == (9,)


@pytest.mark.parametrize(
    ("make", "inputs"),
    [
        (lambda: CategoricalActor(4, 3, hidden=(8, 8)), lambda: (torch.randn(5, 4),)),
        (lambda: GaussianActor(4, 2, hidden=(8,), log_std_init=0.1), lambda: (torch.randn(5, 4),)),
        (lambda: Critic(4, hidden=(8,), activation="ReLU"), lambda: (torch.randn(5, 4),)),
        (lambda: QCritic(4, 2, hidden=(8, 8)), lambda: (torch.randn(5, 4), torch.randn(5, 2))),
        (lambda: DeterministicActor(4, 2, hidden=(8,), act_limit=3.0), lambda: (torch.randn(5, 4),)),
    ],
)
def test_build_from_spec_round_trip(make, inputs):
    net = make()
    if isinstance(net, GaussianActor):
        with torch.no_grad():
            net.log_std.add_(0.7)  # trained parameters, not the init, must come back
    spec = json.loads(json.dumps(net.spec))  # specs must be JSON-able
    rebuilt = build_from_spec(spec)
    assert type(rebuilt) is type(net) and rebuilt.spec == net.spec
    rebuilt.load_state_dict(net.state_dict())
    args = inputs()
    assert torch.equal(rebuilt(*args), net(*args))
    if isinstance(net, GaussianActor):
        assert torch.equal(rebuilt.log_std, net.log_std)


def test_build_from_spec_rejects_unknown_class():
    with pytest.raises(ValueError, match="not an rlkit network"):
        build_from_spec({"class": "os.system", "obs_dim": 1})
    with pytest.raises(ValueError, match="unsupported activation"):
        Critic(3, activation="Softmax2d")


def test_closed_form_log_prob_and_entropy_match_torch_distributions():
    torch.manual_seed(0)
    obs = torch.randn(9, 5)
    gauss = GaussianActor(5, 3, log_std_init=-0.7)
    act = torch.randn(9, 3)
    lp, ent = gauss.log_prob_and_entropy(obs, act)
    dist = gauss.distribution(obs)
    torch.testing.assert_close(lp, dist.log_prob(act))
    torch.testing.assert_close(ent, dist.entropy())
    cat = CategoricalActor(5, 4)
    a = torch.randint(0, 4, (9,))
    lp, ent = cat.log_prob_and_entropy(obs, a)
    torch.testing.assert_close(lp, cat.distribution(obs).log_prob(a))
    torch.testing.assert_close(ent, cat.distribution(obs).entropy())
