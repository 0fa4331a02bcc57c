"""The sweep command: regions of attraction and robustness, on Dask."""

from __future__ import annotations

import sys
from typing import List, Optional

import typer

from usmc.commands.common import DESIGN_HELP, JSON_HELP, _assignments, _emit_json, _user_errors, app

#: The files a sweep writes into --out.
SWEEP_NAMES = ("runs.csv", "summary.json", "roa.png")


#: Refined boundary points printed (all are in summary.json).
SHOWN_POINTS = 40


@app.command("sweep")
@_user_errors
def sweep_cmd(
    design: str = typer.Argument(..., help=DESIGN_HELP),
    grid: List[str] = typer.Option([], "--grid", help="NAME=lo:hi:n initial values of a state (repeatable)."),
    samples: int = typer.Option(0, "--samples", help="Monte-Carlo draws of the varied parameters per grid point."),
    vary: List[str] = typer.Option(
        [], "--vary", help="NAME=uniform:lo:hi or NAME=normal:mu:sd, a plant parameter (repeatable)."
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
    sobol: bool = typer.Option(
        False, "--sobol", help="--samples quasi-random points (scrambled Sobol') over the --grid ranges and --vary."
    ),
    refine: Optional[float] = typer.Option(
        None, "--refine", help="Bisect the survival boundary along every grid line to this tolerance (axis units)."
    ),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Sweep initial values (--grid) and plant parameters (--vary) and summarise the verdicts.

    Example: usmc sweep segbot-holonomic --grid theta=-1.4:1.4:57 --compare linear --out roa

    Quasi-random: --grid NAME=a:b (ranges) --samples 1024 --sobol.  Boundaries: --refine 1e-3.
    """
    from usmc.errors import InputError
    from usmc.synth.sim.sweep import Axis, SweepSpec, Vary
    from usmc.synth.sim.sweep_run import execute
    from usmc.writing import check_folder

    check_folder(out, SWEEP_NAMES, label="--out")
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
            sobol=sobol,
            refine=refine,
        )
    except InputError as err:
        raise InputError(f"--{err}") from None
    summary = execute(spec, out, workers=workers, scheduler=scheduler, resume=resume, progress=sys.stderr.isatty())
    if json_out:
        _emit_json(summary)
        return
    _print_summary(summary, design)
    typer.echo(f"wrote {out}/runs.csv, summary.json, roa.png")


def _bound(value) -> str:
    """A survival boundary rounded for reading (None: no boundary within the grid)."""
    from usmc.commands.human import number

    return "beyond the grid" if value is None else number(value, 5)


def _print_summary(summary: dict, design: str) -> None:
    """Success by controller, survival boundaries and the worst run, as tables with units."""
    from usmc.commands.human import number, show, table
    from usmc.models.units import units_of
    from usmc.synth.design.loader import load_design

    model = load_design(design).model
    units = {**units_of(model), **{k: str(v) for k, v in (model.units or {}).items()}}
    ok = table(
        f"sweep of {summary['design']}: runs that stay bounded",
        *("controller", "runs", "ok", "success", "95 % interval"),
        right=("runs", "ok", "success"),
    )
    bounds = table(
        "survival boundaries along each grid axis (the others at nominal)",
        *("controller", "axis", "nominal", "from", "to", "unit"),
        right=("nominal", "from", "to"),
    )
    worst = table("worst run by metric", "controller", "run", "at", "verdict", "metric", "value", wrap=["at"])
    for c, s in summary["controllers"].items():
        lo, hi = s["ci95"]
        ok.add_row(c, str(s["runs"]), str(s["successes"]), f"{s['success_fraction']:.3f}", f"{lo:.3f} to {hi:.3f}")
        for name, b in s["boundaries"].items():
            bounds.add_row(
                c, name, number(b["nominal"], 6), _bound(b.get("lower")), _bound(b.get("upper")), units.get(name, "")
            )
        w = s.get("worst_case")
        if w:
            at = {k: v for k, v in w.items() if k not in ("run", "verdict", "metric", "value")}
            where = ", ".join(f"{k} = {number(v, 5)} {units.get(k, '')}".rstrip() for k, v in at.items())
            metric = str(w.get("metric", ""))
            unit = units.get(metric.rpartition(".")[2], "")
            value = number(w.get("value")) + (f" {unit}" if unit and w.get("value") is not None else "")
            worst.add_row(c, str(w.get("run", "")), where, str(w.get("verdict", "")), metric, value)
    vol = table(
        "estimated share of the swept box that stays bounded",
        *("controller", "estimate", "uncertainty", "kind"),
        right=("estimate", "uncertainty"),
        wrap=["kind"],
    )
    for c, s in summary["controllers"].items():
        v = s.get("volume_fraction")
        if v:
            if "standard_error" in v:
                unc = f"+- {v['standard_error']:.4f} (1 s.e.)"
            else:
                unc = f"{v['cells_inside']:.4f} to {v['cells_touching']:.4f}"
            vol.add_row(c, f"{v['estimate']:.4f}", unc, v["method"])
    parts = [ok]
    if vol.row_count:
        parts.append(vol)
    refined = summary.get("refined")
    if refined:
        pts = table(
            f"survival boundary by bisection to {number(refined['tolerance'])} ({refined['runs']} runs on "
            f"{refined['grid_runs']} grid runs)",
            *("controller", "axis", "at", "boundary", "inside", "outside", "unit"),
            right=("boundary", "inside", "outside"),
            wrap=["at"],
        )
        for pt in refined["points"][:SHOWN_POINTS]:
            line = ", ".join(f"{k} = {number(v, 5)}" for k, v in pt["at"].items())
            inside, outside = pt["bracket"]
            pts.add_row(
                pt["controller"], pt["axis"], line, number(pt["boundary"], 6), number(inside, 6), number(outside, 6),
                units.get(pt["axis"], ""),
            )  # fmt: skip
        more = len(refined["points"]) - SHOWN_POINTS
        if more > 0:
            pts.add_row("", "", f"... {more} more in summary.json", "", "", "", "")
        parts.append(pts)
    if bounds.row_count:
        parts.append(bounds)
    if worst.row_count:
        parts.append(worst)
    show(*parts)
