"""The benchmark harness runs end to end and reports consistent numbers (speed targets live in the docs)."""

from __future__ import annotations

import math

import pytest

from rlkit.bench import go2_training, ppo_vs_sb3, raw_env_rate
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


def test_go2_training_bench_reports_training_against_the_raw_rate():


    lines: list[str] = []
    out = go2_training(steps=256 * 24 * 2, rounds=1, log=lines.append)
    assert 0 < out["train_steps_per_s"] < out["raw_steps_per_s"]  # training includes the env, so it is slower
    assert abs(sum(out["time_split"].values()) - 1) < 1e-9 and len(out["rates"]) == 1
    assert any("of the raw env rate" in line for line in lines)
