"""The report command."""

from __future__ import annotations

from typing import Optional

import typer

from usmc.commands.common import (
    DESIGN_HELP,
    _progress,
    _user_errors,
    app,
)
from usmc.commands.human import PARAM_HELP_DESIGN, with_parameters


@app.command("report")
@_user_errors
def report_cmd(
    design: str = typer.Argument(..., help=DESIGN_HELP),
    out: str = typer.Option(..., "--out", help="The PDF file to write (atomically); dynamics.json goes beside it."),
    sweep: Optional[str] = typer.Option(
        None, "--sweep", help="Output folder of `usmc sweep` (summary.json, runs.csv) to include."
    ),
    param: Optional[str] = typer.Option(None, "--param", help=PARAM_HELP_DESIGN),
    source: bool = typer.Option(
        False, "--source", help="Also keep the Typst source FILE.typ and its figures (FILE.figures/) beside the PDF."
    ),
):
    """Write the PDF report of a design: model, verification, controllability, synthesis, simulation.

    The report is a Typst document compiled to PDF: numbered sections with PDF bookmarks,
    equations and matrices in math mode, tables that break across pages.  The readable M, C, G,
    B and the figures are cached in the user cache folder, so a second report of the same design
    is faster; the PDF is the same on every run.  Next to FILE.pdf goes FILE.dynamics.json with
    every entry of M, C, G, B in full; with `--source` also FILE.typ and FILE.figures/, which
    `typst compile FILE.typ` turns into the same PDF.

    Example: usmc report segbot --out segbot.pdf
    """
    from pathlib import Path

    from usmc.synth.design.loader import load_design
    from usmc.synth.run import run
    from usmc.writing import check_file

    path = check_file(Path(out), label="--out")  # before the run, not after it
    d = with_parameters(load_design(design), param)
    with _progress(f"verifying, synthesising and simulating {d.name}"):
        result = run(d, sweep=sweep)
    with _progress(f"writing the report of {d.name}"):
        from usmc.reports.pdf import report  # the plotting library's import counts to this stage

        report(result, path, with_source=source)
    typer.echo(f"wrote {path}")
