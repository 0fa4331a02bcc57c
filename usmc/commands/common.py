"""The typer app and what every command shares: option help, error handling, loading, output."""

from __future__ import annotations

import contextlib
import functools
import json
import sys
from typing import Optional

import typer

app = typer.Typer(
    name="usmc",
    help="Underactuated sliding-mode control: derive, verify, linearise, audit, synthesise, simulate, "
    "export and report.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

MODEL_HELP = "Built-in model name (see `usmc models`) or path to a model TOML file."
AT_HELP = "Operating point: name=value,... over states (theta, psi_dot) and inputs; others are 0."
PARAM_HELP = "Parameter overrides: name=value,..."
JSON_HELP = "Print machine-readable JSON on stdout."


def _user_errors(fn):
    """Turn usmc's typed user errors into one line on stderr and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from usmc.errors import UsmcError

        try:
            return fn(*args, **kwargs)
        except UsmcError as err:
            typer.echo(f"usmc: error: {err}", err=True)
            raise typer.Exit(2)

    return wrapper


def _load(model: str, param: Optional[str]):
    from usmc.models import get_model
    from usmc.models.expr import parse_assignments

    overrides = parse_assignments(param or "", "--param")
    m = get_model(model)
    return m.with_parameters(overrides) if overrides else m


def _at(text: Optional[str]) -> dict:
    from usmc.models.expr import parse_assignments

    return parse_assignments(text or "", "--at")


@contextlib.contextmanager
def _progress(description: str):
    """A transient spinner on stderr for work over about a second (only on a terminal)."""
    if not sys.stderr.isatty():
        yield
        return
    from rich.console import Console
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    with Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        bar.add_task(description, total=None)
        yield


def _emit_json(data) -> None:
    typer.echo(json.dumps(data, indent=2))


def _is_coordinate_like(model, expr) -> bool:
    """A definition linear in the coordinates (phi = R (psi_r - psi_l) / W) is an eliminated angle."""
    import casadi as ca

    q = model.symbols.q
    return (
        not ca.depends_on(expr, model.symbols.q_dot)
        and not ca.depends_on(ca.jacobian(expr, q), q)
        and ca.depends_on(expr, q)
    )


def _print_table(rows: list, headers: dict) -> None:
    """Rows of dicts as left-aligned columns; ``headers`` maps keys to column titles."""
    widths = {k: max(len(h), *(len(str(r[k])) for r in rows)) for k, h in headers.items()}
    typer.echo("  ".join(h.ljust(widths[k]) for k, h in headers.items()).rstrip())
    for r in rows:
        typer.echo("  ".join(str(r[k]).ljust(widths[k]) for k in headers).rstrip())


def _fmt_matrix(rows, width=11) -> str:
    import numpy as np

    a = np.atleast_2d(np.asarray(rows, dtype=float))
    return "\n".join("  " + " ".join(f"{v:{width}.5g}" for v in row) for row in a)


DESIGN_HELP = "Built-in design name (see `usmc designs`) or path to a design TOML file."
