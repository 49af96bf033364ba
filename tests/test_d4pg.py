"""D4PG on the shared off-policy loop: the categorical critic's bad input, and a learning signal over seeds."""

from __future__ import annotations

import dataclasses

import pytest

from rlkit.offpolicy.d4pg import D4PGConfig, support_bounds, train_d4pg
from rlkit.offpolicy.ddpg import DDPGConfig
from rlkit.trainers import get_trainer, preset

TINY = {"hidden": (16, 16), "batch_size": 32, "learning_starts": 64, "eval_every": 100, "eval_episodes": 1,
        "buffer_size": 5_000, "total_steps": 100}


@pytest.mark.parametrize(("overrides", "message"), [
    ({"v_min": 10.0, "v_max": -10.0}, r"v_min \(10.0\) must be below v_max \(-10.0\).*support_bounds"),
    ({"num_atoms": 1}, r"num_atoms must be a whole number >= 2, got 1; D4PG and C51 use 51"),
    ({"n_step": 500}, r"n_step=500 is longer than an episode of Pendulum-v1 \(200 steps\)"),
])
def test_bad_supports_and_windows_are_clear_errors(reference_answers, overrides, message):
    with pytest.raises(ValueError, match=message):
        train_d4pg("Pendulum-v1", D4PGConfig(**{**TINY, **overrides}), progress=False)


def test_a_per_batch_mean_loss_is_caught(reference_answers):
    from rlkit.answer_key.dpg_math import categorical_critic_loss

    def mean_loss(logits, target):
        return categorical_critic_loss(logits, target).mean()  # the batch mean: PER needs one loss per sample

    with pytest.raises(ValueError, match=r"one loss per sample, shape \(32,\), got \(\).*sum over atoms"):
        train_d4pg("Pendulum-v1", D4PGConfig(**TINY), categorical_critic_loss=mean_loss, progress=False)


def test_d4pg_learns_pendulum_over_seeds(reference_answers):
    """A learning signal over seeds: from about -1200 (random) to better than -400 within 5k steps on both
    (measured: seed 0 about -100 at 4k steps with the preset's n = 5 and 51 atoms on [-850, 0])."""
    runs = []
    for seed in (0, 1):
        cfg = preset("d4pg", "Pendulum-v1", total_steps=5_000, eval_every=5_000, eval_episodes=5, seed=seed)
        history = get_trainer("d4pg").train("Pendulum-v1", cfg, progress=False).history["eval_return"]
        runs.append((history[0], history[-1]))
    assert all(start < -900 and final > -400 for start, final in runs), runs


def test_d4pg_with_an_actor_process_fills_the_replay_and_closes_it(reference_answers, monkeypatch):
    """actors=1: every env step comes from the actor process (through its own n-step adder), the learner
    publishes its weights once the warm-up is over, and the pool is closed when the run ends."""
    from rlkit.offpolicy import loop

    pools = []
    real = loop.ActorCollection

    class Recording(real):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            pools.append(self)

    monkeypatch.setattr(loop, "ActorCollection", Recording)
    cfg = D4PGConfig(**{**TINY, "total_steps": 400, "eval_every": 200, "n_step": 3, "actors": 1})
    result = train_d4pg("Pendulum-v1", cfg, progress=False)
    (collection,) = pools
    assert collection.acting and collection.pool._closed  # the policy was published; the processes are gone
    assert collection.pool.steps_collected == result.env_steps >= 400
    replay = collection.run.replay
    assert len(replay) == result.env_steps - collection.adders[0].pending.sum()  # one transition per step
    assert abs(float(replay.discount[:len(replay)].min()) - 0.99**3) < 1e-6  # 3-step transitions
    assert result.history["env_steps"][0] == 0 and len(result.history["eval_return"]) >= 2


def test_actor_settings_are_checked():
    with pytest.raises(ValueError, match=r"address='h:1' is a Ray cluster's: set engine='ray' and actors >= 1"):
        train_d4pg("Pendulum-v1", D4PGConfig(**{**TINY, "address": "h:1"}), progress=False)
    with pytest.raises(ValueError, match=r"engine='spark' must be 'process' or 'ray'"):
        train_d4pg("Pendulum-v1", D4PGConfig(**{**TINY, "engine": "spark", "actors": 1}), progress=False)


def test_halfcheetah_preset_differs_from_ddpgs_only_in_d4pgs_changes():
    # the README's "D4PG vs DDPG at equal env steps" holds only if every DDPG field is the same
    d4pg, ddpg = preset("d4pg", "HalfCheetah-v5"), preset("ddpg", "HalfCheetah-v5")
    differ = {f.name for f in dataclasses.fields(DDPGConfig) if getattr(d4pg, f.name) != getattr(ddpg, f.name)}
    assert differ == set(), differ  # n_step too: 1-step beat acme's 5 on this task (data/curves/d4pg-n5_*)
    assert (d4pg.distributional, d4pg.n_step, d4pg.prioritized, d4pg.num_envs) == (True, 1, False, 1)
    # the support covers a return of 8 per step held forever at gamma 0.99, and the untrained policy's values
    assert d4pg.v_min < 0 < 8 / (1 - d4pg.gamma) <= d4pg.v_max
    walker = preset("d4pg", "dmc:walker-walk")
    assert (walker.v_min, walker.v_max) == (-150.0, 150.0)  # acme's support for dm_control
    low, high = support_bounds(1.0, walker.gamma)  # rewards in [0, 1]
    assert walker.v_min <= low and high <= walker.v_max
