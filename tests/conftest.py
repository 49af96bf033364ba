"""Shared test setup: headless plotting and offscreen MuJoCo before anything imports them."""

import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parents[1]

# the bad-submission corpus is graded by test_grader.py, never executed by nbval
collect_ignore_glob = ["corpus/*"]


@pytest.fixture(autouse=True)
def _reference_answers_off(monkeypatch):
    """Every test starts with the switch RLKIT_REFERENCE_ANSWERS off, whatever the shell says (rlkit.resolve)."""
    monkeypatch.delenv("RLKIT_REFERENCE_ANSWERS", raising=False)


@pytest.fixture
def reference_answers(monkeypatch):
    """The switch on: what a test trains or evaluates without a function takes the answer key's (as the
    instructor-side commands do); worker processes inherit it."""
    monkeypatch.setenv("RLKIT_REFERENCE_ANSWERS", "1")


@pytest.fixture
def selfcheck_env(monkeypatch):
    """A student's kernel, not the grader's or CI's: self-checks run (no autograde mode), report instead of
    raising (no strict mode), in the smoke budget."""
    for var in ("NBGRADER_EXECUTION", "RLKIT_STRICT_CHECKS"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("RLKIT_BUDGET", "smoke")
