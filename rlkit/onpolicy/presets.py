"""Named hyperparameters per (algorithm, task): what the notebooks, reference curves and benchmarks train with.

One table, so notebook 03, ``rlkit curves`` and ``rlkit bench ppo-vs-sb3`` cannot drift apart. Each entry
records where its numbers come from; ``preset(algo, env_id, **overrides)`` returns a fresh config.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from rlkit.onpolicy.ppo import PPOConfig
from rlkit.onpolicy.vpg import VPGConfig

__all__ = ["PRESETS", "preset"]

# CleanRL ppo_continuous_action defaults for MuJoCo, with 8 envs x 256 steps and 256-sample minibatches
# (the same 2048-step batch; fewer, larger Adam steps run ~3x faster on a CPU). See PPOConfig.
_PPO_MUJOCO = PPOConfig()

PRESETS: dict[tuple[str, str], Any] = {
    # REINFORCE with a learned baseline: one policy step per 2,000-step batch; solves in 10k-40k steps.
    ("vpg", "CartPole-v1"): VPGConfig(total_steps=200_000, eval_every=10_000, stop_at_return=500.0),
    ("vpg", "InvertedPendulum-v5"): VPGConfig(total_steps=200_000, pi_lr=3e-3, eval_every=10_000,
                                              stop_at_return=1000.0),
    # PPO on the small tasks: the MuJoCo defaults learn CartPole and InvertedPendulum in 20k-60k steps.
    ("ppo", "CartPole-v1"): replace(_PPO_MUJOCO, total_steps=200_000, eval_every=10_240, stop_at_return=500.0),
    ("ppo", "InvertedPendulum-v5"): replace(_PPO_MUJOCO, total_steps=200_000, eval_every=10_240,
                                            stop_at_return=1000.0),
    ("ppo", "Pendulum-v1"): replace(_PPO_MUJOCO, total_steps=300_000, gamma=0.9, eval_every=20_480,
                                    ent_coef=0.0, learning_rate=1e-3),
    # The locomotion runs of the reference curves: 1M steps, evaluated every 50k. HalfCheetah: a smaller
    # initial action noise (log_std -1; RL Zoo's tuned PPO uses -2) and RL Zoo's gamma 0.98 / lambda 0.92.
    # With the CleanRL defaults (log_std 0, gamma 0.99) seed 0 plateaued near 800 (flipped gait).
    ("ppo", "HalfCheetah-v5"): replace(_PPO_MUJOCO, total_steps=1_000_000, eval_every=50_000, log_std_init=-1.0,
                                       gamma=0.98, gae_lambda=0.92),
    # Hopper: log_std -1 as well, CleanRL's gamma 0.99 / lambda 0.95 (gamma 0.98 / lambda 0.92 plateaued near 700),
    # and Tianshou's update: 64-sample minibatches, vf_coef 0.25, no value clipping (mean 2,270 at 1M against
    # 1,723 with 256-sample minibatches and the clipped value loss).
    ("ppo", "Hopper-v5"): replace(_PPO_MUJOCO, total_steps=1_000_000, eval_every=50_000, log_std_init=-1.0,
                                  num_minibatches=32, vf_coef=0.25, clip_vloss=False),
    # The hammer lab (notebook 08): the MuJoCo defaults with log_std -1 (std 0.37 of an action in [-1, 1]:
    # with std 1 the hand flails and drops the hammer); 1M steps, about 7 minutes on 2 free cores (14-16
    # measured on 2 cores shared with other training jobs). Good weights drive the nail after 0.2M-0.25M
    # steps (seeds 0 and 2; seed 1 stalls off the nail's line). The same for both weightings, so that only
    # the reward differs between the good and the bad run.
    ("ppo", "rlkit/Hammer-v0"): replace(_PPO_MUJOCO, total_steps=1_000_000, eval_every=50_000, log_std_init=-1.0),
    ("ppo", "rlkit/HammerBadWeights-v0"): replace(_PPO_MUJOCO, total_steps=1_000_000, eval_every=50_000,
                                                  log_std_init=-1.0),
}


def preset(algo: str, env_id: str, **overrides: Any) -> Any:
    """A copy of the preset config for ``algo`` on ``env_id`` (see :func:`rlkit.trainers.preset`)."""
    from rlkit.trainers import preset as _preset

    return _preset(algo, env_id, **overrides)
