"""Restricted expression parser: strings of Python arithmetic to CasADi SX, never ``eval``.

Grammar (precedence low to high, as in Python)::

    expr   := term (('+' | '-') term)*
    term   := unary (('*' | '/') unary)*
    unary  := ('+' | '-') unary | power
    power  := atom (('**' | '^') unary)?        # right-associative, binds tighter than unary
    atom   := NUMBER | NAME | NAME '(' expr (',' expr)* ')' | '(' expr ')'

``**`` and ``^`` both mean power.  Names must be declared (coordinates, velocities,
parameters, definitions, inputs) or be the constant ``pi``; calls are limited to
:data:`FUNCTIONS`.  Anything else raises :class:`~usmc.errors.ExpressionError` carrying the
0-based character position of the offending token.

Limits guard the parser's work, not the length a symbolic tool writes: an expression nests at
most :data:`MAX_DEPTH` levels (each parenthesis, function call, unary sign and power exponent is
one level) and has at most :data:`MAX_TOKENS` tokens; tokens are scanned as the parser asks for
them, so a violation is refused after the tokens before it, not after reading the whole text.
Parsing and the SX graph are linear in the length (a definition used twice is one shared node,
so definitions built on definitions do not grow exponentially).  :data:`MAX_LENGTH` bounds the
text's memory.  Constant sub-expressions are folded in IEEE double precision as they are parsed; a
number literal, a constant sub-expression or a constant result that is not finite
(``1e999``, ``1/0``, ``0/0``, ``sqrt(-1)``, ``log(0)``, ``9**9**9**9``, a 400-digit integer) is
an error at its position, and so is a division by a constant zero.
"""

from __future__ import annotations

import math
import re
from typing import Callable, Mapping, Union

import casadi as ca
import numpy as np

from usmc.errors import ExpressionError

#: Longest expression accepted, in characters: a bound on memory only.  Machine-written
#: energies of a modest robot run to 10^5 - 10^6 characters; parsing is linear in the length.
MAX_LENGTH = 50_000_000
#: Most tokens accepted in one expression: the parse's work (and so its time) is proportional to
#: the tokens scanned (about 10^5 tokens per second of SX construction).
MAX_TOKENS = 5_000_000
#: Deepest nesting accepted (parentheses, calls, unary signs and power exponents each count one).
MAX_DEPTH = 100

#: Allowed functions: name -> (arity, implementation on SX, implementation on floats).
FUNCTIONS: dict[str, tuple[int, Callable, Callable]] = {
    "sin": (1, ca.sin, np.sin),
    "cos": (1, ca.cos, np.cos),
    "tan": (1, ca.tan, np.tan),
    "asin": (1, ca.asin, np.arcsin),
    "acos": (1, ca.acos, np.arccos),
    "atan": (1, ca.atan, np.arctan),
    "atan2": (2, ca.atan2, np.arctan2),
    "sinh": (1, ca.sinh, np.sinh),
    "cosh": (1, ca.cosh, np.cosh),
    "tanh": (1, ca.tanh, np.tanh),
    "exp": (1, ca.exp, np.exp),
    "log": (1, ca.log, np.log),
    "sqrt": (1, ca.sqrt, np.sqrt),
    "abs": (1, ca.fabs, np.abs),
}
CONSTANTS = {"pi": math.pi}

_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/^(),]))"
)

# A parsed value: a Python float while constant (folded exactly as IEEE doubles), SX otherwise.
_Value = Union[float, ca.SX]


class _Tokens:
    """The tokens of a text, scanned on demand (so a refusal early in a long text is immediate).

    Each token is ``(kind, text, position)``; the last is ``("end", "", len(text))``.  Counting
    them as they are scanned bounds the parse's work (:data:`MAX_TOKENS`).
    """

    def __init__(self, text: str):
        self.text = text
        self.end = len(text.rstrip())
        self.pos = 0
        self.count = 0
        self.head = self._scan()

    def _scan(self) -> tuple[str, str, int]:
        text, pos = self.text, self.pos
        if pos >= self.end:
            return ("end", "", len(text))
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            # Reported when the parser reaches it, so earlier problems (a forbidden call) win.
            bad = pos + (len(text) - pos - len(text[pos:].lstrip()))
            self.pos = self.end
            return ("bad", text[bad], bad)
        self.count += 1
        if self.count > MAX_TOKENS:
            raise ExpressionError(f"more than {MAX_TOKENS} tokens (expected at most {MAX_TOKENS})", m.start())
        kind = m.lastgroup or ""
        self.pos = m.end()
        return (kind, m.group(kind), m.start(kind))

    def peek(self) -> tuple[str, str, int]:
        return self.head

    def take(self) -> tuple[str, str, int]:
        tok = self.head
        if tok[0] != "end":
            self.head = self._scan() if tok[0] != "bad" else ("end", "", len(self.text))
        return tok


def _fold(fn: Callable, args: tuple[float, ...], what: str, pos: int) -> float:
    with np.errstate(all="ignore"):
        value = float(fn(*args))
    if not math.isfinite(value):
        raise ExpressionError(f"{what} is not finite ({value!r}; expected a finite value)", pos)
    return value


def _binary(op: str, a: _Value, b: _Value, pos: int) -> _Value:
    if isinstance(b, float) and b == 0.0 and op == "/":
        raise ExpressionError("division by zero", pos)
    if isinstance(a, float) and isinstance(b, float):
        fn = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}[op]
        return _fold(fn, (a, b), f"'{op}' of constants", pos)
    if op == "+":
        return a + b
    if op == "-":
        return a - b
    return a * b if op == "*" else a / b


class _Parser:
    def __init__(self, text: str, names: Mapping[str, ca.SX]):
        self.text = text
        self.names = names
        self.tokens = _Tokens(text)
        self.depth = 0

    def peek(self):
        return self.tokens.peek()

    def take(self):
        tok = self.tokens.take()
        if tok[0] == "bad":
            raise ExpressionError(f"unexpected character {tok[1]!r}", tok[2])
        return tok

    def expect(self, value: str):
        kind, val, pos = self.take()
        if val != value:
            found = "end of expression" if kind == "end" else repr(val)
            raise ExpressionError(f"expected {value!r}, found {found}", pos)

    def enter(self, pos: int):
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise ExpressionError(f"nested deeper than {MAX_DEPTH} levels (expected at most {MAX_DEPTH})", pos)

    def parse(self) -> _Value:
        if self.peek()[0] == "end":
            raise ExpressionError("empty expression", 0)
        value = self.expr()
        kind, val, pos = self.take()
        if kind != "end":
            raise ExpressionError(f"unexpected {val!r}", pos)
        return value

    def expr(self) -> _Value:
        value = self.term()
        while self.peek()[1] in ("+", "-"):
            _, op, pos = self.take()
            value = _binary(op, value, self.term(), pos)
        return value

    def term(self) -> _Value:
        value = self.unary()
        while self.peek()[1] in ("*", "/"):
            _, op, pos = self.take()
            value = _binary(op, value, self.unary(), pos)
        return value

    def unary(self) -> _Value:
        if self.peek()[1] in ("+", "-"):
            _, op, pos = self.take()
            self.enter(pos)
            value = self.unary()
            self.depth -= 1
            return -value if op == "-" else value
        return self.power()

    def power(self) -> _Value:
        base = self.atom()
        if self.peek()[1] in ("**", "^"):
            _, _, pos = self.take()
            self.enter(pos)
            exponent = self.unary()
            self.depth -= 1
            return _power(base, exponent, pos)
        return base

    def atom(self) -> _Value:
        kind, val, pos = self.take()
        if kind == "num":
            number = float(val)
            if not math.isfinite(number):
                shown = val if len(val) <= 20 else val[:20] + "..."
                raise ExpressionError(f"number {shown} is too large (expected a finite double)", pos)
            return number
        if kind == "name":
            if self.peek()[1] == "(":
                return self.call(val, pos)
            if val in self.names:
                return self.names[val]
            if val in CONSTANTS:
                return CONSTANTS[val]
            if val in FUNCTIONS:
                raise ExpressionError(f"function {val!r} used without arguments", pos)
            raise ExpressionError(f"unknown name {val!r}", pos)
        if val == "(":
            self.enter(pos)
            value = self.expr()
            self.expect(")")
            self.depth -= 1
            return value
        found = "end of expression" if kind == "end" else repr(val)
        raise ExpressionError(f"unexpected {found}", pos)

    def call(self, name: str, pos: int) -> _Value:
        if name not in FUNCTIONS:
            allowed = ", ".join(FUNCTIONS)
            raise ExpressionError(f"call of {name!r} is not allowed (allowed: {allowed})", pos)
        arity, fn, fn_num = FUNCTIONS[name]
        self.expect("(")
        self.enter(pos)
        args = [self.expr()]
        while self.peek()[1] == ",":
            self.take()
            args.append(self.expr())
        self.expect(")")
        self.depth -= 1
        if len(args) != arity:
            raise ExpressionError(f"{name} takes {arity} argument(s), got {len(args)}", pos)
        if all(isinstance(a, float) for a in args):
            return _fold(fn_num, tuple(float(a) for a in args), f"{name}(...) of constants", pos)
        return fn(*[ca.SX(a) for a in args])


def _power(base: _Value, exponent: _Value, pos: int) -> _Value:
    if isinstance(base, float) and isinstance(exponent, float):
        return _fold(np.power, (base, exponent), "power of constants", pos)
    if isinstance(exponent, float):
        # Integer powers as repeated products keep the expression graph polynomial and exact.
        if exponent == int(exponent) and 0 <= exponent <= 8:
            e = int(exponent)
            return ca.constpow(base, e) if e > 2 else (base * base if e == 2 else (base if e == 1 else ca.SX(1.0)))
    return ca.SX(base) ** ca.SX(exponent)


def _check_text(text: object) -> str | float:
    if isinstance(text, bool) or not isinstance(text, (str, int, float)):
        raise ExpressionError(f"expected an expression string or a number, got {type(text).__name__}", 0)
    if isinstance(text, (int, float)):
        try:
            value = float(text)
        except OverflowError:
            raise ExpressionError("number is too large (expected a finite double)", 0) from None
        if not math.isfinite(value):
            raise ExpressionError(f"number {value!r} is not finite (expected a finite value)", 0)
        return value
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"expression is {len(text)} characters long (expected at most {MAX_LENGTH})", 0)
    return text


def parse_expression(text: object, names: Mapping[str, ca.SX]) -> ca.SX:
    """Parse ``text`` into a scalar SX expression over ``names``.

    Parameters
    ----------
    text : str or float
        Expression in Python arithmetic syntax (``**`` or ``^`` for power), or a finite number.
    names : mapping of str to casadi.SX
        The declared symbols and definitions the expression may use.

    Raises
    ------
    ExpressionError
        With the 0-based position of the problem (see the module docstring for the limits).
    """
    checked = _check_text(text)
    if isinstance(checked, float):
        return ca.SX(checked)
    value = _Parser(checked, names).parse()
    out = ca.SX(value)
    if out.is_constant() and not math.isfinite(float(out)):
        raise ExpressionError(f"expression evaluates to {float(out)!r} (expected a finite value)", 0)
    return out


def parse_number(text: object) -> float:
    """A constant expression (``"2*pi/0.5"``) or number as a finite float.

    Raises
    ------
    ExpressionError
        When ``text`` is not a constant expression or its value is not finite.
    """
    checked = _check_text(text)
    if isinstance(checked, float):
        return checked
    value = _Parser(checked, {}).parse()
    if not isinstance(value, float):  # pragma: no cover - no names are declared
        value = float(ca.evalf(value))
    return value


def parse_assignments(text: str, what: str = "values") -> dict[str, float]:
    """Parse ``"name=value,name=value"`` where each value is a constant expression (``pi/2``).

    Every value must be finite: ``1/0``, ``1e999-1e999`` or ``sqrt(-1)`` is an error naming the key.

    Raises
    ------
    ExpressionError
        Naming the item and the position of the problem, e.g. ``what: item 2 'theta=': empty value``.
    """
    values: dict[str, float] = {}
    text = (text or "").strip()
    if not text:
        return values
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"{what}: {len(text)} characters (expected at most {MAX_LENGTH})", 0)
    offset = 0
    for index, item in enumerate(text.split(","), start=1):
        start = offset
        offset += len(item) + 1
        if "=" not in item:
            raise ExpressionError(f"{what}: item {index} {item.strip()!r} at position {start} is not name=value", start)
        name, value = item.split("=", 1)
        name = name.strip()
        if not name.isidentifier():
            raise ExpressionError(f"{what}: item {index} {item.strip()!r}: {name!r} is not a name", start)
        if name in values:
            raise ExpressionError(f"{what}: {name!r} is given twice", start)
        if not value.strip():
            raise ExpressionError(f"{what}: item {index} {item.strip()!r}: empty value", start)
        try:
            values[name] = parse_number(value)
        except ExpressionError as err:
            where = start + len(name) + 1 + err.position
            raise ExpressionError(f"{what}: {name}: position {where}: {err.message}", where) from None
    return values
