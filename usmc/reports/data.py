"""The report's data: a :class:`~usmc.synth.run.Run` converted to plain data.

:func:`collect` reads a Run (verification, linearisation, audit, synthesis, simulations, sweep:
all computed by :func:`usmc.synth.run.run`) and the readable M, C, G, B of the model
(:func:`usmc.reports.dynamics.readable_dynamics`, cached per model).  It runs nothing.  The
result, :class:`ReportData`, holds numbers, strings, numpy arrays and small frozen dataclasses
of those: no CasADi or sympy object, no Model or Design, so that figures and the PDF can be
made (and tested) from it alone.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from usmc.models import planar
from usmc.models.units import gain_units, units_of
from usmc.reports.dynamics import Equation, MatrixData, appendix_json, readable_dynamics
from usmc.reports.formatting import number
from usmc.reports.typstmath import symbol_typst

__all__ = ["Equation", "MatrixData", "ReportData", "collect"]


def _text(value) -> str:
    """Design and model text as written (the report escapes it where it is typeset)."""
    return str(value or "")


@dataclass(frozen=True)
class ParameterRow:
    """A model parameter: name, Typst math symbol, plant value, unit, and the controller's belief."""

    name: str
    symbol: str
    value: float
    unit: str
    controller_value: float | None = None


@dataclass(frozen=True)
class LinearData:
    """The Run's linearisation (:class:`usmc.models.linearise.Linearization`: A, B, the
    residual max |q_ddot| at the point, the staircase rank, the PBH modes) and accessibility
    audit (:class:`usmc.models.accessibility.AuditResult`) at the operating point (name ->
    value, others 0)."""

    linearisation: object
    audit: object
    operating_point: dict


@dataclass(frozen=True)
class PlanarRun:
    """What a planar figure adds to one run (a :class:`~usmc.synth.sim.result.SimulationResult`).

    ``path`` (N, 2) is the desired planar position: the navigation path, or the reference's own
    path (the rolling constraints integrated along q_d), as ``label`` says; ``position_error``
    is |p - p_d| (t) [m], ``heading_error`` phi - phi_d (t) wrapped to (-pi, pi] [rad], phi_d
    the direction of the desired path's tangent.
    """

    path: np.ndarray
    label: str
    position_error: np.ndarray
    heading_error: np.ndarray


@dataclass(frozen=True)
class VerdictRow:
    """One verdict of the first page: the question, the answer, what it rests on and the label
    of the section that shows it."""

    question: str
    answer: str
    good: bool
    detail: str
    section: str


@dataclass(frozen=True)
class ReportData:
    """Everything a report shows (plain data; see the module docstring).

    Text of the design and model (``design`` ... ``free_reference``) is as written; ``units``
    and ``symbols`` (Typst math) are by name of coordinate, rate, input and parameter.
    ``matrices`` holds ``M``, ``C``, ``G``, ``B`` (``Cd`` with damping), ``coriolis`` the
    vector C q_dot grouped by products of rates, ``definitions`` the holonomic substitutions
    and ``constraints`` the rates of the eliminated coordinates.  ``checks`` are the Run's
    (numbers as floats), ``gains`` its ``gains.json`` (docs/design-file.md), ``match_target``
    what they were matched to ('' for explicit gains), ``gain_units`` the units of ``Kd``
    (n x n) and ``K`` (m x 2n) as the CLI prints them.  ``series`` holds every run of the Run
    by controller, ``planar_runs`` their planar paths and errors (empty unless
    :attr:`planar`), ``initial`` the initial state the design names, ``skipped`` the
    controllers not run and why, ``sample_rate`` the rate of the simulated loop [Hz] (None:
    the continuous law integrated by CVODES).  ``sweep`` is a sweep read with the Run
    (``report --sweep``), ``appendix`` the ``dynamics.json`` data and ``appendix_name`` its file
    name beside the PDF.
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
    symbols: dict
    parameters: tuple
    definitions: tuple
    constraints: tuple
    matrices: dict
    checks: tuple
    linear: LinearData
    gains: dict
    gains_origin: str
    match_target: str
    skipped: dict
    coriolis: MatrixData | None = None
    series: dict = field(default_factory=dict)
    planar_runs: dict = field(default_factory=dict)
    initial: dict = field(default_factory=dict)
    verdicts: tuple = ()
    sweep: object = None
    free_desired_given: bool = True
    version: str = ""
    appendix: dict = field(default_factory=dict)
    appendix_name: str = ""
    verify_command: str = ""
    sample_rate: float | None = None
    gain_units: dict = field(default_factory=dict)

    @property
    def simulation(self):
        """The USMC run, or None."""
        return self.series.get("usmc")

    @property
    def all_checks_passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def planar(self) -> bool:
        """Whether the model moves in the plane with eliminated X, Y (an XY path exists)."""
        return {"X", "Y"} <= set(self.eliminated)


# --------------------------------------------------------------------------- conversion


def _plain(value):
    """JSON round trip: numpy scalars and tuples become floats and lists."""
    return json.loads(json.dumps(value, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def _planar_run(model, result) -> PlanarRun:
    t, path, label = result.t, result.path, "desired path"
    if path.size == 0:
        path = planar.reference_path(model, t, result.desired, result.qe[0])
        label = "path of the reference (constraints integrated along q_d)"
    heading = planar.heading(model, result.q)
    error = np.angle(np.exp(1j * (heading - planar.path_heading(t, path)))) if heading.size else heading
    return PlanarRun(path, label, result.position_error(path), error)


def _match_target(match) -> str:
    if match is None:
        return ""
    if match.K is not None:
        return "given K"
    weights = "Bryson's rule" if match.bryson is not None else "Q, R"
    rate = getattr(match, "rate", None)
    if rate:
        return f"discrete LQR of the ZOH model at {float(rate):g} Hz ({weights})"
    return f"continuous LQR ({weights})"


def _loop_verdict(question: str, loop) -> VerdictRow:
    value = getattr(getattr(loop, "verdict", None), "value", "unknown")
    return VerdictRow(question, value, value == "stable", loop.describe(), "sec-eigenvalues")


def verdict_rows(run, checks, series) -> tuple:
    """Model verified? Controllable? Stable? Stable at the rate? Tracks?  From the Run only."""
    syn = run.synthesis
    failed = [c.name for c in checks if not c.passed]
    rows = [
        VerdictRow(
            "model verified?",
            "yes" if not failed else "no",
            not failed,
            f"{len(checks) - len(failed)} of {len(checks)} numerical checks passed",
            "sec-verification",
        ),
        VerdictRow(
            "controllable?", str(run.audit.verdict).split(" (")[0], True, str(run.audit.verdict), "sec-linearisation"
        ),
    ]
    if getattr(syn, "continuous", None) is not None:
        rows.append(_loop_verdict("closed loop stable (linearised)?", syn.continuous))
    if getattr(syn, "sampled", None) is not None:
        rows.append(_loop_verdict(f"stable at {syn.sampled.rate:g} Hz (sampled)?", syn.sampled))
    else:
        no_rate = "the design runs no sample rate"
        rows.append(VerdictRow("stable at the rate?", "continuous control", True, no_rate, "sec-eigenvalues"))
    s = series.get("usmc")
    if s is not None:
        ok = s.verdict == "ok"
        detail = f"{number(s.t[-1])} s simulated" if ok else s.outcome
        rows.append(VerdictRow("tracks (nonlinear simulation)?", "yes" if ok else "no", ok, detail, "sec-simulation"))
    return tuple(rows)


def _parameters(model, ctrl_model) -> tuple:
    ctrl_values = dict(zip(ctrl_model.parameters, ctrl_model.p_vector()))
    return tuple(
        ParameterRow(
            k,
            symbol_typst(k),
            float(v),
            _text(model.units.get(k, "")),
            float(ctrl_values[k]) if abs(ctrl_values[k] - v) > 1e-15 * max(1.0, abs(v)) else None,
        )
        for k, v in zip(model.parameters, model.p_vector())
    )


def _free_desired_given(design) -> bool:
    ref = getattr(design.free_reference, "value", design.free_reference)
    return ref != "constant" or bool(design.free_value)


def _verify_command(model: str, overrides: dict) -> str:
    param = ",".join(f"{k}={v!r}" for k, v in overrides.items())
    return f"usmc verify {model}" + (f" --param {param}" if param else "")


def collect(run, version: str = "") -> ReportData:
    """The report's data of a Run (see the module docstring); runs nothing.  ``version`` (usmc's)
    is printed on the first page."""
    design = run.design
    model = design.model
    checks = tuple(
        replace(c, passed=bool(c.passed), value=float(c.value), tolerance=float(c.tolerance))
        for c in run.verification.checks
    )
    series = dict(run.simulations)
    planar_model = {"X", "Y"} <= set(model.eliminated)
    readable = readable_dynamics(model)
    names = list(model.state) + [c for e in model.eliminated for c in (e, e + "_dot")]
    names += list(model.inputs) + list(model.parameters) + list(model.symbols.definitions)
    gains = _plain(run.synthesis.gains_json())
    return ReportData(
        design=_text(design.name),
        design_source=str(design.source),
        design_description=_text(design.description),
        thesis=_text(design.thesis),
        model=_text(model.name),
        model_description=_text(model.description),
        model_reference=_text(model.reference),
        c_choice=model.c_choice,
        coordinates=tuple(model.coordinates),
        inputs=tuple(model.inputs),
        eliminated=tuple(model.eliminated),
        tracked=tuple(design.tracked),
        free=tuple(design.free),
        free_reference=str(getattr(design.free_reference, "value", design.free_reference)),
        units={k: _text(v) for k, v in units_of(model).items()},
        symbols={k: symbol_typst(k) for k in names},
        parameters=_parameters(model, design.controller_model()),
        definitions=readable.definitions,
        constraints=readable.constraints,
        matrices=readable.matrices,
        checks=checks,
        linear=LinearData(run.linearisation, run.audit, dict(run.operating_point)),
        gains=gains,
        gains_origin="matched" if design.match is not None else "explicit",
        match_target=_match_target(design.match),
        skipped=dict(run.skipped),
        coriolis=readable.coriolis,
        series=series,
        planar_runs={k: _planar_run(model, r) for k, r in series.items() if planar_model},
        initial={k: float(v) for k, v in (getattr(design.simulation, "initial", {}) or {}).items()},
        verdicts=verdict_rows(run, checks, series),
        sweep=run.sweep,
        free_desired_given=_free_desired_given(design),
        version=version,
        appendix=appendix_json(model, readable),
        verify_command=_text(_verify_command(design.model_ref or model.name, getattr(run, "parameter_overrides", {}))),
        sample_rate=None if getattr(design.simulation, "rate", None) is None else float(design.simulation.rate),
        gain_units=gain_units(model, gains.get("state", [])),
    )


def appendix_path(pdf_path) -> Path:
    """Where the ``dynamics.json`` appendix of a report goes: ``dynamics.json`` beside ``report.pdf``,
    ``NAME.dynamics.json`` beside any other ``NAME.pdf``."""
    pdf_path = Path(pdf_path)
    name = "dynamics.json" if pdf_path.stem == "report" else f"{pdf_path.stem}.dynamics.json"
    return pdf_path.with_name(name)


def report_data(run, pdf_name: str = "report.pdf") -> ReportData:
    """:func:`collect` of a Run, its appendix named after the PDF's file name (:func:`appendix_path`)."""
    return replace(collect(run), appendix_name=appendix_path(pdf_name).name)
