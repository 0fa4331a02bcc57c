"""Least-squares identification of model parameters from logged data (docs/identify.md).

Residuals r = y_model - y_measured over every data row and output column of one or more logs,
with theta the fitted parameters (shared by all logs) and the others fixed.  Two kinds of data:

* static rows (no ``t`` column): each row is an operating point; the columns that name states
  or inputs give its values (others are 0) and each output is an algebraic expression, e.g.
  the motor equation V = R_a i + K_b psi_dot (thesis eq 112) fitted to voltage, current and
  speed rows;
* a time series (``t`` column): x_dot = f(x, u, p) integrated with the logged inputs applied by
  the stated hold (:mod:`.hold`), from an initial state that is estimated with theta unless it is
  given, over one segment (single shooting) or several joined by continuity constraints
  (multiple shooting, :mod:`.problem`), solved by :mod:`.solve`.

At the optimum the covariance is Gauss-Newton's when the residuals are white and Newey-West's
when they are not (:mod:`.stats`); the 95 % interval is value +- t_{0.975, N-p} stderr.  The
verdict says whether the fit explains the data: ``ok``, or the replay diverges from the data,
the optimiser did not converge, a parameter sits at its bound, or the residual is far above the
measurement noise estimated from the data (:data:`NOISE_RATIO`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from usmc import progress
from usmc.errors import DataError, ExpressionError, InputError
from usmc.models.expr import parse_assignments
from usmc.models.model import Model
from usmc.synth.identify.data import TIME, LogData
from usmc.synth.identify.hold import HOLDS
from usmc.synth.identify.problem import (
    Layout,
    assemble,
    auto_segments,
    observable_states,
    output_expressions,
    rows,
    state_guess,
)
from usmc.synth.identify.solve import evaluate, solve
from usmc.synth.identify.stats import WHITENESS_LEVEL, covariance, ljung_box, noise_level

#: A residual whose RMS exceeds this many times the data's noise level does not explain the data.
NOISE_RATIO = 3.0

#: The ways of fitting a time series: the default picks the segment count from the model.
METHODS = ("auto", "single", "multiple")

#: Where a time series' initial state comes from when no values are given.
INITIAL_SOURCES = ("estimate", "data")


@dataclass(frozen=True)
class FitSpec:
    """What to fit and how.

    Attributes
    ----------
    fit : tuple of str
        Names of the parameters to estimate.
    parameters : mapping str -> float
        Values of other parameters (and first guesses of fitted ones) over the model defaults.
    guess : mapping str -> float
        Initial guesses of fitted parameters (default: their values from ``parameters`` or the model).
    bounds : mapping str -> (float, float)
        Box bounds of fitted parameters (default unbounded; use +-inf for an open side).
    outputs : mapping str -> str
        Column name -> model expression it measures, for columns whose header is not itself an
        expression of model names; the expression may also name other (non-model) columns.
    initial : mapping str -> float
        States at the first row fixed at these values (every log); the others are estimated.
    initial_source : str or None
        ``"estimate"`` or ``"data"`` (the first row of the states the log measures directly) for
        the states ``initial`` does not give; None: what the log states (``# initial:``), else estimate.
    hold : str or None
        Input hold (:data:`usmc.synth.identify.hold.HOLDS`); None: the log's ``# input_hold:``, else ``zoh``.
    method : str
        ``auto`` (segments from the model's fastest unstable mode), ``single`` or ``multiple``.
    segments : int or None
        Multiple-shooting segments per log (None: automatic).
    ignore : tuple of str
        Columns to leave out of the fit.
    steps : int
        RK4 steps per sample interval.
    max_evaluations : int
        Residual evaluations (single shooting) or iterations (multiple shooting) allowed.
    """

    fit: tuple[str, ...]
    parameters: Mapping[str, float] = field(default_factory=dict)
    guess: Mapping[str, float] = field(default_factory=dict)
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    outputs: Mapping[str, str] = field(default_factory=dict)
    initial: Mapping[str, float] = field(default_factory=dict)
    initial_source: str | None = None
    hold: str | None = None
    method: str = "auto"
    segments: int | None = None
    ignore: tuple[str, ...] = ()
    steps: int = 4
    max_evaluations: int = 200


@dataclass(frozen=True)
class Estimate:
    """One fitted unknown: value, standard error and 95 % interval (None with a reason)."""

    name: str
    value: float
    stderr: float | None
    ci95: tuple[float, float] | None
    reason: str | None = None
    source: str | None = None  # initial states: "estimated", "given" or "data"

    def to_dict(self) -> dict:
        out: dict = {"value": self.value, "stderr": self.stderr, "ci95": None if self.ci95 is None else list(self.ci95)}
        if self.source is not None:
            out["source"] = self.source
        if self.reason is not None:
            out["reason"] = self.reason
        return out


@dataclass(frozen=True)
class Trace:
    """Measured and fitted outputs of one log, for plots: rows x outputs."""

    data: str
    abscissa: np.ndarray = field(repr=False)
    outputs: tuple[str, ...]
    measured: np.ndarray = field(repr=False)
    fitted: np.ndarray = field(repr=False)
    hold: str | None
    hold_source: str | None
    segments: int
    initial: tuple[Estimate, ...]


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`identify`.

    Attributes
    ----------
    model : str
        Model name.
    kind : str
        ``"dynamic"`` (time series) or ``"static"`` (independent rows).
    estimates : tuple of Estimate
        Fitted parameters in the order asked for.
    parameters : dict str -> float
        Every model parameter at the optimum (fitted and fixed).
    residual : float
        Sum of squared residuals (SSR) at the optimum.
    rows, dof : int
        Data rows (all logs); residual degrees of freedom N - p (p: parameters and estimated
        states, less continuity constraints).
    sigma : float or None
        sqrt(SSR / dof), None when dof = 0.
    converged : bool
        Whether the optimiser met its tolerances (not whether the fit explains the data).
    message : str
        The optimiser's account of its stop.
    method : str
        ``static``, ``single shooting`` or ``multiple shooting``.
    traces : tuple of Trace
        Per log: measured and fitted outputs, hold, segments and initial state.
    whiteness : dict or None
        The Ljung-Box test of the residuals of each series (None for static rows).
    intervals : str or None
        ``gauss-newton`` or ``newey-west`` (residuals not white); None without intervals.
    noise : dict
        ``data:output`` -> (rms of the residual, noise level estimated from the data).
    verdict : str
        ``ok`` or why the fit does not explain the data.
    integration_error : float or None
        max |y(steps) - y(2 steps)| at the optimum for a time series (None for static rows).
    """

    model: str
    kind: str
    estimates: tuple[Estimate, ...]
    parameters: dict
    residual: float
    rows: int
    dof: int
    sigma: float | None
    converged: bool
    message: str
    method: str
    traces: tuple[Trace, ...]
    whiteness: dict | None
    intervals: str | None
    noise: dict
    verdict: str
    integration_error: float | None = None

    @property
    def ok(self) -> bool:
        return self.verdict == "ok"

    @property
    def data(self) -> tuple[str, ...]:
        return tuple(tr.data for tr in self.traces)

    @property
    def outputs(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(o for tr in self.traces for o in tr.outputs))

    @property
    def abscissa(self) -> np.ndarray:
        """Time of each row (dynamic) or row number (static) of the first log."""
        return self.traces[0].abscissa

    @property
    def measured(self) -> np.ndarray:
        return self.traces[0].measured

    @property
    def fitted(self) -> np.ndarray:
        return self.traces[0].fitted

    def estimate(self, name: str) -> Estimate:
        """The estimate of one fitted parameter."""
        return next(e for e in self.estimates if e.name == name)

    def to_dict(self) -> dict:
        """Plain data with the documented keys (strict JSON: None where a number is undefined)."""
        out = {
            "model": self.model,
            "data": list(self.data),
            "kind": self.kind,
            "parameters": {e.name: e.to_dict() for e in self.estimates},
            "residual": self.residual,
            "rows": self.rows,
            "dof": self.dof,
            "sigma": self.sigma,
            "converged": self.converged,
            "message": self.message,
            "verdict": self.verdict,
            "outputs": list(self.outputs),
            "method": self.method,
            "intervals": self.intervals,
            "residual_whiteness": self.whiteness,
            "noise": {k: {"residual_rms": a, "noise": b} for k, (a, b) in self.noise.items()},
        }
        if self.kind == "dynamic":
            out["input_hold"] = {tr.data: tr.hold for tr in self.traces}
            out["input_hold_source"] = {tr.data: tr.hold_source for tr in self.traces}
            out["segments"] = {tr.data: tr.segments for tr in self.traces}
            out["initial"] = [
                {"data": tr.data, "states": {e.name: e.to_dict() for e in tr.initial}} for tr in self.traces
            ]
            out["integration_error"] = self.integration_error
        return out


def identify(model: Model, data: LogData | Sequence[LogData], spec: FitSpec) -> FitResult:
    """Fit ``spec.fit`` of ``model`` to one or more logs by least squares (see module docstring).

    Raises
    ------
    InputError
        A fitted name that is not a parameter, a bound or guess for a parameter not fitted, a
        guess outside its bounds, an unknown state, hold or method, or a guess at which the
        model's outputs are not finite.
    DataError
        An unknown column, a missing input column, fewer rows than unknowns, a bad comment key,
        or time series mixed with static rows.
    """
    logs = [data] if isinstance(data, LogData) else list(data)
    if not logs:
        raise InputError("data: no logs (expected at least one)")
    if len({log.timed for log in logs}) > 1:
        raise DataError(f"{logs[0].path}: time series and static rows cannot be fitted together (expected one kind)")
    theta0, lower, upper = _start(model, spec)
    if spec.method not in METHODS:
        raise InputError(f"method: {spec.method!r} (expected one of {', '.join(METHODS)})")
    if spec.segments is not None and spec.segments < 1:
        raise InputError(f"segments: {spec.segments} (expected a whole number of at least 1)")
    if spec.hold is not None and spec.hold not in HOLDS:
        raise InputError(f"input hold: {spec.hold!r} (expected one of {', '.join(HOLDS)})")
    if spec.initial_source is not None and spec.initial_source not in INITIAL_SOURCES:
        raise InputError(
            f"initial: {spec.initial_source!r} (expected {' or '.join(INITIAL_SOURCES)}, or name=value,...)"
        )
    for name in spec.initial:
        if name not in model.state:
            raise InputError(
                f"initial: {name!r} is not a state of model {model.name!r} (has: {', '.join(model.state)})"
            )
    p_fixed = _full_p(model, spec)
    p0 = p_fixed.copy()
    for n, v in zip(spec.fit, theta0):
        p0[model.parameters.index(n)] = v
    progress.stage("assembling the residuals of " + ", ".join(log.path for log in logs))
    layouts = [_layout(model, log, spec, p0) for log in logs]
    problem = assemble(
        model, logs, layouts, spec.fit, p_fixed, theta0, (lower, upper), dict(spec.outputs), spec.ignore, spec.steps
    )
    n_rows = sum(log.rows for log in logs)
    if problem.measured.size < problem.w0.size:
        raise DataError(
            f"{logs[0].path}: {n_rows} data rows for {len(spec.fit)} fitted parameters "
            f"and {problem.w0.size - len(spec.fit)} estimated states (expected at least {problem.w0.size} residuals)"
        )
    r0 = evaluate(problem, problem.w0)[0]
    if not np.all(np.isfinite(r0)):
        guess = ", ".join(f"{n}={v:g}" for n, v in zip(spec.fit, theta0))
        raise InputError(
            f"{logs[0].path}: the model's outputs are not finite at the initial guess {guess} "
            "(expected a guess at which the model stays finite)"
        )
    segments = max((len(ex.bounds) - 1 for ex in problem.experiments), default=0)
    how = f"multiple shooting ({segments} segments per log at most)" if problem.constrained else "least squares"
    progress.stage(f"fitting {problem.w0.size} unknowns by {how}")
    sol = solve(problem, spec.max_evaluations)
    progress.stage("testing the residuals")
    w = sol.w
    r, J, c, G = evaluate(problem, w)
    timed = logs[0].timed
    whiteness = _whiteness(problem, r) if timed else None
    white = whiteness is None or whiteness["white"]
    cov = covariance(J, G, r, w, problem.series)
    chosen = cov.gauss_newton if white else cov.newey_west
    intervals = None if chosen is None else ("gauss-newton" if white else "newey-west")
    dof = cov.dof
    ssr = float(r @ r)
    sigma = math.sqrt(ssr / dof) if dof > 0 else None
    entries = _entries(w, chosen, dof, cov.reason)
    estimates = tuple(
        Estimate(spec.fit[i], entries[i].value, entries[i].stderr, entries[i].ci95, entries[i].reason)
        for i in range(problem.k)
    )
    y = problem.evaluate(w, jacobian=False)["y"]
    integration_error = None
    if timed:
        finer = problem.evaluate(w, jacobian=False, steps=2 * spec.steps)["y"]
        integration_error = float(np.max(np.abs(finer - y))) if y.size else 0.0
    traces = _traces(model, problem, layouts, y, w, entries)
    noise = _noise(problem, r) if timed else {}
    verdict = _verdict(sol, problem, traces, estimates, lower, upper, noise)
    values = dict(zip(model.parameters, p_fixed.tolist()))
    values.update(zip(spec.fit, w[: problem.k].tolist()))
    segs = {len(ex.bounds) - 1 for ex in problem.experiments}
    method = "static" if not timed else ("multiple shooting" if max(segs) > 1 else "single shooting")
    return FitResult(
        model=model.name,
        kind="dynamic" if timed else "static",
        estimates=estimates,
        parameters=values,
        residual=ssr,
        rows=n_rows,
        dof=dof,
        sigma=sigma,
        converged=sol.converged,
        message=sol.message,
        method=method,
        traces=traces,
        whiteness=whiteness,
        intervals=intervals,
        noise=noise,
        verdict=verdict,
        integration_error=integration_error,
    )


def _layout(model: Model, log: LogData, spec: FitSpec, p0: np.ndarray) -> Layout:
    """Hold, initial state and segment count of one log (spec first, then the log's comment keys)."""
    if not log.timed:
        return Layout("zoh", {}, {}, 0)
    hold, hold_source = spec.hold, "given"
    if hold is None and "input_hold" in log.meta:
        value, line = log.meta["input_hold"]
        if value not in HOLDS:
            raise DataError(f"{log.path}: line {line}: input_hold {value!r} (expected one of {', '.join(HOLDS)})")
        hold, hold_source = value, "stated in the log"
    if hold is None:
        hold, hold_source = HOLDS[0], "default"
    exprs = output_expressions(model, log, dict(spec.outputs), spec.ignore)[0]
    guess, direct = state_guess(model, log, exprs)
    fixed: dict = {}
    sources: dict = {}
    source = spec.initial_source
    if spec.initial:
        fixed, sources = dict(spec.initial), {s: "given" for s in spec.initial}
    elif source is None and "initial" in log.meta:
        value, line = log.meta["initial"]
        if value in INITIAL_SOURCES:
            source = value
        else:
            try:
                fixed = parse_assignments(value, f"{log.path}: line {line}: initial")
            except ExpressionError as err:
                raise DataError(str(err)) from None
            for name in fixed:
                if name not in model.state:
                    raise DataError(
                        f"{log.path}: line {line}: initial: {name!r} is not a state of model {model.name!r} "
                        f"(has: {', '.join(model.state)})"
                    )
            sources = {s: "given" for s in fixed}
    if source == "data":
        for i, s in enumerate(model.state):
            if s in direct and s not in fixed:
                fixed[s], sources[s] = float(guess[i, 0]), "data"
    columns = {c: log.column(c) for c in log.columns}
    U = rows([u if u in columns and u not in spec.ignore else "" for u in model.inputs], columns, log.rows)
    seen = observable_states(model, exprs, guess, U, p0)
    for i, s in enumerate(model.state):
        if s not in fixed and s not in seen:
            fixed[s], sources[s] = float(guess[i, 0]), "unobservable"
        sources.setdefault(s, "estimated")
    if spec.method == "single":
        segments = 1
    else:
        automatic = auto_segments(model, log.column(TIME), guess, U, p0)
        segments = spec.segments or (max(2, automatic) if spec.method == "multiple" else automatic)
    return Layout(hold, fixed, sources, segments, hold_source)


def _entries(w, cov, dof, reason) -> list[Estimate]:
    """Value, standard error and Student-t 95 % interval of every entry of w."""
    from scipy.stats import t as student_t

    out = []
    quantile = float(student_t.ppf(0.975, dof)) if dof > 0 else math.nan
    for i, value in enumerate(w.tolist()):
        if cov is None:
            out.append(Estimate("", value, None, None, reason))
            continue
        se = float(math.sqrt(max(cov[i, i], 0.0)))
        out.append(Estimate("", value, se, (value - quantile * se, value + quantile * se)))
    return out


def _at_bound(value: float, lo: float, hi: float) -> float | None:
    for b in (lo, hi):
        if math.isfinite(b) and abs(value - b) <= 1e-9 * max(1.0, abs(b)):
            return b
    return None


def _traces(model, problem, layouts, y, w, entries) -> tuple[Trace, ...]:
    out = []
    for e, (ex, layout) in enumerate(zip(problem.experiments, layouts)):
        parts = [s for s in problem.series if s.experiment == e]
        fitted = np.column_stack([y[s.start : s.stop] for s in parts])
        initial = []
        if ex.bounds:
            for s in model.state:
                if s in problem.start_index[e]:
                    i = problem.start_index[e][s]
                    initial.append(
                        Estimate(
                            s, entries[i].value, entries[i].stderr, entries[i].ci95, entries[i].reason, "estimated"
                        )
                    )
                else:
                    initial.append(Estimate(s, float(ex.fixed[s]), None, None, None, ex.sources[s]))
        out.append(
            Trace(
                ex.path,
                ex.t,
                ex.outputs,
                ex.measured.T.copy(),
                fitted,
                layout.hold if ex.bounds else None,
                layout.hold_source if ex.bounds else None,
                max(len(ex.bounds) - 1, 0),
                tuple(initial),
            )
        )
    return tuple(out)


def _whiteness(problem, r) -> dict:
    series = []
    for s in problem.series:
        p, lags = ljung_box(r[s.start : s.stop])
        series.append({"data": problem.experiments[s.experiment].path, "output": s.output, "p_value": p, "lags": lags})
    level = WHITENESS_LEVEL / max(len(series), 1)
    p_min = min(s["p_value"] for s in series)
    return {
        "test": "ljung-box",
        "level": WHITENESS_LEVEL,
        "p_value": p_min,
        "white": bool(p_min > level),
        "series": series,
    }


def _noise(problem, r) -> dict:
    out = {}
    for s in problem.series:
        ex = problem.experiments[s.experiment]
        y = ex.measured[ex.outputs.index(s.output)]
        level = noise_level(ex.t, y)
        rms = float(math.sqrt(np.mean(r[s.start : s.stop] ** 2)))
        out[f"{ex.path}:{s.output}"] = (rms, level)
    return out


def _verdict(sol, problem, traces, estimates, lower, upper, noise) -> str:
    for tr in traces:
        if tr.hold is None:
            continue
        for j, name in enumerate(tr.outputs):
            meas, fit = tr.measured[:, j], tr.fitted[:, j]
            span = float(np.max(meas) - np.min(meas)) or max(float(np.max(np.abs(meas))), 1.0)
            bad = np.flatnonzero(~np.isfinite(fit) | (np.abs(fit - meas) > span))
            if bad.size:
                return (
                    f"the model's replay diverges from the data at t = {tr.abscissa[bad[0]]:g} s "
                    f"({name} of {tr.data} off by more than its range)"
                )
    if not sol.converged:
        return f"the optimiser did not converge ({sol.message})"
    for e, lo, hi in zip(estimates, lower, upper):
        b = _at_bound(e.value, lo, hi)
        if b is not None:
            return f"{e.name} is at its bound {b:g} (the data pull it beyond; widen the bound or fix the model)"
    worst = None
    for key, (rms, level) in noise.items():
        if level is None:
            continue
        scale = float(np.max(np.abs(problem.measured))) or 1.0
        if rms > NOISE_RATIO * level and rms > 1e-9 * scale:
            ratio = rms / level if level > 0 else math.inf
            if worst is None or ratio > worst[0]:
                worst = (ratio, key, rms, level)
    if worst is not None:
        ratio, key, rms, level = worst
        return (
            f"the residual is {ratio:.3g} times the measurement noise estimated from the data ({key}: rms "
            f"{rms:.3g} against {level:.3g}); the model does not explain the data"
        )
    return "ok"


def _full_p(model: Model, spec: FitSpec) -> np.ndarray:
    return model.p_vector(dict(spec.parameters))


def _start(model: Model, spec: FitSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Initial guess and bounds of the fitted parameters, checked against the model."""
    if not spec.fit:
        raise InputError("fit: no parameters to fit (expected at least one parameter name)")
    for name in spec.fit:
        if name not in model.parameters:
            raise InputError(
                f"fit: {name!r} is not a parameter of model {model.name!r} (has: {', '.join(model.parameters)})"
            )
    if len(set(spec.fit)) != len(spec.fit):
        raise InputError("fit: a parameter is named twice (expected distinct names)")
    for what, table in (("guess", spec.guess), ("bounds", spec.bounds)):
        extra = sorted(set(table) - set(spec.fit))
        if extra:
            raise InputError(f"{what}: {extra[0]!r} is not a fitted parameter (fitted: {', '.join(spec.fit)})")
    p = dict(zip(model.parameters, _full_p(model, spec).tolist()))
    theta0 = np.array([float(spec.guess.get(n, p[n])) for n in spec.fit])
    lower = np.array([float(spec.bounds.get(n, (-math.inf, math.inf))[0]) for n in spec.fit])
    upper = np.array([float(spec.bounds.get(n, (-math.inf, math.inf))[1]) for n in spec.fit])
    for n, g, lo, hi in zip(spec.fit, theta0, lower, upper):
        if not lo < hi:
            raise InputError(f"bounds: {n}: lower bound {lo:g} is not below upper bound {hi:g}")
        if not lo < g < hi:
            raise InputError(f"guess: {n} = {g:g} is not strictly inside its bounds [{lo:g}, {hi:g}]")
    return theta0, lower, upper
