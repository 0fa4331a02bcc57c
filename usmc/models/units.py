"""Units of a model's coordinates and inputs, for tables and plot axes.

A model's ``units`` (the ``[units]`` of a model file, ``units=`` of
:meth:`usmc.models.model.Model.declare`) may name coordinates and inputs as well as
parameters; where it does not, a coordinate's kind decides: a length (x, y, z, X, Y, Z) is in m,
any other coordinate is an angle in rad; an input is a force in N when it acts on coordinates
in m only (the cart's force, a column of B(q = 0) with no angle rows), a torque in N m
otherwise.
"""

from __future__ import annotations

import numpy as np

#: Coordinate names that are lengths (every other coordinate is an angle).
LENGTH_COORDINATES = frozenset({"x", "y", "z", "X", "Y", "Z"})


def coordinate_unit(model, name: str) -> str:
    """Unit of a coordinate (or an eliminated one): the model's ``units`` entry, else m or rad."""
    units = getattr(model, "units", None) or {}
    if name in units:
        return str(units[name])
    return "m" if name in LENGTH_COORDINATES else "rad"


def input_unit(model, name: str) -> str:
    """Unit of an input: the model's ``units`` entry, else N when it acts on coordinates in m
    only, else N m."""
    units = getattr(model, "units", None) or {}
    if name in units:
        return str(units[name])
    try:
        f = model.dynamics.functions["B"]
        B = np.array(f(q=np.zeros(model.n), p=model.p_vector())["B"], dtype=float).reshape(model.n, model.m)
        j = list(model.inputs).index(name)
        rows = {model.coordinates[i] for i in range(model.n) if abs(B[i, j]) > 1e-14}
    except (RuntimeError, ValueError, KeyError, AttributeError):
        rows = set()
    return "N" if rows and all(coordinate_unit(model, c) == "m" for c in rows) else "N m"


def units_of(model) -> dict:
    """Unit of every coordinate, rate (unit/s), eliminated coordinate and input of a model."""
    out: dict = {}
    for c in list(model.coordinates) + list(model.eliminated):
        unit = coordinate_unit(model, c)
        out[c], out[c + "_dot"] = unit, f"{unit}/s"
    for name in model.inputs:
        out[name] = input_unit(model, name)
    return out
