#!/usr/bin/env python3
"""Set up rlkit on first use, then open the course or run the test suite.

    python3 bootstrap.py lab     # JupyterLab at notebooks/
    python3 bootstrap.py test    # ruff, `rlkit course build --check`, the test suite, every notebook (nbval)

Standard library only, so it runs before anything is installed. It creates `.venv/` next to this file,
installs the pinned set in `requirements.lock` plus rlkit itself (editable), and reinstalls only when the
lock or pyproject.toml changed. Works the same on Linux, macOS and Windows (`py bootstrap.py lab`).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
STAMP = VENV / ".rlkit-installed"
SUPPORTED = ((3, 10), (3, 13))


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


def test_commands(py: Path) -> list[list[str]]:
    """Everything CI checks, in order; each must exit 0."""
    if not (ROOT / "solutions").is_dir():  # the student bundle: setup checks only
        return [[str(py), "-m", "rlkit", "doctor"], [str(py), "-m", "pytest", "tests", "-p", "no:cacheprovider"]]
    return [
        [str(py), "-m", "ruff", "check", "."],
        [str(py), "-m", "rlkit", "course", "build", "--check"],
        [str(py), "-m", "pytest", "tests", "solutions", "--nbval-lax", "--nbval-cell-timeout=600", "-p",
         "no:cacheprovider"],
    ]


def main(argv: list[str]) -> int:
    if len(argv) != 1 or argv[0] not in ("lab", "test", "setup"):
        print(__doc__)
        return 2
    py = ensure_env()
    env = course_env()
    if argv[0] == "setup":
        return subprocess.call([str(py), "-m", "rlkit", "doctor"], cwd=ROOT, env=env)
    if argv[0] == "lab":
        return subprocess.call(lab_command(py), cwd=ROOT, env=env)
    env.setdefault("MPLBACKEND", "Agg")
    env["RLKIT_BUDGET"] = env.get("RLKIT_BUDGET", "smoke")
    env["RLKIT_STRICT_CHECKS"] = "1"  # a solution notebook whose self-check fails fails the run
    env.setdefault("RLKIT_PROGRESS", "0")
    for cmd in test_commands(py):
        rc = run(cmd, env=env)
        if rc != 0:
            print(f"FAILED (exit {rc}): {' '.join(cmd)}", flush=True)
            return rc
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
