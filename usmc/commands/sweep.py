"""The sweep command: regions of attraction and robustness, on Dask."""

from __future__ import annotations

import sys
from typing import List, Optional

import typer

from usmc.commands.common import DESIGN_HELP, JSON_HELP, _assignments, _emit_json, _user_errors, app


@app.command("sweep")
@_user_errors
def sweep_cmd(
    design: str = typer.Argument(..., help=DESIGN_HELP),
    grid: List[str] = typer.Option([], "--grid", help="NAME=a:b:n initial values of a state (repeatable)."),
    samples: int = typer.Option(0, "--samples", help="Monte-Carlo draws of the varied parameters per grid point."),
    vary: List[str] = typer.Option(
        [], "--vary", help="NAME=uniform:a:b or NAME=normal:mu:sd, a plant parameter (repeatable)."
    ),
    controller: List[str] = typer.Option(["usmc"], "--controller", help="Controller (repeatable)."),
    compare: List[str] = typer.Option([], "--compare", help="Also sweep this controller over the same runs."),
    t_end: Optional[float] = typer.Option(None, "--t-end", help="Simulated time per run in s (default: the design's)."),
    workers: Optional[int] = typer.Option(
        None, "--workers", help="Worker processes of the local Dask cluster (default: cores; 0: no Dask)."
    ),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Address of a Dask scheduler (tcp://host:8786)."),
    relative: bool = typer.Option(False, "--relative", help="Grid values are offsets from the design's initial state."),
    seed: int = typer.Option(0, "--seed", help="Seed of the Monte-Carlo draws."),
    method: str = typer.Option("compiled", "--method", help="compiled (fixed-step RK4 in C) or cvodes."),
    out: str = typer.Option(..., "--out", help="Output folder (runs.csv, summary.json, roa.png)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the sweep in --out, skipping finished runs."),
    param: Optional[str] = typer.Option(
        None, "--param", help="Plant parameter overrides for every run: name=value,... (the controller follows)."
    ),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Sweep initial values (--grid) and plant parameters (--vary) and summarise the verdicts.

    Example: usmc sweep segbot-holonomic --grid theta=-1.4:1.4:57 --compare linear --out roa
    """
    from usmc.errors import InputError
    from usmc.synth.sim.sweep import Axis, SweepSpec, Vary
    from usmc.synth.sim.sweep_run import execute

    if workers is not None and scheduler:
        raise InputError("--workers and --scheduler: give one of them")
    if workers is not None and workers < 0:
        raise InputError(f"--workers: {workers} (expected 0 or more)")
    try:
        spec = SweepSpec(
            design=design,
            grid=tuple(Axis.parse(g) for g in grid),
            vary=tuple(Vary.parse(v) for v in vary),
            samples=samples,
            controllers=tuple(dict.fromkeys([*controller, *compare])),
            t_end=t_end,
            relative=relative,
            seed=seed,
            method=method,
            parameters=_assignments(param, "--param"),
        )
    except InputError as err:
        raise InputError(f"--{err}") from None
    summary = execute(spec, out, workers=workers, scheduler=scheduler, resume=resume, progress=sys.stderr.isatty())
    if json_out:
        _emit_json(summary)
        return
    for c, s in summary["controllers"].items():
        lo, hi = s["ci95"]
        typer.echo(f"{c}: {s['successes']}/{s['runs']} ok, success {s['success_fraction']:.3f} (95% {lo:.3f}-{hi:.3f})")
        for name, b in s["boundaries"].items():
            lo_b, hi_b = (_bound(b.get(k)) for k in ("lower", "upper"))
            typer.echo(f"  {name}: survives from {lo_b} to {hi_b} (nominal {b['nominal']:.6g})")
    typer.echo(f"wrote {out}/runs.csv, summary.json, roa.png")


def _bound(value) -> str:
    """A survival boundary rounded for reading (None: no boundary within the grid)."""
    return "beyond the grid" if value is None else f"{value:.5g}"
