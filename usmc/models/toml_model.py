"""TOML model files (docs/model-file.md): parsed with the restricted expression parser, never executed.

Every error is one line ``FILE: KEY: [position P: ]what is wrong`` raised as
:class:`~usmc.errors.ModelError`.

``[parameters]`` holds ``name = number`` (finite, SI units) and an optional
``positive = ["m", "l", ...]``: the parameters whose values (defaults and every override,
from a design's ``[parameters]`` or the command line) must be positive.  ``positive`` is
therefore not a parameter name.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import NoReturn

import casadi as ca
import numpy as np

from usmc.errors import ExpressionError, ModelError
from usmc.models.expr import parse_expression
from usmc.models.model import Model, Symbols
from usmc.models.signature import ModelSignature

_TOP_KEYS = {
    "name",
    "coordinates",
    "parameters",
    "definitions",
    "energy",
    "inputs",
    "damping",
    "nonholonomic",
    "description",
    "reference",
    "units",
}


def _read(path) -> tuple[dict, str]:
    path = Path(path)
    label = str(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ModelError(f"{label}: cannot read model file ({err.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ModelError(f"{label}: not UTF-8 text (byte {err.start}; expected a UTF-8 TOML file)") from None
    try:
        return tomllib.loads(text), label
    except tomllib.TOMLDecodeError as err:
        raise ModelError(f"{label}: TOML syntax error: {err}") from None


def load_model_toml(path) -> Model:
    """Load and derive a model from a TOML file.

    Raises
    ------
    ModelError
        With file, key and position for syntax errors, unknown names, disallowed calls,
        wrong matrix shapes, missing keys and non-numeric parameters.
    """
    data, label = _read(path)
    return model_from_dict(data, label)


def toml_signature(path) -> ModelSignature:
    """The names of a TOML model (coordinates, inputs, parameters, definitions) without deriving it.

    Raises
    ------
    ModelError
        As :func:`load_model_toml` for the tables it reads (everything but the energies,
        the input map and the damping).
    """
    data, label = _read(path)
    s, positive, _ = _declaration(data, label)
    return ModelSignature.of(data["name"], s, positive)


def _declaration(data, label: str):
    """Symbols (with definitions), the positive parameters and the expression helper of a model table."""

    def fail(key: str, message: str) -> NoReturn:
        raise ModelError(f"{label}: {key}: {message}")

    def need(table: dict, key: str, prefix: str = ""):
        if key not in table:
            raise ModelError(f"{label}: missing key '{prefix}{key}'")
        return table[key]

    if not isinstance(data, dict):
        raise ModelError(f"{label}: must be a TOML table")
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        fail(unknown[0], f"unknown key (allowed: {', '.join(sorted(_TOP_KEYS))})")
    name = need(data, "name")
    if not isinstance(name, str) or not name:
        fail("name", "must be a non-empty string")
    for key in ("description", "reference"):
        if key in data and not isinstance(data[key], str):
            fail(key, f"must be a string, got {type(data[key]).__name__}")
    units = data.get("units", {})
    if not isinstance(units, dict) or not all(isinstance(v, str) for v in units.values()):
        fail("units", 'must be a table of name = "unit" (for example m = "kg", r = "m")')
    coords = need(data, "coordinates")
    if not isinstance(coords, list) or not coords or not all(isinstance(c, str) for c in coords):
        fail("coordinates", "must be a non-empty list of names")
    params, positive = _parameters(data.get("parameters", {}), fail)
    inputs = need(data, "inputs")
    if not isinstance(inputs, dict):
        fail("inputs", "must be a table with 'names' and 'map'")
    bad = sorted(set(inputs) - {"names", "map", "limits"})
    if bad:
        fail(f"inputs.{bad[0]}", "unknown key (allowed: limits, map, names)")
    input_names = need(inputs, "names", "inputs.")
    if not isinstance(input_names, list) or not all(isinstance(c, str) for c in input_names):
        fail("inputs.names", "must be a list of names")
    nh = data.get("nonholonomic", {})
    if not isinstance(nh, dict):
        fail("nonholonomic", "must be a table")
    eliminated = nh.get("eliminate", [])
    if not isinstance(eliminated, list) or not all(isinstance(c, str) for c in eliminated):
        fail("nonholonomic.eliminate", "must be a list of names")
    try:
        s = Symbols(coords, params, input_names, eliminated)
    except ModelError as err:
        raise ModelError(f"{label}: {err}") from None
    named = [*params, *coords, *eliminated, *input_names]
    for key in units:
        if key not in named:
            fail(f"units.{key}", f"is not a parameter, coordinate or input (has: {', '.join(named)})")
    for key in positive:
        if key not in params:
            fail("parameters.positive", f"{key!r} is not a parameter (has: {', '.join(params) or 'none'})")
        if params[key] <= 0:
            fail(f"parameters.{key}", f"is {params[key]!r} (expected a positive number: it is listed in positive)")

    def expr(key: str, text, names=None):
        try:
            return parse_expression(text, s.names() if names is None else names)
        except ExpressionError as err:
            fail(key, f"position {err.position}: {err.message}")

    definitions = data.get("definitions", {})
    if not isinstance(definitions, dict):
        fail("definitions", "must be a table of name = expression")
    for key, text in definitions.items():
        value = expr(f"definitions.{key}", text)
        try:
            s.define(key, value)
        except ModelError as err:
            fail(f"definitions.{key}", str(err))
    return s, positive, expr


def _parameters(params, fail) -> tuple[dict, tuple[str, ...]]:
    """``[parameters]``: name = finite number, plus the optional ``positive = ["m", ...]`` list."""
    if not isinstance(params, dict):
        fail("parameters", "must be a table of name = number")
    positive = params.get("positive", [])
    if not isinstance(positive, list) or not all(isinstance(c, str) for c in positive):
        fail("parameters.positive", "must be a list of parameter names")
    values = {}
    for key, value in params.items():
        if key == "positive":
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail(f"parameters.{key}", f"must be a number, got {value!r}")
        if not math.isfinite(value):
            fail(f"parameters.{key}", f"is {value!r} (expected a finite number)")
        values[key] = float(value)
    return values, tuple(positive)


def model_from_dict(data: dict, label: str = "<model>") -> Model:
    """Build a model from the parsed TOML table (see :func:`load_model_toml`)."""

    def fail(key: str, message: str) -> NoReturn:
        raise ModelError(f"{label}: {key}: {message}")

    def need(table: dict, key: str, prefix: str = ""):
        if key not in table:
            raise ModelError(f"{label}: missing key '{prefix}{key}'")
        return table[key]

    s, positive, expr = _declaration(data, label)
    coords, input_names, eliminated = s.coordinates, s.inputs, s.eliminated
    inputs = data["inputs"]
    nh = data.get("nonholonomic", {})
    name = data["name"]
    energy = need(data, "energy")
    if not isinstance(energy, dict):
        fail("energy", "must be a table with 'kinetic' and 'potential'")
    bad = sorted(set(energy) - {"kinetic", "potential"})
    if bad:
        fail(f"energy.{bad[0]}", "unknown key (allowed: kinetic, potential)")
    no_inputs = {k: v for k, v in s.names().items() if k not in s.inputs}
    T = expr("energy.kinetic", need(energy, "kinetic", "energy."), no_inputs)
    V = expr("energy.potential", need(energy, "potential", "energy."), no_inputs)
    n, m = len(coords), len(input_names)
    B = _matrix(need(inputs, "map", "inputs."), n, m, "inputs.map", f"{n} coordinates x {m} inputs", expr, fail)
    damping = data.get("damping")
    Cd = None
    if damping is not None:
        if not isinstance(damping, dict):
            fail("damping", "must be a table with 'matrix'")
        if set(damping) - {"matrix"}:
            fail(f"damping.{sorted(set(damping) - {'matrix'})[0]}", "unknown key (allowed: matrix)")
        Cd = _matrix(need(damping, "matrix", "damping."), n, n, "damping.matrix", f"{n} x {n}", expr, fail)
    rates = {}
    for coord in eliminated:
        key = coord + "_dot"
        rates[coord] = expr(f"nonholonomic.{key}", need(nh, key, "nonholonomic."))
    extra = sorted(set(nh) - {"eliminate"} - {c + "_dot" for c in eliminated})
    if extra:
        fail(f"nonholonomic.{extra[0]}", "is not the rate of an eliminated coordinate")
    checked = [("energy.kinetic", T), ("energy.potential", V)]
    checked += [(f"inputs.map[{i}][{j}]", B[i, j]) for i in range(n) for j in range(m)]
    if Cd is not None:
        checked += [(f"damping.matrix[{i}][{j}]", Cd[i, j]) for i in range(n) for j in range(n)]
    checked += [(f"nonholonomic.{c}_dot", rates[c]) for c in eliminated]
    _require_finite(checked, s, fail)
    try:
        return Model.declare(
            name,
            s,
            T,
            V,
            B,
            damping=Cd,
            eliminated_rates=rates,
            units=dict(data.get("units", {})),
            positive=positive,
            input_limits=_limits(inputs, input_names, fail),
            description=str(data.get("description", "")),
            reference=str(data.get("reference", label)),
        )
    except ModelError as err:
        raise ModelError(f"{label}: {err}") from None


#: Seed and count of the states (besides rest) at which a model file's expressions must be finite.
FINITE_SEED = 7
FINITE_STATES = 8


def _require_finite(entries, s, fail) -> None:
    """Every expression finite at rest and at :data:`FINITE_STATES` seeded states, default parameters.

    ``(g - g)/(g - g)`` is not folded by the parser (g is a parameter), yet is NaN everywhere: a
    model whose energy is not a number would otherwise fail only later, as a failed integration.
    """
    args = [ca.vertcat(s.q, s.qe), ca.vertcat(s.q_dot, s.qe_dot), s.p]
    fn = ca.Function("finite", args, [ca.vertcat(*[ca.SX(e) for _, e in entries])])
    p0 = np.array(list(s.parameters.values()), float)
    names = [*s.coordinates, *s.eliminated]
    n = len(names)
    rng = np.random.default_rng(FINITE_SEED)
    states = [np.zeros(2 * n)] + [np.r_[rng.uniform(-1.5, 1.5, n), rng.uniform(-2, 2, n)] for _ in range(FINITE_STATES)]
    for x in states:
        with np.errstate(all="ignore"):
            values = np.array(fn(x[:n], x[n:], p0), float).ravel()
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            key = entries[int(bad[0])][0]
            at = ", ".join(f"{c}={v:.4g}" for c, v in zip([*names, *(c + "_dot" for c in names)], x))
            fail(key, f"is {values[bad[0]]:g} at {at} with the default parameters (expected a finite value)")


def _matrix(rows, n, m, key, shape_text, expr, fail) -> ca.SX:
    if not isinstance(rows, list) or len(rows) != n or any(not isinstance(r, list) or len(r) != m for r in rows):
        got = f"{len(rows)} rows" if isinstance(rows, list) else type(rows).__name__
        if isinstance(rows, list):
            widths = sorted({len(r) if isinstance(r, list) else 0 for r in rows})
            got += f" of {'/'.join(map(str, widths))} columns"
        fail(key, f"must be {n} x {m} ({shape_text}), got {got}")
    out = ca.SX(n, m)
    for i, row in enumerate(rows):
        for j, text in enumerate(row):
            out[i, j] = expr(f"{key}[{i}][{j}]", text)
    return out


def _limits(inputs: dict, names, fail) -> dict:
    """``[inputs] limits``: one positive number per input (|u_i| the actuator can deliver)."""
    if "limits" not in inputs:
        return {}
    values = inputs["limits"]
    if not isinstance(values, list) or len(values) != len(names):
        fail("inputs.limits", f"must be a list of {len(names)} numbers, one per input")
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < float(v) < float("inf")):
            fail(f"inputs.limits[{i}]", f"is {v!r} (expected a positive finite number)")
    return {name: float(v) for name, v in zip(names, values)}
