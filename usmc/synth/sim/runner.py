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
  Continuous: the controller inside the ODE, Newton iteration, integrated in chunks of
  ``chunk`` seconds doubling up to :data:`MAX_CHUNK`, each checked sample by sample.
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

import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from usmc import interrupt
from usmc.errors import DesignError
from usmc.models.integrator import CONTINUOUS, SIMULATION, cvodes
from usmc.synth.law.controller import KINDS, step_function
from usmc.synth.sim.cbuild import compiled_by_key
from usmc.synth.sim.result import SimulationResult
from usmc.synth.sim.setup import (
    LOOP_ARGS,
    RunSetup,
    finish,
    first_bad_row,
    integration_failure,
    loop_parameters,
    mapped_outputs,
    output_function,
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
    chunk : float
        First CVODES stretch of a continuous run [s]; later ones double up to :data:`MAX_CHUNK`.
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
            runner = CompiledRunner.from_setup(setup)  # the run's own set-up: no second prepare
            if len(_RUNNERS) >= 8:
                _RUNNERS.pop(next(iter(_RUNNERS)))
            hit = _RUNNERS[key] = (design, setup.syn, runner)
        return hit[2].run_setup(setup)
    loop = compiled_loop(setup)
    if setup.rate is not None:
        return _sampled(setup, loop)
    return _continuous(setup, loop, chunk)


@dataclass(frozen=True)
class CompiledLoop:
    """The compiled right-hand side of a run and its per-sample outputs (one shared library).

    dae: ``w_dot = rhs(t0 + t, w, hold, ...)`` as a CVODES DAE Function, p = (t0, hold,
    parameters), with its forward derivative (from which CasADi forms the Jacobian of the
    Newton iteration); outputs: :func:`usmc.synth.sim.setup.output_function`, compiled.
    """

    dae: ca.Function
    outputs: ca.Function


#: This module's source: how the library is assembled from its parts is part of its cache key.
_ASSEMBLY = Path(__file__).read_bytes()


def compiled_loop(setup: RunSetup) -> CompiledLoop:
    """The :class:`CompiledLoop` of a run, built or taken from the cache by the hash of its parts."""
    rhs, outputs = rhs_function(setup), output_function(setup)

    def make() -> list[ca.Function]:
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
        return [fn, fn.forward(1), outputs]

    names = ["usmc_dae", "fwd1_usmc_dae", outputs.name()]
    # -O1: the segbot's right-hand side compiles in 10 s instead of 33 s at -O2, and a 25 s run
    # takes the same 0.22 s (CVODES' own work dominates a continuous run)
    what = f"the closed loop with the {setup.kind} controller" if setup.kind != "none" else "the free motion"
    lib = compiled_by_key([_ASSEMBLY, rhs.serialize(), outputs.serialize()], make, names, "usmc_dae", "-O1", what)
    return CompiledLoop(lib["usmc_dae"], lib[outputs.name()])


def _dae(setup: RunSetup) -> ca.Function:
    """The compiled CVODES right-hand side of a run (:attr:`CompiledLoop.dae`)."""
    return compiled_loop(setup).dae


def held_sample(setup: RunSetup, F: ca.Function, state: np.ndarray, p: np.ndarray, t_now: float, t_next: float):
    """One sample with the input held in ``p``: ``(new state, None)``, or ``(new state or None,
    (t, reason))`` when the run ends there (a failed integration at t_now, a state past its
    bounds at t_next)."""
    try:
        new = integrate(F, state, p).ravel()
    except RuntimeError as err:
        interrupt.check()  # CVODES reports an interrupt as a failed right-hand side
        return None, (float(t_now), integration_failure(err))
    why = state_check(setup, new)
    return new, ((float(t_next), why) if why else None)


def integrate(F: ca.Function, x0: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``F(x0=x0, p=p)["xf"]`` as an array; an interrupt during the call raises :class:`~usmc.errors.Interrupted`.

    A signal handled inside a CasADi call can leave it returning None with the handler's
    exception dropped: the flag the handler set is checked before the result is used.

    Raises
    ------
    RuntimeError
        The integration failed (CVODES' flag in the message).
    """
    xf = F(x0=x0, p=p)["xf"].full()
    interrupt.check()
    return xf


def _p(setup: RunSetup, t0: float, hold) -> np.ndarray:
    pars = loop_parameters(setup)
    return np.r_[t0, hold, *(pars[k] for k in LOOP_ARGS[3:])]


def _sampled(setup: RunSetup, loop: CompiledLoop) -> SimulationResult:
    """The sampled loop with CVODES between samples (the reference of the compiled runner)."""
    F = cvodes("zoh", loop.dae, [setup.dt])
    fn = step_function(setup.syn, setup.dt, setup.kind, setup.navigation, setup.adaptive_law, controller=setup.ctrl)
    act = setup.act_ctrl

    def step(t, xm, qe, z, p):
        out = fn(t=t, x=xm, qe=qe, z=z, p=p)
        u = out["u"].full().ravel()
        if act is not None:
            u = np.array(act.duty_cycle(u, act.speed(xm))).ravel()
        return u, out["z_next"].full().ravel(), int(out["status"])

    T, W, holds, verdict, t_div, reason = held_loop(setup, F, step)
    return _finish(setup, loop, T, W, holds, verdict, t_div, reason)


def held_loop(setup: RunSetup, F: ca.Function, step, record=None):
    """The sampled loop: at each sample ``step(t, x_measured, qe, z, p) -> (held input, z_next,
    status)``, then CVODES (``F``) to the next sample with the input held.

    ``record(t, x_measured, qe, z)`` sees each sample's controller inputs.  Returns (T, W, holds,
    verdict, t_diverged, reason): a status other than 0 or :func:`held_sample`'s end stops the run.
    """
    model = setup.model
    n, m, ne = model.n, model.m, len(model.eliminated)
    grid, noise, state = setup.time_grid(), setup.noise(), setup.w0()
    ws, holds = [state], []
    verdict, t_div, reason = "ok", None, ""
    for k, t_now in enumerate(grid[:-1]):
        xm = state[: 2 * n] + noise[k]
        qe, z = state[2 * n : 2 * n + ne], state[2 * n + ne :]
        if record is not None:
            record(t_now, xm, qe, z)
        hold, z_next, status = step(t_now, xm, qe, z, setup.p_ctrl)
        if status != 0:
            verdict, t_div, reason = "diverged", float(t_now), f"controller status {status}"
            break
        state = np.r_[state[: 2 * n + ne], z_next]
        new, end = held_sample(setup, F, state, _p(setup, t_now, hold), t_now, grid[k + 1])
        if new is not None:
            holds.append(hold)
            ws.append(new)
            state = new
        if end:
            verdict, (t_div, reason) = "diverged", end
            break
    holds.append(holds[-1] if holds else np.zeros(m))
    W = np.array(ws)
    return grid[: len(W)], W, np.array(holds), verdict, t_div, reason


def _finish(setup: RunSetup, loop: CompiledLoop, T, W, holds, verdict, t_div, reason) -> SimulationResult:
    """:func:`usmc.synth.sim.setup.finish` with the outputs from the compiled library (one mapped call)."""
    outputs = mapped_outputs(setup, T, W, holds, loop.outputs)
    return finish(setup, T, W, holds, verdict, t_div, reason, outputs)


#: Longest stretch of one continuous CVODES call [s]: the chunks double from ``chunk`` up to it.
MAX_CHUNK = 4.0


def _continuous(setup: RunSetup, loop: CompiledLoop, chunk: float) -> SimulationResult:
    """Plant and controller in one ODE, integrated by CVODES in chunks with a check per sample.

    Chunks of ``chunk`` seconds at first, doubling up to :data:`MAX_CHUNK` (an early divergence
    is caught within a short chunk; a long run restarts CVODES rarely).  A chunk whose
    integration fails is redone sample by sample up to the failure.
    """
    m, dt = setup.model.m, setup.dt
    zero = np.zeros(m)
    integrators: dict[int, ca.Function] = {}
    state = setup.w0()
    ts: list[np.ndarray] = [np.zeros(1)]
    ws: list[np.ndarray] = [state.reshape(1, -1)]
    verdict, t_div, reason = "ok", None, ""
    t_now, k = 0.0, max(1, int(round(chunk / dt)))
    while t_now < setup.t_end - 1e-12:
        k_run = max(1, min(k, math.ceil((setup.t_end - t_now) / dt - 1e-9)))  # the last chunk ends at t_end
        local = dt * np.arange(1, k_run + 1)
        if k_run not in integrators:
            integrators[k_run] = cvodes("sim", loop.dae, local, CONTINUOUS)
        try:
            res = integrate(integrators[k_run], state, _p(setup, t_now, zero)).T
        except RuntimeError as err:
            interrupt.check()  # CVODES reports an interrupt as a failed right-hand side
            res = _sample_by_sample(setup, loop, state, t_now, k_run)
            bad, why = first_bad_row(setup, res)  # a limit crossed before the failure ends the run there
            res = res if bad is None else res[: bad + 1]
            ts.append(t_now + local[: len(res)])
            ws.append(res)
            failure = integration_failure(err) if bad is None else why
            verdict, t_div, reason = "diverged", float(t_now + len(res) * dt), failure
            break
        bad, why = first_bad_row(setup, res)
        keep = res if bad is None else res[: bad + 1]
        ts.append(t_now + local[: len(keep)])
        ws.append(keep)
        if bad is not None:
            verdict, t_div, reason = "diverged", float(t_now + local[bad]), why
            break
        state = res[-1]
        t_now += k_run * dt
        k = min(2 * k, max(1, int(round(MAX_CHUNK / dt))))
    T, W = np.concatenate(ts), np.vstack(ws)
    mask = T <= setup.t_end + 1e-9
    T, W = T[mask], W[mask]
    return _finish(setup, loop, T, W, np.zeros((len(T), m)), verdict, t_div, reason)


#: CVODES steps allowed per output sample when a failed chunk is redone: far more than a sample
#: of any built-in continuous run needs, and a blow-up gives up after them instead of grinding
#: (the same verdicts, times and rows on all 30 continuous built-in runs).
REDO_MAX_STEPS = 2000


def _sample_by_sample(setup: RunSetup, loop: CompiledLoop, state, t_now: float, k: int) -> np.ndarray:
    """The rows of a failed chunk, one output sample per CVODES call, up to the first failure
    or the first row that ends the run (a robot that fell: integrating on into the blow-up is
    where CVODES spends its effort before it fails)."""
    F1 = cvodes("step", loop.dae, [setup.dt], max_num_steps=REDO_MAX_STEPS)
    zero = np.zeros(setup.model.m)
    rows: list = []
    for j in range(k):
        try:
            prev = rows[-1] if rows else state
            rows.append(integrate(F1, prev, _p(setup, t_now + j * setup.dt, zero)).ravel())
        except RuntimeError:
            interrupt.check()
            break
        if first_bad_row(setup, rows[-1])[0] is not None:
            break
    return np.array(rows).reshape(-1, len(state))
