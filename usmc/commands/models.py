"""``usmc models [NAME]``: list the built-in models, or describe one (names, defaults, units, conventions).

The per-model conventions below are the one place they are written as data; docs/conventions.md
states the same sentences (tests/test_docs.py checks that every sentence appears there) and
tests/test_docs.py checks each claim against the derived M, G and B.
"""

from __future__ import annotations

from typing import Optional

import typer

from usmc.commands.common import JSON_HELP, MODEL_HELP, _emit_json, _is_coordinate_like, _user_errors, app

#: Conventions shared by every model, built-in or from a file.
COMMON_CONVENTIONS: tuple[str, ...] = (
    "SI units throughout; angles in rad, angular rates in rad/s.",
    "The velocity of a coordinate q is named q_dot; the state is x = (q, q_dot).",
    "Equations of motion: M(q) q_ddot + C(q, q_dot) q_dot + G(q) + Cd q_dot = B(q) u.",
    "Gains follow u = -K (x - x_d) near the operating point; the thesis prints -K.",
)

#: Conventions of every model read from a URDF (docs/urdf.md states the same).
URDF_CONVENTIONS: tuple[str, ...] = (
    "Coordinates are the URDF's joints: angles about (revolute, continuous) or displacements along (prismatic) "
    "each joint's axis, zero at the URDF's zero pose, positive by the right-hand rule.",
    "Gravity acts along -z of the world frame (the root link's, unless the overlay places a base) "
    "unless the overlay gives another gravity.",
    "Parameters <link>_<field> and <joint>_<field> are the URDF's inertial (mass, centre of mass, inertia about it) "
    "and joint-origin numbers; inertias are about the centre of mass in the inertial's frame.",
)

#: Sign conventions and parameter meanings of each built-in model (docs/conventions.md).
CONVENTIONS: dict[str, tuple[str, ...]] = {
    "cart-pole": (
        "x is the cart position, positive to the right; theta is the pendulum angle from the upward vertical.",
        "Positive theta leans the pendulum toward -x: its centre of mass is at (x - l/2 sin(theta), l/2 cos(theta)).",
        "l is twice the distance from the pivot to the pendulum's centre of mass (the length of a uniform rod).",
        "Mm is the total translating mass (cart, wheels and pendulum): the pendulum mass is included in Mm.",
        "J is the pendulum's moment of inertia about the pivot, not about its centre of mass.",
        "F is the horizontal force on the cart, positive toward +x.",
    ),
    "segbot-holonomic": (
        "psi is the wheel angle (both wheels together); the axle advances R psi along +x.",
        "theta is the body lean from the upward vertical, positive toward +x (the direction of positive psi).",
        "m_w is the mass of one wheel (two uniform disks of inertia m_w R^2 / 2); h_c is the axle-to-centre-of-mass "
        "distance; I_theta is the body's pitch inertia about its centre of mass.",
        "tau is the motor torque on the wheels; the body takes the reaction -tau/N (N the gear ratio).",
    ),
    "rolling-wheel": (
        "psi is the spin (rolling) angle, theta the lean from the upward vertical, phi the heading from the X axis.",
        "Positive theta leans the wheel to the right of its direction of travel (cos(phi), sin(phi)).",
        "X, Y locate the contact point and are eliminated by the rolling constraints "
        "X_dot = R psi_dot cos(phi), Y_dot = R psi_dot sin(phi).",
        "The disk is thin and uniform: inertia m R^2 / 2 about its axle and m R^2 / 4 about a diameter.",
        "tau1 drives the spin psi, tau2 the lean theta; the heading phi is unactuated.",
    ),
    "segbot": (
        "psi_r, psi_l are the right and left wheel angles; theta is the body lean from the upward vertical, "
        "positive toward the direction of travel.",
        "phi = R (psi_r - psi_l) / W is the heading from the X axis, positive counter-clockwise seen from above "
        "(a definition, not a state).",
        "X, Y locate the axle centre and are eliminated by X_dot = R/2 (psi_r_dot + psi_l_dot) cos(phi), "
        "Y_dot = R/2 (psi_r_dot + psi_l_dot) sin(phi).",
        "m_w is the mass of one wheel; W the distance between the wheel centres; "
        "h_c the axle-to-centre-of-mass distance.",
        "I1, I2, I3 are the body's inertias about its local x' (roll), y' (pitch, parallel to the axle) and "
        "z' (yaw) axes.",
        "tau_r, tau_l are the motor torques on the wheels; the body takes -(tau_r + tau_l)/N.",
    ),
    "segbot-hw": (
        "Coordinates, heading phi and eliminated X, Y as for the segbot model.",
        "J is the combined inertia of one wheel, its gearbox and motor about the axle.",
        "The body takes -(tau_r + tau_l): the gearbox makes the reaction equal and opposite despite the gear ratio.",
        "b_w is the viscous wheel damping (0 by default); K_b, K_t, R_a, V_s are the motor constants "
        "of the duty-cycle actuator model.",
    ),
    "acrobot": (
        "q1 is the first link's angle from the downward vertical; q2 the second link's angle relative to the first.",
        "lc1, lc2 are the distances from each joint to its link's centre of mass.",
        "I1, I2 are the links' moments of inertia about their centres of mass.",
        "tau is the torque at the elbow (joint 2).",
    ),
    "pendubot": (
        "Coordinates and parameters as for the acrobot model.",
        "tau is the torque at the shoulder (joint 1).",
    ),
    "dc-motor": (
        "psi is the wheel angle; D is the duty cycle of the motor driver, -1..1, applying V = V_s D (eq 113).",
        "The armature inductance is neglected (eq 112): the torque is tau = K_t (V_s D - K_b psi_dot) / R_a.",
        "J is the inertia of the wheel, gearbox and motor about the axle; b_v is viscous friction, 0 by default "
        "(the thesis lumps it into the back-emf term).",
    ),
}


def describe(model, urdf: bool = False) -> dict:
    """The facts ``usmc models NAME`` prints, as strict-JSON-ready data.

    Parameters
    ----------
    model : usmc.models.model.Model
    urdf : bool
        The model was read from a URDF: its conventions are :data:`URDF_CONVENTIONS`, never a
        built-in model's of the same name.

    Returns
    -------
    dict
        Keys ``name``, ``description``, ``reference``, ``coordinates``, ``velocities``, ``inputs``,
        ``parameters`` ({name: {``default``, ``unit``}}; unit None when the model declares none),
        ``eliminated``, ``definitions`` ({name: expression text}), ``c_choice``, ``conventions``.
    """
    definitions = {name: str(expr) for name, expr in model.symbols.definitions.items()}
    conventions = list(URDF_CONVENTIONS if urdf else CONVENTIONS.get(model.name, ()))
    hidden = [k for k, v in model.symbols.definitions.items() if _is_coordinate_like(model, v)]
    if (urdf or not conventions) and hidden:
        conventions.append(f"{', '.join(hidden)}: coordinate-like definitions (functions of q), not states.")
    if model.c_choice:
        conventions.append(_C_TEXT.get(model.c_choice, f"C: {model.c_choice}."))
    return {
        "name": model.name,
        "description": model.description,
        "reference": model.reference,
        "coordinates": list(model.coordinates),
        "velocities": [c + "_dot" for c in model.coordinates],
        "inputs": list(model.inputs),
        "parameters": {k: {"default": float(model.defaults[k]), "unit": model.units.get(k)} for k in model.parameters},
        "eliminated": list(model.eliminated),
        "definitions": definitions,
        "c_choice": model.c_choice,
        "conventions": conventions + list(COMMON_CONVENTIONS),
    }


_C_TEXT = {
    "christoffel": "C is the Christoffel-symbol choice, so M_dot - 2C is skew-symmetric.",
    "christoffel+skew": "C is the Christoffel choice of the reduced M plus a skew correction S (non-holonomic), "
    "so M_dot - 2C is skew-symmetric.",
    "non-skew": "C reproduces the equations of motion but M_dot - 2C is not skew: the constraint forces "
    "are not power-neutral.",
}


@app.command("models")
@_user_errors
def models_cmd(
    name: Optional[str] = typer.Argument(None, help=MODEL_HELP + " Omit to list the built-in models."),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
    toml_out: bool = typer.Option(
        False, "--toml", help="Print a URDF model as the equivalent model TOML file (docs/urdf.md)."
    ),
    overlay: Optional[str] = typer.Option(
        None, "--overlay", help="Overlay of a URDF model (default: robot.usmc.toml beside robot.urdf)."
    ),
):
    """List the built-in models, or describe one: coordinates, inputs, parameters, conventions.

    Example: usmc models cart-pole

    Example: usmc models examples/urdf/furuta.urdf --toml
    """
    from usmc.models import builtin_names, get_model, load_model

    urdf = name is not None and _is_urdf(name)
    if (toml_out or overlay is not None) and not urdf:
        from usmc.errors import InputError

        flag = "--toml" if toml_out else "--overlay"
        raise InputError(f"{flag}: needs a URDF model (expected usmc models robot.urdf {flag} ...)")
    if toml_out and json_out:
        from usmc.errors import InputError

        raise InputError("--toml: give either --toml or --json")
    if toml_out:
        from usmc.models.urdf_model import urdf_to_toml

        typer.echo(urdf_to_toml(name, overlay), nl=False)
        return
    if name is not None:
        model = load_model(name, overlay) if overlay is not None else get_model(name)
        _describe_one(model, json_out, urdf=urdf)
        return
    rows = []
    for key in builtin_names():
        m = get_model(key)
        hidden = list(m.eliminated) + [k for k, v in m.symbols.definitions.items() if _is_coordinate_like(m, v)]
        coords = ", ".join(m.coordinates) + (f" ({', '.join(hidden)})" if hidden else "")
        rows.append({"name": key, "coordinates": coords, "inputs": ", ".join(m.inputs), "reference": m.reference})
    rows.append(  # the chain family: one row, derived only when a chain-N is used
        {"name": "chain-N", "coordinates": "x, theta1, ..., thetaN", "inputs": "F", "reference": "N = 1..20"}
    )
    if json_out:
        _emit_json(rows)
        return
    from usmc.commands.human import show, table

    t = table("built-in models", "name", "coordinates (eliminated)", "inputs", "thesis", wrap=["thesis"])
    for r in rows:
        t.add_row(r["name"], r["coordinates"], r["inputs"], r["reference"])
    show(t)


def _is_urdf(name: str) -> bool:
    from usmc.models.urdf_model import is_urdf

    return is_urdf(name)


def _describe_one(model, json_out: bool, urdf: bool = False) -> None:
    data = describe(model, urdf)
    if json_out:
        _emit_json(data)
        return
    _print_description(data, model)


def _print_description(data: dict, model) -> None:
    """Coordinates, inputs and parameters with their units as tables, then the conventions."""
    import textwrap

    from usmc.commands.human import number, output_width, show, table
    from usmc.models.units import units_of

    units = units_of(model)
    head = f"{data['name']}: {data['description']}" + (f" ({data['reference']})" if data["reference"] else "")
    typer.echo(textwrap.fill(head, output_width()))
    parts: list = []
    coords = table(f"coordinates of {data['name']}", "coordinate", "unit", "velocity", "unit ")
    for c, v in zip(data["coordinates"], data["velocities"]):
        coords.add_row(c, units.get(c, ""), v, units.get(v, ""))
    parts.append(coords)
    inputs = table("inputs", "input", "unit")
    for u in data["inputs"]:
        inputs.add_row(u, units.get(u, ""))
    parts.append(inputs)
    if data["eliminated"]:
        gone = table("eliminated coordinates", "coordinate", "unit")
        for c in data["eliminated"]:
            gone.add_row(c, units.get(c, ""))
        parts.append(gone)
    if data["definitions"]:
        defs = table("definitions", "name", "expression", wrap=["expression"])
        for key, text in data["definitions"].items():
            defs.add_row(key, text)
        parts.append(defs)
    params = table("parameters (defaults)", "parameter", "default", "unit", right=["default"])
    for k, v in data["parameters"].items():
        params.add_row(k, number(v["default"], 6), v["unit"] or "-")
    parts.append(params)
    show(*parts)
    typer.echo("")
    typer.echo("conventions")
    for line in data["conventions"]:
        typer.echo(textwrap.fill(line, output_width(), initial_indent="  - ", subsequent_indent="    "))
