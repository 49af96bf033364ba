"""The adversarial-imitation math, one small named function per equation (instructor-only: students write
these in notebooks 06, GAIL and behaviour cloning, and 07, AMP).

The label convention, stated once: **D = P(expert)**, so an expert sample has label 1 and a policy sample
label 0 (the GAIL paper's Algorithm 1 has it the other way round; ``imitation``, acme, ASE and most code use
this one). The discriminator returns a logit l = log D - log(1 - D), shape ``(B,)``; D = sigmoid(l). An
LSGAN discriminator returns a score d with targets +1 (expert / reference motion) and -1 (policy).

Conventions: torch in, torch out, batch first. Losses are scalars with gradient; rewards are ``(B,)`` and
carry no gradient (computed under ``torch.no_grad()`` and returned detached). Expert and policy batches are
equal-sized, so a mean over the concatenated batch equals the average of the two means.

    BCE loss (GAIL)        L_D = -1/2 (E_E[log D] + E_pi[log(1 - D)])
                               = 1/2 (E_E[softplus(-l)] + E_pi[softplus(l)])
    LSGAN loss             L_D = 1/2 (E_E[(d - 1)^2] + E_pi[(d + 1)^2])
    GAIL reward            survival:    r = -log(1 - D) = softplus(l)        >= 0  (a bonus for staying alive)
                           termination: r =  log D      = -softplus(-l)      <= 0  (a reason to end early)
                           airl:        r =  l = log D - log(1 - D)          (no sign bias)
    LSGAN reward           r = max(0, 1 - 0.25 (d - 1)^2)                     in [0, 1]
    gradient penalty       GP = E_x[(||grad_x l(x)|| - c)^2]   on x = a x_E + (1 - a) x_pi, a ~ U(0, 1), c = 1
    AMP discriminator      the LSGAN loss on features phi(s, s')
    AMP gradient penalty   (w_gp / 2) E_M[||grad_phi d(phi)||^2]   on the reference (mocap) samples only
    AMP style reward       r_S = max(0, 1 - 0.25 (d - 1)^2)
    AMP total reward       r = w_G r_task + w_S r_style,   w_G = w_S = 0.5
    behaviour cloning      L = -E_demo[log pi(a|s)]  (stochastic)   or   E_demo[||mu(s) - a||^2]  (deterministic)
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn
from torch.nn import functional

__all__ = [
    "amp_discriminator_loss",
    "amp_gradient_penalty",
    "amp_style_reward",
    "bc_loss",
    "combined_reward",
    "discriminator_loss",
    "gail_reward",
    "gradient_penalty",
    "lsgan_loss",
    "lsgan_reward",
]

EXPERT_LABEL = 1.0  # D = P(expert): expert samples are labelled 1, policy samples 0
GAIL_REWARD_KINDS = ("survival", "termination", "airl")


def discriminator_loss(expert_logits: torch.Tensor, policy_logits: torch.Tensor) -> torch.Tensor:
    """GAIL's discriminator loss: binary cross-entropy on logits, expert = 1, policy = 0, a scalar.

    ``BCE(l, y) = -(y log sigmoid(l) + (1 - y) log(1 - sigmoid(l)))``; with logits (never the log of a
    sigmoid) it is ``softplus(-l)`` for y = 1 and ``softplus(l)`` for y = 0, stable for any l. The mean is
    taken over the concatenated batch, the average of the two means for equal-sized batches.
    """
    logits = torch.cat([expert_logits.reshape(-1), policy_logits.reshape(-1)])
    labels = torch.cat([torch.full_like(expert_logits.reshape(-1), EXPERT_LABEL),  # expert: 1
                        torch.zeros_like(policy_logits.reshape(-1))])  # policy: 0
    return functional.binary_cross_entropy_with_logits(logits, labels)  # mean over both batches


def lsgan_loss(expert_scores: torch.Tensor, policy_scores: torch.Tensor) -> torch.Tensor:
    """The least-squares GAN loss with targets +1 (expert) and -1 (policy), a scalar:
    ``1/2 (mean (d_E - 1)^2 + mean (d_pi + 1)^2)`` (AMP; AMP_for_hardware's ``0.5 * (expert + policy)``)."""
    expert_term = (expert_scores.reshape(-1) - 1.0).square().mean()  # E_E[(d - 1)^2]
    policy_term = (policy_scores.reshape(-1) + 1.0).square().mean()  # E_pi[(d + 1)^2]
    return 0.5 * (expert_term + policy_term)


def gail_reward(logits: torch.Tensor, kind: str = "survival") -> torch.Tensor:
    """The imitation reward from the discriminator's logits, ``(B,)``, detached; increasing in the logit.

    ``"survival"``: ``-log(1 - D) = softplus(l) >= 0`` (``imitation``'s GAIL, acme ``reward_balance=0``): every
    step pays something, so on a variable-horizon task it rewards living longer. ``"termination"``:
    ``log D = -softplus(-l) <= 0`` (acme ``reward_balance=1``): every step costs, which rewards ending early.
    ``"airl"``: the logit itself, ``log D - log(1 - D)`` (AIRL, ikostrikov's GAIL), with neither bias.
    """
    with torch.no_grad():
        logits = logits.detach().reshape(-1)
        if kind == "survival":
            return functional.softplus(logits)  # -log(1 - sigmoid(l)) = log(1 + e^l)
        if kind == "termination":
            return -functional.softplus(-logits)  # log sigmoid(l) = -log(1 + e^-l)
        if kind == "airl":
            return logits.clone()  # log D - log(1 - D)
    raise ValueError(f"gail_reward: kind must be one of {GAIL_REWARD_KINDS}, got {kind!r}")


def lsgan_reward(scores: torch.Tensor) -> torch.Tensor:
    """The clipped LSGAN reward ``max(0, 1 - 0.25 (d - 1)^2)``, ``(B,)`` in [0, 1], detached: 1 where the
    discriminator scores a sample as expert (d = 1), 0 at d <= -1 (policy) and at d >= 3."""
    with torch.no_grad():
        return torch.clamp(1.0 - 0.25 * (scores.detach().reshape(-1) - 1.0).square(), min=0.0)


def _input_gradients(discriminator: Any, inputs: torch.Tensor) -> torch.Tensor:
    """``grad_x D(x)`` per sample, ``(B, in_dim)``, kept in the graph (``create_graph=True``) so that a penalty
    on it trains the discriminator's parameters."""
    x = inputs.detach().requires_grad_(True)  # the gradient is taken w.r.t. the inputs, not the parameters
    out = discriminator(x).reshape(-1)
    (grad,) = torch.autograd.grad(out.sum(), x, create_graph=True)  # rows are independent: grad of the sum
    return grad


def gradient_penalty(discriminator: Any, inputs: torch.Tensor, target_norm: float = 1.0) -> torch.Tensor:
    """The gradient penalty ``mean_x (||grad_x D(x)|| - target_norm)^2``, a scalar with gradient to the
    discriminator's parameters; the caller multiplies it by its weight (10 in DAC and WGAN-GP).

    For GAIL the ``inputs`` are interpolates ``a x_E + (1 - a) x_pi`` of expert and policy features (one
    ``a ~ U(0, 1)`` per row), and ``target_norm = 1`` (WGAN-GP, acme's DAC, ikostrikov's GAIL);
    ``target_norm = 0`` penalizes the squared norm itself.
    """
    grad = _input_gradients(discriminator, inputs)
    return (grad.norm(2, dim=-1) - target_norm).square().mean()  # E[(||grad|| - c)^2]


def amp_discriminator_loss(reference_scores: torch.Tensor, policy_scores: torch.Tensor) -> torch.Tensor:
    """AMP's discriminator loss on (s, s') features: the LSGAN loss with targets exactly +1 (reference
    motion) and -1 (policy), ``1/2 (mean (d_M - 1)^2 + mean (d_pi + 1)^2)``."""
    return lsgan_loss(reference_scores, policy_scores)


def amp_gradient_penalty(discriminator: Any, reference_inputs: torch.Tensor, w_gp: float = 10.0) -> torch.Tensor:
    """AMP's gradient penalty ``(w_gp / 2) mean_M ||grad_phi D(phi)||^2`` on the (normalized) reference
    features only, a scalar with gradient (the paper's w_gp = 10; ASE's ``disc_grad_penalty = 5`` is w_gp/2)."""
    grad = _input_gradients(discriminator, reference_inputs)
    return 0.5 * w_gp * grad.square().sum(-1).mean()  # w_gp / 2 * E_M[||grad||^2]


def amp_style_reward(scores: torch.Tensor) -> torch.Tensor:
    """AMP's style reward ``r_S = max(0, 1 - 0.25 (D(s, s') - 1)^2)``, ``(B,)`` in [0, 1], detached."""
    return lsgan_reward(scores)


def combined_reward(
    task: torch.Tensor, style: torch.Tensor, w_task: float = 0.5, w_style: float = 0.5
) -> torch.Tensor:
    """AMP's total reward ``w_G r_task + w_S r_style`` (the paper: 0.5 and 0.5), ``(B,)``, detached."""
    with torch.no_grad():
        task_t = torch.as_tensor(task).detach().reshape(-1)
        style_t = torch.as_tensor(style, dtype=task_t.dtype, device=task_t.device).detach().reshape(-1)
        return w_task * task_t + w_style * style_t


def bc_loss(actor: nn.Module, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Behaviour cloning's loss on a batch of demonstrations, a scalar.

    A stochastic actor (``GaussianActor``, ``CategoricalActor``: anything with ``log_prob``) maximizes the
    likelihood of the expert's actions, ``-mean log pi(a|s)``; a deterministic one (``DeterministicActor``)
    regresses onto them, ``mean_i ||mu(s_i) - a_i||^2`` (squared error summed over action dimensions).
    """
    if callable(getattr(actor, "log_prob", None)):
        return -actor.log_prob(obs, actions).mean()  # -E[log pi(a|s)]
    return (actor(obs) - actions).square().sum(-1).mean()  # E[||mu(s) - a||^2]
