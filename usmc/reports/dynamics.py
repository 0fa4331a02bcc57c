"""Readable M, C, G, B of a model, cached per model, and the machine-readable appendix.

:func:`readable_dynamics` converts the model's SX matrices to sympy, simplifies every entry
(:func:`usmc.models.symbolic.simplify`: deterministic, bounded by size) and typesets it
(:func:`usmc.reports.typstmath.expression_typst`).  Besides the matrices it gives the Coriolis
vector C(q, q_dot) q_dot grouped by products of rates (the form an engineer reads when the
entries of C are long), the holonomic definitions and the rolling constraints.

The result depends on the model's equations only, so it is cached in the user cache folder
(the ``expressions`` entries of :mod:`usmc.cache`) under a hash of the serialised M, C, G, B,
Cd, constraints and definitions; a cache that cannot be read or written is ignored.
:func:`appendix_json` is the ``dynamics.json`` written next to a report.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from importlib.metadata import version

import casadi as ca

from usmc import cache
from usmc.reports.typstmath import Expression, expression_typst, symbol_typst

#: Bumped whenever the simplification or the typesetting changes what is cached.
CACHE_VERSION = 7


@dataclass(frozen=True)
class MatrixData:
    """A readable symbolic matrix ``name`` (``"M"``, ``"C"``, ...): its entries row-major, and
    whether entry (i, j) reads the same as (j, i) for every pair."""

    name: str
    entries: tuple
    symmetric: bool = False

    @property
    def shape(self) -> tuple[int, int]:
        return (len(self.entries), len(self.entries[0]) if self.entries else 0)


@dataclass(frozen=True)
class Equation:
    """``lhs = rhs`` with a Typst math left side and a readable right side."""

    lhs: str
    rhs: Expression
    note: str = ""
    name: str = ""


@dataclass(frozen=True)
class ReadableDynamics:
    """Readable equations of motion of one model: ``M``, ``C``, ``G``, ``B`` (``Cd`` with
    damping), the vector C q_dot grouped by products of rates, the holonomic substitutions,
    the rates of the eliminated coordinates, and the cache key (:func:`model_key`)."""

    matrices: dict
    coriolis: MatrixData
    definitions: tuple
    constraints: tuple
    key: str


# --------------------------------------------------------------------------- conversion


class _Readable:
    """Typesets the simplified entries of one model (:class:`usmc.models.symbolic.ModelExpressions`)."""

    def __init__(self, model):
        from usmc.models.symbolic import ModelExpressions

        self.sympy = ModelExpressions(model)
        self.names = {sym: symbol_typst(n) for n, sym in self.sympy.symbols.items()}

    def entry(self, sx, fold: bool = True) -> Expression:
        result = self.sympy.simplified(sx, fold)
        return expression_typst(result.expr, self.names, result.status)

    def velocity_grouped(self, sx) -> Expression:
        """An entry linear or quadratic in the rates, as sum over rate products of q-coefficients."""
        result = self.sympy.rate_grouped(sx)
        return expression_typst(result.expr, self.names, result.status)

    def matrix(self, name: str, sx) -> MatrixData:
        rows, cols = sx.shape
        entries = tuple(tuple(self.entry(sx[i, j]) for j in range(cols)) for i in range(rows))
        symmetric = (
            rows == cols
            and rows > 1
            and all(entries[i][j].text == entries[j][i].text for i in range(rows) for j in range(i))
        )
        return MatrixData(name, entries, symmetric)


def _compute(model, key: str) -> ReadableDynamics:
    d = model.dynamics
    r = _Readable(model)
    matrices = {"M": r.matrix("M", d.M), "C": r.matrix("C", d.C), "G": r.matrix("G", d.G), "B": r.matrix("B", d.B)}
    if not all(ca.SX(d.Cd)[i, j].is_zero() for i in range(model.n) for j in range(model.n)):
        matrices["Cd"] = r.matrix("Cd", d.Cd)
    cq = ca.mtimes(d.C, model.symbols.q_dot)
    coriolis = MatrixData("Cqdot", tuple((r.velocity_grouped(cq[i]),) for i in range(model.n)))
    definitions = tuple(
        Equation(
            symbol_typst(sym.name), r.entry(model.symbols.definitions[sym.name], fold=False), "holonomic", sym.name
        )
        for sym, _ in r.sympy.definitions
    )
    constraints = tuple(
        Equation(symbol_typst(c + "_dot"), r.entry(model.eliminated_rates[k]), "rolling constraint", c + "_dot")
        for k, c in enumerate(model.eliminated)
    )
    return ReadableDynamics(matrices, coriolis, definitions, constraints, key)


# --------------------------------------------------------------------------- cache


def model_key(model) -> str:
    """Hash of the model's serialised equations (M, C, G, B, Cd, constraints, definitions) and
    of sympy's version (read from its package metadata: a cached report imports no sympy)."""
    d = model.dynamics
    parts = [d.M, d.C, d.G, d.B, d.Cd, ca.SX(model.eliminated_rates), *model.symbols.definitions.values()]
    names = [*model.state, *model.eliminated, *model.parameters, *model.inputs, *model.symbols.definitions]
    return cache.key(
        f"usmc-readable-{CACHE_VERSION}-sympy-{version('sympy')}", " ".join(names), *(str(ca.SX(p)) for p in parts)
    )


def from_dict(data: dict) -> ReadableDynamics:
    """The inverse of ``dataclasses.asdict`` of a :class:`ReadableDynamics` (the cache file)."""

    def matrix(m: dict) -> MatrixData:
        return MatrixData(m["name"], tuple(tuple(Expression(**e) for e in row) for row in m["entries"]), m["symmetric"])

    def equation(e: dict) -> Equation:
        return Equation(e["lhs"], Expression(**e["rhs"]), e["note"], e.get("name", ""))

    return ReadableDynamics(
        {k: matrix(v) for k, v in data["matrices"].items()},
        matrix(data["coriolis"]),
        tuple(map(equation, data["definitions"])),
        tuple(map(equation, data["constraints"])),
        data["key"],
    )


def readable_dynamics(model, use_cache: bool = True) -> ReadableDynamics:
    """Readable M, C, G, B (Cd), C q_dot, definitions and constraints of a model (cached).

    Parameters
    ----------
    model : Model
    use_cache : bool
        Read and write the ``expressions`` entries of the user cache (:mod:`usmc.cache`).
    """
    key = model_key(model)
    name = f"{key}.json"
    if use_cache:
        raw = cache.load("expressions", name)
        if raw is not None:
            try:
                data = json.loads(raw)
                if data.get("key") == key:
                    return from_dict(data)
            except (ValueError, KeyError, TypeError):
                pass  # a damaged entry: computed again and replaced
    readable = _compute(model, key)
    if use_cache:
        cache.store("expressions", name, json.dumps(asdict(readable)))
    return readable


# --------------------------------------------------------------------------- appendix


def appendix_json(model, readable: ReadableDynamics) -> dict:
    """The ``dynamics.json`` appendix: every entry in plain sympy syntax, in LaTeX and in Typst math.

    Keys: ``model``, ``coordinates``, ``rates``, ``inputs``, ``parameters`` (name -> value),
    ``equation`` (the form of the equations of motion), ``matrices`` (name -> rows of
    ``{"text", "latex", "typst", "size", "status"}``), ``coriolis`` (C q_dot, one entry per coordinate),
    ``definitions`` and ``constraints`` (name -> entry).
    """

    def entry(e: Expression) -> dict:
        return {"text": e.text, "latex": e.latex, "typst": e.typst, "size": e.size, "status": e.status}

    return {
        "model": model.name,
        "coordinates": list(model.coordinates),
        "rates": [c + "_dot" for c in model.coordinates],
        "inputs": list(model.inputs),
        "parameters": {k: float(v) for k, v in zip(model.parameters, model.p_vector())},
        "equation": "M(q) q_ddot + C(q, q_dot) q_dot + G(q) + Cd q_dot = B(q) u",
        "c_choice": model.c_choice,
        "matrices": {k: [[entry(e) for e in row] for row in m.entries] for k, m in readable.matrices.items()},
        "coriolis": [entry(row[0]) for row in readable.coriolis.entries],
        "definitions": {eq.name: entry(eq.rhs) for eq in readable.definitions},
        "constraints": {eq.name: entry(eq.rhs) for eq in readable.constraints},
    }
