"""Reference gaits for the Go2, made here: foot trajectories turned into joint angles by the leg's inverse kinematics.

No dog motion capture can be downloaded, so AMP's reference motion (notebook 07) is generated: a kinematic
clip of the trunk moving level at a constant speed while each foot follows a stance/swing cycle, with the
12 joint angles from the analytic inverse kinematics of the Go2's legs (:func:`leg_ik`; checked against
MuJoCo's own forward kinematics in the tests). The gaits differ only in the legs' phase offsets:

    gait    FR   FL   RR   RL     legs in phase
    trot    0    .5   .5   0      the diagonal pairs (FR with RL, FL with RR)
    pace    0    .5   0    .5     the pairs on one side (FR with RR, FL with RL)
    bound   0    0    .5   .5     the front pair and the rear pair

One gait cycle of period T and duty factor beta, for each leg at its phase phi = (t / T + offset) mod 1:

    stance (phi < beta):  the foot stays put on the ground while the trunk moves at v: relative to the
                          hip it slides back from +s/2 to -s/2, s = v beta T (the stride)
    swing  (phi >= beta): u = (phi - beta) / (1 - beta); x = -s/2 + s (u - sin(2 pi u) / 2 pi),
                          z = h (1 - cos(2 pi u)) / 2: forward and up by the step height h, with zero
                          velocity at lift-off and touchdown

A :class:`MotionClip` holds whole cycles at the env's control dt: the trunk's pose and velocities, the joints'
angles and velocities (central differences around the periodic cycle), the feet in the world frame and
which feet are down. :meth:`MotionClip.states` turns it into a :class:`~rlkit.envs.go2.Go2State` batch, so the
AMP observation you write for the simulated robot (notebook 07) reads the clip with the same function.
"""

from __future__ import annotations

import os
import sys

if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must be set before mujoco is imported

import functools
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from rlkit.envs.go2 import DEFAULT_POSES, FOOT_RADIUS, LEGS, Go2State, load_model, quat_rotate_inverse

__all__ = [
    "GAITS",
    "GaitParams",
    "LegGeometry",
    "MotionClip",
    "clip_video_frames",
    "contact_synchrony",
    "gait_match",
    "leg_fk",
    "leg_ik",
    "load_clip",
    "make_clip",
]

# phase offsets of the legs FR, FL, RR, RL (fractions of a cycle)
GAITS: dict[str, tuple[float, float, float, float]] = {
    "trot": (0.0, 0.5, 0.5, 0.0),
    "pace": (0.0, 0.5, 0.0, 0.5),
    "bound": (0.0, 0.0, 0.5, 0.5),
}
# the leg pairs of each pairing (indices into LEGS = FR, FL, RR, RL)
PAIRINGS: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {
    "diagonal": ((0, 3), (1, 2)),  # FR-RL, FL-RR: in phase in a trot
    "same_side": ((0, 2), (1, 3)),  # FR-RR, FL-RL: in phase in a pace
    "front_rear": ((0, 1), (2, 3)),  # FR-FL, RR-RL: in phase in a bound
}


@dataclass(frozen=True)
class LegGeometry:
    """The Go2's legs as the kinematics sees them, read from the MuJoCo model (base frame, legs in ``LEGS`` order).

    ``hip`` (4, 3): the abduction joint's position; ``thigh_offset`` (4,): the thigh joint's offset along y
    from it (negative on the right legs); ``thigh_length`` (4,): thigh joint to knee along -z;
    ``foot`` (4, 2): the foot's (x, z) in the calf's frame. Joint axes: abduction x, thigh and knee y.
    """

    hip: np.ndarray
    thigh_offset: np.ndarray
    thigh_length: np.ndarray
    foot: np.ndarray

    @classmethod
    def from_model(cls, model: mujoco.MjModel | None = None) -> LegGeometry:
        model = model if model is not None else load_model()
        hip, offset, length, foot = [], [], [], []
        for leg in LEGS:
            hip.append(model.body(f"{leg}_hip").pos.copy())
            offset.append(float(model.body(f"{leg}_thigh").pos[1]))
            length.append(float(-model.body(f"{leg}_calf").pos[2]))
            site = model.site(f"{leg}_foot").pos
            foot.append([float(site[0]), float(site[2])])
        return cls(np.array(hip), np.array(offset), np.array(length), np.array(foot))


@functools.cache
def _default_geometry() -> LegGeometry:
    """The bundled model's legs, read once."""
    return LegGeometry.from_model()


def _geometry(geometry: LegGeometry | None) -> LegGeometry:
    return geometry if geometry is not None else _default_geometry()


def leg_fk(joint_pos: np.ndarray, geometry: LegGeometry | None = None) -> np.ndarray:
    """Feet positions in the base frame, ``(..., 4, 3)``, from joint angles ``(..., 12)`` (actuator order)."""
    g = _geometry(geometry)
    q = np.asarray(joint_pos, dtype=np.float64).reshape(*np.shape(joint_pos)[:-1], 4, 3)
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    dx, dz = g.foot[:, 0], g.foot[:, 1]
    # in the thigh's plane: thigh along -z rotated by q2 about y, then the calf's foot offset rotated by q2 + q3
    x = -g.thigh_length * np.sin(q2) + dx * np.cos(q2 + q3) + dz * np.sin(q2 + q3)
    z = -g.thigh_length * np.cos(q2) - dx * np.sin(q2 + q3) + dz * np.cos(q2 + q3)
    y = g.thigh_offset
    # abduction: rotate (x, y, z) about x by q1, then add the hip's position
    foot = np.stack([x, y * np.cos(q1) - z * np.sin(q1), y * np.sin(q1) + z * np.cos(q1)], axis=-1)
    return foot + g.hip


def leg_ik(feet: np.ndarray, geometry: LegGeometry | None = None) -> np.ndarray:
    """Joint angles ``(..., 12)`` that put the feet at ``feet`` ``(..., 4, 3)`` (base frame), knees bent
    backwards as the Go2's are (knee angle < 0); a ValueError where a foot is out of the leg's reach."""
    g = _geometry(geometry)
    p = np.asarray(feet, dtype=np.float64) - g.hip  # relative to the abduction joint
    py, pz = p[..., 1], p[..., 2]
    # abduction: in the leg's rotated frame the foot sits at y = thigh_offset, z = -sqrt(py^2 + pz^2 - offset^2)
    r_yz2 = py**2 + pz**2 - g.thigh_offset**2
    if np.any(r_yz2 <= 0):
        raise ValueError("leg_ik: a foot lies closer to the abduction axis than the hip's offset; move it out")
    z_leg = -np.sqrt(r_yz2)
    q1 = np.arctan2(pz, py) - np.arctan2(z_leg, g.thigh_offset)
    q1 = (q1 + np.pi) % (2 * np.pi) - np.pi
    x = p[..., 0]
    # the calf as one link from the knee to the foot: length l2, at angle delta from the calf's -z axis
    dx, dz = g.foot[:, 0], g.foot[:, 1]
    l1, l2 = g.thigh_length, np.hypot(dx, dz)
    delta = np.arctan2(dx, -dz)
    r2 = x**2 + z_leg**2
    cos_knee = (r2 - l1**2 - l2**2) / (2 * l1 * l2)
    if np.any(np.abs(cos_knee) > 1.0):
        far = float(np.sqrt(r2.max()))
        raise ValueError(f"leg_ik: a foot is {far:.3f} m from its thigh joint, beyond the leg's reach "
                         f"({float((l1 + l2).min()):.3f} m): lower the trunk or shorten the stride")
    knee = -np.arccos(np.clip(cos_knee, -1.0, 1.0))  # the effective knee angle, bent backwards
    # foot = l1 u(q2) + l2 u(q2 + knee) with u(a) = (-sin a, -cos a): solve for q2
    phi = np.arctan2(-x, -z_leg)
    q2 = phi - np.arctan2(l2 * np.sin(knee), l1 + l2 * np.cos(knee))
    q3 = knee + delta  # the calf joint's angle: the effective one plus the foot's angular offset
    return np.stack([q1, q2, q3], axis=-1).reshape(*p.shape[:-2], 12)


@dataclass(frozen=True)
class GaitParams:
    """A kinematic gait: ``gait`` (a :data:`GAITS` name), ``speed`` (m/s, forward), ``period`` (s per cycle),
    ``duty`` (share of the cycle a foot is down), ``step_height`` (m, the swing's peak above the ground),
    ``cycles`` (how many cycles the clip holds), ``dt`` (s per frame: the env's control dt),
    ``base_height`` (m; None: the height at which the default pose's feet touch the ground, 0.319 m; 0.28 m,
    the default, bends the knees a little more, as a walking Go2 does and the kp-20 servos let it)."""

    gait: str = "trot"
    speed: float = 0.5
    period: float = 0.5
    duty: float = 0.5
    step_height: float = 0.08
    cycles: int = 4
    dt: float = 0.02
    base_height: float | None = 0.28


@dataclass
class MotionClip:
    """A reference motion at a fixed frame step ``dt``: T frames of the trunk, joints and feet.

    ``base_pos`` (T, 3) world, ``base_quat`` (T, 4) w x y z, ``base_lin_vel`` / ``base_ang_vel`` (T, 3) in the
    body frame, ``joint_pos`` / ``joint_vel`` (T, 12) actuator order, ``foot_pos`` (T, 4, 3) world,
    ``foot_contact`` (T, 4) bool; ``periodic``: the last frame is followed by the first (a whole number of
    cycles), so that transition counts too. ``meta``: how it was made (the gait's parameters, the command).
    """

    name: str
    dt: float
    base_pos: np.ndarray
    base_quat: np.ndarray
    base_lin_vel: np.ndarray
    base_ang_vel: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    foot_pos: np.ndarray
    foot_contact: np.ndarray
    periodic: bool = True
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.joint_pos)
        if n < 2:
            raise ValueError(f"the reference clip {self.name!r} has {n} frame(s); AMP needs at least two (one "
                             "transition s -> s'): make it with more frames (make_clip(GaitParams(cycles=...)))")
        shapes = {"base_pos": (n, 3), "base_quat": (n, 4), "base_lin_vel": (n, 3), "base_ang_vel": (n, 3),
                  "joint_pos": (n, 12), "joint_vel": (n, 12), "foot_pos": (n, 4, 3), "foot_contact": (n, 4)}
        for key, shape in shapes.items():
            value = np.asarray(getattr(self, key))
            if value.shape != shape:
                raise ValueError(f"the reference clip {self.name!r}: {key} has shape {value.shape}, expected {shape}")
            if key != "foot_contact" and not np.isfinite(value).all():
                raise ValueError(f"the reference clip {self.name!r}: {key} holds NaN or inf")
            setattr(self, key, value.astype(bool) if key == "foot_contact" else value.astype(np.float64))

    def __len__(self) -> int:
        return len(self.joint_pos)

    @property
    def seconds(self) -> float:
        return len(self) * self.dt

    def states(self, frames: np.ndarray | None = None) -> Go2State:
        """The clip's frames (all, or ``frames``) as one :class:`Go2State` batch: what an AMP observation reads.

        Fields the clip does not define (torques, actions, command, ...) are zero; foot heights and contacts
        are the clip's own."""
        idx = np.arange(len(self)) if frames is None else np.asarray(frames, dtype=np.int64)
        foot = self.foot_pos[idx]
        return Go2State.blank(
            len(idx), base_pos=self.base_pos[idx], base_quat=self.base_quat[idx],
            base_lin_vel=self.base_lin_vel[idx], base_ang_vel=self.base_ang_vel[idx],
            joint_pos=self.joint_pos[idx], joint_vel=self.joint_vel[idx], last_joint_vel=self.joint_vel[idx],
            foot_pos=foot, foot_height=foot[:, :, 2] - FOOT_RADIUS, foot_contact=self.foot_contact[idx],
            dt=self.dt)

    def transitions(self) -> tuple[np.ndarray, np.ndarray]:
        """Frame indices (s, s') of every transition: t -> t + 1, and the last back to the first when periodic."""
        s = np.arange(len(self) if self.periodic else len(self) - 1)
        return s, (s + 1) % len(self)

    def base_frame_feet(self) -> np.ndarray:
        """Feet in the base frame, (T, 4, 3)."""
        rel = self.foot_pos - self.base_pos[:, None, :]
        quat = np.repeat(self.base_quat, 4, axis=0)
        return quat_rotate_inverse(quat, rel.reshape(-1, 3)).reshape(len(self), 4, 3)

    def save(self, path: str | Path) -> Path:
        """Write the clip as a plain ``.npz`` (arrays and a JSON ``meta``; loads without pickle)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: getattr(self, k) for k in ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel",
                                                  "joint_pos", "joint_vel", "foot_pos", "foot_contact")}
        header = {"name": self.name, "dt": self.dt, "periodic": self.periodic, "meta": self.meta}
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, header=np.array(json.dumps(header)), **arrays)
        tmp.replace(path)
        return path


def load_clip(path: str | Path) -> MotionClip:
    """A :class:`MotionClip` saved by :meth:`MotionClip.save` (a clear error for a file that is not one)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no reference clip at {path}: make one with rlkit.envs.go2_gaits.make_clip(...)"
                                ".save(path), or use a clip in data/amp/")
    with np.load(path, allow_pickle=False) as npz:
        if "header" not in npz:
            raise ValueError(f"{path} is not a reference clip (no header): save clips with MotionClip.save")
        header = json.loads(str(npz["header"]))
        arrays = {k: npz[k] for k in npz.files if k != "header"}
    return MotionClip(name=header["name"], dt=float(header["dt"]), periodic=bool(header["periodic"]),
                      meta=header.get("meta", {}), **arrays)


def _swing(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward progress in [0, 1] and height in [0, 1] of a swing at u in [0, 1): zero velocity at both ends."""
    return u - np.sin(2 * np.pi * u) / (2 * np.pi), 0.5 * (1.0 - np.cos(2 * np.pi * u))


def make_clip(params: GaitParams | None = None, geometry: LegGeometry | None = None, **changes: Any) -> MotionClip:
    """The kinematic gait ``params`` (fields of :class:`GaitParams` may be given as keywords) as a clip of
    ``cycles`` whole cycles at ``dt``; feet land where the default pose puts them, the trunk moves level."""
    p = params if params is not None else GaitParams()
    if changes:
        p = GaitParams(**{**asdict(p), **changes})
    if p.gait not in GAITS:
        raise ValueError(f"unknown gait {p.gait!r}; choose one of {sorted(GAITS)}")
    if not 0.0 < p.duty < 1.0:
        raise ValueError(f"duty must lie strictly between 0 and 1 (the share of a cycle a foot is down), got {p.duty}")
    if p.period <= 0 or p.dt <= 0 or p.cycles < 1 or p.step_height < 0:
        raise ValueError(f"period and dt must be > 0, cycles >= 1 and step_height >= 0, got {p}")
    per_cycle = round(p.period / p.dt)
    if per_cycle < 2 or abs(per_cycle * p.dt - p.period) > 1e-9:
        raise ValueError(f"the period ({p.period} s) must be a whole number (>= 2) of frames of dt = {p.dt} s")
    g = _geometry(geometry)
    nominal = leg_fk(np.asarray(DEFAULT_POSES["legged_gym"]), g)  # (4, 3): where the default pose puts the feet
    nominal[:, 2] = nominal[:, 2].mean()  # all four feet at one height under a level trunk
    height = FOOT_RADIUS - nominal[0, 2] if p.base_height is None else p.base_height

    n = per_cycle * p.cycles
    t = np.arange(n) * p.dt
    phase = (t[:, None] / p.period + np.asarray(GAITS[p.gait])[None, :]) % 1.0  # (T, 4)
    stride = p.speed * p.duty * p.period
    stance = phase < p.duty
    u_swing = np.clip((phase - p.duty) / (1.0 - p.duty), 0.0, 1.0)
    progress, lift = _swing(u_swing)
    rel_x = np.where(stance, stride / 2 - stride * phase / p.duty, -stride / 2 + stride * progress)
    rel_z = np.where(stance, 0.0, p.step_height * lift)
    feet_base = np.repeat(nominal[None], n, axis=0)
    feet_base[:, :, 0] += rel_x
    feet_base[:, :, 2] += rel_z
    feet_base[:, :, 2] += FOOT_RADIUS - nominal[0, 2] - height  # feet down touch the ground at any trunk height
    joint_pos = leg_ik(feet_base, g)
    joint_vel = (np.roll(joint_pos, -1, axis=0) - np.roll(joint_pos, 1, axis=0)) / (2 * p.dt)  # periodic cycle

    base_pos = np.stack([p.speed * t, np.zeros(n), np.full(n, height)], axis=1)
    base_quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    foot_world = feet_base + base_pos[:, None, :]
    return MotionClip(
        name=f"{p.gait}_{p.speed:g}mps", dt=p.dt, base_pos=base_pos, base_quat=base_quat,
        base_lin_vel=np.tile([p.speed, 0.0, 0.0], (n, 1)), base_ang_vel=np.zeros((n, 3)),
        joint_pos=joint_pos, joint_vel=joint_vel, foot_pos=foot_world, foot_contact=stance, periodic=True,
        meta={"generator": "rlkit.envs.go2_gaits.make_clip", "params": asdict(p), "base_height": float(height)})


def contact_synchrony(contacts: np.ndarray) -> dict[str, float]:
    """How alike the legs' contacts are, per pairing of :data:`PAIRINGS`: ``2 P(same state) - 1`` averaged over
    the pairing's two pairs and over time, in [-1, 1] (+1 always down or up together, -1 always opposite).

    ``contacts`` (T, 4) or (T, N, 4) bool, legs FR, FL, RR, RL (N robots pooled). A trot with duty 0.5 gives
    diagonal +1, same_side -1, front_rear -1; standing still gives +1 everywhere."""
    c = np.asarray(contacts, dtype=bool)
    if c.shape[-1] != 4 or c.ndim not in (2, 3) or c.shape[0] == 0:
        raise ValueError(f"contacts must be (T, 4) or (T, N, 4) bool, legs FR, FL, RR, RL; got {c.shape}")
    c = c.reshape(-1, 4)
    return {name: float(np.mean([2.0 * np.mean(c[:, i] == c[:, j]) - 1.0 for i, j in pairs]))
            for name, pairs in PAIRINGS.items()}


def gait_match(contacts: np.ndarray, reference: np.ndarray) -> float:
    """1 - mean |synchrony - the reference's synchrony| / 2 over the three pairings: 1 for the reference's
    contact pattern, 0 for its opposite (standing still scores 1/3 against a trot)."""
    mine, ref = contact_synchrony(contacts), contact_synchrony(reference)
    return float(1.0 - np.mean([abs(mine[k] - ref[k]) for k in PAIRINGS]) / 2.0)


def clip_video_frames(clip: MotionClip, seconds: float | None = None, every: int = 2, width: int = 480,
                      height: int = 360) -> list[np.ndarray]:
    """The clip played back on the Go2 model (kinematically: no physics), every ``every``-th frame, looping
    over ``seconds`` (default: the clip once), from the env's tracking camera."""
    model = load_model()
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, height=height, width=width)
    joints = [model.actuator_trnid[i, 0] for i in range(model.nu)]
    qadr = model.jnt_qposadr[joints]
    n = len(clip) if seconds is None else max(round(seconds / clip.dt), 1)
    frames = []
    try:
        for t in range(0, n, every):
            i = t % len(clip)
            laps = t // len(clip)  # a periodic clip loops on from where its last frame left the trunk
            data.qpos[:3] = clip.base_pos[i] + laps * (clip.base_pos[-1] - clip.base_pos[0] + clip.base_lin_vel[-1]
                                                       * clip.dt)
            data.qpos[3:7] = clip.base_quat[i]
            data.qpos[qadr] = clip.joint_pos[i]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera="track")
            frames.append(renderer.render())
    finally:
        renderer.close()
    return frames
