"""Text helpers shared by the report's sections: symbols, units, colours, matrix rows."""

from __future__ import annotations

import re

import numpy as np

from usmc.reports.formatting import number

PASS, FAIL = "#2e7d32", "#c62828"


# --------------------------------------------------------------------------- helpers


def tex(data, name: str) -> str:
    return data.latex_names.get(name, name)


def math_list(data, names) -> str:
    return ", ".join(f"${tex(data, n)}$" for n in names)


_SUPERSCRIPTS = str.maketrans("0123456789-", "\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079\u207b")


def pretty_unit(unit: str) -> str:
    """``kg m^2`` -> ``kg m\u00b2``, ``m/s^2`` -> ``m/s\u00b2`` (Unicode superscripts, plain text)."""
    return re.sub(r"\^\{?(-?\d+)\}?", lambda m: m.group(1).translate(_SUPERSCRIPTS), unit or "")


def unit(data, name: str) -> str:
    return pretty_unit(data.units.get(name, ""))


def matrix_rows(matrix, row_labels, fmt=number):
    return [[label] + [fmt(v) for v in row] for label, row in zip(row_labels, np.asarray(matrix, float))]
