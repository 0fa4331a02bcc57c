"""Closed-loop simulation of a design: continuous or sampled (ZOH), motors, noise, verdicts.

The plant is the design's model with its own parameters; the controller
(:mod:`usmc.synth.law.controller`) uses what it believes (``[control.parameters]``).  A
divergence (integration failure, NaN, a coordinate past its limit, by default
|theta| > pi/2) ends the run with a verdict and a time instead of a crash.

Two integrators, chosen by ``method``:

* ``"compiled"`` (the default for sampled runs): the whole loop (controller step, held duty,
  fixed-step RK4 substeps of the plant) generated as C and looped in C
  (:mod:`usmc.synth.sim.compiled`); hundreds of times faster than real time.
* ``"cvodes"`` (the default for continuous runs, and the reference): plant, eliminated
  coordinates (X, Y, reconstructed by integrating their rolling constraints) and controller
  state integrated by CVODES (abstol 1e-9, reltol 1e-8) with a compiled right-hand side.
  Continuous: the controller inside the ODE, integrated in chunks of ``chunk`` seconds.
  Sampled at ``rate`` Hz: the exported step Function is called at each sample on the
  (optionally noisy) measured state and its output held (zero-order hold) over the sample.

DC motors (``[actuator] type = "dc-motor"``, thesis eq 110-113): the controller's torque
becomes a duty cycle D = (R_a tau / K_t + K_b omega_m) / V_s, saturated at +-1 and held; the
motor then gives tau = K_t (V_s D - K_b omega_m) / R_a with omega_m the motor's speed relative
to the body it is fixed to (an expression per input, e.g. ``psi_r_dot - theta_dot``).
``duty = "eq119"`` uses the printed eq 119, D = R_a (tau + K_b omega) / (K_t V_s), which is
dimensionally wrong (the back-emf term is scaled by R_a / K_t).  Sampled runs report the
spectral radius of the sampled linearised loop.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from usmc import interrupt
from usmc.errors import DesignError
from usmc.models.integrator import SIMULATION, cvodes
from usmc.synth.law.controller import KINDS, step_function
from usmc.synth.sim.cbuild import compiled
from usmc.synth.sim.result import SimulationResult
from usmc.synth.sim.setup import (
    LOOP_ARGS,
    RunSetup,
    finish,
    integration_failure,
    loop_parameters,
    prepare,
    rhs_function,
    state_check,
)

CONTROLLERS = KINDS
METHODS = ("auto", "compiled", "cvodes")
#: Compiled runners of this process by (design, controller, options, synthesis), newest last.
_RUNNERS: dict = {}
#: The simulation profile of the one CVODES factory (usmc.models.integrator).
_CVODES = SIMULATION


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
    parameters: dict | None = None,
    method: str = "auto",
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
    parameters : dict, optional
        Plant parameter overrides (the controller keeps what it believes).
    method : "auto" | "compiled" | "cvodes"
        Integrator; "auto" is "compiled" for sampled runs and "cvodes" for continuous ones.
    """
    if method not in METHODS:
        raise DesignError(f"unknown simulation method {method!r} (choose from {', '.join(METHODS)})")
    setup = prepare(
        design,
        controller,
        t_end=t_end,
        initial=initial,
        synthesis=synthesis,
        navigation=navigation,
        rate=rate,
        noise=noise,
        seed=seed,
        window=window,
        dt=dt,
        limits=limits,
        parameters=parameters,
    )
    if method == "compiled" or (method == "auto" and setup.rate is not None):
        from usmc.synth.sim.compiled import CompiledRunner

        key = (id(design), controller, navigation, setup.rate, dt, id(setup.syn))
        hit = _RUNNERS.get(key)
        if hit is None or hit[0] is not design or hit[1] is not setup.syn:
            opts = {"rate": setup.rate, "continuous": setup.rate is None, "synthesis": setup.syn, "dt": dt}
            runner = CompiledRunner.build(design, controller, navigation, **opts)
            if len(_RUNNERS) >= 8:
                _RUNNERS.pop(next(iter(_RUNNERS)))
            hit = _RUNNERS[key] = (design, setup.syn, runner)
        return hit[2].run_setup(setup)
    dae = _dae(setup)
    if setup.rate is not None:
        return _sampled(setup, dae)
    return _continuous(setup, dae, chunk)


def _dae(setup: RunSetup) -> ca.Function:
    """w_dot = rhs(t0 + t, w, hold, ...) as a compiled CVODES right-hand side, p = (t0, hold, parameters).

    The library holds the forward derivative too, from which CasADi forms the Jacobian it
    asks for at initialisation (functional iteration never evaluates it).
    """
    rhs = rhs_function(setup)
    t, w = ca.SX.sym("t"), ca.SX.sym("x", setup.nw)
    sizes = [1] + [rhs.size1_in(i) for i in range(2, rhs.n_in())]
    p = ca.SX.sym("p", sum(sizes))
    parts = ca.vertsplit(p, list(np.cumsum([0, *sizes])))
    none = ca.SX(0, 1)
    fn = ca.Function(
        "usmc_dae",
        [t, w, ca.SX.sym("z", 0), p, ca.SX.sym("u", 0)],
        [rhs(parts[0] + t, w, *parts[1:]), none, none, none],
        ["t", "x", "z", "p", "u"],
        ["ode", "alg", "quad", "zero"],
    )
    return compiled([fn, fn.forward(1)], "usmc_dae")["usmc_dae"]


def _p(setup: RunSetup, t0: float, hold) -> np.ndarray:
    pars = loop_parameters(setup)
    return np.r_[t0, hold, *(pars[k] for k in LOOP_ARGS[3:])]


def _sampled(setup: RunSetup, dae: ca.Function) -> SimulationResult:
    """The sampled loop with CVODES between samples (the reference of the compiled runner)."""
    model, n, m = setup.model, setup.model.n, setup.model.m
    ne = len(model.eliminated)
    F = cvodes("zoh", dae, [setup.dt])
    step = step_function(setup.syn, setup.dt, setup.kind, setup.navigation, setup.adaptive_law)
    act = setup.act_ctrl
    grid = setup.time_grid()
    noise = setup.noise()
    state = setup.w0()
    ws, holds = [state], []
    verdict, t_div, reason = "ok", None, ""
    for k, t_now in enumerate(grid[:-1]):
        xm = state[: 2 * n] + noise[k]
        out = step(t=t_now, x=xm, qe=state[2 * n : 2 * n + ne], z=state[2 * n + ne :], p=setup.p_ctrl)
        u_k = out["u"].full().ravel()
        if act is not None:
            u_k = np.array(act.duty_cycle(u_k, act.speed(xm))).ravel()
        status = int(out["status"])
        if status != 0:
            verdict, t_div, reason = "diverged", float(t_now), f"controller status {status}"
            break
        state = np.r_[state[: 2 * n + ne], out["z_next"].full().ravel()]
        try:
            new = F(x0=state, p=_p(setup, t_now, u_k))["xf"].full().ravel()
        except RuntimeError as err:
            interrupt.check()  # CVODES reports an interrupt as a failed right-hand side
            verdict, t_div, reason = "diverged", float(t_now), integration_failure(err)
            break
        holds.append(u_k)
        ws.append(new)
        state = new
        why = state_check(setup, new)
        if why:
            verdict, t_div, reason = "diverged", float(grid[k + 1]), why
            break
    holds.append(holds[-1] if holds else np.zeros(m))
    W = np.array(ws)
    return finish(setup, grid[: len(W)], W, np.array(holds), verdict, t_div, reason)


def _continuous(setup: RunSetup, dae: ca.Function, chunk: float) -> SimulationResult:
    """Plant and controller in one ODE, integrated by CVODES in chunks with a check per sample."""
    m, dt = setup.model.m, setup.dt
    local = np.arange(0.0, chunk + 1e-12, dt)
    F = cvodes("sim", dae, local[1:])
    F1 = cvodes("step", dae, [dt])
    zero = np.zeros(m)
    state = setup.w0()
    ts, ws = [0.0], [state]
    verdict, t_div, reason = "ok", None, ""
    t_now = 0.0
    while t_now < setup.t_end - 1e-12:
        try:
            res = F(x0=state, p=_p(setup, t_now, zero))["xf"].full().T
        except RuntimeError as err:
            interrupt.check()  # CVODES reports an interrupt as a failed right-hand side
            failure = integration_failure(err)
            res = []
            for j in range(len(local) - 1):
                try:
                    prev = res[-1] if res else state
                    res.append(F1(x0=prev, p=_p(setup, t_now + j * dt, zero))["xf"].full().ravel())
                except RuntimeError:
                    interrupt.check()
                    break
            res = np.array(res).reshape(-1, len(state))
            ts += list(t_now + local[1 : 1 + len(res)])
            ws += list(res)
            verdict, t_div, reason = "diverged", float(t_now + len(res) * dt), failure
            break
        bad = None
        for i_row, row in enumerate(res):
            why = state_check(setup, row)
            if why:
                bad, reason = i_row, why
                break
        keep = res if bad is None else res[: bad + 1]
        tk = t_now + local[1 : 1 + len(keep)]
        ts += list(tk)
        ws += list(keep)
        if bad is not None:
            verdict, t_div = "diverged", float(tk[-1])
            break
        state = res[-1]
        t_now += chunk
    T, W = np.array(ts), np.array(ws)
    mask = T <= setup.t_end + 1e-9
    T, W = T[mask], W[mask]
    return finish(setup, T, W, np.zeros((len(T), m)), verdict, t_div, reason)
