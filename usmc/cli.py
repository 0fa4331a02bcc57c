"""Command line: parse, call one library function, print.  No math here.

User errors (unknown model, malformed ``--at``, bad TOML) print one line on stderr and exit
with code 2; checks that fail exit with 1.
"""

from __future__ import annotations

import contextlib
import functools
import json
import sys
from typing import Optional

import numpy as np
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

    with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                  console=Console(stderr=True), transient=True) as bar:
        bar.add_task(description, total=None)
        yield


def _emit_json(data) -> None:
    typer.echo(json.dumps(data, indent=2))


def _is_coordinate_like(model, expr) -> bool:
    """A definition linear in the coordinates (phi = R (psi_r - psi_l) / W) is an eliminated angle."""
    import casadi as ca

    q = model.symbols.q
    return not ca.depends_on(expr, model.symbols.q_dot) and not ca.depends_on(ca.jacobian(expr, q), q) \
        and ca.depends_on(expr, q)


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


@app.command("models")
@_user_errors
def models_cmd(json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    """List the built-in models.

    Example: usmc models
    """
    from usmc.models import builtin_names, get_model

    rows = []
    for name in builtin_names():
        m = get_model(name)
        hidden = list(m.eliminated) + [k for k, v in m.symbols.definitions.items() if _is_coordinate_like(m, v)]
        coords = ", ".join(m.coordinates) + (f" ({', '.join(hidden)})" if hidden else "")
        rows.append({"name": name, "coordinates": coords, "inputs": ", ".join(m.inputs), "reference": m.reference})
    if json_out:
        _emit_json(rows)
        return
    _print_table(rows, {"name": "name", "coordinates": "coordinates (eliminated)", "inputs": "inputs",
                        "reference": "thesis"})


@app.command("verify")
@_user_errors
def verify_cmd(
    model: str = typer.Argument(..., help=MODEL_HELP),
    param: Optional[str] = typer.Option(None, "--param", help=PARAM_HELP),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Check the derived dynamics numerically; exit code 0 iff every check passes.

    Checks: M positive definite, M_dot - 2C skew, Lagrange's equations (independently
    derived), energy conservation, and for non-holonomic models the rolling constraints.

    Example: usmc verify segbot --json
    """
    from usmc.synth.verify import verify

    m = _load(model, param)
    with _progress(f"verifying {m.name}"):
        report = verify(m)
    if json_out:
        _emit_json(report.to_dict())
    else:
        typer.echo(f"model {report.model}")
        for c in report.checks:
            mark = "PASS" if c.passed else "FAIL"
            rel = ">" if c.name == "mass_matrix_pd" else "<="
            typer.echo(f"  {mark}  {c.name:<15} {c.value:11.3e}  (must be {rel} {c.tolerance:.1e})  {c.detail}")
        typer.echo("all checks passed" if report.passed else "some checks FAILED")
    raise typer.Exit(0 if report.passed else 1)


@app.command("dynamics")
@_user_errors
def dynamics_cmd(
    model: str = typer.Argument(..., help=MODEL_HELP),
    at: Optional[str] = typer.Option(None, "--at", help=AT_HELP + " Inputs default to 0."),
    param: Optional[str] = typer.Option(None, "--param", help=PARAM_HELP),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """M, C, G, B, Cd and the accelerations q_ddot at a state.

    Example: usmc dynamics cart-pole --at theta=pi/6,theta_dot=1,F=2
    """
    from usmc.synth.evaluate import dynamics_at

    data = dynamics_at(_load(model, param), _at(at))
    if json_out:
        _emit_json(data)
        return
    typer.echo(f"model {data['model']}   coordinates: {', '.join(data['coordinates'])}")
    for key in ("M", "C", "G", "B", "Cd"):
        typer.echo(f"{key} =\n{_fmt_matrix(data[key] if key != 'G' else [[v] for v in data[key]])}")
    typer.echo("q_ddot =\n" + _fmt_matrix([data["q_ddot"]]))


@app.command("linearize")
@_user_errors
def linearize_cmd(
    model: str = typer.Argument(..., help=MODEL_HELP),
    at: Optional[str] = typer.Option(None, "--at", help=AT_HELP),
    param: Optional[str] = typer.Option(None, "--param", help=PARAM_HELP),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """A and B at an operating point (equilibrium or steady motion) and the controllability rank.

    Example: usmc linearize rolling-wheel --at psi_dot=2
    """
    from usmc.synth.linearise import linearize

    lin = linearize(_load(model, param), _at(at))
    if json_out:
        _emit_json(lin.to_dict())
        return
    typer.echo(f"model {lin.model}   state: {', '.join(lin.state)}   inputs: {', '.join(lin.inputs)}")
    typer.echo("A =\n" + _fmt_matrix(lin.A))
    typer.echo("B =\n" + _fmt_matrix(lin.B))
    typer.echo(f"equilibrium residual f(x*, u*) = {_fmt_matrix([lin.equilibrium_residual]).strip()}")
    typer.echo(f"controllability rank {lin.controllability_rank} of {len(lin.state)} (staircase)")
    for mode in lin.uncontrollable_modes:
        typer.echo(f"  uncontrollable mode {mode['eigenvalue']} (x{mode['multiplicity']}): "
                   f"left eigenvector {mode['left_eigenvector']}")


@app.command("audit")
@_user_errors
def audit_cmd(
    model: str = typer.Argument(..., help=MODEL_HELP),
    at: Optional[str] = typer.Option(None, "--at", help=AT_HELP),
    depth: int = typer.Option(3, "--depth", min=1, help="Maximum Lie-bracket depth."),
    full: bool = typer.Option(False, "--full", help="Include the eliminated coordinates (X, Y) in the state."),
    param: Optional[str] = typer.Option(None, "--param", help=PARAM_HELP),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Controllability audit: linear rank and PBH modes, Lie-bracket accessibility rank.

    Example: usmc audit rolling-wheel --at psi_dot=2 --depth 3
    """
    from usmc.synth.audit import audit

    result = audit(_load(model, param), _at(at), depth=depth, full=full)
    data = result.to_dict()
    if json_out:
        _emit_json(data)
        return
    n = len(data["state"])
    typer.echo(f"state: {', '.join(data['state'])}")
    typer.echo(f"linear controllability rank {data['linear_rank']} of {n}")
    for mode in data["uncontrollable_modes"]:
        typer.echo(f"  uncontrollable mode {mode['eigenvalue']}: {mode['left_eigenvector']}")
    typer.echo(f"accessibility rank {data['accessibility_rank']} of {n} (depth <= {data['depth']}), "
               f"generic rank {data['generic_rank']}")
    typer.echo(f"spanning brackets: {', '.join(data['brackets'])}")
    typer.echo(f"verdict: {data['verdict']}")


@app.command("designs")
@_user_errors
def designs_cmd(json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    """List the built-in designs (the thesis's experiments).

    Example: usmc designs
    """
    from usmc.synth.design import builtin_designs, load_design

    rows = []
    for name in builtin_designs():
        d = load_design(name)
        rows.append({"name": name, "model": d.model.name, "tracked": ", ".join(d.tracked),
                     "free": ", ".join(d.free), "gains": "matched" if d.match else "explicit",
                     "reference": d.thesis})
    if json_out:
        _emit_json(rows)
        return
    _print_table(rows, {"name": "name", "model": "model", "tracked": "tracked", "free": "free",
                        "gains": "gains", "reference": "thesis"})


DESIGN_HELP = "Built-in design name (see `usmc designs`) or path to a design TOML file."


@app.command("synthesize")
@_user_errors
def synthesize_cmd(
    design: str = typer.Argument(..., help=DESIGN_HELP),
    out: str = typer.Option(..., "--out", help="Output folder (written atomically): gains.json, controller.c/.h/.py."),
    dt: float = typer.Option(0.01, "--dt", min=1e-6, help="Sample time of the exported step function [s]."),
    with_report: bool = typer.Option(False, "--report", help="Also write DIR/report.pdf."),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Build the USMC law, take or match its gains (LQR + IPOPT), export it as C and Python.

    Writes DIR/gains.json, DIR/controller.c, DIR/controller.h, DIR/controller_main.c (a 100 Hz
    loop) and DIR/controller.py.  Exit code 3 when a match is inexact and the design does not
    set accept_best_fit = true.

    Example: usmc synthesize segbot-matched --out build/segbot
    """
    from usmc.synth.design import load_design
    from usmc.synth.export import render_all
    from usmc.synth.synthesize import synthesize
    from usmc.writing import write_folder

    d = load_design(design)
    with _progress(f"synthesising {d.name}" + (" (matching gains with IPOPT)" if d.match else "")):
        result = synthesize(d)
    data = result.gains_json()
    files = {"gains.json": json.dumps(data, indent=2) + "\n", **render_all(result, dt=dt)}
    if with_report:
        import tempfile
        from pathlib import Path

        from usmc.reports import report

        with tempfile.TemporaryDirectory() as tmp, _progress(f"writing the report of {d.name}"):
            pdf = Path(tmp) / "report.pdf"
            report(d, pdf)
            files["report.pdf"] = pdf.read_bytes()
    write_folder(out, files)
    for warning in result.warnings:
        typer.echo(f"usmc: warning: {warning}", err=True)
    if json_out:
        _emit_json(data)
    else:
        typer.echo(f"design {d.name}: model {data['model']}, tracked {', '.join(data['tracked'])}, "
                   f"free {', '.join(data['free'])} ({', '.join(f'{k} at {v} level' for k, v in data['underactuation']['levels'].items())})")
        typer.echo(f"  solved: {'; '.join(data['underactuation']['rows'])}")
        typer.echo(f"  Lambda = {np.round(data['Lambda'], 6).tolist()}")
        typer.echo("  Kd =\n" + _fmt_matrix(data["Kd"]))
        typer.echo(f"  eig sym(Kd) = {np.round(data['sym_Kd_eigenvalues'], 6).tolist()}")
        typer.echo("  K_linearized =\n" + _fmt_matrix(data["K_linearized"]))
        if data["K_lqr"] is not None:
            typer.echo("  K_lqr =\n" + _fmt_matrix(data["K_lqr"]))
            typer.echo(f"  residual {data['residual']:.3e} on {', '.join(data['columns'])}: "
                       f"{'exact' if data['exact'] else 'NOT exact (best fit)'}")
        typer.echo(f"wrote {', '.join(f'{out}/{name}' for name in files)}")
    if data["exact"] is False and not d.match.accept_best_fit:
        typer.echo("usmc: error: the gain match is not exact; set accept_best_fit = true in [match] to accept it",
                   err=True)
        raise typer.Exit(3)


@app.command("simulate")
@_user_errors
def simulate_cmd(
    design: str = typer.Argument(..., help=DESIGN_HELP),
    controller: str = typer.Option("usmc", "--controller",
                                   help="usmc | linear | pfl-collocated | pfl-noncollocated | adaptive"),
    no_navigation: bool = typer.Option(False, "--no-navigation",
                                       help="Open-loop path following (thesis Figure 14) instead of the outer loop."),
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
    from usmc.errors import InputError
    from usmc.models.expr import parse_assignments
    from usmc.synth.design import load_design
    from usmc.synth.simulate import simulate
    from usmc.writing import write_file

    win = None
    if window:
        try:
            win = tuple(float(v) for v in window.split(","))
        except ValueError:
            raise InputError(f"--window: {window!r} is not t0,t1") from None
        if len(win) != 2 or win[1] < win[0]:
            raise InputError(f"--window: {window!r} is not t0,t1 with t0 <= t1")
    d = load_design(design)
    with _progress(f"simulating {d.name} with the {controller} controller"):
        res = simulate(d, controller, t_end=t_end, initial=parse_assignments(initial or "", "--initial"),
                       navigation=False if no_navigation else None, rate=rate, window=win)
    if csv:
        write_file(csv, res.to_csv())
    if plot:
        from usmc.reports.figures import simulation_png

        write_file(plot, simulation_png(res))
    data = res.to_dict()
    if json_out:
        _emit_json(data)
        return
    tail = f" at t = {data['t_diverged']:.3f} s ({data['reason']})" if data["verdict"] != "ok" else ""
    typer.echo(f"design {data['design']}, controller {data['controller']}: {data['verdict']}{tail}")
    for key, value in data["metrics"].items():
        typer.echo(f"  {key}: {value}")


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
    from usmc.synth.design import load_design

    d = load_design(design)
    with _progress(f"writing the report of {d.name}"):
        path = report(d, out)
    typer.echo(f"wrote {path}")


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
