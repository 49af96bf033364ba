"""rlkit.doctor: the checks pass on this machine, and a broken renderer yields exit code 1 and a fix."""

import pytest

from rlkit import doctor


@pytest.fixture(scope="module")
def report():
    return doctor.doctor_report()


def test_report_has_every_check(report):
    assert tuple(c.name for c in report) == doctor.CHECK_NAMES
    assert all(isinstance(c.ok, bool) and c.detail for c in report)


def test_physics_and_egl_rendering_pass_here(report, monkeypatch):
    by_name = {c.name: c for c in report}
    assert by_name["mujoco physics"].ok, by_name["mujoco physics"].detail
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    ok, message = doctor.probe_render("egl")
    assert ok, message
    render = doctor.check_rendering()
    assert render.ok and "MUJOCO_GL=egl" in render.detail


def test_broken_rendering_fails_with_fix(monkeypatch, capsys):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    tried = []

    def broken(backend):
        tried.append(backend)
        return False, "could not create a GL context"

    monkeypatch.setattr(doctor, "probe_render", broken)
    assert doctor.run_doctor(verbose=True) == 1
    assert tried == ["egl", "osmesa"]
    out = capsys.readouterr().out
    assert "FAIL  offscreen rendering" in out
    assert "libegl" in out and "libosmesa" in out
    assert "1 required check(s) failed." in out


def test_lock_parsing_and_version_warning(tmp_path):
    lock = tmp_path / "requirements.lock"
    lock.write_text("# pins\nNumPy==0.0.1\ndm_control==1.0.52 ; python_version>'3'\n")
    pins = doctor.read_lock(lock)
    assert pins == {"numpy": "0.0.1", "dm-control": "1.0.52"}
    check = doctor.check_package("numpy", pins)
    assert check.status == "WARN" and "0.0.1" in check.detail
    assert doctor.check_package("not_a_package_xyz", pins).status == "FAIL"
