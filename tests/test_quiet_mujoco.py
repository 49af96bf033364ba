"""MuJoCo envs made through rlkit print no `settotalmass` deprecation warning, and their physics is unchanged.

MuJoCo writes that warning from C (fd 2, plus MUJOCO_LOG.TXT in the working directory), so these tests read
the file descriptors (capfd), not sys.stderr.
"""

from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from rlkit.envs import make_env, make_vec_env
from rlkit.envs.factory import quiet_settotalmass

HALF_CHEETAH_XML = Path(gym.__file__).parent / "envs" / "mujoco" / "assets" / "half_cheetah.xml"


@pytest.fixture(autouse=True)
def mujocos_own_warning_handler():
    """Each test starts from MuJoCo's own handler: importing dm_control (other tests do) installs an absl hook,
    which would take the warnings away from the file descriptors these tests read."""
    before = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(None)
    yield
    mujoco.set_mju_user_warning(before)


def test_the_warning_comes_from_mujoco_at_fd_level(capfd, tmp_path, monkeypatch):
    """The control: compiling gymnasium's half_cheetah.xml directly does print it (so capfd would see it)."""
    monkeypatch.chdir(tmp_path)
    assert 'settotalmass="14"' in HALF_CHEETAH_XML.read_text()
    mujoco.MjModel.from_xml_path(str(HALF_CHEETAH_XML))
    assert "compiler attribute 'settotalmass' is deprecated" in capfd.readouterr().err


@pytest.mark.parametrize("env_id", ["HalfCheetah-v5", "Hopper-v5", "InvertedPendulum-v5"])
def test_make_env_prints_no_settotalmass_warning(env_id, capfd, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    env = make_env(env_id, seed=0)
    env.step(env.action_space.sample())
    env.close()
    out, err = capfd.readouterr()
    assert "settotalmass" not in out + err
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert mujoco.get_mju_user_warning() is None  # MuJoCo's own handler is back


def test_vector_envs_and_dm_control_print_no_settotalmass_warning(capfd, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    make_vec_env("HalfCheetah-v5", 3, seed=0).close()
    make_env("dmc:cheetah-run", seed=0).close()  # dm_control's cheetah.xml sets it too
    out, err = capfd.readouterr()
    assert "settotalmass" not in out + err


def test_masses_and_dynamics_are_the_original_ones(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the direct compiles below warn and write MUJOCO_LOG.TXT
    original = mujoco.MjModel.from_xml_path(str(HALF_CHEETAH_XML))
    ours = make_env("HalfCheetah-v5")
    model = ours.unwrapped.model
    assert model.body_mass.sum() == pytest.approx(14.0)  # settotalmass="14" still applies
    np.testing.assert_array_equal(model.body_mass, original.body_mass)
    np.testing.assert_array_equal(model.body_inertia, original.body_inertia)
    reference = gym.make("HalfCheetah-v5")
    obs_a, _ = ours.reset(seed=3)
    obs_b, _ = reference.reset(seed=3)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(20, *ours.action_space.shape)).astype(np.float32)
    for action in actions:
        obs_a, rew_a, *_ = ours.step(action)
        obs_b, rew_b, *_ = reference.step(action)
        np.testing.assert_array_equal(obs_a, obs_b)
        assert rew_a == rew_b
    ours.close()
    reference.close()


def test_only_that_warning_is_silenced(capfd, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with quiet_settotalmass():
        hook = mujoco.get_mju_user_warning()
        hook("compiler attribute 'settotalmass' is deprecated and will be removed in a future release")
        hook("Nan, Inf or huge value in QACC at DOF 0. The simulation is unstable.")
    err = capfd.readouterr().err
    assert "settotalmass" not in err
    assert "WARNING: Nan, Inf or huge value in QACC at DOF 0" in err
    assert "Nan, Inf or huge value" in (tmp_path / "MUJOCO_LOG.TXT").read_text()  # logged as MuJoCo does
    assert mujoco.get_mju_user_warning() is None


def test_a_hook_set_by_someone_else_still_gets_other_warnings():
    seen: list[str] = []
    mujoco.set_mju_user_warning(seen.append)
    try:
        with quiet_settotalmass():
            mujoco.get_mju_user_warning()("compiler attribute 'settotalmass' is deprecated")
            mujoco.get_mju_user_warning()("something else")
        assert seen == ["something else"]
        assert mujoco.get_mju_user_warning() is not None
    finally:
        mujoco.set_mju_user_warning(None)
