"""The one validator of design files: every table and key is checked through :class:`Table`.

Each check raises :class:`~usmc.errors.DesignError` with one line
``FILE: table.key: what is wrong (expected ...)``.  Numbers are finite (a number or a constant
expression string such as ``"2*pi/0.5"``, folded by :func:`usmc.models.expr.parse_number`),
booleans are TOML booleans (the string ``"no"`` is not one), vectors and matrices have the
shape the model needs, ``Q`` is symmetric positive semi-definite and ``R`` symmetric positive
definite, names exist in the model, and every table rejects keys it does not know.

Caps on the simulated horizon (documented in docs/design-file.md): ``t_end`` is at most
:data:`T_END_MAX` seconds and at most :data:`STEPS_MAX` steps (``t_end * rate`` when sampled,
``t_end / dt`` otherwise with the output step ``dt``).
"""

from __future__ import annotations

import math
from enum import Enum
from typing import Any, Iterable, NoReturn, TypeVar

import casadi as ca
import numpy as np

from usmc.errors import DesignError, ExpressionError
from usmc.models.expr import parse_expression, parse_number

#: Longest simulated horizon [s].
T_END_MAX = 1e5
#: Most integration (or sample) steps of one simulation.
STEPS_MAX = 1e7
#: Output step of a continuous simulation [s] (the runner's default ``dt``).
DT_DEFAULT = 0.01
#: Tolerance of the symmetry and definiteness checks, relative to the largest entry.
SYMMETRY_RTOL = 1e-9

E = TypeVar("E", bound=Enum)
_MISSING: Any = object()


def _type_name(value) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "a list"
    return type(value).__name__


def check_number(
    value,
    where: str,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    minimum: float | None = None,
    maximum: float | None = None,
) -> float:
    """A finite number (or constant expression string) within range, else DesignError at ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise DesignError(f"{where}: is {_type_name(value)} (expected a number)")
    try:
        x = parse_number(value)
    except ExpressionError as err:
        raise DesignError(f"{where}: position {err.position}: {err.message}") from None
    if positive and not x > 0:
        raise DesignError(f"{where}: is {x:g} (expected a positive number)")
    if nonnegative and not x >= 0:
        raise DesignError(f"{where}: is {x:g} (expected a number >= 0)")
    if minimum is not None and x < minimum:
        raise DesignError(f"{where}: is {x:g} (expected a number >= {minimum:g})")
    if maximum is not None and x > maximum:
        raise DesignError(f"{where}: is {x:g} (expected a number <= {maximum:g})")
    return x


#: Times at which a reference and its derivatives are checked over the simulated window.
REFERENCE_SAMPLES = 2001
#: Derivatives of a reference the law uses (q_d, q_d_dot, q_d_ddot, q_d_dddot).
REFERENCE_ORDER = 4


def reference_window_problem(text: str | float, t_end: float) -> str | None:
    """Why a reference q_d(t) cannot be tracked on 0 <= t <= t_end, or None.

    q_d and its first three time derivatives (by AD: the law uses all four) must be finite at
    :data:`REFERENCE_SAMPLES` evenly spaced times of the window, both ends included.
    """
    t = ca.SX.sym("t")
    expr = parse_expression(text, {"t": t})
    rows = [expr]
    for _ in range(REFERENCE_ORDER - 1):
        rows.append(ca.jacobian(rows[-1], t))
    times = np.linspace(0.0, float(t_end), REFERENCE_SAMPLES)
    with np.errstate(all="ignore"):
        values = np.array(ca.Function("qd", [t], [ca.vertcat(*rows)]).map(REFERENCE_SAMPLES)(times), float)
    bad = ~np.isfinite(values)
    if not bad.any():
        return None
    order, k = (int(i) for i in np.argwhere(bad)[np.argmin(np.argwhere(bad)[:, 1])])
    what = ("the value", "its first derivative", "its second derivative", "its third derivative")[order]
    return (
        f"{text!r}: {what} is {values[order, k]:g} at t = {times[k]:g} s (expected q_d and its first "
        f"{REFERENCE_ORDER - 1} derivatives finite on the simulated window 0 <= t <= {float(t_end):g} s)"
    )


def horizon_problem(t_end: float, rate: float | None, dt: float = DT_DEFAULT) -> str | None:
    """What is wrong with a horizon (None if nothing): see the module docstring for the caps."""
    if not (math.isfinite(t_end) and 0 < t_end <= T_END_MAX):
        return f"is {t_end:g} s (expected 0 < t_end <= {T_END_MAX:g} s)"
    steps = t_end * rate if rate is not None else t_end / dt
    if not steps <= STEPS_MAX:
        per = f"{rate:g} Hz" if rate is not None else f"dt = {dt:g} s"
        return f"{t_end:g} s at {per} is {steps:.3g} steps (expected at most {STEPS_MAX:g})"
    return None


def check_horizon(t_end: float, rate: float | None, where: str, dt: float = DT_DEFAULT) -> None:
    """Raise DesignError ``where: t_end ...`` if the horizon breaks a cap (see :func:`horizon_problem`)."""
    problem = horizon_problem(t_end, rate, dt)
    if problem:
        raise DesignError(f"{where}: t_end {problem}")


class Table:
    """One TOML table of a design file, read key by key with checks.

    Parameters
    ----------
    data : object
        The parsed value; anything but a table is an error naming ``where``.
    where : str
        Dotted path of the table (``"match.bryson"``; ``""`` for the top level).
    label : str
        The file (or built-in name) for messages.
    """

    def __init__(self, data, where: str, label: str):
        self.where, self.label = where, label
        #: The model's name, for "model 'x' has no coordinate 'y'" (set once the model is known).
        self.model = ""
        if not isinstance(data, dict):
            self.fail_here(f"is {_type_name(data)} (expected a table)")
        self.data: dict = data

    # ------------------------------------------------------------------ messages
    def path(self, key: str) -> str:
        """``file: table.key`` of one key."""
        return f"{self.label}: {self.where}.{key}" if self.where else f"{self.label}: {key}"

    def fail(self, key: str, message: str) -> NoReturn:
        raise DesignError(f"{self.path(key)}: {message}")

    def fail_here(self, message: str) -> NoReturn:
        raise DesignError(f"{self.label}: {self.where or '(top level)'}: {message}")

    # ------------------------------------------------------------------ structure
    def only(self, allowed: Iterable[str]) -> "Table":
        """Reject every key not in ``allowed``."""
        allowed = sorted(allowed)
        for key in self.data:
            if key not in allowed:
                self.fail(key, f"unknown key (expected one of: {', '.join(allowed)})")
        return self

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default=_MISSING):
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            dotted = f"{self.where}.{key}" if self.where else key
            raise DesignError(f"{self.path(key)}: missing key '{dotted}' (expected this key)")
        return default

    def table(self, key: str, default=_MISSING) -> "Table":
        """A sub-table (``default`` is used when the key is absent, e.g. ``{}``)."""
        where = f"{self.where}.{key}" if self.where else key
        sub = Table(self.raw(key, default), where, self.label)
        sub.model = self.model
        return sub

    # ------------------------------------------------------------------ scalars
    def number(self, key: str, default=_MISSING, **ranges) -> float:
        """A finite number; ``positive``, ``nonnegative``, ``minimum``, ``maximum`` as :func:`check_number`."""
        value = self.raw(key, default)
        if value is None and default is None:
            return None  # type: ignore[return-value]
        return check_number(value, self.path(key), **ranges)

    def optional_number(self, key: str, **ranges) -> float | None:
        return None if key not in self.data else self.number(key, **ranges)

    def integer(self, key: str, default=_MISSING, minimum: int | None = None, maximum: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"is {_type_name(value)} {value!r} (expected an integer)")
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            lo = "" if minimum is None else f"{minimum} <= "
            hi = "" if maximum is None else f" <= {maximum}"
            self.fail(key, f"is {value} (expected an integer {lo}n{hi})")
        return int(value)

    def boolean(self, key: str, default=_MISSING) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            self.fail(key, f"is {_type_name(value)} {value!r} (expected true or false)")
        return value

    def string(self, key: str, default=_MISSING) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            self.fail(key, f"is {_type_name(value)} (expected a string)")
        return value

    def choice(self, key: str, enum: type[E], default=_MISSING) -> E:
        """An Enum member by its value or one of its aliases (see the Enum's ``_missing_``)."""
        value = self.raw(key, default)
        if isinstance(value, enum):
            return value
        allowed = ", ".join(repr(m.value) for m in enum)  # type: ignore[attr-defined]
        if not isinstance(value, str):
            self.fail(key, f"is {_type_name(value)} (expected one of {allowed})")
        try:
            return enum(value)
        except ValueError:
            self.fail(key, f"is {value!r} (expected one of {allowed})")

    def expression(self, key: str, names: dict, default=_MISSING) -> str | float:
        """An expression string (or number) over ``names``; returned as given, after parsing."""
        value = self.raw(key, default)
        try:
            parse_expression(value, names)
        except ExpressionError as err:
            self.fail(key, f"position {err.position}: {err.message}")
        return float(value) if isinstance(value, (int, float)) else value

    # ------------------------------------------------------------------ arrays
    def vector(self, key: str, length: int | None = None, default=_MISSING, **ranges) -> np.ndarray:
        """A list of finite numbers, of ``length`` entries when given; ranges apply to each entry."""
        value = self.raw(key, default)
        if not isinstance(value, list) or any(isinstance(v, list) for v in value):
            self.fail(key, f"is {_type_name(value)} (expected a list of {length or 'some'} numbers)")
        if length is not None and len(value) != length:
            self.fail(key, f"has {len(value)} entries (expected {length})")
        return np.array([check_number(v, f"{self.path(key)}[{i}]", **ranges) for i, v in enumerate(value)], float)

    def matrix(self, key: str, shape: tuple[int, int], what: str = "") -> np.ndarray:
        """A list of ``shape[0]`` rows of ``shape[1]`` finite numbers."""
        rows = self.raw(key)
        r, c = shape
        expected = f"expected {r} x {c}{' (' + what + ')' if what else ''}"
        if not isinstance(rows, list) or not all(isinstance(row, list) for row in rows):
            self.fail(key, f"is {_type_name(rows)} (expected a list of rows, {expected})")
        widths = sorted({len(row) for row in rows})
        if len(rows) != r or widths != [c]:
            self.fail(key, f"is {len(rows)} x {'/'.join(map(str, widths)) or 0} ({expected})")
        return np.array(
            [[check_number(v, f"{self.path(key)}[{i}][{j}]") for j, v in enumerate(row)] for i, row in enumerate(rows)]
        )

    def weight(self, key: str, size: int, definite: bool) -> np.ndarray:
        """A weighting matrix: a diagonal (list of ``size``) or a full ``size x size`` matrix.

        Symmetric positive semi-definite (``definite=False``, LQR's Q) or definite (R).
        """
        value = self.raw(key)
        if isinstance(value, list) and value and all(isinstance(row, list) for row in value):
            W = self.matrix(key, (size, size))
        else:
            W = np.diag(self.vector(key, size))
        scale = max(1.0, float(np.max(np.abs(W))))
        if np.max(np.abs(W - W.T)) > SYMMETRY_RTOL * scale:
            self.fail(key, "is not symmetric (expected a symmetric matrix)")
        eig = float(np.min(np.linalg.eigvalsh(0.5 * (W + W.T))))
        if definite and not eig > SYMMETRY_RTOL * scale:
            self.fail(key, f"has smallest eigenvalue {eig:.3g} (expected positive definite)")
        if not definite and eig < -SYMMETRY_RTOL * scale:
            self.fail(key, f"has smallest eigenvalue {eig:.3g} (expected positive semi-definite)")
        return W

    def names(self, key: str, allowed: Iterable[str], what: str, default=_MISSING, unique: bool = True) -> tuple:
        """A list of names, each one of ``allowed`` (``what`` says what they are, e.g. "coordinate")."""
        value = self.raw(key, default)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            self.fail(key, f"is {_type_name(value)} (expected a list of {what} names)")
        allowed = list(allowed)
        for v in value:
            if v not in allowed:
                self.fail(key, f"{self._owner()} has no {what} {v!r} (expected one of: {', '.join(allowed)})")
        if unique and len(set(value)) != len(value):
            dup = next(v for v in value if value.count(v) > 1)
            self.fail(key, f"names {dup!r} twice (expected each {what} once)")
        return tuple(value)

    def _owner(self) -> str:
        return f"model {self.model!r}" if self.model else "the model"

    def keys_in(self, allowed: Iterable[str], what: str) -> None:
        """Every key of this table is one of ``allowed``."""
        allowed = list(allowed)
        for key in self.data:
            if key not in allowed:
                self.fail(key, f"{self._owner()} has no {what} {key!r} (expected one of: {', '.join(allowed)})")

    def numbers(self, allowed: Iterable[str], what: str, **ranges) -> dict[str, float]:
        """A table ``name = number`` over ``allowed`` names."""
        self.keys_in(allowed, what)
        return {k: self.number(k, **ranges) for k in self.data}
