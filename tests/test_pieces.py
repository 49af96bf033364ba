"""The grader's training harness takes from a submission only its pieces, screened (rlkit.course.pieces)."""

from __future__ import annotations

import pytest
import torch

from rlkit.course.pieces import PieceError, extract_pieces, load_pieces, write_pieces

LOCKED = ["import numpy as np\nimport torch\nSCALE = 2.0\nrun = expensive_demo()\nprint('setup')\n"]


def _load(answers: list[tuple[str, str]], names: list[str], tmp_path, locked=LOCKED):
    pieces = extract_pieces(locked, answers, names)
    path = tmp_path / "pieces.json"
    write_pieces(pieces, names, path)
    return pieces, load_pieces(path)


def test_only_definitions_are_taken_and_they_see_the_locked_imports(tmp_path):
    answer = ("ex1", "def double(x):\n    return SCALE * np.asarray(x)\n\nWEIGHTS = {'a': 1.0, 'b': -2.0}\n"
                     "LIMIT = np.float32(3.0)\nprint('demo')\nresult = double(4)\nfor i in range(3):\n    pass\n")
    pieces, ns = _load([answer], ["double", "WEIGHTS", "LIMIT"], tmp_path)
    assert float(ns["double"](3)) == 6.0
    assert ns["WEIGHTS"] == {"a": 1.0, "b": -2.0} and float(ns["LIMIT"]) == 3.0
    assert "result" not in ns and "run" not in ns  # calls of the student's code and demos never run
    assert len(pieces.skipped) == 3 and all("ex1" in s for s in pieces.skipped)


def test_a_missing_piece_is_named(tmp_path):
    with pytest.raises(PieceError, match="observation is not defined in your answer cells"):
        _load([("ex1", "def helper():\n    return 1\n")], ["observation"], tmp_path)


def test_a_piece_defined_only_in_a_locked_cell_does_not_count(tmp_path):
    with pytest.raises(PieceError, match="SCALE is not defined"):
        _load([("ex1", "X = 1\n")], ["SCALE"], tmp_path)


@pytest.mark.parametrize(("source", "rule"), [
    ("import os\ndef f():\n    return os.listdir('.')\n", "import os"),
    ("def f():\n    import subprocess\n    return subprocess\n", "import subprocess"),
    ("def f(x):\n    return getattr(x, 'weight')\n", "`getattr`"),
    ("def f(x):\n    return eval('x + 1')\n", "`eval`"),
    ("def f():\n    return open('/etc/passwd').read()\n", "`open`"),
    ("def f(x):\n    return x.__class__\n", "private attribute `.__class__`"),
    ("def f(loss):\n    return loss.grad_fn\n", "`.grad_fn`"),
    ("def f(p):\n    p.data.zero_()\n", "`.data`"),
    ("def f():\n    np.mean = lambda x: 0.0\n", "assigning to `np.mean`"),
    ("from rlkit.onpolicy import ppo\ndef f():\n    ppo.train_ppo = None\n", "assigning to `ppo.train_ppo`"),
    ("import sys\ndef f():\n    return sys.modules\n", "import sys"),
    ("@some_registry\ndef f():\n    return 1\n", "decorator `@some_registry`"),
    ("def f():\n    return (x for x in []).gi_frame\n", "`.gi_frame`"),
])
def test_pieces_that_could_reach_into_the_trainer_are_refused_with_their_line(source, rule, tmp_path):
    with pytest.raises(PieceError, match="answer cell ex3, line") as info:
        extract_pieces(LOCKED, [("ex3", source)], ["f"])
    assert rule in str(info.value)


def test_plain_math_passes_the_screen(tmp_path):
    source = ("import math\nimport torch.nn.functional as F\nfrom dataclasses import replace\n\n"
              "@torch.no_grad()\ndef kl(p, q):\n    p = torch.as_tensor(p)\n    return (p * (p / q).log()).sum()\n\n"
              "def loss(log_prob, weights):\n    w = weights.detach()\n    out = torch.zeros(3)\n"
              "    out[0] = 1.0\n    return -(log_prob * w).mean() + math.log(2.0) * 0\n")
    _, ns = _load([("ex1", source)], ["kl", "loss"], tmp_path)
    got = ns["loss"](torch.tensor([1.0, 2.0], requires_grad=True), torch.tensor([1.0, 1.0]))
    assert float(got.detach()) == pytest.approx(-1.5)


def test_a_syntax_error_is_reported_for_its_cell(tmp_path):
    with pytest.raises(PieceError, match=r"f is not defined in your answer cells.*answer cell ex2 does not parse"):
        _load([("ex2", "def f(:\n")], ["f"], tmp_path)



def test_only_what_the_named_pieces_need_is_taken_and_screened(tmp_path):
    """An unrelated cell may import os, crash at import time or not parse: the pieces train all the same."""
    answers = [("ex1", "import os\nos._exit(1)\n\ndef unrelated():\n    return os.getcwd()\n"),
               ("ex2", "def broken(:\n"),
               ("ex3", "def helper(x):\n    return 2 * x\n\ndef piece(x):\n    return helper(x) + 1\n")]
    pieces, ns = _load(answers, ["piece"], tmp_path)
    assert ns["piece"](3) == 7 and "unrelated" not in ns and "os" not in ns
    assert [label for label, _ in pieces.answers] == ["answer cell ex3", "answer cell ex3"]
    assert any("ex2 does not parse" in s for s in pieces.skipped)
