"""Least-squares identification of model parameters from logged data (docs/identify.md).

Residuals r(theta) = y_model(theta) - y_measured over every data row and output column, with
theta the fitted parameters and the others fixed.  Two kinds of data:

* static rows (no ``t`` column): each row is an operating point; the columns that name states
  or inputs give its values (others are 0) and each output is an algebraic expression, e.g.
  the motor equation V = R_a i + K_b psi_dot (thesis eq 112) fitted to voltage, current and
  speed rows;
* a time series (``t`` column): the model x_dot = f(x, u, p) is simulated from the initial
  state (rest unless given) with the logged inputs held over each sample interval, by a
  fixed-step RK4 (``steps`` steps per interval) written in CasADi, and the outputs are compared
  at the sample times.

The fit is single shooting: residuals and their Jacobian dr/dtheta come from one CasADi
Function (algorithmic differentiation through the RK4 steps, exact to rounding), minimised by
Gauss-Newton in a trust region with bounds (scipy's ``least_squares``, method ``trf``).  At the
optimum, with k parameters and N residuals, sigma^2 = SSR / (N - k),
cov = sigma^2 (J^T J)^{-1} and the 95 % interval is value +- t_{0.975, N-k} stderr (Student t).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import casadi as ca
import numpy as np

from usmc.errors import DataError, ExpressionError, InputError, ModelError
from usmc.models.expr import parse_expression
from usmc.models.model import Model
from usmc.synth.identify.data import TIME, LogData

#: Condition number of the column-scaled Jacobian above which parameters count as not identifiable.
IDENTIFIABLE_COND = 1e10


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
        Initial state of a time series by state name (default rest, all zero).
    ignore : tuple of str
        Columns to leave out of the fit.
    steps : int
        RK4 steps per sample interval.
    max_evaluations : int
        Residual evaluations allowed to the solver.
    """

    fit: tuple[str, ...]
    parameters: Mapping[str, float] = field(default_factory=dict)
    guess: Mapping[str, float] = field(default_factory=dict)
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    outputs: Mapping[str, str] = field(default_factory=dict)
    initial: Mapping[str, float] = field(default_factory=dict)
    ignore: tuple[str, ...] = ()
    steps: int = 4
    max_evaluations: int = 200


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter: value, standard error and 95 % interval (None with a reason)."""

    name: str
    value: float
    stderr: float | None
    ci95: tuple[float, float] | None
    reason: str | None = None

    def to_dict(self) -> dict:
        out: dict = {"value": self.value, "stderr": self.stderr, "ci95": None if self.ci95 is None else list(self.ci95)}
        if self.reason is not None:
            out["reason"] = self.reason
        return out


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`identify`.

    Attributes
    ----------
    model, data : str
        Model name and data file.
    kind : str
        ``"dynamic"`` (time series) or ``"static"`` (independent rows).
    estimates : tuple of Estimate
        Fitted parameters in the order asked for.
    parameters : dict str -> float
        Every model parameter at the optimum (fitted and fixed).
    residual : float
        Sum of squared residuals (SSR) at the optimum.
    rows, dof : int
        Data rows; residual degrees of freedom N - k.
    sigma : float or None
        sqrt(SSR / dof), None when dof = 0.
    converged : bool
        Whether the solver met its tolerances within ``max_evaluations``.
    message : str
        The solver's account of its stop.
    outputs : tuple of str
        The measured columns.
    abscissa : numpy.ndarray
        Time of each row (dynamic) or row number (static), for plots.
    measured, fitted : numpy.ndarray, shape (rows, outputs)
        Data and model outputs at the optimum.
    integration_error : float or None
        max |y(steps) - y(2 steps)| at the optimum for a time series (None for static rows).
    """

    model: str
    data: str
    kind: str
    estimates: tuple[Estimate, ...]
    parameters: dict
    residual: float
    rows: int
    dof: int
    sigma: float | None
    converged: bool
    message: str
    outputs: tuple[str, ...]
    abscissa: np.ndarray = field(repr=False)
    measured: np.ndarray = field(repr=False)
    fitted: np.ndarray = field(repr=False)
    integration_error: float | None = None

    def estimate(self, name: str) -> Estimate:
        """The estimate of one fitted parameter."""
        return next(e for e in self.estimates if e.name == name)

    def to_dict(self) -> dict:
        """Plain data with the documented keys (strict JSON: None where a number is undefined)."""
        out = {
            "model": self.model,
            "data": self.data,
            "kind": self.kind,
            "parameters": {e.name: e.to_dict() for e in self.estimates},
            "residual": self.residual,
            "rows": self.rows,
            "dof": self.dof,
            "sigma": self.sigma,
            "converged": self.converged,
            "outputs": list(self.outputs),
        }
        if self.kind == "dynamic":
            out["integration_error"] = self.integration_error
        return out


@dataclass(frozen=True)
class _Problem:
    """The assembled residual: CasADi Functions of theta and the data they compare with."""

    residual: ca.Function  # theta -> (r, J)
    predict: ca.Function  # theta -> fitted (outputs x rows)
    check: ca.Function | None  # theta -> fitted with 2 steps per interval (time series)
    measured: np.ndarray  # outputs x rows
    outputs: tuple[str, ...]


def identify(model: Model, data: LogData, spec: FitSpec) -> FitResult:
    """Fit ``spec.fit`` of ``model`` to ``data`` by least squares (see module docstring).

    Raises
    ------
    InputError
        A fitted name that is not a parameter, a bound or guess for a parameter not fitted, a
        guess outside its bounds, or a guess at which the model's outputs are not finite.
    DataError
        An unknown column, a missing input column, or fewer rows than fitted parameters.
    """
    from scipy.optimize import least_squares

    theta0, lower, upper = _start(model, spec)
    if data.rows < len(spec.fit):
        raise DataError(
            f"{data.path}: {data.rows} data rows for {len(spec.fit)} fitted parameters "
            f"(expected at least {len(spec.fit)} rows)"
        )
    problem = _assemble(model, data, spec)
    cache: dict = {}

    def evaluate(theta):
        key = tuple(np.asarray(theta, dtype=float))
        if key not in cache:
            cache.clear()
            out = problem.residual(theta=ca.DM(key))
            cache[key] = (np.array(out["r"], dtype=float).ravel(), np.array(out["J"], dtype=float))
        return cache[key]

    r0 = evaluate(theta0)[0]
    if not np.all(np.isfinite(r0)):
        guess = ", ".join(f"{n}={v:g}" for n, v in zip(spec.fit, theta0))
        raise InputError(
            f"{data.path}: the model's outputs are not finite at the initial guess {guess} "
            "(expected a guess at which the model stays finite)"
        )
    sol = least_squares(
        lambda th: evaluate(th)[0],
        theta0,
        jac=lambda th: evaluate(th)[1],
        bounds=(lower, upper),
        method="trf",
        x_scale="jac",
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
        max_nfev=spec.max_evaluations,
    )
    theta = np.asarray(sol.x, dtype=float)
    r, jac = evaluate(theta)
    estimates, dof, sigma = _statistics(spec.fit, theta, r, jac, lower, upper)
    fitted = np.array(problem.predict(theta=theta)["y"], dtype=float)
    integration_error = None
    if problem.check is not None:
        finer = np.array(problem.check(theta=theta)["y"], dtype=float)
        integration_error = float(np.max(np.abs(finer - fitted))) if fitted.size else 0.0
    values = dict(zip(model.parameters, _full_p(model, spec).tolist()))
    values.update(zip(spec.fit, theta.tolist()))
    abscissa = data.column(TIME) if data.timed else np.arange(1.0, data.rows + 1.0)
    return FitResult(
        model=model.name,
        data=data.path,
        kind="dynamic" if data.timed else "static",
        estimates=estimates,
        parameters=values,
        residual=float(r @ r),
        rows=data.rows,
        dof=dof,
        sigma=sigma,
        converged=bool(sol.status > 0),
        message=str(sol.message),
        outputs=problem.outputs,
        abscissa=abscissa,
        measured=problem.measured.T.copy(),
        fitted=fitted.T.copy(),
        integration_error=integration_error,
    )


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


def _statistics(names, theta, r, jac, lower, upper) -> tuple[tuple[Estimate, ...], int, float | None]:
    """Standard errors sigma^2 (J^T J)^{-1} and Student-t 95 % intervals at the optimum."""
    from scipy.stats import t as student_t

    n_res, k = jac.shape
    dof = n_res - k
    ssr = float(r @ r)
    reason = None
    sigma = math.sqrt(ssr / dof) if dof > 0 else None
    cov = None
    if dof <= 0:
        reason = f"no residual degrees of freedom ({n_res} residuals for {k} parameters)"
    else:
        scale = np.linalg.norm(jac, axis=0)
        if np.any(scale == 0):
            reason = "the outputs do not depend on every fitted parameter (a zero Jacobian column)"
        else:
            js = jac / scale
            cond = np.linalg.cond(js)
            if not cond < IDENTIFIABLE_COND:
                reason = f"parameters not identifiable from these data (scaled Jacobian condition number {cond:.2g})"
            else:
                cov = (ssr / dof) * np.linalg.inv(js.T @ js) / np.outer(scale, scale)
    out = []
    for i, name in enumerate(names):
        value = float(theta[i])
        if cov is None:
            out.append(Estimate(name, value, None, None, reason))
            continue
        se = float(math.sqrt(max(cov[i, i], 0.0)))
        half = float(student_t.ppf(0.975, dof)) * se
        note = "at a bound: the interval assumes the bound is not active" if value in (lower[i], upper[i]) else None
        out.append(Estimate(name, value, se, (value - half, value + half), note))
    return tuple(out), dof, sigma


def _assemble(model: Model, data: LogData, spec: FitSpec) -> _Problem:
    """Residual and prediction Functions of theta for static rows or a time series."""
    s = model.symbols
    names = s.names()
    inputs = set(model.inputs)
    states = set(model.state)
    for what, cols in (("outputs", spec.outputs), ("ignore", spec.ignore)):
        absent = sorted(set(cols) - set(data.columns))
        if absent:
            raise InputError(f"{what}: column {absent[0]!r} is not in {data.path} (has: {', '.join(data.columns)})")
    extra = {c: ca.SX.sym(c) for c in data.columns if c not in names and c != TIME and c.isidentifier()}
    extra = {c: sym for c, sym in extra.items() if c not in spec.ignore}
    output_exprs: dict[str, ca.SX] = {}
    used_extra: set[str] = set()
    for col, text in spec.outputs.items():
        try:
            ex = parse_expression(text, {**names, **extra})
        except ExpressionError as err:
            raise InputError(f"outputs: {col}: position {err.position}: {err.message}") from None
        output_exprs[col] = ex
        used_extra |= {c for c, sym in extra.items() if ca.depends_on(ex, sym)}
    known = [c for c in data.columns if c != TIME and c not in spec.outputs and c not in spec.ignore]
    known_states = [] if data.timed else [c for c in known if c in states]
    for col in known:
        if col in inputs or col in known_states or col in used_extra:
            continue
        try:
            output_exprs[col] = parse_expression(col, names)
        except ExpressionError as err:
            kinds = "t, an input" + ("" if data.timed else ", a state")
            raise DataError(
                f"{data.where(None, col)}: unknown column: {err.message} (expected {kinds}, or an expression of "
                f"model names; map other names to model expressions with an output mapping)"
            ) from None
    if not output_exprs:
        raise DataError(f"{data.where(None)}: no measured output column (expected at least one)")
    if data.timed:
        missing = [u for u in model.inputs if u not in data.columns]
        if missing:
            raise DataError(
                f"{data.where(None)}: no column for input {missing[0]!r} "
                "(expected one column per model input in a time series)"
            )
    hidden = ca.vertcat(s.qe, s.qe_dot)
    for col, ex in output_exprs.items():
        if hidden.numel() and ca.depends_on(ex, hidden):
            raise DataError(
                f"{data.where(None, col)}: depends on an eliminated coordinate, which is not simulated "
                f"(expected an expression of {', '.join(model.state)}, inputs and parameters)"
            )
    outputs = tuple(output_exprs)
    e_names = sorted(used_extra)
    e_sym = ca.vertcat(*[extra[c] for c in e_names]) if e_names else ca.SX(0, 1)
    x_sym = ca.vertcat(s.q, s.q_dot)
    g = ca.Function(
        "g", [x_sym, s.u, s.p, e_sym], [ca.vertcat(*[output_exprs[c] for c in outputs])], ["x", "u", "p", "e"], ["y"]
    )
    measured = np.vstack([data.column(c) for c in outputs])
    columns = {c: data.column(c) for c in data.columns}
    U = _rows([u if u in known else "" for u in model.inputs], columns, data.rows)
    E = _rows(e_names, columns, data.rows)
    theta = ca.MX.sym("theta", len(spec.fit))
    p = _p_of_theta(model, spec, theta)
    P = ca.repmat(p, 1, data.rows)
    gmap = g.map(data.rows)

    def fitted(steps: int) -> ca.MX:
        X = (
            _simulate(model, spec, columns[TIME], U, p, steps)
            if data.timed
            else ca.MX(ca.DM(_rows(_state_rows(model, known_states), columns, data.rows)))
        )
        return gmap(x=X, u=ca.DM(U), p=P, e=ca.DM(E))["y"]

    y = fitted(spec.steps)
    r = ca.vec(y - ca.DM(measured))
    residual = ca.Function("residual", [theta], [r, ca.jacobian(r, theta)], ["theta"], ["r", "J"])
    predict = ca.Function("predict", [theta], [y], ["theta"], ["y"])
    check = ca.Function("check", [theta], [fitted(2 * spec.steps)], ["theta"], ["y"]) if data.timed else None
    return _Problem(residual, predict, check, measured, outputs)


def _state_rows(model: Model, given: list[str]) -> list[str]:
    """State names in x order, with those not given by the data marked empty (they are 0)."""
    return [name if name in given else "" for name in model.state]


def _rows(names, columns: dict, n: int) -> np.ndarray:
    """Stack named data columns as rows (an empty name is a row of zeros)."""
    if not names:
        return np.zeros((0, n))
    return np.vstack([columns[c] if c else np.zeros(n) for c in names])


def _p_of_theta(model: Model, spec: FitSpec, theta: ca.MX) -> ca.MX:
    p_fixed = _full_p(model, spec)
    entries = [
        theta[spec.fit.index(n)] if n in spec.fit else ca.MX(float(v)) for n, v in zip(model.parameters, p_fixed)
    ]
    return ca.vertcat(*entries)


def _simulate(model: Model, spec: FitSpec, t: np.ndarray, U: np.ndarray, p: ca.MX, steps: int) -> ca.MX:
    """States at the sample times: RK4 over each interval with the input of its first row held."""
    n_x = 2 * model.n
    f = model.dynamics.functions["f"]  # type: ignore[attr-defined]
    x, u, pp, dt = ca.MX.sym("x", n_x), ca.MX.sym("u", model.m), ca.MX.sym("p", p.shape[0]), ca.MX.sym("dt")
    h = dt / steps
    xk = x
    for _ in range(steps):
        k1 = f(x=xk, u=u, p=pp)["x_dot"]
        k2 = f(x=xk + h / 2 * k1, u=u, p=pp)["x_dot"]
        k3 = f(x=xk + h / 2 * k2, u=u, p=pp)["x_dot"]
        k4 = f(x=xk + h * k3, u=u, p=pp)["x_dot"]
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    interval = ca.Function("interval", [x, u, pp, dt], [xk], ["x", "u", "p", "dt"], ["x_next"])
    try:
        x0 = model.state_vector(dict(spec.initial))
    except ModelError as err:
        raise InputError(f"initial: {err}") from None
    n = len(t)
    if n == 1:
        return ca.MX(ca.DM(x0))
    run = interval.mapaccum("run", n - 1)
    X = run(x=ca.DM(x0), u=ca.DM(U[:, :-1]), p=ca.repmat(p, 1, n - 1), dt=ca.DM(np.diff(t)).T)["x_next"]
    return ca.horzcat(ca.DM(x0), X)
