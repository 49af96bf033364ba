"""Install files agree with each other, the README and CI run the same commands, and the CLI fails politely."""

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from packaging.specifiers import SpecifierSet
from packaging.version import Version

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the tomli that setuptools vendors
    from setuptools.compat.py310 import tomllib

ROOT = Path(__file__).resolve().parents[1]
LAB, TEST = "python3 bootstrap.py lab", "python3 bootstrap.py test"


def norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def lock() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and name.strip() and version.strip(), f"requirements.lock: {line!r} is not pinned with =="
            assert not re.search(r"[<>~!,;\[ ]", name + version), f"requirements.lock: {line!r}"
            pins[norm(name.strip())] = version.strip()
    return pins


def pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def bootstrap():
    spec = importlib.util.spec_from_file_location("bootstrap_under_test", ROOT / "bootstrap.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def rlkit(*args: str, cwd: Path = ROOT, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.run([sys.executable, "-m", "rlkit", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


# ------------------------------------------------------------------ pins


def test_lock_pins_every_package_exactly():
    pins = lock()
    assert len(pins) > 50
    assert pins["torch"] == "2.13.0"
    lines = [ln for ln in (ROOT / "requirements.lock").read_text().splitlines() if ln.strip()
             and not ln.startswith("#")]
    assert len(lines) == len(pins), "a package is listed twice in requirements.lock"


def test_pyproject_dependencies_are_pinned_to_the_lock():
    pins = lock()
    deps = pyproject()["project"]["dependencies"]
    assert deps
    for dep in deps:
        name, sep, version = dep.partition("==")
        assert sep, f"pyproject dependency {dep!r} is not pinned with =="
        assert norm(name) in pins, f"{dep} is not in requirements.lock"
        assert pins[norm(name)] == version, f"pyproject pins {dep}, requirements.lock has {pins[norm(name)]}"
    assert "torch==2.13.0" in deps


def test_the_running_environment_matches_the_lock():
    from importlib.metadata import version

    pins = lock()
    for name in ("numpy", "gymnasium", "mujoco", "nbformat", "pytest"):
        assert version(name) == pins[name], name
    assert version("torch").split("+")[0] == pins["torch"]  # a local tag such as +cpu is the same release


def test_environment_yml_mirrors_the_lock():
    env = yaml.safe_load((ROOT / "environment.yml").read_text())
    assert env["channels"] == ["conda-forge"]
    deps = env["dependencies"]
    pythons = [d for d in deps if isinstance(d, str) and re.match(r"^python\s*[=<>]", d)]
    assert pythons == ["python=3.11"], pythons
    assert Version("3.11") in SpecifierSet(pyproject()["project"]["requires-python"])
    assert "pip" in deps
    (pip_section,) = [d["pip"] for d in deps if isinstance(d, dict) and "pip" in d]
    assert "-r requirements.lock" in pip_section and "-e ." in pip_section
    # conda installs nothing else: every Python package comes from the lock
    assert [d for d in deps if isinstance(d, str) and d not in ("pip", "python=3.11")] == []


def test_bootstrap_supports_the_same_pythons_as_pyproject():
    lo, hi = bootstrap().SUPPORTED
    spec = SpecifierSet(pyproject()["project"]["requires-python"])
    assert Version(f"{lo[0]}.{lo[1]}") in spec and Version(f"{hi[0]}.{hi[1]}") in spec
    assert Version(f"{lo[0]}.{lo[1] - 1}") not in spec and Version(f"{hi[0]}.{hi[1] + 1}") not in spec


# ------------------------------------------------------------------ README, CI, bootstrap


def _quick_start(text: str) -> str:
    m = re.search(r"^(#+)\s*quick\s*start.*?$", text, re.IGNORECASE | re.MULTILINE)
    assert m, "README.md has no Quick start section"
    rest = text[m.end():]
    end = re.search(rf"^#{{1,{len(m.group(1))}}}\s", rest, re.MULTILINE)
    return rest[: end.start()] if end else rest


def _code_lines(section: str) -> list[str]:
    lines = []
    for block in re.findall(r"^```[^\n]*\n(.*?)^```", section, re.DOTALL | re.MULTILINE):
        lines += [ln.strip().removeprefix("$ ") for ln in block.splitlines() if ln.strip()
                  and not ln.strip().startswith("#")]
    return lines


def test_readme_quick_start_is_the_two_commands():
    readme = ROOT / "README.md"
    assert readme.is_file(), "README.md is missing"
    lines = _code_lines(_quick_start(readme.read_text(encoding="utf-8")))
    posix = [ln for ln in lines if ln.startswith("python3 ")]
    assert posix == [LAB, TEST], lines


def test_ci_runs_the_readme_test_command():
    run = (ROOT / ".ci" / "run").read_text()
    commands = [ln.strip() for ln in run.splitlines() if ln.strip() and not ln.strip().startswith("#")]
    assert TEST in commands
    assert run.startswith("#!") and "set -e" in run


def test_bootstrap_test_commands():
    mod = bootstrap()
    cmds = mod.test_commands(Path("PY"))
    assert cmds[0][:4] == ["PY", "-m", "ruff", "check"]
    assert ["PY", "-m", "rlkit", "course", "build", "--check"] in cmds
    (pytest_cmd,) = [c for c in cmds if c[1:3] == ["-m", "pytest"]]
    assert "tests" in pytest_cmd and "solutions" in pytest_cmd and "--nbval-lax" in pytest_cmd
    # build --check runs before the slow pytest run
    assert cmds.index(["PY", "-m", "rlkit", "course", "build", "--check"]) < cmds.index(pytest_cmd)


def test_bootstrap_test_runs_every_command_in_the_smoke_budget_strictly(monkeypatch):
    mod = bootstrap()
    calls = []
    monkeypatch.setattr(mod, "ensure_env", lambda: Path("PY"))
    monkeypatch.setattr(mod, "run", lambda cmd, **kw: calls.append((cmd, kw["env"])) or 0)
    monkeypatch.delenv("RLKIT_BUDGET", raising=False)
    assert mod.main(["test"]) == 0
    assert [c for c, _ in calls] == mod.test_commands(Path("PY"))
    for _, env in calls:
        assert env["RLKIT_BUDGET"] == "smoke" and env["RLKIT_STRICT_CHECKS"] == "1"
        assert env["MPLBACKEND"]


def test_bootstrap_stops_at_the_first_failure(monkeypatch, capsys):
    mod = bootstrap()
    calls = []
    monkeypatch.setattr(mod, "ensure_env", lambda: Path("PY"))
    monkeypatch.setattr(mod, "run", lambda cmd, **kw: calls.append(cmd) or 3)
    assert mod.main(["test"]) == 3
    assert len(calls) == 1 and "FAILED (exit 3)" in capsys.readouterr().out


def test_bootstrap_usage(capsys):
    assert bootstrap().main(["nonsense"]) == 2
    assert "bootstrap.py lab" in capsys.readouterr().out


# ------------------------------------------------------------------ the rlkit command


@pytest.mark.parametrize("args", [["--help"], ["grade", "--help"], ["course", "build", "--help"]])
def test_help_exits_zero(args):
    res = rlkit(*args)
    assert res.returncode == 0, res.stderr
    assert "usage: rlkit" in res.stdout


def test_grade_help_lists_the_options():
    out = rlkit("grade", "--help").stdout
    for opt in ("--out", "--jobs", "--budget", "--cell-timeout", "--test-timeout", "--memory-mb", "--force"):
        assert opt in out, opt


def test_grade_a_missing_folder_fails_politely(tmp_path):
    missing = tmp_path / "nonexistent"
    res = rlkit("grade", "01_spinning_up_concepts", str(missing), "--out", str(tmp_path / "out"))
    assert res.returncode != 0
    assert str(missing) in res.stderr and "error" in res.stderr.lower()
    assert "Traceback" not in res.stderr


def test_grade_an_unknown_assignment_fails_politely(tmp_path):
    subs = tmp_path / "subs"
    subs.mkdir()
    (subs / "alice.ipynb").write_text("{}")
    res = rlkit("grade", "no_such_assignment", str(subs), "--out", str(tmp_path / "out"))
    assert res.returncode != 0
    assert "no_such_assignment" in res.stderr and "error" in res.stderr.lower()
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout


def test_grade_rejects_an_unknown_budget(tmp_path):
    res = rlkit("grade", "01_spinning_up_concepts", str(tmp_path), "--out", str(tmp_path / "o"), "--budget", "x")
    assert res.returncode == 2 and "invalid choice" in res.stderr and "Traceback" not in res.stderr


def test_course_build_check_passes_on_the_repo():
    res = rlkit("course", "build", "--check")
    assert res.returncode == 0, res.stderr
    assert "up to date" in res.stdout and res.stderr == ""


def test_course_release_refuses_a_non_empty_folder(tmp_path):
    (tmp_path / "x").write_text("keep")
    res = rlkit("course", "release", str(tmp_path))
    assert res.returncode == 1 and "not empty" in res.stderr and "Traceback" not in res.stderr
