"""Free motion: the plant without a controller, its inputs zero or given functions of time.

``usmc simulate MODEL --controller none`` integrates M(q) q_ddot + C q_dot + G + Cd q_dot = B u(t)
(the model's forward dynamics Function ``f(x, u, p)``) with CVODES at the verification
accuracy (abstol = reltol = 1e-12), from the model's rest state or the given initial values,
with u(t) given as expressions of t (the restricted expression parser).  Without inputs and
without damping the total energy E = T + V is conserved; the run reports its largest relative
drift max |E(t) - E(0)| / max(|E(0)|, E_scale) as ``energy_drift``, with E_scale the largest
energy exchanged or |E(0)| (so that a start at E(0) = 0 is judged on the energy exchanged).
Coordinates eliminated by rolling constraints (X, Y) are not integrated.
"""

from __future__ import annotations

from typing import Mapping

import casadi as ca
import numpy as np

from usmc.errors import InputError
from usmc.synth.sim.result import SimulationResult

#: Output sample time of a free-motion run [s].
FREE_DT = 0.01


def input_functions(model, inputs: Mapping[str, str] | None) -> ca.Function:
    """u(t) of the named inputs (expressions of t; the others are 0) as ``u(t) -> u``."""
    from usmc.models.expr import parse_expression

    t = ca.SX.sym("t")
    u = [ca.SX(0.0) for _ in model.inputs]
    for name, text in dict(inputs or {}).items():
        if name not in model.inputs:
            raise InputError(f"model {model.name!r} has no input {name!r} (has: {', '.join(model.inputs)})")
        try:
            u[list(model.inputs).index(name)] = parse_expression(text, {"t": t})
        except ValueError as err:
            raise InputError(f"input {name} = {text!r}: {err} (expected an expression of t)") from None
    return ca.Function("u_of_t", [t], [ca.vertcat(*u)], ["t"], ["u"])


def free_motion(
    model,
    t_end: float = 10.0,
    initial: Mapping[str, float] | None = None,
    inputs: Mapping[str, str] | None = None,
    dt: float = FREE_DT,
) -> SimulationResult:
    """Integrate the plant with u = u(t) (0 by default) from ``initial`` (others 0).

    Returns
    -------
    SimulationResult
        Controller ``"none"``; metrics ``max_abs``, ``energy_initial``, ``energy_drift`` and
        ``t_end``.  ``verdict`` is ``"diverged"`` when the integrator fails.
    """
    from usmc.models.integrator import REFERENCE, cvodes

    x0 = model.state_vector(dict(initial or {}))
    p = model.p_vector()
    n = model.n
    uf = input_functions(model, inputs)
    X, T = ca.SX.sym("x", 2 * n), ca.SX.sym("t")
    xdot = model.dynamics.functions["f"](x=X, u=uf(t=T)["u"], p=ca.DM(p))["x_dot"]
    steps = max(1, int(round(t_end / dt)))
    grid = np.linspace(0.0, t_end, steps + 1)
    verdict, t_div, reason = "ok", None, ""
    try:
        F = cvodes("free", {"x": X, "t": T, "ode": xdot}, grid[1:].tolist(), REFERENCE)
        xs = np.array(F(x0=x0)["xf"], float).T
    except RuntimeError as err:
        verdict, t_div, reason = "diverged", 0.0, f"the integrator failed ({' '.join(str(err).split())[:120]})"
        xs = np.zeros((steps, 2 * n))
    x = np.vstack([x0, xs])
    energy = model.dynamics.functions["energy"].map(len(grid))
    E = np.array(energy(q=x[:, :n].T, q_dot=x[:, n:].T, p=p)["E"], float).ravel()
    u = np.array(uf.map(len(grid))(t=grid)["u"], float).reshape(model.m, -1).T
    scale = max(abs(E[0]), float(np.max(np.abs(E - E[0]))) if len(E) else 0.0, 1e-300)
    metrics = {
        "max_abs": {c: float(np.max(np.abs(x[:, i]))) for i, c in enumerate(model.coordinates)},
        "energy_initial": float(E[0]),
        "energy_drift": float(np.max(np.abs(E - E[0])) / scale) if verdict == "ok" else None,
        "t_end": float(grid[-1]),
    }
    return SimulationResult(
        design=model.name,
        controller="none",
        t=grid,
        x=x,
        qe=np.zeros((len(grid), 0)),
        z=np.zeros((len(grid), 0)),
        u=u,
        duty=np.zeros((len(grid), 0)),
        V=np.full(len(grid), np.nan),
        desired=np.zeros((len(grid), 0)),
        path=np.zeros((len(grid), 0)),
        z_names=[],
        state=list(model.state),
        verdict=verdict,
        t_diverged=t_div,
        reason=reason,
        metrics=metrics,
        inputs=list(model.inputs),
        energy=E,
    )
