"""`rlkit course release OUT/`: the student bundle, which installs and runs on its own.

It holds the student notebooks, rlkit without the instructor-only parts (hidden checks, reference
solutions), data/, the public checks (inside rlkit), a student README, and the install files. No solution
block and no hidden check reaches it; tests/test_release.py searches the bundle to prove that.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from rlkit.course.build import student_notebook
from rlkit.course.notebook import REPO_ROOT, SOLUTIONS_DIR, dumps_notebook, iter_course_notebooks, read_notebook

# Paths under rlkit/ that students never get: the hidden checks, and answer_key/, the reference versions of
# what students write in the notebooks (reward-to-go, GAE, policy-gradient and PPO losses, the hammer's and
# the Go2's reward terms, the Go2's observation, ...).
INSTRUCTOR_ONLY: tuple[str, ...] = ("grading/hidden", "answer_key")
INSTALL_FILES = ("pyproject.toml", "requirements.lock", "environment.yml", "bootstrap.py")

STUDENT_README = """# rlkit: a deep-RL course, student edition

Open the course (first use sets everything up in `.venv/`, then JupyterLab opens at `notebooks/`):

    python3 bootstrap.py lab

Check your setup (versions, MuJoCo physics, offscreen rendering, torch threads):

    python3 bootstrap.py test

On Windows use `py bootstrap.py lab`. With conda: `conda env create -f environment.yml`, then
`conda activate rlkit` and `jupyter lab notebooks/`.

Work through the notebooks in order. Each exercise has a one-line `check("...")` cell: it prints PASS or
FAIL with a hint. Your instructor grades the notebook with hidden checks on new inputs, and for training
exercises trains your code on several seeds and evaluates the resulting policy.

Budgets: every notebook runs under one of three compute budgets, chosen by the environment variable
`RLKIT_BUDGET` and read in the cell tagged `parameters` at the top of the notebook (all three are defined in
`rlkit/budget.py`):

| budget | who uses it | what it promises |
|---|---|---|
| `full` (the default) | you | reaches the results the notebook states, in the wall time stated at its top |
| `grade` | the autograder | each training check in a few minutes, over several seeds (your grade uses it) |
| `smoke` | quick tries (and CI) | the whole notebook in about a minute: proves the code runs, not that it learns |

To change it for one notebook, edit `BUDGET = ...` in its parameters cell; for every notebook, start
JupyterLab with the variable set: `RLKIT_BUDGET=smoke python3 bootstrap.py lab` (PowerShell:
`$env:RLKIT_BUDGET = "smoke"; py bootstrap.py lab`).
"""

BUNDLE_TEST = '''"""Checks that this student bundle is complete: rlkit imports, every public check loads."""

from pathlib import Path

from rlkit.course.suites import public_suite
from rlkit.doctor import doctor_report

ROOT = Path(__file__).resolve().parents[1]


def test_public_checks_load():
    names = sorted(p.stem for p in (ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
    assert names, "no notebooks in the bundle"
    for name in names:
        try:
            suite = public_suite(name)
        except KeyError:
            continue  # a notebook without exercises
        assert suite.checks


def test_physics_works():
    checks = {c.name: c for c in doctor_report()}
    assert checks["mujoco physics"].ok, checks["mujoco physics"].detail
'''


def _ignore(root: Path):
    skip = {(root / p).resolve() for p in INSTRUCTOR_ONLY}

    def ignore(directory: str, names: list[str]) -> list[str]:
        d = Path(directory).resolve()
        out = [n for n in names if n in ("__pycache__", ".ipynb_checkpoints") or n.endswith(".pyc")]
        out += [n for n in names if (d / n).resolve() in skip or (d / n).with_suffix("").resolve() in skip]
        return out

    return ignore


def copy_student_rlkit(dest: Path) -> Path:
    """Copy rlkit/ to ``dest`` without the instructor-only modules."""
    src = REPO_ROOT / "rlkit"
    if dest.exists():
        shutil.rmtree(dest)
    shutil.copytree(src, dest, ignore=_ignore(src))
    return dest


def release(out: Path, solutions_dir: Path = SOLUTIONS_DIR) -> list[Path]:
    """Write the student bundle into ``out`` (must be empty or absent); returns the files written."""
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out} is not empty; choose a new folder or delete it first.")
    (out / "notebooks").mkdir(parents=True, exist_ok=True)
    for path in iter_course_notebooks(solutions_dir):
        text = dumps_notebook(student_notebook(read_notebook(path), path.stem))
        (out / "notebooks" / path.name).write_text(text, encoding="utf-8")
    copy_student_rlkit(out / "rlkit")
    if (REPO_ROOT / "data").exists():
        shutil.copytree(REPO_ROOT / "data", out / "data", ignore=shutil.ignore_patterns("__pycache__"))
    for name in INSTALL_FILES:
        shutil.copy2(REPO_ROOT / name, out / name)
    (out / "README.md").write_text(STUDENT_README, encoding="utf-8")
    (out / "tests").mkdir(exist_ok=True)
    (out / "tests" / "test_bundle.py").write_text(BUNDLE_TEST, encoding="utf-8")
    return sorted(p for p in out.rglob("*") if p.is_file())
