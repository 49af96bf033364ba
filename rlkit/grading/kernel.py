"""A fresh Jupyter kernel per submission, with limits: per-cell timeout, output cap, memory cap, crash detection.

The grader drives the kernel over jupyter_client and never trusts what it says about scores: it only
reads errors and the plain-data files that probes write (see rlkit.course.harness). With a sandbox
(:mod:`rlkit.grading.sandbox`) the kernel sees only its work folder (``cwd``'s parent), the ``readable``
paths, the Python environment and the system folders.
"""

from __future__ import annotations

import os
import queue
import resource
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from jupyter_client import KernelManager

from rlkit.grading.sandbox import View, python_paths, sandboxed_argv

_ROOT = Path(__file__).resolve().parents[2]
CHECKOUT = _ROOT if (_ROOT / "pyproject.toml").exists() else None  # the repository this rlkit runs from, if any

# a cell's status, from best to worst
CELL_STATUSES = ("ok", "error", "timeout", "huge_output", "memory", "crashed")


@dataclass
class CellResult:
    """How one execution ended; ``error_type``/``error`` carry the exception the code raised."""

    status: str = "ok"
    error_type: str = ""
    error: str = ""
    seconds: float = 0.0
    output_bytes: int = 0
    stdout_tail: str = ""

    @property
    def error_line(self) -> str:
        return f"{self.error_type}: {self.error}" if self.error_type else f"{self.status}: {self.error}"


@dataclass
class KernelLimits:
    """Resource limits of one grading kernel."""

    cell_timeout_s: float = 120.0
    max_output_bytes: int = 1_000_000
    memory_mb: int = 6_000
    env: dict[str, str] = field(default_factory=dict)
    sandbox: str = "none"  # a mechanism of rlkit.grading.sandbox: bubblewrap | unshare | none
    readable: list[Path] = field(default_factory=list)  # shown read-only in the sandbox, besides Python


def _limit_memory(memory_mb: int, sandboxed: bool) -> None:
    # runs in the child before exec: cap its address space so a blow-up fails fast as MemoryError
    # (the limit is inherited by the sandbox's processes, the kernel included)
    if memory_mb:
        limit = memory_mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    if sandboxed:  # jupyter_client interrupts the whole process group: only the kernel must take SIGINT
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # (ipykernel sets its own handler while it runs a cell)


# what a kernel inherits of the grader's environment: what Python, the locale, OpenMP/BLAS and offscreen
# rendering need, nothing else (no tokens, no instructor paths, no RLKIT_* switches of the grader)
INHERITED_VARIABLES = ("PATH", "LANG", "LANGUAGE", "TZ", "TERM", "LD_LIBRARY_PATH", "SYSTEMROOT", "COMSPEC",
                       "WINDIR", "TEMP", "TMP")
INHERITED_PREFIXES = ("LC_", "OMP_", "MKL_", "OPENBLAS_", "__EGL_", "EGL_", "MESA_", "LIBGL_", "PYOPENGL_")


def kernel_environment(extra: dict[str, str], home: Path) -> dict[str, str]:
    """The environment of a grading kernel: an allow-list of the grader's variables, ``HOME`` set to the
    kernel's own folder, then ``extra`` (the grader's settings for the kernel)."""
    env = {k: v for k, v in os.environ.items() if k in INHERITED_VARIABLES or k.startswith(INHERITED_PREFIXES)}
    env["HOME"] = str(home)
    env["MPLCONFIGDIR"] = str(Path(home) / ".matplotlib")
    return {**env, **extra}


def rss_mb(pid: int) -> float:
    """Resident memory of the process tree rooted at ``pid`` (a kernel, or the sandbox holding one), in MB
    (0 when gone)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(stat.parent.name))
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        todo += children.get(p, [])
        try:
            total += int(Path(f"/proc/{p}/statm").read_text().split()[1]) * resource.getpagesize()
        except (OSError, IndexError, ValueError):
            continue
    return total / 2**20


class GradingKernel:
    """One ipykernel process in ``cwd`` with the given limits; ``execute`` runs code and reports how it ended."""

    def __init__(self, cwd: Path, limits: KernelLimits) -> None:
        self.cwd = Path(cwd)
        self.limits = limits
        self.km: KernelManager | None = None
        self.kc = None

    def start(self) -> None:
        """Start the kernel (in the sandbox of ``limits.sandbox``) and wait until it answers."""
        env = kernel_environment(self.limits.env, home=self.cwd)
        km = KernelManager(kernel_name="python3", transport="ipc" if os.name == "posix" else "tcp")
        if os.name == "posix":
            km.connection_file = str(self.cwd.parent / f"kernel-{id(self)}.json")
            km.ip = str(self.cwd.parent / f"ipc-{id(self)}")
        km.kernel_spec.argv[0] = sys.executable  # the grader's interpreter, not whatever is on PATH
        sandboxed = self.limits.sandbox != "none"
        if sandboxed:
            km.kernel_spec.argv = self._sandboxed(km.kernel_spec.argv, env)
        mem = self.limits.memory_mb
        linux = sys.platform.startswith("linux")
        preexec = (lambda: _limit_memory(mem, sandboxed)) if linux and (mem or sandboxed) else None
        kw = {"cwd": str(self.cwd), "env": env}
        if preexec is not None:
            kw["preexec_fn"] = preexec
        km.start_kernel(**kw)
        kc = km.client()
        kc.start_channels()
        kc.wait_for_ready(timeout=60)
        self.km, self.kc = km, kc

    def _sandboxed(self, argv: list[str], env: dict[str, str]) -> list[str]:
        """``argv`` wrapped in the sandbox; ``env`` gets a HOME inside it and a private, writable IPYTHONDIR
        (a copy: IPython ignores a read-only one, and a shared writable one would let a kernel change the
        next one's startup files)."""
        work = self.cwd.parent
        if env.get("IPYTHONDIR"):
            ipython = work / f"ipython-{id(self)}"
            if not ipython.exists():
                shutil.copytree(env["IPYTHONDIR"], ipython, ignore=shutil.ignore_patterns("*.sqlite*"))
            env["IPYTHONDIR"] = str(ipython)
        env["HOME"] = "/tmp"
        shown, hidden = python_paths(CHECKOUT)
        readable = [Path(p) for p in self.limits.readable if Path(p).exists()] + shown
        view = View(cwd=self.cwd, writable=[work], readable=readable, hidden=hidden)
        return sandboxed_argv(argv, view, self.limits.sandbox)

    def alive(self) -> bool:
        return self.km is not None and self.km.is_alive()

    def pid(self) -> int | None:
        try:
            return self.km.provisioner.process.pid  # type: ignore[union-attr]
        except AttributeError:
            return None

    def shutdown(self) -> None:
        if self.kc is not None:
            self.kc.stop_channels()
        if self.km is not None:
            try:
                self.km.shutdown_kernel(now=True)
            except Exception:  # already dead
                pass
        self.km = self.kc = None

    def restart(self) -> None:
        self.shutdown()
        self.start()

    def execute(self, code: str, timeout_s: float | None = None) -> CellResult:
        """Run ``code``; interrupt it past the timeout, stop it past the output cap, notice a dead kernel."""
        assert self.kc is not None and self.km is not None
        timeout = timeout_s or self.limits.cell_timeout_s
        t0 = time.monotonic()
        msg_id = self.kc.execute(code, store_history=False, allow_stdin=False)
        result = CellResult()
        tail: list[str] = []
        deadline = t0 + timeout
        interrupted_at = None
        pid = self.pid()
        mem_limit = self.limits.memory_mb
        next_rss_check = t0
        while True:
            if not self.km.is_alive():
                result.status = "memory" if result.status == "memory" else "crashed"
                result.error = result.error or "the kernel died (os._exit, a segfault, or killed)"
                break
            now = time.monotonic()
            if interrupted_at is None and now > deadline:
                if result.status == "ok":  # not an error already raised (e.g. MemoryError) on a slow machine
                    result.status = "timeout"
                    result.error = f"ran longer than {timeout:.0f} s"
                self.km.interrupt_kernel()
                interrupted_at = now
            if interrupted_at is not None and now - interrupted_at > 10:
                self.km.shutdown_kernel(now=True)  # did not respond to the interrupt
                break
            if pid and mem_limit and now >= next_rss_check:  # the whole process tree: a scan of /proc
                next_rss_check = now + 0.5
                if rss_mb(pid) > mem_limit:
                    result.status, result.error = "memory", f"used more than {mem_limit} MB of memory"
                    self.km.shutdown_kernel(now=True)
                    break
            try:
                msg = self.kc.get_iopub_msg(timeout=0.2)
            except queue.Empty:
                continue
            if msg.get("parent_header", {}).get("msg_id") != msg_id:
                continue
            kind, content = msg["msg_type"], msg["content"]
            if kind == "stream" or kind in ("display_data", "execute_result"):
                text = content.get("text", "") if kind == "stream" else str(content.get("data", {}).get(
                    "text/plain", ""))
                result.output_bytes += len(text)
                tail.append(text[-500:])
                tail = tail[-5:]
                if result.output_bytes > self.limits.max_output_bytes and result.status == "ok":
                    result.status = "huge_output"
                    result.error = f"printed more than {self.limits.max_output_bytes // 1000} kB"
                    self.km.interrupt_kernel()
                    interrupted_at = time.monotonic()
            elif kind == "error" and result.status == "ok":  # after a timeout the error is our interrupt
                result.status = "memory" if content.get("ename") == "MemoryError" else "error"
                result.error_type = content.get("ename", "")
                result.error = (content.get("evalue", "") or "")[:2000]
            elif kind == "status" and content.get("execution_state") == "idle":
                break
        result.seconds = time.monotonic() - t0
        result.stdout_tail = "".join(tail)[-1000:]
        return result

