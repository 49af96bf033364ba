"""The README's first command starts JupyterLab on notebooks/: start that server and ask its REST API."""

import importlib.util
import json
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _bootstrap():
    spec = importlib.util.spec_from_file_location("bootstrap", ROOT / "bootstrap.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(url: str) -> tuple[int, bytes]:
    with urllib.request.urlopen(url, timeout=10) as r:
        return r.status, r.read()


def test_lab_serves_the_student_notebooks(tmp_path):
    bootstrap = _bootstrap()
    port, token = _free_port(), "rlkit-test-token"
    cmd = bootstrap.lab_command(Path(sys.executable), port=port, open_browser=False,
                                extra=(f"--IdentityProvider.token={token}", "--ServerApp.ip=127.0.0.1"))
    assert str(ROOT / "notebooks") in " ".join(cmd)
    overrides = bootstrap.write_lab_overrides(Path(sys.prefix))  # what `bootstrap.py lab` writes before starting
    assert overrides == Path(sys.prefix) / "share/jupyter/lab/settings/overrides.d/rlkit.json"
    log = open(tmp_path / "lab.log", "w+b")  # closed in finally
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                            env={**bootstrap.course_env(), "JUPYTER_RUNTIME_DIR": str(tmp_path),
                                 "JUPYTER_CONFIG_DIR": str(tmp_path / "config"),
                                 "JUPYTERLAB_SETTINGS_DIR": str(tmp_path / "user-settings")})
    try:
        base = f"http://127.0.0.1:{port}"
        deadline = time.time() + 60
        while True:
            try:
                status, body = _get(f"{base}/api/contents?token={token}")
                break
            except OSError:
                assert proc.poll() is None, (tmp_path / "lab.log").read_text()[-2000:]
                assert time.time() < deadline, "JupyterLab did not answer within 60 s"
                time.sleep(0.5)
        assert status == 200
        listing = {item["name"] for item in json.loads(body)["content"]}
        expected = {p.name for p in (ROOT / "notebooks").glob("*.ipynb")}
        assert expected and expected <= listing, f"served {listing}, expected {expected}"
        status, body = _get(f"{base}/api/contents/01_spinning_up_concepts.ipynb?token={token}")
        nb = json.loads(body)["content"]
        sources = "".join("".join(c["source"]) for c in nb["cells"])
        assert "NotImplementedError" in sources and "BEGIN SOLUTION" not in sources
        status, body = _get(f"{base}/lab?token={token}")
        assert status == 200 and b"JupyterLab" in body
        # no "Would you like to get notified about official Jupyter news?" prompt: news fetching is off
        status, body = _get(f"{base}/lab/api/settings/@jupyterlab/apputils-extension:notification?token={token}")
        assert status == 200
        assert json.loads(body)["schema"]["properties"]["fetchNews"]["default"] == "false"
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        log.close()
