"""VPG (REINFORCE with a learned baseline) learns, with the reference functions and with the student's interface."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rlkit.answer_key.pg_math import policy_gradient_loss, reinforce_targets
from rlkit.onpolicy.presets import preset
from rlkit.onpolicy.vpg import VPGConfig, train_vpg


@pytest.mark.slow
def test_reinforce_with_baseline_solves_cartpole_on_two_of_three_seeds():
    solved = []
    for seed in (0, 1, 2):
        cfg = preset("vpg", "CartPole-v1", total_steps=60_000, seed=seed)
        result = train_vpg("CartPole-v1", cfg, advantages_and_returns=reinforce_targets,
                           policy_gradient_loss=policy_gradient_loss, progress=False)
        solved.append(result.solved_at(475))
    assert sum(s is not None for s in solved) >= 2, solved


def test_a_sign_error_in_the_loss_unlearns(reference_answers):
    """Gradient ascent on -J: the policy gets worse than random, the signal a grader relies on."""
    def wrong_sign(log_prob, weights):
        return (log_prob * weights.detach()).mean()

    cfg = VPGConfig(total_steps=20_000, eval_every=None, eval_episodes=5, seed=0)
    bad = train_vpg("CartPole-v1", cfg, policy_gradient_loss=wrong_sign, progress=False)
    good = train_vpg("CartPole-v1", cfg, progress=False)
    assert bad.final_eval.mean < 30 < 200 < good.final_eval.mean, (bad.final_eval.mean, good.final_eval.mean)


def test_vpg_logs_its_diagnostics_and_takes_one_policy_step_per_batch(reference_answers):
    from rlkit.logger import Logger

    logger = Logger(None)
    cfg = VPGConfig(num_envs=2, num_steps=50, total_steps=300, eval_every=None, eval_episodes=1, train_v_iters=3)
    result = train_vpg("CartPole-v1", cfg, logger=logger, progress=False)
    for key in ("policy_loss", "value_loss", "entropy", "approx_kl", "explained_variance", "steps_per_s"):
        assert len(logger.history[key]) == 3, key  # 300 steps / (2 x 50) = 3 batches
    assert result.env_steps == 300
    assert all(np.isfinite(v) for _, v in logger.history["approx_kl"])
    assert torch.get_num_threads() >= 1
