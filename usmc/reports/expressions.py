"""CasADi SX expressions to sympy, and guarded simplification, for readable reports.

The derivation stage builds M, C, G, B as SX graphs: correct, fast to evaluate, and
unreadable (``@1 = ...`` dumps of shared subexpressions).  Here an SX matrix is turned into a
sympy matrix by walking the instructions of an SX Function of it, each instruction becoming one
sympy operation on the results of earlier ones, so that shared subexpressions stay shared and
the conversion is linear in the graph's size.  Numeric constants become exact rationals when
they are one to within rounding (0.5 -> 1/2, 1/3.0 -> 1/3); parameters stay symbolic.

Simplification (:func:`simplify_guarded`) tries ``expand`` -> ``trigsimp`` and then ``factor``
and ``factor_terms`` of the result, keeps the smallest candidate, and is bounded twice: by the
size of the graph (entries above :data:`MAX_SIMPLIFY_NODES` SX nodes are not simplified) and by
wall time (a :class:`Deadline`; where ``SIGALRM`` is available in the main thread the sympy call is
interrupted, elsewhere the remaining steps are skipped once the deadline has passed).  A
failure or a timeout falls back to the best form found so far, at worst the unsimplified sympy
form, never an SX dump.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable, Mapping

import casadi as ca

try:
    import sympy as sp
except ImportError as err:  # pragma: no cover - sympy is a dependency of the reports
    raise ImportError("usmc reports need sympy to typeset M, C, G, B: pip install sympy") from err

from usmc.errors import ConversionError

#: SX nodes above which an entry is shown as converted, without trying to simplify it.
MAX_SIMPLIFY_NODES = 4000
#: Tree size (sympy operations) above which ``expand`` output is not simplified further.
MAX_EXPANDED_OPS = 6000
#: Denominators tried when recognising a floating-point constant as a rational.
MAX_DENOMINATOR = 1000


_UNARY: dict[int, Callable] = {
    ca.OP_ASSIGN: lambda a: a,
    ca.OP_NEG: lambda a: -a,
    ca.OP_SQ: lambda a: a**2,
    ca.OP_TWICE: lambda a: 2 * a,
    ca.OP_INV: lambda a: 1 / a,
    ca.OP_SQRT: sp.sqrt,
    ca.OP_EXP: sp.exp,
    ca.OP_LOG: sp.log,
    ca.OP_SIN: sp.sin,
    ca.OP_COS: sp.cos,
    ca.OP_TAN: sp.tan,
    ca.OP_ASIN: sp.asin,
    ca.OP_ACOS: sp.acos,
    ca.OP_ATAN: sp.atan,
    ca.OP_SINH: sp.sinh,
    ca.OP_COSH: sp.cosh,
    ca.OP_TANH: sp.tanh,
    ca.OP_ASINH: sp.asinh,
    ca.OP_ACOSH: sp.acosh,
    ca.OP_ATANH: sp.atanh,
    ca.OP_FABS: sp.Abs,
    ca.OP_SIGN: sp.sign,
    ca.OP_FLOOR: sp.floor,
    ca.OP_CEIL: sp.ceiling,
    ca.OP_ERF: sp.erf,
    ca.OP_EXPM1: lambda a: sp.exp(a) - 1,
    ca.OP_LOG1P: lambda a: sp.log(1 + a),
}

_BINARY: dict[int, Callable] = {
    ca.OP_ADD: lambda a, b: a + b,
    ca.OP_SUB: lambda a, b: a - b,
    ca.OP_MUL: lambda a, b: a * b,
    ca.OP_DIV: lambda a, b: a / b,
    ca.OP_POW: lambda a, b: a**b,
    ca.OP_CONSTPOW: lambda a, b: a**b,
    ca.OP_ATAN2: sp.atan2,
    ca.OP_HYPOT: lambda a, b: sp.sqrt(a**2 + b**2),
    ca.OP_FMIN: sp.Min,
    ca.OP_FMAX: sp.Max,
    ca.OP_COPYSIGN: lambda a, b: sp.Abs(a) * sp.sign(b),
}

_OP_NAMES = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}


def constant(value: float) -> sp.Expr:
    """A numeric constant as sympy: an exact rational when it is one to rounding, else a Float.

    Parameters
    ----------
    value : float

    Returns
    -------
    sympy.Expr
        ``Integer``, ``Rational`` (denominator <= :data:`MAX_DENOMINATOR`) or ``Float``.
    """
    value = float(value)
    if not math.isfinite(value):
        return {math.inf: sp.oo, -math.inf: -sp.oo}.get(value, sp.nan)
    if value == int(value) and abs(value) < 2**53:
        return sp.Integer(int(value))
    r = sp.Rational(value).limit_denominator(MAX_DENOMINATOR)
    if abs(float(r) - value) <= 4e-16 * abs(value):
        return r
    return sp.Float(value, 17)


def default_symbol(name: str) -> sp.Symbol:
    """The sympy symbol for a CasADi symbol name (real-valued, same name)."""
    return sp.Symbol(name, real=True)


def sx_to_sympy(expr, symbols: Mapping[str, sp.Symbol] | None = None) -> sp.Matrix:
    """Convert a CasADi SX expression (any shape) into a sympy Matrix of the same shape.

    Builds ``casadi.Function`` of the expression with every free symbol as a scalar input
    and replays its instructions (``instruction_id``, ``instruction_input``,
    ``instruction_output``, ``instruction_constant``) on sympy objects.

    Parameters
    ----------
    expr : casadi.SX, shape (r, c)
    symbols : mapping str -> sympy.Symbol, optional
        Sympy symbol per CasADi symbol name; missing names get :func:`default_symbol`.

    Returns
    -------
    sympy.Matrix, shape (r, c)
        Structural zeros are 0.

    Raises
    ------
    ConversionError
        For an operation with no sympy counterpart (e.g. a call node).
    """
    expr = ca.SX(expr)
    rows, cols = expr.shape
    free = ca.symvar(expr)
    table = dict(symbols or {})
    inputs = [table.get(s.name()) or default_symbol(s.name()) for s in free]
    flat = ca.densify(ca.vec(expr))
    fun = ca.Function("readable", free, [flat])
    work: dict[int, sp.Expr] = {}
    out: list[sp.Expr] = [sp.Integer(0)] * (rows * cols)
    for k in range(fun.n_instructions()):
        op = fun.instruction_id(k)
        arg = fun.instruction_input(k)
        res = fun.instruction_output(k)
        if op == ca.OP_INPUT:
            work[res[0]] = inputs[arg[0]]
        elif op == ca.OP_OUTPUT:
            out[res[1]] = work[arg[0]]
        elif op == ca.OP_CONST:
            work[res[0]] = constant(fun.instruction_constant(k))
        elif op in _UNARY:
            work[res[0]] = _UNARY[op](work[arg[0]])
        elif op in _BINARY:
            work[res[0]] = _BINARY[op](work[arg[0]], work[arg[1]])
        else:
            raise ConversionError(f"cannot convert the CasADi operation {_OP_NAMES.get(op, op)} to sympy")
    # ca.vec stacks column by column.
    return sp.Matrix(rows, cols, lambda i, j: out[j * rows + i])


def tree_size(expr: sp.Basic) -> int:
    """Number of nodes of the expression as a tree (shared subexpressions counted each time).

    Computed on the DAG with memoisation, so it is cheap even when the result is huge.
    """
    memo: dict[int, int] = {}
    stack = [expr]
    while stack:
        node = stack[-1]
        key = id(node)
        if key in memo:
            stack.pop()
            continue
        pending = [a for a in node.args if id(a) not in memo]
        if pending:
            stack.extend(pending)
            continue
        memo[key] = 1 + sum(memo[id(a)] for a in node.args)
        stack.pop()
    return memo[id(expr)]


class TimeLimit(BaseException):
    """Raised inside a guarded sympy call when its time is up (not an ``Exception``, so that
    sympy's internal ``except Exception`` blocks do not swallow it)."""


class Deadline:
    """A wall-clock budget shared by several guarded calls.

    Parameters
    ----------
    seconds : float
        Total budget from now.
    """

    def __init__(self, seconds: float):
        self.seconds = float(seconds)
        self.end = time.monotonic() + self.seconds

    def remaining(self) -> float:
        return self.end - time.monotonic()

    @property
    def expired(self) -> bool:
        return self.remaining() <= 0.0


def _can_alarm() -> bool:
    return hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()


@contextmanager
def time_limit(seconds: float):
    """Interrupt the body with :class:`TimeLimit` after ``seconds`` (SIGALRM, main thread only).

    Elsewhere the body runs to completion; callers then rely on the size guards.
    """
    if seconds <= 0:
        raise TimeLimit()
    if not _can_alarm():
        yield
        return

    def _raise(signum, frame):
        raise TimeLimit()

    previous = signal.signal(signal.SIGALRM, _raise)
    old_timer = signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if old_timer[0] > 0:  # someone else's timer was running: give it back what is left
            signal.setitimer(signal.ITIMER_REAL, max(old_timer[0] - seconds, 1e-3), old_timer[1])


@dataclass(frozen=True)
class Simplified:
    """Outcome of :func:`simplify_guarded`.

    Attributes
    ----------
    expr : sympy.Expr
        The simplest form found (mathematically equal to the input).
    status : str
        ``"simplified"``, ``"unchanged"`` (nothing smaller found), ``"too large"`` (not tried:
        above the size guard), ``"time limit"`` (stopped early; best form so far).
    seconds : float
        Time spent.
    """

    expr: sp.Expr
    status: str
    seconds: float


def _score(expr: sp.Expr) -> int:
    return tree_size(expr)


def collect_kinematic(expr: sp.Expr, kinematic) -> sp.Expr:
    """Group an expanded sum by its kinematic monomials, with factored parameter coefficients.

    Each term is split into a part in the ``kinematic`` symbols (coordinates, rates: the
    monomial, trig functions included) and a parameter part; the parameter parts of equal
    monomials are summed and factored, and monomials whose coefficients agree up to sign
    share them: ``a (psi_r_dot - psi_l_dot) sin(2 theta) + b theta_dot sin(theta)``, the way
    M and C are written by hand.

    Parameters
    ----------
    expr : sympy.Expr
    kinematic : iterable of sympy.Symbol
    """
    kin = set(kinematic)
    groups: dict[sp.Expr, list[sp.Expr]] = {}
    for term in sp.Add.make_args(sp.expand(expr)):
        coeff, mono = [], []
        for f in sp.Mul.make_args(term):
            (mono if f.free_symbols & kin else coeff).append(f)
        groups.setdefault(sp.Mul(*mono), []).append(sp.Mul(*coeff))
    by_coeff: dict[sp.Expr, sp.Expr] = {}
    for mono, parts in groups.items():
        c = sp.factor(sp.Add(*parts))
        if c == 0:
            continue
        key, sign = (-c, -1) if c.could_extract_minus_sign() else (c, 1)
        by_coeff[key] = by_coeff.get(key, sp.Integer(0)) + sign * mono
    return sp.Add(*[c * sp.factor(m) for c, m in by_coeff.items()])


def simplify_guarded(
    expr: sp.Expr, deadline: Deadline, per_entry: float = 3.0, nodes: int | None = None, kinematic=()
) -> Simplified:
    """Simplify an expression for display within a time budget.

    Steps: ``expand`` (products of sums multiplied out, trig arguments untouched),
    ``trigsimp`` (sin^2 + cos^2 = 1 and friends), then ``factor`` and ``factor_terms`` of that
    and, given the kinematic symbols, :func:`collect_kinematic`; the candidate with the fewest
    operations wins (the input included), a collected form when within 25 % of it.

    Parameters
    ----------
    expr : sympy.Expr
    deadline : Deadline
        Shared budget; each step also gets at most ``per_entry`` seconds.
    per_entry : float
        Seconds allowed for this entry.
    nodes : int, optional
        Size of the source SX graph; above :data:`MAX_SIMPLIFY_NODES` nothing is tried.
    kinematic : iterable of sympy.Symbol
        Coordinates and rates, for :func:`collect_kinematic`.

    Returns
    -------
    Simplified
    """
    start = time.monotonic()
    collected = None
    if expr.is_number or expr.is_Symbol:
        return Simplified(expr, "unchanged", 0.0)
    if nodes is not None and nodes > MAX_SIMPLIFY_NODES:
        return Simplified(expr, "too large", 0.0)
    size = tree_size(expr)
    candidates = [expr] if size <= MAX_EXPANDED_OPS else []
    status = "simplified"
    stop = min(start + per_entry, deadline.end)
    try:
        with time_limit(stop - time.monotonic()):
            expanded = sp.expand(expr)
            if tree_size(expanded) > MAX_EXPANDED_OPS:
                raise _TooLarge()
            candidates.append(expanded)
            trig = sp.trigsimp(expanded)
            candidates.append(trig)
            if time.monotonic() < stop:
                candidates.append(sp.factor_terms(trig))
            if time.monotonic() < stop:
                candidates.append(sp.factor(trig))
            if kinematic and time.monotonic() < stop:
                collected = collect_kinematic(trig, kinematic)
    except TimeLimit:
        status = "time limit"
    except _TooLarge:
        status = "too large"
    except (sp.PolynomialError, ValueError, TypeError, RecursionError, NotImplementedError):
        pass  # a step sympy cannot do on this expression: keep what we have
    if not candidates:
        return Simplified(expr, status if status != "simplified" else "too large", time.monotonic() - start)
    best = min(candidates, key=_score)
    if collected is not None and _score(collected) <= 1.25 * _score(best):
        best = collected
    if status == "simplified" and best is expr:
        status = "unchanged"
    return Simplified(best, status, time.monotonic() - start)


class _TooLarge(Exception):
    pass
