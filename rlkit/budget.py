"""The three compute budgets of the course, defined once.

``smoke``: CI runs a whole notebook in about a minute on 2 cores (proves the code runs end to end).
``grade``: the autograder's training checks, each a few minutes.
``full``: the default for students; reaches the results the notebook promises in the stated wall time.

Notebooks read the budget in a cell tagged ``parameters`` (papermill convention)::

    BUDGET = os.environ.get("RLKIT_BUDGET", "full")   # smoke | grade | full
    B = budget("01_spinning_up_concepts", BUDGET)
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from rlkit.timings import load_record, recorded_minutes

BUDGET_NAMES = ("smoke", "grade", "full")
DEFAULT_BUDGET = "full"

# notebook -> budget -> parameters. Every notebook lists the same keys in all three budgets. Each budget's
# `minutes` (what the setup cells print) is not written here: it is the notebook's wall time measured under that
# budget, read from data/timings.json (`rlkit course time`), None where it is not yet measured.
SETTINGS: dict[str, dict[str, dict[str, Any]]] = {
    "00_setup": {
        "smoke": {"video_steps": 20},
        "grade": {"video_steps": 20},
        "full": {"video_steps": 200},
    },
    "01_spinning_up_concepts": {
        # rs_*: random-search training (the grader trains rs_seeds); demo_*: the notebook's own runs
        # grade: 15 iterations, where the reference curve's 5 seeds (data/curves/01_random_search_CartPole-v1.csv)
        # first reach 475 within 7; an iteration of a good policy costs ~8,000 CartPole steps
        "smoke": {"mc_sizes": (10, 30), "rs_iterations": 3, "rs_seeds": (0,), "demo_seeds": (0,)},
        "grade": {"mc_sizes": (10, 30), "rs_iterations": 15, "rs_seeds": (0, 1, 2), "demo_seeds": (0,)},
        "full": {"mc_sizes": (10, 30, 100, 300, 1000), "rs_iterations": 60, "rs_seeds": (0, 1, 2, 3, 4),
                 "demo_seeds": (0, 1, 2, 3, 4)},
    },
    "02_policy_gradient": {
        # train_*: the graded REINFORCE check (CartPole-v1, stops at 500); demo_seeds: the notebook's own runs
        # (CartPole and the GAE comparison); gae_*: the lambda comparison; pendulum_*: the continuous demo
        "smoke": {"train_steps": 4_000, "train_seeds": (0,), "demo_seeds": (0,), "pendulum_steps": 2_000,
                  "gae_lambdas": (0.0, 1.0), "gae_steps": 2_000},
        "grade": {"train_steps": 100_000, "train_seeds": (0, 1, 2), "demo_seeds": (0,), "pendulum_steps": 2_000,
                  "gae_lambdas": (0.0, 1.0), "gae_steps": 2_000},
        "full": {"train_steps": 200_000, "train_seeds": (0, 1, 2), "demo_seeds": (0, 1, 2),
                 "pendulum_steps": 200_000, "gae_lambdas": (0.0, 0.9, 0.97, 1.0), "gae_steps": 100_000},
    },
    "03_ppo": {
        # train_*: the graded PPO check (InvertedPendulum-v5, stops at 1000); demo_seeds: the notebook's own
        # InvertedPendulum runs (none while grading: the grader trains train_seeds itself); diagnostic_steps:
        # each Pendulum / HalfCheetah diagnostics run; cheetah_steps: the HalfCheetah run; eval_episodes: per
        # evaluation in the notebook's own runs (the presets' 10 in full)
        "smoke": {"train_steps": 4_096, "train_seeds": (0,), "demo_seeds": (0,), "diagnostic_steps": 4_096,
                  "cheetah_steps": 4_096, "eval_episodes": 2},
        "grade": {"train_steps": 100_000, "train_seeds": (0, 1, 2), "demo_seeds": (), "diagnostic_steps": 2_048,
                  "cheetah_steps": 2_048, "eval_episodes": 1},
        "full": {"train_steps": 200_000, "train_seeds": (0, 1, 2), "demo_seeds": (0, 1, 2),
                 "diagnostic_steps": 150_000, "cheetah_steps": 1_000_000, "eval_episodes": 10},
    },
    "04_ddpg": {
        # train_*: the graded TD3 check (Pendulum-v1, each seed stops once an evaluation reaches -200; the
        # reference functions get there in 6k-8k steps); demo_*: the notebook's own TD3 and DDPG runs of the
        # overestimation section (none while grading: the grader trains train_seeds itself); eval_episodes: per
        # evaluation in those runs (the preset's 10 in full); bias_episodes: eval episodes the critic's
        # estimates are measured on; cheetah_steps: section 9's short TD3 run on HalfCheetah-v5 (none while
        # grading)
        "smoke": {"train_steps": 1_500, "train_seeds": (0,), "demo_seeds": (0,), "demo_steps": 1_500,
                  "eval_episodes": 2, "bias_episodes": 1, "cheetah_steps": 1_000},
        "grade": {"train_steps": 10_000, "train_seeds": (0, 1, 2), "demo_seeds": (), "demo_steps": 0,
                  "eval_episodes": 1, "bias_episodes": 1, "cheetah_steps": 0},
        "full": {"train_steps": 10_000, "train_seeds": (0, 1, 2), "demo_seeds": (0, 1, 2), "demo_steps": 20_000,
                 "eval_episodes": 10, "bias_episodes": 5, "cheetah_steps": 20_000},
    },
    "05_d4pg": {
        # train_*: the graded D4PG check (Pendulum-v1, each seed stops once an evaluation reaches -200; the
        # reference functions get there in 2k-5k steps); demo_*: the notebook's own D4PG runs (none while
        # grading: the grader trains train_seeds itself); eval_episodes: per evaluation in those runs;
        # actor_counts, measure_seconds: section 9's collection measurement; actors_runs, actors_steps: its D4PG
        # runs with that many actor processes (none of either while grading: the grader's sandbox is no place
        # to time processes)
        "smoke": {"train_steps": 1_500, "train_seeds": (0,), "demo_seeds": (0,), "demo_steps": 1_500,
                  "eval_episodes": 2, "actor_counts": (1,), "measure_seconds": 1.0, "actors_runs": (1,),
                  "actors_steps": 1_500},
        "grade": {"train_steps": 10_000, "train_seeds": (0, 1, 2), "demo_seeds": (), "demo_steps": 0,
                  "eval_episodes": 1, "actor_counts": (), "measure_seconds": 0.0, "actors_runs": (),
                  "actors_steps": 0},
        "full": {"train_steps": 10_000, "train_seeds": (0, 1, 2), "demo_seeds": (0, 1, 2), "demo_steps": 10_000,
                 "eval_episodes": 10, "actor_counts": (1, 2, 3), "measure_seconds": 5.0, "actors_runs": (0, 1, 2),
                 "actors_steps": 6_000},
    },
    "06_gail": {
        # train_*: the graded GAIL check (Pendulum-v1 from 4 expert episodes, each seed stops once an evaluation
        # reaches -200; the reference functions get there in about 60k steps); demo_*: the notebook's own GAIL
        # runs (none while grading: the grader trains train_seeds itself); bc_*: section 8's behaviour cloning
        # (Adam steps, the numbers of expert episodes); gp_demo_steps: section 7's discriminators;
        # eval_episodes: per evaluation in the notebook's own runs
        "smoke": {"train_steps": 4_096, "train_seeds": (0,), "demo_seeds": (0,), "demo_steps": 4_096,
                  "eval_episodes": 2, "bc_steps": 100, "bc_episodes": (1,), "gp_demo_steps": 20},
        "grade": {"train_steps": 200_000, "train_seeds": (0, 1, 2), "demo_seeds": (), "demo_steps": 0,
                  "eval_episodes": 1, "bc_steps": 100, "bc_episodes": (1,), "gp_demo_steps": 20},
        "full": {"train_steps": 200_000, "train_seeds": (0, 1, 2), "demo_seeds": (0, 1, 2), "demo_steps": 150_000,
                 "eval_episodes": 10, "bc_steps": 2_000, "bc_episodes": (1, 4, 10, 25), "gp_demo_steps": 500},
    },
    "07_amp": {
        # train_*: the graded AMP check (the grader trains the student's pieces on the trot clip, stops a seed once
        # its training evaluation scores 82, and scores the policy itself); check_steps: the notebook's self-check
        # of run_amp (a short run that proves the wiring); demo_steps: the notebook's own trot run on the
        # dashboard (none while grading); eval_seconds: its evaluations and those of the data/ policies;
        # clip_seconds, video_seconds: the clips played back and each policy's video
        "smoke": {"train_steps": 12_288, "train_seeds": (0,), "train_eval_every": 6_144, "check_steps": 6_144,
                  "demo_steps": 12_288, "eval_seconds": 1.5, "clip_seconds": 0.2, "video_seconds": 0.2},
        "grade": {"train_steps": 2_000_000, "train_seeds": (0,), "train_eval_every": 250_000, "check_steps": 6_144,
                  "demo_steps": 0, "eval_seconds": 1.5, "clip_seconds": 0.2, "video_seconds": 0.2},
        "full": {"train_steps": 2_000_000, "train_seeds": (0,), "train_eval_every": 250_000, "check_steps": 12_288,
                 "demo_steps": 2_000_000, "eval_seconds": 20.0, "clip_seconds": 2.0, "video_seconds": 4.0},
    },
    "08_reward_design_hammer": {
        # train_*: the graded PPO check on the student's terms and weights (rlkit/Hammer-v0 preset; success is
        # measured by the grader); demo_*: the notebook's good-vs-bad runs (none while grading: the grader
        # trains train_seeds itself); eval_every: their evaluations; video_steps: the trained episode's video
        "smoke": {"train_steps": 4_096, "train_seeds": (0,), "train_eval_every": 2_048, "demo_steps": 4_096,
                  "demo_seeds": (0,), "eval_every": 2_048, "video_steps": 10},
        "grade": {"train_steps": 200_000, "train_seeds": (0, 1), "train_eval_every": 25_000, "demo_steps": 2_048,
                  "demo_seeds": (), "eval_every": 2_048, "video_steps": 10},
        "full": {"train_steps": 200_000, "train_seeds": (0, 1), "train_eval_every": 25_000,
                 "demo_steps": 1_000_000, "demo_seeds": (0,), "eval_every": 50_000, "video_steps": 100},
    },
    "09_go2_lab": {
        # train_*: the graded forward-walking check (the grader trains train_seeds with the student's
        # observation, terms and weights, then scores 12 robots itself); forward_steps: the notebook's own
        # forward run on the dashboard (none while grading); eval_seconds: the notebook's evaluations of the
        # pretrained joystick policy and of that run; video_seconds: per command of the video; lessons and
        # lesson_steps: the reward-hacking runs the notebook redoes (the reference results come from data/)
        "smoke": {"train_steps": 12_288, "train_seeds": (0,), "train_eval_every": 6_144, "forward_steps": 12_288,
                  "eval_seconds": 1.5,
                  "video_seconds": 0.2, "lessons": ("no_air_time",), "lesson_steps": 12_288},
        "grade": {"train_steps": 1_600_000, "train_seeds": (0, 1), "train_eval_every": 200_000, "forward_steps": 0,
                  "eval_seconds": 2.0,
                  "video_seconds": 0.2, "lessons": (), "lesson_steps": 0},
        "full": {"train_steps": 1_200_000, "train_seeds": (0, 1), "train_eval_every": 200_000,
                 "forward_steps": 3_000_000, "eval_seconds": 20.0,
                 "video_seconds": 3.0, "lessons": ("baseline", "no_air_time", "small_commands", "wide_sigma",
                                                   "alive_bonus"), "lesson_steps": 2_000_000},
    },
}


def _measured_minutes() -> None:
    """Set every budget's ``minutes`` from data/timings.json (None: not yet measured, or no readable record)."""
    try:
        record = load_record()
    except (OSError, ValueError):
        record = {"runs": {}}
    for notebook, budgets in SETTINGS.items():
        for name, params in budgets.items():
            params["minutes"] = recorded_minutes(notebook, name, record)


_measured_minutes()


@dataclass(frozen=True)
class Budget:
    """The parameters one notebook runs with under one budget; read them as attributes (``B.rs_iterations``)."""

    notebook: str
    name: str
    params: Mapping[str, Any] = field(default_factory=dict)

    def __getattr__(self, key: str) -> Any:
        params = object.__getattribute__(self, "params")
        if key in params:
            return params[key]
        raise AttributeError(
            f"budget {self.name!r} of notebook {self.notebook!r} has no parameter {key!r}; "
            f"it has: {', '.join(sorted(params))}. Add it to rlkit/budget.py SETTINGS."
        )

    def __getitem__(self, key: str) -> Any:
        return self.__getattr__(key)

    def __str__(self) -> str:
        items = ", ".join(f"{k}={v}" for k, v in self.params.items())
        return f"{self.notebook} [{self.name}]: {items}"


def budget_name(name: str | None = None) -> str:
    """Resolve the budget: an explicit name, else RLKIT_BUDGET, else nbgrader's autograde mode, else full."""
    if name is None:
        name = os.environ.get("RLKIT_BUDGET") or None  # an empty variable counts as unset
    if name is None and os.environ.get("NBGRADER_EXECUTION") == "autograde":
        name = "grade"
    name = (name or DEFAULT_BUDGET).strip().lower()
    if name not in BUDGET_NAMES:
        raise ValueError(
            f"unknown budget {name!r}: choose one of {', '.join(BUDGET_NAMES)} "
            "(set RLKIT_BUDGET=smoke|grade|full, or pass the name)."
        )
    return name


def budget(notebook: str, name: str | None = None) -> Budget:
    """The parameters of ``notebook`` (e.g. ``"03_ppo"``) under budget ``name`` (default: see budget_name)."""
    if notebook not in SETTINGS:
        raise KeyError(f"no budgets for notebook {notebook!r}; known: {', '.join(SETTINGS)}")
    resolved = budget_name(name)
    return Budget(notebook=notebook, name=resolved, params=dict(SETTINGS[notebook][resolved]))
