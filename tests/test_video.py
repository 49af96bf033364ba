"""rlkit.video: frames from InvertedPendulum-v5, mp4/GIF files, inline base64 HTML."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import base64
import re

import gymnasium as gym
import numpy as np
import pytest

from rlkit import video


@pytest.fixture(scope="module")
def frames():
    env = gym.make("InvertedPendulum-v5", render_mode="rgb_array", width=96, height=64)
    try:
        return video.record_rollout(lambda obs: np.array([3.0], dtype=np.float32), env, max_steps=8, seed=1)
    finally:
        env.close()


def test_frames_shape_dtype_and_motion(frames):
    assert 2 <= len(frames) <= 9
    assert all(f.shape == (64, 96, 3) and f.dtype == np.uint8 for f in frames)
    assert frames[0].std() > 5  # not a blank image
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).sum() > 0  # the cart moved


def test_render_frame_from_model():
    import mujoco

    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><light pos="0 0 2"/>'
        '<geom type="sphere" size="0.2" rgba="1 0 0 1"/></worldbody></mujoco>')
    frame = video.render_frame(model, width=33, height=21)
    assert frame.shape == (21, 33, 3) and frame.dtype == np.uint8 and frame.max() > 0


def test_save_mp4_gif_and_show(frames, tmp_path, monkeypatch):
    mp4 = video.save_video(frames, tmp_path / "roll.mp4", fps=20)
    assert mp4.suffix == ".mp4" and mp4.stat().st_size > 500
    assert mp4.read_bytes()[4:8] == b"ftyp"
    gif = video.save_video(frames[:3], tmp_path / "roll.gif")
    assert gif.read_bytes()[:6] == b"GIF89a"
    html = video.show_video(frames, fps=20, width=320)
    match = re.search(r'src="data:video/mp4;base64,([A-Za-z0-9+/=]+)"', html.data)
    assert match and base64.b64decode(match.group(1))[4:8] == b"ftyp"
    assert 'width="320"' in html.data
    odd = video.save_video([np.full((11, 13, 3), 128, np.uint8)] * 3, tmp_path / "odd.mp4")  # odd size padded
    assert odd.suffix == ".mp4" and odd.read_bytes()[4:8] == b"ftyp"
    monkeypatch.setattr(video, "_ffmpeg_exe", lambda: None)
    with pytest.warns(RuntimeWarning, match="ffmpeg"):
        fallback = video.save_video(frames, tmp_path / "nof.mp4")
    assert fallback.suffix == ".gif" and fallback.read_bytes()[:6] == b"GIF89a"
