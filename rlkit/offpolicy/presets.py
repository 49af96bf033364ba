"""Named hyperparameters of the off-policy trainers per task (see :mod:`rlkit.trainers` for ``preset``).

Each entry records where its numbers come from and what they were measured to do on the 2-core machine.
"""

from __future__ import annotations

from typing import Any

from rlkit.offpolicy.d4pg import D4PGConfig
from rlkit.offpolicy.ddpg import DDPGConfig, TD3Config

__all__ = ["PRESETS"]

# Pendulum-v1: RL Zoo's DDPG/TD3 settings (lr 1e-3, gamma 0.98, Gaussian noise 0.1; zoo: -152 at 20k steps)
# with 64-unit nets and a 1k-step warm-up so that a seed trains in well under a minute.
_PENDULUM = {"total_steps": 20_000, "eval_every": 2_000, "learning_starts": 1_000, "gamma": 0.98,
             "actor_lr": 1e-3, "critic_lr": 1e-3, "hidden": (64, 64), "buffer_size": 200_000}
# MuJoCo locomotion: CleanRL's defaults (256x256, lr 3e-4, tau 0.005, batch 256, noise 0.1), 10k warm-up.
_LOCOMOTION = {"total_steps": 1_000_000, "eval_every": 25_000, "learning_starts": 10_000}
# HalfCheetah within 20 minutes per seed on one core: 128-128 nets (256-256 updates at ~140/s, README "Speed"),
# 200k env steps at one update each, evaluated every 20k. Measured over 3 seeds, one core each (README, notebook 04
# section 9): the last evaluation within 20 min averages TD3 5,647 and DDPG 4,920; a seed's run takes 20-24 min.
_HALFCHEETAH = {**_LOCOMOTION, "total_steps": 200_000, "eval_every": 20_000, "hidden": (128, 128)}
# D4PG on HalfCheetah: DDPG's preset above (equal env steps, nets, learning rates, 1-step targets, uniform replay,
# one actor) plus the categorical critic. A good policy earns 6-8 per step, so the discounted value at gamma 0.99
# lies near 600-800 and an untrained one slightly below 0: 51 atoms on [-100, 900], 20 apart. Measured over 3
# seeds (README, notebook 05 section 10): 5,786, 5,484, 7,040 after 200k steps (mean 6,103) against DDPG's 5,066.
# acme's n = 5 made it worse here, 4,427 (data/curves/d4pg-n5_*): 5-step sums of a replay's older, noisier
# actions, uncorrected, estimate those policies' values (notebook 05's question 3), and one actor at one update
# per env step keeps the replay far behind the learner, where the paper's many actors keep it fresh.
_D4PG_HALFCHEETAH = {**_HALFCHEETAH, "v_min": -100.0, "v_max": 900.0, "n_step": 1}
# dm_control walker-walk (the paper's domain): rewards in [0, 1] over 1000 steps, so acme's support [-150, 150]
# at gamma 0.99 (support_bounds(1, 0.99) gives +-100); HalfCheetah's nets, 150k env steps. Measured over 3 seeds:
# 868-919 of 1,000 (mean 901) after 150k steps, 15-16 min per seed.
_D4PG_WALKER = {**_LOCOMOTION, "total_steps": 150_000, "eval_every": 15_000, "hidden": (128, 128)}

PRESETS: dict[tuple[str, str], Any] = {
    ("ddpg", "Pendulum-v1"): DDPGConfig(**_PENDULUM),
    ("td3", "Pendulum-v1"): TD3Config(**_PENDULUM),
    # D4PG on Pendulum: rewards lie in [-16.3, 0], so returns at gamma 0.98 in [-815, 0]: 51 atoms on [-850, 0]
    ("d4pg", "Pendulum-v1"): D4PGConfig(**_PENDULUM, v_min=-850.0, v_max=0.0),
    ("ddpg", "InvertedPendulum-v5"): DDPGConfig(total_steps=50_000, eval_every=5_000, learning_starts=1_000,
                                                hidden=(64, 64), actor_lr=1e-3, critic_lr=1e-3,
                                                stop_at_return=1000.0),
    ("td3", "InvertedPendulum-v5"): TD3Config(total_steps=50_000, eval_every=5_000, learning_starts=1_000,
                                              hidden=(64, 64), actor_lr=1e-3, critic_lr=1e-3, stop_at_return=1000.0),
    ("ddpg", "HalfCheetah-v5"): DDPGConfig(**_HALFCHEETAH),
    ("td3", "HalfCheetah-v5"): TD3Config(**_HALFCHEETAH),
    ("d4pg", "HalfCheetah-v5"): D4PGConfig(**_D4PG_HALFCHEETAH),
    # Hopper: CleanRL's TD3 (lr 3e-4, batch 256, noise 0.1, 10k warm-up, 1M steps) with HalfCheetah's 128-128 nets.
    # Measured over 3 seeds to 1M (data/curves/td3_Hopper-v5.csv; three processes on the 2 cores, ~139 env steps/s
    # each, 122 min): 3,243, 2,227, 3,202 at 1M (mean 2,891); over the last 5 evaluations (900k-1M) 2,537. Every
    # seed first falls forward after ~130 steps at ~300: at gamma 0.99 that dive (~2.3 per step) is worth ~168
    # discounted against standing's ~100, a stable local optimum. Seed 0 climbs out from ~225k, seed 2 (after a
    # plateau near 800 from 200k) from ~475k, seed 1 from ~525k. With CleanRL's 256-256 nets (stopped at 350k,
    # ~53 env steps/s each) seed 1 hopped at 3,097-3,370 from 200k on while seeds 0 and 2 stayed at 280-350;
    # CleanRL's 25k-step warm-up (seed 0: 368 at 200k, data/curves/td3-ls25k_*) and exploration noise 0.2 (320 and
    # 648 at 150k, td3-noise02_*) did not get them out.
    ("td3", "Hopper-v5"): TD3Config(**_LOCOMOTION, hidden=(128, 128)),
    ("d4pg", "dmc:walker-walk"): D4PGConfig(**_D4PG_WALKER),
}

