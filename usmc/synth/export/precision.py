"""Single-precision C: CasADi's generated code with ``float`` arithmetic throughout.

CasADi's code generator writes ``casadi_real`` work variables (``float`` on request) but double
literals (``5.0000000000000000e-01``) and the double libm (``sin``, ``sqrt``), which promote
every expression they touch to double.  :func:`single_precision_code` rewrites the generated
source: every floating literal gets the ``f`` suffix (the compiler rounds it to the nearest
float) and every libm call its float variant (``sinf``, ``cosf``, ``sqrtf``, ``fabsf`` ...),
so the code compiles clean under ``-Wdouble-promotion -Wfloat-conversion`` and links no
double-precision helper on a single-precision FPU (docs/export.md).
"""

from __future__ import annotations

import math
import re

import numpy as np

from usmc.errors import ExportError

#: C99 <math.h> functions CasADi's generated code may call, each with an ``f`` variant.
LIBM = (
    "sin cos tan asin acos atan atan2 sinh cosh tanh asinh acosh atanh exp expm1 log log1p log10 "
    "sqrt cbrt fabs fmin fmax pow floor ceil fmod remainder copysign erf hypot round trunc"
).split()
_CALL = re.compile(r"(?<![\w.])(" + "|".join(LIBM) + r")\s*\(")
#: A floating literal: digits with a point and/or an exponent, not part of an identifier.
_LITERAL = re.compile(r"(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)(?![\w.])")
_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')
#: Relative rounding of one single-precision operation, 2^-24.
EPS_SINGLE = 2.0**-24


def single_precision_code(code: str) -> str:
    """The generated C with float literals and float libm calls (module docstring).

    Comments, preprocessor lines and string literals are left alone.
    """
    out = []
    for line in code.splitlines():
        stripped = line.lstrip()
        if stripped.startswith(("#", "/*", "*", "//")):
            out.append(line)
            continue
        parts = _STRING.split(line)
        strings = _STRING.findall(line)
        fixed = [_CALL.sub(lambda m: m.group(1) + "f(", _LITERAL.sub(r"\1f", part)) for part in parts]
        merged = fixed[0]
        for s, part in zip(strings, fixed[1:]):
            merged += s + part
        out.append(merged)
    return "\n".join(out) + ("\n" if code.endswith("\n") else "")


def c_float(value: float) -> str:
    """A finite number as the C float literal of its nearest float (9 digits read back exactly)."""
    value = float(value)
    if not math.isfinite(value):
        raise ExportError(f"cannot write {value!r} as a C float literal")
    single = np.float32(value)
    if not np.isfinite(single):
        raise ExportError(f"{value!r} overflows single precision (largest float 3.4028235e38)")
    text = f"{float(single):.9g}"
    if not re.search(r"[.eE]", text):
        text += ".0"
    return text + "f"
