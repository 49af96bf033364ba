"""Public self-checks for 09_go2_lab: your PPO pieces from notebook 03, the observation on a hand-built state,
hand-derived values of each reward term, the weights' form and a short training run, the answers' form.

The helpers ``observations``, ``term_values``, ``state_from`` and ``go2_policy`` run inside the student's
kernel or in the grader (the self-checks and the grader's probes both call them): a ``Go2State`` crosses
between processes as a dict of arrays (see :func:`state_dict`) and is rebuilt on the other side.
``forward_score`` is the grader's measure of a forward-walking policy, public so that the notebook can
show you the number the grader will compute.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Check, Outcome, Probe, ProbeResult, Suite, answers_form_check, as_array, describe
from rlkit.course.public import nb03_ppo

HELPERS = "__import__('rlkit.course.public.nb09_go2_lab', fromlist=['observations'])"

# the 48-D layout of exercise 2, block by block: (name, width, how it is read from the state)
OBS_BLOCKS: tuple[tuple[str, int], ...] = (
    ("base_lin_vel", 3), ("base_ang_vel", 3), ("projected_gravity", 3), ("command", 3),
    ("joint_pos - default_pose", 12), ("joint_vel", 12), ("action", 12),
)
# term -> the exercise cell that writes it (the function has the term's name)
TERMS: dict[str, str] = {
    "tracking_lin_vel": "ex3_tracking_terms",
    "tracking_ang_vel": "ex3_tracking_terms",
    "feet_air_time": "ex4_gait_terms",
    "foot_clearance": "ex4_gait_terms",
    "action_rate": "ex4_gait_terms",
}
FORWARD_COMMAND = (0.5, 0.0, 0.0)

# ---------------------------------------------------------------- helpers that run in the student's kernel


def state_dict(state: Any) -> dict[str, Any]:
    """A ``Go2State`` as plain data (arrays and a float), the form in which it crosses into a kernel."""
    out: dict[str, Any] = {}
    for f in fields(state):
        value = getattr(state, f.name)
        out[f.name] = float(value) if f.name == "dt" else np.array(value, copy=True)
    return out


def state_from(d: Mapping[str, Any]) -> Any:
    """The ``Go2State`` that :func:`state_dict` wrote (fresh arrays: a function that edits them harms no other)."""
    from rlkit.envs.go2 import Go2State

    return Go2State(**{k: float(v) if k == "dt" else np.array(v, copy=True) for k, v in d.items()})


def params_from(d: Mapping[str, Any] | None) -> Any:
    """``RewardParams`` from a dict of its fields (lists become tuples); None gives the defaults."""
    from rlkit.envs.go2_rewards import RewardParams

    return RewardParams(**{k: tuple(v) if isinstance(v, list | np.ndarray) else v for k, v in (d or {}).items()})


def observations(fn: Callable[[Any], Any], states: Sequence[Mapping[str, Any]]) -> list[Any]:
    """``fn(state)`` for each state, as float arrays."""
    return [np.asarray(fn(state_from(d)), dtype=np.float64) for d in states]


def term_values(fn: Callable[[Any, Any], Any], states: Sequence[Mapping[str, Any]],
                params: Mapping[str, Any] | None = None) -> list[Any]:
    """``fn(state, params)`` for each state, as float arrays (one value per robot)."""
    p = params_from(params)
    return [np.asarray(fn(state_from(d), p), dtype=np.float64) for d in states]


def go2_policy(value: Any, producer: str = "train_forward") -> tuple[Callable[[np.ndarray], np.ndarray], int]:
    """``(batch policy, observation size)`` rebuilt from a trainer's ``.export()`` with rlkit's networks only.

    Raises TypeError/ValueError with the reason when ``value`` is not such an export.
    """
    import torch

    from rlkit.course.serialize import is_opaque
    from rlkit.envs.go2_eval import batch_policy
    from rlkit.nets import build_from_spec
    from rlkit.normalizer import RunningMeanStd

    if not isinstance(value, dict) or is_opaque(value) or not {"spec", "state_dict"} <= set(value):
        raise TypeError(f"{producer}(...).export() must be the trainer's export (spec, state_dict, obs_rms, "
                        f"history), got {describe(value, 60)}")
    spec = dict(value["spec"])
    actor = build_from_spec(spec)
    try:
        actor.load_state_dict({k: torch.as_tensor(np.asarray(v, dtype=np.float32))
                               for k, v in value["state_dict"].items()})
    except (RuntimeError, TypeError, ValueError) as exc:
        raise ValueError(f"the weights do not fit the network spec: {exc}") from None
    normalizer = None
    if value.get("obs_rms") is not None:
        normalizer = RunningMeanStd(np.asarray(value["obs_rms"]["mean"]).shape)
        normalizer.load_state_dict(value["obs_rms"])
    return batch_policy(actor.eval(), normalizer), int(spec.get("obs_dim", -1))


def forward_eval(policy: Callable[[np.ndarray], np.ndarray], seconds: float = 20.0, seed: int = 0,
                 observation_fn: Callable[[Any], Any] | None = None) -> Any:
    """The grader's evaluation: 12 robots commanded 0.5 m/s forward for ``seconds``, deterministic actions,
    each starting with the training reset noise drawn from ``seed`` (12 different trials), observed through
    exercise 2's 48-D layout, legged_gym physics.

    The grader passes the reference observation (its answer key); in your notebook pass your own,
    ``observation_fn=observation`` (rlkit has no other to give, and says so).
    """
    from rlkit.envs.go2 import go2_config
    from rlkit.envs.go2_eval import evaluate_go2

    cfg = go2_config("legged_gym", "forward", "legged_gym")
    return evaluate_go2(policy, cfg, commands=np.tile(FORWARD_COMMAND, (12, 1)), seconds=seconds, seed=seed,
                        reset_noise=True, observation_fn=observation_fn)


def self_check_run(export: Any, observation_fn: Callable[[Any], Any]) -> dict[str, Any]:
    """What the public training check judges, from the student's kernel: the trainer's export and the 2-s
    :func:`forward_score` of its policy observed through the student's ``observation_fn``."""
    out: dict[str, Any] = {"export": export, "score": None}
    try:
        policy, obs_dim = go2_policy(export)
    except (TypeError, ValueError):
        return out  # the verdict names the problem
    if obs_dim == 48:
        out["score"] = forward_score(forward_eval(policy, seconds=2.0, observation_fn=observation_fn))
    return out


def forward_score(result: Any) -> float:
    """The tracking score in percent of a :func:`forward_eval`, 100 (1 - e / 0.5): e the mean over the robots of
    |(0.5, 0) - v_xy| (m/s), v_xy a robot's mean planar velocity after the first second, a robot that fell
    counted as standing still. 100 is perfect tracking, 0 is standing (or falling), 80 is 0.1 m/s off on
    average (``Go2EvalResult.tracking_score``, on the forward command)."""
    if not np.allclose(result.commands[:, :2], FORWARD_COMMAND[:2]):
        raise ValueError("forward_score scores an evaluation of the forward command (forward_eval's); use "
                         "result.tracking_score() for other commands")
    return result.tracking_score()


def weights_problem(weights: Any, reward_fns: Any) -> str:
    """'' when WEIGHTS is a dict of finite numbers over known terms and ``reward_fns`` ({name: callable?})
    holds your five terms; else what is wrong."""
    from rlkit.envs.go2_rewards import TERM_NAMES

    if not isinstance(reward_fns, dict) or set(reward_fns) != set(TERMS) or not all(reward_fns.values()):
        got = sorted(reward_fns) if isinstance(reward_fns, dict) else describe(reward_fns, 60)
        return f"REWARD_FNS must map the five term names {sorted(TERMS)} to your functions, got {got}."
    if not isinstance(weights, dict) or not weights:
        return f"WEIGHTS must be a dict {{term name: weight}}, got {describe(weights, 60)}."
    unknown = sorted(set(weights) - set(TERM_NAMES) - set(TERMS))
    if unknown:
        return f"WEIGHTS names unknown terms {unknown}; the known ones are {sorted(TERM_NAMES)}."
    bad = [k for k, w in weights.items() if isinstance(w, bool) or not isinstance(w, int | float)
           or not math.isfinite(w)]
    if bad:
        return f"weights must be finite numbers: {bad}."
    return ""


def weights_probe(scope: Mapping[str, Any]) -> dict[str, Any]:
    """What the weights checks judge, from the kernel's namespace: WEIGHTS, and which REWARD_FNS are functions."""
    if "WEIGHTS" not in scope:
        raise NotImplementedError("Exercise ex5_train_forward: WEIGHTS is not defined yet.")
    fns = scope.get("REWARD_FNS")
    return {"weights": scope["WEIGHTS"],
            "fns": {k: callable(f) for k, f in fns.items()} if isinstance(fns, dict) else fns}


WEIGHTS_PROBE = f"{HELPERS}.weights_probe(globals())"


def weights_verdict(weights: Mapping[str, float]) -> Outcome:
    """The lessons of section 7 applied to a weights dict: track, lift the feet, no alive bonus."""
    w = {k: float(v) for k, v in weights.items()}
    if w.get("tracking_lin_vel", 0.0) <= 0:
        return Outcome.failed("tracking_lin_vel needs a positive weight: it is the task.")
    lifts = w.get("feet_air_time", 0.0) > 0 or w.get("foot_clearance", 0.0) < 0 or w.get("feet_height", 0.0) < 0
    if not lifts:
        return Outcome.failed("nothing asks the feet to leave the ground (feet_air_time > 0, or foot_clearance / "
                              "feet_height < 0): lesson 1 shows the shuffle that follows.")
    if w.get("alive", 0.0) > 0:
        return Outcome.failed("a positive alive bonus pays for standing (lesson 3); leave it out.")
    return Outcome.passed("tracks, lifts the feet, no alive bonus")


# ---------------------------------------------------------------- ex2: the observation on a hand-built state


def _blank(n: int, **values: Any) -> dict[str, Any]:
    from rlkit.envs.go2 import Go2State

    return state_dict(Go2State.blank(n, **values))


def _obs_case() -> tuple[dict[str, Any], np.ndarray]:
    """Two robots whose every observed quantity is distinct, so a block in the wrong place shows, and their
    observation worked out on paper from the same numbers (data for this one state, not a function of states:
    the release holds no function that computes exercise 2's answer)."""
    from rlkit.envs.go2 import DEFAULT_POSES

    pose = np.asarray(DEFAULT_POSES["legged_gym"])
    k = np.arange(12) / 100.0
    lin, ang = [[0.5, 0.1, -0.02], [-0.3, 0.2, 0.01]], [[0.05, -0.04, 0.3], [0.0, 0.1, -0.6]]
    gravity, command = [[0.1, 0.0, -0.995], [0.0, -0.2, -0.98]], [[0.5, 0.0, 0.2], [-0.4, 0.3, -0.5]]
    offset, joint_vel, action = [0.1 + k, -k], [1.0 + k, -2.0 + k], [0.2 - k, 0.5 * k]  # offset: q - q0
    state = _blank(2, base_lin_vel=lin, base_ang_vel=ang, projected_gravity=gravity, command=command,
                   joint_pos=[pose + o for o in offset], joint_vel=joint_vel, action=action,
                   last_action=np.full((2, 12), 9.0))
    expected = np.hstack([np.asarray(block, dtype=np.float64) for block in
                          (lin, ang, gravity, command, offset, joint_vel, action)])
    return state, expected


def observation_problem(got: Any, want: np.ndarray, label: str) -> str:
    """'' when the observation matches; else which block of the table is off."""
    arr = as_array(got)
    if arr is None:
        return f"{label}: observation must return an array of numbers, got {describe(got)}."
    if arr.shape != want.shape:
        return f"{label}: expected shape {want.shape} (robots, 48), got {arr.shape}."
    start = 0
    for name, width in OBS_BLOCKS:
        block = slice(start, start + width)
        if not np.allclose(arr[:, block], want[:, block], rtol=1e-5, atol=1e-5):
            return (f"{label}: columns {start}-{start + width - 1} should hold {name}: expected "
                    f"{describe(want[0, block])} for robot 0, got {describe(arr[0, block])}.")
        start += width
    return ""


def _make_observation(rng: np.random.Generator, budget: Budget):
    state, expected = _obs_case()
    probe = Probe(f"{HELPERS}.observations(observation, inputs['states'])", {"states": [state]})
    # the dtype as returned (the probe above reads the values as float64)
    dtype = Probe(f"str(__import__('numpy').asarray(observation({HELPERS}.state_from(inputs['state']))).dtype)",
                  {"state": state})

    def verify(results: list[ProbeResult]) -> Outcome:
        got = results[0].value
        if not isinstance(got, list) or len(got) != 1:
            return Outcome.failed("observation did not return one array per state.")
        problem = observation_problem(got[0], expected, "two hand-built robots")
        if problem:
            return Outcome.failed(problem)
        if results[1].value != "float32":
            return Outcome.failed(f"two hand-built robots: the values are right but the dtype is {results[1].value}; "
                                  "return float32, the dtype the env's observation space and the policy's network "
                                  "use.")
        return Outcome.passed()

    return [probe, dtype], verify


# ---------------------------------------------------------------- ex3, ex4: the terms, hand-derived

# term -> (state values for two robots, params, expected per robot, what): derived on paper
TERM_CASES: dict[str, list[tuple[dict[str, Any], dict[str, Any], list[float], str]]] = {
    "tracking_lin_vel": [(
        {"command": [[0.5, 0.0, 0.3], [0.2, -0.1, 0.0]], "base_lin_vel": [[0.3, 0.1, 0.05], [0.2, -0.1, 0.4]]},
        {"tracking_sigma": 0.25}, [math.exp(-0.2), 1.0],
        "err^2 = 0.2^2 + 0.1^2 = 0.05 -> exp(-0.05 / 0.25); robot 1 tracks exactly (v_z does not count)"), (
        {"command": [[0.5, 0.0, 0.0], [0.0, 0.2, 0.0]], "base_lin_vel": [[0.3, 0.1, 0.5], [0.0, -0.1, 0.0]]},
        {"tracking_sigma": 0.1}, [math.exp(-0.5), math.exp(-0.9)],
        "a narrower sigma 0.1 (sigma is a parameter): err^2 = 0.2^2 + 0.1^2 = 0.05 -> exp(-0.05 / 0.1); "
        "robot 1: err^2 = 0^2 + 0.3^2 = 0.09 -> exp(-0.09 / 0.1)")],
    "tracking_ang_vel": [(
        {"command": [[0.5, 0.0, 0.5], [0.0, 0.0, -1.0]], "base_ang_vel": [[0.3, 0.2, 0.0], [0.0, 0.0, -0.5]]},
        {"tracking_sigma": 0.5}, [math.exp(-0.5), math.exp(-0.5)],
        "yaw-rate error 0.5 on both robots -> exp(-0.25 / 0.5) (roll and pitch rates do not count)"), (
        {"command": [[0.0, 0.0, 0.2], [0.3, 0.0, -0.4]], "base_ang_vel": [[0.1, 0.3, 0.0], [0.0, 0.0, 0.2]]},
        {"tracking_sigma": 1.0}, [math.exp(-0.04), math.exp(-0.36)],
        "a wide sigma 1.0 (sigma is a parameter): yaw-rate errors 0.2 and -0.6 -> exp(-0.04 / 1), "
        "exp(-0.36 / 1)")],
    "feet_air_time": [(
        {"command": [[0.5, 0.0, 0.0], [0.05, 0.0, 1.0]], "first_contact": [[True, False, False, True]] * 2,
         "touchdown_air_time": [[0.6, 0.0, 0.0, 0.3], [0.6, 0.0, 0.0, 0.3]]},
        {"air_time_target": 0.5, "command_threshold": 0.1}, [-0.1, 0.0],
        "(0.6 - 0.5) + (0.3 - 0.5) = -0.1; robot 1's planar command 0.05 is below the threshold: 0"), (
        {"command": [[0.25, 0.0, 0.0], [0.3, 0.4, 0.0]], "first_contact": [[True, True, False, False]] * 2,
         "touchdown_air_time": [[0.5, 0.1, 0.9, 0.0], [0.5, 0.1, 0.9, 0.0]]},
        {"air_time_target": 0.2, "command_threshold": 0.3}, [0.0, 0.2],
        "target 0.2 s, threshold 0.3 m/s (both are parameters): robot 0's planar command 0.25 is below the "
        "threshold: 0; robot 1's is 0.5: (0.5 - 0.2) + (0.1 - 0.2) = 0.2 (feet 2 and 3 did not touch down)")],
    "foot_clearance": [(
        {"foot_height": [[0.1, 0.0, 0.02, 0.1], [0.0, 0.0, 0.0, 0.0]],
         "foot_vel": [[[0.25, 0.0, 0.3], [0.6, 0.8, 0.0], [0.0, 0.0, 0.5], [0.0, 4.0, 0.0]], [[0.0, 0.0, 0.0]] * 4]},
        {"foot_clearance_target": 0.1}, [0.1, 0.0],
        "|0.1 - 0.1| sqrt(0.25) + |0 - 0.1| sqrt(1) + |0.02 - 0.1| sqrt(0) + 0 = 0.1 (v_z does not count); "
        "robot 1 stands still: 0"), (
        {"foot_height": [[0.0, 0.15, 0.05, 0.1], [0.0, 0.05, 0.05, 0.05]],
         "foot_vel": [[[0.0, 0.25, 0.3], [2.4, 3.2, -1.0], [3.0, 4.0, 0.0], [0.096, 0.128, 0.0]],
                      [[0.0, 0.09, 0.12], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]]},
        {"foot_clearance_target": 0.05}, [0.245, 0.015],
        "target 0.05 m (a parameter), planar speeds 0.25, 4, 5 and 0.16 m/s: 0.05 sqrt(0.25) + 0.1 sqrt(4) + "
        "0 sqrt(5) + 0.05 sqrt(0.16) = 0.025 + 0.2 + 0 + 0.02 = 0.245 (without the root: 0.4205); robot 1 "
        "swings one foot at 0.09 m/s planar (v_z 0.12 does not count): 0.05 sqrt(0.09) = 0.015")],
    "action_rate": [(
        {"action": [np.full(12, 0.1), np.full(12, -0.5)], "last_action": [np.zeros(12), np.full(12, -0.5)]},
        {}, [0.12, 0.0], "12 x 0.1^2 = 0.12; robot 1 repeats its action: 0")],
}


def term_problem(term: str, got: Any, want: np.ndarray, label: str) -> str:
    """'' when ``got`` is ``want`` (one value per robot); else what is wrong."""
    arr = as_array(got)
    if arr is None or arr.shape != want.shape:
        shape = None if arr is None else arr.shape
        return f"{label}: {term} must return one number per robot, shape {want.shape}; got {shape}."
    if not np.allclose(arr, want, rtol=1e-5, atol=1e-6):
        i = int(np.argmax(np.abs(arr - want)))
        return f"{label}: robot {i}: expected {want[i]:.6f}, got {arr[i]:.6f}."
    return ""


def _make_term(term: str):
    def make(rng: np.random.Generator, budget: Budget) -> tuple[list[Probe], Any]:
        cases = TERM_CASES[term]
        probes = [Probe(f"{HELPERS}.term_values({term}, inputs['states'], inputs['params'])",
                        {"states": [_blank(2, **values)], "params": params}) for values, params, _, _ in cases]

        def verify(results: list[ProbeResult]) -> Outcome:
            for res, (_, params, want, what) in zip(results, cases):
                got = res.value
                if not isinstance(got, list) or len(got) != 1:
                    return Outcome.failed(f"{term} did not return one array per state.")
                problem = term_problem(term, got[0], np.asarray(want), f"{what} ({params or 'default params'})")
                if problem:
                    return Outcome.failed(problem)
            return Outcome.passed("hand-derived cases match")

        return probes, verify

    return make


# ---------------------------------------------------------------- ex5: weights and a short training run

TRAIN_PROBE = "train_forward(inputs['seed'], inputs['steps'], progress=False).export()"
SELF_CHECK_TRAIN_PROBE = f"{HELPERS}.self_check_run({TRAIN_PROBE}, observation)"


def _make_weights(rng: np.random.Generator, budget: Budget):
    probe = Probe(WEIGHTS_PROBE)

    def verify(results: list[ProbeResult]) -> Outcome:
        value = results[0].value
        weights = value.get("weights") if isinstance(value, dict) else None
        fns = value.get("fns") if isinstance(value, dict) else None
        problem = weights_problem(weights, fns)
        return Outcome.failed(problem) if problem else weights_verdict(weights)

    return [probe], verify


def _make_training(rng: np.random.Generator, budget: Budget):
    from rlkit.course.exercise import SHOW_ON_PASS

    steps = min(int(budget.train_steps), 2 * 256 * 24)  # the self-check only proves the pieces fit together

    def verify(results: list[ProbeResult]) -> Outcome:
        value = results[0].value if isinstance(results[0].value, dict) else {}
        export = value.get("export")
        try:
            _, obs_dim = go2_policy(export)
        except (TypeError, ValueError) as exc:
            return Outcome.failed(str(exc))
        if obs_dim != 48:
            return Outcome.failed(f"the policy takes {obs_dim}-D observations; it must be trained on your 48-D "
                                  "observation (observation_fn=observation).")
        history = export.get("history") or {}
        if "speed_error" not in history:
            return Outcome.failed("the history has no Go2 measures: train with train_go2 (it evaluates the robots).")
        score = value.get("score")
        return Outcome.passed(f"PPO trains on your terms ({steps:,} steps here, grader's 2-s score {score:.0f} % "
                              "through your observation; the grader trains longer)",
                              **{SHOW_ON_PASS: True})  # the self-check prints the score, not only PASS

    return [Probe(SELF_CHECK_TRAIN_PROBE, {"steps": steps, "seed": 0})], verify


# ---------------------------------------------------------------- ex6: reward hacking, diagnosed

DIAGNOSES = ("no_air_time", "standing_pays", "alive_bonus", "healthy")
QUESTIONS = ("q1", "q2", "q3", "q4")


_make_answered = answers_form_check("HACKING", {q: DIAGNOSES for q in QUESTIONS}, "healthy")


TERM_HINTS = {
    "tracking_lin_vel": "a kernel of the squared planar velocity error: 1 on the command, falling off with the "
                        "error; only x and y count (not v_z), and sigma is a parameter (params), never a number of "
                        "yours: the cases use several.",
    "tracking_ang_vel": "the same kernel on the yaw-rate error alone (roll and pitch rates do not count), with the "
                        "same sigma from params.",
    "feet_air_time": "paid only at a touchdown (first contact): each landing foot earns its swing time minus the "
                     "target, negative for short swings; nothing while the planar command is below the threshold. "
                     "Target and threshold come from params.",
    "foot_clearance": "per foot, the height error times the square root of its planar speed (the norm of v_xy, not "
                      "v_z): a standing foot costs nothing, and without the root a fast foot costs far too much; "
                      "the target height comes from params.",
    "action_rate": "the squared change of every action since the last step, summed over the 12 joints (not "
                   "averaged).",
}

SUITE = Suite("09_go2_lab", [
    *nb03_ppo.your_ppo_checks("ex1_your_ppo"),
    Check("ex2_observation", "observation", 3, _make_observation,
          hint="the table's blocks side by side, in its order, one row per robot; joint positions relative to the "
               "default pose, not as they are; float32, like the env's observations."),
    *[Check(cell, term, 1, _make_term(term), hint=TERM_HINTS[term]) for term, cell in TERMS.items()],
    Check("ex5_train_forward", "weights", 1, _make_weights,
          hint="WEIGHTS: a dict {term: weight}; positive tracking, a term that lifts the feet, no alive bonus."),
    Check("ex5_train_forward", "training_runs", 5, _make_training, kind="training",
          hint="train_go2 trains on exactly what you hand it: your observation function (the student edition has "
               "no other), your reward terms and WEIGHTS, GO2_PPO with this seed and step count, your PPO pieces "
               "and the keyword arguments; it returns a pair, and the run is its first element."),
    Check("ex6_hacking", "answered", 4, _make_answered,
          hint="each answer is one of the four diagnoses listed above the cell, as a string."),
])
