"""Run a grading kernel in a sandbox that shows it only what grading needs.

A kernel started by the grader could otherwise read any file the instructor can: the checkout's reference
solutions and hidden checks, found from ``sys.executable``, ``rlkit.__file__`` or ``os.environ``. In the
sandbox (:func:`sandboxed_argv`) the kernel sees its own work folder (read-write), the paths the grader
names read-only (the student edition of rlkit, ``data/``), the Python interpreter and its site-packages
(read-only, with any installed ``rlkit`` package emptied), the system folders (``/usr``, ``/lib*``, ``/etc``,
``/sys``), a private ``/tmp``, its own ``/proc`` and a minimal ``/dev`` (plus GPU devices); no network (a
fresh network namespace), no other processes (a fresh PID namespace, so it dies as a whole).

Mechanisms, best first (:func:`sandbox_available` says which one works here, and why the others do not):
``bubblewrap`` (``bwrap``, Debian package ``bubblewrap``), ``unshare`` (util-linux, as root: a mount, PID and
network namespace with a new root built from bind mounts, capabilities dropped), and ``none``.
"""

from __future__ import annotations

import functools
import glob
import os
import shlex
import shutil
import site
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["SandboxStatus", "View", "python_paths", "sandbox_available", "sandboxed_argv", "why_not"]

SYSTEM_PATHS = ("/usr", "/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32", "/etc", "/sys")
GPU_DEVICES = ("/dev/dri", "/dev/nvidia*")


@dataclass(frozen=True)
class SandboxStatus:
    """Which mechanism sandboxes the kernels here; ``reason`` says why the better ones do not work."""

    mechanism: str  # "bubblewrap" | "unshare" | "none"
    reason: str = ""

    def describe(self) -> str:
        """``bubblewrap``, or e.g. ``none (bwrap not found ...)``: what results.json records."""
        return self.mechanism if not self.reason else f"{self.mechanism} ({self.reason})"


@dataclass
class View:
    """What a sandboxed kernel sees besides the system folders: ``cwd`` is where it starts."""

    cwd: Path
    writable: list[Path] = field(default_factory=list)
    readable: list[Path] = field(default_factory=list)
    hidden: list[Path] = field(default_factory=list)  # shown as empty folders (inside a readable one)


def python_paths(checkout: Path | None = None) -> tuple[list[Path], list[Path]]:
    """The folders this interpreter needs (prefixes, site-packages) and the installed ``rlkit`` packages in
    them to hide. A folder that holds ``checkout`` (e.g. a Python whose prefix is the repository) is refused."""
    cands = {sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix,
             str(Path(os.path.realpath(sys.executable)).parent.parent), *site.getsitepackages()}
    if site.ENABLE_USER_SITE and os.path.isdir(site.getusersitepackages()):
        cands.add(site.getusersitepackages())
    readable, hidden = [], []
    root = Path(checkout).resolve() if checkout else None
    for c in sorted(cands):
        p = Path(c).resolve()
        if not p.is_dir() or p == Path("/"):
            continue
        if root is not None and (p == root or p in root.parents):
            raise RuntimeError(f"the Python environment {p} contains the checkout {root}: the sandbox cannot show "
                               "the interpreter without the reference solutions. Use a virtualenv (e.g. .venv) "
                               "or another Python to run the grader.")
        readable.append(p)
        if (p / "rlkit").is_dir():  # a non-editable instructor install: the full rlkit, answers included
            hidden.append(p / "rlkit")
    return readable, hidden


def _bwrap_argv(argv: Sequence[str], view: View) -> list[str]:
    args = ["bwrap", "--unshare-all", "--die-with-parent", "--cap-drop", "ALL", "--setenv", "JPY_PARENT_PID", "1",
            "--proc", "/proc", "--dev", "/dev", "--tmpfs", "/dev/shm"]
    # JPY_PARENT_PID=1: the kernel's parent is the sandbox's init, and ipykernel must not watch for a new one.
    # No --new-session: the kernel must stay in jupyter_client's process group to get its SIGINT.
    for pattern in GPU_DEVICES:
        for dev in sorted(glob.glob(pattern)):
            args += ["--dev-bind-try", dev, dev]
    for p in SYSTEM_PATHS:
        if os.path.islink(p):
            args += ["--symlink", os.readlink(p), p]
        elif os.path.isdir(p):
            args += ["--ro-bind", p, p]
    args += ["--tmpfs", "/tmp"]
    mounts = [("--ro-bind", p) for p in view.readable] + [("--bind", p) for p in view.writable]
    for flag, p in sorted(mounts, key=lambda m: len(Path(m[1]).parts)):  # parents before children
        args += [flag, str(p), str(p)]
    for p in view.hidden:
        args += ["--tmpfs", str(p)]
    return [*args, "--chdir", str(view.cwd), *argv]


_UNSHARE_SCRIPT = r"""
set -e
new=/tmp/rlkit-sandbox-root  # one empty folder: each kernel mounts its own root on it, in its own namespace
mkdir -p "$new"
mount --make-rprivate /
mount -t tmpfs -o mode=755 sandbox "$new"
# the PID namespace's own /proc, and a minimal /dev
mkdir -p "$new/proc" "$new/dev" "$new/tmp"
mount -t proc proc "$new/proc"
mount -t tmpfs -o mode=1777 tmp "$new/tmp"
mount -t tmpfs -o mode=755 dev "$new/dev"
for d in null zero full random urandom tty; do touch "$new/dev/$d"; mount --bind "/dev/$d" "$new/dev/$d"; done
mkdir -p "$new/dev/shm" && mount -t tmpfs -o mode=1777 shm "$new/dev/shm"
ln -s /proc/self/fd "$new/dev/fd"
for spec in "$@"; do
  case "$spec" in --) shift; break;; esac
  kind=${spec%%:*}; path=${spec#*:}; shift
  case "$kind" in
    link) mkdir -p "$new$(dirname "$path")"; ln -s "$(readlink "$path")" "$new$path";;
    hide) mount -t tmpfs -o mode=755,ro hidden "$new$path";;
    *) if [ -d "$path" ]; then mkdir -p "$new$path"; else mkdir -p "$new$(dirname "$path")"; touch "$new$path"; fi
       mount --rbind "$path" "$new$path"
       if [ "$kind" = ro ]; then mount -o remount,bind,ro "$new$path"; fi;;
  esac
done
# into the new root, without any capability (so it cannot mount, chroot back out or make device nodes)
sbin="$PATH:/usr/sbin:/sbin"
exec "$(PATH=$sbin command -v chroot)" "$new" "$(PATH=$sbin command -v setpriv)" \
  --bounding-set=-all --inh-caps=-all --no-new-privs sh -c 'cd "$0" && exec env JPY_PARENT_PID=1 "$@"' "$CWD" "$@"
"""


def _unshare_argv(argv: Sequence[str], view: View) -> list[str]:
    specs = []
    for pattern in GPU_DEVICES:
        specs += [f"rw:{d}" for d in sorted(glob.glob(pattern))]
    for p in SYSTEM_PATHS:
        if os.path.islink(p):
            specs.append(f"link:{p}")
        elif os.path.isdir(p):
            specs.append(f"ro:{p}")
    mounts = [f"ro:{p}" for p in view.readable] + [f"rw:{p}" for p in view.writable]
    specs += sorted(mounts, key=lambda m: len(Path(m.split(":", 1)[1]).parts)) + [f"hide:{p}" for p in view.hidden]
    return ["unshare", "--mount", "--net", "--pid", "--ipc", "--uts", "--fork", "--kill-child",
            "env", f"CWD={view.cwd}", "sh", "-c", _UNSHARE_SCRIPT, "rlkit-sandbox", *specs, "--", *argv]


def sandboxed_argv(argv: Sequence[str], view: View, mechanism: str) -> list[str]:
    """``argv`` (a kernel command) wrapped to run in a sandbox that shows only ``view`` and the system
    folders, with ``mechanism`` from :func:`sandbox_available`; ``none`` returns ``argv`` unchanged."""
    if mechanism == "bubblewrap":
        return _bwrap_argv(argv, view)
    if mechanism == "unshare":
        return _unshare_argv(argv, view)
    if mechanism == "none":
        return list(argv)
    raise ValueError(f"unknown sandbox mechanism {mechanism!r}: use bubblewrap, unshare or none.")


def why_not(mechanism: str) -> str:
    """'' when ``mechanism`` (bubblewrap or unshare) runs a sandboxed command here, else why it does not."""
    exe = {"bubblewrap": "bwrap", "unshare": "unshare"}[mechanism]
    if not sys.platform.startswith("linux"):
        return f"{exe} needs Linux namespaces; this is {sys.platform}"
    if shutil.which(exe) is None:
        fix = "apt-get install bubblewrap" if exe == "bwrap" else "apt-get install util-linux"
        return f"{exe} not found ({fix})"
    if mechanism == "unshare" and os.geteuid() != 0:
        return "unshare needs root to build the sandbox's mounts"
    with tempfile.TemporaryDirectory(prefix="rlkit-sandbox-check-") as tmp:
        secret = Path(tmp) / "hidden" / "secret"
        secret.parent.mkdir()
        secret.write_text("x")
        shown = Path(tmp) / "shown"
        shown.mkdir()
        probe = f"test ! -e {shlex.quote(str(secret))} && test -d {shlex.quote(str(shown))}"
        argv = sandboxed_argv(["/bin/sh", "-c", probe], View(cwd=shown, readable=[shown]), mechanism)
        try:
            run = subprocess.run(argv, capture_output=True, text=True, timeout=30, stdin=subprocess.DEVNULL)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return f"{exe} failed to start: {exc}"
    if run.returncode != 0:
        err = (run.stderr.strip().splitlines() or [f"exit status {run.returncode}"])[-1]
        return f"{exe} does not work here: {err}"
    return ""


def sandbox_available() -> SandboxStatus:
    """The best mechanism that works on this machine (tried once per process), with why the better ones
    did not; ``RLKIT_SANDBOX`` (bubblewrap, unshare or none) picks one instead."""
    wanted = os.environ.get("RLKIT_SANDBOX", "").strip()
    if wanted == "none":
        return SandboxStatus("none", "RLKIT_SANDBOX=none")
    if wanted and wanted not in ("bubblewrap", "unshare"):
        raise ValueError(f"RLKIT_SANDBOX={wanted!r}: use bubblewrap, unshare or none (or leave it unset).")
    return _best((wanted,) if wanted else ("bubblewrap", "unshare"))


@functools.cache
def _best(mechanisms: tuple[str, ...]) -> SandboxStatus:
    reasons = []
    for mechanism in mechanisms:
        why = why_not(mechanism)
        if not why:
            return SandboxStatus(mechanism, "; ".join(reasons))
        reasons.append(why)
    return SandboxStatus("none", "; ".join(reasons) + ": the kernels can read every file the grader can")
