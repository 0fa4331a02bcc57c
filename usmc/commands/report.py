"""The report command."""

from __future__ import annotations

import typer

from usmc.commands.common import (
    DESIGN_HELP,
    _progress,
    _user_errors,
    app,
)


@app.command("report")
@_user_errors
def report_cmd(
    design: str = typer.Argument(..., help=DESIGN_HELP),
    out: str = typer.Option(..., "--out", help="The PDF file to write (atomically)."),
):
    """Write the PDF report of a design: model, verification, controllability, synthesis, simulation.

    Example: usmc report segbot --out segbot.pdf
    """
    from usmc.reports import report
    from usmc.synth.design.loader import load_design

    d = load_design(design)
    with _progress(f"writing the report of {d.name}"):
        path = report(d, out)
    typer.echo(f"wrote {path}")
