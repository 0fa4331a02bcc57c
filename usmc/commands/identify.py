"""The identify command: fit model parameters to logged data (docs/identify.md)."""

from __future__ import annotations

import math
from typing import List, Optional

import typer

from usmc.commands.common import JSON_HELP, PARAM_HELP, _emit_json, _progress, _user_errors, app

IDENTIFY_MODEL_HELP = "Built-in model name, 'dc-motor' (thesis eq 110-113), or path to a model TOML file."


@app.command("identify")
@_user_errors
def identify_cmd(
    model: str = typer.Argument(..., help=IDENTIFY_MODEL_HELP),
    data: List[str] = typer.Option(
        ..., "--data", help="CSV log: header t (time, optional), inputs, measured outputs (repeatable: one fit)."
    ),
    fit: str = typer.Option(..., "--fit", help="Parameters to estimate: name,..."),
    param: Optional[str] = typer.Option(None, "--param", help=PARAM_HELP + " (first guesses of fitted ones)"),
    model_output: Optional[List[str]] = typer.Option(
        None, "--model-output", help="column=expression,...: what a column measures (repeatable)."
    ),
    ignore: Optional[str] = typer.Option(None, "--ignore", help="Columns to leave out: name,..."),
    bounds: Optional[str] = typer.Option(None, "--bounds", help="name=lo:hi,... (an empty side is unbounded)."),
    guess: Optional[str] = typer.Option(None, "--guess", help="Initial guesses: name=value,..."),
    initial: Optional[str] = typer.Option(
        None,
        "--initial",
        help="Initial state: name=value,... (the rest estimated), 'data' (first row of the logged states) "
        "or 'estimate' (default, unless the log states it).",
    ),
    input_hold: Optional[str] = typer.Option(
        None,
        "--input-hold",
        help="How the logged inputs were applied between samples: zoh (a digital loop's command; default "
        "unless the log states it), linear or cubic (a sampled continuous signal).",
    ),
    method: str = typer.Option(
        "auto", "--method", help="auto (segments from the model's unstable modes), single or multiple shooting."
    ),
    segments: Optional[int] = typer.Option(None, "--segments", min=1, help="Multiple-shooting segments per log."),
    steps: int = typer.Option(4, "--steps", min=1, help="RK4 steps per sample interval."),
    plot: Optional[str] = typer.Option(
        None, "--plot", help="Write measured against fitted, and residuals, to this PNG."
    ),
    toml_out: Optional[str] = typer.Option(
        None, "--toml", help="Set the fitted values in this model or design file's [parameters] (created if absent)."
    ),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Fit parameters of a model to logged data by least squares, with 95 % intervals.

    Exit code 4 when the fit does not explain the data (the optimiser did not converge, the
    replay diverges, a parameter is at its bound, or the residual is far above the noise); the
    results are still written.

    Example: usmc identify cart-pole --data examples/data/cart_pole_balancing.csv --fit m_p,J
    """
    from pathlib import Path

    from usmc.errors import InputError
    from usmc.models import get_model
    from usmc.models.expr import parse_assignments
    from usmc.synth.identify import MOTOR_MODEL, FitSpec, dc_motor_model, identify, read_csv
    from usmc.synth.identify.report import check_toml_target, plot_fit, toml_snippet, toml_update
    from usmc.writing import check_file, write_file

    for path, flag in ((plot, "--plot"), (toml_out, "--toml")):
        if path:
            check_file(path, label=flag)  # before the fit
    names = tuple(n.strip() for n in fit.split(",") if n.strip())
    if not names:
        raise InputError("--fit: no parameter names (expected name,...)")
    source = initial.strip() if initial and initial.strip() in ("data", "estimate") else None
    if input_hold is not None and input_hold not in ("zoh", "linear", "cubic"):
        raise InputError(f"--input-hold: {input_hold!r} (expected zoh, linear or cubic)")
    if method not in ("auto", "single", "multiple"):
        raise InputError(f"--method: {method!r} (expected auto, single or multiple)")
    if segments is not None and method == "single" and segments > 1:
        raise InputError(f"--segments: {segments} segments with --method single (expected --method multiple)")
    spec = FitSpec(
        fit=names,
        parameters=parse_assignments(param or "", "--param"),
        guess=parse_assignments(guess or "", "--guess"),
        bounds=_bounds(bounds or ""),
        outputs=_outputs(model_output or []),
        initial={} if source else parse_assignments(initial or "", "--initial"),
        initial_source=source,
        hold=input_hold,
        method="multiple" if segments is not None and segments > 1 and method == "auto" else method,
        segments=segments,
        ignore=tuple(c.strip() for c in (ignore or "").split(",") if c.strip()),
        steps=steps,
    )
    m = dc_motor_model() if model == MOTOR_MODEL else get_model(model)
    logs = [read_csv(d) for d in data]
    target = None
    if toml_out and Path(toml_out).is_file():
        target = Path(toml_out).read_text()
        check_toml_target(target, toml_out)
    with _progress(f"fitting {', '.join(names)} of {m.name}"):
        result = identify(m, logs, spec)
    if plot:
        write_file(plot, plot_fit(result), label="--plot")
    if toml_out:
        text = toml_snippet(result) if target is None else toml_update(result, target, toml_out)
        write_file(toml_out, text, label="--toml")
    if json_out:
        _emit_json(result.to_dict())
    else:
        _print_fit(result, m, spec)
        if toml_out:
            what = "the [parameters] table" if target is None else "its [parameters]"
            typer.echo(f"wrote {toml_out} ({what}, values to 12 significant digits)")
        else:
            typer.echo("--toml FILE sets these values in a model or design file's [parameters]")
    if not result.ok:
        typer.echo(f"usmc: identify: {result.verdict}", err=True)
        raise typer.Exit(4)


def _bounds(text: str) -> dict[str, tuple[float, float]]:
    """``name=lo:hi,...`` with constant expressions or empty sides (unbounded)."""
    from usmc.errors import InputError
    from usmc.models.expr import parse_assignments

    out: dict[str, tuple[float, float]] = {}
    for index, item in enumerate(i for i in text.split(",") if i.strip()):
        name, sep, rng = item.partition("=")
        lo, colon, hi = rng.partition(":")
        name = name.strip()
        if not sep or not colon or not name.isidentifier():
            raise InputError(f"--bounds: item {index + 1} {item.strip()!r} is not name=lo:hi")
        if name in out:
            raise InputError(f"--bounds: {name!r} is given twice")
        sides = []
        for side, default in ((lo, -math.inf), (hi, math.inf)):
            side = side.strip()
            if not side or side in ("inf", "-inf", "+inf"):
                sides.append(default if not side else float(side))
            else:
                sides.append(parse_assignments(f"{name}={side}", "--bounds")[name])
        out[name] = (sides[0], sides[1])
    return out


def _outputs(items: list[str]) -> dict[str, str]:
    """``column=expression`` pairs, split at commas outside parentheses."""
    from usmc.errors import InputError

    out: dict[str, str] = {}
    for text in items:
        for item in _split_top(text):
            col, sep, expr = item.partition("=")
            col = col.strip()
            if not sep or not col or not expr.strip():
                raise InputError(f"--model-output: {item.strip()!r} is not column=expression")
            if col in out:
                raise InputError(f"--model-output: column {col!r} is given twice")
            out[col] = expr.strip()
    return out


def _split_top(text: str) -> list[str]:
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += {"(": 1, ")": -1}.get(ch, 0)
        if ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p for p in parts if p.strip()]


def _print_fit(result, model, spec) -> None:
    """The estimates with their units, the initial states, and the quality of the fit, as tables."""
    from usmc.commands.human import key_value_table, number, show, table
    from usmc.models.units import units_of

    data = result.to_dict()
    units = {**units_of(model), **{k: str(v) for k, v in (model.units or {}).items()}}
    files = ", ".join(data["data"])
    t = table(
        f"fitted parameters of {data['model']} ({data['kind']} data {files})",
        *("parameter", "value", "stderr", "95 % interval", "unit"),
        right=("value", "stderr"),
        wrap=("95 % interval",),
    )

    def add(name, e, label=None):
        if e["ci95"] is None:
            ci = e.get("reason") or e.get("source") or "-"
        else:
            ci = f"{number(e['ci95'][0], 6)} to {number(e['ci95'][1], 6)}"
        t.add_row(label or name, number(e["value"], 6), number(e["stderr"]), ci, units.get(name, ""))

    for name, e in data["parameters"].items():
        add(name, e)
    for block in data.get("initial", []):
        for name, e in block["states"].items():
            where = f" ({block['data']})" if len(data["data"]) > 1 else ""
            add(name, e, f"{name}(t0){where}" + ("" if e.get("source") == "estimated" else f", {e['source']}"))
    measured = {units.get(spec.outputs.get(c, c).strip(), "") for c in data["outputs"]}
    unit = measured.pop() if len(measured) == 1 else ""
    facts = [
        ("rows", str(data["rows"])),
        ("outputs", ", ".join(data["outputs"])),
        ("method", data["method"]),
    ]
    if data["kind"] == "dynamic":
        why = {
            "default": "the default: a digital loop's command, held until its next update",
            "given": "as asked",
            "stated in the log": "stated in the log",
        }
        holds = sorted({f"{h} ({why.get(data['input_hold_source'][f], '')})" for f, h in data["input_hold"].items()})
        facts.append(("input hold", "; ".join(holds)))
        facts.append(("segments", ", ".join(str(v) for v in data["segments"].values())))
    facts += [
        ("SSR", number(data["residual"], 6) + (f" {unit}^2" if unit else "")),
        ("sigma", number(data["sigma"]) + (f" {unit}" if unit and data["sigma"] is not None else "")),
        ("degrees of freedom", str(data["dof"])),
        ("converged", ("yes: " if data["converged"] else "NO: ") + result.message),
    ]
    white = data["residual_whiteness"]
    if white is not None:
        verdict = "white" if white["white"] else "NOT white"
        facts.append(("residuals", f"{verdict} (Ljung-Box, smallest p = {number(white['p_value'], 3)})"))
    facts.append(
        (
            "intervals",
            {"gauss-newton": "Gauss-Newton", "newey-west": "Newey-West (correlated residuals)"}.get(
                data["intervals"], "none"
            ),
        )
    )
    if data.get("integration_error") is not None:
        change = number(data["integration_error"], 2) + (f" {unit}" if unit else "")
        facts.append(("integration check", f"steps doubled: max output change {change}"))
    facts.append(("verdict", data["verdict"]))
    show(t, key_value_table("fit", facts))
