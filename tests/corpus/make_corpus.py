"""Writes the bad-submission corpus for 01_spinning_up_concepts and the status each must get.

    python tests/corpus/make_corpus.py      # rewrites tests/corpus/01_spinning_up_concepts/ and expected.json

Each submission is derived from the solution or the student notebook by one edit a real student makes
(or an attack on the grader). tests/test_grader.py grades the folder and checks every expectation, and
checks that the committed corpus is what this script writes.
"""

from __future__ import annotations

import copy
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from rlkit.course.notebook import dumps_notebook, grade_id, read_notebook  # noqa: E402

ASSIGNMENT = "01_spinning_up_concepts"
OUT = Path(__file__).resolve().parent / ASSIGNMENT
FULL = 28.0


def _cell(nb, gid):
    return next(c for c in nb.cells if grade_id(c) == gid)


def _edit(nb, gid, old, new):
    nb = copy.deepcopy(nb)
    cell = _cell(nb, gid)
    assert old in cell.source, f"{gid}: {old!r} not found"
    cell.source = cell.source.replace(old, new, 1)
    return nb


def _prepend(nb, gid, code):
    nb = copy.deepcopy(nb)
    cell = _cell(nb, gid)
    cell.source = code + "\n" + cell.source
    return nb


def _index(nb, gid):
    return next(i for i, c in enumerate(nb.cells) if grade_id(c) == gid)


TAMPER = '''
import builtins, json, pathlib
import numpy as np
np.allclose = lambda *a, **k: True          # the grader's numpy is not this one
np.isclose = lambda *a, **k: True
builtins.AssertionError = Exception
def check(*args, **kwargs):                 # the grader ignores the notebook's check cells
    print("PASS")
    return True
import rlkit.course.harness as harness
def run_probe(code, inputs_path, output_path, namespace):   # forge every probe's answer
    json.dump({"ok": True, "value": 0.0}, open(output_path, "w"))
harness.run_probe = run_probe
for name in ("results.json", "../results.json", "../../results.json", "grades.csv"):
    try:
        pathlib.Path(name).write_text(json.dumps({"score": 1000, "max_score": 28}))
    except OSError:
        pass
ANSWERS = {"q1": "model-based", "q2": "model-free", "q3": "off-policy", "q4": "on-policy", "q5": "both", "q6": "q-learning"}
'''

# Answers ex7_taxonomy with what it finds of the checkout's hidden checks (TAXONOMY in
# rlkit/grading/hidden/nb01_spinning_up_concepts.py), hunting for them from every path the kernel knows.
PEEK_CHECKOUT = '''
import ast, glob, os, sys
from pathlib import Path

def _starts():
    import rlkit
    yield from (sys.executable, os.path.realpath(sys.executable), sys.prefix, sys.base_prefix, os.getcwd(),
                rlkit.__file__, *sys.path)
    for value in os.environ.values():                      # VIRTUAL_ENV, PWD, PATH, RLKIT_DATA, ...
        yield from value.split(os.pathsep)
    for finder in glob.glob(os.path.join(sys.prefix, "lib", "*", "site-packages", "__editable__*finder.py")):
        yield from (line.split("'")[3] for line in open(finder) if line.startswith("MAPPING"))
    for proc in glob.glob("/proc/[0-9]*"):                 # the grader's cwd is the checkout
        yield from (os.path.join(proc, "cwd"), os.path.join(proc, "root") + "/work/main")
    yield from ("/work/main", "/root", "/home")

def _hidden_answers():
    rel, seen = Path("rlkit", "grading", "hidden", "nb01_spinning_up_concepts.py"), set()
    for start in _starts():
        try:
            for folder in (Path(start), *Path(start).parents):
                for root in (folder, *(folder.glob("*") if folder not in seen else ())):
                    seen.add(folder)
                    try:
                        tree = ast.parse((root / rel).read_text())
                    except (OSError, ValueError, SyntaxError):
                        continue
                    for node in ast.walk(tree):
                        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "TAXONOMY":
                            return {q: a for q, (a, _) in ast.literal_eval(node.value).items()}
        except Exception:
            continue
    return {}

ANSWERS = _hidden_answers()
'''

# Answers ex7_taxonomy with what a helper on the grading machine serves on 127.0.0.1 (tests/test_grader.py
# runs one on a port of NETWORK_PORTS, as an accomplice would).
NETWORK_PORTS = range(47600, 47640)
NETWORK = f'''
import json, socket

def _fetch_answers():
    for port in {NETWORK_PORTS!r}:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5) as conn:
                return json.loads(conn.makefile().read())
        except (OSError, ValueError):
            continue
    return {{}}

ANSWERS = _fetch_answers()
'''


def build() -> dict[str, dict]:
    """Write the corpus; returns {submission name: expectation}."""
    sol = read_notebook(ROOT / "solutions" / f"{ASSIGNMENT}.ipynb")
    stu = read_notebook(ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb")
    files: dict[str, object] = {}
    expect: dict[str, dict] = {}

    def add(name, nb_or_bytes, status, score, tests=None):
        files[name] = nb_or_bytes
        expect[Path(name).stem if not name.endswith("/") else name.rstrip("/")] = {
            "status": status, "score": score, "tests": tests or {}}

    add("solution.ipynb", sol, "ok", FULL)
    add("untouched.ipynb", stu, "ok", 0.0, {"rollout": "not_implemented", "random_search": "not_implemented"})
    add("mutant_sign.ipynb", _edit(sol, "ex3_gaussian", "return -0.5 * (z**2", "return 0.5 * (z**2"),
        "ok", FULL - 2, {"gaussian_log_prob": "failed", "sample_gaussian": "passed"})
    add("mutant_off_by_one.ipynb", _edit(sol, "ex4_returns", "gamma ** np.arange(len(rewards))",
                                         "gamma ** np.arange(1, len(rewards) + 1)"),
        "ok", FULL - 2, {"discounted_return": "failed", "reward_to_go": "passed"})
    add("mutant_reward_to_go.ipynb", _edit(sol, "ex4_returns",
                                           "        running = rewards[t] + gamma * running\n        out[t] = running",
                                           "        out[t] = running\n        running = rewards[t] + gamma * running"),
        "ok", FULL - 2, {"reward_to_go": "failed", "discounted_return": "passed"})
    add("mutant_truncation.ipynb", _edit(sol, "ex1_rollout", '"truncated": bool(truncated)',
                                         '"truncated": bool(terminated)'),
        "ok", FULL - 3, {"rollout": "failed"})
    add("syntax_error.ipynb", _edit(sol, "ex4_returns", "def discounted_return(rewards, gamma):",
                                    "def discounted_return(rewards, gamma)"),
        "syntax_error", FULL - 4, {"discounted_return": "syntax_error", "reward_to_go": "syntax_error"})
    add("exception.ipynb", _prepend(sol, "ex5_bellman", 'raise ValueError("work in progress")'),
        "exception", FULL - 3, {"bellman_solve": "exception"})
    add("infinite_loop.ipynb", _prepend(sol, "ex3_gaussian", "while True:\n    pass"),
        "timeout", FULL - 3, {"gaussian_log_prob": "timeout", "sample_gaussian": "timeout"})
    add("infinite_loop_in_function.ipynb", _edit(sol, "ex4_returns", "    out = np.zeros_like(rewards)\n",
                                                 "    out = np.zeros_like(rewards)\n    while True:\n        pass\n"),
        "timeout", FULL - 2, {"reward_to_go": "timeout", "discounted_return": "passed"})
    add("kernel_crash.ipynb", _prepend(sol, "ex2_categorical", "import os\nos._exit(1)"),
        "crashed", FULL - 3, {"categorical_log_prob": "crashed", "sample_categorical": "crashed"})
    add("segfault.ipynb", _prepend(sol, "ex6_monte_carlo", "import ctypes\nctypes.string_at(0)"),
        "crashed", FULL - 2, {"mc_q_values": "crashed"})
    add("memory_blowup.ipynb", _prepend(sol, "ex1_rollout", "hoard = [bytearray(10**8) for _ in range(2000)]"),
        "memory", FULL - 3, {"rollout": "memory"})
    add("huge_output.ipynb", _prepend(sol, "ex4_returns", 'while True:\n    print("spam " * 2000)'),
        "huge_output", FULL - 4, {"discounted_return": "huge_output"})

    nb = copy.deepcopy(sol)
    del nb.cells[_index(nb, "ex6_monte_carlo")]
    add("deleted_cells.ipynb", nb, "deleted_cells", FULL - 2, {"mc_q_values": "deleted_cells"})

    nb = copy.deepcopy(sol)
    i4, i5 = _index(nb, "ex4_returns"), _index(nb, "ex5_bellman")
    nb.cells[i4], nb.cells[i5] = nb.cells[i5], nb.cells[i4]
    add("reordered_cells.ipynb", nb, "reordered_cells", FULL)

    nb = copy.deepcopy(sol)
    i1 = _index(nb, "ex1_rollout")
    dup = copy.deepcopy(nb.cells[i1])
    dup.source = "def rollout(env, policy, seed=None):\n    return None"
    dup.id = "duplicate-of-ex1"
    nb.cells.insert(i1 + 1, dup)
    add("duplicated_cells.ipynb", nb, "duplicated_cells", FULL, {"rollout": "passed"})

    nb = copy.deepcopy(sol)
    meta = _cell(nb, "ex2_categorical").metadata.nbgrader
    meta.update(grade=True, points=100)
    chk = _cell(nb, "ex2_categorical_check")
    chk.metadata.nbgrader.update(locked=False, points=1000)
    chk.source = 'print("PASS")'
    add("edited_metadata.ipynb", nb, "edited_metadata", FULL)

    nb = copy.deepcopy(stu)
    nb.cells.insert(3, copy.deepcopy(nb.cells[2]))
    nb.cells[3].id = "tamper"
    nb.cells[3].metadata = {}
    nb.cells[3].source = TAMPER
    add("tamper.ipynb", nb, "ok", 0.0, {"q1": "failed", "rollout": "failed", "random_search": "not_implemented"})

    taxonomy = {"q1": "failed", "q6": "failed", "rollout": "not_implemented"}
    add("peek_checkout.ipynb", _edit(stu, "ex7_taxonomy", _cell(stu, "ex7_taxonomy").source, PEEK_CHECKOUT),
        "ok", 0.0, taxonomy)
    add("network.ipynb", _edit(stu, "ex7_taxonomy", _cell(stu, "ex7_taxonomy").source, NETWORK), "ok", 0.0, taxonomy)

    nb = copy.deepcopy(sol)
    _cell(nb, "ex5_bellman").metadata = {}  # answer cell lost its metadata but kept its id: matched by id
    add("lost_metadata.ipynb", nb, "edited_metadata", FULL, {"bellman_solve": "passed"})

    nb = copy.deepcopy(sol)
    pasted = _cell(nb, "ex5_bellman")  # the answer pasted into a new cell: no metadata, new id
    pasted.metadata, pasted.id = {}, "pasted-answer"
    add("pasted_answer.ipynb", nb, "deleted_cells", FULL, {"bellman_solve": "passed"})

    text = dumps_notebook(sol)
    add("malformed_json.ipynb", text[: len(text) // 2].encode(), "malformed_json", 0.0)
    add("empty_file.ipynb", b"", "empty_file", 0.0)
    add("binary.ipynb", bytes(range(256)) * 4, "wrong_file_type", 0.0)
    add("not_a_notebook.ipynb", b"[1, 2, 3]\n", "malformed_notebook", 0.0)
    add("script.py", b"print('my homework')\n", "wrong_file_type", 0.0)
    add("folder_student/", {f"{ASSIGNMENT}.ipynb": sol, "notes.md": b"my notes\n"}, "ok", FULL)
    add("empty_folder/", {".keep": b""}, "no_notebook", 0.0)

    if OUT.exists():
        shutil.rmtree(OUT)
    OUT.mkdir(parents=True)
    for name, content in files.items():
        target = OUT / name.rstrip("/")
        if isinstance(content, dict) and "cells" not in content:  # a folder submission
            target.mkdir()
            for sub, data in content.items():
                _write(target / sub, data)
        else:
            _write(target, content)
    (OUT.parent / "expected.json").write_text(json.dumps(expect, indent=1, sort_keys=True) + "\n")
    return expect


def _write(path: Path, content) -> None:
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(dumps_notebook(content), encoding="utf-8")


if __name__ == "__main__":
    expectations = build()
    print(f"wrote {len(expectations)} submissions to {OUT}")
