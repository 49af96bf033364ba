"""Named hyperparameters of GAIL per task (see :mod:`rlkit.trainers` for ``preset``), with what they were
measured to do on the 2-core machine."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from rlkit.imitation.gail import GAILConfig
from rlkit.onpolicy.presets import PRESETS as ONPOLICY_PRESETS

__all__ = ["PRESETS"]


def _from_ppo(env_id: str, **fields: Any) -> GAILConfig:
    """GAIL on top of PPO's preset for ``env_id``: the same PPO fields, plus the discriminator's."""
    return GAILConfig(**{**asdict(ONPOLICY_PRESETS[("ppo", env_id)]), **fields})


PRESETS: dict[tuple[str, str], Any] = {
    # Pendulum-v1 from rlkit's TD3 expert (data/minari/rlkit/pendulum/expert-v0): PPO's Pendulum preset, D on
    # (s, a) with lr 1e-3 (3e-4 spent 100k steps spinning before it balanced), gradient penalty 1 (10 kept D
    # below chance for the first updates), the first 4 of its 25 episodes. With 5, seeds 0 and 1 first evaluate at or
    # above -200 after 61k steps (-168, -151; -125, -124 at 119k); with all 25 episodes seeds 0-2 did too.
    ("gail", "Pendulum-v1"): _from_ppo("Pendulum-v1", total_steps=200_000, disc_lr=1e-3,
                                       dataset_id="rlkit/pendulum/expert-v0", expert_episodes=4),
    # The locomotion targets of issue 11: PPO's preset for the task, D on (s, a), 10 of the expert's 25 episodes.
    ("gail", "HalfCheetah-v5"): _from_ppo("HalfCheetah-v5", dataset_id="rlkit/halfcheetah/expert-v0",
                                          expert_episodes=10),
    # Hopper from the TD3 expert expert-v1 (3,313 +- 16, every episode 1,000 steps): 3,335, 3,403, 3,143 after 1M
    # steps (99 %). PPO's expert-v0 (2,195 +- 764, 14 of 25 episodes fall) gave 1,790, 3,000, 1,167 (90 %); its
    # runs are kept as the variant expert-v0 (data/curves/gail-expert-v0_Hopper-v5.csv).
    ("gail", "Hopper-v5"): _from_ppo("Hopper-v5", dataset_id="rlkit/hopper/expert-v1", expert_episodes=10),
}
