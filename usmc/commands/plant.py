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
        _print_verify(report, m)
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

    m = _load(model, param)
    data = dynamics_at(m, _at(at))
    _finite_or_fail(data, "--at")
    if json_out:
        _emit_json(data)
        return
    _print_dynamics(data, m)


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

    m = _load(model, param)
    lin = linearize(m, _at(at))
    _finite_or_fail(lin.to_dict(), "--at")
    if json_out:
        _emit_json(lin.to_dict())
        return
    _print_linearization(lin.to_dict(), m)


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

    m = _load(model, param)
    point = _at(at)
    result = audit(m, point, depth=depth, full=full)
    data = result.to_dict()
    if json_out:
        _emit_json(data)
        return
    _print_audit(data, m, point)


# --------------------------------------------------------------------------- human output


def _dims_of(model, names):
    """The model's units by name and the :class:`~usmc.commands.human.Dims` of ``names`` (None: other unit)."""
    from usmc.commands.human import dims
    from usmc.models.units import units_of

    units = units_of(model)
    return units, [dims(units.get(n)) for n in names]


def _uniform(unit_rows) -> str:
    """The unit shared by every entry of a matrix, else empty."""
    found = {u for row in unit_rows for u in row}
    return found.pop() if len(found) == 1 else ""


def _print_verify(report, model) -> None:
    """The checks as a table: value, tolerance and unit (relative, or the unit of M's entries)."""
    from usmc.commands.human import Dims, entry_units, generalised_force, number, show, table

    units, q = _dims_of(model, model.coordinates)
    forces = [generalised_force(d) for d in q]
    unit_of = {  # min eigenvalue of M, and |M_dot - 2C| entries: one unit when all coordinates are alike
        "mass_matrix_pd": _uniform(entry_units(forces, q, Dims(s=2))),
        "skew_symmetry": _uniform(entry_units(forces, q, Dims(s=1))),
    }
    where = ", ".join(f"{c} [{units[c]}]" for c in model.coordinates)
    t = table(
        f"verify {report.model}: checks of the derived dynamics (coordinates {where})",
        *("check", "result", "value", "must be", "unit", "what"),
        right=("value",),
        wrap=("what",),
    )
    for c in report.checks:
        rel = ">" if c.name == "mass_matrix_pd" else "<="
        unit = "relative" if "relative" in c.detail else unit_of.get(c.name, "")
        must = f"{rel} {number(c.tolerance, 2)}"
        t.add_row(c.name, "PASS" if c.passed else "FAIL", number(c.value), must, unit, c.detail)
    show(t)
    typer.echo("all checks passed" if report.passed else "some checks FAILED")


def _print_dynamics(data: dict, model) -> None:
    """The point, M, C, G, B, Cd and q_ddot as tables; each entry's unit from the coordinates' units."""
    from usmc.commands.human import Dims, entry_units, generalised_force, matrix_table, show, values_table

    q_names, u_names = data["coordinates"], data["inputs"]
    units, q = _dims_of(model, q_names)
    _, u = _dims_of(model, u_names)
    forces = [generalised_force(d) for d in q]
    force_text = {n: ("" if f is None else f.text()) for n, f in zip(q_names, forces)}
    point = {**data["state"], **data["input_values"]}
    show(
        values_table(f"dynamics of {data['model']} at", point, units, digits=6, header="state / input"),
        matrix_table("M(q): mass matrix", data["M"], q_names, q_names, entry_units(forces, q, Dims(s=2))),
        matrix_table("C(q, q_dot): Coriolis matrix", data["C"], q_names, q_names, entry_units(forces, q, Dims(s=1))),
        values_table("G(q): gravity (generalised forces)", dict(zip(q_names, data["G"])), force_text, 5, "row"),
        matrix_table("B(q): input matrix", data["B"], q_names, u_names, entry_units(forces, u)),
        matrix_table("Cd: damping matrix", data["Cd"], q_names, q_names, entry_units(forces, q, Dims(s=1))),
        values_table(
            "q_ddot: accelerations",
            dict(zip(q_names, data["q_ddot"])),
            {n: f"{units[n]}/s^2" for n in q_names},
            5,
            "coordinate",
        ),
    )


def _print_linearization(data: dict, model) -> None:
    """The operating point, A, B (entries with units), f(x*, u*), the rank and uncontrollable modes."""
    from usmc.commands.human import SECOND, entry_units, matrix_table, rate_unit, show, values_table

    state, inputs = data["state"], data["inputs"]
    units, x = _dims_of(model, state)
    _, u = _dims_of(model, inputs)
    rates = [None if d is None else d - SECOND for d in x]
    parts = [
        values_table(f"linearisation of {data['model']} at", data["operating_point"], units, 6, "state / input"),
        matrix_table("A = df/dx", data["A"], state, state, entry_units(rates, x)),
        matrix_table("B = df/du", data["B"], state, inputs, entry_units(rates, u)),
        values_table(
            "equilibrium residual f(x*, u*) (zero at an equilibrium)",
            dict(zip(state, data["equilibrium_residual"])),
            {n: rate_unit(units[n]) for n in state},
            header="d/dt of",
        ),
    ]
    parts.append(f"controllability rank {data['controllability_rank']} of {len(state)} (staircase)")
    if data["uncontrollable_modes"]:
        parts.append(_modes_table(data["uncontrollable_modes"]))
    show(*parts)


def _modes_table(modes: list):
    """The uncontrollable modes: eigenvalue, multiplicity and the left eigenvector's entries by name."""
    from usmc.commands.human import complex_number, number, table, vector_text

    t = table("uncontrollable modes (PBH)", "eigenvalue", "multiplicity", "left eigenvector", wrap=["left eigenvector"])
    for mode in modes:
        value = mode["eigenvalue"]
        shown = complex_number(value) if isinstance(value, (list, tuple)) else number(value)
        t.add_row(shown, str(mode["multiplicity"]), vector_text(mode["left_eigenvector"]))
    return t


def _pbh_table(modes: list):
    """Every mode of the linearisation: eigenvalue, multiplicity, the PBH verdict and its margin."""
    from usmc.commands.human import complex_number, number, table

    t = table(
        "PBH test of each mode: rank [A - lambda I, B] = n",
        *("eigenvalue", "multiplicity", "controllable", "sigma_min / ||[A, B]||"),
        right=("multiplicity", "sigma_min / ||[A, B]||"),
    )
    for mode in modes:
        value = mode["eigenvalue"]
        shown = complex_number(value) if isinstance(value, (list, tuple)) else number(value)
        margin = number(mode["sigma_min_relative"], 3) if mode["controllable"] else "0"
        t.add_row(shown, str(mode["multiplicity"]), "yes" if mode["controllable"] else "NO", margin)
    return t


def _print_audit(data: dict, model, point: dict) -> None:
    """The point, linear rank and PBH modes, the accessibility rank by depth and the verdict."""
    from usmc.commands.human import key_value_table, show, table, values_table

    units, _ = _dims_of(model, data["state"])
    n = len(data["state"])
    at = {name: point.get(name, 0.0) for name in data["state"]}
    at.update({k: v for k, v in point.items() if k not in at})
    parts = [values_table(f"audit of {model.name} at", at, units, 6, "state / input")]
    parts.append(_pbh_table(data["pbh_modes"]))
    if data["uncontrollable_modes"]:
        parts.append(_modes_table(data["uncontrollable_modes"]))
    depths = table("Lie-bracket accessibility rank by depth", "depth", "rank", "of", right=("depth", "rank", "of"))
    for d, r in enumerate(data["rank_by_depth"], start=1):
        depths.add_row(str(d), str(r), str(n))
    parts.append(depths)
    facts = [
        ("linear controllability rank", f"{data['linear_rank']} of {n}"),
        ("accessibility rank", f"{data['accessibility_rank']} of {n} at depth {data['depth']} ({data['stopped']})"),
        ("generic rank", str(data["generic_rank"])),
        ("spanning brackets", ", ".join(data["brackets"])),
        ("verdict", data["verdict"]),
    ]
    parts.append(key_value_table(f"controllability of {model.name}", facts))
    show(*parts)
