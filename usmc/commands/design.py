"""Commands about designs: designs, synthesize."""

from __future__ import annotations

from typing import Optional

import numpy as np
import typer

from usmc.commands.common import (
    DESIGN_HELP,
    JSON_HELP,
    _emit_json,
    _fmt_matrix,
    _print_table,
    _progress,
    _user_errors,
    app,
)
from usmc.commands.human import PARAM_HELP_DESIGN, with_parameters


@app.command("designs")
@_user_errors
def designs_cmd(json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    """List the built-in designs (the thesis's experiments).

    Example: usmc designs
    """
    from usmc.synth.design.loader import builtin_designs, load_design

    rows = []
    for name in builtin_designs():
        d = load_design(name)
        rows.append(
            {
                "name": name,
                "model": d.model.name,
                "tracked": ", ".join(d.tracked),
                "free": ", ".join(d.free),
                "gains": "matched" if d.match else "explicit",
                "reference": d.thesis,
            }
        )
    if json_out:
        _emit_json(rows)
        return
    _print_table(
        rows,
        {
            "name": "name",
            "model": "model",
            "tracked": "tracked",
            "free": "free",
            "gains": "gains",
            "reference": "thesis",
        },
    )


@app.command("synthesize")
@_user_errors
def synthesize_cmd(
    design: str = typer.Argument(..., help=DESIGN_HELP),
    out: str = typer.Option(..., "--out", help="Output folder (written atomically): gains.json, controller.c/.h/.py."),
    dt: float = typer.Option(0.01, "--dt", min=1e-6, help="Sample time of the exported step function [s]."),
    with_report: bool = typer.Option(False, "--report", help="Also write DIR/report.pdf."),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
    match_rate: float = typer.Option(
        None, "--rate", help="Match the gains to the discrete LQR at this rate [Hz] (as [match] rate = HZ)."
    ),
    rate_scan: bool = typer.Option(
        False, "--rate-scan", help="Also find the slowest stable sample rate [Hz] (sampled.min_stable_rate)."
    ),
    param: Optional[str] = typer.Option(None, "--param", help=PARAM_HELP_DESIGN),
):
    """Build the USMC law, take or match its gains (LQR + IPOPT), judge its stability, export it.

    Writes DIR/gains.json, DIR/controller.c, DIR/controller.h, DIR/controller_main.c (a 100 Hz
    loop) and DIR/controller.py.  The closed loop is judged continuous and sampled (ZOH) at the
    design's [simulation] rate, else 1/dt.  Writes nothing and exits with code 3 when a match
    is inexact (unless accept_best_fit = true), 4 when the law is singular at the operating point
    or a loop is unstable (unless accept_unstable = true in [control]).

    Example: usmc synthesize segbot-matched --out build/segbot
    """
    from usmc.commands.common import _number
    from usmc.synth.design.loader import load_design
    from usmc.synth.pipeline import controller_rate, synthesize

    dt = float(_number(dt, "--dt", low=0.0, low_open=True) or dt)
    d = with_parameters(load_design(design), param)
    if match_rate is not None:
        match_rate = float(_number(match_rate, "--rate", low=0.0, low_open=True) or match_rate)
        if d.match is None:
            from usmc.errors import DesignError

            raise DesignError(f"--rate: design {d.name!r} has explicit gains (expected a [match] table)")
        from dataclasses import replace

        d = replace(d, match=replace(d.match, rate=float(match_rate)))
    with _progress(f"synthesising {d.name}" + (" (matching gains with IPOPT)" if d.match else "")):
        result = synthesize(d, rate=controller_rate(d, dt))
    data = result.gains_json()
    if rate_scan:
        from usmc.synth.gains.ratescan import rate_scan as scan_rates

        with _progress(f"scanning the sample rate of {d.name}"):
            scan = scan_rates(result)
        data["sampled"] = {**(data.get("sampled") or {}), "min_stable_rate": scan.min_stable_rate}
        data["rate_scan"] = scan.to_dict()
    for warning in result.warnings:
        typer.echo(f"usmc: warning: {warning}", err=True)
    code = _verdict_messages(d, result, data)
    if json_out:
        _emit_json(data)
    else:
        _print_synthesis(d, data, result)
        if rate_scan:
            f_min = data["sampled"]["min_stable_rate"]
            shown = "none in the scanned range" if f_min is None else f"{f_min:.5g} Hz"
            typer.echo(f"  slowest stable sample rate: {shown} ({scan.reason})")
    if code:
        raise typer.Exit(code)
    files = _render(d, result, data, dt, with_report)
    from usmc.writing import write_folder

    write_folder(out, files, label="--out")
    if not json_out:
        typer.echo(f"wrote {', '.join(f'{out}/{name}' for name in files)}")


def _verdict_messages(d, result, data) -> int:
    """Print the stability and match verdicts on stderr; the exit code they call for (0, 3, 4)."""
    from usmc.synth.gains.stability import Verdict

    accept = bool(getattr(d, "accept_unstable", False))
    code = 0
    for loop in (result.continuous, result.sampled):
        if loop is None or loop.verdict is Verdict.STABLE:
            continue
        if loop.verdict is Verdict.UNSTABLE and not accept:
            typer.echo(
                f"usmc: error: {loop.describe()} (set accept_unstable = true in [control] to write it anyway)", err=True
            )
            code = 4
        else:
            note = " (accept_unstable = true: written anyway)" if loop.verdict is Verdict.UNSTABLE else ""
            typer.echo(f"usmc: warning: {loop.describe()}{note}", err=True)
    if data["exact"] is False and not d.match.accept_best_fit:
        typer.echo(
            "usmc: error: the gain match is not exact; set accept_best_fit = true in [match] to accept it", err=True
        )
        code = 3  # the inexact match comes first: the gains are not the design's
    if code:
        typer.echo("usmc: nothing written", err=True)
    return code


def _render(d, result, data, dt, with_report) -> dict:
    from usmc.jsonio import dumps
    from usmc.synth.export import render_all

    files: dict = {"gains.json": dumps(data) + "\n", **render_all(result, dt=dt)}
    if with_report:
        from usmc.reports.pdf import report_files
        from usmc.synth.run import run

        with _progress(f"simulating and writing the report of {d.name}"):
            files.update(report_files(run(d, synthesis=result)))  # the synthesis above: no second match
    return files


def _print_synthesis(d, data, result) -> None:
    levels = ", ".join(f"{k} at {v} level" for k, v in data["underactuation"]["levels"].items())
    typer.echo(
        f"design {d.name}: model {data['model']}, tracked {', '.join(data['tracked'])}, "
        f"free {', '.join(data['free'])} ({levels})"
    )
    typer.echo(f"  solved: {'; '.join(data['underactuation']['rows'])}")
    typer.echo(f"  Lambda = {np.round(data['Lambda'], 6).tolist()}")
    typer.echo("  Kd =\n" + _fmt_matrix(data["Kd"]))
    typer.echo(f"  eig sym(Kd) = {np.round(data['sym_Kd_eigenvalues'], 6).tolist()}")
    typer.echo("  K_linearized =\n" + _fmt_matrix(data["K_linearized"]))
    if data["K_lqr"] is not None:
        typer.echo("  K_lqr =\n" + _fmt_matrix(data["K_lqr"]))
        typer.echo(
            f"  residual {data['residual']:.3e} on {', '.join(data['columns'])}: "
            f"{'exact' if data['exact'] else 'NOT exact (best fit)'}"
        )
    for loop in (result.continuous, result.sampled):
        if loop is not None:
            typer.echo(f"  {loop.describe()}")
