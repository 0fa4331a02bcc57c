"""CasADi SX expressions to sympy, and bounded simplification, for readable reports.

The derivation stage builds M, C, G, B as SX graphs: correct, fast to evaluate, and
unreadable (``@1 = ...`` dumps of shared subexpressions).  Here an SX matrix is turned into a
sympy matrix by walking the instructions of an SX Function of it, each instruction becoming one
sympy operation on the results of earlier ones, so that shared subexpressions stay shared and
the conversion is linear in the graph's size.  Numeric constants become exact rationals when
they are one to within rounding (0.5 -> 1/2, 1/3.0 -> 1/3); parameters stay symbolic.

Simplification (:func:`simplify`) is deterministic: the same expression gives the same form on
any machine under any load.  Its work is bounded by expression size, never by time: the
holonomic definitions are written back into trigonometric arguments (``sin(R (psi_r - psi_l)
/ W)`` -> ``sin(phi)``), the expression is expanded (unless its tree exceeds
:data:`MAX_TREE_OPS`), powers of sines are reduced with sin^2 = 1 - cos^2 (at most
:data:`TRIG_ROUNDS` rounds, each kept only while the expansion stays under
:data:`MAX_EXPANDED_OPS`), and the terms are grouped by their kinematic monomials with
factored parameter coefficients.  The smallest candidate wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import casadi as ca

try:
    import sympy as sp
except ImportError as err:  # pragma: no cover - sympy is a dependency of the reports
    raise ImportError("usmc reports need sympy to typeset M, C, G, B: pip install sympy") from err

from usmc.errors import ConversionError

#: SX nodes above which an entry is shown as converted, without trying to simplify it.
MAX_SIMPLIFY_NODES = 20000
#: Tree size (sympy operations, shared subexpressions counted each time) above which an
#: entry is not expanded.
MAX_TREE_OPS = 40000
#: Tree size above which an expanded form is not reduced further.
MAX_EXPANDED_OPS = 20000
#: Tree size above which the reduced form is not factored.
MAX_FACTOR_OPS = 1500
#: Rounds of sin^2 = 1 - cos^2 reduction.
TRIG_ROUNDS = 3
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


@dataclass(frozen=True)
class Simplified:
    """Outcome of :func:`simplify`.

    Attributes
    ----------
    expr : sympy.Expr
        The simplest form found (mathematically equal to the input).
    status : str
        ``"simplified"``, ``"unchanged"`` (nothing smaller found), ``"too large"`` (not tried:
        above a size bound).
    """

    expr: sp.Expr
    status: str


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
        coeff: list[sp.Expr] = []
        mono: list[sp.Expr] = []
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


def fold_definitions(expr: sp.Expr, definitions) -> sp.Expr:
    """Write holonomic definitions back inside trigonometric arguments.

    ``sin(R (psi_r - psi_l) / W)`` becomes ``sin(phi)`` for the definition ``phi = R (psi_r -
    psi_l) / W`` (an argument equal to the definition or to its negative, after expansion).

    Parameters
    ----------
    expr : sympy.Expr
    definitions : sequence of (sympy.Symbol, sympy.Expr)
    """
    if not definitions:
        return expr
    forms = [(sym, sp.expand(value)) for sym, value in definitions]

    def match(arg):
        a = sp.expand(arg)
        for sym, value in forms:
            if a == value:
                return sym
            if a == -value:
                return -sym
        return None

    trig = (sp.sin, sp.cos, sp.tan)
    return expr.replace(
        lambda e: isinstance(e, trig) and match(e.args[0]) is not None, lambda e: e.func(match(e.args[0]))
    )


def _is_sine_power(e) -> bool:
    return bool(e.is_Pow and isinstance(e.base, sp.sin) and e.exp.is_Integer and e.exp >= 2)


def reduce_sines(expr: sp.Expr, rounds: int = TRIG_ROUNDS, limit: int = MAX_EXPANDED_OPS) -> sp.Expr:
    """Expand with sin(a)^k = (1 - cos(a)^2) sin(a)^(k-2) until nothing changes.

    At most ``rounds`` rounds; a round whose expansion exceeds ``limit`` operations is
    dropped (the previous form is returned).
    """
    for _ in range(rounds):
        if not expr.has(sp.sin):
            return expr
        out = sp.expand(
            expr.replace(_is_sine_power, lambda e: (1 - sp.cos(e.base.args[0]) ** 2) * e.base ** (e.exp - 2))
        )
        if out == expr or tree_size(out) > limit:
            return expr
        expr = out
    return expr


def simplify(expr: sp.Expr, kinematic=(), definitions=(), nodes: int | None = None) -> Simplified:
    """Simplify an expression for display, deterministically and within size bounds.

    Steps: :func:`fold_definitions`, ``expand`` (products of sums multiplied out, trig
    arguments untouched), :func:`reduce_sines`, ``factor`` (below :data:`MAX_FACTOR_OPS`) and
    :func:`collect_kinematic` of the result;
    the candidate with the fewest operations wins (the input included), the collected form
    when within 25 % of it.

    Parameters
    ----------
    expr : sympy.Expr
    kinematic : iterable of sympy.Symbol
        Coordinates and rates, for :func:`collect_kinematic`.
    definitions : sequence of (sympy.Symbol, sympy.Expr)
        Holonomic definitions to write back as their symbol.
    nodes : int, optional
        Size of the source SX graph; above :data:`MAX_SIMPLIFY_NODES` nothing is tried.

    Returns
    -------
    Simplified
    """
    if expr.is_number or expr.is_Symbol:
        return Simplified(expr, "unchanged")
    if nodes is not None and nodes > MAX_SIMPLIFY_NODES:
        return Simplified(expr, "too large")
    folded = fold_definitions(expr, definitions)
    if tree_size(folded) > MAX_TREE_OPS:
        return Simplified(folded, "too large")
    candidates = [folded]
    try:
        expanded = sp.expand(folded)
        if tree_size(expanded) > MAX_EXPANDED_OPS:
            return Simplified(folded, "too large")
        reduced = reduce_sines(expanded)
        candidates += [expanded, reduced]
        if tree_size(reduced) <= MAX_FACTOR_OPS:
            candidates.append(sp.factor(reduced))
        best = min(candidates, key=tree_size)
        if kinematic and not reduced.is_number:
            collected = collect_kinematic(reduced, kinematic)
            if tree_size(collected) <= 1.25 * tree_size(best):
                best = collected
    except (sp.PolynomialError, ValueError, TypeError, RecursionError, NotImplementedError):
        best = min(candidates, key=tree_size)  # a step sympy cannot do on this expression
    return Simplified(best, "unchanged" if best is folded and folded is expr else "simplified")


def group_by_rates(expr: sp.Expr, rates, coordinates) -> sp.Expr:
    """An expression polynomial in the rates as sum over rate monomials m_k of c_k(q) m_k (the
    form of C(q, q_dot) q_dot an engineer reads), each coefficient simplified in ``coordinates``."""
    rates = set(rates)
    groups: dict = {}
    for term in sp.Add.make_args(sp.expand(expr)):
        mono = sp.Mul(*[f for f in sp.Mul.make_args(term) if f.free_symbols & rates and f.free_symbols <= rates])
        groups.setdefault(mono, []).append(term / mono)
    parts = []
    for mono, coeffs in groups.items():
        coeff = sp.Add(*coeffs)
        if coeff != 0:
            collected = simplify(coeff, coordinates).expr
            parts.append(sp.Mul(collected, mono, evaluate=False) if mono != 1 else collected)
    return sp.Add(*parts, evaluate=False) if len(parts) > 1 else (parts[0] if parts else sp.Integer(0))


class ModelExpressions:
    """The SX expressions of one model as simplified sympy (:func:`simplify`, results kept).

    Attributes
    ----------
    symbols : dict name -> sympy.Symbol
        A real symbol per state, eliminated coordinate and its rate, parameter, input and
        holonomic definition.
    coordinates, rates : list of sympy.Symbol
        q (and the defined names, e.g. the Segbot's phi) and q_dot: the kinematic symbols
        terms are grouped by.
    definitions : list of (sympy.Symbol, sympy.Expr)
        The holonomic definitions that depend on q only, written back as their symbol.
    """

    def __init__(self, model):
        s = model.symbols
        names = list(model.state) + [c for e in model.eliminated for c in (e, e + "_dot")]
        names += list(model.parameters) + list(model.inputs) + list(s.definitions)
        self.symbols = {n: sp.Symbol(n, real=True) for n in names}
        self.coordinates = [self.symbols[n] for n in [*model.coordinates, *s.definitions]]
        self.rates = [self.symbols[n + "_dot"] for n in model.coordinates]
        self.definitions = [
            (self.symbols[name], sx_to_sympy(ex, self.symbols)[0, 0])
            for name, ex in s.definitions.items()
            if not ca.depends_on(ex, ca.vertcat(s.q_dot, s.u))
        ]
        self._done: dict = {}

    def simplified(self, sx, fold: bool = True) -> Simplified:
        """One SX entry simplified (its holonomic definitions written back when ``fold``)."""
        raw = sx_to_sympy(sx, self.symbols)[0, 0]
        if (raw, fold) not in self._done:
            defs = self.definitions if fold else ()
            self._done[raw, fold] = simplify(raw, self.coordinates + self.rates, defs, ca.n_nodes(sx))
        return self._done[raw, fold]

    def rate_grouped(self, sx) -> Simplified:
        """An entry linear or quadratic in the rates, simplified, then :func:`group_by_rates`."""
        result = self.simplified(sx)
        if result.status == "too large":
            return result
        return Simplified(group_by_rates(result.expr, self.rates, self.coordinates), "simplified")
