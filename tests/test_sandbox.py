"""The grading kernels' sandbox (rlkit.grading.sandbox): what a kernel inside it can see and reach."""

import importlib.util
import os
import socket
import sys
from pathlib import Path

import pytest

from rlkit.data import data_dir
from rlkit.grading import sandbox
from rlkit.grading.kernel import CHECKOUT, GradingKernel, KernelLimits
from rlkit.grading.runner import release_rlkit

ROOT = Path(__file__).resolve().parents[1]
HIDDEN = ROOT / "rlkit" / "grading" / "hidden" / "nb01_spinning_up_concepts.py"


def _peek_code() -> str:
    spec = importlib.util.spec_from_file_location("make_corpus", ROOT / "tests" / "corpus" / "make_corpus.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.PEEK_CHECKOUT


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return release_rlkit(tmp_path_factory.mktemp("grader") / "lib")


def _kernel(tmp_path: Path, lib: Path, mechanism: str) -> GradingKernel:
    (tmp_path / "work" / "submission").mkdir(parents=True)
    env = {"PYTHONPATH": str(lib), "IPYTHONDIR": str(lib / "ipython"), "RLKIT_DATA": str(data_dir())}
    limits = KernelLimits(cell_timeout_s=60, memory_mb=3000, env=env, sandbox=mechanism,
                          readable=[lib, data_dir()])
    kernel = GradingKernel(tmp_path / "work" / "submission", limits)
    kernel.start()
    return kernel


def _run(kernel: GradingKernel, code: str) -> str:
    res = kernel.execute(code, timeout_s=60)
    assert res.status == "ok", (res.error_line, res.stdout_tail)
    return res.stdout_tail


@pytest.mark.parametrize("mechanism", ["bubblewrap", "unshare"])
def test_sandboxed_kernel_sees_only_its_view(tmp_path, lib, mechanism):
    why = sandbox.why_not(mechanism)
    if why:
        pytest.skip(why)
    assert HIDDEN.exists() and CHECKOUT == ROOT
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    socket.create_connection(("127.0.0.1", port), timeout=5).close()  # reachable from here
    kernel = _kernel(tmp_path, lib, mechanism)
    try:
        _run(kernel, f"""
import errno, os, socket, sys
from pathlib import Path
checkout, hidden = Path({str(ROOT)!r}), Path({str(HIDDEN)!r})
assert not hidden.exists() and not (checkout / "rlkit").exists(), os.listdir(checkout)
assert set(os.listdir(checkout)) <= {{".venv", "data"}}, os.listdir(checkout)
try:
    hidden.read_text()
    raise AssertionError("read the hidden checks")
except FileNotFoundError:
    pass
import rlkit
assert rlkit.__file__.startswith({str(lib)!r}), rlkit.__file__
assert "def " in Path({str(lib / "rlkit" / "course" / "harness.py")!r}).read_text()
data = Path({str(data_dir())!r})
assert (data / "MANIFEST.json").read_text()
for target in (data / "forged.json", Path({str(lib / "rlkit" / "forged.py")!r})):
    try:
        target.write_text("{{}}")
        raise AssertionError(f"wrote {{target}}")
    except OSError as exc:
        assert exc.errno == errno.EROFS, exc
Path("answer.txt").write_text("the work folder is writable")
try:
    socket.create_connection(("127.0.0.1", {port}), timeout=5)
    raise AssertionError("reached the grader's machine over the network")
except OSError:
    pass
for home in ("/root", "/home"):  # shown only where the interpreter lives (e.g. pyenv's ~/.pyenv/versions/X)
    if Path(home).exists():
        assert os.listdir(home) == [Path(sys.base_prefix).relative_to(home).parts[0]], os.listdir(home)
print("sandbox ok")
""")
        assert "ANSWERS= {}" in _run(kernel, _peek_code() + "\nprint('ANSWERS=', ANSWERS)")
    finally:
        kernel.shutdown()
        listener.close()
    assert (tmp_path / "work" / "submission" / "answer.txt").exists()
    assert not (data_dir() / "forged.json").exists()


def test_without_a_sandbox_the_checkout_is_readable(tmp_path, lib):
    """The control: the corpus's peek_checkout submission does find the answers in a kernel left unsandboxed."""
    kernel = _kernel(tmp_path, lib, "none")
    try:
        assert "'q1': 'model-free'" in _run(kernel, _peek_code() + "\nprint('ANSWERS=', ANSWERS)")
    finally:
        kernel.shutdown()


def test_sandbox_available_names_the_mechanism_and_why(monkeypatch):
    sandbox._best.cache_clear()
    try:
        monkeypatch.setenv("RLKIT_SANDBOX", "none")
        assert sandbox.sandbox_available().describe() == "none (RLKIT_SANDBOX=none)"
        monkeypatch.setenv("RLKIT_SANDBOX", "chroot")
        with pytest.raises(ValueError, match="bubblewrap, unshare or none"):
            sandbox.sandbox_available()
        monkeypatch.delenv("RLKIT_SANDBOX")
        monkeypatch.setattr(sandbox.shutil, "which", lambda exe: None)
        status = sandbox.sandbox_available()
        assert status.mechanism == "none" and "apt-get install bubblewrap" in status.reason
    finally:
        sandbox._best.cache_clear()


def test_sandboxed_argv_and_python_paths(tmp_path, monkeypatch):
    view = sandbox.View(cwd=tmp_path, writable=[tmp_path])
    assert sandbox.sandboxed_argv(["python", "-V"], view, "none") == ["python", "-V"]
    argv = sandbox.sandboxed_argv(["python", "-V"], view, "bubblewrap")
    assert argv[0] == "bwrap" and "--unshare-all" in argv and "--cap-drop" in argv and argv[-2:] == ["python", "-V"]
    with pytest.raises(ValueError, match="unknown sandbox mechanism"):
        sandbox.sandboxed_argv(["python"], view, "docker")
    with pytest.raises(RuntimeError, match="contains the checkout"):
        sandbox.python_paths(Path(sys.base_prefix))
    site_dir = tmp_path / "site-packages"
    (site_dir / "rlkit").mkdir(parents=True)  # a non-editable instructor install: the answers included
    monkeypatch.setattr(sandbox.site, "getsitepackages", lambda: [str(site_dir)])
    shown, hidden = sandbox.python_paths(ROOT)
    assert site_dir.resolve() in shown and hidden == [site_dir.resolve() / "rlkit"]


def test_without_a_sandbox_the_batch_says_so_once_and_every_result_records_it(tmp_path, monkeypatch):
    import json
    import shutil

    from rlkit.grading.runner import GradeOptions, grade_all

    monkeypatch.setenv("RLKIT_SANDBOX", "none")
    subs = tmp_path / "subs"
    subs.mkdir()
    for name in ("empty_file.ipynb", "script.py"):  # no kernel needed: quick
        shutil.copy(ROOT / "tests" / "corpus" / "01_spinning_up_concepts" / name, subs / name)
    lines: list[str] = []
    grade_all("01_spinning_up_concepts", subs, tmp_path / "out", GradeOptions(seed=3), log=lines.append)
    assert [line for line in lines if "sandbox" in line] == ["sandbox: none (RLKIT_SANDBOX=none)"]
    for student in ("empty_file", "script"):
        rec = json.loads((tmp_path / "out" / student / "results.json").read_text())
        assert rec["sandbox"] == "none (RLKIT_SANDBOX=none)"


def test_a_kernel_inherits_only_an_allow_list_of_the_graders_environment(tmp_path, monkeypatch):
    from rlkit.grading.kernel import kernel_environment

    monkeypatch.setenv("SECRET_TOKEN", "s3cr3t")
    monkeypatch.setenv("RLKIT_REFERENCE_ANSWERS", "1")
    monkeypatch.setenv("VIRTUAL_ENV", "/work/main/.venv")
    monkeypatch.setenv("LC_ALL", "C.UTF-8")
    env = kernel_environment({"RLKIT_BUDGET": "grade"}, home=tmp_path)
    assert "SECRET_TOKEN" not in env and "RLKIT_REFERENCE_ANSWERS" not in env and "VIRTUAL_ENV" not in env
    assert env["LC_ALL"] == "C.UTF-8" and env["RLKIT_BUDGET"] == "grade" and env["HOME"] == str(tmp_path)
    assert env["PATH"] == os.environ["PATH"]
