"""Commands about the plant: verify, dynamics, linearize, audit (``models`` lives in models.py)."""

from __future__ import annotations

from typing import Optional

import typer

from usmc.commands.common import (
    AT_HELP,
    JSON_HELP,
    MODEL_HELP,
    PARAM_HELP,
    _at,
    _emit_json,
    _finite_or_fail,
    _fmt_matrix,
    _load,
    _progress,
    _user_errors,
    app,
)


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
    from usmc.models.verify import verify

    m = _load(model, param, regular=False)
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
    from usmc.models.evaluate import dynamics_at

    data = dynamics_at(_load(model, param), _at(at))
    _finite_or_fail(data, "--at")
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
    from usmc.models.linearise import linearize

    lin = linearize(_load(model, param), _at(at))
    _finite_or_fail(lin.to_dict(), "--at")
    if json_out:
        _emit_json(lin.to_dict())
        return
    typer.echo(f"model {lin.model}   state: {', '.join(lin.state)}   inputs: {', '.join(lin.inputs)}")
    typer.echo("A =\n" + _fmt_matrix(lin.A))
    typer.echo("B =\n" + _fmt_matrix(lin.B))
    typer.echo(f"equilibrium residual f(x*, u*) = {_fmt_matrix([lin.equilibrium_residual]).strip()}")
    typer.echo(f"controllability rank {lin.controllability_rank} of {len(lin.state)} (staircase)")
    for mode in lin.uncontrollable_modes:
        typer.echo(
            f"  uncontrollable mode {mode['eigenvalue']} (x{mode['multiplicity']}): "
            f"left eigenvector {mode['left_eigenvector']}"
        )


@app.command("audit")
@_user_errors
def audit_cmd(
    model: str = typer.Argument(..., help=MODEL_HELP),
    at: Optional[str] = typer.Option(None, "--at", help=AT_HELP),
    depth: Optional[int] = typer.Option(
        None,
        "--depth",
        min=1,
        help="Fix the Lie-bracket depth (default: deepen until the rank is full, or has not grown for two "
        "depths, or depth 8).",
    ),
    full: bool = typer.Option(False, "--full", help="Include the eliminated coordinates (X, Y) in the state."),
    param: Optional[str] = typer.Option(None, "--param", help=PARAM_HELP),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Controllability audit: linear rank and PBH modes, Lie-bracket accessibility rank.

    Without --depth the brackets deepen until the rank is full, or it has not grown for two
    consecutive depths, or depth 8; the rank reached at each depth is printed.

    Example: usmc audit rolling-wheel --at psi_dot=2 --depth 3
    """
    from usmc.models.accessibility import audit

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
    for d, r in enumerate(data["rank_by_depth"], start=1):
        typer.echo(f"  depth {d}: accessibility rank {r} of {n}")
    typer.echo(
        f"accessibility rank {data['accessibility_rank']} of {n} at depth {data['depth']} ({data['stopped']}), "
        f"generic rank {data['generic_rank']}"
    )
    typer.echo(f"spanning brackets: {', '.join(data['brackets'])}")
    typer.echo(f"verdict: {data['verdict']}")
