"""The least-squares problem of a fit: residuals, continuity constraints and their Jacobians.

The unknowns are w = (theta, s), theta the fitted parameters and s the free entries of the
segment start states.  Each experiment (one logged file) is cut at sample indices
b_0 = 0 < b_1 < ... < b_S = n - 1 into S segments; segment j starts from its own state s_j
(the first one is the experiment's initial state x(t_0)) and is integrated over its samples by
RK4 with ``steps`` steps per interval and the input of the hold (:mod:`.hold`) evaluated at each
stage time.  The residuals are r = y_model - y_measured at every sample and output, the
constraints c_j = x_j(t_{b_{j+1}}) - s_{j+1} = 0 join the segments (multiple shooting; with one
segment there are none and the fit is single shooting).

Derivatives are exact to rounding: one CasADi Function (algorithmic differentiation through
the RK4 steps, expanded to scalar operations) gives each interval's x_{k+1} with
A_k = dx_{k+1}/dx_k and B_k = dx_{k+1}/dp, evaluated over a segment by ``mapaccum``; the
sensitivities S_k = dx_k/dw follow by the chain rule S_{k+1} = A_k S_k + B_k dp/dw, and
dr/dw = dy/dx S_k + dy/dp dp/dw at each sample (forward sensitivities, as in Bock's multiple
shooting for parameter estimation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from usmc.errors import DataError, ExpressionError, InputError
from usmc.models.expr import parse_expression
from usmc.models.model import Model
from usmc.synth.identify.data import TIME, LogData
from usmc.synth.identify.hold import hold_coefficients

#: Growth of the fastest unstable mode allowed over one automatic segment (a decade).
SEGMENT_GROWTH = 10.0


@dataclass(frozen=True)
class Series:
    """One measured output of one experiment: where its residuals sit in r."""

    experiment: int
    output: str
    start: int
    stop: int


@dataclass(frozen=True)
class Experiment:
    """One logged file as the problem sees it (time series only)."""

    path: str
    t: np.ndarray = field(repr=False)
    outputs: tuple[str, ...]
    measured: np.ndarray = field(repr=False)  # outputs x rows
    bounds: tuple[int, ...]  # segment boundaries b_0 .. b_S (sample indices)
    fixed: dict  # state name -> value fixed at t_0 (the others are estimated)
    sources: dict  # state name -> "given" | "data" | "estimated"
    guess: np.ndarray = field(repr=False)  # states x rows: a first guess of the trajectory


def output_expressions(model: Model, data: LogData, outputs, ignore) -> tuple[dict, dict, list[str], list[str]]:
    """Column -> SX expression of every measured output; extra non-model columns used; known columns.

    Returns (expressions, extra symbols, names of the extra columns used, known columns).
    """
    s = model.symbols
    names = s.names()
    inputs = set(model.inputs)
    states = set(model.state)
    for what, cols in (("outputs", outputs), ("ignore", ignore)):
        absent = sorted(set(cols) - set(data.columns))
        if absent:
            raise InputError(f"{what}: column {absent[0]!r} is not in {data.path} (has: {', '.join(data.columns)})")
    extra = {c: ca.SX.sym(c) for c in data.columns if c not in names and c != TIME and c.isidentifier()}
    extra = {c: sym for c, sym in extra.items() if c not in ignore}
    exprs: dict[str, ca.SX] = {}
    used: set[str] = set()
    for col, text in outputs.items():
        try:
            ex = parse_expression(text, {**names, **extra})
        except ExpressionError as err:
            raise InputError(f"outputs: {col}: position {err.position}: {err.message}") from None
        exprs[col] = ex
        used |= {c for c, sym in extra.items() if ca.depends_on(ex, sym)}
    known = [c for c in data.columns if c != TIME and c not in outputs and c not in ignore]
    known_states = [] if data.timed else [c for c in known if c in states]
    for col in known:
        if col in inputs or col in known_states or col in used:
            continue
        try:
            exprs[col] = parse_expression(col, names)
        except ExpressionError as err:
            kinds = "t, an input" + ("" if data.timed else ", a state")
            raise DataError(
                f"{data.where(None, col)}: unknown column: {err.message} (expected {kinds}, or an expression of "
                f"model names; map other names to model expressions with an output mapping)"
            ) from None
    if not exprs:
        raise DataError(f"{data.where(None)}: no measured output column (expected at least one)")
    if data.timed:
        missing = [u for u in model.inputs if u not in data.columns]
        if missing:
            raise DataError(
                f"{data.where(None)}: no column for input {missing[0]!r} "
                "(expected one column per model input in a time series)"
            )
    hidden = ca.vertcat(s.qe, s.qe_dot)
    for col, ex in exprs.items():
        if hidden.numel() and ca.depends_on(ex, hidden):
            raise DataError(
                f"{data.where(None, col)}: depends on an eliminated coordinate, which is not simulated "
                f"(expected an expression of {', '.join(model.state)}, inputs and parameters)"
            )
    return exprs, extra, sorted(used), known_states


def rows(names, columns: dict, n: int) -> np.ndarray:
    """Stack named data columns as rows (an empty name is a row of zeros)."""
    if not names:
        return np.zeros((0, n))
    return np.vstack([columns[c] if c else np.zeros(n) for c in names])


def state_guess(model: Model, data: LogData, exprs: dict) -> tuple[np.ndarray, set[str]]:
    """A first guess of x at every sample, and the states a column measures directly.

    A state is measured directly by a column named after it or mapped to exactly its name (the
    mean of several such columns); a rate whose coordinate is measured directly is its
    derivative by finite differences (``numpy.gradient``); other states are 0.
    """
    t = data.column(TIME)
    x = np.zeros((2 * model.n, data.rows))
    direct: set[str] = set()
    symbols = model.symbols.names()
    for i, name in enumerate(model.state):
        cols = [c for c, ex in exprs.items() if ex.is_symbolic() and ca.is_equal(ex, symbols[name])]
        if cols:
            x[i] = np.mean([data.column(c) for c in cols], axis=0)
            direct.add(name)
    for j in range(model.n):
        coordinate, rate = model.state[j], model.state[model.n + j]
        if rate not in direct and coordinate in direct and data.rows > 1:
            x[model.n + j] = np.gradient(x[j], t)
    return x, direct


def auto_segments(model: Model, t: np.ndarray, guess: np.ndarray, U: np.ndarray, p0: np.ndarray) -> int:
    """Segments so that the fastest unstable mode grows at most :data:`SEGMENT_GROWTH`-fold in one.

    lambda = max over the samples of the largest real part of the eigenvalues of df/dx at the
    guessed state, the logged input and the first-guess parameters; S = ceil(lambda T / ln 10)
    for a log of duration T (1, single shooting, when no mode grows a decade over the log).
    """
    f = model.dynamics.functions["f"]  # type: ignore[attr-defined]
    x, u, p = ca.SX.sym("x", f.size1_in(0)), ca.SX.sym("u", f.size1_in(1)), ca.SX.sym("p", f.size1_in(2))
    A = ca.Function("A", [x, u, p], [ca.jacobian(f(x, u, p), x)])
    n = t.size
    stride = max(1, n // 200)
    growth = 0.0
    for k in range(0, n, stride):
        a = np.array(A(guess[:, k], U[:, k], p0), dtype=float)
        eig = np.linalg.eigvals(a)
        if np.all(np.isfinite(eig)):
            growth = max(growth, float(np.max(eig.real)))
    duration = float(t[-1] - t[0])
    return max(1, math.ceil(growth * duration / math.log(SEGMENT_GROWTH) - 1e-12))


def segment_bounds(n: int, segments: int, min_rows: int) -> tuple[int, ...]:
    """Boundaries b_0 = 0 < ... < b_S = n - 1, equal in samples, each segment at least ``min_rows`` long."""
    segments = max(1, min(segments, (n - 1) // max(min_rows, 1)))
    return tuple(int(round(j * (n - 1) / segments)) for j in range(segments + 1))


def interval_function(model: Model, steps: int) -> ca.Function:
    """x_{k+1}, A_k = dx_{k+1}/dx_k, B_k = dx_{k+1}/dp: ``steps`` RK4 steps, u(s) = c0 + c1 s + c2 s^2 + c3 s^3."""
    f = model.dynamics.functions["f"]  # type: ignore[attr-defined]
    n_x, m, n_p = f.size1_in(0), f.size1_in(1), f.size1_in(2)
    x, c, p, h = ca.SX.sym("x", n_x), ca.SX.sym("c", 4 * m), ca.SX.sym("p", n_p), ca.SX.sym("h")
    cm = ca.reshape(c, m, 4)

    def u_at(s):
        return cm[:, 0] + s * (cm[:, 1] + s * (cm[:, 2] + s * cm[:, 3]))

    dt = h / steps
    xk = x
    for i in range(steps):
        s0 = i * dt
        k1 = f(xk, u_at(s0), p)
        k2 = f(xk + dt / 2 * k1, u_at(s0 + dt / 2), p)
        k3 = f(xk + dt / 2 * k2, u_at(s0 + dt / 2), p)
        k4 = f(xk + dt * k3, u_at(s0 + dt), p)
        xk = xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(
        "interval",
        [x, c, p, h],
        [xk, ca.jacobian(xk, x), ca.jacobian(xk, p)],
        ["x", "c", "p", "h"],
        ["x_next", "A", "B"],
    )


def p_vector(model: Model, fit: tuple[str, ...], p_fixed: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The model's parameter vector with the fitted entries taken from theta."""
    p = np.array(p_fixed, dtype=float)
    for name, value in zip(fit, theta):
        p[model.parameters.index(name)] = value
    return p


@dataclass(frozen=True)
class Layout:
    """How each experiment is cut and started: decided before assembly (see :func:`assemble`)."""

    hold: str
    fixed: dict  # state -> value at t_0
    sources: dict  # state -> "given" | "data" | "estimated"
    segments: int
    hold_source: str = "default"


@dataclass(frozen=True)
class _Log:
    """Numbers of one experiment the evaluation needs."""

    U: np.ndarray
    E: np.ndarray
    C: np.ndarray  # 4 m x (n - 1) input polynomial coefficients
    h: np.ndarray
    X_known: np.ndarray  # static rows: the states the rows give
    starts: tuple  # per segment, per state: index in w (int) or fixed value (float)
    outputs: ca.Function  # x, u, p, e -> y, Cx, Dp, mapped over the rows


@dataclass(frozen=True)
class Problem:
    """The assembled problem (see module docstring); ``names`` label the entries of w."""

    model: Model = field(repr=False)
    fit: tuple[str, ...]
    p_fixed: np.ndarray = field(repr=False)
    steps: int
    names: tuple[str, ...]
    w0: np.ndarray = field(repr=False)
    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    k: int  # number of fitted parameters (w[:k] = theta)
    series: tuple[Series, ...]
    experiments: tuple[Experiment, ...]
    start_index: tuple[dict, ...]  # per experiment: state name -> index in w of its free x(t_0)
    measured: np.ndarray = field(repr=False)  # r + measured = fitted, all series stacked
    logs: tuple[_Log, ...] = field(repr=False)
    cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def constrained(self) -> bool:
        return any(len(ex.bounds) > 2 for ex in self.experiments)

    def _accum(self, steps: int, length: int) -> ca.Function:
        key = (steps, length)
        if key not in self.cache:
            if ("interval", steps) not in self.cache:
                self.cache[("interval", steps)] = interval_function(self.model, steps)
            self.cache[key] = self.cache[("interval", steps)].mapaccum("run", length)
        return self.cache[key]

    def evaluate(self, w: np.ndarray, jacobian: bool = True, steps: int | None = None) -> dict:
        """r, J = dr/dw, c, G = dc/dw, the fitted outputs y and the states X at w (module docstring)."""
        steps = steps or self.steps
        nw, k = w.size, self.k
        model = self.model
        p = p_vector(model, self.fit, self.p_fixed, w[:k])
        fit_cols = [model.parameters.index(n) for n in self.fit]
        n_x = 2 * model.n
        r_parts, J_parts, c_parts, G_parts, y_parts, X_parts = [], [], [], [], [], []
        for ex, log in zip(self.experiments, self.logs):
            n = ex.t.size
            S = np.zeros((n, n_x, nw)) if jacobian else None
            if ex.bounds:
                X = np.zeros((n_x, n))
                cut = ex.bounds
                for j in range(len(cut) - 1):
                    a, b = cut[j], cut[j + 1]
                    x0 = np.array([w[v] if isinstance(v, int) else v for v in log.starts[j]], dtype=float)
                    X[:, a] = x0
                    if S is not None:
                        for i, v in enumerate(log.starts[j]):
                            if isinstance(v, int):
                                S[a, i, v] = 1.0
                    if b == a:
                        continue
                    out = self._accum(steps, b - a)(x0, log.C[:, a:b], np.tile(p[:, None], (1, b - a)), log.h[a:b])
                    Xs = np.array(out[0], dtype=float)
                    last = j == len(cut) - 2
                    end = b if last else b - 1
                    X[:, a + 1 : end + 1] = Xs[:, : end - a]
                    if S is not None:
                        A = np.array(out[1], dtype=float).reshape(n_x, n_x, b - a, order="F")
                        B = np.array(out[2], dtype=float).reshape(n_x, p.size, b - a, order="F")
                        Sk = S[a].copy()
                        for m in range(b - a):
                            Sk = A[:, :, m] @ Sk
                            Sk[:, :k] += B[:, fit_cols, m]
                            if a + 1 + m <= end:
                                S[a + 1 + m] = Sk
                    if not last:
                        nxt = log.starts[j + 1]
                        x_end = Xs[:, -1]
                        c_parts.append(x_end - np.array([w[v] for v in nxt], dtype=float))
                        if S is not None:
                            Gj = Sk.copy()
                            for i, v in enumerate(nxt):
                                Gj[i, v] -= 1.0
                            G_parts.append(Gj)
            else:
                X = log.X_known
            X_parts.append(X)
            out = log.outputs(X, log.U, np.tile(p[:, None], (1, n)), log.E)
            Y = np.array(out[0], dtype=float).reshape(-1, n)
            n_y = Y.shape[0]
            for i in range(n_y):
                y_parts.append(Y[i])
            r_parts.append((Y - ex.measured).ravel())
            if jacobian:
                Cx = np.array(out[1], dtype=float).reshape(n_y, n_x, n, order="F")
                Dp = np.array(out[2], dtype=float).reshape(n_y, p.size, n, order="F")
                Je = np.zeros((n_y, n, nw))
                if S is not None and ex.bounds:
                    Je += np.einsum("yxn,nxw->ynw", Cx, S)
                Je[:, :, :k] += np.transpose(Dp[:, fit_cols, :], (0, 2, 1))
                J_parts.append(Je.reshape(n_y * n, nw))
        out_d = {
            "r": np.concatenate(r_parts),
            "c": np.concatenate(c_parts) if c_parts else np.zeros(0),
            "y": np.concatenate(y_parts),
            "X": np.hstack(X_parts),
        }
        if jacobian:
            out_d["J"] = np.vstack(J_parts)
            out_d["G"] = np.vstack(G_parts) if G_parts else np.zeros((0, nw))
        return out_d


def assemble(
    model: Model,
    logs: list[LogData],
    layouts: list[Layout],
    fit: tuple[str, ...],
    p_fixed: np.ndarray,
    theta0: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray],
    outputs: dict,
    ignore: tuple[str, ...],
    steps: int,
) -> Problem:
    """The problem of the module docstring over several experiments sharing theta.

    Static rows (no ``t`` column) have no states to integrate: their outputs are algebraic in
    the row's known states and inputs, and w = theta.
    """
    names: list[str] = list(fit)
    w0: list[float] = list(theta0)
    lower, upper = list(bounds[0]), list(bounds[1])
    s = model.symbols
    x_sym = ca.vertcat(s.q, s.q_dot)
    experiments: list[Experiment] = []
    start_index: list[dict] = []
    parts: list[_Log] = []
    series: list[Series] = []
    offset = 0
    for e, (log, layout) in enumerate(zip(logs, layouts)):
        exprs, extra, used, known_states = output_expressions(model, log, outputs, ignore)
        outs = tuple(exprs)
        e_sym = ca.vertcat(*[extra[c] for c in used]) if used else ca.SX(0, 1)
        y = ca.vertcat(*[exprs[c] for c in outs])
        g = ca.Function(
            "g",
            [x_sym, s.u, s.p, e_sym],
            [y, ca.jacobian(y, x_sym), ca.jacobian(y, s.p)],
            ["x", "u", "p", "e"],
            ["y", "Cx", "Dp"],
        )
        columns = {c: log.column(c) for c in log.columns}
        n = log.rows
        U = rows([u if u in columns and u not in ignore else "" for u in model.inputs], columns, n)
        E = rows(used, columns, n)
        measured = np.vstack([log.column(c) for c in outs])
        for name in outs:
            series.append(Series(e, name, offset, offset + n))
            offset += n
        if not log.timed:
            X_known = rows([c if c in known_states else "" for c in model.state], columns, n)
            experiments.append(Experiment(log.path, np.arange(1.0, n + 1.0), outs, measured, (), {}, {}, X_known))
            start_index.append({})
            parts.append(_Log(U, E, np.zeros((4 * model.m, 0)), np.zeros(0), X_known, (), g.map(n)))
            continue
        t = columns[TIME]
        guess, _ = state_guess(model, log, exprs)
        min_rows = max(2, math.ceil(len(model.state) / max(len(outs), 1)) + 1)
        cut = segment_bounds(n, layout.segments, min_rows) if n > 1 else (0, 0)
        starts = []
        index0: dict = {}
        for j, b in enumerate(cut[:-1]):
            entries: list[int | float] = []
            for i, state in enumerate(model.state):
                if j == 0 and state in layout.fixed:
                    entries.append(float(layout.fixed[state]))
                    continue
                names.append(f"{log.path}:{state}@{t[b]:g}")
                w0.append(float(guess[i, b]))
                lower.append(-math.inf)
                upper.append(math.inf)
                if j == 0:
                    index0[state] = len(names) - 1
                entries.append(len(names) - 1)
            starts.append(tuple(entries))
        start_index.append(index0)
        C = hold_coefficients(t, U, layout.hold).reshape(4 * model.m, max(n - 1, 0))
        parts.append(_Log(U, E, C, np.diff(t), np.zeros((2 * model.n, 0)), tuple(starts), g.map(n)))
        experiments.append(
            Experiment(log.path, t, outs, measured, cut, dict(layout.fixed), dict(layout.sources), guess)
        )
    measured_all = np.concatenate([ex.measured.ravel() for ex in experiments])
    return Problem(
        model,
        tuple(fit),
        np.array(p_fixed, dtype=float),
        steps,
        tuple(names),
        np.array(w0, dtype=float),
        np.array(lower, dtype=float),
        np.array(upper, dtype=float),
        len(fit),
        tuple(series),
        tuple(experiments),
        tuple(start_index),
        measured_all,
        tuple(parts),
    )


def observable_states(model: Model, exprs: dict, guess: np.ndarray, U: np.ndarray, p0: np.ndarray) -> set[str]:
    """States the outputs can reveal: those the outputs depend on, and every state whose value
    the right-hand side of such a state depends on, to closure.  The dependence of f_i on x_j is
    df_i/dx_j not zero (relative 1e-12) at some guessed sample (a cart's position and speed, on
    which the pendulum's motion does not depend, are not among them when only the angle is
    measured)."""
    f = model.dynamics.functions["f"]  # type: ignore[attr-defined]
    x, u, p = ca.SX.sym("x", f.size1_in(0)), ca.SX.sym("u", f.size1_in(1)), ca.SX.sym("p", f.size1_in(2))
    A = ca.Function("A", [x, u, p], [ca.jacobian(f(x, u, p), x)])
    n = guess.shape[1]
    stride = max(1, n // 50)
    depends = np.zeros((x.numel(), x.numel()), dtype=bool)
    for k in range(0, n, stride):
        a = np.abs(np.array(A(guess[:, k], U[:, k], p0), dtype=float))
        depends |= a > 1e-12 * max(1.0, float(np.max(a)) if a.size else 1.0)
    s = model.symbols
    x_model = ca.vertcat(s.q, s.q_dot)
    seen = {i for i in range(x.numel()) if any(ca.depends_on(ex, x_model[i]) for ex in exprs.values())}
    frontier = list(seen)
    while frontier:
        i = frontier.pop()
        for j in np.flatnonzero(depends[i]).tolist():
            if j not in seen:
                seen.add(j)
                frontier.append(j)
    return {model.state[i] for i in seen}
