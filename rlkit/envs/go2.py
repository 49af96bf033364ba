"""Unitree Go2 velocity tracking: N robots in one MuJoCo batch, observations and rewards in numpy.

``Go2VecEnv(num_envs)`` is a :class:`gymnasium.vector.VectorEnv` with gymnasium 1.x's same-step autoreset
(what rlkit's ``collect_rollout`` expects): a robot that falls (``terminated``) or reaches the time limit
(``truncated``, never both) is reset inside the same ``step``; the returned observation is the new
episode's first one, the true last one is ``infos["final_obs"][i]`` where ``infos["_final_obs"][i]``, and
finished episodes' return and length are ``infos["episode"]["r"/"l"]`` where ``infos["_episode"]``
(RecordEpisodeStatistics' keys). ``Go2Env`` is one robot as a plain :class:`gymnasium.Env`.

One control step (50 Hz by default):

1. ``a`` in [-1, 1]^12 -> joint targets ``q* = q0 + action_scale * a`` (12 joints, order ``JOINT_NAMES``).
2. MuJoCo steps every robot ``decimation`` times (0.005 s each) on a thread pool (``mujoco.batch.Batch``,
   ``nthread`` threads, one MjData per robot); each joint's position servo computes
   ``tau = clip(kp (q* - q) - kd q_dot, +-tau_max)`` at every physics step, in C.
3. numpy builds a :class:`Go2State` for the whole batch (base velocities in the body frame, projected
   gravity, joints, torques, feet, contacts), then the reward (a weighted sum of the terms in
   :mod:`rlkit.envs.go2_rewards`, each logged in ``infos["reward_terms"]``) and the observation
   (``observation_fn(state) -> (N, D)``; by default the 48-D observation of notebook 09's exercise 2, see
   :func:`resolve_observation`).

Orders (the bundled ``assets/go2.xml`` uses one order for qpos, qvel and actuators): legs ``LEGS`` = FR,
FL, RR, RL; per leg hip (abduction), thigh, calf. ``Go2State.joint_pos`` and the action always follow the
actuator order, also for a Menagerie model (whose qpos order is FL, FR, RL, RR).

Physics defaults (``PHYSICS_PRESETS["legged_gym"]``): kp 20, kd 0.5, legged_gym's default pose, 0.005 s x 4
physics steps per 0.02 s control step, Euler, pyramidal cone, PGS solver (10 iterations; about 1.3x the
steps/s of Newton on this model with the same standing height and gait), contacts only between the robot
and the floor. ``"fast"`` (0.01 s x 2, Genesis' Go2 rate) gives about 1.6x more steps/s; ``"playground"``
is kp 35 with Playground's crouched pose at 0.004 s x 5.

Timing of derived values: positions and velocities (base, joints, feet) and geometric contacts are
computed at the state after the step; ``torques`` and ``foot_force`` are those applied in the last physics
substep (one substep, 5 ms, earlier), as MuJoCo's acceleration-stage values always are after ``mj_step``.
"""

from __future__ import annotations

import os
import sys

if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must be set before mujoco is imported

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from mujoco import batch as mjbatch

from rlkit.envs.go2_rewards import (
    TERM_NAMES,
    RewardParams,
    combine_rewards,
    resolve_reward_terms,
    reward_weights,
    update_air_time,
)
from rlkit.resolve import resolve

__all__ = [
    "ASSET_PATH",
    "COMMAND_PRESETS",
    "DEFAULT_POSES",
    "JOINT_NAMES",
    "LEGS",
    "PHYSICS_PRESETS",
    "Go2Config",
    "Go2Env",
    "Go2State",
    "Go2VecEnv",
    "go2_config",
    "load_model",
    "make_go2_env",
    "make_go2_vec_env",
    "parse_go2_id",
    "resolve_observation",
]

GO2_PREFIX = "go2:"
ASSET_PATH = Path(__file__).resolve().parent / "assets" / "go2.xml"
LEGS = ("FR", "FL", "RR", "RL")
JOINT_NAMES = tuple(f"{leg}_{part}_joint" for leg in LEGS for part in ("hip", "thigh", "calf"))
FOOT_RADIUS = 0.022
_SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "pgs": mujoco.mjtSolver.mjSOL_PGS, "cg": mujoco.mjtSolver.mjSOL_CG}

DEFAULT_POSES: dict[str, tuple[float, ...]] = {
    # hip (+ is outward on the left legs, so the right legs use -0.1), thigh, calf; order FR, FL, RR, RL
    "legged_gym": (-0.1, 0.8, -1.5, 0.1, 0.8, -1.5, -0.1, 1.0, -1.5, 0.1, 1.0, -1.5),
    "playground": (-0.1, 0.9, -1.8, 0.1, 0.9, -1.8, -0.1, 0.9, -1.8, 0.1, 0.9, -1.8),
}

# Actions are in [-1, 1] and scaled by action_scale = 0.5 rad in both presets: Playground's convention
# (tanh-squashed actions x 0.5); legged_gym's 0.25 with unbounded actions is the same up to |a| <= 2.
PHYSICS_PRESETS: dict[str, dict[str, Any]] = {
    "legged_gym": {"kp": 20.0, "kd": 0.5, "default_pose": DEFAULT_POSES["legged_gym"], "action_scale": 0.5,
                   "sim_dt": 0.005, "decimation": 4},
    "playground": {"kp": 35.0, "kd": 0.5, "default_pose": DEFAULT_POSES["playground"], "action_scale": 0.5,
                   "sim_dt": 0.004, "decimation": 5},
    # legged_gym with Genesis' go2 physics rate (0.02 s control, 2 substeps): about 1.8x the steps/s
    "fast": {"kp": 20.0, "kd": 0.5, "default_pose": DEFAULT_POSES["legged_gym"], "action_scale": 0.5,
             "sim_dt": 0.01, "decimation": 2},
}

# ranges of (vx [m/s], vy [m/s], yaw rate [rad/s]); lo == hi is a fixed value
COMMAND_PRESETS: dict[str, tuple[tuple[float, float], ...]] = {
    "omni": ((-1.0, 1.0), (-1.0, 1.0), (-1.0, 1.0)),
    "x": ((-1.0, 1.0), (0.0, 0.0), (0.0, 0.0)),
    "y": ((0.0, 0.0), (-1.0, 1.0), (0.0, 0.0)),
    "yaw": ((0.0, 0.0), (0.0, 0.0), (-1.0, 1.0)),
    "joystick": ((-1.0, 1.0), (-0.5, 0.5), (-1.0, 1.0)),  # the omnidirectional target's ranges
    "forward": ((0.5, 0.5), (0.0, 0.0), (0.0, 0.0)),  # the fixed vx = 0.5 m/s of the minimal recipe
    "stand": ((0.0, 0.0), (0.0, 0.0), (0.0, 0.0)),
}


@dataclass(frozen=True)
class Go2Config:
    """Everything that defines the task; build one with :func:`go2_config` (presets) or directly.

    model_path: None for the bundled ``assets/go2.xml`` (the tested default), or a path to the official
        MuJoCo Menagerie ``unitree_go2/scene.xml``: its torque motors become the same PD servos, and
        feet sites and sensors are added (untested; its elliptic cone is about 3x slower).
    kp, kd: servo stiffness (Nm/rad) and damping (Nm s/rad). default_pose: q0 (12, actuator order).
    action_scale: rad of joint-target offset per unit of action; actions are clipped to [-1, 1].
    sim_dt, decimation: physics timestep and physics steps per control step (control dt = their product).
    episode_seconds: time limit (truncation). command_ranges: ((lo, hi),) * 3 for vx, vy, yaw rate,
        sampled uniformly; resample_seconds: resample within an episode every this many seconds (None:
        once per episode); zero_command_prob: chance that a sampled command is (0, 0, 0).
    reward: term weights (see :mod:`rlkit.envs.go2_rewards`; per second, multiplied by dt);
        reward_params: the terms' shape parameters; only_positive_rewards: clip the sum at 0 (termination
        added after the clip).
    min_base_height, max_tilt: a fall (termination) is base z < min_base_height (m) or a tilt of the
        trunk's up axis from vertical > max_tilt (rad); terminate_on_base_contact: also the trunk
        touching the floor. collisions: "full" (trunk, hips, thighs, calves and feet touch the floor) or
        "feet" (feet only: faster, but a fallen trunk sinks into the floor).
    reset_joint_noise (rad), reset_velocity_noise (m/s, rad/s), random_yaw: reset distribution around
        the default pose. solver, solver_iterations: MuJoCo's constraint solver ("newton", "pgs", "cg") and
        its iteration cap. nthread: MuJoCo threads stepping the batch.
    """

    model_path: str | None = None
    kp: float = 20.0
    kd: float = 0.5
    default_pose: tuple[float, ...] = DEFAULT_POSES["legged_gym"]
    action_scale: float = 0.5
    sim_dt: float = 0.005
    decimation: int = 4
    episode_seconds: float = 20.0
    command_ranges: tuple[tuple[float, float], ...] = COMMAND_PRESETS["omni"]
    resample_seconds: float | None = 10.0
    zero_command_prob: float = 0.0
    reward: Mapping[str, float] = field(default_factory=reward_weights)
    reward_params: RewardParams = field(default_factory=RewardParams)
    only_positive_rewards: bool = True
    min_base_height: float = 0.15
    max_tilt: float = 1.0
    terminate_on_base_contact: bool = True
    collisions: str = "full"
    reset_joint_noise: float = 0.1
    reset_velocity_noise: float = 0.2
    random_yaw: bool = True
    solver: str = "pgs"
    solver_iterations: int = 10
    nthread: int = 2

    @property
    def control_dt(self) -> float:
        """Seconds per env step: sim_dt * decimation."""
        return self.sim_dt * self.decimation

    @property
    def max_episode_steps(self) -> int:
        return round(self.episode_seconds / self.control_dt)


def go2_config(
    physics: str = "legged_gym",
    commands: str | Sequence[Sequence[float]] = "omni",
    reward: str | Mapping[str, float] | None = None,
    known_terms: Iterable[str] | None = None,
    **overrides: Any,
) -> Go2Config:
    """A :class:`Go2Config` from named presets, with any field overridden.

    physics: a ``PHYSICS_PRESETS`` name (gains, default pose, action scale, timestep, decimation).
    commands: a ``COMMAND_PRESETS`` name ("omni", "x", "y", "yaw", "forward", "stand") or three (lo, hi).
    reward: a ``go2_rewards.REWARD_PRESETS`` name ("legged_gym", "playground", "minimal") or a weights dict.
    known_terms: the term names the weights may use (default ``go2_rewards.TERM_NAMES``; add your own
        terms' names when you pass ``reward_fns`` to the env).
    """
    ranges = COMMAND_PRESETS[commands] if isinstance(commands, str) else tuple(tuple(r) for r in commands)
    if len(ranges) != 3 or any(len(r) != 2 or r[0] > r[1] for r in ranges):
        raise ValueError(f"commands must be three (lo, hi) ranges for vx, vy, yaw rate, got {commands!r}")
    known = {f.name for f in fields(Go2Config)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown Go2Config fields {unknown}")
    cfg = Go2Config(**PHYSICS_PRESETS[physics], command_ranges=ranges, reward=reward_weights(reward, known=known_terms))
    return replace(cfg, **overrides)


# -- the model ------------------------------------------------------------------------------------------


def _add_missing_sensors(spec: mujoco.MjSpec) -> None:
    """Give a Menagerie-style spec the feet sites and the sensors the env reads (by the bundled names)."""
    names = {s.name for s in spec.sensors}
    sites = {s.name for s in spec.sites}
    floor = "floor" if any(g.name == "floor" for g in spec.geoms) else None
    for leg in LEGS:
        calf = spec.body(f"{leg}_calf")
        if f"{leg}_foot" not in sites:
            calf.add_site(name=f"{leg}_foot", pos=[-0.002, 0.0, -0.213], size=[0.025, 0, 0])
        foot_geom = next((g.name for g in spec.geoms if g.name in (f"{leg}_foot", leg)), None)
        if f"{leg}_foot_contact" not in names and foot_geom and floor:
            spec.add_sensor(name=f"{leg}_foot_contact", type=mujoco.mjtSensor.mjSENS_CONTACT,
                            objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=foot_geom,
                            reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=floor, intprm=[1, 0, 1])
        if f"{leg}_foot_force" not in names and foot_geom and floor:  # data="force", reduce="netforce"
            spec.add_sensor(name=f"{leg}_foot_force", type=mujoco.mjtSensor.mjSENS_CONTACT,
                            objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=foot_geom,
                            reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=floor, intprm=[2, 3, 1])
        for kind, sensor in (("pos", mujoco.mjtSensor.mjSENS_FRAMEPOS),
                             ("vel", mujoco.mjtSensor.mjSENS_FRAMELINVEL)):
            if f"{leg}_foot_{kind}" not in names:
                spec.add_sensor(name=f"{leg}_foot_{kind}", type=sensor, objtype=mujoco.mjtObj.mjOBJ_SITE,
                                objname=f"{leg}_foot")
    # unwanted contacts (data="found"): thighs and trunk bodies; Menagerie's calf geoms have no names
    for name, body in [(f"{leg}_thigh_contact", f"{leg}_thigh") for leg in LEGS] + [("base_contact", "base")]:
        if name not in names and floor:
            spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_BODY,
                            objname=body, reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=floor, intprm=[1, 0, 1])


def load_model(path: str | Path | None = None, collisions: str = "full") -> mujoco.MjModel:
    """The bundled Go2 model (``path=None``) or a Menagerie ``unitree_go2/scene.xml`` (untested).

    ``collisions="feet"`` leaves only the feet colliding with the floor.
    """
    if collisions not in ("full", "feet"):
        raise ValueError(f"collisions must be 'full' or 'feet', got {collisions!r}")
    if path is None:
        model = mujoco.MjModel.from_xml_path(str(ASSET_PATH))
    else:
        spec = mujoco.MjSpec.from_file(str(path))
        _add_missing_sensors(spec)
        model = spec.compile()
    if collisions == "feet":
        for g in range(model.ngeom):
            name = model.geom(g).name
            if model.geom_bodyid[g] != 0 and not (name.endswith("_foot") or name in LEGS):
                model.geom_contype[g] = model.geom_conaffinity[g] = 0
    return model


def _configure_servos(model: mujoco.MjModel, joint_ids: np.ndarray, kp: float, kd: float) -> None:
    """Make every actuator a position servo tau = clip(kp (ctrl - q) - kd q_dot, +-tau_max) on its joint.

    Torque motors (Menagerie) keep their ctrlrange as the torque limit; ctrl becomes a joint target
    limited to the joint's range.
    """
    for i in range(model.nu):
        if model.actuator_biastype[i] != mujoco.mjtBias.mjBIAS_AFFINE:  # a motor: ctrlrange is its torque limit
            model.actuator_forcerange[i] = model.actuator_ctrlrange[i]
            model.actuator_forcelimited[i] = 1
            model.actuator_ctrlrange[i] = model.jnt_range[joint_ids[i]]
            model.actuator_ctrllimited[i] = 1
        model.actuator_gaintype[i] = mujoco.mjtGain.mjGAIN_FIXED
        model.actuator_biastype[i] = mujoco.mjtBias.mjBIAS_AFFINE
        model.actuator_gainprm[i, :3] = (kp, 0.0, 0.0)
        model.actuator_biasprm[i, :3] = (0.0, -kp, -kd)


# -- the batch state --------------------------------------------------------------------------------------


@dataclass
class Go2State:
    """What observations and rewards see: arrays with a leading batch axis N (joints in actuator order).

    Base: ``base_pos`` (N, 3) world, ``base_quat`` (N, 4) w x y z, ``base_lin_vel`` / ``base_ang_vel`` (N, 3)
    in the body frame, ``projected_gravity`` (N, 3) unit gravity in the body frame ((0, 0, -1) when level).
    Joints: ``joint_pos``, ``joint_vel``, ``last_joint_vel``, ``torques`` (N, 12); ``default_pose`` (12,);
    ``joint_range`` (12, 2). Policy: ``command`` (N, 3) = (vx, vy, yaw rate); ``action``, ``last_action``
    (N, 12) in [-1, 1]. Feet (order ``LEGS``): ``foot_pos``, ``foot_vel`` (N, 4, 3) world; ``foot_height``
    (N, 4) clearance of the sphere's bottom above the floor; ``foot_contact`` (N, 4) bool; ``foot_force``
    (N, 4) contact force magnitude (N); ``air_time`` (N, 4) seconds since lift-off (0 on the ground);
    ``first_contact`` (N, 4) bool, a touchdown this step; ``touchdown_air_time`` and
    ``touchdown_peak_height`` (N, 4) the length and the highest clearance of the swing that just ended.
    Contacts: ``leg_contact`` (N, 8) bool thighs then calves touching the floor; ``base_contact`` (N,) bool.
    Episode: ``fell`` (N,) bool (the termination of this step), ``episode_step`` (N,) int, ``dt`` (control
    period, s).
    """

    base_pos: np.ndarray
    base_quat: np.ndarray
    base_lin_vel: np.ndarray
    base_ang_vel: np.ndarray
    projected_gravity: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    last_joint_vel: np.ndarray
    torques: np.ndarray
    default_pose: np.ndarray
    joint_range: np.ndarray
    command: np.ndarray
    action: np.ndarray
    last_action: np.ndarray
    foot_pos: np.ndarray
    foot_vel: np.ndarray
    foot_height: np.ndarray
    foot_contact: np.ndarray
    foot_force: np.ndarray
    air_time: np.ndarray
    first_contact: np.ndarray
    touchdown_air_time: np.ndarray
    touchdown_peak_height: np.ndarray
    leg_contact: np.ndarray
    base_contact: np.ndarray
    fell: np.ndarray
    episode_step: np.ndarray
    dt: float = 0.02

    @classmethod
    def blank(cls, n: int, **values: Any) -> Go2State:
        """A state of ``n`` standing, level robots at rest (zeros elsewhere) with ``values`` replaced: for tests."""
        pose = np.asarray(DEFAULT_POSES["legged_gym"])
        z = lambda *shape: np.zeros((n, *shape))
        state = cls(
            base_pos=np.tile([0.0, 0.0, 0.26], (n, 1)), base_quat=np.tile([1.0, 0, 0, 0], (n, 1)),
            base_lin_vel=z(3), base_ang_vel=z(3), projected_gravity=np.tile([0.0, 0, -1], (n, 1)),
            joint_pos=np.tile(pose, (n, 1)), joint_vel=z(12), last_joint_vel=z(12), torques=z(12),
            default_pose=pose, joint_range=np.tile([-3.0, 3.0], (12, 1)), command=z(3), action=z(12),
            last_action=z(12), foot_pos=z(4, 3), foot_vel=z(4, 3), foot_height=z(4),
            foot_contact=np.ones((n, 4), bool), foot_force=z(4), air_time=z(4),
            first_contact=np.zeros((n, 4), bool), touchdown_air_time=z(4), touchdown_peak_height=z(4),
            leg_contact=np.zeros((n, 8), bool), base_contact=np.zeros(n, bool), fell=np.zeros(n, bool),
            episode_step=np.zeros(n, np.int64),
        )
        for key, value in values.items():
            if not hasattr(state, key):
                raise AttributeError(f"Go2State has no field {key!r}")
            setattr(state, key, np.asarray(value) if key != "dt" else float(value))
        return state


def quat_rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q)^T v for batches: world-frame vectors ``v`` (N, 3) in the body frames of unit quaternions ``q`` (N, 4)."""
    w, u = q[:, :1], q[:, 1:]
    ux, uy, uz = u[:, 0], u[:, 1], u[:, 2]
    vx, vy, vz = v[:, 0], v[:, 1], v[:, 2]
    cross = np.stack([uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx], axis=1)  # u x v (np.cross is slow)
    return v * (2.0 * w * w - 1.0) - cross * (2.0 * w) + u * (2.0 * np.sum(u * v, axis=1, keepdims=True))


def projected_gravity(q: np.ndarray) -> np.ndarray:
    """R(q)^T (0, 0, -1): the unit gravity vector in the body frames of quaternions ``q`` (N, 4)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return -np.stack([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)], axis=1)


ObservationFn = Callable[[Go2State], np.ndarray]
OBSERVATION_REFERENCE = "rlkit.answer_key.go2"  # where the reference 48-D observation lives (instructor-only)


def resolve_observation(observation_fn: ObservationFn | None = None) -> ObservationFn:
    """``observation_fn``, or where it is None the 48-D observation of legged_gym / Playground that notebook
    09 asks for (base linear and angular velocity, projected gravity, command, joint positions - default pose,
    joint velocities, last action) from the instructor-only answer key where asked for (``"reference"``, or
    None with the switch ``RLKIT_REFERENCE_ANSWERS=1``; see :mod:`rlkit.resolve`); None otherwise is a
    TypeError that says to pass your own, in every install."""
    return resolve(
        ["observation"], {"observation": observation_fn}, OBSERVATION_REFERENCE, "the Go2 env",
        explain=lambda missing: "the Go2 env needs an observation function: the 48-D observation(state) is what "
                                "you write in notebook 09 (exercise 2); pass observation_fn=observation (your "
                                "function) to Go2VecEnv, evaluate_go2, forward_eval, go2_video_frames or train_go2 "
                                "(a policy trained on the 48-D layout, like data/go2/joystick_policy.npz, needs it)",
    )["observation"]


# -- the vector env -------------------------------------------------------------------------------------


class Go2VecEnv(gym.vector.VectorEnv):
    """``num_envs`` Go2 robots tracking velocity commands, stepped together (see the module docstring).

    Spaces: actions Box(-1, 1, (12,)) per robot; observations Box(-inf, inf, (D,), float32) with D from
    ``observation_fn``. ``reset(seed=s)`` seeds the env's one numpy Generator (commands, reset noise);
    a list of seeds (one per robot, as rlkit's trainers pass) seeds it with the whole list.

    ``infos`` of ``step``: ``reward_terms`` {term: (N,) dt * w * r}; ``final_obs`` (N, D) the observation
    before any reset (equal to ``obs`` where no episode ended) and ``_final_obs`` (N,) bool; ``episode``
    {"r", "l", "t"} and ``_episode`` on steps where an episode ended; ``episode_reward_terms`` {term: (N,)
    sum over the episode} masked by ``_episode`` too; ``command`` (N, 3) the command in the returned
    observation (after any resampling or reset). ``last_state`` is the :class:`Go2State` the step reached,
    before any reset (what evaluation and plots read).

    AMP (notebook 07): with ``amp_observation_fn(state) -> (N, F)``, ``infos["amp_prev_obs"]`` and
    ``infos["amp_obs"]`` are its features of the state before and after each step (after: before any reset),
    the (s, s') of the discriminator. With ``reference_motion`` (a :class:`~rlkit.envs.go2_gaits.MotionClip`
    at the env's dt) a share ``reference_init_prob`` of the episodes starts at a random frame of the clip
    (reference-state initialization) instead of the default pose.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"], "render_fps": 50
    }

    def __init__(
        self,
        num_envs: int = 256,
        config: Go2Config | None = None,
        observation_fn: ObservationFn | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
        reward_fns: Mapping[str, Callable[..., np.ndarray]] | None = None,
        amp_observation_fn: ObservationFn | None = None,
        reference_motion: Any | None = None,
        reference_init_prob: float = 0.0,
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        cfg = config if config is not None else Go2Config()
        self.config = cfg
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.observation_fn = resolve_observation(observation_fn)
        mine = dict(reward_fns or {})  # your own terms replace or add to the library's
        self.weights = reward_weights(dict(cfg.reward), known={*TERM_NAMES, *mine})
        self.reward_fns = resolve_reward_terms(self.weights, mine)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / cfg.control_dt)}

        model = load_model(cfg.model_path, cfg.collisions)
        model.opt.timestep = cfg.sim_dt
        model.opt.solver = _SOLVERS[cfg.solver]
        model.opt.iterations = cfg.solver_iterations
        self.model = model
        act_joints = model.actuator_trnid[:, 0]
        names = tuple(model.joint(j).name for j in act_joints)
        if names != JOINT_NAMES:  # the action order; qpos may differ (Menagerie), read through jnt_qposadr
            raise ValueError(f"expected 12 actuators on the joints {JOINT_NAMES} in this order, got {names}")
        _configure_servos(model, act_joints, cfg.kp, cfg.kd)
        self._qadr = model.jnt_qposadr[act_joints]
        self._vadr = model.jnt_dofadr[act_joints]
        self.joint_range = model.jnt_range[act_joints].copy()
        self.default_pose = np.asarray(cfg.default_pose, dtype=np.float64)
        if self.default_pose.shape != (12,):
            raise ValueError(f"default_pose needs 12 angles, got {self.default_pose.shape}")
        self._ctrl_lo, self._ctrl_hi = model.actuator_ctrlrange[:, 0].copy(), model.actuator_ctrlrange[:, 1].copy()
        self._sensor = {model.sensor(i).name: (int(model.sensor_adr[i]), int(model.sensor_dim[i]))
                        for i in range(model.nsensor)}
        self._foot_contact_idx = self._sensor_idx([f"{leg}_foot_contact" for leg in LEGS], 1)[:, 0]
        self._foot_force_idx = self._sensor_idx([f"{leg}_foot_force" for leg in LEGS], 3, optional=True)
        self._foot_pos_idx = self._sensor_idx([f"{leg}_foot_pos" for leg in LEGS], 3)
        self._foot_vel_idx = self._sensor_idx([f"{leg}_foot_vel" for leg in LEGS], 3)
        legs = [f"{leg}_thigh_contact" for leg in LEGS] + [f"{leg}_calf_contact" for leg in LEGS]
        self._leg_contact_idx = self._sensor_idx(legs, 1, optional=True)[:, 0]
        self._base_contact_idx = self._sensor_idx(["base_contact"], 1, optional=True)[0, 0]
        self._home = next((k for k in range(model.nkey) if model.key(k).name == "home"), -1)
        self._home_qpos = (model.key_qpos[self._home] if self._home >= 0 else model.qpos0).copy()
        self._home_qpos[self._qadr] = self.default_pose
        self._home_qpos[2] = self._standing_height(model)

        self.batch = mjbatch.Batch(model, self.num_envs, nthread=cfg.nthread, persistent=True)
        self._qpos, self._qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        self._ctrl = self.batch.bind("ctrl")
        self._warmstart = self.batch.bind("qacc_warmstart")
        self._sensordata = self.batch.bind("sensordata")
        self._actuator_force = self.batch.bind("actuator_force")
        self._bad = mujoco.mjtWarning.mjWARN_BADQACC.value

        n = self.num_envs
        self.dt = cfg.control_dt
        self.max_episode_steps = cfg.max_episode_steps
        self._resample_steps = (None if cfg.resample_seconds is None
                                else max(round(cfg.resample_seconds / self.dt), 1))
        self._cmd_lo = np.array([r[0] for r in cfg.command_ranges], dtype=np.float64)
        self._cmd_hi = np.array([r[1] for r in cfg.command_ranges], dtype=np.float64)
        self.command = np.zeros((n, 3))
        self.action = np.zeros((n, 12))
        self.last_action = np.zeros((n, 12))
        self.last_joint_vel = np.zeros((n, 12))
        self.air_time = np.zeros((n, 4))
        self.swing_peak = np.zeros((n, 4))
        self.last_contact = np.zeros((n, 4), bool)
        self.episode_step = np.zeros(n, np.int64)
        self.episode_return = np.zeros(n)
        self.episode_start = np.zeros(n)
        self.episode_terms = {k: np.zeros(n) for k, w in self.weights.items() if w != 0.0}
        self.fixed_commands: np.ndarray | None = None
        self.last_state: Go2State | None = None
        self._rng = np.random.default_rng(seed)
        self.amp_observation_fn = amp_observation_fn
        self._amp_prev: np.ndarray | None = None
        if not 0.0 <= reference_init_prob <= 1.0:
            raise ValueError(f"reference_init_prob must lie in [0, 1], got {reference_init_prob}")
        if reference_init_prob > 0 and reference_motion is None:
            raise ValueError("reference_init_prob > 0 needs a reference_motion (a rlkit.envs.go2_gaits.MotionClip) "
                             "to start episodes from")
        if reference_motion is not None and abs(float(reference_motion.dt) - cfg.control_dt) > 1e-9:
            raise ValueError(f"the reference motion's frames are {reference_motion.dt} s apart, the env's control "
                             f"step is {cfg.control_dt} s: make the clip at the env's dt (GaitParams(dt=...))")
        self.reference_motion, self.reference_init_prob = reference_motion, float(reference_init_prob)
        self._renderer: mujoco.Renderer | None = None
        self._render_data: mujoco.MjData | None = None
        self.closed = False

        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (12,), np.float32)
        self.action_space = batch_space(self.single_action_space, n)
        self._reset_sims(np.arange(n))
        dim = self.observation_fn(self._state(np.arange(n))).shape[1]
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)

    def _standing_height(self, model: mujoco.MjModel) -> float:
        """Base height at which the lowest foot of the default pose clears the floor by 5 mm."""
        data = mujoco.MjData(model)
        data.qpos[:] = self._home_qpos
        data.qpos[2] = 0.0
        mujoco.mj_kinematics(model, data)
        feet = [model.site(f"{leg}_foot").id for leg in LEGS]
        return float(-data.site_xpos[feet, 2].min() + FOOT_RADIUS + 0.005)

    def _sensor_idx(self, names: list[str], dim: int, optional: bool = False) -> np.ndarray:
        """(len(names), dim) sensordata indices; -1 rows for missing optional sensors (read as 0)."""
        rows = []
        for name in names:
            if name not in self._sensor:
                if not optional:
                    raise ValueError(f"the model has no sensor {name!r} (see assets/go2.xml)")
                rows.append([-1] * dim)
                continue
            adr, sdim = self._sensor[name]
            rows.append(list(range(adr, adr + dim)) if sdim >= dim else [-1] * dim)
        return np.array(rows, dtype=np.int64)

    def _read(self, sens: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """Gather sensordata columns ``idx`` (any shape); -1 entries read as 0."""
        if (idx >= 0).all():
            return sens[:, idx]
        return np.where(idx >= 0, sens[:, np.maximum(idx, 0)], 0.0)

    # -- state ----------------------------------------------------------------------------------------

    def _state(self, ids: np.ndarray | None = None) -> Go2State:
        """The :class:`Go2State` of all robots (``ids=None``) or of robots ``ids``, from the batch's arrays."""
        sel = slice(None) if ids is None else ids
        # copies: the batch rewrites its arrays in place at the next call (and at resets within this step)
        qpos, qvel, sens = self._qpos[sel].copy(), self._qvel[sel].copy(), self._sensordata[sel].copy()
        quat = qpos[:, 3:7]
        foot_pos = self._read(sens, self._foot_pos_idx)
        force = self._read(sens, self._foot_force_idx)
        return Go2State(
            base_pos=qpos[:, :3],
            base_quat=quat,
            base_lin_vel=quat_rotate_inverse(quat, qvel[:, :3]),  # free joint: world-frame linear velocity
            base_ang_vel=qvel[:, 3:6],  # free joint: body-frame angular velocity
            projected_gravity=projected_gravity(quat),
            joint_pos=qpos[:, self._qadr],
            joint_vel=qvel[:, self._vadr],
            last_joint_vel=self.last_joint_vel[sel],
            torques=self._actuator_force[sel].copy(),
            default_pose=self.default_pose,
            joint_range=self.joint_range,
            command=self.command[sel],
            action=self.action[sel],
            last_action=self.last_action[sel],
            foot_pos=foot_pos,
            foot_vel=self._read(sens, self._foot_vel_idx),
            foot_height=foot_pos[:, :, 2] - FOOT_RADIUS,
            foot_contact=self._read(sens, self._foot_contact_idx) > 0,
            foot_force=np.linalg.norm(force, axis=2),
            air_time=self.air_time[sel],
            first_contact=np.zeros((len(quat), 4), bool),
            touchdown_air_time=np.zeros((len(quat), 4)),
            touchdown_peak_height=np.zeros((len(quat), 4)),
            leg_contact=self._read(sens, self._leg_contact_idx) > 0,
            base_contact=self._read(sens, self._base_contact_idx) > 0,
            fell=np.zeros(len(quat), bool),
            episode_step=self.episode_step[sel],
            dt=self.dt,
        )

    # -- commands and resets --------------------------------------------------------------------------------

    def _sample_commands(self, ids: np.ndarray) -> None:
        if self.fixed_commands is not None:
            self.command[ids] = self.fixed_commands[ids]
            return
        cmd = self._rng.uniform(self._cmd_lo, self._cmd_hi, (len(ids), 3))  # c ~ U(lo, hi) per axis
        if self.config.zero_command_prob > 0:
            cmd[self._rng.random(len(ids)) < self.config.zero_command_prob] = 0.0
        self.command[ids] = cmd

    def set_commands(self, commands: np.ndarray | None) -> None:
        """Hold each robot's command fixed at ``commands`` (N, 3) from now on (None: sample again)."""
        if commands is None:
            self.fixed_commands = None
            return
        cmd = np.broadcast_to(np.asarray(commands, dtype=np.float64), (self.num_envs, 3)).copy()
        self.fixed_commands = cmd
        self.command[:] = cmd

    def _reset_sims(self, ids: np.ndarray) -> None:
        """Put robots ``ids`` at the default pose with noise, zero their bookkeeping, draw new commands."""
        cfg, k = self.config, len(ids)
        self.batch.reset(ids, keyframe=np.full(k, self._home, np.int32), stage=mujoco.mjtStage.mjSTAGE_NONE.value)
        qpos = np.tile(self._home_qpos, (k, 1))
        qpos[:, self._qadr] += self._rng.uniform(-cfg.reset_joint_noise, cfg.reset_joint_noise, (k, 12))
        qpos[:, self._qadr] = np.clip(qpos[:, self._qadr], self.joint_range[:, 0], self.joint_range[:, 1])
        if cfg.random_yaw:
            yaw = self._rng.uniform(-np.pi, np.pi, k)
            qpos[:, 3:7] = np.stack([np.cos(yaw / 2), np.zeros(k), np.zeros(k), np.sin(yaw / 2)], axis=1)
        qvel = np.zeros((k, self.model.nv))
        qvel[:, :6] = self._rng.uniform(-cfg.reset_velocity_noise, cfg.reset_velocity_noise, (k, 6))
        if self.reference_init_prob > 0:
            self._reference_init(qpos, qvel)
        self._qpos[ids] = qpos
        self._qvel[ids] = qvel
        self._warmstart[ids] = 0.0
        self._ctrl[ids] = np.clip(self.default_pose, self._ctrl_lo, self._ctrl_hi)
        self.batch.forward(ids, stage=mujoco.mjtStage.mjSTAGE_VEL.value)  # sensors of the new state
        self.action[ids] = 0.0
        self.last_action[ids] = 0.0
        self.last_joint_vel[ids] = qvel[:, self._vadr]
        self.air_time[ids] = 0.0
        self.swing_peak[ids] = 0.0
        self.last_contact[ids] = False
        self.episode_step[ids] = 0
        self.episode_return[ids] = 0.0
        self.episode_start[ids] = time.perf_counter()
        for sums in self.episode_terms.values():
            sums[ids] = 0.0
        self._sample_commands(ids)
        if self.amp_observation_fn is not None and self._amp_prev is not None:
            self._amp_prev[ids] = self._amp_obs(self._state(ids))

    def _reference_init(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Reference-state initialization (AMP): start a share ``reference_init_prob`` of the resetting robots
        (rows of ``qpos``, ``qvel``, in place) at random frames of ``reference_motion``: its trunk height,
        joints and velocities, under the robot's own (random) heading."""
        clip = self.reference_motion
        rows = np.flatnonzero(self._rng.random(len(qpos)) < self.reference_init_prob)
        if len(rows) == 0:
            return
        frames = self._rng.integers(0, len(clip), len(rows))
        qpos[rows, 2] = clip.base_pos[frames, 2]
        qpos[np.ix_(rows, self._qadr)] = clip.joint_pos[frames]
        w, z = qpos[rows, 3], qpos[rows, 6]  # the reset's yaw-only quaternion
        yaw = 2.0 * np.arctan2(z, w)
        v = clip.base_lin_vel[frames]  # body frame -> world frame under that heading
        qvel[rows, 0] = np.cos(yaw) * v[:, 0] - np.sin(yaw) * v[:, 1]
        qvel[rows, 1] = np.sin(yaw) * v[:, 0] + np.cos(yaw) * v[:, 1]
        qvel[rows, 2] = v[:, 2]
        qvel[rows, 3:6] = clip.base_ang_vel[frames]  # the free joint's angular velocity is in the body frame
        qvel[np.ix_(rows, self._vadr)] = clip.joint_vel[frames]

    def _amp_obs(self, state: Go2State) -> np.ndarray:
        """``amp_observation_fn(state)`` as float32 (N, F), or a clear error for a wrong shape or NaN."""
        out = np.asarray(self.amp_observation_fn(state), dtype=np.float32)  # type: ignore[misc]
        n = len(state.base_pos)
        if out.ndim != 2 or out.shape[0] != n:
            raise ValueError(f"amp_observation_fn returned shape {out.shape}; expected ({n}, F): one row of "
                             "features per robot")
        if not np.isfinite(out).all():
            raise ValueError("amp_observation_fn returned NaN or inf: check the state fields it reads")
        return out

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every robot; ``seed`` (an int or one per robot) reseeds the env's Generator first."""
        if seed is not None:
            self._rng = np.random.default_rng(list(seed) if isinstance(seed, Sequence) else int(seed))
        ids = np.arange(self.num_envs)
        self._reset_sims(ids)
        self.last_state = self._state()
        obs = np.asarray(self.observation_fn(self.last_state), dtype=np.float32)
        if self.amp_observation_fn is not None:
            self._amp_prev = self._amp_obs(self.last_state)
        return obs, {"command": self.command.copy()}

    # -- step -----------------------------------------------------------------------------------------------

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Apply joint-target offsets for one control step; rewards, same-step autoreset (see the class)."""
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 12), -1.0, 1.0)
        self.last_action, self.action = self.action, a
        self._ctrl[:] = np.clip(self.default_pose + self.config.action_scale * a, self._ctrl_lo, self._ctrl_hi)
        warn_before = self.batch.warning[:, self._bad, 1].copy()
        self.batch.step(nstep=self.config.decimation, stage=mujoco.mjtStage.mjSTAGE_VEL.value)
        unstable = self.batch.warning[:, self._bad, 1] != warn_before  # MuJoCo reset this sim itself
        self.episode_step += 1

        s = self._state()
        self.air_time, s.first_contact, s.touchdown_air_time = update_air_time(
            self.air_time, s.foot_contact, self.last_contact, self.dt)
        self.swing_peak = np.maximum(self.swing_peak, s.foot_height)
        s.touchdown_peak_height = np.where(s.first_contact, self.swing_peak, 0.0)
        self.swing_peak = np.where(self.air_time > 0, self.swing_peak, 0.0)  # restart on the ground
        self.last_contact = s.foot_contact
        s.air_time = self.air_time

        cfg = self.config
        up_z = -s.projected_gravity[:, 2]  # cos(tilt) of the trunk's up axis
        fell = (s.base_pos[:, 2] < cfg.min_base_height) | (up_z < np.cos(cfg.max_tilt))
        if cfg.terminate_on_base_contact:
            fell |= s.base_contact
        fell &= ~unstable
        s.fell = fell
        truncated = ((self.episode_step >= self.max_episode_steps) & ~fell) | unstable

        reward, terms = combine_rewards(s, self.weights, cfg.reward_params, self.dt, cfg.only_positive_rewards,
                                        self.reward_fns)
        self.last_joint_vel = s.joint_vel.copy()
        self.episode_return += reward
        for name, value in terms.items():
            self.episode_terms[name] += value

        if self._resample_steps is not None:
            due = np.flatnonzero(self.episode_step % self._resample_steps == 0)
            if len(due):
                self._sample_commands(due)
        self.last_state = s
        obs = np.asarray(self.observation_fn(s), dtype=np.float32)
        infos: dict[str, Any] = {"reward_terms": terms, "command": self.command.copy()}
        if self.amp_observation_fn is not None:  # AMP's (s, s') features of this step, s' before any reset
            if self._amp_prev is None:
                raise RuntimeError("call reset() before step()")
            infos["amp_prev_obs"], infos["amp_obs"] = self._amp_prev.copy(), self._amp_obs(s)
            self._amp_prev = infos["amp_obs"].copy()  # the reset below replaces the rows of new episodes
        done = fell | truncated
        if done.any():
            ids = np.flatnonzero(done)
            infos["final_obs"], infos["_final_obs"] = obs.copy(), done
            infos["episode"] = {
                "r": np.where(done, self.episode_return, 0.0),
                "l": np.where(done, self.episode_step, 0),
                "t": np.where(done, np.round(time.perf_counter() - self.episode_start, 6), 0.0),
            }
            infos["_episode"] = done
            infos["episode_reward_terms"] = {k: np.where(done, v, 0.0) for k, v in self.episode_terms.items()}
            if unstable.any():
                infos["unstable"] = unstable
            self._reset_sims(ids)
            obs[ids] = self.observation_fn(self._state(ids))  # the new episodes' first observations
        return obs, reward, fell, truncated, infos

    # -- rendering ------------------------------------------------------------------------------------------

    def render(self, robot: int = 0, camera: str | int = "track", width: int = 640, height: int = 480,
               arrows: bool = True) -> np.ndarray:
        """An RGB frame (H, W, 3) of robot ``robot`` (needs offscreen OpenGL: MUJOCO_GL=egl or osmesa).

        With ``arrows``, the commanded planar velocity (green) and the measured one (red) are drawn from a
        point above the trunk, in the world frame, 1 m of arrow per 1 m/s; the yaw-rate command and the
        measured yaw rate are the blue and orange arrows along the vertical (up = counter-clockwise).
        """
        if self._renderer is None or (self._renderer.width, self._renderer.height) != (width, height):
            if self._renderer is not None:
                self._renderer.close()
            self._renderer = mujoco.Renderer(self.model, height=height, width=width)
            self._render_data = mujoco.MjData(self.model)
        assert self._render_data is not None
        d = self._render_data
        self.batch.get_data(robot, d)
        mujoco.mj_forward(self.model, d)
        self._renderer.update_scene(d, camera=camera)
        if arrows:
            self._draw_velocity_arrows(robot, d)
        return self._renderer.render()

    def _draw_velocity_arrows(self, robot: int, d: mujoco.MjData) -> None:
        """Add command and measured-velocity arrows to the renderer's scene (body-frame values, drawn in the world)."""
        assert self._renderer is not None
        scene = self._renderer.scene
        w, x, y, z = d.qpos[3:7]
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        c, s_ = np.cos(yaw), np.sin(yaw)
        start = d.qpos[:3] + np.array([0.0, 0.0, 0.15])
        state = self.last_state
        measured = (np.zeros(3) if state is None or robot >= len(state.base_lin_vel) else
                    np.array([*state.base_lin_vel[robot, :2], state.base_ang_vel[robot, 2]]))
        vectors = (
            (self.command[robot], (0.1, 0.8, 0.1, 1.0), (0.1, 0.3, 0.9, 1.0)),
            (measured, (0.9, 0.15, 0.1, 1.0), (1.0, 0.55, 0.0, 1.0)),
        )
        for k, (v, planar_rgba, yaw_rgba) in enumerate(vectors):
            start = start + np.array([0.0, 0.0, 0.03 * k])  # the measured arrows a little higher, both visible
            planar = np.array([c * v[0] - s_ * v[1], s_ * v[0] + c * v[1], 0.0])
            for vec, rgba, width in ((planar, planar_rgba, 0.012), (np.array([0.0, 0.0, 0.3 * v[2]]), yaw_rgba, 0.01)):
                if np.linalg.norm(vec) < 1e-3 or scene.ngeom >= scene.maxgeom:
                    continue
                geom = scene.geoms[scene.ngeom]
                mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                                    np.asarray(rgba, dtype=np.float32))
                mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, width, start, start + vec)
                scene.ngeom += 1

    def close(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.closed = True


class Go2Env(gym.Env):
    """One Go2 robot as a plain :class:`gymnasium.Env` (no autoreset): for evaluation, videos and env checks.

    Same observations, actions, rewards and config as :class:`Go2VecEnv` (which it wraps with one robot and
    one MuJoCo thread); ``info`` holds ``reward_terms`` (floats) and ``command``. Other keywords
    (``amp_observation_fn``, ``reference_motion``, ``reference_init_prob``) go to the :class:`Go2VecEnv`.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        config: Go2Config | None = None,
        observation_fn: ObservationFn | None = None,
        render_mode: str | None = None,
        reward_fns: Mapping[str, Callable[..., np.ndarray]] | None = None,
        **vec_kwargs: Any,
    ) -> None:
        cfg = replace(config if config is not None else Go2Config(), nthread=1)
        self.vec = Go2VecEnv(1, cfg, observation_fn, reward_fns=reward_fns, **vec_kwargs)
        self.config = cfg
        self.observation_space = self.vec.single_observation_space
        self.action_space = self.vec.single_action_space
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.vec.metadata["render_fps"]}
        self.spec = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        first = self._np_random is None
        super().reset(seed=seed)
        if seed is not None or first:
            self.vec._rng = self.np_random  # one Generator: commands and reset noise
        obs, info = self.vec.reset()
        return obs[0], {"command": info["command"][0]}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, infos = self.vec.step(np.asarray(action).reshape(1, 12))
        info: dict[str, Any] = {"reward_terms": {k: float(v[0]) for k, v in infos["reward_terms"].items()},
                                "command": infos["command"][0]}
        if "_final_obs" in infos:
            obs = infos["final_obs"]
            info["episode"] = {k: infos["episode"][k][0] for k in ("r", "l")}
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def render(self) -> np.ndarray:
        return self.vec.render(0)

    def close(self) -> None:
        self.vec.close()


# -- env ids ------------------------------------------------------------------------------------------------


def parse_go2_id(env_id: str) -> dict[str, str]:
    """``"go2:<commands>[:<physics>]"`` -> go2_config arguments, e.g. ``"go2:x"``, ``"go2:omni:fast"``."""
    if not env_id.startswith(GO2_PREFIX):
        raise ValueError(f"not a Go2 env id: {env_id!r} (they are written 'go2:<commands>[:<physics>]')")
    commands, _, physics = env_id[len(GO2_PREFIX):].partition(":")
    physics = physics or "legged_gym"
    if commands not in COMMAND_PRESETS or physics not in PHYSICS_PRESETS:
        raise ValueError(f"unknown Go2 env id {env_id!r}: commands one of {sorted(COMMAND_PRESETS)}, physics one "
                         f"of {sorted(PHYSICS_PRESETS)}")
    return {"commands": commands, "physics": physics}


def make_go2_vec_env(env_id: str, num_envs: int, seed: int = 0, config: Go2Config | None = None,
                     **kwargs: Any) -> Go2VecEnv:
    """A reset :class:`Go2VecEnv` for ``"go2:<commands>[:<physics>]"`` (``config`` overrides the id's presets;
    ``kwargs`` go to ``Go2VecEnv``, e.g. ``observation_fn``), seeded as ``make_vec_env`` seeds."""
    cfg = config if config is not None else go2_config(**parse_go2_id(env_id))
    env = Go2VecEnv(num_envs, cfg, seed=seed, **kwargs)
    env.reset(seed=[seed + i for i in range(num_envs)])
    env.action_space.seed(seed)
    env.single_action_space.seed(seed)
    return env


def make_go2_env(env_id: str, seed: int | None = None, config: Go2Config | None = None, **kwargs: Any) -> Go2Env:
    """A single-robot :class:`Go2Env` for ``"go2:<commands>[:<physics>]"``, reset with ``seed`` when given."""
    cfg = config if config is not None else go2_config(**parse_go2_id(env_id))
    env = Go2Env(cfg, **kwargs)
    if seed is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
    return env
