"""Number formatting shared by every table and label of a report.

One rule, so that a reader (or a test searching the PDF's text) finds the same number the
same way everywhere: gains and matrix entries to :data:`DIGITS` significant digits with
``%g`` (``2.307``, ``-32.91``, ``0``, ``1.5e-05``), check values and tolerances in scientific
notation with three digits (``4.54e-03``).  Negative zero prints as ``0``.  Numbers are
plain text (a hyphen-minus, never the typographic minus of math mode), so that the PDF's text
holds the number as the CLI prints it.
"""

from __future__ import annotations

import math

#: Significant digits of gains, matrices and metrics.
DIGITS = 4


def number(value, digits: int = DIGITS) -> str:
    """``value`` to ``digits`` significant digits (``%g``); ``None`` -> ``"-"``, bools as words."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    value = float(value)
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    text = f"{value:.{digits}g}"
    return "0" if float(text) == 0.0 else text


def scientific(value, digits: int = 3) -> str:
    """``value`` in scientific notation with ``digits`` significant digits (``4.54e-03``)."""
    if value is None:
        return "-"
    value = float(value)
    if not math.isfinite(value):
        return number(value)
    if value == 0.0:
        return "0"
    return f"{value:.{digits - 1}e}"


def complex_number(re: float, im: float, digits: int = DIGITS) -> str:
    """``re`` or ``re +/- |im|j`` with :func:`number` parts."""
    if abs(im) <= 1e-12 * max(1.0, abs(re)):
        return number(re, digits)
    sign = "+" if im > 0 else "-"
    return f"{number(re, digits)} {sign} {number(abs(im), digits)}j"


def eigenvalues_text(values) -> str:
    """Complex numbers (or [re, im] pairs) sorted by real, then imaginary part, each by
    :func:`complex_number`, joined by commas."""
    z = [complex(*v) if isinstance(v, (list, tuple)) else complex(v) for v in values]
    return ", ".join(complex_number(c.real, c.imag) for c in sorted(z, key=lambda c: (c.real, c.imag)))
