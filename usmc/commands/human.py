"""What the commands print for people: rounded numbers with units in tables, and ``--param`` on designs.

``--json`` prints the machine form unchanged; these helpers only shape the human form.
"""

from __future__ import annotations

import math
from typing import Optional

import typer

#: Help of ``--param`` on the commands that take a design.
PARAM_HELP_DESIGN = (
    "Plant parameter overrides: name=value,... The controller follows them, except for the "
    "parameters its [control.parameters] sets."
)

#: Units of the metrics that are not per coordinate or input.
METRIC_UNITS = {"t_end": "s", "energy_initial": "J", "energy_drift": "(relative)", "V_final": "J"}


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
    return f"{v:.{digits}g}"


def with_parameters(design, text: Optional[str]):
    """The design with ``--param name=value,...`` overriding its plant model's parameters.

    The controller follows the plant (it is built on the same model), except for the
    parameters that the design's [control.parameters] sets: those keep the design's values.
    """
    from usmc.commands.common import _assignments

    return design.with_plant_parameters(_assignments(text, "--param"))


def _unit(key: str, name: str, units: dict) -> str:
    if key == "peak_input_time" or key.endswith("_time"):
        return "s"
    return units.get(name, "")


def metric_rows(metrics: dict, units: dict) -> list[tuple[str, str, str, str]]:
    """(metric, of, value, unit) rows: a dict metric gives one row per coordinate or input."""
    rows = []
    for key, value in metrics.items():
        label = key.replace("_", " ")
        if isinstance(value, dict):
            for name, v in value.items():
                rows.append((label, str(name), number(v), _unit(key, str(name), units)))
        elif isinstance(value, (list, tuple)):
            rows.append((label, "", ", ".join(number(v) for v in value), ""))
        else:
            rows.append((label, "", number(value), METRIC_UNITS.get(key, "")))
    return rows


def print_rows(rows: list[tuple], headers: tuple[str, ...]) -> None:
    """A table on stdout (rich, no colour when stdout is not a terminal)."""
    from rich.console import Console
    from rich.table import Table

    table = Table(*headers, box=None, pad_edge=False, header_style="bold")
    for row in rows:
        table.add_row(*row)
    Console(soft_wrap=False, width=160 if not _tty() else None).print(table)


def _tty() -> bool:
    import sys

    return sys.stdout.isatty()


def echo(text: str) -> None:
    typer.echo(text)
