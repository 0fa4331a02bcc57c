"""Declare a model in Python, design a controller for it, synthesise, plot and export.

Run: python examples/api/design_in_python.py OUTDIR   (MPLBACKEND=Agg for no display)

The model is the cart-pole of thesis eq 44 written from its energies; the design tracks the
cart position x with the pendulum kept upright, with gains matched to an LQR design
(docs/design-file.md).  A Python-declared model is registered by name so that designs can
refer to it like a built-in model.
"""

from __future__ import annotations

import sys
from pathlib import Path

import casadi as ca
import control
import numpy as np

import usmc
from usmc.jsonio import dumps
from usmc.models import register
from usmc.synth.api import figure_png, state_units
from usmc.synth.design.loader import design_from_dict


def declare_cart_pole() -> usmc.Model:
    """Cart (position x) with a pendulum (angle theta from upright), force F on the cart."""
    s = usmc.Symbols(["x", "theta"], dict(Mm=5.0, m_p=1.0, l=0.7, J=0.2, g=9.81), ["F"])
    x_dot, th, th_dot = s["x_dot"], s["theta"], s["theta_dot"]
    T = 0.5 * s["Mm"] * x_dot**2 - 0.5 * s["m_p"] * s["l"] * ca.cos(th) * x_dot * th_dot + 0.5 * s["J"] * th_dot**2
    V = 0.5 * s["m_p"] * s["g"] * s["l"] * ca.cos(th)
    return usmc.Model.declare(
        "my-cart-pole",
        s,
        T,
        V,
        [[1], [0]],
        units=dict(Mm="kg", m_p="kg", l="m", J="kg m^2", g="m/s^2", x="m", theta="rad", F="N"),
        description="cart-pole declared in Python",
        positive=["Mm", "m_p", "l", "J", "g"],
    )


DESIGN = {
    "model": "my-cart-pole",
    "control": {"tracked": ["x"], "free": ["theta"], "free_reference": "constant"},
    "gains": {"Lambda": [0.57, 4.14], "Kd": [[9.06, -15.0], [-15.0, 28.93]]},
    "match": {
        "at": {"theta": 0.0},
        "Q": [1.0, 10.0, 1.0, 1.0],
        "R": [0.1],
        "columns": ["x", "theta", "x_dot", "theta_dot"],
        "starts": 1,
        "accept_best_fit": True,
    },
    "reference": {"x": "-2*cos(0.5*t)"},
    "simulation": {"t_end": 10.0, "initial": {"x": -2.0}},
}


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    model = register(declare_cart_pole())
    print(usmc.verify(model).passed and "model checks passed")
    design = design_from_dict(DESIGN, label="design_in_python.py", name="my-cart-pole-x")
    synthesis = usmc.synthesize(design)
    print(synthesis)

    # go on with python-control: poles, margins of the loop broken at the input, a step
    plant, ctrl = synthesis.linear_plant(), synthesis.controller()
    loop = -ctrl * plant  # the return ratio L = K P (u = -K x)
    gm, pm, _, _ = control.margin(loop)
    print(f"closed-loop poles {np.round(control.poles(synthesis.closed_loop()), 3)}; gain margin {gm:.3g}")
    control.step_response(synthesis.closed_loop(), T=np.linspace(0.0, 10.0, 201))

    result = usmc.simulate(design, "usmc", synthesis=synthesis)
    print(result)
    (out / "simulation.png").write_bytes(figure_png(result.plot(state_units(model))))
    (out / "poles.png").write_bytes(figure_png(synthesis.plot()))
    result.to_dataframe().to_csv(out / "run.csv")
    files = {"gains.json": dumps(synthesis.gains_json()) + "\n", **usmc.render_all(synthesis, dt=0.01)}
    for name, text in files.items():
        if isinstance(text, str):
            (out / name).write_text(text)
        else:
            (out / name).write_bytes(text)
    print("wrote", ", ".join(sorted(p.name for p in out.iterdir())))


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "build/design_in_python"))
