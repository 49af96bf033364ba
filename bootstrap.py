#!/usr/bin/env python3
"""Set up rlkit on first use, then open the course or run the test suite.

    python3 bootstrap.py lab                # JupyterLab at notebooks/
    python3 bootstrap.py test               # every CI tier in order, timed, stops at the first failure
    python3 bootstrap.py test --tier unit   # one tier (or several: --tier unit,corpus), for developers
    python3 bootstrap.py test --tier unit -- -k seeding -x   # arguments after -- go to pytest
    python3 bootstrap.py test --list        # the tiers and the test files in each

Tiers of `test`, in order: lint (ruff, `rlkit course build --check`), unit (tests/ minus the tiers below),
corpus (tests/test_grader.py, tests/test_corpus*.py: the autograder on the bad-submission corpus), nbval
(every solutions/ notebook with --nbval-lax in the smoke budget), grading (tests/test_grade_nb*.py: solution,
untouched and mutant notebooks graded). A new test file lands in `unit` unless its name matches a pattern in
TIER_PATTERNS. In the student bundle (no solutions/) `test` runs the setup doctor and the bundle's own tests.

Standard library only, so it runs before anything is installed. It creates `.venv/` next to this file,
installs the pinned set in `requirements.lock` plus rlkit itself (editable), and reinstalls only when the
lock or pyproject.toml changed. Works the same on Linux, macOS and Windows (`py bootstrap.py lab`).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import time
import venv
from fnmatch import fnmatch
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
STAMP = VENV / ".rlkit-installed"
SUPPORTED = ((3, 11), (3, 13))  # 3.11: minari 0.5.4 (the expert datasets) needs it


def venv_python() -> Path:
    """The interpreter inside .venv (Scripts\\python.exe on Windows)."""
    if os.name == "nt":
        return VENV / "Scripts" / "python.exe"
    return VENV / "bin" / "python"


def wanted_stamp() -> str:
    """Hash of what decides the installed set: reinstall when it changes."""
    h = hashlib.sha256()
    for name in ("requirements.lock", "pyproject.toml"):
        h.update((ROOT / name).read_bytes())
    h.update(sys.version.encode())
    return h.hexdigest()


def run(cmd: list[str], **kw) -> int:
    print("+", " ".join(str(c) for c in cmd), flush=True)
    return subprocess.call([str(c) for c in cmd], cwd=ROOT, **kw)


def ensure_env() -> Path:
    """Create .venv and install the pinned dependencies, once."""
    lo, hi = SUPPORTED
    if not (lo <= sys.version_info[:2] <= hi):
        sys.exit(
            f"rlkit needs Python {lo[0]}.{lo[1]} to {hi[0]}.{hi[1]}; this is {sys.version.split()[0]}.\n"
            "Fix: install Python 3.11 (python.org, pyenv, or `conda create -n rlkit python=3.11`) and run "
            "this script with it."
        )
    py = venv_python()
    stamp = wanted_stamp()
    if py.exists() and STAMP.exists() and STAMP.read_text() == stamp:
        return py
    if not py.exists():
        print(f"Creating {VENV} ...", flush=True)
        venv.EnvBuilder(with_pip=True, clear=True).create(VENV)
    pip = [py, "-m", "pip", "install", "--disable-pip-version-check", "--progress-bar", "off"]
    extra = []
    if os.environ.get("RLKIT_TORCH_INDEX"):  # e.g. https://download.pytorch.org/whl/cpu for a CPU-only torch
        extra = ["--extra-index-url", os.environ["RLKIT_TORCH_INDEX"]]
    if run([*pip, *extra, "-r", "requirements.lock"]) != 0:
        sys.exit("Installing requirements.lock failed (see pip's message above). Fix it and rerun this command.")
    if run([*pip, "--no-deps", "-e", "."]) != 0:
        sys.exit("Installing rlkit itself failed (see above).")
    STAMP.write_text(stamp)
    return py


def course_env() -> dict[str, str]:
    """Environment for the course: offscreen MuJoCo rendering, headless matplotlib outside notebooks."""
    env = dict(os.environ)
    if sys.platform.startswith("linux"):
        env.setdefault("MUJOCO_GL", "egl")
    env.setdefault("PYTHONUTF8", "1")
    return env


# JupyterLab settings the course ships: no "Would you like to get notified about official Jupyter news?" prompt.
LAB_OVERRIDES = {"@jupyterlab/apputils-extension:notification": {"fetchNews": "false"}}


def lab_settings_dir(prefix: Path | None = None) -> Path:
    """JupyterLab's app settings directory for the environment at ``prefix`` (default .venv), which JupyterLab
    reads ``overrides.json`` and ``overrides.d/*.json`` from."""
    if os.environ.get("JUPYTERLAB_DIR"):
        return Path(os.environ["JUPYTERLAB_DIR"]) / "settings"
    return (VENV if prefix is None else prefix) / "share" / "jupyter" / "lab" / "settings"


def write_lab_overrides(prefix: Path | None = None) -> Path:
    """Write the course's JupyterLab defaults to ``overrides.d/rlkit.json`` (a user's own settings still win)."""
    path = lab_settings_dir(prefix) / "overrides.d" / "rlkit.json"
    text = json.dumps(LAB_OVERRIDES, indent=2) + "\n"
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return path


def lab_command(py: Path, port: int | None = None, open_browser: bool = True, extra: tuple[str, ...] = ()) -> list[str]:
    """The JupyterLab command that serves notebooks/ (also used by the test that checks it)."""
    cmd = [str(py), "-m", "jupyterlab", f"--ServerApp.root_dir={ROOT / 'notebooks'}", *extra]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-root")  # containers and CI machines often run as root
    if port is not None:
        cmd.append(f"--ServerApp.port={port}")
    if not open_browser:
        cmd.append("--no-browser")
    return cmd


# The tiers of `bootstrap.py test`, in the order they run: name -> title. A test file in tests/ belongs to the
# tier whose filename pattern it matches, else to `unit`, so every new test file lands in exactly one tier.
TIERS = {
    "lint": "lint and build check",
    "unit": "unit tests",
    "corpus": "grader corpus",
    "nbval": "nbval smoke of every notebook",
    "grading": "grading tests",
}
TIER_PATTERNS = {
    "corpus": ("test_grader.py", "test_corpus*.py"),  # the autograder end to end on tests/corpus
    "grading": ("test_grade_nb*.py",),  # solution / untouched / mutant notebooks graded
}
BUNDLE_TIERS = {"doctor": "setup doctor", "bundle": "bundle tests"}
PYTEST_OPTS = ("-p", "no:cacheprovider")
SLOWEST = ("--durations=10",)  # each pytest tier of the repo ends with its 10 slowest steps: where CI's time goes


def tier_of(test_file: str) -> str:
    """The tier of one test file (its name, e.g. ``test_grader.py``); ValueError when two patterns claim it."""
    claims = [tier for tier, patterns in TIER_PATTERNS.items() if any(fnmatch(test_file, p) for p in patterns)]
    if len(claims) > 1:
        raise ValueError(f"{test_file} matches the patterns of tiers {claims}: rename it or fix TIER_PATTERNS")
    return claims[0] if claims else "unit"


def tier_files(tests_dir: Path | None = None) -> dict[str, list[str]]:
    """Tier -> the test files it runs (``tests/test_*.py``, relative to the repo), for the pytest tiers."""
    tests_dir = ROOT / "tests" if tests_dir is None else tests_dir
    out: dict[str, list[str]] = {"unit": [], "corpus": [], "grading": []}
    for path in sorted(tests_dir.glob("test_*.py")):
        out[tier_of(path.name)].append(f"tests/{path.name}")
    return out


def test_tiers(py: Path) -> list[tuple[str, str, list[list[str]]]]:
    """Everything `bootstrap.py test` checks: (tier, title, commands) in order; each command must exit 0."""
    py_ = str(py)
    if not (ROOT / "solutions").is_dir():  # the student bundle: setup checks only
        return [("doctor", BUNDLE_TIERS["doctor"], [[py_, "-m", "rlkit", "doctor"]]),
                ("bundle", BUNDLE_TIERS["bundle"], [[py_, "-m", "pytest", "tests", *PYTEST_OPTS]])]
    files = tier_files()
    commands = {
        "lint": [[py_, "-m", "ruff", "check", "."], [py_, "-m", "rlkit", "course", "build", "--check"]],
        "unit": [[py_, "-m", "pytest", *files["unit"], *PYTEST_OPTS, *SLOWEST]],
        "corpus": [[py_, "-m", "pytest", *files["corpus"], *PYTEST_OPTS, *SLOWEST]],
        "nbval": [[py_, "-m", "pytest", "solutions", "--nbval-lax", "--nbval-cell-timeout=600", *PYTEST_OPTS,
                   *SLOWEST]],
        "grading": [[py_, "-m", "pytest", *files["grading"], *PYTEST_OPTS, *SLOWEST]],
    }
    return [(name, TIERS[name], commands[name]) for name in TIERS
            if name not in files or files[name]]  # a pytest tier without test files is left out


def test_commands(py: Path) -> list[list[str]]:
    """Every command of every tier, in order."""
    return [cmd for _, _, cmds in test_tiers(py) for cmd in cmds]


def tier_table(rows: list[tuple[int, str, str, float, str]], not_run: list[str]) -> str:
    """The summary printed at the end: one row per tier that ran (tier, seconds, share of the total, result)."""
    total = sum(sec for _, _, _, sec, _ in rows)
    lines = [f"{'tier':<40} {'seconds':>8} {'share':>6}  result"]
    for i, name, title, sec, result in rows:
        share = f"{100 * sec / total:.0f}%" if total > 0 else "-"
        lines.append(f"{f'{i} {title} ({name})':<40} {sec:>8.1f} {share:>6}  {result}")
    overall = "failed" if any(r != "passed" for *_, r in rows) else "passed"
    lines.append(f"{'total':<40} {total:>8.1f} {'100%' if total > 0 else '-':>6}  {overall}")
    if not_run:
        lines.append(f"not run (an earlier tier failed): {', '.join(not_run)}")
    return "\n".join(lines)


def parse_test_args(args: list[str]) -> tuple[list[str] | None, list[str], bool]:
    """``[--tier A[,B]] [--list] [-- PYTEST ARGS]`` -> (tiers or None for all, extra pytest args, list only)."""
    tiers: list[str] | None = None
    extra: list[str] = []
    list_only = False
    i = 0
    while i < len(args):
        arg = args[i]
        if arg == "--":
            extra = args[i + 1:]
            break
        if arg == "--list":
            list_only = True
        elif arg == "--tier" or arg.startswith("--tier="):
            if arg == "--tier":
                i += 1
                if i == len(args):
                    raise ValueError("--tier needs a tier name")
                value = args[i]
            else:
                value = arg.partition("=")[2]
            tiers = [*(tiers or []), *(t for t in value.split(",") if t)]
        else:
            raise ValueError(f"unknown argument {arg!r}")
        i += 1
    return tiers, extra, list_only


def run_tests(py: Path, env: dict[str, str], tiers: list[str] | None = None, extra: tuple[str, ...] = ()) -> int:
    """Run the tiers in order (all, or the named ones), each timed; stop at the first failing one; print the table."""
    plan = test_tiers(py)
    number = {name: i for i, (name, _, _) in enumerate(plan, 1)}
    count = len(plan)
    if not (ROOT / "solutions").is_dir():
        print("student bundle: running the setup doctor and the bundle's own tests", flush=True)
    known = [name for name, _, _ in plan]
    if tiers is not None:
        unknown = [t for t in tiers if t not in known]
        if unknown:
            print(f"unknown tier {', '.join(unknown)}; the tiers are: {', '.join(known)}", flush=True)
            return 2
        plan = [tier for tier in plan if tier[0] in tiers]
    rows: list[tuple[int, str, str, float, str]] = []
    rc = 0
    for name, title, commands in plan:
        n = number[name]
        print(f"=== tier {n}/{count}: {title} ({name})", flush=True)
        start = time.monotonic()
        for cmd in commands:
            cmd = [*cmd, *extra] if extra and cmd[1:3] == ["-m", "pytest"] else cmd
            rc = run(cmd, env=env)
            if rc != 0:
                print(f"FAILED (exit {rc}): {' '.join(cmd)}", flush=True)
                break
        seconds = time.monotonic() - start
        result = "passed" if rc == 0 else f"failed (exit {rc})"
        rows.append((n, name, title, seconds, result))
        print(f"=== tier {n}/{count}: {title} ({name}) {result} in {seconds:.1f} s", flush=True)
        if rc != 0:
            break
    print("\n" + tier_table(rows, [name for name, _, _ in plan[len(rows):]]), flush=True)
    return rc


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in ("lab", "test", "setup") or (argv[0] != "test" and len(argv) != 1):
        print(__doc__)
        return 2
    tiers: list[str] | None = None
    extra: list[str] = []
    if argv[0] == "test":
        try:
            tiers, extra, list_only = parse_test_args(argv[1:])
        except ValueError as err:
            print(f"bootstrap.py test: {err}\n{__doc__}")
            return 2
        if list_only:
            for name, title, commands in test_tiers(Path("python")):
                print(f"{name:<8} {title}")
                for cmd in commands:
                    print(f"           {' '.join(cmd)}")
            return 0
    py = ensure_env()
    env = course_env()
    if argv[0] == "setup":
        return subprocess.call([str(py), "-m", "rlkit", "doctor"], cwd=ROOT, env=env)
    if argv[0] == "lab":
        try:
            write_lab_overrides()
        except OSError as err:  # a read-only environment: JupyterLab still starts, with its news prompt
            print(f"note: could not write JupyterLab's settings override ({err})", flush=True)
        return subprocess.call(lab_command(py), cwd=ROOT, env=env)
    env.setdefault("MPLBACKEND", "Agg")
    env["RLKIT_BUDGET"] = env.get("RLKIT_BUDGET", "smoke")
    env["RLKIT_STRICT_CHECKS"] = "1"  # a solution notebook whose self-check fails fails the run
    env.setdefault("RLKIT_PROGRESS", "0")
    return run_tests(py, env, tiers, tuple(extra))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
