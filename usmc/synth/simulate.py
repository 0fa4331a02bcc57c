"""Closed-loop simulation of a design: continuous or sampled (ZOH), motors, noise, verdicts.

The plant is the design's model with its own parameters; the controller
(:mod:`usmc.synth.controller`) uses what it believes (``[control.parameters]``).  Plant,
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

from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np
import scipy.linalg

from usmc.models.expr import parse_expression
from usmc.errors import ExpressionError
from usmc.synth.controller import KINDS, build_controller, step_function
from usmc.synth.design import DesignError

CONTROLLERS = KINDS
_CVODES = {"abstol": 1e-9, "reltol": 1e-8, "max_num_steps": 20000, "disable_internal_warnings": True,
           "nonlinear_solver_iteration": "functional",  # non-stiff plants: 3x cheaper than Newton here
           "show_eval_warnings": False}
#: Any |state| beyond this ends a run as diverged (a run-away baseline stops at once).
BLOW_UP = 1e6


@dataclass(frozen=True)
class SimulationResult:
    """Time series and verdict of one closed-loop run.

    Attributes
    ----------
    t : (N,) array [s]
    x : (N, 2n) plant state (q, q_dot)
    qe : (N, ne) eliminated coordinates (X, Y)
    z : (N, nz) controller state (``z_names``)
    u : (N, m) inputs applied to the plant (torques after the motor model)
    duty : (N, m) duty cycles, or empty without a motor model
    V : (N,) 1/2 s^T M s of the USMC sliding vector (nan for baselines)
    desired : (N, n) desired positions of every coordinate
    path : (N, 2) desired planar position, or empty
    verdict : "ok" | "diverged"; t_diverged, reason
    """

    design: str
    controller: str
    t: np.ndarray
    x: np.ndarray
    qe: np.ndarray
    z: np.ndarray
    u: np.ndarray
    duty: np.ndarray
    V: np.ndarray
    desired: np.ndarray
    path: np.ndarray
    z_names: list
    state: list
    verdict: str
    t_diverged: float | None
    reason: str = ""
    metrics: dict = field(default_factory=dict)
    eliminated: list = field(default_factory=list)
    inputs: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"design": self.design, "controller": self.controller, "verdict": self.verdict,
                "t_diverged": self.t_diverged, "reason": self.reason, "metrics": self.metrics}

    def to_csv(self) -> str:
        """The time series as CSV text (one row per sample, named columns)."""
        cols = {"t": self.t}
        for j, name in enumerate(self.state):
            cols[name] = self.x[:, j]
        for j, name in enumerate(self.eliminated):
            cols[name] = self.qe[:, j]
        for j, name in enumerate(self.z_names):
            cols[name] = self.z[:, j]
        for j, name in enumerate(self.inputs):
            cols[name] = self.u[:, j]
        for j in range(self.duty.shape[1]):
            cols[f"duty_{self.inputs[j]}"] = self.duty[:, j]
        cols["V"] = self.V
        n = self.desired.shape[1]
        for j, name in enumerate(self.state[:n]):
            cols[f"{name}_d"] = self.desired[:, j]
        for j in range(self.path.shape[1]):
            cols[("X_d", "Y_d")[j] if j < 2 else f"path{j}"] = self.path[:, j]
        names = list(cols)
        rows = [",".join(names)]
        data = np.column_stack([cols[k] for k in names])
        rows += [",".join(f"{v:.10g}" for v in row) for row in data]
        return "\n".join(rows) + "\n"

    def position_error(self) -> np.ndarray:
        """|(X, Y) - (X_d, Y_d)| over time (planar designs)."""
        return np.hypot(*(self.qe[:, :2] - self.path).T) if self.path.size else np.zeros(0)


@dataclass(frozen=True)
class Actuator:
    """DC-motor model of one design (see module docstring)."""

    speed: ca.Function
    K_t: float
    K_b: float
    R_a: float
    V_s: float
    duty: str = "corrected"

    @classmethod
    def from_table(cls, table, model, p_plant):
        if table.get("type", "dc-motor") != "dc-motor":
            raise DesignError("actuator.type: only 'dc-motor' is known")
        speeds = table.get("speed", {})
        if sorted(speeds) != sorted(model.inputs):
            raise DesignError(f"actuator.speed: needs one motor speed expression per input ({', '.join(model.inputs)})")
        names = model.symbols.names()
        exprs = []
        for inp in model.inputs:
            try:
                exprs.append(parse_expression(speeds[inp], names))
            except ExpressionError as err:
                raise DesignError(f"actuator.speed.{inp}: position {err.position}: {err.message}") from None
        s = model.symbols
        fn = ca.Function("omega_m", [ca.vertcat(s.q, s.q_dot)], [ca.vertcat(*exprs)])
        par = dict(zip(model.parameters, p_plant))
        const = {k: table.get(k, par.get(k)) for k in ("K_t", "K_b", "R_a", "V_s")}
        missing = [k for k, v in const.items() if v is None]
        if missing:
            raise DesignError(f"actuator: needs {', '.join(missing)} (as model parameters or in [actuator])")
        duty = table.get("duty", "corrected")
        if duty not in ("corrected", "eq119"):
            raise DesignError("actuator.duty: must be 'corrected' or 'eq119'")
        return cls(fn, float(const["K_t"]), float(const["K_b"]), float(const["R_a"]), float(const["V_s"]), duty)

    def duty_cycle(self, tau, omega):
        """D from the commanded torque, saturated at +-1."""
        if self.duty == "eq119":
            D = self.R_a / (self.K_t * self.V_s) * (tau + omega * self.K_b)
        else:
            D = (self.R_a * tau / self.K_t + self.K_b * omega) / self.V_s
        return ca.fmin(1.0, ca.fmax(-1.0, D))

    def torque(self, D, omega):
        return self.K_t * (self.V_s * D - self.K_b * omega) / self.R_a


def spectral_radius(A, B, K, dt) -> float:
    """Spectral radius of the sampled (ZOH) linearised loop x+ = (Phi - Gamma K) x."""
    n, m = B.shape
    Mx = np.zeros((n + m, n + m))
    Mx[:n, :n], Mx[:n, n:] = A, B
    E = scipy.linalg.expm(Mx * dt)
    Phi, Gam = E[:n, :n], E[:n, n:]
    return float(np.max(np.abs(np.linalg.eigvals(Phi - Gam @ K))))


def simulate(design, controller: str = "usmc", t_end: float | None = None, initial: dict | None = None,
             synthesis=None, navigation: bool | None = None, rate: float | None = None, noise: dict | None = None,
             seed: int | None = None, window: tuple | None = None, dt: float = 0.01, chunk: float = 0.5,
             limits: dict | None = None) -> SimulationResult:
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
    from usmc.synth.synthesize import build_design_law, synthesize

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
    x, qe, z = w[: 2 * n], w[2 * n: 2 * n + ne], w[2 * n + ne:]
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
        F = ca.integrator("zoh", "cvodes", {"x": w, "t": t, "p": ca.vertcat(t0, hold), "ode": ode}, 0.0, [dt],
                          _CVODES)
        step = step_function(syn, dt, controller, navigation, adaptive_law)
    else:
        tau, D = plant_input(out_u, False)
        ode = ca.vertcat(f(x, tau, p_plant), qe_dot, out_zdot)
        grid = np.arange(0.0, chunk + 1e-12, dt)
        F = ca.integrator("sim", "cvodes", {"x": w, "t": t, "p": ca.vertcat(t0, hold), "ode": ode}, 0.0, grid[1:],
                          _CVODES)
        F1 = ca.integrator("step", "cvodes", {"x": w, "t": t, "p": ca.vertcat(t0, hold), "ode": ode}, 0.0, [dt],
                           _CVODES)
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
            u_k, z_next, status = step(t_now, xm, state[2 * n: 2 * n + ne], zk, p_ctrl)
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
                ts += list(t_now + grid[1: 1 + len(res)])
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
            tk = t_now + grid[1: 1 + len(keep)]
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
        design=design.name, controller=controller, t=T, x=W[:, : 2 * n], qe=W[:, 2 * n: 2 * n + ne],
        z=W[:, 2 * n + ne:], u=np.array(us), duty=np.array(Ds) if act is not None else np.zeros((len(T), 0)),
        V=np.array(Vs), desired=np.array(qs), path=np.array(ps).reshape(len(T), -1), z_names=ctrl.z_names,
        state=model.state, verdict=verdict, t_diverged=t_div, reason=reason,
        eliminated=list(model.eliminated), inputs=list(model.inputs),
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


def angle_path_metrics(res: SimulationResult, model, coordinate: str, amplitude: float, period: float) -> dict:
    """Table 14's figures for a sinusoidal angle path, over the whole periods after the first.

    ``phase_lag`` [s]: delay of the response's fundamental (least-squares fit of sin and cos
    at 2 pi / period) behind the desired one's; ``overshoot`` [rad]: mean over periods of
    max(q) - amplitude (0 if below); ``mean_angle_error`` [rad]: mean |q - q_d|.
    """
    i = model.coordinates.index(coordinate)
    q, qd, t = res.x[:, i], res.desired[:, i], res.t
    w = 2 * np.pi / period
    sel = t >= period - 1e-9
    if np.count_nonzero(sel) < 4:
        return {"phase_lag": None, "overshoot": None, "mean_angle_error": None}
    basis = np.c_[np.sin(w * t[sel]), np.cos(w * t[sel])]
    phase = lambda y: np.arctan2(*np.linalg.lstsq(basis, y, rcond=None)[0][::-1])
    lag = (phase(qd[sel]) - phase(q[sel])) / w
    lag = (lag + period / 2) % period - period / 2
    overs = []
    k = 1
    while (k + 1) * period <= t[-1] + 1e-9:
        per = (t >= k * period - 1e-9) & (t < (k + 1) * period - 1e-9)
        if np.any(per):
            overs.append(max(0.0, float(np.max(q[per])) - amplitude))
        k += 1
    return {"phase_lag": float(lag), "overshoot": float(np.mean(overs)) if overs else None,
            "mean_angle_error": float(np.mean(np.abs(q[sel] - qd[sel])))}


def metrics(res: SimulationResult, model, design, window=None) -> dict:
    """Scalar figures of a run (SPEC section 6 keys plus planar errors)."""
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
    if res.duty.size:
        out["saturated_fraction"] = float(np.mean(np.any(np.abs(res.duty) >= 1.0 - 1e-12, axis=1)))
    if res.path.size:
        d = res.position_error()
        t0, t1 = window if window is not None else (0.0, float(res.t[-1]))
        sel = (res.t >= t0 - 1e-9) & (res.t <= t1 + 1e-9)
        out["mean_position_error"] = float(np.mean(d[sel])) if np.any(sel) else None
        out["max_position_error"] = float(np.max(d[sel])) if np.any(sel) else None
        out["window"] = [float(t0), float(t1)]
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
