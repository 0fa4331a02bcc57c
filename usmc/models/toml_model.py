"""TOML model files (docs/model-file.md): parsed with the restricted expression parser, never executed.

Every error is one line ``FILE: KEY: [position P: ]what is wrong`` raised as
:class:`~usmc.errors.ModelError`.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import casadi as ca

from usmc.errors import ExpressionError, ModelError
from usmc.models.expr import parse_expression
from usmc.models.model import Model, Symbols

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


def load_model_toml(path) -> Model:
    """Load and derive a model from a TOML file.

    Raises
    ------
    ModelError
        With file, key and position for syntax errors, unknown names, disallowed calls,
        wrong matrix shapes, missing keys and non-numeric parameters.
    """
    path = Path(path)
    label = str(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ModelError(f"{label}: cannot read model file ({err.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ModelError(f"{label}: TOML syntax error: {err}") from None
    return model_from_dict(data, label)


def model_from_dict(data: dict, label: str = "<model>") -> Model:
    """Build a model from the parsed TOML table (see :func:`load_model_toml`)."""

    def fail(key: str, message: str):
        raise ModelError(f"{label}: {key}: {message}")

    def need(table: dict, key: str, prefix: str = ""):
        if key not in table:
            raise ModelError(f"{label}: missing key '{prefix}{key}'")
        return table[key]

    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        fail(unknown[0], f"unknown key (allowed: {', '.join(sorted(_TOP_KEYS))})")
    name = need(data, "name")
    if not isinstance(name, str) or not name:
        fail("name", "must be a non-empty string")
    coords = need(data, "coordinates")
    if not isinstance(coords, list) or not coords or not all(isinstance(c, str) for c in coords):
        fail("coordinates", "must be a non-empty list of names")
    params = data.get("parameters", {})
    if not isinstance(params, dict):
        fail("parameters", "must be a table of name = number")
    for key, value in params.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail(f"parameters.{key}", f"must be a number, got {value!r}")
    inputs = need(data, "inputs")
    if not isinstance(inputs, dict):
        fail("inputs", "must be a table with 'names' and 'map'")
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
    energy = need(data, "energy")
    if not isinstance(energy, dict):
        fail("energy", "must be a table with 'kinetic' and 'potential'")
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
        Cd = _matrix(need(damping, "matrix", "damping."), n, n, "damping.matrix", f"{n} x {n}", expr, fail)
    rates = {}
    for coord in eliminated:
        key = coord + "_dot"
        rates[coord] = expr(f"nonholonomic.{key}", need(nh, key, "nonholonomic."))
    extra = sorted(set(nh) - {"eliminate"} - {c + "_dot" for c in eliminated})
    if extra:
        fail(f"nonholonomic.{extra[0]}", "is not the rate of an eliminated coordinate")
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
            description=str(data.get("description", "")),
            reference=str(data.get("reference", label)),
        )
    except ModelError as err:
        raise ModelError(f"{label}: {err}") from None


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
