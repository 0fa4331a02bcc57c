"""CasADi SX scalars as model-file expression text, and a model table as TOML text.

:func:`sx_text` writes an SX expression in the grammar of docs/model-file.md (``+ - * / ^``,
``sin cos tan ... atan2``), so that parsing the text gives the same expression tree: the
operands of equal precedence on the right keep their parentheses, numbers are written with
``repr`` (exact doubles).  :func:`model_toml` writes the table
:func:`usmc.models.toml_model.model_from_dict` reads.
"""

from __future__ import annotations

import json

import casadi as ca

from usmc.errors import ModelError

_UNARY = {
    ca.OP_SIN: "sin",
    ca.OP_COS: "cos",
    ca.OP_TAN: "tan",
    ca.OP_ASIN: "asin",
    ca.OP_ACOS: "acos",
    ca.OP_ATAN: "atan",
    ca.OP_SINH: "sinh",
    ca.OP_COSH: "cosh",
    ca.OP_TANH: "tanh",
    ca.OP_EXP: "exp",
    ca.OP_LOG: "log",
    ca.OP_SQRT: "sqrt",
    ca.OP_FABS: "abs",
}
_BINARY = {ca.OP_ADD: ("+", 1), ca.OP_SUB: ("-", 1), ca.OP_MUL: ("*", 2), ca.OP_DIV: ("/", 2)}
_ATOM = 5


def _number(v: float) -> str:
    if v == int(v) and abs(v) < 1e15:
        return str(int(v))
    return repr(float(v))


def sx_text(expr) -> str:
    """The expression text of an SX scalar (see the module docstring).

    Raises
    ------
    ModelError
        For an operation the model-file grammar has no word for.
    """
    e = ca.SX(expr)
    if e.shape != (1, 1):
        raise ModelError(f"expected a scalar expression, got shape {e.shape}")
    return _text(e[0, 0])[0]


def _text(e) -> tuple[str, int]:
    """(text, precedence): 1 sum, 2 product, 3 unary minus, 4 power, 5 atom."""
    if e.is_constant():
        v = float(e)
        return (_number(v), _ATOM) if v >= 0 else (f"-{_number(-v)}", 3)
    if e.is_symbolic():
        return e.name(), _ATOM
    op = e.op()
    if op in _BINARY:
        sign, prec = _BINARY[op]
        left, lp = _text(e.dep(0))
        right, rp = _text(e.dep(1))
        if lp < prec:
            left = f"({left})"
        if rp <= prec or right.startswith("-"):  # no "a--b", "a+-b", "a*-b"
            right = f"({right})"
        return f"{left}{sign}{right}", prec
    if op == ca.OP_NEG:
        inner, ip = _text(e.dep(0))
        return (f"-{inner}" if ip >= 4 else f"-({inner})"), 3
    if op == ca.OP_SQ:
        inner, ip = _text(e.dep(0))
        return (f"{inner}^2" if ip >= _ATOM else f"({inner})^2"), 4
    if op == ca.OP_TWICE:
        inner, ip = _text(e.dep(0))
        return (f"2*{inner}" if ip > 2 else f"2*({inner})"), 2
    if op == ca.OP_INV:
        inner, ip = _text(e.dep(0))
        return (f"1/{inner}" if ip > 2 else f"1/({inner})"), 2
    if op in (ca.OP_POW, ca.OP_CONSTPOW):
        base, bp = _text(e.dep(0))
        power, pp = _text(e.dep(1))
        return f"{base if bp >= _ATOM else f'({base})'}^({power})", 4
    if op in _UNARY:
        return f"{_UNARY[op]}({_text(e.dep(0))[0]})", _ATOM
    if op == ca.OP_ATAN2:
        return f"atan2({_text(e.dep(0))[0]}, {_text(e.dep(1))[0]})", _ATOM
    raise ModelError(f"operation {op} has no model-file spelling (expression {str(e)[:60]})")


def _value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, (list, tuple)):
        if v and isinstance(v[0], (list, tuple)):
            rows = ",\n".join("    " + _value(r) for r in v)
            return f"[\n{rows},\n]"
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def model_toml(table: dict, comments: dict | None = None) -> str:
    """TOML text of a model table: top-level keys first, then one section per sub-table.

    ``comments`` maps a section name (or ``""`` for the head) to lines written above it.
    """
    comments = comments or {}
    out: list[str] = [f"# {c}" for c in comments.get("", ())]
    for key, value in table.items():
        if not isinstance(value, dict):
            out.append(f"{key} = {_value(value)}")
    for key, value in table.items():
        if isinstance(value, dict):
            out.append("")
            out.extend(f"# {c}" for c in comments.get(key, ()))
            out.append(f"[{key}]")
            for k, v in value.items():
                name = k if k.replace("_", "a").isalnum() and k[0].isalpha() else json.dumps(k)
                out.append(f"{name} = {_value(v)}")
    return "\n".join(out) + "\n"
