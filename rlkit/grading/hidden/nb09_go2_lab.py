"""Hidden checks for 09_go2_lab (instructor only; left out of the student release).

Exercise 1 reuses notebook 03's hidden checks (the student's PPO pieces on fresh random inputs). The
observation and the reward terms are compared with the answer key's (``rlkit.answer_key.go2``, instructor-only
too) on Go2 states drawn here: states the batched env really reaches under random
joint targets (contacts, touchdowns, falls, resampled and zero commands), random states over every field,
and random ``RewardParams``. The training check trains PPO with the student's observation, terms and
weights in the student's kernel on the grade budget's seeds, then evaluates each policy here: 12 robots
commanded 0.5 m/s forward for 20 s, observed through the answer key's 48-D layout, scored by the planar
velocity they reach (a robot that falls counts as standing), whatever the reward said.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import (
    Check,
    Harness,
    Make,
    Outcome,
    Probe,
    ProbeResult,
    Suite,
    answers_check,
    as_array,
    seeds_training_check,
)
from rlkit.course.public.nb09_go2_lab import (
    HELPERS,
    TERMS,
    _make_weights,
    forward_eval,
    forward_score,
    go2_policy,
    observation_problem,
    state_dict,
    term_problem,
)
from rlkit.grading.hidden import nb03_ppo as ppo_checks

# ---------------------------------------------------------------- the states the checks use


def rollout_states(rng: np.random.Generator, n_robots: int = 8, n_states: int = 6) -> list[dict[str, Any]]:
    """Go2 states the env reaches under random joint targets: commands resampled every second (a quarter of
    them zero), touchdowns, falls. States with a touchdown come first (the env observes and rewards them with
    the answer key's observation and terms, asked for by name)."""
    from rlkit.answer_key.go2 import REWARD_FNS, observation
    from rlkit.envs.go2 import Go2VecEnv, go2_config

    cfg = go2_config("legged_gym", "joystick", "legged_gym", nthread=1, resample_seconds=1.0, zero_command_prob=0.25)
    env = Go2VecEnv(n_robots, cfg, seed=int(rng.integers(10**6)), observation_fn=observation, reward_fns=REWARD_FNS)
    seen = []
    try:
        env.reset(seed=int(rng.integers(10**6)))
        scale = float(rng.uniform(0.3, 0.7))
        phase = rng.uniform(0, 2 * np.pi, 12)
        for t in range(90):
            gait = np.sin(2 * np.pi * 2.0 * t * cfg.control_dt + phase)  # a rough stepping rhythm plus noise
            env.step(np.clip(scale * gait + rng.normal(0, 0.3, (n_robots, 12)), -1, 1))
            if t >= 10:
                seen.append(env.last_state)
    finally:
        env.close()
    touch = [s for s in seen if s.first_contact.any()]
    rest = [s for s in seen if not s.first_contact.any()]
    picked = [touch[int(i)] for i in rng.choice(len(touch), size=min(len(touch), n_states - 2), replace=False)]
    picked += [rest[int(i)] for i in rng.choice(len(rest), size=min(len(rest), n_states - len(picked)), replace=False)]
    return [state_dict(s) for s in picked]


def random_states(rng: np.random.Generator, n_states: int = 4) -> list[dict[str, Any]]:
    """States with every field random (level and tilted trunks, commands near and far from zero)."""
    from rlkit.envs.go2 import Go2State

    out = []
    for _ in range(n_states):
        n = int(rng.integers(3, 12))
        gravity = rng.normal([0, 0, -1], 0.3, (n, 3))
        gravity /= np.linalg.norm(gravity, axis=1, keepdims=True)
        command = rng.uniform([-1, -0.5, -1], [1, 0.5, 1], (n, 3))
        command[rng.random(n) < 0.3, :2] *= 0.05  # some planar commands below the usual thresholds
        contact = rng.random((n, 4)) < 0.5
        first = contact & (rng.random((n, 4)) < 0.5)
        foot_vel = rng.normal(0, 0.6, (n, 4, 3))
        state = Go2State.blank(
            n, base_pos=rng.normal([0, 0, 0.27], 0.03, (n, 3)), base_lin_vel=rng.normal(0, 0.5, (n, 3)),
            base_ang_vel=rng.normal(0, 0.8, (n, 3)), projected_gravity=gravity, command=command,
            joint_pos=Go2State.blank(1).default_pose + rng.normal(0, 0.3, (n, 12)),
            joint_vel=rng.normal(0, 3.0, (n, 12)), last_joint_vel=rng.normal(0, 3.0, (n, 12)),
            torques=rng.normal(0, 5.0, (n, 12)), action=rng.uniform(-1, 1, (n, 12)),
            last_action=rng.uniform(-1, 1, (n, 12)), foot_pos=rng.normal(0, 0.2, (n, 4, 3)), foot_vel=foot_vel,
            foot_height=np.where(contact, rng.uniform(0, 0.004, (n, 4)), rng.uniform(0, 0.15, (n, 4))),
            foot_contact=contact, first_contact=first, air_time=np.where(contact, 0.0, rng.uniform(0, 0.6, (n, 4))),
            touchdown_air_time=np.where(first, rng.uniform(0.02, 0.9, (n, 4)), 0.0),
            touchdown_peak_height=np.where(first, rng.uniform(0, 0.15, (n, 4)), 0.0),
            episode_step=rng.integers(0, 1000, n),
        )
        out.append(state_dict(state))
    return out


RANDOMIZED = ("tracking_sigma", "air_time_target", "foot_clearance_target", "command_threshold")


def random_params(rng: np.random.Generator) -> dict[str, Any]:
    """``RewardParams`` fields away from the defaults, so a hard-coded constant shows."""
    from rlkit.envs.go2_rewards import RewardParams

    params = RewardParams(tracking_sigma=float(rng.uniform(0.1, 1.0)), air_time_target=float(rng.uniform(0.1, 0.45)),
                          foot_clearance_target=float(rng.uniform(0.05, 0.12)),
                          command_threshold=float(rng.uniform(0.05, 0.2)))
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(params).items()}


# ---------------------------------------------------------------- ex2: the observation


def _make_observation(kind: str) -> Make:
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        from rlkit.answer_key.go2 import observation as reference_observation
        from rlkit.course.public.nb09_go2_lab import state_from

        states = rollout_states(rng) if kind == "rollout" else random_states(rng)
        probe = Probe(f"{HELPERS}.observations(observation, inputs['states'])", {"states": states})

        def verify(results: list[ProbeResult]) -> Outcome:
            got = results[0].value
            if not isinstance(got, list) or len(got) != len(states):
                return Outcome.failed("observation did not return one array per state.")
            for i, (d, value) in enumerate(zip(states, got)):
                want = np.asarray(reference_observation(state_from(d)), dtype=np.float64)
                where = "a state the env reached" if kind == "rollout" else "a random state"
                problem = observation_problem(value, want, f"state {i + 1}/{len(states)} ({where}, "
                                                           f"{len(want)} robots)")
                if problem:
                    return Outcome.failed(problem)
            return Outcome.passed(f"{len(states)} states match the 48-D layout")

        return [probe], verify

    return make


# ---------------------------------------------------------------- ex3, ex4: the reward terms


def _make_term(term: str) -> Make:
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        from rlkit.answer_key.go2 import REWARD_FNS
        from rlkit.course.public.nb09_go2_lab import params_from, state_from

        reached = rollout_states(rng)
        states = reached + random_states(rng)
        params = [None, random_params(rng), random_params(rng)]  # the defaults, then two random sets
        probes = [Probe(f"{HELPERS}.term_values({term}, inputs['states'], inputs['params'])",
                        {"states": states, "params": p}) for p in params]
        reference = REWARD_FNS[term]

        def verify(results: list[ProbeResult]) -> Outcome:
            for p, res in zip(params, results):
                got = res.value if res.ok else None
                if not res.ok:
                    return Outcome.failed(f"{term} raised {res.error_line}")
                if not isinstance(got, list) or len(got) != len(states):
                    return Outcome.failed(f"{term} did not return one array per state.")
                for i, (d, value) in enumerate(zip(states, got)):
                    want = np.asarray(reference(state_from(d), params_from(p)), dtype=np.float64)
                    kind = "a state the env reached" if i < len(reached) else "a random state"
                    shown = "default params" if p is None else ", ".join(f"{k}={p[k]:.3f}" for k in RANDOMIZED)
                    problem = term_problem(term, value, want, f"state {i + 1}/{len(states)} ({kind}; {shown})")
                    if problem:
                        return Outcome.failed(problem)
            return Outcome.passed(f"{len(states)} states x {len(params)} parameter sets match")

        return probes, verify

    return make


# ---------------------------------------------------------------- ex5: the weights, and PPO walks the robot forward

THRESHOLD = 80.0  # tracking score (%): within 0.1 m/s of (0.5, 0) on average over 12 robots, falls as standing
EVAL_SECONDS = 20.0


def _to_policy(value: Any) -> tuple[Any, dict[str, list[float]] | None]:
    policy, obs_dim = go2_policy(value)
    if obs_dim != 48:
        raise ValueError(f"the policy takes {obs_dim}-D observations; the grader observes the robots through "
                         "exercise 2's 48-D layout")
    history = value.get("history") if isinstance(value.get("history"), dict) else {}
    x, err = as_array(history.get("env_steps", [])), as_array(history.get("speed_error", []))
    curve = None
    if x is not None and err is not None and x.ndim == 1 and x.shape == err.shape and len(x):
        curve = {"x": x.tolist(), "y": (100.0 * (1.0 - err / 0.5)).tolist()}
    return policy, curve


def _evaluate(policy: Any, eval_seeds: list[int]) -> float:
    from rlkit.answer_key.go2 import observation  # the grader observes through the reference 48-D layout

    return forward_score(forward_eval(policy, seconds=EVAL_SECONDS, seed=int(eval_seeds[0]) % 2**31,
                                      observation_fn=observation))


# The grader trains, in a kernel of its own, GO2_PPO with the student's PPO functions on the forward commands,
# observing through the student's observation, rewarded by the student's five terms and WEIGHTS (what
# train_forward does), and stops a seed early once its training evaluation (20 s) tracks within 0.06 m/s; a
# seed that never does hands back its best evaluated policy (a seed can peak before the last evaluation).
# the bar is 0.1 (80 %); 0.06 leaves room for the grader's other start states (0.08 over a 10-s training
# evaluation stopped a seed that then scored 78 % on the grader's 20 s; 0.061 at the last of 1.2M steps
# stopped one that scored 79 %, on a CPU whose rounding made it learn late: hence 0.06 and 1.6M steps)
EARLY_STOP = ("speed_error", "<=", 0.06)
HARNESS = Harness(("observation", *TERMS, "WEIGHTS", *ppo_checks.PPO_FUNCTIONS),
                  setup=ppo_checks.PPO_PIECES_SETUP + f"""
from dataclasses import replace as _replace

from rlkit.locomotion import GO2_PPO as _GO2_PPO, train_go2 as _train_go2

_REWARD_FNS = {{{", ".join(f"{term!r}: {term}" for term in TERMS)}}}


def _train(seed, steps, eval_every):
    config = _replace(_GO2_PPO, total_steps=int(steps), seed=int(seed), eval_every=int(eval_every),
                      stop_at_metric={EARLY_STOP!r}, keep_best_metric=("speed_error", "min"))
    run, _ = _train_go2("forward", WEIGHTS, observation_fn=observation, reward_fns=_REWARD_FNS, config=config,
                        progress=False, **_PPO)
    return run
""", workers=1)  # the Go2 env steps its robots on both cores already
TRAIN_RECIPE = "_train(inputs['seed'], inputs['steps'], inputs['eval_every']).export()"

_make_training = seeds_training_check(
    TRAIN_RECIPE, lambda budget, seed: {"steps": int(budget.train_steps), "seed": seed,
                                        "eval_every": int(budget.train_eval_every)}, _to_policy, "go2:forward",
    THRESHOLD, None, seeds=lambda budget: budget.train_seeds, n_eval=1,
    condition=f" (12 robots commanded 0.5 m/s for {EVAL_SECONDS:.0f} s)", evaluator=_evaluate,
    score_label="tracking score 100 (1 - mean |(0.5, 0) - v_xy| / 0.5) %",
    y_label="tracking score % (training evaluations)", harness=HARNESS)


# ---------------------------------------------------------------- ex6: reward hacking, diagnosed

HACKING = {  # question -> (answer, why); each question describes a reference row of data/go2/lessons.csv
    "q1": ("no_air_time", "nothing in that reward pays for a swing: the cheapest gait keeps the feet about a "
                          "centimetre above the floor (1.2 cm against 6.3 cm with feet_air_time), and the shuffle "
                          "tracks and balances worse (0.17 m/s off, a quarter of the robots fall)."),
    "q2": ("standing_pays", "standing still under a command c earns exp(-c^2 / sigma) of the tracking reward: 0.85 "
                            "at 0.2 m/s already with legged_gym's sigma 0.25 (0.96 with sigma 1, which stands too). "
                            "Walking adds at most 15 %, not worth the penalties of moving: the speed error is about "
                            "the command itself."),
    "q3": ("alive_bonus", "+5 per second for not falling is more than three times the whole tracking reward: the "
                          "return (121 against 26) is mostly the bonus and stops measuring the task, while tracking "
                          "got worse (0.07 against 0.04 m/s) and a third of the robots still fall."),
    "q4": ("healthy", "a small tracking error (0.04 m/s), swings of several centimetres and no falls: what the "
                      "reward was meant to produce."),
}

SUITE = Suite("09_go2_lab", [
    *ppo_checks.your_ppo_checks("ex1_your_ppo"),
    Check("ex2_observation", "observation_rollout", 2, _make_observation("rollout"), timeout_s=60),
    Check("ex2_observation", "observation_random", 1, _make_observation("random")),
    Check("ex3_tracking_terms", "tracking_lin_vel", 1, _make_term("tracking_lin_vel"), timeout_s=60),
    Check("ex3_tracking_terms", "tracking_ang_vel", 1, _make_term("tracking_ang_vel"), timeout_s=60),
    Check("ex4_gait_terms", "feet_air_time", 2, _make_term("feet_air_time"), timeout_s=60),
    Check("ex4_gait_terms", "foot_clearance", 1, _make_term("foot_clearance"), timeout_s=60),
    Check("ex4_gait_terms", "action_rate", 1, _make_term("action_rate"), timeout_s=60),
    Check("ex5_train_forward", "weights", 1, _make_weights),  # the public check: it needs no hidden inputs
    Check("ex5_train_forward", "ppo_go2_forward", 5, _make_training, kind="training", timeout_s=900),
    *[Check("ex6_hacking", q, 1, answers_check("HACKING", q, a, why)) for q, (a, why) in HACKING.items()],
])
