"""Logged data for identification: a CSV file read and checked row by row (docs/identify.md).

The first non-comment line is a header of column names; every further line is one row of
numbers.  Lines starting with ``#`` and blank lines are skipped (use them for provenance), except
comment lines ``# key: value`` whose key is one of :data:`META_KEYS`: they state how the data
were taken (``input_hold``: how the inputs were applied between samples; ``initial``: the
state at the first row) and are kept in :attr:`LogData.meta`.
A column named ``t`` (time, s) makes the data a time series and must increase strictly; without
it the rows are independent static operating points.  What the other columns mean is decided
against a model by :mod:`usmc.synth.identify.fit`.

Every problem is a :class:`~usmc.errors.DataError` with one line naming the file, the row (1 is
the first data row) with its line number, and the column.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from usmc.errors import DataError

TIME = "t"

#: Comment keys a log may state about itself (``-`` may be written for ``_``).
META_KEYS = ("input_hold", "initial")


@dataclass(frozen=True)
class LogData:
    """Numeric columns of a logged CSV file.

    Attributes
    ----------
    path : str
        File name, as given (used in messages).
    columns : tuple of str
        Header names in file order.
    values : numpy.ndarray, shape (rows, columns)
        The cells, all finite.
    lines : tuple of int
        1-based file line of each row (for messages).
    header_line : int
        1-based file line of the header.
    meta : mapping str -> (str, int)
        Comment keys of :data:`META_KEYS` found in the file: value and 1-based line.
    """

    path: str
    columns: tuple[str, ...]
    values: np.ndarray = field(repr=False)
    lines: tuple[int, ...] = field(repr=False)
    header_line: int = 1
    meta: Mapping[str, tuple[str, int]] = field(default_factory=dict, repr=False)

    @property
    def rows(self) -> int:
        """Number of data rows."""
        return int(self.values.shape[0])

    @property
    def timed(self) -> bool:
        """True when a ``t`` column makes the data a time series."""
        return TIME in self.columns

    def column(self, name: str) -> np.ndarray:
        """The values of one column (a copy)."""
        return np.array(self.values[:, self.columns.index(name)], dtype=float)

    def where(self, row: int | None = None, column: str | None = None) -> str:
        """``file: row R (line L), column 'c'`` for messages; ``row`` is 0-based, None for the header."""
        place = f"header (line {self.header_line})" if row is None else f"row {row + 1} (line {self.lines[row]})"
        return f"{self.path}: {place}" + (f", column {column!r}" if column is not None else "")


def read_csv(path) -> LogData:
    """Read and check a logged CSV file.

    Raises
    ------
    DataError
        An unreadable or empty file, an empty or repeated header name, a row with a different
        number of cells, a cell that is not a number, NaN or infinite, or a time column that
        does not increase strictly.
    """
    label = str(path)
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as err:
        reason = getattr(err, "strerror", None) or str(err)
        raise DataError(f"{label}: cannot read data file ({reason})") from None
    numbered = [(i, line) for i, line in enumerate(text.splitlines(), start=1)]
    meta = _meta(label, numbered)
    numbered = [(i, line) for i, line in numbered if line.strip() and not line.lstrip().startswith("#")]
    if not numbered:
        raise DataError(f"{label}: empty file (expected a header row naming t, inputs and outputs, then data rows)")
    header_line, header_text = numbered[0]
    header = tuple(c.strip() for c in next(csv.reader([header_text])))
    for j, name in enumerate(header):
        if not name:
            raise DataError(f"{label}: line {header_line}, column {j + 1}: empty column name (expected a name)")
        if header.index(name) != j:
            raise DataError(f"{label}: line {header_line}, column {name!r}: named twice (expected unique names)")
    if len(numbered) == 1:
        raise DataError(f"{label}: no data rows after the header (expected rows of numbers)")
    rows: list[list[float]] = []
    lines: list[int] = []
    for line_no, line in numbered[1:]:
        cells = next(csv.reader([line]))
        where = f"{label}: row {len(rows) + 1} (line {line_no})"
        if len(cells) != len(header):
            raise DataError(f"{where}: {len(cells)} cells (expected {len(header)}, one per column)")
        rows.append([_number(cell, f"{where}, column {name!r}") for cell, name in zip(cells, header)])
        lines.append(line_no)
    data = LogData(label, header, np.array(rows, dtype=float), tuple(lines), header_line, meta)
    if data.timed:
        t = data.column(TIME)
        for k in range(1, data.rows):
            if not t[k] > t[k - 1]:
                raise DataError(
                    f"{data.where(k, TIME)}: time {t[k]:g} does not increase (previous row {t[k - 1]:g}; "
                    "expected strictly increasing time)"
                )
    return data


def _meta(label: str, numbered: list[tuple[int, str]]) -> dict[str, tuple[str, int]]:
    """``# key: value`` comment lines with a key of :data:`META_KEYS` (each at most once)."""
    out: dict[str, tuple[str, int]] = {}
    for line_no, line in numbered:
        text = line.strip()
        if not text.startswith("#"):
            continue
        key, colon, value = text[1:].partition(":")
        key = key.strip().replace("-", "_")
        if not colon or key not in META_KEYS:
            continue
        if key in out:
            raise DataError(f"{label}: line {line_no}: {key!r} stated twice (first on line {out[key][1]})")
        out[key] = (value.strip(), line_no)
    return out


def _number(cell: str, where: str) -> float:
    text = cell.strip()
    try:
        value = float(text)
    except ValueError:
        shown = repr(text) if text else "empty cell"
        raise DataError(f"{where}: {shown} is not a number (expected a finite number)") from None
    if not math.isfinite(value):
        raise DataError(f"{where}: {text} (expected a finite number; NaN and infinite cells are not allowed)")
    return value
