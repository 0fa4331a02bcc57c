"""Closed-loop simulation of a design: continuous or sampled (ZOH), motors, noise, verdicts.

The plant is the design's model with its own parameters; the controller
(:mod:`usmc.synth.law.controller`) uses what it believes (``[control.parameters]``).  Plant,
eliminated coordinates (X, Y, reconstructed by integrating their rolling constraints) and
controller state are integrated by CVODES in chunks, so that a divergence (integration
failure, NaN, a coordinate past its limit, by default |theta| > pi/2) ends the run with a
verdict and a time instead of a crash.

* Continuous: the controller Function inside the ODE.
* Sampled at ``rate`` Hz: the exported step Function is called at each sample on the
  (optionally noisy) measured state, its output held (zero-order hold) while the plant is
  integrated; the spectral radius of the sampled linearised loop is reported.
* DC motors (``[actuator] type = "dc-motor"``, thesis eq 110-113): the controller's torque
  becomes a duty cycle D = (R_a tau / K_t + K_b omega_m) / V_s, saturated at +-1 and held; the
  motor then gives tau = K_t (V_s D - K_b omega_m) / R_a with omega_m the motor's speed relative
  to the body it is fixed to (an expression per input, e.g. ``psi_r_dot - theta_dot``).
  ``duty = "eq119"`` uses the printed eq 119, D = R_a (tau + K_b omega) / (K_t V_s), which is
  dimensionally wrong (the back-emf term is scaled by R_a / K_t).
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np

from usmc.errors import DesignError
from usmc.synth.gains.stability import spectral_radius
from usmc.synth.law.controller import KINDS, build_controller, step_function
from usmc.synth.sim.actuator import Actuator
from usmc.synth.sim.metrics import angle_path_metrics, metrics
from usmc.synth.sim.result import SimulationResult

CONTROLLERS = KINDS
_CVODES = {
    "abstol": 1e-9,
    "reltol": 1e-8,
    "max_num_steps": 20000,
    "disable_internal_warnings": True,
    "nonlinear_solver_iteration": "functional",  # non-stiff plants: 3x cheaper than Newton here
    "show_eval_warnings": False,
}
#: Any |state| beyond this ends a run as diverged (a run-away baseline stops at once).
BLOW_UP = 1e6


def simulate(
    design,
    controller: str = "usmc",
    t_end: float | None = None,
    initial: dict | None = None,
    synthesis=None,
    navigation: bool | None = None,
    rate: float | None = None,
    noise: dict | None = None,
    seed: int | None = None,
    window: tuple | None = None,
    dt: float = 0.01,
    chunk: float = 0.5,
    limits: dict | None = None,
) -> SimulationResult:
    """Simulate a design in closed loop (see module docstring).

    Parameters
    ----------
    design : Design
    controller : one of :data:`CONTROLLERS`
    t_end : float, optional
        Defaults to the design's ``simulation.t_end`` (10 s if absent).
    initial : dict, optional
        Initial states and eliminated coordinates by name (over the design's ``simulation.initial``).
    synthesis : SynthesisResult, optional
        Reuse an existing synthesis; computed if absent.
    navigation : bool, optional
        False disables the navigational loop (open-loop structure, thesis Figure 14).
    rate : float, optional
        Sample rate [Hz] for sampled control with ZOH (default: the design's ``simulation.rate``,
        continuous if absent).
    noise : dict, optional
        Standard deviations of measurement noise per state name (sampled control only).
    window : (t0, t1), optional
        Time window of the position-error metrics.
    dt : float
        Output sample time [s] (the control period when sampled).
    limits : dict, optional
        |coordinate| limits that end the run; default {"theta": pi/2} if the model has theta.
    """
    from usmc.synth.pipeline import build_design_law, synthesize

    if controller not in CONTROLLERS:
        raise DesignError(f"unknown controller {controller!r} (choose from {', '.join(CONTROLLERS)})")
    if controller == "adaptive" and design.adaptive is None:
        raise DesignError(f"design {design.name!r} has no [adaptive] table")
    sim = design.simulation
    syn = synthesis or synthesize(replace(design, adaptive=None))
    adaptive_law = build_design_law(design) if controller == "adaptive" else None
    model = design.model
    n, m, ne = model.n, model.m, len(model.eliminated)
    t_end = float(t_end if t_end is not None else sim.get("t_end", 10.0))
    rate = rate if rate is not None else sim.get("rate")
    window = window if window is not None else (tuple(sim["window"]) if "window" in sim else None)
    noise = dict(noise if noise is not None else sim.get("noise", {}))
    seed = seed if seed is not None else int(sim.get("seed", 0))
    init = dict(sim.get("initial", {}))
    init.update(initial or {})
    for key in init:
        if key not in model.state and key not in model.eliminated:
            raise DesignError(f"initial state {key!r} is not a state of model {model.name!r}")
    for key in noise:
        if key not in model.state:
            raise DesignError(f"noise: {key!r} is not a state of model {model.name!r}")
    x0 = np.array([init.get(s, 0.0) for s in model.state], dtype=float)
    qe0 = np.array([init.get(c, 0.0) for c in model.eliminated], dtype=float)
    p_plant, p_ctrl = model.p_vector(), syn.p
    ctrl = build_controller(syn, controller, navigation, adaptive_law)
    act = Actuator.from_table(design.actuator, model, p_plant) if getattr(design, "actuator", None) else None
    z0 = ctrl.initial_state(x0, p_ctrl, design.free_value)
    lim = dict(limits) if limits is not None else ({"theta": np.pi / 2} if "theta" in model.coordinates else {})
    f = model.dynamics.functions["f"]
    rates_fn = model.dynamics.functions["qe_dot"]
    nz = len(ctrl.z_names)
    w = ca.SX.sym("w", 2 * n + ne + nz)
    x, qe, z = w[: 2 * n], w[2 * n : 2 * n + ne], w[2 * n + ne :]
    t = ca.SX.sym("t")
    hold = ca.SX.sym("hold", m)  # held controller output when sampled (torque or duty)
    t0 = ca.SX.sym("t0")
    qe_dot = rates_fn(x[:n], x[n:], p_plant) if ne else ca.SX(0, 1)

    def plant_input(cmd, held_is_duty):
        if act is None:
            return cmd, cmd
        omega = act.speed(x)
        D = cmd if held_is_duty else act.duty_cycle(cmd, omega)
        return act.torque(D, omega), D

    out_u, out_zdot, out_V, _, out_q, out_p = ctrl.function(t + t0, x, qe, z, p_ctrl)
    sampled = rate is not None
    if sampled:
        dt = 1.0 / float(rate)
        tau, D = plant_input(hold, True)
        ode = ca.vertcat(f(x, tau, p_plant), qe_dot, ca.SX.zeros(nz))
        F = ca.integrator("zoh", "cvodes", {"x": w, "t": t, "p": ca.vertcat(t0, hold), "ode": ode}, 0.0, [dt], _CVODES)
        step = step_function(syn, dt, controller, navigation, adaptive_law)
    else:
        tau, D = plant_input(out_u, False)
        ode = ca.vertcat(f(x, tau, p_plant), qe_dot, out_zdot)
        grid = np.arange(0.0, chunk + 1e-12, dt)
        F = ca.integrator(
            "sim", "cvodes", {"x": w, "t": t, "p": ca.vertcat(t0, hold), "ode": ode}, 0.0, grid[1:], _CVODES
        )
        F1 = ca.integrator(
            "step", "cvodes", {"x": w, "t": t, "p": ca.vertcat(t0, hold), "ode": ode}, 0.0, [dt], _CVODES
        )
    outputs = ca.Function("out", [t, t0, w, hold], [tau, D, out_V, out_q, out_p])
    rng = np.random.default_rng(seed)
    sigma = np.array([noise.get(s_, 0.0) for s_ in model.state])
    state = np.r_[x0, qe0, z0]
    ts, ws, holds = [0.0], [state], []
    verdict, t_div, reason = "ok", None, ""
    t_now = 0.0

    def check(row):
        if not np.all(np.isfinite(row)):
            return "non-finite state"
        if np.max(np.abs(row[: 2 * n])) > BLOW_UP:
            return f"|state| exceeded {BLOW_UP:g}"
        for c, v in lim.items():
            if abs(row[model.coordinates.index(c)]) > v:
                return f"|{c}| exceeded {v:.4g}"
        return ""

    if sampled:
        zk = z0
        while t_now < t_end - 1e-12:
            xm = state[: 2 * n] + sigma * rng.standard_normal(2 * n)
            u_k, z_next, status = step(t_now, xm, state[2 * n : 2 * n + ne], zk, p_ctrl)
            u_k = np.array(u_k).ravel()
            if act is not None:
                omega = np.array(act.speed(xm)).ravel()
                u_k = np.array(act.duty_cycle(u_k, omega)).ravel()
            if int(status) != 0:
                verdict, t_div, reason = "diverged", t_now, f"controller status {int(status)}"
                break
            zk = np.array(z_next).ravel()
            state = np.r_[state[: 2 * n + ne], zk]
            try:
                new = np.array(F(x0=state, p=np.r_[t_now, u_k])["xf"]).ravel()
            except RuntimeError:
                verdict, t_div, reason = "diverged", t_now, "integration failed"
                break
            holds.append(u_k)
            t_now += dt
            ts.append(t_now)
            ws.append(new)
            state = new
            why = check(new)
            if why:
                verdict, t_div, reason = "diverged", t_now, why
                break
        holds.append(holds[-1] if holds else np.zeros(m))
    else:
        while t_now < t_end - 1e-12:
            try:
                res = np.array(F(x0=state, p=np.r_[t_now, np.zeros(m)])["xf"]).T
            except RuntimeError:
                res = []
                for j in range(len(grid) - 1):
                    try:
                        prev = res[-1] if res else state
                        res.append(np.array(F1(x0=prev, p=np.r_[t_now + j * dt, np.zeros(m)])["xf"]).ravel())
                    except RuntimeError:
                        break
                res = np.array(res).reshape(-1, len(state))
                ts += list(t_now + grid[1 : 1 + len(res)])
                ws += list(res)
                verdict, t_div, reason = "diverged", float(t_now + len(res) * dt), "integration failed"
                break
            bad = None
            for i_row, row in enumerate(res):
                why = check(row)
                if why:
                    bad, reason = i_row, why
                    break
            keep = res if bad is None else res[: bad + 1]
            tk = t_now + grid[1 : 1 + len(keep)]
            ts += list(tk)
            ws += list(keep)
            if bad is not None:
                verdict, t_div = "diverged", float(tk[-1])
                break
            state = res[-1]
            t_now += chunk
        holds = [np.zeros(m)] * len(ts)
    T, W = np.array(ts), np.array(ws)
    mask = T <= t_end + 1e-9
    T, W = T[mask], W[mask]
    holds = np.array(holds)[: len(T)]
    us, Ds, Vs, qs, ps = [], [], [], [], []
    for ti, wi, hi in zip(T, W, holds):
        uu, dd, vv, qq, pp = outputs(ti, 0.0, wi, hi)
        us.append(np.array(uu).ravel())
        Ds.append(np.array(dd).ravel())
        Vs.append(float(vv))
        qs.append(np.array(qq).ravel())
        ps.append(np.array(pp).ravel())
    result = SimulationResult(
        design=design.name,
        controller=controller,
        t=T,
        x=W[:, : 2 * n],
        qe=W[:, 2 * n : 2 * n + ne],
        z=W[:, 2 * n + ne :],
        u=np.array(us),
        duty=np.array(Ds) if act is not None else np.zeros((len(T), 0)),
        V=np.array(Vs),
        desired=np.array(qs),
        path=np.array(ps).reshape(len(T), -1),
        z_names=ctrl.z_names,
        state=model.state,
        verdict=verdict,
        t_diverged=t_div,
        reason=reason,
        eliminated=list(model.eliminated),
        inputs=list(model.inputs),
    )
    extra = {}
    if sampled:
        K = design.linear_K if controller == "linear" and design.linear_K is not None else syn.K_linearized
        if controller in ("usmc", "adaptive", "linear") and np.all(np.isfinite(K)):
            extra["spectral_radius"] = spectral_radius(syn.A, syn.B, K, dt)
        extra["rate"] = float(rate)
    if "angle_path" in sim:
        extra.update(angle_path_metrics(result, model, **sim["angle_path"]))
    return replace(result, metrics={**metrics(result, model, design, window), **extra})
