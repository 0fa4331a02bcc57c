"""What the commands print for people: rich tables of rounded numbers with units, and ``--param`` on designs.

``--json`` prints the machine form unchanged; these helpers only shape the human form. Rich is
imported inside the functions that print, so that importing a command module stays light.

Every table has a title, numbers rounded to a few significant digits (:func:`number`) and the
units of the model (:mod:`usmc.models.units`): a matrix entry's unit follows from the units of
its row and column (:class:`Dims`), e.g. M(q) of the cart-pole has kg, kg m and kg m^2 entries.
When stdout is not a terminal the tables are plain text of a fixed width (:data:`PIPE_WIDTH`)
without colour codes or trailing blanks.
"""

from __future__ import annotations

import math
import sys
from typing import Iterable, Optional, Sequence

import typer

#: Help of ``--param`` on the commands that take a design.
PARAM_HELP_DESIGN = (
    "Plant parameter overrides: name=value,... The controller follows them, except for the "
    "parameters its [control.parameters] sets."
)

#: Units of the metrics that are not per coordinate or input.
METRIC_UNITS = {
    "t_end": "s",
    "energy_initial": "J",
    "energy_drift": "(relative)",
    "V_final": "J",
    "window": "s",
    "rate": "Hz",
    "t_diverged": "s",
    "mean_position_error": "m",
    "max_position_error": "m",
}

#: Units of the statistics of the metrics that are not per coordinate (``position_error.rms``).
STATISTIC_UNITS = {"position_error": "m", "heading_error": "rad"}

#: Width of the output when stdout is not a terminal (a pipe, a log, a test): fixed, so that
#: what is printed does not depend on the environment's idea of a terminal width.
PIPE_WIDTH = 100


def number(value, digits: int = 4) -> str:
    """A number rounded to ``digits`` significant digits (``1.89``, not ``1.8900000000000001``)."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if not math.isfinite(v):
        return str(v)
    if v == 0.0:
        return "0"  # not "-0"
    return f"{v:.{digits}g}"


def complex_number(pair, digits: int = 4) -> str:
    """``[re, im]`` (the JSON form of a complex number) as ``-1.043 + 0.958j`` (``-4.76`` when real)."""
    re, im = (float(v) for v in pair)
    if im == 0.0:
        return number(re, digits)
    return f"{number(re, digits)} {'+' if im > 0 else '-'} {number(abs(im), digits)}j"


def vector_text(values: dict, digits: int = 4) -> str:
    """``{name: value}`` as ``theta 1, phi_dot 0.25`` (complex values as ``[re, im]`` pairs)."""
    parts = []
    for name, v in values.items():
        shown = complex_number(v, digits) if isinstance(v, (list, tuple)) else number(v, digits)
        parts.append(f"{name} {shown}")
    return ", ".join(parts)


def with_parameters(design, text: Optional[str]):
    """The design with ``--param name=value,...`` overriding its plant model's parameters.

    The controller follows the plant (it is built on the same model), except for the
    parameters that the design's [control.parameters] sets: those keep the design's values.
    A plant or controller whose mass matrix is singular or indefinite is refused here, before
    any work (:meth:`usmc.synth.design.design.Design.require_regular_mass_matrices`).
    """
    from usmc.commands.common import _assignments

    d = design.with_plant_parameters(_assignments(text, "--param"))
    d.require_regular_mass_matrices()
    return d


# --------------------------------------------------------------------------- units


#: The unit rules of the tables (:mod:`usmc.models.units`), importable from here; loaded on first
#: use, since ``usmc.models`` loads CasADi and ``usmc --help`` loads no numerical library.
UNIT_RULES = ("Dims", "dims", "entry_units", "generalised_force", "per", "rate_unit", "ENERGY", "SECOND", "UNIT_DIMS")


def __getattr__(name: str):
    if name in UNIT_RULES:
        from usmc.models import units

        return getattr(units, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# --------------------------------------------------------------------------- tables


def table(title: str, *headers: str, right: Iterable[str] = (), wrap: Iterable[str] = (), leading: int = 0):
    """An empty rich table with a title: ``right`` columns right-aligned (numbers), ``wrap`` columns
    wrapped at words when the table is too wide (the others never wrap); ``leading`` blank lines
    between rows (for rows of several lines)."""
    from rich import box
    from rich.table import Table

    right, wrap = set(right), set(wrap)
    t = Table(
        title=title,
        title_justify="left",
        title_style="bold",
        box=box.SIMPLE_HEAD,
        show_edge=False,
        pad_edge=False,
        padding=(0, 1, 0, 0),
        header_style="bold",
        leading=leading,
    )
    for h in headers:
        t.add_column(h, justify="right" if h in right else "left", no_wrap=h not in wrap, overflow="fold")
    return t


def output_width() -> int:
    """Columns available to a table: the terminal's, else :data:`PIPE_WIDTH`."""
    if _tty():
        import shutil

        return shutil.get_terminal_size((PIPE_WIDTH, 24)).columns
    return PIPE_WIDTH


def _placed_units(units, nonzero) -> tuple[str, list, list, list]:
    """Where the units of a matrix go: (title unit, column units, row units, entry units); one is used.

    One unit for every nonzero entry: in the title; one per column: under the column names; one
    per row: in a unit column; else after each nonzero entry.
    """
    n_rows, n_cols = len(nonzero), len(nonzero[0]) if nonzero else 0
    used = [[units[i][j] if nonzero[i][j] else None for j in range(n_cols)] for i in range(n_rows)]
    found = {u for row in used for u in row if u is not None}
    if not units or not found or found == {""}:
        return "", [], [], []
    if len(found) == 1:
        return found.pop(), [], [], []
    by_col = [{row[j] for row in used if row[j] is not None} for j in range(n_cols)]
    if all(len(c) <= 1 for c in by_col):
        return "", [next(iter(c), "") for c in by_col], [], []
    by_row = [{u for u in row if u is not None} for row in used]
    if all(len(r) <= 1 for r in by_row):
        return "", [], [next(iter(r), "") for r in by_row], []
    return "", [], [], used


def matrix_table(title: str, values, rows: Sequence[str], cols: Sequence[str], units=None, digits: int = 5) -> list:
    """A matrix as tables with named rows and columns, split by columns to fit :func:`output_width`.

    ``units[i][j]`` is the unit text of entry (i, j); it is shown once where it can be (the
    title, under the column names, or a unit column: :func:`_placed_units`), else after each
    nonzero entry.
    """
    import numpy as np

    a = np.atleast_2d(np.asarray(values, dtype=float))
    nonzero = (a != 0.0).tolist()
    common, col_units, row_units, cell_units = _placed_units(units, nonzero)
    cells = []
    for i in range(a.shape[0]):
        row = []
        for j in range(a.shape[1]):
            text = number(a[i, j], digits)
            if cell_units and cell_units[i][j]:
                text += f" {cell_units[i][j]}"
            row.append(text)
        cells.append(row)
    heads = [f"{c}\n{col_units[j]}" if col_units else c for j, c in enumerate(cols)]
    widths = [
        max(len(line) for k in range(len(rows)) for line in [cells[k][j], *heads[j].split("\n")])
        for j in range(len(cols))
    ]
    label = max((len(r) for r in rows), default=0) + (max(len(u) for u in row_units) + 2 if row_units else 0)
    chunks, start, used = [], 0, label
    for j, w in enumerate(widths):
        if j > start and used + w + 2 > output_width():
            chunks.append((start, j))
            start, used = j, label
        used += w + 2
    chunks.append((start, len(cols)))
    tables = []
    for lo, hi in chunks:
        part = f" (columns {lo + 1}-{hi} of {len(cols)})" if len(chunks) > 1 else ""
        t = table(title + (f" [{common}]" if common else "") + part, "", *heads[lo:hi], right=heads[lo:hi])
        if row_units:
            t.add_column("unit")
        for i, name in enumerate(rows):
            t.add_row(name, *cells[i][lo:hi], *([row_units[i]] if row_units else []))
        tables.append(t)
    return tables


def values_table(title: str, values: dict, units: dict, digits: int = 4, header: str = "name"):
    """``{name: value}`` as a table of name, value and unit (``units`` by name)."""
    t = table(title, header, "value", "unit", right=("value",))
    for name, v in values.items():
        t.add_row(str(name), number(v, digits), units.get(name, ""))
    return t


def key_value_table(title: str, rows: Iterable[tuple[str, str]]):
    """Facts as a two-column table (what, value), the value wrapped at words."""
    t = table(title, "", "value", wrap=("value",))
    for key, value in rows:
        t.add_row(key, value)
    return t


def _tty() -> bool:
    return sys.stdout.isatty()


def show(*renderables) -> None:
    """Print tables (and text) on stdout, a blank line between them.

    On a terminal rich chooses width and colours; otherwise the width is :data:`PIPE_WIDTH`,
    without colour codes, and the lines have no trailing blanks.
    """
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    tty = _tty()
    console = Console(
        file=sys.stdout,
        width=None if tty else PIPE_WIDTH,
        color_system="auto" if tty else None,
        force_terminal=None if tty else False,
        highlight=False,
        markup=False,
        emoji=False,
        soft_wrap=False,
    )
    flat = [r for item in renderables for r in (item if isinstance(item, list) else [item])]
    with console.capture() as captured:
        for k, renderable in enumerate(flat):
            if k:
                console.print()
            title = getattr(renderable, "title", None)
            if isinstance(renderable, Table) and title:
                renderable.title = None  # a title line of its own, not wrapped to the table's width
                console.print(Text(str(title), style="bold"), no_wrap=True, crop=False)
            console.print(renderable)
    text = captured.get()
    typer.echo("\n".join(line.rstrip() for line in text.rstrip("\n").split("\n")))


def _unit(key: str, name: str, units: dict) -> str:
    if key == "peak_input_time" or key.endswith("_time") or name == "period":
        return "s"
    return STATISTIC_UNITS.get(key) or units.get(name, "")


def metric_rows(metrics: dict, units: dict) -> list[tuple[str, str, str, str]]:
    """(metric, of, value, unit) rows: a dict metric gives one row per coordinate or input (and per
    statistic of a coordinate, ``psi_r_dot rms``); a list (a window t0, t1) one row ``t0 to t1``."""
    rows: list[tuple[str, str, str, str]] = []
    for key, value in metrics.items():
        label = key.replace("_", " ")
        if isinstance(value, dict):
            for name, v in value.items():
                unit = _unit(key, str(name), units)
                if isinstance(v, dict):
                    rows.extend((label, f"{name} {k}", number(x), unit) for k, x in v.items())
                elif isinstance(v, (list, tuple)):
                    rows.append((label, str(name), ", ".join(number(x) for x in v), unit))
                else:
                    rows.append((label, str(name), number(v), unit))
        elif isinstance(value, (list, tuple)):
            rows.append((label, "", " to ".join(number(v) for v in value), METRIC_UNITS.get(key, "")))
        else:
            rows.append((label, "", number(value), METRIC_UNITS.get(key, "")))
    return rows


def estimation_rows(estimation: dict, units: dict, lean: str = "") -> list[tuple[str, str, str, str]]:
    """(quantity, of, value, unit) rows of a run through the sensors: the lean error (rms, max),
    each encoder's speed error (max) and the dead-reckoning drift of the position (final, max)."""
    rows = []
    for key, value in estimation.items():
        label = key.replace("_", " ")
        items = value.items() if isinstance(value, dict) else [("", value)]
        for name, v in items:
            if key == "lean_error":
                unit = units.get(lean, "rad")
            elif key == "drift":
                unit = "m"
            else:
                unit = units.get(f"{name}_dot", "")
            rows.append((label, str(name), number(v), unit))
    return rows


def print_rows(rows: list[tuple], headers: tuple[str, ...], title: Optional[str] = None) -> None:
    """Rows of text as a table on stdout (see :func:`show`); columns named ``value`` right-aligned."""
    t = table(title or "", *headers, right=[h for h in headers if h == "value"])
    if not title:
        t.title = None
    for row in rows:
        t.add_row(*row)
    show(t)


def echo(text: str) -> None:
    typer.echo(text)
