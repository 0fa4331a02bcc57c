"""Readable names and LaTeX for matplotlib's mathtext.

Model names become the symbols of the thesis: ``theta`` -> ``\\theta``, ``psi_r`` ->
``\\psi_{r}``, ``psi_dot`` -> ``\\dot{\\psi}``, ``I1`` -> ``I_{1}``, ``m_p`` -> ``m_{p}``,
``I_theta`` -> ``I_{\\theta}``.

Mathtext renders a subset of LaTeX: ``\\frac``, ``^``, ``_``, ``\\sin``, ``\\dot{}``, Greek
letters, ``\\left( \\right)``, ``\\operatorname``; it has no ``matrix`` environment and no line
breaking.  :func:`expression_latex` therefore returns, besides the whole expression, its
top-level terms (with a common prefix and suffix when the sum sits inside a product), so that
a page layout can break a long entry across lines and draw matrices as grids of cells.  Every
string is checked with mathtext's own parser (:func:`renders`); what does not parse is
rewritten (``\\left``/``\\right`` dropped) or replaced by a plain-text form.
"""

from __future__ import annotations

import functools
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
#: Characters of LaTeX above which a single (non-sum) expression is not typeset.
MAX_ATOM_CHARS = 900


def _part(text: str) -> str:
    if text in GREEK:
        return "\\" + text
    if len(text) > 1 and text.isalpha():
        return r"\mathrm{" + text + "}"
    return text


def symbol_latex(name: str) -> str:
    """LaTeX for a model name (coordinate, rate, parameter, input).

    ``<q>_dot`` -> ``\\dot{<q>}``, ``<q>_ddot`` -> ``\\ddot{<q>}``; the first underscore starts
    the subscript, or trailing digits do (``I1`` -> ``I_{1}``); Greek names become letters.

    Parameters
    ----------
    name : str

    Returns
    -------
    str
        Mathtext-ready LaTeX without dollar signs.
    """
    accent = ""
    for suffix, acc in (("_ddot", r"\ddot"), ("_dot", r"\dot")):
        if name.endswith(suffix) and len(name) > len(suffix):
            name, accent = name[: -len(suffix)], acc
            break
    if "_" in name.strip("_"):
        head, sub = name.split("_", 1)
    else:
        m = re.fullmatch(r"([A-Za-z]+?)(\d+)", name)
        head, sub = (m.group(1), m.group(2)) if m else (name, "")
    head_tex = "\\" + head if head in GREEK else head
    if accent:
        head_tex = f"{accent}{{{head_tex}}}"
    if sub:
        sub_tex = ",".join(_part(s) for s in sub.split("_") if s)
        return f"{head_tex}_{{{sub_tex}}}"
    return head_tex


@functools.lru_cache(maxsize=1)
def _printer_class():
    """sympy's LaTeX printer with mathtext-friendly function names."""
    from sympy.printing.latex import LatexPrinter

    class Printer(LatexPrinter):
        def _print_atan2(self, expr, exp=None):
            y, x = (self._print(a) for a in expr.args)
            tex = rf"\mathrm{{atan2}}({y},\ {x})"
            return f"{tex}^{{{exp}}}" if exp else tex

        def _print_sign(self, expr, exp=None):
            tex = rf"\mathrm{{sign}}({self._print(expr.args[0])})"
            return f"{tex}^{{{exp}}}" if exp else tex

    return Printer


def to_latex(expr: sp.Basic, names: dict | None = None) -> str:
    """LaTeX of a sympy expression with model symbol names (see :func:`symbol_latex`).

    Parameters
    ----------
    expr : sympy.Basic
    names : dict sympy.Symbol -> str, optional
        LaTeX per symbol; symbols not given use :func:`symbol_latex` of their name.
    """
    import sympy as sp

    table = {s: symbol_latex(s.name) for s in expr.free_symbols if isinstance(s, sp.Symbol)}
    table.update(names or {})
    printer = _printer_class()({"symbol_names": table, "mul_symbol": None, "fold_short_frac": False})
    # Plain parentheses: mathtext's growing delimiters cost a parse several times longer and three
    # more embedded fonts, and the entries read as well without them.
    return printer.doprint(expr).replace(r"\left(", "(").replace(r"\right)", ")")


@functools.lru_cache(maxsize=1)
def _parser():
    from matplotlib.mathtext import MathTextParser

    return MathTextParser("path")


@functools.lru_cache(maxsize=4096)
def renders(tex: str) -> bool:
    """Whether matplotlib's mathtext parses ``$tex$``."""
    from matplotlib.font_manager import FontProperties

    try:
        _parser().parse(f"${tex}$", dpi=72, prop=FontProperties(size=10))
    except (ValueError, RuntimeError):
        return False
    return True


def mathtext_safe(tex: str, fallback: str) -> str:
    """``tex`` if mathtext renders it, else with ``\\left``/``\\right`` dropped, else ``fallback``
    as upright text."""
    if renders(tex):
        return tex
    plain = tex.replace(r"\left", "").replace(r"\right", "")
    if renders(plain):
        return plain
    text = re.sub(r"([\\{}$^_#%&~])", r"\\\1", fallback).replace(" ", r"\ ")
    return r"\mathrm{" + text + "}"


@dataclass(frozen=True)
class Expression:
    """A readable expression: plain strings only (report data).

    Attributes
    ----------
    latex : str
        The whole expression in one mathtext string ('' when it is too long to typeset).
    prefix, suffix : str
        Common factor written around the sum of ``terms``: ``prefix (t1 + t2 ...) suffix``
        ('' when the expression is itself a sum or a single term).
    terms : tuple of str
        Top-level terms, each but the first with its sign (``"+ a"``, ``"- b"``): pieces at
        which a layout may break a line.
    omitted : int
        Terms left out of ``terms`` (shown as "+ ..."): 0 when complete.
    text : str
        Plain sympy form (``sstr``), complete up to :data:`MAX_TEXT_SIZE` operations.
    status : str
        How it was simplified: ``simplified``, ``unchanged``, ``too large``.
    size : int
        Tree size of the expression shown (sympy nodes).
    """

    latex: str
    terms: tuple = ()
    prefix: str = ""
    suffix: str = ""
    omitted: int = 0
    text: str = ""
    status: str = "unchanged"
    size: int = 1

    @property
    def is_zero(self) -> bool:
        return self.text == "0"

    @property
    def complete(self) -> bool:
        return self.omitted == 0 and bool(self.latex)


_SIMPLE = re.compile(r"[A-Za-z0-9_{}^ +\-.,]*")


def _checked(tex: str, fallback, trusted: bool) -> str:
    import sympy as sp

    if trusted or _SIMPLE.fullmatch(tex):
        return tex
    return mathtext_safe(tex, sp.sstr(fallback))


def _signed_terms(terms, names, trusted: bool) -> list[str]:
    out = []
    for k, term in enumerate(terms):
        neg = term.could_extract_minus_sign()
        body = -term if neg else term
        tex = _checked(to_latex(body, names), body, trusted)
        if k == 0:
            out.append(f"-{tex}" if neg else tex)
        else:
            out.append(f"- {tex}" if neg else f"+ {tex}")
    return out


def ordered_terms(expr: sp.Expr) -> list[sp.Expr]:
    """Terms of a sum in the order sympy's LaTeX printer writes them."""
    import sympy as sp

    if not isinstance(expr, sp.Add):
        return [expr]
    try:
        return list(_printer_class()()._as_ordered_terms(expr))
    except AttributeError:  # a sympy without the printer's helper: its default order
        return list(expr.as_ordered_terms())


def expression_latex(
    expr: sp.Expr, names: dict | None = None, status: str = "unchanged", size: int | None = None
) -> Expression:
    """Typeset a sympy expression as an :class:`Expression` (whole, and split into terms).

    A sum is split into its terms; a product with one sum factor, ``c * (a + b)``, into the
    prefix ``c (``, the terms of the sum and the suffix ``)``.  At most :data:`MAX_TERMS` terms
    are kept; a single term longer than :data:`MAX_ATOM_CHARS` characters of LaTeX is replaced
    by a placeholder naming its size.  The whole string is checked with mathtext's parser; when
    it fails, each piece is checked and repaired (:func:`mathtext_safe`).

    Parameters
    ----------
    expr : sympy.Expr
    names : dict sympy.Symbol -> str, optional
    status : str
        Recorded in the result (see :class:`Expression`).
    size : int, optional
        Tree size, if already known.
    """
    import sympy as sp

    from usmc.reports.expressions import tree_size

    size = tree_size(expr) if size is None else size
    text = sp.sstr(expr) if size <= MAX_TEXT_SIZE else f"<expression of {size} nodes>"
    prefix = suffix = ""
    body, rest = expr, None
    if isinstance(expr, sp.Mul):
        sums = [f for f in expr.args if isinstance(f, sp.Add)]
        if len(sums) == 1:
            body = sums[0]
            rest = sp.Mul(*[f for f in expr.args if f is not body])
    terms = ordered_terms(body) if isinstance(body, sp.Add) else [expr]
    if not isinstance(body, sp.Add):
        rest = None
    omitted = max(0, len(terms) - MAX_TERMS)
    kept = terms[:MAX_TERMS]
    whole = ""
    if omitted == 0 and size < 4000:
        whole = to_latex(expr, names)
        if len(whole) > 4 * MAX_ATOM_CHARS:
            whole = ""
        elif not (_SIMPLE.fullmatch(whole) or renders(whole)):
            whole = mathtext_safe(whole, text)
    trusted = bool(whole) and bool(_SIMPLE.fullmatch(whole) or renders(whole))
    if rest is not None:
        prefix = "-(" if rest == -1 else _checked(to_latex(rest, names), rest, trusted) + r"\,("
        suffix = ")"
    pieces = _signed_terms(kept, names, trusted)
    pieces = [p if len(p) <= MAX_ATOM_CHARS else _placeholder(kept[k]) for k, p in enumerate(pieces)]
    return Expression(
        latex=whole,
        terms=tuple(pieces),
        prefix=prefix,
        suffix=suffix,
        omitted=omitted,
        text=text,
        status=status,
        size=size,
    )


def _placeholder(term) -> str:
    from usmc.reports.expressions import tree_size

    return r"\langle\mathrm{term\ of\ %d\ nodes}\rangle" % tree_size(term)


def display_fractions(tex: str) -> str:
    r"""Set outer fractions in display size: ``\frac`` -> ``\dfrac`` unless inside a super- or
    subscript or another fraction (mathtext draws ``\frac`` at script size, hard to read)."""
    out = []
    stack: list[str] = []  # kinds of the open groups: "script", "frac", "plain"
    pending: list[str] = []  # kinds of the next groups to open (the two arguments of a \frac)
    i = 0
    while i < len(tex):
        if tex.startswith(r"\frac", i) and not tex.startswith(r"\fract", i):
            nested = any(k in ("script", "frac") for k in stack)
            out.append(r"\frac" if nested else r"\dfrac")
            pending = ["frac", "frac"] + pending
            i += len(r"\frac")
            continue
        ch = tex[i]
        if ch == "\\" and i + 1 < len(tex):
            out.append(tex[i : i + 2])
            i += 2
            continue
        if ch in "^_" and i + 1 < len(tex) and tex[i + 1] == "{":
            out.append(ch + "{")
            stack.append("script")
            i += 2
            continue
        if ch == "{":
            stack.append(pending.pop(0) if pending else "plain")
        elif ch == "}" and stack:
            stack.pop()
        out.append(ch)
        i += 1
    return "".join(out)
