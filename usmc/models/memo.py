"""Results that depend only on a model's equations, kept in the user cache folder by content hash.

The verification figures (:func:`usmc.models.verify.verify`) and the controllability audit
(:func:`usmc.models.accessibility.audit`) are deterministic (seeded samples, fixed tolerances):
the same equations, parameters and code give the same numbers.  They are stored as strict JSON
in the ``results`` folder of :mod:`usmc.cache` under a key that hashes

* the model's names and the printed form of its equations (M, C, G, B, Cd, the kinetic and
  potential energy, the constraint rates, the power residual of C): a changed model (another
  C, another parameter default) has another key;
* the source of the modules that compute the result and the versions of CasADi and numpy: a
  changed algorithm or tolerance never reads an old entry;
* the call's own arguments (parameters, operating point, depth, samples, seed).

A missing, unreadable or foreign entry is recomputed; a read-only cache folder only costs the
time.  ``USMC_RESULT_CACHE=0`` turns the cache off.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import math
import os
from functools import lru_cache
from typing import Any, Callable

import casadi as ca
import numpy as np

#: Bumped when the stored data of any kind changes form.
FORMAT = 1
KIND = "results"


def enabled() -> bool:
    """False when ``USMC_RESULT_CACHE`` is ``0`` (the results are then always computed)."""
    return os.environ.get("USMC_RESULT_CACHE", "1") != "0"


@lru_cache(maxsize=None)
def code_digest(*modules: str) -> str:
    """Hash of the source files of the named modules (with the CasADi and numpy versions)."""
    h = hashlib.sha256(f"{getattr(ca, '__version__', '')} {np.__version__} {FORMAT}".encode())
    for name in modules:
        spec = importlib.util.find_spec(name)
        origin = spec.origin if spec is not None else None
        h.update(name.encode())
        if origin and os.path.isfile(origin):
            with open(origin, "rb") as fh:
                h.update(fh.read())
    return h.hexdigest()


def model_digest(model) -> str:
    """Hash of a model's names, parameter defaults and equations (module docstring)."""
    d = model.dynamics
    h = hashlib.sha256(model.name.encode())
    for names in (model.coordinates, model.inputs, model.parameters, model.eliminated):
        h.update(("\0" + " ".join(names)).encode())
    h.update(np.asarray(model.p_vector(), float).tobytes())
    parts = [d.M, d.C, d.G, d.B, d.Cd, d.energy, d.qe_rates, model.kinetic, model.potential]
    parts += [model.input_map, model.damping, ca.SX(model.eliminated_rates)]
    for part in parts:
        h.update(b"\n")
        h.update(str(ca.SX(part)).encode())
    h.update(repr((bool(d.power_neutral), float(d.power_residual))).encode())
    return h.hexdigest()


def key(kind: str, model, modules: tuple, **arguments: Any) -> str:
    """The cache key of one result: the model, the code in ``modules`` and the call's arguments."""
    text = json.dumps(arguments, sort_keys=True, default=_plain)
    h = hashlib.sha256(f"{kind}\n{model_digest(model)}\n{code_digest(*modules)}\n{text}".encode())
    return h.hexdigest()[:40]


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not a plain value: {value!r}")


def recall(kind: str, name: str) -> dict | None:
    """The stored data of key ``name``, or None (absent, unreadable, or the cache is off)."""
    if not enabled():
        return None
    from usmc.cache import cache_folder

    path = cache_folder(KIND) / f"{kind}-{name}.json"
    try:
        data = json.loads(path.read_text(), parse_constant=_refuse)
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("key") != name:
        return None
    value = data.get("value")
    return value if isinstance(value, dict) else None


def _refuse(constant: str):
    raise ValueError(f"{constant} in a cache entry")


def remember(kind: str, name: str, value: dict) -> None:
    """Store ``value`` (strict JSON: not stored when it holds NaN or infinity) atomically."""
    if not enabled() or not _finite(value):
        return
    from usmc import cache

    try:
        text = json.dumps({"key": name, "value": value}, allow_nan=False)
    except (ValueError, TypeError):
        return
    cache.store(KIND, f"{kind}-{name}.json", text)


def _finite(value) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(_finite(v) for v in value)
    return True


def cached(kind: str, name: str, compute: Callable[[], Any], dump: Callable, load: Callable):
    """``load(stored)`` when ``name`` is stored, else ``compute()`` (stored as ``dump(result)``)."""
    stored = recall(kind, name)
    if stored is not None:
        try:
            return load(stored)
        except (KeyError, TypeError, ValueError):
            pass  # an entry of another form: computed again and overwritten
    result = compute()
    remember(kind, name, dump(result))
    return result
