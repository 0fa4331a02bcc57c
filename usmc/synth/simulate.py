"""Closed-loop simulation of a design (continuous control), with baselines.

The plant is the design's model with its own parameters; the controller uses what it
believes (``[control.parameters]``).  Plant, eliminated coordinates (X, Y, reconstructed by
integrating their rolling constraints) and controller state are integrated together by
CVODES in chunks, so that a divergence (integration failure, NaN, a coordinate past its
limit, by default |theta| > pi/2) ends the run with a verdict and a time instead of a crash.

Controllers: ``usmc`` (the law without adaptation), ``adaptive`` (with the design's
``[adaptive]`` part), ``linear`` (u = -K (x - x_d) with the USMC law's linearisation K),
``pfl-collocated``, ``pfl-noncollocated`` (:mod:`usmc.synth.baselines`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from usmc.synth.baselines import pfl_expression
from usmc.synth.design import DesignError
from usmc.synth.trajectory import ORDER, reference_function

CONTROLLERS = ("usmc", "linear", "pfl-collocated", "pfl-noncollocated", "adaptive")


@dataclass(frozen=True)
class SimulationResult:
    """Time series and verdict of one closed-loop run.

    Attributes
    ----------
    t : (N,) array
    x : (N, 2n) array, plant state (q, q_dot)
    qe : (N, ne) array, eliminated coordinates
    z : (N, nz) array, controller state (names in ``z_names``)
    u : (N, m) array
    V : (N,) array, 1/2 s^T M s of the USMC sliding vector (nan for baselines)
    desired : (N, n) array, desired positions of every coordinate
    verdict : "ok" | "diverged"
    t_diverged : float or None
    reason : str
    """

    design: str
    controller: str
    t: np.ndarray
    x: np.ndarray
    qe: np.ndarray
    z: np.ndarray
    u: np.ndarray
    V: np.ndarray
    desired: np.ndarray
    z_names: list
    state: list
    verdict: str
    t_diverged: float | None
    reason: str = ""
    metrics: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"design": self.design, "controller": self.controller, "verdict": self.verdict,
                "t_diverged": self.t_diverged, "reason": self.reason, "metrics": self.metrics}


def _desired_all(model, design, law_free_values, r, m):
    """Desired (q, q_dot, q_ddot) of every coordinate: tracked from r, free held constant."""
    n = model.n
    qdes, vdes, ades = [ca.SX(0)] * n, [ca.SX(0)] * n, [ca.SX(0)] * n
    for j, c in enumerate(design.tracked):
        i = model.coordinates.index(c)
        qdes[i], vdes[i], ades[i] = r[j], r[m + j], r[2 * m + j]
    for c in design.free:
        qdes[model.coordinates.index(c)] = ca.SX(law_free_values.get(c, 0.0))
    return ca.vertcat(*qdes), ca.vertcat(*vdes), ca.vertcat(*ades)


def simulate(design, controller: str = "usmc", t_end: float | None = None, initial: dict | None = None,
             synthesis=None, dt: float = 0.01, chunk: float = 0.5, limits: dict | None = None) -> SimulationResult:
    """Simulate a design in closed loop (see module docstring).

    Parameters
    ----------
    design : Design
    controller : one of :data:`CONTROLLERS`
    t_end : float, optional
        Defaults to the design's ``simulation.t_end`` (10 s if absent).
    initial : dict, optional
        Initial states by name (overrides the design's ``simulation.initial``).
    synthesis : SynthesisResult, optional
        Reuse an existing synthesis (gains and law); computed if absent.
    dt : float
        Output sample time in s.
    limits : dict, optional
        |coordinate| limits that end the run as diverged; default {"theta": pi/2} if present.
    """
    from usmc.synth.synthesize import build_design_law, synthesize

    if controller not in CONTROLLERS:
        raise DesignError(f"unknown controller {controller!r} (choose from {', '.join(CONTROLLERS)})")
    if controller == "adaptive" and design.adaptive is None:
        raise DesignError(f"design {design.name!r} has no [adaptive] table")
    base = replace(design, adaptive=None)
    syn = synthesis or synthesize(base)
    model = design.model
    n, m, ne = model.n, model.m, len(model.eliminated)
    t_end = float(t_end if t_end is not None else design.simulation.get("t_end", 10.0))
    init = dict(design.simulation.get("initial", {}))
    init.update(initial or {})
    for key in init:
        if key not in model.state and key not in model.eliminated:
            raise DesignError(f"initial state {key!r} is not a state of model {model.name!r}")
    x0 = np.array([init.get(s, 0.0) for s in model.state], dtype=float)
    qe0 = np.array([init.get(c, 0.0) for c in model.eliminated], dtype=float)
    p_plant = model.p_vector()
    p_ctrl = syn.p
    ref = reference_function(design.tracked, design.reference)

    t = ca.SX.sym("t")
    t0 = ca.SX.sym("t0")
    law = build_design_law(design) if controller == "adaptive" else syn.law
    nz = law.nz if controller in ("usmc", "adaptive") else 0
    w = ca.SX.sym("w", 2 * n + ne + nz)
    x, z = w[: 2 * n], w[2 * n + ne:]
    tt = t + t0
    r = ref(tt)
    V = ca.SX(np.nan)
    qdes, vdes, ades = _desired_all(model, design, design.free_value, r, m)
    s_ = model.symbols
    if controller in ("usmc", "adaptive"):
        out = law.function(x, r, z, syn.k, p_ctrl)
        u, zdot, V = out[0], out[2], out[4]
    elif controller == "linear":
        xd = ca.vertcat(qdes, vdes)
        u = -ca.mtimes(ca.DM(syn.K_linearized), x - xd)
        zdot = ca.SX(0, 1)
    else:
        kind = "collocated" if controller == "pfl-collocated" else "noncollocated"
        u_sym = pfl_expression(model, kind, qdes, vdes, ades, ca.DM(p_ctrl))
        u = ca.substitute(u_sym, ca.vertcat(s_.q, s_.q_dot), x)
        zdot = ca.SX(0, 1)
    f = model.dynamics.functions["f"]
    xdot = f(x, u, p_plant)
    qe_dot = model.dynamics.functions["qe_dot"](x[:n], x[n:], p_plant) if ne else ca.SX(0, 1)
    ode = ca.vertcat(xdot, qe_dot, zdot)
    outputs = ca.Function("out", [t, t0, w], [u, V, qdes])
    grid = np.arange(0.0, chunk + 1e-12, dt)
    opts = {"abstol": 1e-9, "reltol": 1e-8, "max_num_steps": 100000, "disable_internal_warnings": True,
            "show_eval_warnings": False}
    F = ca.integrator("sim", "cvodes", {"x": w, "t": t, "p": t0, "ode": ode}, 0.0, grid[1:], opts)
    step = ca.integrator("step", "cvodes", {"x": w, "t": t, "p": t0, "ode": ode}, 0.0, [dt], opts)
    z0 = law.initial_state(x0, p_ctrl if controller != "adaptive" else p_ctrl, design.free_value) if nz else np.zeros(0)
    state = np.r_[x0, qe0, z0]
    lim = dict(limits) if limits is not None else ({"theta": np.pi / 2} if "theta" in model.coordinates else {})
    ts, ws = [0.0], [state]
    verdict, t_div, reason = "ok", None, ""
    t_now = 0.0
    while t_now < t_end - 1e-12:
        try:
            res = np.array(F(x0=state, p=t_now)["xf"]).T
        except RuntimeError:
            # Locate the failure to one output step, keeping what integrated.
            res = []
            for j in range(len(grid) - 1):
                try:
                    res.append(np.array(step(x0=res[-1] if res else state, p=t_now + j * dt)["xf"]).ravel())
                except RuntimeError:
                    break
            res = np.array(res).reshape(-1, len(state))
            ts += list(t_now + grid[1: 1 + len(res)])
            ws += list(res)
            verdict, t_div, reason = "diverged", float(t_now + len(res) * dt), "integration failed"
            break
        bad = None
        for i_row, row in enumerate(res):
            if not np.all(np.isfinite(row)):
                bad, reason = i_row, "non-finite state"
                break
            over = [c for c, v in lim.items() if abs(row[model.coordinates.index(c)]) > v]
            if over:
                bad, reason = i_row, f"|{over[0]}| exceeded {lim[over[0]]:.4g}"
                break
        keep = res if bad is None else res[: bad + 1]
        tk = t_now + grid[1: 1 + len(keep)]
        ts += list(tk)
        ws += list(keep)
        if bad is not None:
            verdict, t_div = "diverged", float(tk[-1])
            break
        state = res[-1]
        t_now += chunk
    T = np.array(ts)
    W = np.array(ws)
    mask = T <= t_end + 1e-9
    T, W = T[mask], W[mask]
    us, Vs, ds = [], [], []
    for ti, wi in zip(T, W):
        uu, vv, dd = outputs(ti, 0.0, wi)
        us.append(np.array(uu).ravel())
        Vs.append(float(vv))
        ds.append(np.array(dd).ravel())
    result = SimulationResult(
        design=design.name, controller=controller, t=T, x=W[:, : 2 * n], qe=W[:, 2 * n: 2 * n + ne],
        z=W[:, 2 * n + ne:], u=np.array(us), V=np.array(Vs), desired=np.array(ds), z_names=law.z_names if nz else [],
        state=model.state, verdict=verdict, t_diverged=t_div, reason=reason,
    )
    return replace(result, metrics=metrics(result, model, design))


def metrics(res: SimulationResult, model, design) -> dict:
    """max_abs and rms_error per coordinate, peak_input, V_final, V_decreasing_fraction."""
    n = model.n
    q = res.x[:, :n]
    err = q - res.desired
    out = {
        "max_abs": {c: float(np.max(np.abs(q[:, i]))) for i, c in enumerate(model.coordinates)},
        "rms_error": {c: float(np.sqrt(np.mean(err[:, i] ** 2))) for i, c in enumerate(model.coordinates)
                      if c in design.tracked},
        "peak_input": {c: float(np.max(np.abs(res.u[:, j]))) for j, c in enumerate(model.inputs)},
        "t_end": float(res.t[-1]),
    }
    V = res.V
    if np.all(np.isfinite(V)) and len(V) > 1:
        dV = np.diff(V)
        out["V_final"] = float(V[-1])
        out["V_decreasing_fraction"] = float(np.mean(dV <= 1e-9 * max(1.0, float(np.max(V)))))
    else:
        out["V_final"] = None
        out["V_decreasing_fraction"] = None
    if res.z.shape[1]:
        out["controller_state_final"] = {name: float(res.z[-1, j]) for j, name in enumerate(res.z_names)}
    return out
