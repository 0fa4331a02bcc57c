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
from usmc.commands.human import PARAM_HELP_DESIGN, estimation_rows, metric_rows, print_rows, with_parameters


@app.command("simulate")
@_user_errors
def simulate_cmd(
    design: str = typer.Argument(..., help=DESIGN_HELP + " With --controller none: a model name or file."),
    controller: str = typer.Option(
        "usmc",
        "--controller",
        help="usmc | linear | pfl-collocated | pfl-noncollocated | adaptive | none (free motion of the plant).",
    ),
    inputs: Optional[str] = typer.Option(
        None, "--input", help="With --controller none: inputs as functions of t, name=expr(t),... (others 0)."
    ),
    param: Optional[str] = typer.Option(
        None, "--param", help=PARAM_HELP_DESIGN + " With --controller none: the model's parameters."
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
    sensors: bool = typer.Option(
        False, "--sensors", help="Close the loop through simulated sensors and usmc_update (needs [estimation])."
    ),
    gains: Optional[str] = typer.Option(
        None, "--gains", help="Use the gains of an earlier synthesis (DIR/gains.json) instead of matching them again."
    ),
    precision: str = typer.Option(
        "double",
        "--precision",
        help="single: run the exported float C controller in the loop and compare it with double (sampled runs).",
    ),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Simulate the closed loop and print the verdict and metrics.

    With --controller none the argument may be a model: its free motion from rest (or from
    --initial), inputs zero or given by --input, integrated at 1e-12 tolerances; the energy
    drift is reported.

    Example: usmc simulate rolling-wheel --window 12.57,25.13 --json

    Example: usmc simulate chain-3 --controller none --initial theta1=0.3 --t-end 2
    """
    from usmc.models.units import units_of
    from usmc.synth.design.loader import load_design
    from usmc.synth.pipeline import synthesize
    from usmc.synth.sim.runner import simulate
    from usmc.writing import check_file, write_file

    for path, flag in ((csv, "--csv"), (plot, "--plot")):
        if path is not None:
            check_file(path, label=flag)  # before the run, not after it printed its results
    if controller == "none":
        return _free(design, param, inputs, initial, t_end, csv, plot, json_out)
    if inputs:
        from usmc.errors import InputError

        raise InputError("--input: only with --controller none (expected no --input for a controller)")
    if precision not in ("double", "single"):
        from usmc.errors import InputError

        raise InputError(f"--precision: is {precision!r} (expected double or single)")
    if precision == "single" and (sensors or controller != "usmc"):
        from usmc.errors import InputError

        raise InputError("--precision single: runs the usmc controller's exported step (expected no --sensors)")
    d = with_parameters(load_design(design), param)
    if gains is not None:
        d = _with_gains_file(d, gains)
    t_end, rate, win = _simulation_flags(d, t_end, rate, window)
    comparison = None
    estimation = None
    with _progress(f"synthesising {d.name}"):
        syn = synthesize(d, strict=False)  # what usmc synthesize exports (from --gains: no match)
    if sensors:
        from usmc.errors import DesignError
        from usmc.synth.sim.sensors import simulate_sensors

        if d.estimation is None:
            raise DesignError(f"--sensors: design {d.name!r} has no [estimation] table")
        with _progress(f"simulating {d.name} through its sensors"):
            run = simulate_sensors(
                d, syn, t_end=t_end, rate=rate, window=win, initial=_assignments(initial, "--initial")
            )
        res, estimation = run.result, run.estimation
    elif precision == "single":
        from usmc.synth.export.inloop import precision_comparison

        with _progress(f"simulating {d.name} with the single- and the double-precision controller"):
            comparison = precision_comparison(
                d, syn, t_end=t_end, initial=_assignments(initial, "--initial"), rate=rate, window=win
            )
        res = comparison.single
    else:
        with _progress(f"simulating {d.name} with the {controller} controller"):
            res = simulate(
                d,
                controller,
                synthesis=syn,
                t_end=t_end,
                initial=_assignments(initial, "--initial"),
                navigation=False if no_navigation else None,
                rate=rate,
                window=win,
            )
    if csv is not None:
        write_file(csv, res.to_csv(), label="--csv")
    if plot is not None:
        from usmc.synth.api import figure_png, simulation_plot

        write_file(plot, figure_png(simulation_plot(res, units_of(d.model))), label="--plot")
    data = res.to_dict()
    if estimation is not None:
        data["estimation"] = estimation  # lean error, encoder speed errors, dead-reckoning drift
    if comparison is not None:
        data["precision"] = comparison.to_dict()  # the single run's data, and what changed against double
    over = data["metrics"].get("inputs_over_limit") or {}
    if json_out:
        _emit_json(data)
    else:
        tail = ""
        if data["verdict"] != "ok":
            at = f" at t = {data['t_diverged']:.3f} s" if data.get("t_diverged") is not None else ""
            tail = f"{at} ({data['reason']})"
        flag = f"; peak input over its limit: {'; '.join(f'{k} {v}' for k, v in over.items())}" if over else ""
        typer.echo(f"design {data['design']}, controller {data['controller']}: {data['verdict']}{tail}{flag}")
        units = units_of(d.model)
        print_rows(metric_rows(data["metrics"], units), ("metric", "of", "value", "unit"), title="metrics of the run")
        if comparison is not None:
            cmp = comparison.to_dict()
            typer.echo(
                f"single precision: verdict {cmp['verdict_single']} (double {cmp['verdict_double']}), largest input "
                f"difference {cmp['max_input_difference']:.3g} {cmp['command_unit']}"
            )
            for key, change in cmp["metric_changes"].items():
                typer.echo(f"  {key}: {change:+.3g} relative to double")
        if estimation is not None:
            rows = estimation_rows(estimation, units, d.estimation.lean)
            print_rows(rows, ("estimate", "of", "value", "unit"), title="estimation through the sensors")
    if data["verdict"] != "ok":
        raise typer.Exit(4)  # diverged or unstable: the JSON and CSV are still written


def _free(model_name, param, inputs, initial, t_end, csv, plot, json_out):
    """``--controller none``: free motion of a model (or of a design's plant)."""
    from usmc.commands.common import _load, _number
    from usmc.models import is_builtin
    from usmc.models.units import units_of
    from usmc.synth.sim.free import free_motion
    from usmc.writing import write_file

    if is_builtin(model_name) or model_name.lower().endswith(".urdf") or "coordinates" in _toml_keys(model_name):
        model = _load(model_name, param)
    else:
        from usmc.synth.design.loader import load_design

        model = with_parameters(load_design(model_name), param).model
    span = _number(t_end, "--t-end", low=0.0, low_open=True, high=1e5) or 10.0
    with _progress(f"integrating the free motion of {model.name} over {span:g} s"):
        res = free_motion(model, span, _assignments(initial, "--initial"), _expressions(inputs))
    if csv is not None:
        write_file(csv, res.to_csv(), label="--csv")
    if plot is not None:
        from usmc.synth.api import figure_png, simulation_plot

        write_file(plot, figure_png(simulation_plot(res, units_of(model))), label="--plot")
    data = res.to_dict()
    if json_out:
        _emit_json(data)
    else:
        typer.echo(f"model {model.name}, free motion (no controller): {data['verdict']}")
        print_rows(metric_rows(data["metrics"], units_of(model)), ("metric", "of", "value", "unit"), title="metrics")
    if data["verdict"] != "ok":
        raise typer.Exit(4)


def _toml_keys(path: str) -> set:
    """Top-level keys of a TOML file (a model file has coordinates, a design file has model)."""
    import tomllib

    try:
        with open(path, "rb") as fh:
            return set(tomllib.load(fh))
    except (OSError, tomllib.TOMLDecodeError):
        return set()


def _expressions(text: Optional[str]) -> dict:
    """``name=expr(t),...`` of --input (commas inside parentheses belong to the expression)."""
    from usmc.errors import InputError

    out: dict = {}
    depth, start, parts = 0, 0, []
    text = text or ""
    for i, ch in enumerate(text):
        depth += ch == "("
        depth -= ch == ")"
        if ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    for part in (p.strip() for p in parts):
        if not part:
            continue
        name, eq, expr = part.partition("=")
        if not eq or not name.strip() or not expr.strip():
            raise InputError(f"--input: {part!r} is not name=expression (expected e.g. F=sin(2*t))")
        out[name.strip()] = expr.strip()
    return out


def _with_gains_file(design, path: str):
    """The design with the gains read from a gains.json file (strict JSON)."""
    from pathlib import Path

    from usmc.errors import InputError
    from usmc.jsonio import loads_strict
    from usmc.synth.pipeline import with_gains

    try:
        data = loads_strict(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise InputError(f"--gains {path}: cannot be read ({err.strerror or err})") from None
    except ValueError as err:
        raise InputError(f"--gains {path}: not a gains.json file ({err})") from None
    return with_gains(design, data, f"--gains {path}")
