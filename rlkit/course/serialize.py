"""Plain-data encoding of what student code returns, so the grader never unpickles student objects.

Arrays and tensors become tagged lists; numbers, strings, lists and dicts pass through; anything else is
reduced to its type name and repr. Both the student kernel and the grader use these two functions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

ARRAY_TAG = "__ndarray__"
OPAQUE_TAG = "__opaque__"


def encode(obj: Any, depth: int = 0) -> Any:
    """Convert ``obj`` into JSON-able data (arrays tagged with dtype and shape)."""
    if depth > 20:
        return {OPAQUE_TAG: "too deeply nested", "type": type(obj).__name__}
    if obj is None or isinstance(obj, bool | str):
        return obj
    if isinstance(obj, int | float):
        return obj
    if isinstance(obj, complex):
        return {OPAQUE_TAG: repr(obj)[:200], "type": "complex"}
    if isinstance(obj, np.generic):
        if obj.dtype.kind in "biuf":
            return obj.item()
        return {OPAQUE_TAG: repr(obj)[:200], "type": type(obj).__name__}
    if type(obj).__module__.startswith("torch") and hasattr(obj, "detach"):
        tensor = obj.detach().cpu()
        try:
            obj = tensor.numpy()
        except TypeError:  # dtypes numpy lacks (bfloat16, ...): widen to float64
            obj = tensor.double().numpy()
    if isinstance(obj, np.ndarray):
        if obj.dtype == object or obj.dtype.kind not in "biuf":
            return {OPAQUE_TAG: repr(obj)[:200], "type": "ndarray[object]"}
        return {ARRAY_TAG: obj.tolist(), "dtype": str(obj.dtype), "shape": list(obj.shape)}
    if isinstance(obj, list | tuple):
        return [encode(v, depth + 1) for v in obj]
    if isinstance(obj, dict):
        return {str(k): encode(v, depth + 1) for k, v in obj.items()}
    try:
        return {OPAQUE_TAG: repr(obj)[:200], "type": type(obj).__name__}
    except Exception:  # a repr that raises
        return {OPAQUE_TAG: "<unrepresentable>", "type": type(obj).__name__}


def decode(data: Any) -> Any:
    """Inverse of encode: tagged lists back to numpy arrays."""
    if isinstance(data, dict):
        if ARRAY_TAG in data:
            return np.asarray(data[ARRAY_TAG], dtype=data.get("dtype", "float64")).reshape(data.get("shape", -1))
        return {k: decode(v) for k, v in data.items()}
    if isinstance(data, list):
        return [decode(v) for v in data]
    return data


def is_opaque(value: Any) -> bool:
    """True when student code returned something that is not plain data (the grader reports its type)."""
    return isinstance(value, dict) and OPAQUE_TAG in value


def finite(x: float) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)
