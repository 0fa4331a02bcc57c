"""Strict JSON (RFC 8259) for everything usmc writes: no NaN, no Infinity.

:func:`dumps` turns every non-finite float into ``null`` and records why beside it: a dict
entry ``key: inf`` becomes ``key: null`` and ``key_reason: "not finite (inf)"``; a list under
``key`` with non-finite entries gets ``key_reason`` naming their positions.  A reason the data
already carries (an existing ``key_reason``) is kept.  numpy arrays and scalars, complex
numbers ([re, im]), Enums (their value), tuples and sets are converted on the way.
"""

from __future__ import annotations

import json
import math
from enum import Enum
from typing import Any

import numpy as np


def _describe(v: float) -> str:
    return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")


def _clean(obj: Any, path: str, bad: list) -> Any:
    """obj with non-finite floats as None; (position, description) of each appended to ``bad``.

    Dicts handle their own entries (the reason goes beside the key) and report nothing upward.
    """
    if isinstance(obj, Enum):
        obj = obj.value
    if isinstance(obj, np.ndarray):
        obj = obj.tolist()
    elif isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, bool) or obj is None or isinstance(obj, (str, int)):
        return obj
    if isinstance(obj, float):
        if math.isfinite(obj):
            return obj
        bad.append((path, _describe(obj)))
        return None
    if isinstance(obj, complex):
        return [_clean(obj.real, path + "[re]", bad), _clean(obj.imag, path + "[im]", bad)]
    if isinstance(obj, dict):
        return _clean_dict(obj)
    if isinstance(obj, (list, tuple, set, frozenset)):
        items = sorted(obj) if isinstance(obj, (set, frozenset)) else obj
        return [_clean(v, f"{path}[{i}]", bad) for i, v in enumerate(items)]
    if hasattr(obj, "to_dict"):
        return _clean(obj.to_dict(), path, bad)
    raise TypeError(f"usmc.jsonio: cannot write {type(obj).__name__} as JSON")


def _clean_dict(d: dict) -> dict:
    out: dict = {}
    reasons: dict = {}
    for key, value in d.items():
        key = str(key.value if isinstance(key, Enum) else key)
        bad: list = []
        out[key] = _clean(value, "", bad)
        if bad:
            if len(bad) == 1 and bad[0][0] == "":
                reasons[key] = f"not finite ({bad[0][1]})"
            else:
                listed = ", ".join(f"{p} {what}" for p, what in bad[:8])
                more = f" and {len(bad) - 8} more" if len(bad) > 8 else ""
                reasons[key] = f"not finite entries (null): {listed}{more}"
    for key, reason in reasons.items():
        out.setdefault(f"{key}_reason", reason)
    return out


def strict(data: Any) -> Any:
    """``data`` as plain JSON values with non-finite floats replaced (see module docstring)."""
    # A top-level list cannot carry a reason key; the dicts inside it carry their own.
    return _clean(data, "", [])


def dumps(data: Any, indent: int | None = 2) -> str:
    """Strict JSON text of ``data`` (``allow_nan=False`` guards the conversion)."""
    return json.dumps(strict(data), indent=indent, allow_nan=False)


def loads_strict(text: str) -> Any:
    """Parse JSON refusing NaN and Infinity (the check the tests apply to every output)."""

    def refuse(token: str):
        raise ValueError(f"non-strict JSON constant {token}")

    return json.loads(text, parse_constant=refuse)
