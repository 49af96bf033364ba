"""Install files agree with each other, the README and CI run the same commands, and the CLI fails politely."""

import importlib.util
import json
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
    tiers = mod.test_tiers(Path("PY"))
    assert [name for name, _, _ in tiers] == ["lint", "unit", "corpus", "nbval", "grading"]
    cmds = dict((name, c) for name, _, c in tiers)
    assert cmds["lint"] == [["PY", "-m", "ruff", "check", "."], ["PY", "-m", "rlkit", "course", "build", "--check"]]
    (nbval,) = cmds["nbval"]
    assert nbval[1:4] == ["-m", "pytest", "solutions"] and "--nbval-lax" in nbval
    for name in ("unit", "corpus", "grading"):
        (cmd,) = cmds[name]
        assert cmd[1:3] == ["-m", "pytest"] and "solutions" not in cmd and "--nbval-lax" not in cmd
    assert mod.test_commands(Path("PY")) == [c for _, _, cs in tiers for c in cs]


def _tier_of_each_file(mod) -> dict[str, list[str]]:
    """Test file -> the tiers whose pytest commands name it."""
    seen: dict[str, list[str]] = {}
    for name, _, commands in mod.test_tiers(Path("PY")):
        for cmd in commands:
            for arg in cmd:
                if arg.startswith("tests/") or arg == "tests":
                    seen.setdefault(arg, []).append(name)
    return seen


def test_every_test_file_is_in_exactly_one_tier():
    mod = bootstrap()
    seen = _tier_of_each_file(mod)
    files = {f"tests/{p.name}" for p in (ROOT / "tests").glob("test_*.py")}
    assert set(seen) == files, f"in no tier: {sorted(files - set(seen))}; not a test file: {sorted(set(seen) - files)}"
    assert {f: t for f, t in seen.items() if len(t) != 1} == {}
    assert seen["tests/test_grader.py"] == ["corpus"] and seen["tests/test_grade_nb02.py"] == ["grading"]
    assert seen["tests/test_project_files.py"] == ["unit"]
    # every pattern still names a file: a renamed grader test would otherwise drop silently into `unit`
    for tier, patterns in mod.TIER_PATTERNS.items():
        for pattern in patterns:
            assert any(mod.fnmatch(Path(f).name, pattern) for f in files) or "*" in pattern, (tier, pattern)


def test_a_new_test_file_lands_in_one_tier(tmp_path):
    mod = bootstrap()
    for name in ("test_something_new.py", "test_grader.py", "test_corpus_extra.py", "test_grade_nb10.py"):
        (tmp_path / name).write_text("")
    (tmp_path / "helper.py").write_text("")
    assert mod.tier_files(tmp_path) == {"unit": ["tests/test_something_new.py"],
                                        "corpus": ["tests/test_corpus_extra.py", "tests/test_grader.py"],
                                        "grading": ["tests/test_grade_nb10.py"]}


def test_bootstrap_test_runs_every_command_in_the_smoke_budget_strictly(monkeypatch, capsys):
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
    out = capsys.readouterr().out
    for i, (name, title, _) in enumerate(mod.test_tiers(Path("PY")), 1):
        assert re.search(rf"=== tier {i}/5: {title} \({name}\) passed in \d+\.\d s", out), name
        assert re.search(rf"^{i} {title} \({name}\) +\d+\.\d +(\d+%|-)  passed$", out, re.MULTILINE), name
    assert re.search(r"^total +\d+\.\d +(100%|-)  passed$", out, re.MULTILINE)


def test_bootstrap_stops_at_the_first_failure(monkeypatch, capsys):
    mod = bootstrap()
    calls = []
    monkeypatch.setattr(mod, "ensure_env", lambda: Path("PY"))
    monkeypatch.setattr(mod, "run", lambda cmd, **kw: calls.append(cmd) or 3)
    assert mod.main(["test"]) == 3
    out = capsys.readouterr().out
    assert len(calls) == 1 and "FAILED (exit 3)" in out
    assert re.search(r"^1 lint and build check \(lint\) .*failed \(exit 3\)$", out, re.MULTILINE)
    assert "not run (an earlier tier failed): unit, corpus, nbval, grading" in out


def test_bootstrap_stops_at_the_first_failing_tier_and_keeps_the_rows_so_far(monkeypatch, capsys):
    mod = bootstrap()
    calls = []
    monkeypatch.setattr(mod, "ensure_env", lambda: Path("PY"))
    monkeypatch.setattr(mod, "run", lambda cmd, **kw: calls.append(cmd) or (1 if "tests/test_grader.py" in cmd else 0))
    assert mod.main(["test"]) == 1
    out = capsys.readouterr().out
    assert len(calls) == 4  # ruff, build --check, unit, corpus
    assert re.search(r"^2 unit tests \(unit\) .*  passed$", out, re.MULTILINE)
    assert re.search(r"^3 grader corpus \(corpus\) .*  failed \(exit 1\)$", out, re.MULTILINE)
    assert re.search(r"^total .*  failed$", out, re.MULTILINE)
    assert "not run (an earlier tier failed): nbval, grading" in out


def test_bootstrap_runs_one_tier_with_extra_pytest_args(monkeypatch, capsys):
    mod = bootstrap()
    calls = []
    monkeypatch.setattr(mod, "ensure_env", lambda: Path("PY"))
    monkeypatch.setattr(mod, "run", lambda cmd, **kw: calls.append(cmd) or 0)
    unit = dict((n, c) for n, _, c in mod.test_tiers(Path("PY")))["unit"]
    assert mod.main(["test", "--tier", "unit", "--", "-k", "seeding"]) == 0
    assert calls == [[*unit[0], "-k", "seeding"]]
    calls.clear()
    assert mod.main(["test", "--tier=lint,corpus"]) == 0
    assert [c[2] for c in calls] == ["ruff", "rlkit", "pytest"]
    assert "=== tier 3/5: grader corpus (corpus) passed" in capsys.readouterr().out
    assert mod.main(["test", "--tier", "nonsense"]) == 2
    assert "the tiers are: lint, unit, corpus, nbval, grading" in capsys.readouterr().out
    assert mod.main(["test", "--bogus"]) == 2


def test_bootstrap_test_list_prints_the_tiers(capsys):
    assert bootstrap().main(["test", "--list"]) == 0
    out = capsys.readouterr().out
    assert "tests/test_grader.py" in out and out.index("corpus") < out.index("nbval") < out.index("grading")


def test_bootstrap_test_in_the_student_bundle_says_what_it_runs(monkeypatch, capsys, tmp_path):
    mod = bootstrap()
    calls = []
    monkeypatch.setattr(mod, "ROOT", tmp_path)  # a bundle: no solutions/
    monkeypatch.setattr(mod, "ensure_env", lambda: Path("PY"))
    monkeypatch.setattr(mod, "run", lambda cmd, **kw: calls.append(cmd) or 0)
    assert mod.main(["test"]) == 0
    assert calls == [["PY", "-m", "rlkit", "doctor"], ["PY", "-m", "pytest", "tests", "-p", "no:cacheprovider"]]
    out = capsys.readouterr().out
    assert out.startswith("student bundle: running the setup doctor and the bundle's own tests")
    assert re.search(r"^2 bundle tests \(bundle\) .*  passed$", out, re.MULTILINE)


def test_readme_ci_section_documents_the_tiers():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    ci = text[text.index("\n## CI"):]
    assert "python3 bootstrap.py test --tier unit" in ci
    for name in bootstrap().TIERS:
        assert f"`{name}`" in ci, name


def test_bootstrap_lab_turns_the_jupyter_news_prompt_off(monkeypatch, tmp_path):
    mod = bootstrap()
    started = []
    monkeypatch.setattr(mod, "VENV", tmp_path)
    monkeypatch.delenv("JUPYTERLAB_DIR", raising=False)
    monkeypatch.setattr(mod, "ensure_env", lambda: Path("PY"))
    monkeypatch.setattr(mod.subprocess, "call", lambda cmd, **kw: started.append(cmd) or 0)
    assert mod.main(["lab"]) == 0 and started[0][:3] == ["PY", "-m", "jupyterlab"]
    # JupyterLab reads {sys.prefix}/share/jupyter/lab/settings/overrides.d/*.json (jupyterlab_server)
    path = tmp_path / "share" / "jupyter" / "lab" / "settings" / "overrides.d" / "rlkit.json"
    assert json.loads(path.read_text()) == {"@jupyterlab/apputils-extension:notification": {"fetchNews": "false"}}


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
