"""Standalone Python export of the step Function: controller.py (numpy and math, no CasADi)."""

from __future__ import annotations

import inspect
import math
import struct
from typing import Callable

import casadi as ca

from usmc.errors import ExportError
from usmc.synth.export.common import (
    _OP_NAMES,
    _STATUS_LIMIT,
    CASADI_VERSION,
    Exporter,
    ExportInfo,
    register,
)

# C semantics on Python floats.  These functions are copied verbatim into controller.py
# (inspect.getsource), each only where an instruction needs it: IEEE 754 / C99 results where
# math raises (ValueError for a domain or pole error, OverflowError) or Python raises
# ZeroDivisionError.


def _c_call(f, x, fallback):
    """f(x) as C's libm gives it: ``fallback`` (inf on overflow, nan off the domain) where math raises."""
    try:
        return f(x)
    except (ValueError, OverflowError):
        return fallback


def _div0(a, b):
    """a / b for b == +-0 as in C: nan for 0/0 and nan/0, else an infinity signed by a and b."""
    if a != a or a == 0.0:
        return math.nan
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


def _sqrt(x):
    """C sqrt: nan below 0 (and -0.0 for -0.0)."""
    return math.sqrt(x) if x >= 0.0 else math.nan


def _log(x):
    """C log: -inf at 0, nan below."""
    if x > 0.0:
        return math.log(x)
    return -math.inf if x == 0.0 else math.nan


def _log1p(x):
    """C log1p: -inf at -1, nan below."""
    if x > -1.0:
        return math.log1p(x)
    return -math.inf if x == -1.0 else math.nan


def _atanh(x):
    """C atanh: +-inf at +-1, nan outside [-1, 1]."""
    if x == 1.0 or x == -1.0:
        return math.copysign(math.inf, x)
    try:
        return math.atanh(x)
    except ValueError:
        return math.nan


def _sinh(x):
    """C sinh: +-inf on overflow."""
    try:
        return math.sinh(x)
    except OverflowError:
        return math.copysign(math.inf, x)


def _cosh(x):
    """C cosh: inf on overflow."""
    try:
        return math.cosh(x)
    except OverflowError:
        return math.inf


def _pow(x, y):
    """C pow: +-inf on overflow and at 0 to a negative power, nan for a negative base to a fraction."""
    try:
        return math.pow(x, y)
    except OverflowError:
        return -math.inf if x < 0.0 and y % 2.0 == 1.0 else math.inf
    except ValueError:
        if x == 0.0:
            return math.copysign(math.inf, x) if y % 2.0 == 1.0 else math.inf
        return math.nan


def _floor(x):
    """C floor: a float, +-inf and nan unchanged, the sign of zero kept."""
    return math.copysign(float(math.floor(x)), x) if math.isfinite(x) else x


def _ceil(x):
    """C ceil: a float, +-inf and nan unchanged, the sign of zero kept."""
    return math.copysign(float(math.ceil(x)), x) if math.isfinite(x) else x


def _fmod(x, y):
    """C fmod: nan for y == 0 or infinite x."""
    try:
        return math.fmod(x, y)
    except ValueError:
        return math.nan


def _remainder(x, y):
    """C remainder: nan for y == 0 or infinite x."""
    try:
        return math.remainder(x, y)
    except ValueError:
        return math.nan


#: IEEE single precision, for :func:`_f32` (defined in controller.py too).
_F32 = struct.Struct("<f")


def _f32(v):
    """v rounded to the nearest IEEE single (C's float), +-inf where it rounds beyond the range."""
    try:
        return _F32.unpack(_F32.pack(v))[0]
    except OverflowError:
        return math.copysign(math.inf, v)


def _fmin(x, y):
    """C fmin: a nan argument is ignored."""
    if x != x:
        return y
    if y != y:
        return x
    return x if x < y else y


def _fmax(x, y):
    """C fmax: a nan argument is ignored."""
    if x != x:
        return y
    if y != y:
        return x
    return x if x > y else y


#: CasADi operation -> (Python expression of its work variables {0}, {1}; helpers it needs).
_PY_OPS: dict[int, tuple[str, tuple[Callable, ...]]] = {
    ca.OP_ADD: ("{0} + {1}", ()),
    ca.OP_SUB: ("{0} - {1}", ()),
    ca.OP_MUL: ("{0} * {1}", ()),
    ca.OP_DIV: ("{0} / {1} if {1} else _div0({0}, {1})", (_div0,)),
    ca.OP_NEG: ("-{0}", ()),
    ca.OP_TWICE: ("2.0 * {0}", ()),
    ca.OP_SQ: ("{0} * {0}", ()),
    ca.OP_INV: ("1.0 / {0} if {0} else _div0(1.0, {0})", (_div0,)),
    ca.OP_FABS: ("abs({0})", ()),
    ca.OP_SIGN: ("-1.0 if {0} < 0.0 else (1.0 if {0} > 0.0 else {0})", ()),
    ca.OP_SQRT: ("_sqrt({0})", (_sqrt,)),
    ca.OP_EXP: ("_c_call(math.exp, {0}, math.inf)", (_c_call,)),
    ca.OP_EXPM1: ("_c_call(math.expm1, {0}, math.inf)", (_c_call,)),
    ca.OP_LOG: ("_log({0})", (_log,)),
    ca.OP_LOG1P: ("_log1p({0})", (_log1p,)),
    ca.OP_POW: ("_pow({0}, {1})", (_pow,)),
    ca.OP_CONSTPOW: ("_pow({0}, {1})", (_pow,)),
    ca.OP_SIN: ("_c_call(math.sin, {0}, math.nan)", (_c_call,)),
    ca.OP_COS: ("_c_call(math.cos, {0}, math.nan)", (_c_call,)),
    ca.OP_TAN: ("_c_call(math.tan, {0}, math.nan)", (_c_call,)),
    ca.OP_ASIN: ("_c_call(math.asin, {0}, math.nan)", (_c_call,)),
    ca.OP_ACOS: ("_c_call(math.acos, {0}, math.nan)", (_c_call,)),
    ca.OP_ATAN: ("math.atan({0})", ()),
    ca.OP_ATAN2: ("math.atan2({0}, {1})", ()),
    ca.OP_SINH: ("_sinh({0})", (_sinh,)),
    ca.OP_COSH: ("_cosh({0})", (_cosh,)),
    ca.OP_TANH: ("math.tanh({0})", ()),
    ca.OP_ASINH: ("math.asinh({0})", ()),
    ca.OP_ACOSH: ("_c_call(math.acosh, {0}, math.nan)", (_c_call,)),
    ca.OP_ATANH: ("_atanh({0})", (_atanh,)),
    ca.OP_ERF: ("math.erf({0})", ()),
    ca.OP_HYPOT: ("math.hypot({0}, {1})", ()),
    ca.OP_FLOOR: ("_floor({0})", (_floor,)),
    ca.OP_CEIL: ("_ceil({0})", (_ceil,)),
    ca.OP_FMOD: ("_fmod({0}, {1})", (_fmod,)),
    ca.OP_REMAINDER: ("_remainder({0}, {1})", (_remainder,)),
    ca.OP_COPYSIGN: ("math.copysign({0}, {1})", ()),
    ca.OP_FMIN: ("_fmin({0}, {1})", (_fmin,)),
    ca.OP_FMAX: ("_fmax({0}, {1})", (_fmax,)),
    ca.OP_LT: ("1.0 if {0} < {1} else 0.0", ()),
    ca.OP_LE: ("1.0 if {0} <= {1} else 0.0", ()),
    ca.OP_EQ: ("1.0 if {0} == {1} else 0.0", ()),
    ca.OP_NE: ("1.0 if {0} != {1} else 0.0", ()),
    ca.OP_NOT: ("0.0 if {0} else 1.0", ()),
    ca.OP_AND: ("1.0 if {0} and {1} else 0.0", ()),
    ca.OP_OR: ("1.0 if {0} or {1} else 0.0", ()),
    ca.OP_IF_ELSE_ZERO: ("{1} if {0} else 0.0", ()),
}

#: Operations the Python exporter translates (the rest raise :class:`ExportError`).
PYTHON_OPERATIONS = frozenset(_PY_OPS) | {ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT}


@register("python")
class PythonExporter(Exporter):
    """Standalone Python export: ``controller.py`` (numpy and math only, no CasADi).

    The module evaluates the Function's instructions in order, one statement each, on
    Python floats, and offers::

        usmc_step(t, x, qe, z, p) -> (u, z_next, status)

    with numpy arrays in and out and an int status, plus the sizes (``NX`` ...), names
    (``STATE_NAMES`` ...), ``P_DEFAULT``, ``X0``, ``Z0`` and ``DT`` as module constants.

    Raises
    ------
    ExportError
        From :meth:`render`, naming the operation, when the Function uses one outside
        :data:`PYTHON_OPERATIONS` (e.g. calls to other Functions, ``erfinv``).
    """

    def render(self) -> dict[str, str]:
        """``controller.py`` -> content."""
        body, helpers = _python_body(self.function, self.info.get("precision") == "single")
        return {"controller.py": _python_module(self.info, self.function, body, helpers)}


def _py_float(value: float) -> str:
    if math.isnan(value):
        return "math.nan"
    if math.isinf(value):
        return "math.inf" if value > 0 else "-math.inf"
    return repr(float(value))


def _python_body(fn: ca.Function, single: bool = False) -> tuple[list[str], list[Callable]]:
    """One statement per instruction, and the helpers they call (in first-use order).

    ``single``: every input, constant and result is rounded to the nearest IEEE single
    (:func:`_f32`), the float C's arithmetic: an operation +, -, *, / or sqrt on floats computed
    in double and rounded once equals the float operation (double has more than 2 * 24 + 2 bits).
    """
    lines: list[str] = []
    helpers: list[Callable] = [_f32] if single else []
    wrap = (lambda e: f"_f32({e})") if single else (lambda e: e)
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        ins, outs = fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_CONST:
            value = fn.instruction_constant(k)
            lines.append(f"w{outs[0]} = {_py_float(_f32(value) if single else value)}")
        elif op == ca.OP_INPUT:
            lines.append(f"w{outs[0]} = {wrap(f'arg{ins[0]}[{ins[1]}]')}")
        elif op == ca.OP_OUTPUT:
            lines.append(f"res{outs[0]}[{outs[1]}] = w{ins[0]}")
        elif op in _PY_OPS:
            template, needs = _PY_OPS[op]
            expr = template.format(*(f"w{i}" for i in ins))
            lines.append(f"w{outs[0]} = " + (wrap(f"({expr})") if single else expr))
            helpers += [h for h in needs if h not in helpers]
        else:
            raise ExportError(
                f"instruction {k} of the step Function is CasADi operation "
                f"{_OP_NAMES.get(op, op)}, which the Python exporter does not translate "
                f"(it handles {', '.join(sorted(_OP_NAMES[o] for o in PYTHON_OPERATIONS))})"
            )
    return lines, helpers


_SINGLE_NOTE = (
    ": every input, constant and result is rounded to the nearest IEEE single, as the float C "
    "computes (a parity check of controller.c, not a fast path)"
)


def _py_doc(text: str) -> str:
    """Text that is safe inside a triple-quoted docstring."""
    return text.replace("\\", "\\\\").replace('"""', '\\"\\"\\"')


def _py_index(title: str, notes: list[str], symbol: str) -> str:
    lines = [title]
    lines += [f"    {symbol}[{i}]  {note}" for i, note in enumerate(notes)] or ["    (none)"]
    return "\n".join(lines)


def _python_module(info: ExportInfo, fn: ca.Function, body: list[str], helpers: list[Callable]) -> str:
    units = info["units"]
    nx, nqe, nz = len(info["state"]), len(info["eliminated"]), len(info["controller_state"])
    nparam, nu = len(info["parameters"]), len(info["inputs"])
    p_notes = [
        f"{name} = {v!r} {units.get(name, '')}".rstrip() for name, v in zip(info["parameters"], info["p_default"])
    ]
    z_notes = [f"{name}, {v!r} at the operating point" for name, v in zip(info["controller_state"], info["z0"])]
    tables = "\n\n".join(
        [
            _py_index(f"State x (NX = {nx}):", info["state"], "x"),
            _py_index(f"Eliminated coordinates qe (NQE = {nqe}):", info["eliminated"], "qe"),
            _py_index(f"Controller state z (NZ = {nz}), value at the operating point (Z0):", z_notes, "z"),
            _py_index(f"Parameters p (NP = {nparam}), defaults (P_DEFAULT) and units:", p_notes, "p"),
            _py_index(f"Inputs u (NU = {nu}):", info["inputs"], "u"),
        ]
    )
    doc = _py_doc(f"""\
USMC tracking controller, design {info["design"]} (model {info["model"]}): standalone Python.

Generated by usmc from its CasADi step Function ({fn.n_instructions()} instructions after
common-subexpression elimination, CasADi {CASADI_VERSION}); do not edit.  Needs numpy only: the
arithmetic is the Function's instructions on Python floats, with C's results for division
by zero, log(0), overflow.

    u, z_next, status = usmc_step(t, x, qe, z, p)

once per sample period DT = {info["dt"]!r} s, then z = z_next.  status: STATUS_OK (0);
STATUS_SINGULAR (1), the underactuation solve is singular, u = 0, z_next = z;
STATUS_NOT_FINITE (2), an input or output is not finite, u = 0, z_next = z (0 if not
finite).  u and z_next are finite in every case.  SI units throughout; u is what the
actuator takes ({info.get("actuator", "torque")}, unit {info.get("command_unit", "N m")}).
Precision {info.get("precision", "double")}{_SINGLE_NOTE if info.get("precision") == "single" else ""}.

{tables}
""")
    helper_source = "".join("\n\n\n" + inspect.getsource(h).strip() for h in helpers)
    outputs = "\n".join(f"    res{i} = [0.0] * {fn.nnz_out(i)}" for i in range(fn.n_out()))
    statements = "\n".join("    " + line for line in body)
    returns = ", ".join(f"res{i}" for i in range(fn.n_out()))
    args = ", ".join(f"arg{i}" for i in range(fn.n_in()))
    return f'''\
"""{doc}"""

import math
import struct

import numpy as np

_F32 = struct.Struct("<f")
PRECISION = {info.get("precision", "double")!r}

MODEL = {info["model"]!r}
DESIGN = {info["design"]!r}
DT = {info["dt"]!r}
NX, NQE, NZ, NP, NU = {nx}, {nqe}, {nz}, {nparam}, {nu}
STATE_NAMES = {tuple(info["state"])!r}
ELIMINATED_NAMES = {tuple(info["eliminated"])!r}
CONTROLLER_STATE_NAMES = {tuple(info["controller_state"])!r}
PARAMETER_NAMES = {tuple(info["parameters"])!r}
PARAMETER_UNITS = {dict(units)!r}
INPUT_NAMES = {tuple(info["inputs"])!r}
P_DEFAULT = {tuple(info["p_default"])!r}
X0 = {tuple(info["x0"])!r}
Z0 = {tuple(info["z0"])!r}
STATUS_OK, STATUS_SINGULAR, STATUS_NOT_FINITE = 0, 1, 2


def usmc_step(t, x, qe, z, p):
    """One controller sample (see the module docstring).

    Parameters
    ----------
    t : float
        Time in s.
    x, qe, z, p : array_like
        State (NX), eliminated coordinates (NQE), controller state (NZ), parameters (NP).

    Returns
    -------
    u : (NU,) ndarray
    z_next : (NZ,) ndarray
    status : int
    """
    u, z_next, status = _evaluate(_vector(t, 1, "t"), _vector(x, NX, "x"), _vector(qe, NQE, "qe"),
                                  _vector(z, NZ, "z"), _vector(p, NP, "p"))
    s = status[0]
    code = int(s) if 0.0 <= s < {_STATUS_LIMIT}.0 else STATUS_NOT_FINITE
    return np.array(u, dtype=float), np.array(z_next, dtype=float), code


def _vector(value, size, name):
    """The entries of value as a list of Python floats, checking the size."""
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.shape[0] != size:
        raise ValueError(f"{{name}} must have {{size}} entries, got {{a.shape[0]}}")
    return a.tolist()


def _evaluate({args}):
    """The step Function's instructions in order (w*: its work variables)."""
{outputs}
{statements}
    return {returns}{helper_source}
'''
