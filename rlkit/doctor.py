"""``rlkit doctor``: check that this machine can run the course, and say how to fix what is missing.

Checks Python, the pinned packages (against ``requirements.lock`` when the repo has one), MuJoCo physics,
offscreen rendering (each GL backend probed in a subprocess, since a process can pick its backend only
once), torch threads and the CPU count. ``doctor_report()`` returns the checks for a notebook table;
``run_doctor()`` prints them and returns the CLI's exit code.
"""

from __future__ import annotations

import html
import importlib
import os
import re
import subprocess
import sys
import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

SUPPORTED_PYTHON = ((3, 11), (3, 13))  # as bootstrap.py; minari 0.5.4 needs 3.11
PACKAGES = ("torch", "numpy", "gymnasium", "mujoco", "dm_control", "matplotlib", "jupyterlab")
LOCK_FILE = Path(__file__).resolve().parents[1] / "requirements.lock"
CHECK_NAMES = ("python", *PACKAGES, "mujoco physics", "offscreen rendering", "torch threads", "cpu count")
RENDER_TIMEOUT_S = 90.0

_RENDER_PROBE = textwrap.dedent(
    """
    import mujoco
    xml = '''<mujoco><worldbody><light pos="0 0 3" dir="0 0 -1"/>
      <geom type="plane" size="2 2 0.1" rgba="0.2 0.5 0.2 1"/>
      <body pos="0 0 0.3"><geom type="sphere" size="0.2" rgba="0.9 0.1 0.1 1"/></body>
      </worldbody></mujoco>'''
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, height=48, width=64) as renderer:
        renderer.update_scene(data)
        frame = renderer.render()
    print(f"frame {frame.shape} std={frame.std():.1f} max={frame.max()}")
    raise SystemExit(0 if frame.std() > 1.0 else 3)
    """
)


@dataclass
class Check:
    """One doctor check: did it pass, what was found, and how to fix it (``required=False`` only warns)."""

    name: str
    ok: bool
    detail: str
    fix: str = ""
    required: bool = True

    @property
    def status(self) -> str:
        """``OK``, ``WARN`` (a failed optional check) or ``FAIL``."""
        return "OK" if self.ok else ("FAIL" if self.required else "WARN")


def _normalize(name: str) -> str:
    """PEP 503 name normalization (``dm_control`` == ``dm-control``, ``ImageIO`` == ``imageio``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def read_lock(path: Path = LOCK_FILE) -> dict[str, str]:
    """``{normalized name: version}`` from a pip ``name==version`` lock file ({} when it does not exist)."""
    if not path.is_file():
        return {}
    pins = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].split(";", 1)[0].strip()
        if "==" in line:
            name, version = line.split("==", 1)
            pins[_normalize(name.split("[", 1)[0].strip())] = version.strip().split()[0]
    return pins


def check_python() -> Check:
    """Python within the supported range."""
    (lo_major, lo_minor), (hi_major, hi_minor) = SUPPORTED_PYTHON
    here = sys.version_info[:2]
    ok = (lo_major, lo_minor) <= here <= (hi_major, hi_minor)
    fix = (f"install Python {lo_major}.{lo_minor}-{hi_major}.{hi_minor} (3.11 recommended: python.org, "
           "pyenv, or `conda create -n rlkit python=3.11`) and rerun `python3 bootstrap.py setup` with it")
    return Check("python", ok, f"{sys.version.split()[0]} ({sys.executable})", "" if ok else fix)


def check_package(name: str, pins: dict[str, str]) -> Check:
    """Installed and importable; a version other than the lock's pin is a warning, not a failure."""
    install = f"{sys.executable} -m pip install -r {LOCK_FILE}" if pins else "python3 bootstrap.py setup"
    try:
        version = metadata.version(name)
    except metadata.PackageNotFoundError:
        return Check(name, False, "not installed", f"run `{install}`")
    try:
        importlib.import_module(name)
    except Exception as exc:  # a broken install fails in many ways (ImportError, OSError for a missing .so)
        return Check(name, False, f"{version} installed but `import {name}` fails: {exc}",
                     f"reinstall it: `{sys.executable} -m pip install --force-reinstall {name}=={version}`")
    pinned = pins.get(_normalize(name))
    if pinned is None:
        return Check(name, True, f"{version}" + ("" if pins else " (no requirements.lock found to compare)"))
    if version.split("+", 1)[0] != pinned.split("+", 1)[0]:
        return Check(name, False, f"{version} installed, requirements.lock pins {pinned}",
                     f"results may differ from the course's; `{install}` installs the pinned set",
                     required=False)
    return Check(name, True, f"{version} (matches requirements.lock)")


def check_physics() -> Check:
    """MuJoCo compiles a tiny model and a free ball falls ``g t^2 / 2`` under gravity."""
    try:
        import mujoco

        xml = """<mujoco><option timestep="0.002" gravity="0 0 -9.81"/><worldbody>
          <body pos="0 0 2"><freejoint/><geom type="sphere" size="0.05" mass="1"/></body>
          </worldbody></mujoco>"""
        model = mujoco.MjModel.from_xml_string(xml)
        data = mujoco.MjData(model)
        z0 = float(data.qpos[2])
        for _ in range(250):
            mujoco.mj_step(model, data)
        drop, expected = z0 - float(data.qpos[2]), 0.5 * 9.81 * data.time**2
    except Exception as exc:
        return Check("mujoco physics", False, f"simulation failed: {exc}",
                     f"reinstall MuJoCo: `{sys.executable} -m pip install --force-reinstall mujoco`")
    ok = abs(drop - expected) < 0.05 * expected
    detail = f"ball fell {drop:.3f} m in {data.time:.2f} s (free fall: {expected:.3f} m)"
    fix = "MuJoCo gives wrong physics: reinstall it (`pip install --force-reinstall mujoco`)"
    return Check("mujoco physics", ok, detail, "" if ok else fix)


def render_backends() -> list[str]:
    """GL backends to try, in order: $MUJOCO_GL first if set, then the platform's offscreen options."""
    if sys.platform.startswith("linux"):
        options = ["egl", "osmesa"]
    elif sys.platform == "darwin":
        options = ["cgl", "glfw"]
    else:
        options = ["glfw"]
    current = os.environ.get("MUJOCO_GL", "").strip().lower()
    return [current, *[o for o in options if o != current]] if current else options


def probe_render(backend: str, timeout: float = RENDER_TIMEOUT_S) -> tuple[bool, str]:
    """Render a small non-blank frame with ``MUJOCO_GL=backend`` in a fresh Python; ``(ok, message)``."""
    env = dict(os.environ, MUJOCO_GL=backend)
    env.pop("PYOPENGL_PLATFORM", None)  # mujoco sets it to match the backend
    try:
        proc = subprocess.run([sys.executable, "-c", _RENDER_PROBE], env=env, capture_output=True, text=True,
                              timeout=timeout)
    except subprocess.TimeoutExpired:
        return False, f"timed out after {timeout:.0f} s"
    if proc.returncode == 0:
        return True, proc.stdout.strip()
    if proc.returncode == 3:
        return False, f"rendered a blank frame ({proc.stdout.strip()})"
    lines = [ln for ln in (proc.stderr or proc.stdout).strip().splitlines() if ln.strip()]
    return False, lines[-1][:200] if lines else f"exit code {proc.returncode}"


def _render_fix() -> str:
    """What to install for offscreen rendering on this platform."""
    if sys.platform == "darwin":
        return ("macOS renders through CGL/GLFW natively: unset MUJOCO_GL (or `export MUJOCO_GL=glfw`) and "
                "`pip install --force-reinstall mujoco glfw`")
    if sys.platform.startswith("linux"):
        fix = ("install an offscreen OpenGL: on Debian/Ubuntu `sudo apt-get install libegl1 libegl-mesa0` "
               "(EGL, then `export MUJOCO_GL=egl`) or `sudo apt-get install libosmesa6` (OSMesa, slower, "
               "then `export MUJOCO_GL=osmesa`); with conda: `conda install -c conda-forge libegl mesalib`")
        if os.environ.get("PYOPENGL_PLATFORM"):
            fix += f"; also unset PYOPENGL_PLATFORM (now {os.environ['PYOPENGL_PLATFORM']!r})"
        return fix
    return "update the graphics driver and `pip install --force-reinstall mujoco glfw`"


def check_rendering(probe: Callable[[str], tuple[bool, str]] | None = None) -> Check:
    """Offscreen rendering works with some backend, and with $MUJOCO_GL when that is set."""
    probe = probe or probe_render
    tried = []
    current = os.environ.get("MUJOCO_GL", "").strip().lower()
    for backend in render_backends():
        ok, message = probe(backend)
        tried.append(f"{backend}: {message}")
        if ok:
            if current and backend != current:
                return Check("offscreen rendering", False,
                             f"MUJOCO_GL={current} fails ({tried[0]}), MUJOCO_GL={backend} works",
                             f"`export MUJOCO_GL={backend}` (or unset MUJOCO_GL before starting Python)")
            note = ""
            if not current and sys.platform.startswith("linux"):
                note = f"; MUJOCO_GL is unset here: export MUJOCO_GL={backend} where bootstrap.py doesn't"
            return Check("offscreen rendering", True, f"MUJOCO_GL={backend} renders ({message}){note}")
    return Check("offscreen rendering", False, "no GL backend could render: " + "; ".join(tried),
                 _render_fix())


def check_torch_threads() -> Check:
    """Reports torch's intra-op threads; small RL networks are often faster with one."""
    try:
        import torch

        threads = torch.get_num_threads()
    except Exception as exc:
        return Check("torch threads", False, f"torch failed: {exc}", "see the torch check above")
    omp = os.environ.get("OMP_NUM_THREADS", "unset")
    detail = f"{threads} (OMP_NUM_THREADS={omp})"
    if threads > 1:
        detail += ("; for small MLPs `torch.set_num_threads(1)` (or OMP_NUM_THREADS=1) is often faster, "
                   "and leaves cores for vectorized envs")
    return Check("torch threads", True, detail)


def check_cpus() -> Check:
    """CPU cores this process may use (vectorized envs and parallel seeds scale with them)."""
    total = os.cpu_count() or 1
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else total
    detail = f"{usable} usable" + (f" of {total}" if usable != total else "")
    if usable < 2:
        detail += "; training cells will be slow (smoke budgets still run)"
    return Check("cpu count", True, detail)


def doctor_report() -> list[Check]:
    """Run every check (a few seconds: imports torch, renders in a subprocess) and return them in order."""
    pins = read_lock()
    checks = [check_python(), *[check_package(name, pins) for name in PACKAGES]]
    checks += [check_physics(), check_rendering(), check_torch_threads(), check_cpus()]
    return checks


def format_report(checks: list[Check]) -> str:
    """A plain-text table of the checks followed by the fix for each one that did not pass."""
    width = max(len(c.name) for c in checks)
    lines = [f"{c.status:<5} {c.name:<{width}}  {c.detail}" for c in checks]
    problems = [c for c in checks if not c.ok]
    if problems:
        lines += ["", "How to fix:"]
        lines += [f"  {c.name} ({c.status}): {c.fix or 'see the detail above'}" for c in problems]
    failed = [c for c in problems if c.required]
    lines += ["", f"{len(failed)} required check(s) failed." if failed else "All required checks passed."]
    return "\n".join(lines)


def report_html(checks: list[Check]) -> str:
    """The checks as an HTML table, for ``IPython.display.HTML(report_html(doctor_report()))``."""
    colors = {"OK": "#1a7f37", "WARN": "#9a6700", "FAIL": "#cf222e"}
    rows = "".join(
        f"<tr><td style='color:{colors[c.status]};font-weight:bold'>{c.status}</td>"
        f"<td>{html.escape(c.name)}</td><td>{html.escape(c.detail)}</td><td>{html.escape(c.fix)}</td></tr>"
        for c in checks
    )
    return f"<table><tr><th>status</th><th>check</th><th>found</th><th>fix</th></tr>{rows}</table>"


def run_doctor(verbose: bool = True) -> int:
    """Run the checks, print the table if ``verbose``; return 0 when every required check passed, else 1."""
    checks = doctor_report()
    if verbose:
        print(format_report(checks), flush=True)
    return 0 if all(c.ok or not c.required for c in checks) else 1


if __name__ == "__main__":
    sys.exit(run_doctor())
