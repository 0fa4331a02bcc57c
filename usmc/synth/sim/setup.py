"""What every closed-loop run shares: the resolved set-up, the output map and the result.

:func:`prepare` resolves a design, a controller kind and the run's options into a
:class:`RunSetup` (initial state, plant and controller parameters, actuators, limits); the
integrators (CVODES in :mod:`usmc.synth.sim.runner`, the compiled fixed-step loop in
:mod:`usmc.synth.sim.compiled`) produce the sampled trajectory, and :func:`finish` turns it into
a :class:`~usmc.synth.sim.result.SimulationResult` with the design's metrics.

The plant uses its own parameters (the design's model, optionally overridden per run, e.g. by
a Monte-Carlo sweep); the controller, including the duty-cycle map of the DC motors, uses what
it believes (``[control.parameters]``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from usmc.errors import DesignError
from usmc.synth.design.actuator import CONSTANTS, Actuator
from usmc.synth.law.controller import KINDS, Controller, build_controller
from usmc.synth.sim.metrics import angle_path_metrics, metrics
from usmc.synth.sim.result import SimulationResult

#: Any |state| beyond this ends a run as diverged (a run-away baseline stops at once).
BLOW_UP = 1e6
ANGLE_PATH_KEYS = ("coordinate", "amplitude", "period")


def sim_option(sim, key: str, default=None):
    """One entry of a design's ``[simulation]`` table (a dict or a typed spec)."""
    if isinstance(sim, dict):
        return sim.get(key, default)
    value = getattr(sim, key, None)
    return default if value is None else value


@dataclass(frozen=True)
class RunSetup:
    """A run resolved from a design and options (see :func:`prepare`).

    Attributes
    ----------
    x0 : (2n,) initial plant state; qe0 : (ne,) eliminated coordinates; z0 : (nz,) controller state
    p_plant, p_ctrl : parameter vectors (model order) of the plant and of the controller
    act_ctrl, act_plant : DC motors as the controller believes them and as they are, or None
    rate : sample rate [Hz] or None (continuous); dt : output (and sample) period [s]
    sigma : (2n,) standard deviations of the measurement noise (sampled runs)
    limits : |coordinate| limits ending the run
    """

    design: Any
    kind: str
    syn: Any
    ctrl: Controller
    navigation: bool | None
    adaptive_law: Any
    x0: np.ndarray
    qe0: np.ndarray
    z0: np.ndarray
    p_plant: np.ndarray
    p_ctrl: np.ndarray
    act_ctrl: Actuator | None
    act_plant: Actuator | None
    t_end: float
    rate: float | None
    dt: float
    window: tuple | None
    sigma: np.ndarray
    seed: int
    limits: dict = field(default_factory=dict)

    @property
    def model(self):
        return self.design.model

    @property
    def nw(self) -> int:
        """Length of the integrated vector w = (x, qe, z)."""
        return 2 * self.model.n + len(self.model.eliminated) + len(self.ctrl.z_names)

    def limit_vector(self) -> np.ndarray:
        """|q_i| limits in coordinate order (inf where none)."""
        return np.array([self.limits.get(c, np.inf) for c in self.model.coordinates], dtype=float)

    def time_grid(self) -> np.ndarray:
        """Sample instants t_0 = 0, t_k+1 = t_k + dt while t_k < t_end (accumulated as the loops do)."""
        # cumsum adds in sequence, as t += dt does; keep the first instant at or past t_end.
        ts = np.cumsum(np.r_[0.0, np.full(int(self.t_end / self.dt) + 2, self.dt)])
        return ts[: int(np.argmax(ts >= self.t_end - 1e-12)) + 1] if self.t_end > 1e-12 else ts[:1]

    def w0(self) -> np.ndarray:
        return np.r_[self.x0, self.qe0, self.z0]

    def noise(self) -> np.ndarray:
        """(N, 2n) measurement noise, one row per sample, drawn as the sampled loop draws it."""
        n_samples = len(self.time_grid()) - 1
        if not np.any(self.sigma):
            return np.zeros((n_samples, len(self.sigma)))
        rng = np.random.default_rng(self.seed)
        return self.sigma * rng.standard_normal((n_samples, len(self.sigma)))


def prepare(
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
    limits: dict | None = None,
    parameters: dict | None = None,
    continuous: bool = False,
    base: "RunSetup | None" = None,
) -> RunSetup:
    """Resolve a run (arguments as :func:`usmc.synth.sim.runner.simulate`).

    ``synthesis`` is the design's :class:`~usmc.synth.pipeline.Synthesis` (the one exported):
    the simulation never matches or judges gains itself.  ``parameters`` overrides the plant's
    parameters only; ``continuous`` ignores the design's rate; ``base`` (a set-up of the same
    design and controller) lends its controller and motor models.
    """
    from usmc.synth.pipeline import build_design_law

    if synthesis is None:
        raise TypeError("prepare: a run needs the design's Synthesis (usmc.synthesize(design))")
    if controller not in KINDS:
        raise DesignError(f"unknown controller {controller!r} (choose from {', '.join(KINDS)})")
    if controller == "adaptive" and design.adaptive is None:
        raise DesignError(f"design {design.name!r} has no [adaptive] table")
    sim = design.simulation
    model = design.model
    syn = synthesis.without_adaptation()
    adaptive_law = None
    if controller == "adaptive":
        adaptive_law = synthesis.law if synthesis.design.adaptive is not None else build_design_law(design)
    t_end = float(t_end if t_end is not None else sim_option(sim, "t_end", 10.0))
    if rate is None and not continuous:
        rate = design.rate
    if window is None and sim_option(sim, "window") is not None:
        window = tuple(sim_option(sim, "window"))
    noise = dict(noise if noise is not None else sim_option(sim, "noise", {}))
    seed = int(seed if seed is not None else sim_option(sim, "seed", 0))
    init = dict(sim_option(sim, "initial", {}))
    init.update(initial or {})
    for key in init:
        if key not in model.state and key not in model.eliminated:
            raise DesignError(f"initial state {key!r} is not a state of model {model.name!r}")
    for key in noise:
        if key not in model.state:
            raise DesignError(f"noise: {key!r} is not a state of model {model.name!r}")
    x0 = np.array([init.get(s, 0.0) for s in model.state], dtype=float)
    qe0 = np.array([init.get(c, 0.0) for c in model.eliminated], dtype=float)
    p_plant = model.p_vector(parameters)
    p_ctrl = np.asarray(syn.p, dtype=float)
    ctrl = base.ctrl if base is not None else build_controller(syn, controller, navigation, adaptive_law)
    table = getattr(design, "actuator", None)
    template = base.act_plant if base is not None else None
    act_ctrl = _actuator(design, p_ctrl, template) if table else None
    act_plant = _actuator(design, p_plant, template) if table else None
    z0 = ctrl.initial_state(x0, p_ctrl, design.free_value)
    if limits is None:
        limits = {"theta": np.pi / 2} if "theta" in model.coordinates else {}
    for key in limits:
        if key not in model.coordinates:
            raise DesignError(f"limits: {key!r} is not a coordinate of model {model.name!r}")
    return RunSetup(
        design=design,
        kind=controller,
        syn=syn,
        ctrl=ctrl,
        navigation=navigation,
        adaptive_law=adaptive_law,
        x0=x0,
        qe0=qe0,
        z0=z0,
        p_plant=p_plant,
        p_ctrl=p_ctrl,
        act_ctrl=act_ctrl,
        act_plant=act_plant,
        t_end=t_end,
        rate=float(rate) if rate is not None else None,
        dt=1.0 / float(rate) if rate is not None else float(dt),
        window=window,
        sigma=np.array([noise.get(s, 0.0) for s in model.state], dtype=float),
        seed=seed,
        limits=dict(limits),
    )


def _actuator(design, p, template: Actuator | None) -> Actuator:
    """The motors at parameters p (a template's speed Function is kept: it may be compiled)."""
    act = Actuator.of(design, p)
    return act if template is None else replace(template, **{k: getattr(act, k) for k in CONSTANTS})


def actuator_constants(act: Actuator | None) -> np.ndarray:
    """(K_t, K_b, R_a, V_s) of the motors, zeros without motors (the loop Functions' input)."""
    return act.constants() if act is not None else np.zeros(len(CONSTANTS))


@dataclass(frozen=True)
class _Loop:
    """Symbols of one sample of the loop and what the plant sees (see :func:`loop_functions`)."""

    t: ca.SX
    w: ca.SX
    hold: ca.SX
    p_plant: ca.SX
    p_ctrl: ca.SX
    a_ctrl: ca.SX
    a_plant: ca.SX
    u: ca.SX
    duty: ca.SX
    w_dot: ca.SX
    ctrl_out: dict

    @property
    def args(self) -> list:
        return [self.t, self.w, self.hold, self.p_plant, self.p_ctrl, self.a_ctrl, self.a_plant]


LOOP_ARGS = ["t", "w", "hold", "p_plant", "p_ctrl", "a_ctrl", "a_plant"]


def _loop(setup: RunSetup) -> _Loop:
    """The closed loop at one instant, symbolic in time, state, held command and parameters.

    Sampled runs hold ``hold`` (a duty cycle with motors, else a torque) and integrate no
    controller state; continuous runs apply the controller's output through the controller's
    duty map (thesis eq 110-113) and integrate z_dot.  The plant:
    q_ddot = f(q, q_dot, tau, p_plant), qe_dot from the rolling constraints.
    """
    model, ctrl = setup.model, setup.ctrl
    n, m, ne = model.n, model.m, len(model.eliminated)
    nz = len(ctrl.z_names)
    t, w, hold = ca.SX.sym("t"), ca.SX.sym("w", setup.nw), ca.SX.sym("hold", m)
    pp = ca.SX.sym("p_plant", len(model.parameters))
    pc = ca.SX.sym("p_ctrl", len(model.parameters))
    ac, ap = ca.SX.sym("a_ctrl", 4), ca.SX.sym("a_plant", 4)
    x, qe, z = w[: 2 * n], w[2 * n : 2 * n + ne], w[2 * n + ne : 2 * n + ne + nz]
    out = ctrl.function(t=t, x=x, qe=qe, z=z, p=pc)
    sampled = setup.rate is not None
    cmd = hold if sampled else out["u"]
    if setup.act_plant is None:
        u, duty = cmd, cmd
    else:
        omega = setup.act_plant.speed(x)
        ctrl_act = setup.act_ctrl if setup.act_ctrl is not None else setup.act_plant
        duty = cmd if sampled else ctrl_act.with_constants(ac).duty_cycle(cmd, omega)
        u = setup.act_plant.with_constants(ap).torque(duty, omega)
    dyn = model.dynamics.functions
    qe_dot = dyn["qe_dot"](x[:n], x[n:], pp) if ne else ca.SX(0, 1)
    z_dot = ca.SX.zeros(nz) if sampled else out["z_dot"]
    w_dot = ca.vertcat(dyn["f"](x, u, pp), qe_dot, z_dot)
    return _Loop(t, w, hold, pp, pc, ac, ap, u, duty, w_dot, out)


def rhs_function(setup: RunSetup) -> ca.Function:
    """``rhs(t, w, hold, p_plant, p_ctrl, a_ctrl, a_plant) -> w_dot`` (see :func:`_loop`)."""
    lp = _loop(setup)
    return ca.Function("rhs", lp.args, [lp.w_dot], LOOP_ARGS, ["w_dot"])


def output_function(setup: RunSetup) -> ca.Function:
    """``outputs(t, w, hold, p_plant, p_ctrl, a_ctrl, a_plant) -> (u, duty, V, q_des, p_des)``.

    u is the torque applied to the plant: the motor's torque at the held duty ``hold`` for
    sampled runs with motors, else the controller's output (continuous) or ``hold`` (sampled).
    """
    lp = _loop(setup)
    out = lp.ctrl_out
    return ca.Function(
        "outputs",
        lp.args,
        [lp.u, lp.duty, out["V"], out["q_des"], out["p_des"], out["v_des"]],
        LOOP_ARGS,
        ["u", "duty", "V", "q_des", "p_des", "v_des"],
    )


def loop_parameters(setup: RunSetup) -> dict:
    """The numeric parameter inputs of the loop Functions."""
    return {
        "p_plant": setup.p_plant,
        "p_ctrl": setup.p_ctrl,
        "a_ctrl": actuator_constants(setup.act_ctrl),
        "a_plant": actuator_constants(setup.act_plant),
    }


def mapped_outputs(
    setup: RunSetup, T: np.ndarray, W: np.ndarray, holds: np.ndarray, fn: ca.Function | None = None
) -> dict:
    """The outputs of :func:`output_function` (or of ``fn``, its compiled form) at every sample, in one mapped call."""
    fn = (fn if fn is not None else output_function(setup)).map(len(T))
    res = fn(t=T.reshape(1, -1), w=W.T, hold=holds.T, **loop_parameters(setup))
    return {k: np.array(v).T for k, v in res.items()}


def sampled_metrics(setup: RunSetup) -> dict:
    """``spectral_radius`` of the sampled linearised loop and ``rate`` ({} for continuous runs).

    The loop the synthesis judges (:func:`usmc.synth.ratescan.synthesis_loop`: the law
    linearised with its own state, through the motors, positions an outer loop sets left out),
    at the run's rate; for the linear baseline its static gain in the same loop.
    """
    if setup.rate is None:
        return {}
    from usmc.synth.gains.stability import ControllerLinearization, loop_spectral_radius
    from usmc.synth.ratescan import synthesis_loop

    syn, design = setup.syn, setup.design
    extra: dict = {"rate": float(setup.rate)}
    if setup.kind not in ("usmc", "adaptive", "linear") or syn.singular_reason is not None:
        return extra
    judged = getattr(syn, "sampled", None)
    if setup.kind != "linear" and judged is not None and judged.spectral_radius is not None and syn.rate == setup.rate:
        # The synthesis judged this very loop at this rate (pipeline._judge): no second ZOH.
        extra["spectral_radius"] = float(judged.spectral_radius)
        return extra
    A, B, ctrl, motor, delay = synthesis_loop(syn)
    if setup.kind == "linear":
        K = design.linear_K if design.linear_K is not None else syn.K_linearized
        ctrl = ControllerLinearization.static(K)
    if ctrl.finite:
        extra["spectral_radius"] = loop_spectral_radius(A, B, ctrl, float(setup.rate), delay, motor)
    return extra


def linear_judgement(setup: RunSetup, sampled: dict) -> str:
    """Why the loop this run closes is unstable in its linearisation ("" when it is not).

    The synthesis's verdict of the same loop: sampled at the run's rate, the spectral radius of
    :func:`sampled_metrics`; continuous, the synthesis's continuous loop (USMC runs).  A run of a
    loop that ``usmc synthesize`` calls unstable is not ``ok``, whatever its bounds did.  Adaptive
    runs are judged by their bounds only: their loop changes with the estimate (the linearisation
    holds it at the controller's first belief, which the adaptation exists to leave).
    """
    from usmc.synth.gains.stability import Verdict, spectral_radius_verdict

    if setup.kind == "adaptive":
        return ""
    rho = sampled.get("spectral_radius")
    if setup.rate is not None and rho is not None:
        if spectral_radius_verdict(float(rho)) is Verdict.UNSTABLE:
            return f"the loop sampled at {setup.rate:g} Hz is unstable (spectral radius {float(rho):.6g} > 1)"
        return ""
    cont = getattr(setup.syn, "continuous", None)
    if setup.rate is None and setup.kind == "usmc" and cont is not None:
        if cont.verdict is Verdict.UNSTABLE:
            return f"the continuous loop is unstable ({cont.describe()})"
    return ""


def first_bad_row(setup: RunSetup, rows: np.ndarray) -> tuple[int | None, str]:
    """(index, reason) of the first row of ``rows`` that ends the run (:func:`state_check`), or (None, "")."""
    n = setup.model.n
    rows = np.atleast_2d(rows)
    with np.errstate(invalid="ignore"):
        x = np.abs(rows[:, : 2 * n])
        bad = ~np.all(np.isfinite(rows), axis=1) | np.any(x > BLOW_UP, axis=1)
        bad |= np.any(x[:, :n] > setup.limit_vector(), axis=1)
    hits = np.flatnonzero(bad)
    if not hits.size:
        return None, ""
    return int(hits[0]), state_check(setup, rows[hits[0]])


def state_check(setup: RunSetup, row: np.ndarray) -> str:
    """Why a state row ends the run ("" if it does not)."""
    n = setup.model.n
    if not np.all(np.isfinite(row)):
        return "non-finite state"
    if np.max(np.abs(row[: 2 * n])) > BLOW_UP:
        return f"|state| exceeded {BLOW_UP:g}"
    for c, v in setup.limits.items():
        if abs(row[setup.model.coordinates.index(c)]) > v:
            return f"|{c}| exceeded {v:.4g}"
    return ""


def finish(
    setup: RunSetup,
    T: np.ndarray,
    W: np.ndarray,
    holds: np.ndarray,
    verdict: str,
    t_div: float | None,
    reason: str,
    outputs: dict | None = None,
    sampled: dict | None = None,
) -> SimulationResult:
    """The result and metrics of a run from its samples (T, W = (x, qe, z) rows, held commands).

    ``outputs`` (u, duty, V, q_des, p_des per row) is computed by one mapped call if absent;
    ``sampled`` is :func:`sampled_metrics` if already known.
    """
    model, design = setup.model, setup.design
    n, ne = model.n, len(model.eliminated)
    out = outputs if outputs is not None else mapped_outputs(setup, T, W, holds)
    N = len(T)
    result = SimulationResult(
        design=design.name,
        controller=setup.kind,
        t=T,
        x=W[:, : 2 * n],
        qe=W[:, 2 * n : 2 * n + ne],
        z=W[:, 2 * n + ne :],
        u=out["u"].reshape(N, -1),
        duty=out["duty"].reshape(N, -1) if setup.act_plant is not None else np.zeros((N, 0)),
        V=out["V"].reshape(N),
        desired=out["q_des"].reshape(N, -1),
        desired_rate=out["v_des"].reshape(N, -1),
        path=out["p_des"].reshape(N, -1),
        z_names=setup.ctrl.z_names,
        state=model.state,
        verdict=verdict,
        t_diverged=t_div,
        reason=reason,
        eliminated=list(model.eliminated),
        inputs=list(model.inputs),
    )
    extra = dict(sampled if sampled is not None else sampled_metrics(setup))
    unstable = linear_judgement(setup, extra)
    if unstable and verdict == "ok":
        result = replace(result, verdict="unstable", reason=unstable)
    angle_path = sim_option(design.simulation, "angle_path")
    if angle_path:
        spec = angle_path if isinstance(angle_path, dict) else {k: getattr(angle_path, k) for k in ANGLE_PATH_KEYS}
        extra.update(angle_path_metrics(result, model, **spec))
    return replace(result, metrics={**metrics(result, model, design, setup.window), **extra})


def integration_failure(err: RuntimeError) -> str:
    """The reason of a failed integration in words, with the integrator's own flag.

    CVODES reports e.g. ``CVode returned "CV_TOO_MUCH_WORK"`` (the step count ran out: the state
    is running away) or ``CV_CONV_FAILURE``; the flag is kept, CasADi's call stack is not.
    """
    import re

    flag = re.search(r"returned \"?(CV_[A-Z_]+)", str(err))
    return "integration failed" + (f" (CVODES: {flag.group(1)})" if flag else f": {str(err).strip().splitlines()[-1]}")
