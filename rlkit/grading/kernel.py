"""A fresh Jupyter kernel per submission, with limits: per-cell timeout, output cap, memory cap, crash detection.

The grader drives the kernel over jupyter_client and never trusts what it says about scores: it only
reads errors and the plain-data files that probes write (see rlkit.course.harness).
"""

from __future__ import annotations

import os
import queue
import resource
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from jupyter_client import KernelManager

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


def _limit_memory(memory_mb: int) -> None:
    # runs in the child before exec: cap its address space so a blow-up fails fast as MemoryError
    limit = memory_mb * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def rss_mb(pid: int) -> float:
    """Resident memory of a process tree root, in MB (0 when gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return 0.0
    return 0.0


class GradingKernel:
    """One ipykernel process in ``cwd`` with the given limits; ``execute`` runs code and reports how it ended."""

    def __init__(self, cwd: Path, limits: KernelLimits) -> None:
        self.cwd = Path(cwd)
        self.limits = limits
        self.km: KernelManager | None = None
        self.kc = None

    def start(self) -> None:
        env = {**os.environ, **self.limits.env}
        km = KernelManager(kernel_name="python3", transport="ipc" if os.name == "posix" else "tcp")
        if os.name == "posix":
            km.connection_file = str(self.cwd.parent / f"kernel-{id(self)}.json")
            km.ip = str(self.cwd.parent / f"ipc-{id(self)}")
        km.kernel_spec.argv[0] = sys.executable  # the grader's interpreter, not whatever is on PATH
        mem = self.limits.memory_mb
        preexec = (lambda: _limit_memory(mem)) if sys.platform.startswith("linux") and mem else None
        kw = {"cwd": str(self.cwd), "env": env}
        if preexec is not None:
            kw["preexec_fn"] = preexec
        km.start_kernel(**kw)
        kc = km.client()
        kc.start_channels()
        kc.wait_for_ready(timeout=60)
        self.km, self.kc = km, kc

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
        while True:
            if not self.km.is_alive():
                result.status = "memory" if result.status == "memory" else "crashed"
                result.error = result.error or "the kernel died (os._exit, a segfault, or killed)"
                break
            now = time.monotonic()
            if interrupted_at is None and now > deadline:
                result.status = "timeout"
                result.error = f"ran longer than {timeout:.0f} s"
                self.km.interrupt_kernel()
                interrupted_at = now
            if interrupted_at is not None and now - interrupted_at > 10:
                self.km.shutdown_kernel(now=True)  # did not respond to the interrupt
                break
            if pid and mem_limit and rss_mb(pid) > mem_limit:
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

