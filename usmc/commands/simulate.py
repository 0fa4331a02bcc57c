"""The simulate command."""

from __future__ import annotations

from typing import Optional

import typer

from usmc.commands.common import (
    DESIGN_HELP,
    JSON_HELP,
    _assignments,
    _emit_json,
    _progress,
    _simulation_flags,
    _user_errors,
    app,
)


@app.command("simulate")
@_user_errors
def simulate_cmd(
    design: str = typer.Argument(..., help=DESIGN_HELP),
    controller: str = typer.Option(
        "usmc", "--controller", help="usmc | linear | pfl-collocated | pfl-noncollocated | adaptive"
    ),
    no_navigation: bool = typer.Option(
        False, "--no-navigation", help="Open-loop path following (thesis Figure 14) instead of the outer loop."
    ),
    t_end: Optional[float] = typer.Option(None, "--t-end", help="Simulated time in s (default: the design's)."),
    window: Optional[str] = typer.Option(None, "--window", help="t0,t1: window of the position-error metrics [s]."),
    initial: Optional[str] = typer.Option(None, "--initial", help="Initial state overrides: name=value,..."),
    rate: Optional[float] = typer.Option(None, "--rate", help="Sampled control at this rate [Hz] (ZOH)."),
    csv: Optional[str] = typer.Option(None, "--csv", help="Write the time series to this CSV file."),
    plot: Optional[str] = typer.Option(None, "--plot", help="Write a figure of the run to this PNG file."),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Simulate the closed loop and print the verdict and metrics.

    Example: usmc simulate rolling-wheel --window 12.57,25.13 --json
    """
    from usmc.synth.design.loader import load_design
    from usmc.synth.sim.runner import simulate
    from usmc.writing import write_file

    d = load_design(design)
    t_end, rate, win = _simulation_flags(d, t_end, rate, window)
    with _progress(f"simulating {d.name} with the {controller} controller"):
        res = simulate(
            d,
            controller,
            t_end=t_end,
            initial=_assignments(initial, "--initial"),
            navigation=False if no_navigation else None,
            rate=rate,
            window=win,
        )
    if csv:
        write_file(csv, res.to_csv(), label="--csv")
    if plot:
        from usmc.reports.figures import simulation_png

        write_file(plot, simulation_png(res), label="--plot")
    data = res.to_dict()
    over = data["metrics"].get("inputs_over_limit") or {}
    if json_out:
        _emit_json(data)
    else:
        tail = f" at t = {data['t_diverged']:.3f} s ({data['reason']})" if data["verdict"] != "ok" else ""
        flag = f"; peak input over its limit: {'; '.join(f'{k} {v}' for k, v in over.items())}" if over else ""
        typer.echo(f"design {data['design']}, controller {data['controller']}: {data['verdict']}{tail}{flag}")
        for key, value in data["metrics"].items():
            typer.echo(f"  {key}: {value}")
    if data["verdict"] != "ok":
        raise typer.Exit(4)  # diverged: the JSON and CSV are still written
