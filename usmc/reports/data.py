"""Collect everything a report shows, as plain data.

:func:`collect` runs the pipeline once for a design: verification, linearisation and the
controllability audit at the design's operating point, synthesis, and simulation of the USMC
law and its baselines; it converts M, C, G, B (and Cd, the rolling constraints and the
holonomic definitions) into readable expressions.  The result, :class:`ReportData`, holds
numbers, strings, numpy arrays and small frozen dataclasses of those: no CasADi or sympy
object, no Model or Design, so that figures and the PDF can be made (and tested) from it
alone.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np
import sympy as sp

from usmc.reports.expressions import Deadline, simplify_guarded, sx_to_sympy, tree_size
from usmc.reports.latex import Expression, expression_latex, symbol_latex

#: Seconds for simplifying all expressions of one report (M and C take most of it).
SIMPLIFY_SECONDS = 15.0
#: Seconds for one entry.
SIMPLIFY_PER_ENTRY = 4.0
#: Largest number of states for which the audit goes to depth 4 when depth 3 is not enough.
AUDIT_DEPTH4_MAX_STATES = 10


@dataclass(frozen=True)
class ParameterRow:
    """A model parameter: name, LaTeX symbol, plant value, unit, and the controller's belief."""

    name: str
    latex: str
    value: float
    unit: str
    controller_value: float | None = None


@dataclass(frozen=True)
class MatrixData:
    """A readable symbolic matrix.

    Attributes
    ----------
    name : str
        ``"M"``, ``"C"``, ...
    entries : tuple of tuple of Expression
        Row-major.
    symmetric : bool
        Whether entry (i, j) reads the same as (j, i) for every pair.
    """

    name: str
    entries: tuple
    symmetric: bool = False

    @property
    def shape(self) -> tuple[int, int]:
        return (len(self.entries), len(self.entries[0]) if self.entries else 0)


@dataclass(frozen=True)
class Equation:
    """``lhs = rhs`` with a LaTeX left side and a readable right side."""

    lhs: str
    rhs: Expression
    note: str = ""


@dataclass(frozen=True)
class CheckRow:
    """One verification check (see :mod:`usmc.models.verify`)."""

    name: str
    passed: bool
    value: float
    tolerance: float
    detail: str = ""


@dataclass(frozen=True)
class LinearData:
    """Linearisation and controllability audit at the operating point.

    Attributes
    ----------
    state, inputs : tuple of str
    operating_point : dict name -> float
        The named values of the point (others are 0).
    A : (2n, 2n) array;  B : (2n, m) array
    open_loop_eigenvalues : (2n,) complex array
    acceleration_residual : float
        max |q_ddot| at the point (0 at an equilibrium).
    controllability_rank : int
    uncontrollable_modes : tuple of dict
    accessibility_rank, generic_rank, depth : int
    brackets : tuple of str
        Hall words spanning the accessibility distribution at the point.
    verdict : str
    """

    state: tuple
    inputs: tuple
    operating_point: dict
    A: np.ndarray
    B: np.ndarray
    open_loop_eigenvalues: np.ndarray
    acceleration_residual: float
    controllability_rank: int
    uncontrollable_modes: tuple
    accessibility_rank: int
    generic_rank: int
    depth: int
    brackets: tuple
    verdict: str
    audit_state: tuple = ()


@dataclass(frozen=True)
class SeriesData:
    """Time series of one closed-loop run.

    Attributes
    ----------
    controller : str
    t : (N,) array [s]
    q, q_dot, desired : (N, n) arrays
    u : (N, m) array
    V : (N,) array (nan for baselines)
    qe : (N, ne) array; qe_names : tuple of str
    path : (N, 2) array or (N, 0)
        Desired planar position: the navigation path, or the reference's own path (the
        rolling constraints integrated along the desired coordinates); see ``path_label``.
    verdict, t_diverged, reason
    initial : dict
        The initial state the design names (others are 0).
    """

    controller: str
    t: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    desired: np.ndarray
    u: np.ndarray
    V: np.ndarray
    qe: np.ndarray
    qe_names: tuple
    path: np.ndarray
    path_label: str
    verdict: str
    t_diverged: float | None
    reason: str = ""
    initial: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ComparisonRow:
    """Figures of one controller's run, or why it was not run (``skipped``)."""

    controller: str
    verdict: str
    t_diverged: float | None = None
    reason: str = ""
    max_abs: dict = field(default_factory=dict)
    rms_error: dict = field(default_factory=dict)
    peak_input: dict = field(default_factory=dict)
    V_final: float | None = None
    mean_position_error: float | None = None
    skipped: str = ""


@dataclass(frozen=True)
class ReportData:
    """Everything a report shows (plain data; see the module docstring).

    Attributes
    ----------
    design, design_source, design_description, thesis : str
    model, model_description, model_reference, c_choice : str
    coordinates, inputs, eliminated, tracked, free : tuple of str
    free_reference : str
    units : dict name -> str
        Units of coordinates, rates and inputs (parameters carry theirs in ``parameters``).
    latex_names : dict name -> str
        Mathtext symbol of every coordinate, rate, input, eliminated coordinate and parameter.
    parameters : tuple of ParameterRow
    definitions : tuple of Equation
        Holonomic substitutions (the Segbot's phi).
    constraints : tuple of Equation
        Rates of the eliminated coordinates (rolling constraints).
    matrices : dict name -> MatrixData
        ``M``, ``C``, ``G``, ``B`` and, when the model has damping, ``Cd``.
    checks : tuple of CheckRow
    linear : LinearData
    gains : dict
        The ``gains.json`` data (keys in docs/design-file.md), JSON-plain.
    gains_origin : str
        ``"explicit"`` or ``"matched"``.
    match_target : str
        What the gains were matched to: ``"LQR (Q, R)"``, ``"LQR (Bryson's rule)"``, ``"given K"``
        ('' for explicit gains).
    simulation : SeriesData or None
        The USMC run.
    comparison : tuple of ComparisonRow
    timings : dict step -> seconds
    """

    design: str
    design_source: str
    design_description: str
    thesis: str
    model: str
    model_description: str
    model_reference: str
    c_choice: str
    coordinates: tuple
    inputs: tuple
    eliminated: tuple
    tracked: tuple
    free: tuple
    free_reference: str
    units: dict
    latex_names: dict
    parameters: tuple
    definitions: tuple
    constraints: tuple
    matrices: dict
    checks: tuple
    linear: LinearData
    gains: dict
    gains_origin: str
    match_target: str
    simulation: SeriesData | None
    comparison: tuple
    timings: dict = field(default_factory=dict)

    @property
    def all_checks_passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def planar(self) -> bool:
        """Whether the model moves in the plane with eliminated X, Y (an XY path exists)."""
        return {"X", "Y"} <= set(self.eliminated)


# --------------------------------------------------------------------------- units

_LENGTH_COORDINATES = {"x", "y", "z", "X", "Y", "Z"}


def coordinate_unit(model, name: str) -> str:
    """Unit of a coordinate: the model's ``units`` entry if any, else m for x/y/z, rad otherwise."""
    if name in model.units:
        return model.units[name]
    return "m" if name in _LENGTH_COORDINATES else "rad"


def input_unit(model, name: str) -> str:
    """Unit of an input: the model's ``units`` entry if any, else N for an input acting on a
    length coordinate alone (the cart's force), N m otherwise."""
    if name in model.units:
        return model.units[name]
    try:
        B = np.array(
            ca.Function("B", [model.symbols.q, model.symbols.p], [model.dynamics.B])(
                np.zeros(model.n), model.p_vector()
            )
        )
        j = model.inputs.index(name)
        rows = {model.coordinates[i] for i in range(model.n) if abs(B[i, j]) > 1e-14}
    except (RuntimeError, ValueError):
        rows = set()
    return "N" if rows and rows <= _LENGTH_COORDINATES else "N m"


def _units(model) -> dict:
    out = {}
    for c in list(model.coordinates) + list(model.eliminated):
        u = coordinate_unit(model, c)
        out[c] = u
        out[c + "_dot"] = f"{u}/s"
    for name in model.inputs:
        out[name] = input_unit(model, name)
    return out


# --------------------------------------------------------------------------- expressions


class _Readable:
    """Converts and simplifies SX entries of one model within one time budget."""

    def __init__(self, model, seconds: float, per_entry: float):
        self.model = model
        self.deadline = Deadline(seconds)
        self.per_entry = per_entry
        s = model.symbols
        names = list(model.state) + [c for e in model.eliminated for c in (e, e + "_dot")]
        names += list(model.parameters) + list(model.inputs) + list(s.definitions)
        self.symbols = {n: sp.Symbol(n, real=True) for n in names}
        self.kinematic = [self.symbols[n] for n in list(model.state) + list(s.definitions)]
        self.latex = {sym: symbol_latex(n) for n, sym in self.symbols.items()}
        self.definitions = []
        for name, ex in s.definitions.items():
            if not ca.depends_on(ex, ca.vertcat(s.q_dot, s.u)):
                value = sx_to_sympy(ex, self.symbols)[0, 0]
                self.definitions.append((name, value))
        self._cache: dict = {}
        self.timing = 0.0

    def _fold(self, expr: sp.Expr) -> sp.Expr:
        """Write the holonomic definitions (phi = R (psi_r - psi_l) / W) back as their symbol."""
        for name, value in self.definitions:
            sym = self.symbols[name]
            for form in {value, sp.expand(value), sp.factor(value)}:
                expr = expr.subs(form, sym)
        return expr

    def entry(self, sx, fold: bool = True) -> Expression:
        start = time.monotonic()
        raw = sx_to_sympy(sx, self.symbols)[0, 0]
        if raw in self._cache:
            return self._cache[raw]
        result = simplify_guarded(raw, self.deadline, self.per_entry, ca.n_nodes(sx), self.kinematic)
        expr = result.expr
        if fold and self.definitions and tree_size(expr) < 4000:
            expr = self._fold(expr)
        out = expression_latex(expr, self.latex, result.status)
        self._cache[raw] = out
        self.timing += time.monotonic() - start
        return out

    def matrix(self, name: str, sx) -> MatrixData:
        rows, cols = sx.shape
        entries = tuple(tuple(self.entry(sx[i, j]) for j in range(cols)) for i in range(rows))
        symmetric = (
            rows == cols
            and rows > 1
            and all(entries[i][j].text == entries[j][i].text for i in range(rows) for j in range(i))
        )
        return MatrixData(name, entries, symmetric)


def readable_matrices(model, seconds: float = SIMPLIFY_SECONDS, per_entry: float = SIMPLIFY_PER_ENTRY):
    """Readable M, C, G, B (and Cd when present), definitions and constraint equations.

    M, G, B and the small expressions first, C last: when the budget runs out, what is left
    is shown as converted but unsimplified.

    Returns
    -------
    matrices : dict name -> MatrixData
    definitions, constraints : tuple of Equation
    seconds : float
    """
    d = model.dynamics
    r = _Readable(model, seconds, per_entry)
    matrices = {"M": r.matrix("M", d.M), "G": r.matrix("G", d.G), "B": r.matrix("B", d.B)}
    if not all(ca.SX(d.Cd)[i, j].is_zero() for i in range(model.n) for j in range(model.n)):
        matrices["Cd"] = r.matrix("Cd", d.Cd)
    definitions = tuple(
        Equation(symbol_latex(name), r.entry(model.symbols.definitions[name], fold=False), "holonomic substitution")
        for name, _ in r.definitions
    )
    constraints = tuple(
        Equation(symbol_latex(c + "_dot"), r.entry(model.eliminated_rates[k]), "rolling constraint")
        for k, c in enumerate(model.eliminated)
    )
    matrices["C"] = r.matrix("C", d.C)
    order = [k for k in ("M", "C", "G", "B", "Cd") if k in matrices]
    return {k: matrices[k] for k in order}, definitions, constraints, r.timing


# --------------------------------------------------------------------------- pipeline


def _plain(value):
    """JSON round trip: numpy scalars and tuples become floats and lists."""
    return json.loads(json.dumps(value, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def _reference_path(model, result) -> np.ndarray:
    """The planar path the desired coordinates trace: qe_dot(q_d, q_d_dot) integrated (trapezoid)."""
    t, qd = result.t, result.desired
    if len(t) < 2 or not {"X", "Y"} <= set(model.eliminated):
        return np.zeros((len(t), 0))
    vd = np.gradient(qd, t, axis=0)
    rates = model.dynamics.functions["qe_dot"].map(len(t))
    r = np.array(rates(qd.T, vd.T, np.tile(model.p_vector()[:, None], (1, len(t))))).T
    ix, iy = model.eliminated.index("X"), model.eliminated.index("Y")
    steps = 0.5 * (r[1:] + r[:-1]) * np.diff(t)[:, None]
    start = result.qe[0]
    path = np.vstack([start, start + np.cumsum(steps, axis=0)])
    return path[:, [ix, iy]]


def _series(model, result, initial) -> SeriesData:
    n = model.n
    path = getattr(result, "path", np.zeros((len(result.t), 0)))
    label = "desired path"
    if path is None or np.size(path) == 0:
        path = _reference_path(model, result)
        label = "path of the reference (constraints integrated along q_d)"
    return SeriesData(
        controller=result.controller,
        t=np.asarray(result.t, float),
        q=np.asarray(result.x[:, :n], float),
        q_dot=np.asarray(result.x[:, n:], float),
        desired=np.asarray(result.desired, float),
        u=np.asarray(result.u, float),
        V=np.asarray(result.V, float),
        qe=np.asarray(result.qe, float),
        qe_names=tuple(model.eliminated),
        path=np.asarray(path, float),
        path_label=label,
        verdict=result.verdict,
        t_diverged=result.t_diverged,
        reason=getattr(result, "reason", ""),
        initial={k: float(v) for k, v in initial.items()},
    )


def _row(design, result) -> ComparisonRow:
    m = result.metrics
    return ComparisonRow(
        controller=result.controller,
        verdict=result.verdict,
        t_diverged=result.t_diverged,
        reason=getattr(result, "reason", ""),
        max_abs={c: m.get("max_abs", {}).get(c) for c in design.free},
        rms_error=dict(m.get("rms_error", {})),
        peak_input=dict(m.get("peak_input", {})),
        V_final=m.get("V_final"),
        mean_position_error=m.get("mean_position_error"),
    )


def _linear(model, at: dict) -> LinearData:
    from usmc.models.accessibility import audit
    from usmc.models.linearise import linearize

    lin = linearize(model, at)
    aud = audit(model, at, depth=3)
    if aud.accessibility_rank < len(aud.state) and len(aud.state) <= AUDIT_DEPTH4_MAX_STATES:
        aud = audit(model, at, depth=4)
    point = {k: float(v) for k, v in at.items()}
    return LinearData(
        state=tuple(lin.state),
        inputs=tuple(lin.inputs),
        operating_point=point,
        A=np.array(lin.A, float),
        B=np.array(lin.B, float),
        open_loop_eigenvalues=np.linalg.eigvals(lin.A),
        acceleration_residual=float(lin.acceleration_residual),
        controllability_rank=int(lin.controllability_rank),
        uncontrollable_modes=tuple(_plain(lin.uncontrollable_modes)),
        accessibility_rank=int(aud.accessibility_rank),
        generic_rank=int(aud.generic_rank),
        depth=int(aud.depth),
        brackets=tuple(aud.brackets),
        verdict=str(aud.verdict),
        audit_state=tuple(aud.state),
    )


#: A baseline's run ends when a coordinate exceeds this many times the USMC run's largest value.
BASELINE_LIMIT_FACTOR = 10.0


def baseline_limits(model, usmc_result) -> dict | None:
    """|coordinate| limits for the baselines: the simulator's |theta| < pi/2, and for every other
    coordinate 10 x (1 + max |q| of the USMC run), so that a blown-up baseline ends as
    "diverged" (and quickly) instead of integrating ever larger states.  None (the simulator's
    defaults) when the USMC run itself diverged."""
    if usmc_result.verdict != "ok":
        return None
    q = np.abs(np.asarray(usmc_result.x)[:, : model.n])
    limits = {c: BASELINE_LIMIT_FACTOR * (1.0 + float(np.max(q[:, i]))) for i, c in enumerate(model.coordinates)}
    if "theta" in limits:
        limits["theta"] = np.pi / 2
    return limits


def _match_target(match) -> str:
    if match is None:
        return ""
    if match.K is not None:
        return "given K"
    return "LQR (Bryson's rule)" if match.bryson is not None else "LQR (Q, R)"


def comparison_controllers(design) -> list[str]:
    """Controllers compared in a report: usmc, linear, both PFLs, adaptive when the design has one."""
    out = ["usmc", "linear", "pfl-collocated", "pfl-noncollocated"]
    if design.adaptive is not None:
        out.append("adaptive")
    return out


def collect(
    design, simplify_seconds: float = SIMPLIFY_SECONDS, controllers=None, t_end: float | None = None
) -> ReportData:
    """Run the pipeline for a design and gather the report's data.

    Parameters
    ----------
    design : str or Design
        A built-in design name, a design TOML path, or a loaded design.
    simplify_seconds : float
        Budget for simplifying the symbolic matrices (:func:`readable_matrices`).
    controllers : sequence of str, optional
        Controllers to simulate (default :func:`comparison_controllers`); those that do not
        apply to the model (PFL on a model that is not simply underactuated, DesignError) are
        listed as skipped with the reason.
    t_end : float, optional
        Simulated time; default the design's.

    Returns
    -------
    ReportData
    """
    from usmc.errors import DesignError
    from usmc.models.verify import verify
    from usmc.synth.design.loader import load_design
    from usmc.synth.pipeline import synthesize
    from usmc.synth.sim.runner import simulate

    timings = {}
    clock = time.monotonic()

    def lap(name):
        nonlocal clock
        now = time.monotonic()
        timings[name] = now - clock
        clock = now

    if isinstance(design, str):
        design = load_design(design)
    model = design.model
    ctrl_model = design.controller_model()
    lap("load")

    checks = tuple(
        CheckRow(c.name, bool(c.passed), float(c.value), float(c.tolerance), c.detail) for c in verify(model).checks
    )
    lap("verify")
    at = dict(design.match.at) if design.match is not None else {}
    linear = _linear(model, at)
    lap("linearise and audit")
    syn = synthesize(design if design.adaptive is None else replace(design, adaptive=None))
    gains = _plain(syn.gains_json())
    lap("synthesize")

    series, rows = None, {}
    names = list(controllers or comparison_controllers(design))
    limits = None
    for name in sorted(names, key=lambda c: c != "usmc"):
        try:
            res = simulate(design, name, t_end=t_end, synthesis=syn, limits=limits if name != "usmc" else None)
        except DesignError as err:
            rows[name] = ComparisonRow(controller=name, verdict="not applicable", skipped=str(err))
            continue
        rows[name] = _row(design, res)
        if name == "usmc":
            series = _series(model, res, design.simulation.get("initial", {}))
            limits = baseline_limits(model, res)
    rows = [rows[n] for n in names]
    lap("simulate")

    matrices, definitions, constraints, _ = readable_matrices(model, simplify_seconds)
    lap("readable expressions")

    ctrl_values = dict(zip(ctrl_model.parameters, ctrl_model.p_vector()))
    parameters = tuple(
        ParameterRow(
            k,
            symbol_latex(k),
            float(v),
            model.units.get(k, ""),
            float(ctrl_values[k]) if abs(ctrl_values[k] - v) > 1e-15 * max(1.0, abs(v)) else None,
        )
        for k, v in zip(model.parameters, model.p_vector())
    )
    names = list(model.state) + [c for e in model.eliminated for c in (e, e + "_dot")]
    names += list(model.inputs) + list(model.parameters) + list(model.symbols.definitions)
    return ReportData(
        design=design.name,
        design_source=str(design.source),
        design_description=design.description,
        thesis=design.thesis,
        model=model.name,
        model_description=model.description,
        model_reference=model.reference,
        c_choice=model.c_choice,
        coordinates=tuple(model.coordinates),
        inputs=tuple(model.inputs),
        eliminated=tuple(model.eliminated),
        tracked=tuple(design.tracked),
        free=tuple(design.free),
        free_reference=design.free_reference,
        units=_units(model),
        latex_names={k: symbol_latex(k) for k in names},
        parameters=parameters,
        definitions=definitions,
        constraints=constraints,
        matrices=matrices,
        checks=checks,
        linear=linear,
        gains=gains,
        gains_origin="matched" if design.match is not None else "explicit",
        match_target=_match_target(design.match),
        simulation=series,
        comparison=tuple(rows),
        timings=timings,
    )
