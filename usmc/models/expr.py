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
"""

from __future__ import annotations

import math
import re
from typing import Callable, Mapping

import casadi as ca

from usmc.errors import ExpressionError

#: Allowed functions: name -> (arity, implementation on SX).
FUNCTIONS: dict[str, tuple[int, Callable]] = {
    "sin": (1, ca.sin),
    "cos": (1, ca.cos),
    "tan": (1, ca.tan),
    "asin": (1, ca.asin),
    "acos": (1, ca.acos),
    "atan": (1, ca.atan),
    "atan2": (2, ca.atan2),
    "sinh": (1, ca.sinh),
    "cosh": (1, ca.cosh),
    "tanh": (1, ca.tanh),
    "exp": (1, ca.exp),
    "log": (1, ca.log),
    "sqrt": (1, ca.sqrt),
    "abs": (1, ca.fabs),
}
CONSTANTS = {"pi": math.pi}

_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/^(),]))"
)


def _tokenize(text: str) -> list[tuple[str, str, int]]:
    tokens = []
    pos = 0
    while pos < len(text):
        if text[pos:].strip() == "":
            break
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            # Reported when the parser reaches it, so earlier problems (a forbidden call) win.
            bad = pos + (len(text[pos:]) - len(text[pos:].lstrip()))
            tokens.append(("bad", text[bad], bad))
            break
        kind = m.lastgroup
        start = m.start(kind)
        tokens.append((kind, m.group(kind), start))
        pos = m.end()
    tokens.append(("end", "", len(text)))
    return tokens


class _Parser:
    def __init__(self, text: str, names: Mapping[str, ca.SX]):
        self.text = text
        self.names = names
        self.tokens = _tokenize(text)
        self.i = 0

    def peek(self):
        return self.tokens[self.i]

    def take(self):
        tok = self.tokens[self.i]
        if tok[0] == "bad":
            raise ExpressionError(f"unexpected character {tok[1]!r}", tok[2])
        self.i += 1
        return tok

    def expect(self, value: str):
        kind, val, pos = self.take()
        if val != value:
            found = "end of expression" if kind == "end" else repr(val)
            raise ExpressionError(f"expected {value!r}, found {found}", pos)

    def parse(self) -> ca.SX:
        if self.peek()[0] == "end":
            raise ExpressionError("empty expression", 0)
        value = self.expr()
        kind, val, pos = self.take()
        if kind != "end":
            raise ExpressionError(f"unexpected {val!r}", pos)
        return value

    def expr(self):
        value = self.term()
        while self.peek()[1] in ("+", "-"):
            op = self.take()[1]
            rhs = self.term()
            value = value + rhs if op == "+" else value - rhs
        return value

    def term(self):
        value = self.unary()
        while self.peek()[1] in ("*", "/"):
            op = self.take()[1]
            rhs = self.unary()
            value = value * rhs if op == "*" else value / rhs
        return value

    def unary(self):
        if self.peek()[1] in ("+", "-"):
            op = self.take()[1]
            value = self.unary()
            return -value if op == "-" else value
        return self.power()

    def power(self):
        base = self.atom()
        if self.peek()[1] in ("**", "^"):
            self.take()
            exponent = self.unary()
            return _power(base, exponent)
        return base

    def atom(self):
        kind, val, pos = self.take()
        if kind == "num":
            return ca.SX(float(val))
        if kind == "name":
            if self.peek()[1] == "(":
                return self.call(val, pos)
            if val in self.names:
                return self.names[val]
            if val in CONSTANTS:
                return ca.SX(CONSTANTS[val])
            if val in FUNCTIONS:
                raise ExpressionError(f"function {val!r} used without arguments", pos)
            raise ExpressionError(f"unknown name {val!r}", pos)
        if val == "(":
            value = self.expr()
            self.expect(")")
            return value
        found = "end of expression" if kind == "end" else repr(val)
        raise ExpressionError(f"unexpected {found}", pos)

    def call(self, name: str, pos: int):
        if name not in FUNCTIONS:
            allowed = ", ".join(FUNCTIONS)
            raise ExpressionError(f"call of {name!r} is not allowed (allowed: {allowed})", pos)
        arity, fn = FUNCTIONS[name]
        self.expect("(")
        args = [self.expr()]
        while self.peek()[1] == ",":
            self.take()
            args.append(self.expr())
        self.expect(")")
        if len(args) != arity:
            raise ExpressionError(f"{name} takes {arity} argument(s), got {len(args)}", pos)
        return fn(*args)


def _power(base, exponent):
    # Integer powers as repeated products keep the expression graph polynomial and exact.
    if exponent.is_constant():
        e = float(exponent)
        if e == int(e) and 0 <= e <= 8:
            return ca.constpow(base, int(e)) if e > 2 else (base * base if e == 2 else (base if e == 1 else ca.SX(1.0)))
    return base**exponent


def parse_expression(text: str, names: Mapping[str, ca.SX]) -> ca.SX:
    """Parse ``text`` into a scalar SX expression over ``names``.

    Parameters
    ----------
    text : str
        Expression in Python arithmetic syntax (``**`` or ``^`` for power).
    names : mapping of str to casadi.SX
        The declared symbols and definitions the expression may use.

    Raises
    ------
    ExpressionError
        With the 0-based position of the problem.
    """
    if isinstance(text, bool) or not isinstance(text, (str, int, float)):
        raise ExpressionError(f"expected an expression string or a number, got {type(text).__name__}", 0)
    if isinstance(text, (int, float)):
        return ca.SX(float(text))
    return _Parser(text, names).parse()


def parse_assignments(text: str, what: str = "--at") -> dict[str, float]:
    """Parse ``"name=value,name=value"`` where each value is a constant expression (``pi/2``).

    Raises
    ------
    ExpressionError
        Naming the item and the position of the problem, e.g. ``--at: item 2 'theta=': empty value``.
    """
    values: dict[str, float] = {}
    text = (text or "").strip()
    if not text:
        return values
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
            number = parse_expression(value, {})
        except ExpressionError as err:
            where = start + len(name) + 1 + err.position
            raise ExpressionError(f"{what}: {name}: position {where}: {err.message}", where) from None
        values[name] = float(ca.evalf(number))
    return values
