"""The benchmark harness runs end to end and reports consistent numbers (speed targets live in the docs)."""

from __future__ import annotations

import math

import pytest

from rlkit.bench import ddpg_update_flops, ddpg_vs_sb3, go2_training, ppo_vs_sb3, raw_env_rate
from rlkit.offpolicy.ddpg import DDPGConfig, TD3Config
from rlkit.onpolicy.presets import preset

# These tests exercise the shared env and trainer code in the instructor's install: what they leave out comes
# from the answer key, asked for with the switch (conftest.py's reference_answers; see rlkit.resolve).
pytestmark = pytest.mark.usefixtures("reference_answers")


def test_raw_env_rate_is_a_positive_rate():
    rate = raw_env_rate("CartPole-v1", num_envs=2, steps=400)
    assert math.isfinite(rate) and rate > 100  # CartPole steps far faster than 100/s anywhere


def test_ppo_vs_sb3_alternates_rounds_and_reports_the_ratio_of_medians():
    lines: list[str] = []
    cfg = preset("ppo", "CartPole-v1", num_envs=2, num_steps=64, minibatch_size=64, update_epochs=1)
    out = ppo_vs_sb3("CartPole-v1", steps=256, rounds=2, config=cfg, log=lines.append)
    assert len(out["rlkit"]["rates"]) == len(out["sb3"]["rates"]) == len(out["raw"]["rates"]) == 2
    assert out["ratio"] == out["rlkit"]["median"] / out["sb3"]["median"] > 0
    assert abs(sum(out["rlkit_time_share"].values()) - 1) < 1e-9
    assert any("rlkit / SB3 =" in line for line in lines) and any("round 2" in line for line in lines)


def test_ddpg_update_flops_is_the_hand_count():
    # obs 3, act 1, one hidden layer of 4, batch 2: a forward costs 2 * B * sum(in * out) per linear layer
    actor = 2 * 2 * (3 * 4 + 4 * 1)  # 64: 3 -> 4 -> 1
    critic = 2 * 2 * ((3 + 1) * 4 + 4 * 1)  # 80: [s, a] -> 4 -> 1
    td3 = TD3Config(hidden=(4,), batch_size=2)  # twin critics, policy delay 2
    # target: mu' and both Q'; both critics forward + backward (3x); actor loss through actor and Q1 every 2nd step
    assert ddpg_update_flops(td3, 3, 1) == actor + 2 * critic + 3 * 2 * critic + 3 * (actor + critic) / 2 == 920
    ddpg = DDPGConfig(hidden=(4,), batch_size=2)  # one critic, the actor every step
    assert ddpg_update_flops(ddpg, 3, 1) == actor + critic + 3 * critic + 3 * (actor + critic) == 816
    assert ddpg_update_flops(TD3Config(), 17, 6) == 440_074_240  # the bench's 256x256 HalfCheetah update


@pytest.mark.parametrize("config", [TD3Config(hidden=(8, 8), batch_size=16), DDPGConfig(hidden=(8,), batch_size=8)])
def test_ddpg_vs_sb3_alternates_rounds_and_reports_rates_flops_and_the_ratio(config):
    lines: list[str] = []
    out = ddpg_vs_sb3(updates=4, rounds=2, config=config, replay_size=64, log=lines.append)
    flops = ddpg_update_flops(config, 17, 6)
    assert out["flops_per_update"] == flops and len(out["matmul"]["rates"]) == 2
    for key in ("rlkit", "sb3"):
        row = out[key]
        assert len(row["rates"]) == 2 and all(math.isfinite(r) and r > 0 for r in row["rates"])
        assert row["gflops"] == pytest.approx(row["median"] * flops / 1e9)
        assert row["share_of_matmul"] == pytest.approx(row["gflops"] / out["matmul"]["median"])
    assert out["ratio"] == out["rlkit"]["median"] / out["sb3"]["median"] > 0
    assert any("rlkit / SB3 =" in line for line in lines) and any("round 2" in line for line in lines)
    assert any(line.startswith(f"SB3 {out['algo']}") for line in lines)


def test_ddpg_vs_sb3_needs_one_learning_rate():
    with pytest.raises(ValueError, match="SB3 takes one learning rate"):
        ddpg_vs_sb3(updates=2, rounds=1, config=TD3Config(actor_lr=1e-3), log=lambda line: None)


def test_go2_training_bench_reports_training_against_the_raw_rate():
    lines: list[str] = []
    out = go2_training(steps=256 * 24 * 2, rounds=1, log=lines.append)
    assert 0 < out["train_steps_per_s"] < out["raw_steps_per_s"]  # training includes the env, so it is slower
    assert abs(sum(out["time_split"].values()) - 1) < 1e-9 and len(out["rates"]) == 1
    assert any("of the raw env rate" in line for line in lines)


def test_actors_bench_measures_collection_and_training_per_actor_count(reference_answers):
    """`rlkit bench actors` with tiny settings: one collection row per actor count (a positive rate), one
    D4PG row per trained count, each run's env steps and the learner's update rate reported."""
    from rlkit.bench import actors_scaling

    lines: list[str] = []
    rows = actors_scaling(actor_counts=(1,), seconds=0.5, train_actors=(0, 1), train_steps=1_200, write=False,
                          log=lines.append)
    assert [(r["kind"], r["actors"]) for r in rows] == [("collection", 1), ("d4pg", 0), ("d4pg", 1)]
    assert rows[0]["steps_per_s"] > 100  # Pendulum with a 64-64 policy steps thousands of times a second
    for row in rows[1:]:
        assert row["wall_s"] > 0 and row["steps_per_s"] > 0 and row["updates_per_s"] > 0
        assert -2000 < row["final_eval"] <= 0  # Pendulum's returns
    assert any("collection alone, 1 actor" in line for line in lines)


def test_time_to_return_trains_both_contenders_until_an_evaluation_reaches_the_target():
    """`rlkit bench time-to-return` with tiny settings: each contender stops at its first evaluation at or above
    the target (any return, here: the first evaluation after the start), its training seconds leave the
    evaluations out, and the ratio is SB3's seconds over rlkit's; a target no run reaches gives no ratio."""
    from rlkit.bench import time_to_return

    lines: list[str] = []
    out = time_to_return("Pendulum-v1", target=-1e9, max_steps=3_000, eval_every=1_000, write=False,
                         log=lines.append)
    (rlkit_hit,), (sb3_hit,) = out["reached"]["rlkit"], out["reached"]["sb3"]
    assert rlkit_hit[0] == sb3_hit[0] == 1_000  # stopped there, not at 3,000
    assert rlkit_hit[1] > 0 and sb3_hit[1] > 0
    assert out["ratio"] == sb3_hit[1] / rlkit_hit[1]
    assert any("SB3 / rlkit =" in line for line in lines)

    lines.clear()
    out = time_to_return("Pendulum-v1", target=1e9, max_steps=1_000, eval_every=1_000, write=False,
                         log=lines.append)
    assert out["reached"] == {"rlkit": [None], "sb3": [None]} and "ratio" not in out
    assert any("not reached in 1,000 steps" in line for line in lines)
