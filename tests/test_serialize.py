"""Plain-data encoding of student results (serialize) and the probe evaluator that runs in the student kernel."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from rlkit.course.harness import evaluate_probe, run_probe
from rlkit.course.serialize import ARRAY_TAG, OPAQUE_TAG, decode, encode, is_opaque


def same(a, b) -> bool:
    """Structural equality where tuples came back as lists and arrays must match dtype, shape and values."""
    if isinstance(a, torch.Tensor):
        a = a.detach().cpu().numpy()
    if isinstance(a, np.ndarray):
        return (isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
                and np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))
    if isinstance(a, np.generic):
        a = a.item()
    if isinstance(a, tuple | list):
        return isinstance(b, list) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and set(map(str, a)) == set(b) and all(same(v, b[str(k)]) for k, v in a.items())
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return type(a) is type(b) and a == b


ARRAYS = {
    "float32": np.array([[1.5, -2.25], [0.0, 3.0]], dtype=np.float32),
    "float64 with nan and inf": np.array([np.nan, 1.0, np.inf, -np.inf]),
    "int64": np.array([1, -2, 3], dtype=np.int64),
    "uint8": np.array([0, 255], dtype=np.uint8),
    "bool": np.array([True, False, True]),
    "0-d": np.array(3.5),
    "0-d int": np.array(7, dtype=np.int64),
    "empty": np.array([], dtype=np.float32),
    "empty 2-d": np.zeros((0, 3)),
    "empty columns": np.zeros((2, 0), dtype=np.int64),
    "3-d": np.arange(24, dtype=np.float64).reshape(2, 3, 4),
}


@pytest.mark.parametrize("name", sorted(ARRAYS))
def test_arrays_round_trip_with_dtype_and_shape(name):
    arr = ARRAYS[name]
    enc = encode(arr)
    assert enc[ARRAY_TAG] is not None and enc["dtype"] == str(arr.dtype) and enc["shape"] == list(arr.shape)
    for data in (enc, json.loads(json.dumps(enc))):
        back = decode(data)
        assert same(arr, back), (arr, back)


def test_torch_tensors_become_arrays():
    t = torch.tensor([[1.0, 2.0], [3.0, 4.0]], requires_grad=True) * 2  # has a grad_fn
    back = decode(json.loads(json.dumps(encode(t))))
    assert isinstance(back, np.ndarray) and back.dtype == np.float32 and back.shape == (2, 2)
    np.testing.assert_array_equal(back, [[2.0, 4.0], [6.0, 8.0]])
    assert same(np.array(5, dtype=np.int64), decode(encode(torch.tensor(5))))
    assert decode(encode(torch.tensor([True, False]))).tolist() == [True, False]


def test_numpy_scalars_become_python_numbers():
    cases = [(np.float32(1.5), 1.5, float), (np.float64(-0.25), -0.25, float), (np.int64(7), 7, int),
             (np.int8(-3), -3, int), (np.bool_(True), True, bool)]
    for value, want, kind in cases:
        assert isinstance(encode(value), kind) and encode(value) == want  # np.float64 is a float already
        got = json.loads(json.dumps(encode(value)))
        assert type(got) is kind and got == want, (value, got)


def test_plain_values_pass_through():
    for value in (None, True, False, 0, -3, 2.5, "text", "", [], {}):
        assert encode(value) == value and type(encode(value)) is type(value)
        assert decode(json.loads(json.dumps(encode(value)))) == value
    nan = decode(json.loads(json.dumps(encode(float("nan")))))
    assert isinstance(nan, float) and math.isnan(nan)
    assert decode(json.loads(json.dumps(encode(float("inf"))))) == math.inf


def test_nested_structures_round_trip():
    value = {
        "theta": np.array([0.1, -0.2, 0.3, 0.4], dtype=np.float32),
        "curve": [(10, 1.0), (20, np.float64(2.5))],
        "flags": (True, np.bool_(False)),
        "nested": {"deeper": [np.zeros((2, 0)), {"t": torch.ones(3, dtype=torch.int64)}], "nan": np.nan},
        "empty": (),
        3: "int key",
    }
    enc = encode(value)
    text = json.dumps(enc)  # plain JSON, nothing pickled
    back = decode(json.loads(text))
    assert same(value, back), back
    assert set(back) == {"theta", "curve", "flags", "nested", "empty", "3"}
    assert back["curve"] == [[10, 1.0], [20, 2.5]]  # tuples come back as lists


class Custom:
    def __repr__(self):
        return "<Custom thing>"


class BadRepr:
    def __repr__(self):
        raise RuntimeError("no repr for you")


@pytest.mark.parametrize("obj, type_name", [
    (lambda x: x, "function"),
    (Custom(), "Custom"),
    (BadRepr(), "BadRepr"),
    ({1, 2}, "set"),
    (object(), "object"),
    (np.array([object(), 1], dtype=object), "ndarray[object]"),
    (np.array(["a", "b"]), "ndarray[object]"),
])
def test_other_objects_become_opaque(obj, type_name):
    enc = encode(obj)
    assert is_opaque(enc) and enc["type"] == type_name
    assert isinstance(enc[OPAQUE_TAG], str) and len(enc[OPAQUE_TAG]) <= 200
    back = decode(json.loads(json.dumps(enc)))
    assert is_opaque(back) and back == enc


def test_opaque_keeps_a_short_repr():
    assert encode(Custom())[OPAQUE_TAG] == "<Custom thing>"
    assert encode(BadRepr())[OPAQUE_TAG] == "<unrepresentable>"

    class Long:
        def __repr__(self):
            return "x" * 10_000

    assert encode(Long())[OPAQUE_TAG] == "x" * 200


def test_opaque_inside_containers_and_too_deep():
    enc = encode({"f": [print, 1]})
    assert is_opaque(enc["f"][0]) and enc["f"][1] == 1 and not is_opaque(enc)
    deep: list = []
    cur = deep
    for _ in range(50):
        cur.append([])
        cur = cur[0]
    text = json.dumps(encode(deep))
    assert "too deeply nested" in text


def test_is_opaque_is_false_for_data():
    for value in (None, 1, "s", [1], {"a": 1}, np.zeros(2), decode(encode(np.zeros(2)))):
        assert is_opaque(value) is False


@pytest.mark.parametrize("value", [
    np.array([1 + 2j, 3 - 1j]),  # e.g. np.linalg.eigvals of a non-symmetric matrix
    np.complex128(1 + 1j),
    torch.ones(2, dtype=torch.bfloat16),
], ids=["complex array", "complex scalar", "bfloat16 tensor"])
def test_encode_always_gives_json(value):
    # regression test: rlkit/course/serialize.py encode (fixed)
    enc = encode(value)
    json.dumps(enc, allow_nan=True)


# ------------------------------------------------------------------ harness.evaluate_probe


def student_namespace(tmp_path: Path, source: str) -> dict:
    """Student code defined from a file under an ipykernel_* folder, as Jupyter does with cells."""
    (tmp_path / "ipykernel_77").mkdir(exist_ok=True)
    path = tmp_path / "ipykernel_77" / "cell.py"
    path.write_text(source)
    ns = {"np": np}
    exec(compile(source, str(path), "exec"), ns)
    return ns


def test_evaluate_probe_returns_the_encoded_value(tmp_path):
    ns = student_namespace(tmp_path, "def double(x):\n    return np.asarray(x) * 2\n")
    rec = evaluate_probe("[double(c) for c in inputs['cases']]", {"cases": [[1, 2], [3]]}, ns)
    assert rec["ok"] is True and rec["seconds"] >= 0
    assert [v.tolist() for v in decode(rec["value"])] == [[2, 4], [6]]
    json.dumps(rec)
    assert "inputs" not in ns  # the student's namespace is not modified


def test_evaluate_probe_reports_the_error_and_the_students_line(tmp_path):
    ns = student_namespace(tmp_path, "def first(xs):\n    head = xs[10]\n    return head\n")
    rec = evaluate_probe("first(inputs['xs'])", {"xs": [1, 2, 3]}, ns)
    assert rec["ok"] is False
    assert rec["error_type"] == "IndexError" and "list index out of range" in rec["error"]
    assert rec["where"] == "line 2: head = xs[10]"
    assert "Traceback" not in json.dumps(rec)


def test_evaluate_probe_catches_system_exit(tmp_path):
    ns = student_namespace(tmp_path, "import sys\ndef quit_early():\n    sys.exit(3)\n")
    rec = evaluate_probe("quit_early()", {}, ns)
    assert rec["ok"] is False and rec["error_type"] == "SystemExit" and rec["error"] == "3"
    assert rec["where"] == "line 3: sys.exit(3)"


def test_evaluate_probe_reports_a_missing_function():
    rec = evaluate_probe("not_defined_anywhere(1)", {}, {})
    assert rec["ok"] is False and rec["error_type"] == "NameError" and "not_defined_anywhere" in rec["error"]


def test_evaluate_probe_does_not_swallow_keyboard_interrupt(tmp_path):
    ns = student_namespace(tmp_path, "def stop():\n    raise KeyboardInterrupt\n")
    with pytest.raises(KeyboardInterrupt):
        evaluate_probe("stop()", {}, ns)


def test_evaluate_probe_caps_long_error_messages():
    rec = evaluate_probe("(_ for _ in ()).throw(ValueError('x' * 10_000))", {}, {})
    assert rec["error_type"] == "ValueError" and len(rec["error"]) == 2000


def test_run_probe_writes_the_record_as_json(tmp_path):
    inputs = tmp_path / "inputs.json"
    inputs.write_text(json.dumps(encode({"a": np.arange(3, dtype=np.int64)})))
    out = tmp_path / "out.json"
    run_probe("inputs['a'] * 10", str(inputs), str(out), {})
    rec = json.loads(out.read_text())
    assert rec["ok"] is True and same(np.array([0, 10, 20], dtype=np.int64), decode(rec["value"]))
    assert not (tmp_path / "out.json.tmp").exists()
