"""Training the Go2 to walk on command with rlkit PPO: the recipe, the measures, and saved policies.

``train_go2(commands, reward)`` trains :func:`rlkit.onpolicy.ppo.train_ppo` on the batched
:class:`~rlkit.envs.go2.Go2VecEnv` (256 robots) with ``GO2_PPO`` (rsl_rl / legged_gym's recipe sized for a
CPU: 24 steps per robot, 5 epochs of 4 minibatches, KL-adaptive learning rate, [128, 128] ELU) and, at every
evaluation, runs :func:`~rlkit.envs.go2_eval.evaluate_go2` on 12 deterministic robots: the curve records
tracking errors, falls and foot clearance, not only the shaped return. ``save_go2_policy`` /
``load_go2_policy`` store a trained policy as a plain ``.npz`` (weights, normalizer, task config) that
loads without pickle.

The observation and the five reward terms that notebook 09 asks for (``observation_fn``, ``reward_fns``) are
arguments of every function here that builds a Go2 env. Left out, they are an error that says which function
to pass, in every install; the instructor-only answer key (``rlkit.answer_key.go2``) is used only where asked
for (``"reference"``, or the switch ``RLKIT_REFERENCE_ANSWERS=1`` that ``rlkit go2 train|eval|lessons`` and
``rlkit bench`` turn on; see :mod:`rlkit.resolve`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rlkit.atomic import atomic_open
from rlkit.envs.go2 import Go2Config, ObservationFn, RewardParams, go2_config
from rlkit.envs.go2_eval import Go2EvalResult, batch_policy, evaluate_go2
from rlkit.envs.go2_rewards import REWARD_PRESETS, TERM_NAMES, reward_weights
from rlkit.export import export_policy
from rlkit.nets import build_from_spec
from rlkit.normalizer import RunningMeanStd
from rlkit.onpolicy.ppo import PPOConfig, PPOResult, train_ppo

__all__ = [
    "FORWARD_EVAL_COMMANDS",
    "GO2_PPO",
    "JOYSTICK_EVAL_COMMANDS",
    "LESSONS",
    "Lesson",
    "go2_metrics",
    "load_go2_policy",
    "save_go2_policy",
    "train_go2",
    "train_lesson",
]

# rsl_rl's PPO for legged_gym (clip 0.2, 5 epochs x 4 minibatches, 24 steps per env, lr 1e-3 adapted to a
# KL of 0.01, entropy 0.01, gamma 0.99, lambda 0.95, grad norm 1) with the network the 2-core budget allows
# ([128, 128] ELU: [512, 256, 128] halves the throughput) and a smaller initial action noise (std 0.6;
# actions are clipped to [-1, 1] x 0.5 rad). Measured: forward 0.5 m/s tracked with no falls after ~1M steps.
GO2_PPO = PPOConfig(
    num_envs=256, num_steps=24, total_steps=3_000_000, learning_rate=1e-3, desired_kl=0.01, update_epochs=5,
    num_minibatches=4, ent_coef=0.01, max_grad_norm=1.0, hidden=(128, 128), activation="ELU",
    log_std_init=-0.5, eval_every=500_000, eval_episodes=1, gamma=0.99, gae_lambda=0.95, checkpoint_every=1_000_000,
)

# what the targets are measured on: 12 robots, each holding one command for 20 s
FORWARD_EVAL_COMMANDS = np.tile([0.5, 0.0, 0.0], (12, 1))
JOYSTICK_EVAL_COMMANDS = np.array(
    [[v, 0.0, 0.0] for v in (-1.0, -0.5, 0.5, 1.0)]
    + [[0.0, v, 0.0] for v in (-0.5, -0.25, 0.25, 0.5)]
    + [[0.0, 0.0, v] for v in (-1.0, -0.5, 0.5, 1.0)]
)


def eval_commands_for(commands: str | np.ndarray) -> np.ndarray:
    """The evaluation commands of a command preset: the fixed one for "forward", the joystick set otherwise."""
    if not isinstance(commands, str):
        return np.asarray(commands, dtype=np.float64).reshape(-1, 3)
    return FORWARD_EVAL_COMMANDS if commands == "forward" else JOYSTICK_EVAL_COMMANDS


def go2_metrics(result: Go2EvalResult) -> dict[str, float]:
    """The scalars the targets are stated in, from one :func:`evaluate_go2` run.

    ``lin_vel_error``: mean over robots and recorded steps of |c_xy - v_xy| (m/s); ``speed_error``: mean over
    robots of |c_xy - mean v_xy| (how far the average velocity is off); ``yaw_error`` (rad/s) (robots that
    fell before the warm-up ended are left out of the errors: read them with ``fall_rate``);
    ``fall_rate``; ``foot_clearance`` (m, mean swing peak); ``power`` (W).
    """
    counted = result.alive.copy()
    counted[: result.warmup_steps] = False
    err = np.linalg.norm(result.commands[None, :, :2] - result.base_velocity[:, :, :2], axis=2)  # (T, N)
    n = counted.sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        per_robot = np.where(n > 0, (err * counted).sum(0) / np.maximum(n, 1), np.nan)  # nan: fell in the warm-up
    clearance = result.foot_clearance
    return {
        "lin_vel_error": float(np.nanmean(per_robot)) if np.isfinite(per_robot).any() else float("nan"),
        "speed_error": float(np.mean(np.linalg.norm(result.commands[:, :2] - result.measured[:, :2], axis=1))),
        "yaw_error": float(np.mean(result.tracking_error[:, 2])),
        "fall_rate": result.fall_rate,
        "foot_clearance": float(np.nanmean(clearance)) if np.isfinite(clearance).any() else 0.0,
        "power": float(np.mean(result.power)),
    }


def go2_eval_fn(config: Go2Config, commands: np.ndarray, observation_fn: ObservationFn | None = None,
                seconds: float = 20.0) -> Callable[[Any, Any], dict[str, float]]:
    """An ``eval_fn`` for ``train_ppo``: the :func:`go2_metrics` of the current deterministic policy (robots
    start with the training reset noise, so the 12 copies of a forward command are 12 different trials)."""

    def measure(actor: Any, obs_rms: Any) -> dict[str, float]:
        policy = batch_policy(actor, obs_rms)
        return go2_metrics(evaluate_go2(policy, config, commands=commands, seconds=seconds,
                                        observation_fn=observation_fn, reset_noise=True))

    return measure


def train_go2(
    commands: str = "forward",
    reward: str | Mapping[str, float] | None = None,
    *,
    physics: str = "legged_gym",
    reward_params: RewardParams | None = None,
    observation_fn: ObservationFn | None = None,
    reward_fns: Mapping[str, Callable[..., np.ndarray]] | None = None,
    config: PPOConfig | None = None,
    env_overrides: Mapping[str, Any] | None = None,
    eval_commands: np.ndarray | None = None,
    eval_seconds: float = 20.0,
    **train_kwargs: Any,
) -> tuple[PPOResult, Go2Config]:
    """Train PPO on Go2 robots following ``commands`` (a ``COMMAND_PRESETS`` name) under ``reward`` (a
    ``REWARD_PRESETS`` name or a weights dict); returns the result and the task config it trained on.
    ``observation_fn(state)`` and ``reward_fns`` ({term name: fn(state, params)}, replacing or adding to
    the library's terms) are yours to write (notebook 09); left out, an error asks for yours (the answer
    key's only where asked for, see :mod:`rlkit.resolve`).

    The history holds ``eval_return`` and the :func:`go2_metrics` at every evaluation; ``train_kwargs`` go to
    ``train_ppo`` (``logger``, ``dashboard``, ``checkpoint_dir``, ``progress``).
    """
    overrides = dict(env_overrides or {})
    if reward_params is not None:
        overrides["reward_params"] = reward_params
    known = {*TERM_NAMES, *dict(reward_fns or {})}
    env_cfg = go2_config(physics, commands, reward, known_terms=known, **overrides)
    cfg = config or GO2_PPO
    cmds = eval_commands_for(commands) if eval_commands is None else np.asarray(eval_commands).reshape(-1, 3)
    env_kwargs: dict[str, Any] = {"config": env_cfg}
    if observation_fn is not None:
        env_kwargs["observation_fn"] = observation_fn
    if reward_fns is not None:
        env_kwargs["reward_fns"] = dict(reward_fns)
    result = train_ppo(f"go2:{commands}:{physics}" if isinstance(commands, str) else "go2:omni", cfg,
                       env_kwargs=env_kwargs, eval_fn=go2_eval_fn(env_cfg, cmds, observation_fn, eval_seconds),
                       **train_kwargs)
    return result, env_cfg


# -- saved policies -----------------------------------------------------------------------------------------


def _config_to_json(cfg: Go2Config) -> str:
    d = asdict(cfg)
    d["reward"] = dict(cfg.reward)
    return json.dumps(d, sort_keys=True)


def _config_from_json(text: str) -> Go2Config:
    d = json.loads(text)
    d["reward_params"] = RewardParams(**{k: tuple(v) if isinstance(v, list) else v
                                         for k, v in d["reward_params"].items()})
    for key in ("default_pose", "command_ranges"):
        d[key] = tuple(tuple(x) if isinstance(x, list) else x for x in d[key])
    return Go2Config(**d)


def save_go2_policy(path: str | Path, result: PPOResult, config: Go2Config, meta: Mapping[str, Any] | None = None,
                    ) -> Path:
    """Write the actor, its frozen normalizer, the task config and ``meta`` to one ``.npz`` (atomically)."""
    exported = export_policy(result.actor, result.obs_normalizer, result.history)
    arrays: dict[str, np.ndarray] = {f"state/{k}": v for k, v in exported["state_dict"].items()}
    if exported["obs_rms"] is not None:
        arrays["obs_rms/mean"] = exported["obs_rms"]["mean"]
        arrays["obs_rms/var"] = exported["obs_rms"]["var"]
        arrays["obs_rms/count"] = np.array(exported["obs_rms"]["count"])
    arrays["spec_json"] = np.array(json.dumps(exported["spec"]))
    arrays["config_json"] = np.array(_config_to_json(config))
    arrays["meta_json"] = np.array(json.dumps(dict(meta or {}), default=float))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "wb") as f:
        np.savez_compressed(f, **arrays)
    return path


def load_go2_policy(path: str | Path) -> tuple[Callable[[np.ndarray], np.ndarray], Go2Config, dict[str, Any]]:
    """``(policy, config, meta)`` from :func:`save_go2_policy`'s file: a deterministic batch policy
    ((N, D) observations -> (N, 12) actions), the task config it was trained on, and its metadata."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no Go2 policy at {path}; train one with `rlkit go2 train` or use "
                                "rlkit.data.data_path('go2/joystick_policy.npz')")
    with np.load(path, allow_pickle=False) as z:
        state = {k[len("state/"):]: z[k] for k in z.files if k.startswith("state/")}
        rms = None
        if "obs_rms/mean" in z.files:
            rms = {"mean": z["obs_rms/mean"], "var": z["obs_rms/var"], "count": float(z["obs_rms/count"])}
        spec = json.loads(str(z["spec_json"]))
        config = _config_from_json(str(z["config_json"]))
        meta = json.loads(str(z["meta_json"]))
    actor = build_from_spec(spec)
    actor.load_state_dict({k: torch.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in state.items()})
    normalizer = None
    if rms is not None:
        normalizer = RunningMeanStd(rms["mean"].shape)
        normalizer.load_state_dict(rms)
    return batch_policy(actor.eval(), normalizer), config, meta


def train_go2_reference(
    commands: str = "joystick",
    reward: str = "legged_gym",
    *,
    name: str | None = None,
    steps: int = 20_000_000,
    seeds: list[int] | tuple[int, ...] = (0,),
    eval_every: int = 1_000_000,
    checkpoint_dir: str | Path | None = None,
    reward_changes: Mapping[str, float] | None = None,
    init_checkpoint: str | Path | None = None,
    init_note: str = "",
    log: Callable[[str], None] = print,
    observation_fn: ObservationFn | None = None,
    reward_fns: Mapping[str, Callable[..., np.ndarray]] | None = None,
) -> list[Path]:
    """What ``rlkit go2 train`` runs: train each seed, write ``data/go2/<name>_curve.csv`` (every seed's
    evaluations) and ``data/go2/<name>_policy.npz`` (the first seed's policy), both with provenance.

    ``init_checkpoint``: a checkpoint of an earlier stage (e.g. trained with other weights) that the first
    seed resumes from, as the next stage of a curriculum; ``init_note`` says how it was made.
    ``observation_fn``, ``reward_fns``: as for :func:`train_go2` (the command line turns the switch
    ``RLKIT_REFERENCE_ANSWERS`` on: the answer key's).
    """
    from rlkit import data
    from rlkit.checkpoint import start_stage_from

    name = name or commands
    changes = dict(reward_changes or {})
    weights = {k: w for k, w in reward_weights(reward, **changes).items() if w != 0.0}
    command = (f"rlkit go2 train --commands {commands} --reward {reward} --name {name} --steps {steps} "
               f"--seeds {' '.join(map(str, seeds))} --eval-every {eval_every}"
               + "".join(f" --weight {k}={v:g}" for k, v in changes.items()))
    stage = ""
    if init_checkpoint is not None:
        if checkpoint_dir is None:
            raise ValueError("--init-checkpoint needs --checkpoint-dir (the run resumes from a copy in it)")
        target = Path(checkpoint_dir) / f"seed{seeds[0]}"
        target.mkdir(parents=True, exist_ok=True)
        if not any(target.glob("ckpt_*.pt")):  # a rerun resumes from its own newer checkpoints instead
            start_stage_from(init_checkpoint, target)
        command += f" --init-checkpoint {init_checkpoint}"
        stage = f"; stage 2 of a curriculum, resumed from {Path(init_checkpoint).name} ({init_note})"
    rows: list[dict[str, Any]] = []
    written: list[Path] = []
    for seed in seeds:
        cfg = replace(GO2_PPO, total_steps=steps, eval_every=eval_every, seed=seed)
        ckpt = None if checkpoint_dir is None else Path(checkpoint_dir) / f"seed{seed}"
        result, env_cfg = train_go2(commands, weights, config=cfg, checkpoint_dir=ckpt, progress=True,
                                    observation_fn=observation_fn, reward_fns=reward_fns)
        h = result.history
        rows += data.history_rows(h, seed)
        last = {k: round(h[k][-1], 4) for k in h}
        log(f"seed {seed}: {result.env_steps} steps in {result.wall_time / 60:.1f} min "
            f"({result.steps_per_s:.0f} steps/s of training); final {last}")
        if seed == seeds[0]:
            rel = f"go2/{name}_policy.npz"
            path = save_go2_policy(data.data_dir() / rel, result, env_cfg,
                                   {"commands": commands, "reward": reward, "seed": seed, "env_steps": result.env_steps,
                                    "wall_time": result.wall_time, "final": last})
            data.register(rel, {"command": command, "seeds": [seed],
                                "notes": f"PPO (rlkit.locomotion.GO2_PPO) on go2:{commands}, reward {weights}; "
                                         f"final evaluation {last}{stage}"})
            written.append(path)
    written.append(data.write_curve(f"go2/{name}_curve.csv", rows, {
        "command": command, "seeds": list(seeds),
        "notes": "evaluate_go2 every eval_every steps: 12 robots, 20 s each, fixed commands "
                 f"(rlkit.locomotion.eval_commands_for), the training reset noise{stage}"}))
    for path in written:
        log(f"wrote {path}")
    return written


# -- reward-hacking lessons -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Lesson:
    """A short run that shows one way a reward is gamed: train it next to ``baseline`` and compare ``watch``.

    ``commands``: a command preset or three (lo, hi) ranges; ``reward``: the weights; ``reward_params``:
    shape parameters (e.g. the tracking sigma); ``eval_commands``: what the comparison measures on.
    """

    title: str
    commands: str | tuple[tuple[float, float], ...]
    reward: Mapping[str, float]
    watch: tuple[str, ...]
    expect: str
    reward_params: RewardParams = field(default_factory=RewardParams)
    eval_commands: tuple[tuple[float, float, float], ...] = tuple(map(tuple, FORWARD_EVAL_COMMANDS.tolist()))


_LG = REWARD_PRESETS["legged_gym"]
_SMALL_EVAL = tuple((v, 0.0, 0.0) for v in (-0.3, -0.2, -0.1, 0.1, 0.2, 0.3) for _ in range(2))

LESSONS: dict[str, Lesson] = {
    "baseline": Lesson(
        "legged_gym's weights, forward 0.5 m/s", "forward", dict(_LG), ("speed_error", "foot_clearance"),
        "walks at the command with ~8 cm swings"),
    "no_air_time": Lesson(
        "no feet_air_time term", "forward", {k: w for k, w in _LG.items() if k != "feet_air_time"},
        ("foot_clearance", "speed_error"), "a shuffle: ~1 cm of foot lift (and worse tracking, some falls)"),
    "small_commands": Lesson(
        "vx commands in [-1, 1], sigma 0.25, measured at small commands", "x", dict(_LG), ("speed_error",),
        "standing still already pays exp(-c^2 / 0.25) = 0.70-0.96 of the tracking reward at 0.1-0.3 m/s: it "
        "stands under small commands too (the trap is there at the common default sigma)", eval_commands=_SMALL_EVAL),
    "wide_sigma": Lesson(
        "vx commands in [-1, 1], tracking sigma 1.0, measured at small commands", "x", dict(_LG),
        ("speed_error",), "standing still pays exp(-c^2 / sigma) = 0.91-0.99 of the tracking reward at "
        "0.1-0.3 m/s: it stands (or creeps) under small commands", reward_params=RewardParams(tracking_sigma=1.0),
        eval_commands=_SMALL_EVAL),
    "alive_bonus": Lesson(
        "+ an alive bonus (weight 5)", "forward", {**_LG, "alive": 5.0}, ("speed_error", "eval_return"),
        "long episodes and a high return for standing: the bonus outweighs the tracking reward"),
}


def train_lesson(name: str, steps: int = 2_000_000, seed: int = 0, **train_kwargs: Any,
                 ) -> tuple[PPOResult, Go2Config]:
    """Train one of ``LESSONS`` with ``GO2_PPO`` for ``steps`` (the history holds its go2_metrics).

    ``train_kwargs`` go to :func:`train_go2`: in the student edition pass your ``observation_fn`` and
    ``reward_fns`` (the lessons' rewards use your tracking and gait terms) and your PPO functions.
    """
    if name not in LESSONS:
        raise KeyError(f"unknown lesson {name!r}; choose one of {sorted(LESSONS)}")
    lesson = LESSONS[name]
    cfg = replace(GO2_PPO, total_steps=steps, eval_every=max(steps // 4, 1), seed=seed)
    return train_go2(lesson.commands, dict(lesson.reward), reward_params=lesson.reward_params, config=cfg,
                     eval_commands=np.array(lesson.eval_commands), **train_kwargs)


def train_lessons_reference(names: list[str] | None = None, steps: int = 2_000_000, seed: int = 0,
                            log: Callable[[str], None] = print, **train_kwargs: Any) -> Path:
    """What ``rlkit go2 lessons`` runs: every lesson for ``steps``, written to ``data/go2/lessons.csv``
    (``train_kwargs``, e.g. ``observation_fn`` and ``reward_fns``, go to :func:`train_lesson`)."""
    from rlkit import data

    names = list(LESSONS) if names is None else names
    rows: list[dict[str, Any]] = []
    for name in names:
        result, _ = train_lesson(name, steps, seed, progress=False, **train_kwargs)
        h = result.history
        for i, step in enumerate(h["env_steps"]):
            rows.append({"lesson": name, "seed": seed, "env_steps": int(step),
                         **{k: h[k][i] for k in h if k != "env_steps"}})
        log(f"{name}: " + ", ".join(f"{k} {h[k][-1]:.3f}" for k in h if k not in ("env_steps", "eval_std")))
    command = f"rlkit go2 lessons --steps {steps} --seed {seed}" + (
        "" if names == list(LESSONS) else " --lessons " + " ".join(names))
    key = "go2/lessons.csv"
    if names != list(LESSONS) and key in data.manifest():  # keep the other lessons' rows, and how they were made
        import csv

        with open(data.data_path(key), newline="", encoding="utf-8") as f:
            kept = [r for r in csv.DictReader(f) if r["lesson"] not in names]
        rows = [{k: (v if k == "lesson" else float(v)) for k, v in r.items() if v != ""} for r in kept] + rows
        command = f"{data.manifest()[key]['provenance']['command']}; then {command}"
    path = data.write_curve(key, rows, {
        "command": command, "seeds": [seed],
        "notes": "rlkit.locomotion.LESSONS trained with GO2_PPO; go2_metrics on each lesson's eval commands"})
    log(f"wrote {path}")
    return path


def go2_video_frames(policy: Callable[[np.ndarray], np.ndarray], config: Go2Config,
                     commands: np.ndarray | list[list[float]], seconds_each: float = 4.0, every: int = 2,
                     observation_fn: ObservationFn | None = None, width: int = 480, height: int = 360,
                     ) -> list[np.ndarray]:
    """Frames of one robot (deterministic ``policy``) walking through ``commands`` in turn, ``seconds_each``
    per command, with the command (green) and measured velocity (red) drawn as arrows; every ``every``-th
    control step is kept (25 fps at the default 50 Hz). ``observation_fn``: the observation the policy was
    trained on (your 48-D ``observation`` in the student edition; see :func:`~rlkit.envs.go2_eval.evaluate_go2`)."""
    from rlkit.envs.go2 import Go2VecEnv

    cfg = replace(config, resample_seconds=None, reset_joint_noise=0.0, reset_velocity_noise=0.0, random_yaw=False,
                  episode_seconds=seconds_each * len(commands) + 1.0, nthread=1, reward={})  # no reward needed
    env = Go2VecEnv(1, cfg, observation_fn=observation_fn, seed=0)
    frames: list[np.ndarray] = []
    try:
        obs, _ = env.reset(seed=0)
        steps = round(seconds_each / cfg.control_dt)
        for cmd in np.asarray(commands, dtype=np.float64).reshape(-1, 3):
            env.set_commands(cmd[None])
            obs = np.asarray(env.observation_fn(env._state(np.arange(1))), dtype=np.float32)
            for t in range(steps):
                obs, _, terminated, _, _ = env.step(np.asarray(policy(obs), dtype=np.float64))
                if t % every == 0:
                    frames.append(env.render(0, width=width, height=height))
                if terminated[0]:
                    return frames
    finally:
        env.close()
    return frames


def evaluate_saved_policy(path: str | Path, commands: str = "joystick", seconds: float = 20.0,
                          seeds: Sequence[int] = (0,), log: Callable[[str], None] = print,
                          observation_fn: ObservationFn | None = None) -> dict[str, float]:
    """What ``rlkit go2 eval PATH`` prints: a saved policy's :func:`go2_metrics` on a command preset's
    evaluation commands, each robot's command, measured velocity and clearance (first seed), and with several
    ``seeds`` (each a new draw of the start-state noise: 12 more trials) the metrics per seed. Returns the
    mean over seeds, plus ``falls`` (robots that fell, all seeds) and ``trials``. ``observation_fn``: the
    observation the policy was trained on (``rlkit go2 eval`` turns the switch ``RLKIT_REFERENCE_ANSWERS`` on:
    the answer key's 48-D one)."""
    policy, config, meta = load_go2_policy(path)
    cmds = eval_commands_for(commands)
    log(f"{path}: trained on {meta.get('commands', '?')} for {meta.get('env_steps', '?')} steps; "
        f"{len(cmds)} robots x {seconds:g} s, {len(seeds)} seed(s) of start-state noise")
    per_seed, falls = [], 0
    for k, seed in enumerate(seeds):
        result = evaluate_go2(policy, config, commands=cmds, seconds=seconds, seed=int(seed), reset_noise=True,
                              observation_fn=observation_fn)
        per_seed.append(go2_metrics(result))
        falls += int(result.fell.sum())
        if k == 0:
            _log_robots(result, cmds, log)
        log(f"seed {seed}: " + ", ".join(f"{m} {v:.3f}" for m, v in per_seed[-1].items()))
    metrics = {m: float(np.mean([d[m] for d in per_seed])) for m in per_seed[0]}
    if len(seeds) > 1:
        log(f"mean of {len(seeds)} seeds: " + ", ".join(f"{m} {v:.3f}" for m, v in metrics.items())
            + f"; {falls} of {len(seeds) * len(cmds)} robots fell")
    return {**metrics, "falls": float(falls), "trials": float(len(seeds) * len(cmds))}


def _log_robots(result: Go2EvalResult, cmds: np.ndarray, log: Callable[[str], None]) -> None:
    """One line per robot: command, measured velocity, linear-velocity error after the warm-up, clearance."""
    log(f"{'command (vx, vy, yaw)':>24s} {'measured':>24s} {'|c_xy - v_xy|':>14s} {'clearance':>10s} {'fell':>5s}")
    counted = result.alive.copy()
    counted[: result.warmup_steps] = False
    err = np.linalg.norm(result.commands[None, :, :2] - result.base_velocity[:, :, :2], axis=2)
    for i, c in enumerate(cmds):
        e = float((err[:, i] * counted[:, i]).sum() / max(counted[:, i].sum(), 1))
        log(f"{np.array2string(c, precision=2):>24s} {np.array2string(result.measured[i], precision=2):>24s} "
            f"{e:14.3f} {result.foot_clearance[i] * 100:8.1f} cm {bool(result.fell[i])!s:>5s}")
