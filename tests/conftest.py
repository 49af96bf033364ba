"""Shared test setup: headless plotting and offscreen MuJoCo before anything imports them."""

import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parents[1]

# the bad-submission corpus is graded by test_grader.py, never executed by nbval
collect_ignore_glob = ["corpus/*"]
