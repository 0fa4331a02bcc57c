"""Model names and sympy expressions as Typst math.

Model names become the symbols of the thesis: ``theta`` -> ``theta`` (θ), ``psi_r`` ->
``psi_r``, ``psi_dot`` -> ``dot(psi)``, ``I1`` -> ``I_1``, ``m_p`` -> ``m_p``, ``I_theta`` ->
``I_theta``; a name of several Latin letters is set as one italic word (``italic("Iw")``),
a subscript of several letters upright (``l_"cm"``).

:func:`to_typst` prints a sympy expression by walking its tree through sympy's public
interface (``args``, ``as_ordered_terms``, ``as_coeff_mul``): sums, products with their
negative powers as fractions, powers (``sqrt`` for 1/2), and the functions of M, C, G, B and
the laws (sin, cos, tan, exp, ln, tanh, atan2, sign, |x|).  :func:`expression_typst` bounds a
long entry; Typst breaks it across lines between its terms.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # sympy is imported where an expression is printed: a cached report needs none
    import sympy as sp

GREEK = (
    "alpha beta gamma delta epsilon zeta eta theta iota kappa lambda mu nu xi pi rho sigma tau upsilon phi chi "
    "psi omega Gamma Delta Theta Lambda Xi Pi Sigma Upsilon Phi Psi Omega"
).split()

#: Terms kept of a sum before the rest is summarised as "+ ... (k more terms)".
MAX_TERMS = 24
#: Tree size above which the plain text of an expression is not written (a placeholder is).
MAX_TEXT_SIZE = 40000
#: Characters of Typst above which a single (non-sum) term is replaced by a placeholder.
MAX_ATOM_CHARS = 900
#: Characters of Typst of the sum in ``c (a + b)`` above which its parentheses may break across lines.
LONG_SUM_CHARS = 60

_FUNCTIONS = {"sin": "sin", "cos": "cos", "tan": "tan", "exp": "exp", "log": "ln", "tanh": "tanh"}
_FUNCTIONS.update({"sinh": "sinh", "cosh": "cosh", "atan": "arctan", "asin": "arcsin", "acos": "arccos"})


def _word(text: str, upright: bool) -> str:
    if text in GREEK or len(text) == 1:
        return text
    return f'"{text}"' if upright else f'italic("{text}")'


def split_name(name: str) -> tuple[str, str, list[str]]:
    """A model name as (accent, head, subscripts): ``psi_r_dot`` -> ``("dot", "psi", ["r"])``,
    ``theta_ddot`` -> ``("ddot", "theta", [])``, ``I1`` -> ``("", "I", ["1"])``.  A ``_dot`` or
    ``_ddot`` suffix is the accent; the first underscore starts the subscripts, or trailing
    digits do."""
    accent = ""
    for suffix in ("_ddot", "_dot"):
        if name.endswith(suffix) and len(name) > len(suffix):
            name, accent = name[: -len(suffix)], suffix[1:]
            break
    if "_" in name.strip("_"):
        head, sub = name.split("_", 1)
    else:
        m = re.fullmatch(r"([A-Za-z]+?)(\d+)", name)
        head, sub = (m.group(1), m.group(2)) if m else (name, "")
    return accent, head, [s for s in sub.split("_") if s]


def symbol_typst(name: str) -> str:
    """Typst math for a model name (coordinate, rate, parameter, input): see the module docstring.

    ``<q>_dot`` -> ``dot(<q>)``, ``<q>_ddot`` -> ``dot.double(<q>)`` (:func:`split_name`).
    """
    accent, head, subs = split_name(name)
    out = _word(head, upright=False) if re.fullmatch(r"[A-Za-z]+", head) else f'"{head}"'
    if accent:
        out = f"{'dot.double' if accent == 'ddot' else 'dot'}({out})"
    if subs:
        joined = ",".join(_word(s, upright=True) if s.isalpha() else s for s in subs)
        out += f"_{joined}" if len(subs) == 1 and re.fullmatch(r"[A-Za-z0-9]+", joined) else f"_({joined})"
    return out


def symbol_mathtext(name: str) -> str:
    """A model name as matplotlib mathtext for axis labels: ``psi_r_dot`` -> ``\\dot{\\psi}_{r}``,
    ``I1`` -> ``I_{1}``, ``m_p`` -> ``m_{p}`` (without dollar signs; :func:`split_name`)."""
    accent, head, subs = split_name(name)
    out = "\\" + head if head in GREEK else head
    if accent:
        out = f"\\{accent}{{{out}}}"
    if subs:
        parts = ["\\" + p if p in GREEK else (r"\mathrm{" + p + "}" if len(p) > 1 and p.isalpha() else p) for p in subs]
        out += "_{" + ",".join(parts) + "}"
    return out


def _number(value) -> str:
    import sympy as sp

    if isinstance(value, sp.Integer):
        return str(int(value))
    text = f"{float(value):.6g}"
    if "e" in text:
        mant, exp = text.split("e")
        return f"{mant} dot 10^({int(exp)})"
    return text


class _Printer:
    """One expression tree to Typst math (sympy's public tree interface only)."""

    def __init__(self, names: dict):
        self.names = names

    def __call__(self, e) -> str:
        import sympy as sp

        if isinstance(e, sp.Add):
            return self.add(e)
        if isinstance(e, sp.Mul):
            return self.mul(e)
        if isinstance(e, sp.Pow):
            return self.pow(e)
        if isinstance(e, sp.Symbol):
            return self.names.get(e) or symbol_typst(e.name)
        if isinstance(e, sp.Rational) and not isinstance(e, sp.Integer):
            return f"{'-' if e < 0 else ''}{abs(e.p)}/{e.q}"
        if isinstance(e, sp.Number):
            return _number(e)
        if isinstance(e, sp.Abs):
            return f"abs({self(e.args[0])})"
        if isinstance(e, sp.Function):
            return self.function(e)
        if e is sp.pi:
            return "pi"
        return f'"{sp.sstr(e)}"'

    def add(self, e) -> str:
        return " ".join(self.term(k, t) for k, t in enumerate(e.as_ordered_terms()))

    def term(self, k: int, term, limit: int | None = None) -> str:
        """Term ``k`` of a sum with its sign (``+ a``, ``- b``; the first only ``-``); a term
        longer than ``limit`` characters becomes a placeholder naming its size."""
        neg = term.could_extract_minus_sign()
        body = self(-term if neg else term)
        if limit is not None and len(body) > limit:
            body = _placeholder(term)
        return ("- " if neg else "+ ") + body if k else ("-" if neg else "") + body

    def factor(self, e) -> str:
        import sympy as sp

        text = self(e)
        if isinstance(e, sp.Add) or (isinstance(e, sp.Number) and e < 0) or text.startswith("-"):
            return f"({text})"
        return text

    def mul(self, e) -> str:
        import sympy as sp

        coeff, factors = e.as_coeff_mul()
        sign, coeff = ("-", -coeff) if coeff < 0 else ("", coeff)
        num, den = [], []
        if isinstance(coeff, sp.Rational):
            if coeff.p != 1:
                num.append(str(coeff.p))
            if coeff.q != 1:
                den.append(str(coeff.q))
        elif coeff != 1:
            num.append(_number(coeff))
        for f in factors:
            if isinstance(f, sp.Pow) and f.exp.is_number and f.exp < 0:
                den.append(self.factor(f.base) if f.exp == -1 else self.pow(sp.Pow(f.base, -f.exp)))
            else:
                num.append(self.factor(f))
        top = " ".join(num) or "1"
        return f"{sign}frac({top}, {' '.join(den)})" if den else sign + top

    def pow(self, e) -> str:
        import sympy as sp

        base, exp = e.base, e.exp
        if exp == sp.Rational(1, 2):
            return f"sqrt({self(base)})"
        if exp.is_number and exp < 0:
            return f"frac(1, {self(sp.Pow(base, -exp)) if exp != -1 else self(base)})"
        power = self(exp)
        power = power if re.fullmatch(r"[0-9]+|[A-Za-z]", power) else f"({power})"
        if isinstance(base, sp.Function) and base.func.__name__ in _FUNCTIONS:
            return f"{_FUNCTIONS[base.func.__name__]}^{power} ({self(base.args[0])})"
        b = self(base)
        if isinstance(base, (sp.Add, sp.Mul, sp.Pow, sp.Rational)) or (isinstance(base, sp.Number) and base < 0):
            b = f"({b})"
        return f"{b}^{power}"

    def function(self, e) -> str:
        name = e.func.__name__
        args = ", ".join(self(a) for a in e.args)
        return f"{_FUNCTIONS[name]}({args})" if name in _FUNCTIONS else f'op("{name}")({args})'


def to_typst(expr: sp.Basic, names: dict | None = None) -> str:
    """Typst math of a sympy expression with model symbol names (see :func:`symbol_typst`).

    Parameters
    ----------
    expr : sympy.Basic
    names : dict sympy.Symbol -> str, optional
        Typst per symbol; symbols not given use :func:`symbol_typst` of their name.
    """
    return _Printer(dict(names or {}))(expr)


@dataclass(frozen=True)
class Expression:
    """A readable expression: plain strings only (report data).

    ``typst`` is its Typst math, ``omitted`` the terms left out of it (0: complete), ``text``
    its ``sstr`` (complete up to :data:`MAX_TEXT_SIZE` nodes), ``latex`` sympy's LaTeX ('' when
    not complete), ``status`` how it was simplified (``simplified``, ``unchanged``, ``too
    large``) and ``size`` its tree size.
    """

    typst: str
    omitted: int = 0
    text: str = ""
    latex: str = ""
    status: str = "unchanged"
    size: int = 1

    @property
    def is_zero(self) -> bool:
        return self.text == "0"


def _placeholder(term) -> str:
    from usmc.models.symbolic import tree_size

    return f'angle.l "term of {tree_size(term)} nodes" angle.r'


def expression_typst(
    expr: sp.Expr, names: dict | None = None, status: str = "unchanged", size: int | None = None
) -> Expression:
    """Typeset a sympy expression as an :class:`Expression`.

    Its top-level sum (the expression, or the one sum factor of a product ``c (a + b)``) keeps
    at most :data:`MAX_TERMS` terms, the rest counted; a term longer than :data:`MAX_ATOM_CHARS`
    characters becomes a placeholder naming its size.  The parentheses of a long ``c (a + b)``
    are plain glyphs, so that Typst may break the line between the terms inside.
    """
    import sympy as sp

    from usmc.models.symbolic import tree_size

    printer = _Printer(dict(names or {}))
    size = tree_size(expr) if size is None else size
    text = sp.sstr(expr) if size <= MAX_TEXT_SIZE else f"<expression of {size} nodes>"
    body, rest = expr, None
    sums = [f for f in expr.args if isinstance(f, sp.Add)] if isinstance(expr, sp.Mul) else []
    if len(sums) == 1:
        body, rest = sums[0], sp.Mul(*[f for f in expr.args if f is not sums[0]])
    terms = list(body.as_ordered_terms()) if isinstance(body, sp.Add) else [body]
    omitted = max(0, len(terms) - MAX_TERMS)
    typst = " ".join(printer.term(k, term, MAX_ATOM_CHARS) for k, term in enumerate(terms[:MAX_TERMS]))
    if omitted:
        typst += f' + dots.h "({omitted} more terms)"'
    if rest is not None:
        parens = ("\\(", "\\)") if omitted or len(typst) > LONG_SUM_CHARS else ("(", ")")
        typst = ("-" if rest == -1 else printer.factor(rest) + " ") + f"{parens[0]}{typst}{parens[1]}"
    latex = sp.latex(expr) if omitted == 0 and size < 4000 else ""
    return Expression(typst, omitted, text, latex, status, size)
