"""Units of a model's coordinates and inputs, for tables and plot axes.

A model's ``units`` (the ``[units]`` of a model file, ``units=`` of
:meth:`usmc.models.model.Model.declare`) may name coordinates and inputs as well as
parameters; where it does not, a coordinate's kind decides: a length (x, y, z, X, Y, Z) is in m,
any other coordinate is an angle in rad; an input is a force in N when it acts on coordinates
in m only (the cart's force, a column of B(q = 0) with no angle rows), a torque in N m
otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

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
    import numpy as np  # here: the CLI's tables import these rules before any numerical library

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


# --------------------------------------------------------------------------- dimensions


@dataclass(frozen=True)
class Dims:
    """SI dimension kg^kg m^m s^s (the radian counts as 1), for the units of matrix entries.

    A coordinate in m or rad, an input in N or N m and everything derived from them (a mass
    matrix entry M_ij = Q_i / (q_j / s^2) with Q_i the generalised force of q_i) has one.
    """

    kg: int = 0
    m: int = 0
    s: int = 0

    def __add__(self, other: Dims) -> Dims:
        return Dims(self.kg + other.kg, self.m + other.m, self.s + other.s)

    def __sub__(self, other: Dims) -> Dims:
        return Dims(self.kg - other.kg, self.m - other.m, self.s - other.s)

    def text(self) -> str:
        """``kg m^2/s``, ``1/s^2``, ``N``, ``N m``; empty when dimensionless."""
        named = {Dims(1, 1, -2): "N", Dims(1, 2, -2): "N m"}
        if self in named:
            return named[self]

        def power(name: str, e: int) -> str:
            return name if e == 1 else f"{name}^{e}"

        top = [power(n, e) for n, e in (("kg", self.kg), ("m", self.m), ("s", self.s)) if e > 0]
        bottom = [power(n, -e) for n, e in (("kg", self.kg), ("m", self.m), ("s", self.s)) if e < 0]
        if not bottom:
            return " ".join(top)
        under = bottom[0] if len(bottom) == 1 else f"({' '.join(bottom)})"
        return f"{' '.join(top) or '1'}/{under}"


#: Dimensions of the units a model may give its coordinates and inputs.
UNIT_DIMS = {"m": Dims(m=1), "rad": Dims(), "N": Dims(1, 1, -2), "N m": Dims(1, 2, -2)}
SECOND = Dims(s=1)
ENERGY = Dims(1, 2, -2)


def dims(unit: Optional[str]) -> Optional[Dims]:
    """The dimension of a unit of :data:`UNIT_DIMS` (``m/s`` too), None for any other unit."""
    if unit is None:
        return None
    unit = unit.strip()
    if unit.endswith("/s") and unit[:-2] in UNIT_DIMS:
        return UNIT_DIMS[unit[:-2]] - SECOND
    return UNIT_DIMS.get(unit)


def entry_units(rows: Sequence[Optional[Dims]], cols: Sequence[Optional[Dims]], shift: Dims = Dims()) -> list:
    """Unit text of entry (i, j) of a matrix mapping column quantities to row quantities: rows_i - cols_j + shift."""
    return [["" if r is None or c is None else (r - c + shift).text() for c in cols] for r in rows]


def generalised_force(d: Optional[Dims]) -> Optional[Dims]:
    """Generalised force Q_i = energy / q_i of a coordinate (N for a length, N m for an angle)."""
    return None if d is None else ENERGY - d


def rate_unit(unit: str) -> str:
    """Unit of the time derivative: ``m`` -> ``m/s``, ``m/s`` -> ``m/s^2``."""
    if not unit:
        return ""
    return unit + "^2" if unit.endswith("/s") else unit + "/s"


def per(numerator: str, denominator: str) -> str:
    """A gain's unit ``N/m``, ``N s/rad`` (a rate ``rad/s`` in the denominator moves s up)."""
    if not numerator or not denominator:
        return ""
    if denominator.endswith("/s"):
        return f"{numerator} s/{denominator[:-2]}"
    return f"{numerator}/{denominator}"


def gain_units(model, state: Sequence[str]) -> dict:
    """Units of the gains' entries: ``Kd`` (n x n, generalised force of q_i per rate of q_j) and
    ``K`` (m x 2n, input per state, for K_lqr and K_linearized; ``state`` names its columns)."""
    units = units_of(model)
    q = [dims(units.get(n)) for n in model.coordinates]
    kd = entry_units([generalised_force(x) for x in q], q, SECOND)
    return {"Kd": kd, "K": [[per(units.get(u, ""), units.get(c, "")) for c in state] for u in model.inputs]}
