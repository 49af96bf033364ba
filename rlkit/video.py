"""Rollout videos: record RGB frames from an environment, save them (mp4, GIF fallback), embed them inline.

Videos are embedded in notebooks as base64 data, so they survive in the saved .ipynb and play offline.
MuJoCo renders offscreen; on Linux set ``MUJOCO_GL=egl`` (bootstrap.py does) before mujoco is imported.
"""

from __future__ import annotations

import base64
import tempfile
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

Frames = Sequence[np.ndarray]


def _to_uint8(frame: Any) -> np.ndarray:
    """An (H, W, 3) uint8 copy of a frame (floats in [0, 1] are scaled; an alpha channel is dropped)."""
    arr = np.asarray(frame)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise ValueError(f"a frame must be an (H, W, 3) RGB array, got shape {arr.shape}")
    arr = arr[..., :3]
    if arr.dtype != np.uint8:
        if np.issubdtype(arr.dtype, np.floating) and arr.size and float(np.nanmax(arr)) <= 1.0:
            arr = arr * 255.0
        arr = np.clip(np.nan_to_num(arr), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(arr)


def render_frame(
    env_or_model: Any, width: int = 480, height: int = 480, camera: int | str = -1
) -> np.ndarray:
    """One RGB frame (uint8, H x W x 3) from a gymnasium env, a dm_control env/physics or a MuJoCo model.

    A gymnasium env must be made with ``render_mode="rgb_array"`` (its own size is used); an ``MjModel`` or
    ``(MjModel, MjData)`` pair is rendered with ``mujoco.Renderer`` at ``width x height`` (clamped to the
    model's offscreen buffer), ``camera=-1`` being the free camera.
    """
    obj = env_or_model
    if hasattr(obj, "physics") and not hasattr(obj, "render_mode"):  # dm_control environment
        obj = obj.physics
    if hasattr(obj, "render_mode"):  # gymnasium env (wrappers forward render_mode)
        if obj.render_mode != "rgb_array":
            raise ValueError(f"render_frame needs an env made with render_mode='rgb_array', got "
                             f"{obj.render_mode!r}: gym.make(env_id, render_mode='rgb_array')")
        return _to_uint8(obj.render())
    if hasattr(obj, "named") and hasattr(obj, "render"):  # dm_control Physics
        return _to_uint8(obj.render(height=height, width=width, camera_id=camera))
    import mujoco

    model, data = obj if isinstance(obj, tuple) else (obj, None)
    if not isinstance(model, mujoco.MjModel):
        raise TypeError(f"render_frame: cannot render a {type(env_or_model).__name__}")
    if data is None:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
    width = min(width, model.vis.global_.offwidth)
    height = min(height, model.vis.global_.offheight)
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        renderer.update_scene(data, camera=camera)
        return _to_uint8(renderer.render())


def record_rollout(
    policy: Callable[[np.ndarray], Any], env: Any, max_steps: int = 500, seed: int = 0
) -> list[np.ndarray]:
    """Run one episode of ``policy`` (obs -> action) and return its frames, the reset frame first.

    ``env`` is a gymnasium env made with ``render_mode="rgb_array"``; the episode stops at termination,
    truncation or ``max_steps`` actions. Torch tensors returned by the policy are converted to numpy.
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError("record_rollout needs gym.make(env_id, render_mode='rgb_array'); this env has "
                         f"render_mode={getattr(env, 'render_mode', None)!r}")
    obs, _ = env.reset(seed=seed)
    frames = [render_frame(env)]
    for _ in range(max_steps):
        action = policy(obs)
        if hasattr(action, "detach"):
            action = action.detach().cpu().numpy()
        obs, _, terminated, truncated, _ = env.step(action)
        frames.append(render_frame(env))
        if terminated or truncated:
            break
    return frames


def _ffmpeg_exe() -> str | None:
    """Path of imageio-ffmpeg's bundled ffmpeg, or None when it is missing."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return None


def _even(frame: np.ndarray) -> np.ndarray:
    """Pad odd heights/widths by one edge row/column (H.264 with yuv420p needs even sizes)."""
    h, w = frame.shape[:2]
    if h % 2 or w % 2:
        frame = np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
    return frame


def _write_mp4(frames: list[np.ndarray], path: Path, fps: float) -> None:
    """Encode uint8 RGB frames as H.264 mp4 with imageio-ffmpeg (plays in browsers and notebooks)."""
    import imageio_ffmpeg

    h, w = frames[0].shape[:2]
    writer = imageio_ffmpeg.write_frames(str(path), (w, h), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
                                         macro_block_size=2, quality=7)
    writer.send(None)
    try:
        for frame in frames:
            writer.send(frame)
    finally:
        writer.close()


def _write_gif(frames: list[np.ndarray], path: Path, fps: float) -> None:
    """Animated GIF with Pillow (the fallback when ffmpeg is unavailable)."""
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=max(int(1000 / fps), 1), loop=0)


def _prepare(frames: Frames) -> list[np.ndarray]:
    """Validate frames (non-empty, one shape) and make them even-sized uint8."""
    out = [_even(_to_uint8(f)) for f in frames]
    if not out:
        raise ValueError("no frames to save")
    if any(f.shape != out[0].shape for f in out):
        raise ValueError("all frames must have the same shape")
    return out


def save_video(frames: Frames, path: str | Path, fps: float = 30) -> Path:
    """Write frames to ``path`` as mp4 (imageio-ffmpeg) or GIF (``.gif`` suffix); returns the written path.

    Without a usable ffmpeg an mp4 request falls back to a GIF next to it (``.gif`` suffix), with a warning.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    prepared = _prepare(frames)
    if path.suffix.lower() == ".gif":
        _write_gif(prepared, path, fps)
        return path
    if _ffmpeg_exe() is None:
        gif = path.with_suffix(".gif")
        warnings.warn(f"ffmpeg is not available (pip install imageio-ffmpeg); writing {gif} instead of "
                      f"{path}", RuntimeWarning, stacklevel=2)
        _write_gif(prepared, gif, fps)
        return gif
    _write_mp4(prepared, path, fps)
    return path


def video_html(frames_or_path: Frames | str | Path, fps: float = 30, width: int = 480) -> str:
    """An HTML ``<video>`` (or ``<img>`` for GIF) tag with the video inline as base64 data."""
    if isinstance(frames_or_path, (str, Path)):
        path = Path(frames_or_path)
        data = path.read_bytes()
        suffix = path.suffix.lower()
    else:
        with tempfile.TemporaryDirectory(prefix="rlkit-video-") as tmp:
            path = save_video(frames_or_path, Path(tmp) / "rollout.mp4", fps=fps)
            data = path.read_bytes()
            suffix = path.suffix.lower()
    b64 = base64.b64encode(data).decode("ascii")
    if suffix == ".gif":
        return f'<img width="{width}" src="data:image/gif;base64,{b64}"/>'
    mime = "video/webm" if suffix == ".webm" else "video/mp4"
    return (f'<video width="{width}" controls autoplay loop muted playsinline>'
            f'<source src="data:{mime};base64,{b64}" type="{mime}"/>'
            "Your browser cannot play this video.</video>")


def show_video(frames: Frames | str | Path, fps: float = 30, width: int = 480) -> Any:
    """An ``IPython.display.HTML`` with the video embedded (base64): the last line of a cell shows it."""
    from IPython.display import HTML

    return HTML(video_html(frames, fps=fps, width=width))
