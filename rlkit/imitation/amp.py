"""AMP on the Go2: PPO on a velocity-tracking task reward plus a style reward from a discriminator that
compares the robot's state transitions with a reference gait (Peng et al. 2021; Escontrela et al. 2022).

    make the reference transitions (phi(s), phi(s')) of the clip with your amp_observation phi
    for each PPO update:
        collect T steps of N robots; the env gives phi(s), phi(s') of every step and the task reward r_G
            (velocity tracking only: none of notebook 09's gait terms), a share of the episodes starting
            at random frames of the clip (reference-state initialization)
        for disc_steps steps: equal batches of reference and policy transitions (half of the policy's
            from a replay of past rollouts)
            minimize amp_discriminator_loss(D(ref), D(pi)) + amp_gradient_penalty(D, ref)   (LSGAN, +1 / -1)
        r_S <- amp_style_reward(D(phi(s), phi(s')))                      max(0, 1 - 0.25 (D - 1)^2)
        r   <- combined_reward(r_G, r_S, w_task, w_style)
        PPO's update on r with your advantages_and_returns, clipped_surrogate_loss, value_loss

As in GAIL (:mod:`rlkit.imitation.gail`), the rollout, PPO's update and the run's bookkeeping are
:func:`rlkit.onpolicy.ppo.train_ppo`'s and the discriminator is its ``reward_model`` (:class:`AMPReward`);
the logged returns and evaluations are the task's, never the discriminator's. Every evaluation also
measures the gait (:func:`gait_metrics`): foot clearance and how the legs' contact pattern matches the clip's.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from rlkit.buffers import RolloutBuffer
from rlkit.envs.go2 import Go2Config, ObservationFn, go2_config
from rlkit.envs.go2_eval import Go2EvalResult, batch_policy, evaluate_go2
from rlkit.envs.go2_gaits import PAIRINGS, MotionClip, contact_synchrony, gait_match, load_clip
from rlkit.imitation.discriminator import Discriminator, DiscriminatorTrainer, amp_features
from rlkit.imitation.functions import checked_reward, resolve_functions
from rlkit.locomotion import GO2_PPO
from rlkit.logger import Logger
from rlkit.normalizer import RunningMeanStd
from rlkit.onpolicy.ppo import PPOConfig, train_ppo
from rlkit.resolve import resolve
from rlkit.run import RunResult

__all__ = ["AMPConfig", "AMPReward", "amp_score", "clip_path", "evaluate_amp", "gait_metrics", "reference_transitions",
           "train_amp"]

AMP_OBSERVATION_REFERENCE = "rlkit.answer_key.go2"
FORWARD = (0.5, 0.0, 0.0)  # the commanded velocity of the course's AMP task (vx m/s, vy m/s, yaw rad/s)


def clip_path(name: str) -> Path:
    """``data/amp/<name>.npz``: the course's reference clips (``trot``, ``pace``, ``bound``)."""
    from rlkit import data

    return data.data_dir() / "amp" / f"{name}.npz"


def _clip(clip: MotionClip | str | Path) -> MotionClip:
    if isinstance(clip, MotionClip):
        return clip
    text = str(clip)
    path = Path(text) if text.endswith(".npz") else clip_path(text)
    return load_clip(path)


def resolve_amp_observation(fn: ObservationFn | str | None) -> ObservationFn:
    """Your ``amp_observation(state)`` (notebook 07), or the answer key's where asked for (:mod:`rlkit.resolve`)."""
    return resolve(["amp_observation"], {"amp_observation": fn}, AMP_OBSERVATION_REFERENCE, "AMP",
                   explain=lambda missing: "AMP needs the features its discriminator compares: amp_observation("
                                           "state) is what you write in notebook 07 (exercise 2); pass "
                                           "amp_observation=amp_observation to train_amp")["amp_observation"]


def reference_transitions(clip: MotionClip, amp_observation: ObservationFn) -> np.ndarray:
    """The clip's transitions as the discriminator sees them, ``amp_features(phi(s), phi(s'))`` (n, 2F), with
    ``phi`` the same ``amp_observation`` the simulated robot is read with."""
    phi = np.asarray(amp_observation(clip.states()), dtype=np.float32)
    if phi.ndim != 2 or len(phi) != len(clip):
        raise ValueError(f"amp_observation returned shape {phi.shape} on the clip's {len(clip)} frames; expected "
                         f"({len(clip)}, F): one row of features per frame")
    if not np.isfinite(phi).all():
        raise ValueError("amp_observation returned NaN or inf on the reference clip")
    s, s_next = clip.transitions()
    return np.asarray(amp_features(phi[s], phi[s_next]))


class AMPReward:
    """The AMP discriminator as PPO's reward model: it reads each step's (phi(s), phi(s')) from the env's infos
    (``observe``), trains on the rollout against the reference transitions, and returns
    ``combined_reward(task, style)`` (a :class:`~rlkit.onpolicy.rollout.RewardModel`)."""

    def __init__(self, trainer: DiscriminatorTrainer, reference: np.ndarray, disc_steps: int,
                 combined_reward: Callable[..., Any], w_task: float, w_style: float) -> None:
        self.trainer, self.reference = trainer, np.asarray(reference, dtype=np.float32)
        self.disc_steps = int(disc_steps)
        self.combined_reward, self.w_task, self.w_style = combined_reward, float(w_task), float(w_style)
        self._prev: list[np.ndarray] = []
        self._next: list[np.ndarray] = []

    def observe(self, infos: Mapping[str, Any]) -> None:
        """Keep this step's AMP features (``infos["amp_prev_obs"]``, ``infos["amp_obs"]``, (N, F) each)."""
        if "amp_obs" not in infos or "amp_prev_obs" not in infos:
            raise ValueError("the env gives no AMP features: make the Go2 env with amp_observation_fn="
                             "your amp_observation (train_amp does)")
        self._prev.append(np.asarray(infos["amp_prev_obs"], dtype=np.float32))
        self._next.append(np.asarray(infos["amp_obs"], dtype=np.float32))

    def policy_transitions(self, buffer: RolloutBuffer) -> np.ndarray:
        """The rollout's (phi(s), phi(s')) rows, ``(num_steps * num_envs, 2F)``, in the buffer's order."""
        steps = buffer.rewards.shape[0]
        if len(self._prev) != steps:
            raise RuntimeError(f"AMP saw {len(self._prev)} steps of features for a rollout of {steps} steps")
        prev, nxt = np.stack(self._prev), np.stack(self._next)
        self._prev, self._next = [], []
        return np.asarray(amp_features(prev.reshape(-1, prev.shape[-1]), nxt.reshape(-1, nxt.shape[-1])))

    def relabel(self, buffer: RolloutBuffer) -> tuple[np.ndarray, dict[str, float]]:
        policy = self.policy_transitions(buffer)
        if policy.shape[1] != self.reference.shape[1]:
            raise ValueError(f"the robot's AMP transitions have {policy.shape[1]} features, the clip's "
                             f"{self.reference.shape[1]}: read both with the same amp_observation")
        if self.trainer.normalizer is None:  # the first rollout: fit on reference and policy rows, then frozen
            self.trainer.fit_normalizer(self.reference, policy)
        stats = self.trainer.update(self.reference, policy, n_steps=self.disc_steps)
        style = self.trainer.reward(policy)
        task = torch.as_tensor(buffer.rewards.reshape(-1), dtype=torch.float32)
        with torch.no_grad():
            total = self.combined_reward(task, torch.as_tensor(style), w_task=self.w_task, w_style=self.w_style)
        total = checked_reward(total, len(style), "combined_reward").numpy()
        out = {f"disc_{key}": value for key, value in stats.items()}
        out.update(style_reward=float(style.mean()), task_reward=float(task.mean()), amp_reward=float(total.mean()))
        return total.reshape(buffer.rewards.shape), out

    def state_dict(self) -> dict[str, Any]:
        return self.trainer.state_dict()

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.trainer.load_state_dict(state)


def gait_metrics(result: Go2EvalResult, reference: MotionClip) -> dict[str, float]:
    """The gait of one :func:`evaluate_go2` run next to the clip's: ``sync_<pairing>`` (the contact synchrony
    of :func:`~rlkit.envs.go2_gaits.contact_synchrony`, over the robots' upright steps after the warm-up) and
    ``gait_match`` (1 = the clip's contact pattern; standing still scores 1/3 against a trot)."""
    counted = result.alive.copy()
    counted[: result.warmup_steps] = False
    rows = result.contacts[counted]  # (k, 4) of every robot's counted steps
    if len(rows) == 0:
        return {**{f"sync_{k}": float("nan") for k in PAIRINGS}, "gait_match": 0.0}
    sync = contact_synchrony(rows)
    return {**{f"sync_{k}": v for k, v in sync.items()}, "gait_match": gait_match(rows, reference.foot_contact)}


def evaluate_amp(policy: Callable[[np.ndarray], np.ndarray], cfg: AMPConfig, clip: MotionClip, seconds: float,
                 seed: int = 0, observation_fn: ObservationFn | None = None) -> Go2EvalResult:
    """12 robots holding ``cfg.command`` for ``seconds`` from the training reset noise (drawn from ``seed``),
    deterministic ``policy``, on :func:`go2_amp_config`'s task: what every AMP evaluation runs (the trainer's,
    the notebook's and the grader's)."""
    commands = np.tile(np.asarray(cfg.command, dtype=np.float64), (12, 1))
    return evaluate_go2(policy, go2_amp_config(cfg), commands=commands, seconds=seconds, seed=seed,
                        observation_fn=observation_fn, reset_noise=True)


def amp_score(result: Go2EvalResult, reference: MotionClip) -> float:
    """What AMP's training check scores, in percent: the lower of the tracking score (80 = 0.1 m/s off at
    0.5 m/s, falls as standing) and 100 x the gait match with the clip's contact pattern. Walking on command
    in the wrong gait, or in the right gait at the wrong speed, scores low."""
    return min(result.tracking_score(), 100.0 * gait_metrics(result, reference)["gait_match"])


@dataclass
class AMPConfig(PPOConfig):
    """PPO's fields, by default notebook 09's Go2 recipe (:data:`rlkit.locomotion.GO2_PPO`: rsl_rl's PPO for
    legged_gym sized for a CPU), plus the discriminator's and the task's."""

    num_envs: int = GO2_PPO.num_envs
    num_steps: int = GO2_PPO.num_steps
    total_steps: int = 2_000_000
    learning_rate: float = GO2_PPO.learning_rate
    desired_kl: float | None = GO2_PPO.desired_kl
    update_epochs: int = GO2_PPO.update_epochs
    num_minibatches: int = GO2_PPO.num_minibatches
    ent_coef: float = GO2_PPO.ent_coef
    max_grad_norm: float = GO2_PPO.max_grad_norm
    hidden: tuple[int, ...] = GO2_PPO.hidden
    activation: str = GO2_PPO.activation
    log_std_init: float = GO2_PPO.log_std_init
    eval_every: int = GO2_PPO.eval_every
    eval_episodes: int = GO2_PPO.eval_episodes
    checkpoint_every: int = GO2_PPO.checkpoint_every
    clip: str = "trot"  # a clip in data/amp/ (trot, pace, bound) or a path to a MotionClip .npz
    command: tuple[float, float, float] = FORWARD  # the velocity command of every robot
    task_terms: Mapping[str, float] = field(  # the task reward per step, in [0, 1]: velocity tracking only
        default_factory=lambda: {"tracking_lin_vel": 2 / 3, "tracking_ang_vel": 1 / 3})
    w_task: float = 0.5  # combined_reward's weights (the paper: 0.5 / 0.5)
    w_style: float = 0.5
    reference_init_prob: float = 0.85  # share of episodes that start at a random frame of the clip (AMP_for_hardware)
    disc_hidden: tuple[int, ...] = (256, 256)  # the discriminator's hidden layers (ReLU; the paper's 1024-512)
    disc_lr: float = 3e-4
    disc_weight_decay: float = 1e-4
    disc_logit_reg: float = 0.05  # squared weights of the last layer (IsaacGymEnvs 0.05)
    disc_batch_size: int = 512  # reference rows and policy rows per discriminator step (each)
    disc_steps: int = 16  # discriminator steps per PPO update
    gp_weight: float = 10.0  # the paper's w_gp: amp_gradient_penalty = (w_gp / 2) E_M ||grad D||^2
    replay_capacity: int = 200_000  # past policy transitions kept as negatives
    replay_fraction: float = 0.5  # share of each policy batch drawn from that replay
    eval_seconds: float = 20.0


def go2_amp_config(cfg: AMPConfig) -> Go2Config:
    """The Go2 task of :class:`AMPConfig`: notebook 09's physics, a fixed command, the task terms only."""
    dt_cfg = go2_config("legged_gym", "forward")
    per_second = {name: w / dt_cfg.control_dt for name, w in cfg.task_terms.items()}  # env weights are per second
    ranges = tuple((float(c), float(c)) for c in cfg.command)
    return replace(go2_config("legged_gym", ranges, per_second), only_positive_rewards=False)


def train_amp(
    config: AMPConfig | None = None,
    *,
    clip: MotionClip | str | Path | None = None,
    observation_fn: ObservationFn | str | None = None,
    amp_observation: ObservationFn | str | None = None,
    reward_fns: Mapping[str, Callable[..., np.ndarray] | str] | None = None,
    advantages_and_returns: Callable[..., Any] | str | None = None,
    clipped_surrogate_loss: Callable[..., Any] | str | None = None,
    value_loss: Callable[..., Any] | str | None = None,
    amp_discriminator_loss: Callable[..., Any] | str | None = None,
    amp_gradient_penalty: Callable[..., Any] | str | None = None,
    amp_style_reward: Callable[..., Any] | str | None = None,
    combined_reward: Callable[..., Any] | str | None = None,
    logger: Logger | None = None,
    dashboard: Any | None = None,
    checkpoint_dir: str | Path | None = None,
    progress: bool = True,
    eval_fn: Callable[[nn.Module, RunningMeanStd | None], Mapping[str, float]] | None = None,
) -> RunResult:
    """Train a Go2 to follow ``config.command`` in the style of ``clip`` (default ``config.clip``) by AMP.

    Yours, by name: the PPO pieces of notebook 03, the policy observation and the tracking terms of notebook
    09 (``observation_fn``, ``reward_fns={"tracking_lin_vel": ..., "tracking_ang_vel": ...}``) and notebook
    07's ``amp_observation``, ``amp_discriminator_loss``, ``amp_gradient_penalty``, ``amp_style_reward`` and
    ``combined_reward`` (each ``"reference"`` for the answer key's where installed). Returns PPO's result;
    ``result.extras``: ``discriminator`` (the :class:`DiscriminatorTrainer`), ``clip``, ``env_config``. Every
    evaluation logs the Go2 measures (tracking error, falls, foot clearance), :func:`gait_metrics` and
    :func:`amp_score` (12 robots, 20 s, the training reset noise, deterministic actions).
    """
    from rlkit.locomotion import go2_metrics

    cfg = config or AMPConfig()
    if not isinstance(cfg, AMPConfig):
        raise TypeError(f"train_amp: config must be an AMPConfig, got {type(cfg).__name__}")
    if cfg.disc_steps < 1:
        raise ValueError(f"AMPConfig.disc_steps must be at least 1, got {cfg.disc_steps}")
    motion = _clip(clip if clip is not None else cfg.clip)
    env_cfg = go2_amp_config(cfg)
    if abs(motion.dt - env_cfg.control_dt) > 1e-9:
        raise ValueError(f"the clip's frames are {motion.dt} s apart, the env steps {env_cfg.control_dt} s: "
                         "make the clip at the env's dt")
    phi = resolve_amp_observation(amp_observation)
    reference = reference_transitions(motion, phi)
    fns = resolve_functions("train_amp", amp_discriminator_loss=amp_discriminator_loss,
                            amp_gradient_penalty=amp_gradient_penalty, amp_style_reward=amp_style_reward,
                            combined_reward=combined_reward)
    with torch.random.fork_rng(devices=[]):  # the discriminator's initial weights come from the run's seed
        torch.manual_seed(cfg.seed)
        discriminator = Discriminator(reference.shape[1], cfg.disc_hidden)
    trainer = DiscriminatorTrainer(
        discriminator, "amp", amp_discriminator_loss=fns["amp_discriminator_loss"],
        amp_gradient_penalty=fns["amp_gradient_penalty"], amp_style_reward=fns["amp_style_reward"],
        gp_weight=cfg.gp_weight, lr=cfg.disc_lr, weight_decay=cfg.disc_weight_decay, logit_reg=cfg.disc_logit_reg,
        batch_size=cfg.disc_batch_size, replay_capacity=cfg.replay_capacity, replay_fraction=cfg.replay_fraction,
        seed=cfg.seed, torch_threads=cfg.torch_threads)
    reward_model = AMPReward(trainer, reference, cfg.disc_steps, fns["combined_reward"], cfg.w_task, cfg.w_style)

    observation = observation_fn
    if eval_fn is None:
        def eval_fn(actor: nn.Module, obs_rms: RunningMeanStd | None) -> dict[str, float]:
            result = evaluate_amp(batch_policy(actor, obs_rms), cfg, motion, cfg.eval_seconds,
                                  observation_fn=observation)
            return {**go2_metrics(result), **gait_metrics(result, motion), "amp_score": amp_score(result, motion)}

    env_kwargs: dict[str, Any] = {"config": env_cfg, "amp_observation_fn": phi, "reference_motion": motion,
                                  "reference_init_prob": cfg.reference_init_prob}
    if observation_fn is not None:
        env_kwargs["observation_fn"] = observation_fn
    if reward_fns is not None:
        env_kwargs["reward_fns"] = dict(reward_fns)
    result = train_ppo("go2:forward", cfg, advantages_and_returns=advantages_and_returns,
                       clipped_surrogate_loss=clipped_surrogate_loss, value_loss=value_loss, logger=logger,
                       dashboard=dashboard, checkpoint_dir=checkpoint_dir, progress=progress, env_kwargs=env_kwargs,
                       eval_fn=eval_fn, reward_model=reward_model)
    result.extras.update(discriminator=trainer, clip=motion, env_config=env_cfg)
    return result


CLIP_GAITS = ("trot", "pace", "bound")


def write_reference_clips(gaits: tuple[str, ...] = CLIP_GAITS, **params: Any) -> list[Path]:
    """What ``python -m rlkit.imitation.amp clips`` runs: the course's reference clips, ``data/amp/<gait>.npz``
    (:func:`~rlkit.envs.go2_gaits.make_clip` at the forward command's 0.5 m/s), registered with provenance."""
    from rlkit import data
    from rlkit.envs.go2_gaits import GaitParams, make_clip

    written = []
    for gait in gaits:
        p = replace(GaitParams(gait=gait, speed=FORWARD[0]), **params)
        clip = make_clip(p)
        clip.name = gait
        path = clip.save(clip_path(gait))
        data.register(f"amp/{gait}.npz", {
            "command": "python -m rlkit.imitation.amp clips",
            "notes": f"kinematic {gait} of rlkit.envs.go2_gaits.make_clip({p}): {len(clip)} frames "
                     f"({clip.seconds:g} s) at {clip.dt} s; joint angles by the legs' analytic inverse kinematics "
                     "(checked against MuJoCo's forward kinematics in tests/test_go2_gaits.py)"})
        written.append(path)
    return written


def train_amp_reference(name: str, clip: str = "trot", seeds: tuple[int, ...] = (0,), steps: int = 2_000_000,
                        eval_every: int = 250_000, changes: Mapping[str, Any] | None = None,
                        checkpoint_dir: str | Path | None = None, log: Callable[[str], None] = print) -> list[Path]:
    """What ``python -m rlkit.imitation.amp train`` runs: AMP with the answer key's pieces on each seed; writes
    ``data/curves/amp-<name>_go2.csv`` (every seed's evaluations) and ``data/amp/<name>_policy.npz`` (the first
    seed's policy), both with provenance."""
    from rlkit import data
    from rlkit.locomotion import save_go2_policy
    from rlkit.resolve import use_reference_answers

    changes = dict(changes or {})
    command = (f"python -m rlkit.imitation.amp train --name {name} --clip {clip} --seeds {' '.join(map(str, seeds))} "
               f"--steps {steps} --eval-every {eval_every}" + "".join(f" --set {k}={v}" for k, v in changes.items()))
    rows: list[dict[str, Any]] = []
    written: list[Path] = []
    for seed in seeds:
        cfg = AMPConfig(clip=clip, total_steps=steps, eval_every=eval_every, seed=seed, **changes)
        ckpt = None if checkpoint_dir is None else Path(checkpoint_dir) / f"{name}_seed{seed}"
        with use_reference_answers():
            result = train_amp(cfg, checkpoint_dir=ckpt, progress=True)
        rows += data.history_rows(result.history, seed)
        last = {k: round(float(v[-1]), 4) for k, v in result.history.items()}
        log(f"{name} seed {seed}: {result.env_steps} steps in {result.wall_time / 60:.1f} min; final {last}")
        if seed == seeds[0]:
            rel = f"amp/{name}_policy.npz"
            path = save_go2_policy(data.data_dir() / rel, result, result.extras["env_config"],
                                   {"clip": clip, "seed": seed, "env_steps": result.env_steps,
                                    "wall_time": result.wall_time, "final": last, **changes})
            data.register(rel, {"command": command, "seeds": [seed],
                                "notes": f"AMP (rlkit.imitation.amp.train_amp, AMPConfig(clip={clip!r}, "
                                         f"{changes})) on the Go2, forward 0.5 m/s; final evaluation {last}"})
            written.append(path)
    written.append(data.write_curve(f"curves/amp-{name}_go2.csv", rows, {
        "command": command, "seeds": list(seeds),
        "notes": f"train_amp every {eval_every} steps: 12 robots commanded 0.5 m/s for 20 s (the training reset "
                 f"noise), deterministic actions; go2_metrics, gait_metrics against the {clip} clip, amp_score"}))
    for path in written:
        log(f"wrote {path}")
    return written


def _parse_set(items: list[str]) -> dict[str, Any]:
    import ast

    out: dict[str, Any] = {}
    for item in items:
        key, _, text = item.partition("=")
        try:
            out[key] = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            out[key] = text
    return out


def main(argv: list[str] | None = None) -> None:
    """``python -m rlkit.imitation.amp clips | train ...``: the reference clips, or AMP reference runs."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m rlkit.imitation.amp")
    sub = parser.add_subparsers(dest="what", required=True)
    sub.add_parser("clips", help="write data/amp/{trot,pace,bound}.npz")
    train = sub.add_parser("train", help="AMP reference runs: data/curves/amp-<name>_go2.csv and "
                           "data/amp/<name>_policy.npz")
    train.add_argument("--name", required=True)
    train.add_argument("--clip", default="trot")
    train.add_argument("--seeds", type=int, nargs="+", default=[0])
    train.add_argument("--steps", type=int, default=2_000_000)
    train.add_argument("--eval-every", type=int, default=250_000)
    train.add_argument("--set", action="append", default=[], help="an AMPConfig field, key=value")
    train.add_argument("--checkpoint-dir", default=None)
    args = parser.parse_args(argv)
    if args.what == "clips":
        for path in write_reference_clips():
            print(f"wrote {path}")
        return
    train_amp_reference(args.name, args.clip, tuple(args.seeds), args.steps, args.eval_every, _parse_set(args.set),
                        args.checkpoint_dir)


if __name__ == "__main__":
    main()
