"""The controller as one Function: trajectory, navigation, inner law, controller-state update.

``controller(t, x, qe, z, p) -> (u, z_dot, V, den, q_des, p_des)`` assembles, for a synthesis
result, the desired motion of the tracked coordinates (a reference of t, or the navigational
outer loop of :mod:`usmc.synth.motion.navigation` fed by a planar path), the inner law (USMC,
adaptive, linear state feedback or PFL) and the controller state's derivative.  The
continuous simulation integrates it; :func:`step_function` discretises it for a sample time
and is what is simulated at a rate and exported to C and Python:

``step(t, x, qe, z, p) -> (u, z_next, status)``

* t time [s]; x = (q, q_dot) measured; qe the eliminated coordinates (X, Y), empty if none;
  z the controller state (:attr:`Controller.z_names`); p the controller's parameters;
* z_next = z + dt z_dot (forward Euler over the sample time);
* status 0 ok, 1 the underactuation solve is singular, 2 a non-finite input or output.
  When status != 0, u = 0 and z_next = z (or 0 if z is not finite), so the outputs stay
  finite.

Singular (status 1) is a relative test on den = det(d(N^T tau)/dw), the denominator of the
solve for the free coordinates' desired values w (thesis eq 37):

    |den(x)| <= DEN_RTOL * S(x),   DEN_RTOL = 1e-6,

where S(x) is the sum of the magnitudes of den's terms, evaluated along its expression graph
(:func:`term_scale`: |a| + |b| for a +- b, S(a) S(b) for a b, S(a) / |b| for a / b, |f(a)|
for any other function).  S(x) >= |den(x)| always and stays of the order of the terms where
they cancel, so the test says that cancellation has eaten all but 6 of den's 16 significant
digits, whatever den's units.  To first order it flags the band |d| < DEN_RTOL S / |grad den|
around the singular surface den = 0 (d the distance along a state direction); outside it
|u| <= |u den| / (DEN_RTOL S): bounded, where an absolute test (|den| < 1e-9) let |u| reach
1e12 next to the rolling wheel's surface.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import casadi as ca
import numpy as np

from usmc.errors import DesignError
from usmc.synth.design.spec import NavigationSpec
from usmc.synth.law.baselines import pfl_expression
from usmc.synth.law.state import PATH_HEADING, StateEntry, StateKind, StateLayout
from usmc.synth.law.usmc import Law
from usmc.synth.motion.navigation import error_rates, navigation_law, posture_error, rate_map
from usmc.synth.motion.trajectory import reference_function

STATUS_OK, STATUS_SINGULAR, STATUS_NOT_FINITE = 0, 1, 2


class ControllerKind(StrEnum):
    """The inner law of a controller: USMC, its adaptive form, or a baseline."""

    USMC = "usmc"
    LINEAR = "linear"
    PFL_COLLOCATED = "pfl-collocated"
    PFL_NONCOLLOCATED = "pfl-noncollocated"
    ADAPTIVE = "adaptive"


KINDS = tuple(k.value for k in ControllerKind)
#: Kinds whose inner law is the USMC law (with its controller state and denominator).
USMC_KINDS = (ControllerKind.USMC, ControllerKind.ADAPTIVE)


@dataclass(frozen=True)
class Controller:
    """A controller of a design, as a CasADi Function plus its state layout.

    Attributes
    ----------
    kind : ControllerKind
    function : casadi.Function
        ``controller(t, x, qe, z, p) -> (u, z_dot, V, den, q_des, p_des, v_des)``; V is 1/2 s^T M s
        (nan for baselines), q_des and v_des the desired positions and rates of every coordinate
        (the navigation's commands for the tracked ones), p_des the desired planar position
        (empty without a path).
    state : StateLayout
        What each entry of z holds (the law's state, then the path heading and open-loop
        integrated references).
    navigation : NavigationSpec or None
    """

    kind: ControllerKind
    function: ca.Function = field(repr=False)
    state: StateLayout
    law: Law = field(repr=False)
    navigation: NavigationSpec | None = None
    heading: ca.Function | None = field(default=None, repr=False)
    path: ca.Function | None = field(default=None, repr=False)

    @property
    def z_names(self) -> list[str]:
        return self.state.names

    def initial_state(self, x0, p, free_value=None) -> np.ndarray:
        """z at t = 0: the law's state, then the path heading and open-loop integrated references."""
        z = []
        if self.kind in USMC_KINDS:
            z = list(self.law.initial_state(x0, p, free_value))
        for e in list(self.state)[len(z) :]:
            if e.kind is StateKind.PATH_HEADING:
                assert self.path is not None  # a path heading exists only with a path
                z.append(float(self.path(t=0.0)["heading"]))
            elif e.kind is StateKind.OPEN_LOOP_REFERENCE:
                z.append(x0[self.law.model.coordinates.index(e.target)])
        return np.array(z, dtype=float)


@dataclass
class _Outer:
    """What the desired-motion part adds to the controller: references r, state, rates, path."""

    r: ca.SX
    entries: list = field(default_factory=list)
    z: list = field(default_factory=list)
    z_dot: list = field(default_factory=list)
    p_des: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    heading: ca.Function | None = None
    path: ca.Function | None = None


def _navigation_rates(nav, e_d, e_l, phi_e, v, w, path, body_rates):
    """d/dt of the navigation law's (v, omega) through its explicit arguments (eq 72 differentiated).

    The posture error E is built from symbols whose rates are the error rates, so the law is
    differentiated with stand-in symbols and the chain rule applied with the rates of E (from the
    commanded or the measured body rates) and of the path's (v_d, omega_d).
    """
    v_d, w_d = path["v_d"], path["phi_d_dot"]
    if nav.acceleration == "commanded":
        rates = error_rates(e_d, e_l, phi_e, v, w, v_d, w_d)
    else:
        rates = error_rates(e_d, e_l, phi_e, body_rates[0], body_rates[1], v_d, w_d)
    Es, ss = ca.SX.sym("E", 3), ca.SX.sym("sig", 2)
    vs, ws = navigation_law(Es[0], Es[1], Es[2], ss[0], ss[1], nav.k, nav.law)
    Jd = ca.jacobian(ca.vertcat(vs, ws), ca.vertcat(Es, ss))
    at_E = ca.substitute(Jd, ca.vertcat(Es, ss), ca.vertcat(e_d, e_l, phi_e, v_d, w_d))
    dvw = ca.mtimes(at_E, ca.vertcat(*rates, path["v_d_dot"], path["phi_d_ddot"]))
    return dvw[0], dvw[1]


def _path_outer(design, model, nav, use_nav: bool, t, x, qe, at) -> _Outer:
    """Tracked references from a planar path: the navigational loop (eq 65-72) or open loop (Fig 14)."""
    n, m, s = model.n, model.m, model.symbols
    path_fn = nav.path_function()
    path = path_fn(t=t)
    h, Vb, Wb, solve = rate_map(model, design.tracked, nav.heading)
    out = _Outer(r=ca.SX(0, 1), path=path_fn, heading=ca.Function("heading", [s.q, s.p], [h]))
    phid = ca.SX.sym(PATH_HEADING.name)
    out.entries.append(PATH_HEADING)
    out.z.append(phid)
    out.z_dot.append(path["phi_d_dot"])
    out.p_des = ca.vertcat(path["X_d"], path["Y_d"])
    vw = ca.SX.sym("vw", 2)
    if use_nav:
        e_d, e_l, phi_e = posture_error(qe[0], qe[1], at(h), path["X_d"], path["Y_d"], phid)
        v, w = navigation_law(e_d, e_l, phi_e, path["v_d"], path["phi_d_dot"], nav.k, nav.law)
        if nav.acceleration == "zero":
            vdot = wdot = None
        else:
            vdot, wdot = _navigation_rates(nav, e_d, e_l, phi_e, v, w, path, (at(Vb), at(Wb)))
        pos = [x[model.coordinates.index(c)] for c in design.tracked]  # navigation owns position (after eq 98)
    else:
        v, w = path["v_d"], path["phi_d_dot"]
        vdot, wdot = path["v_d_dot"], path["phi_d_ddot"]
        pos = []
        for c in design.tracked:
            e = StateEntry(StateKind.OPEN_LOOP_REFERENCE, c)
            zc = ca.SX.sym(e.name)
            out.entries.append(e)
            out.z.append(zc)
            pos.append(zc)
    qdT_fun = at(solve(vw[0], vw[1]))
    vel = ca.substitute(qdT_fun, vw, ca.vertcat(v, w))
    if vdot is None or wdot is None:
        acc = ca.SX.zeros(m)
    else:
        acc = ca.mtimes(ca.jacobian(qdT_fun, x[:n]), x[n:]) + ca.mtimes(
            ca.jacobian(qdT_fun, vw), ca.vertcat(vdot, wdot)
        )
        acc = ca.substitute(acc, vw, ca.vertcat(v, w))
    if not use_nav:
        out.z_dot += [vel[j] for j in range(m)]
    out.r = ca.vertcat(*pos, vel, acc, ca.SX.zeros(m))
    return out


def _desired_all(design, model, r, r_free):
    """q_d, q_d_dot, q_d_ddot of every coordinate (free ones at their constant or trajectory values)."""
    n, m = model.n, model.m
    qdes = [ca.SX(design.free_value.get(c, 0.0)) for c in model.coordinates]
    vdes = [ca.SX(0)] * n
    ades = [ca.SX(0)] * n
    for j, c in enumerate(design.tracked):
        i = model.coordinates.index(c)
        qdes[i], vdes[i], ades[i] = r[j], r[m + j], r[2 * m + j]
    if r_free.shape[0]:
        for j, c in enumerate(design.free):
            i = model.coordinates.index(c)
            qdes[i], vdes[i] = r_free[j], r_free[(n - m) + j]
    return qdes, vdes, ades


def build_controller(syn, kind: str = "usmc", navigation: bool | None = None, adaptive_law=None) -> Controller:
    """Assemble the controller of a synthesis result (see module docstring).

    Parameters
    ----------
    syn : Synthesis
    kind : one of :data:`KINDS`
    navigation : bool, optional
        Use the design's navigational loop (default: iff the design has ``[navigation]``);
        False with a path gives the open-loop structure of thesis Figure 14.
    adaptive_law : Law, optional
        The law with the adaptive part (required for ``kind = "adaptive"``).
    """
    if kind not in KINDS:
        raise DesignError(f"unknown controller {kind!r} (choose from {', '.join(KINDS)})")
    kind = ControllerKind(kind)
    design = syn.design
    law = adaptive_law if kind is ControllerKind.ADAPTIVE else syn.law
    if kind is ControllerKind.ADAPTIVE and law is None:
        raise DesignError(f"design {design.name!r} has no [adaptive] table")
    model = law.model
    n, m, ne = model.n, model.m, len(model.eliminated)
    s = model.symbols
    t, x, qe, p = ca.SX.sym("t"), ca.SX.sym("x", 2 * n), ca.SX.sym("qe", ne), ca.SX.sym("p", len(model.parameters))
    nav = _navigation_spec(design)
    use_nav = nav is not None and (nav.enabled if navigation is None else navigation)
    law_nz = law.nz if kind in USMC_KINDS else 0

    def at(ex):
        """A model expression evaluated at the controller's inputs (x, p) instead of the model symbols."""
        return ca.substitute(ca.substitute(ex, ca.vertcat(s.q, s.q_dot), x), s.p, p)

    if nav is not None:
        outer = _path_outer(design, model, nav, use_nav, t, x, qe, at)
    else:
        outer = _Outer(r=reference_function(design.tracked, design.reference)(t))
    r, r_free = outer.r, ca.SX(0, 1)
    if law.free_reference == "trajectory":
        r_free = reference_function(design.free, design.reference)(t)[: 2 * (n - m)]
        r = ca.vertcat(r, r_free)
    z_law = ca.SX.sym("z", law_nz)
    z = ca.vertcat(z_law, *outer.z) if outer.z else z_law
    qdes, vdes, ades = _desired_all(design, model, r, r_free)
    V = den = ca.SX(np.nan)
    if kind in USMC_KINDS:
        out = law.function(x=x, r=r, z=z_law, k=ca.DM(syn.k), p=p)
        u, zdot_law, V, den = out["u"], out["z_dot"], out["V"], out["den"]
        for j in law.state.indices(StateKind.FREE_POSITION):
            qdes[model.coordinates.index(law.state.entries[j].target)] = z_law[j]
        for j in law.state.indices(StateKind.FREE_RATE):
            vdes[model.coordinates.index(law.state.entries[j].target)] = z_law[j]
    elif kind is ControllerKind.LINEAR:
        K = design.linear_K if design.linear_K is not None else syn.K_linearized
        u = -ca.mtimes(ca.DM(K), x - ca.vertcat(*qdes, *vdes))
        zdot_law = ca.SX(0, 1)
    else:
        pfl_kind = "collocated" if kind is ControllerKind.PFL_COLLOCATED else "noncollocated"
        pfl = pfl_expression(model, pfl_kind, ca.vertcat(*qdes), ca.vertcat(*vdes), ca.vertcat(*ades), p)
        u = ca.substitute(pfl, ca.vertcat(s.q, s.q_dot), x)
        zdot_law = ca.SX(0, 1)
    zdot = ca.vertcat(zdot_law, *outer.z_dot) if outer.z_dot else zdot_law
    fn = ca.Function(
        "controller",
        [t, x, qe, z, p],
        [u, zdot, V, den, ca.vertcat(*qdes), outer.p_des, ca.vertcat(*vdes)],
        ["t", "x", "qe", "z", "p"],
        ["u", "z_dot", "V", "den", "q_des", "p_des", "v_des"],
    )
    layout = (law.state if law_nz else StateLayout()) + StateLayout(tuple(outer.entries))
    return Controller(kind, fn, layout, law, nav, outer.heading, outer.path)


def _navigation_spec(design) -> NavigationSpec | None:
    """The design's navigation spec (a raw table in older designs)."""
    nav = design.navigation
    if not nav or isinstance(nav, NavigationSpec):
        return nav or None
    return NavigationSpec.from_table(nav)


#: Relative floor of the solve's denominator against the magnitude of its terms (module docstring).
DEN_RTOL = 1e-6


def term_scale(fn: ca.Function, args: list) -> ca.SX:
    """S(x): the sum of the magnitudes of the terms of ``fn``'s scalar output, as an SX of ``args``.

    Walks the instructions of the SX Function: inputs and constants give their magnitude,
    a +- b gives S(a) + S(b), a b gives S(a) S(b), a / b gives S(a) / |b|, -a, 2a, a^2 and
    |a| follow S(a), any other function f(a) gives |f(a)|.  Hence S >= |output| everywhere,
    with equality when no terms cancel.
    """
    val: dict[int, ca.SX] = {}
    mag: dict[int, ca.SX] = {}
    out = ca.SX(0)
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        ins, outs = fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            v = ca.SX(args[ins[0]])[ins[1]]
            val[outs[0]], mag[outs[0]] = v, ca.fabs(v)
            continue
        if op == ca.OP_OUTPUT:
            out = mag[ins[0]]
            continue
        if op == ca.OP_CONST:
            c = float(fn.instruction_constant(k))
            val[outs[0]], mag[outs[0]] = ca.SX(c), ca.SX(abs(c))
            continue
        a = [val[i] for i in ins]
        sa = [mag[i] for i in ins]
        v = ca.SX.binary(op, a[0], a[1]) if len(a) == 2 else ca.SX.unary(op, a[0])
        if op in (ca.OP_ADD, ca.OP_SUB):
            m = sa[0] + sa[1]
        elif op == ca.OP_MUL:
            m = sa[0] * sa[1]
        elif op == ca.OP_DIV:
            m = sa[0] / ca.fabs(a[1])
        elif op in (ca.OP_NEG, ca.OP_FABS):
            m = sa[0]
        elif op == ca.OP_TWICE:
            m = 2 * sa[0]
        elif op == ca.OP_SQ:
            m = sa[0] * sa[0]
        else:
            m = ca.fabs(v)
        val[outs[0]], mag[outs[0]] = v, m
    return out


def step_function(
    syn,
    dt: float = 0.01,
    kind: str = "usmc",
    navigation: bool | None = None,
    adaptive_law=None,
    den_rtol: float = DEN_RTOL,
    name: str = "usmc_step",
    controller: Controller | None = None,
) -> ca.Function:
    """The sampled controller step (see module docstring); ``controller`` reuses a built one.

    ``den_rtol`` is the relative floor of the singular test |den| <= den_rtol S(x).
    """
    ctrl = controller or build_controller(syn, kind, navigation, adaptive_law)
    kind = ctrl.kind
    f = ctrl.function
    t, x, qe, z, p = (ca.SX.sym(nm, f.size1_in(i)) for i, nm in enumerate(("t", "x", "qe", "z", "p")))
    out = f(t=t, x=x, qe=qe, z=z, p=p)
    u, zdot, den = out["u"], out["z_dot"], out["den"]
    z_next = z + dt * zdot
    finite_in = _all_finite(ca.vertcat(t, x, qe, z, p))
    finite_out = _all_finite(ca.vertcat(u, z_next))
    if kind in USMC_KINDS:
        scale = term_scale(ca.Function("den", [t, x, qe, z, p], [den]), [t, x, qe, z, p])
        singular = ca.fabs(den) <= den_rtol * scale
    else:
        singular = ca.SX(0)
    status = ca.if_else(
        ca.logic_not(finite_in),
        STATUS_NOT_FINITE,
        ca.if_else(singular, STATUS_SINGULAR, ca.if_else(ca.logic_not(finite_out), STATUS_NOT_FINITE, STATUS_OK)),
    )
    ok = status == STATUS_OK
    u_safe = ca.if_else(ok, u, ca.SX.zeros(u.shape[0]))
    nz = z.shape[0]
    z_safe = ca.if_else(ok, z_next, ca.if_else(_all_finite(z), z, ca.SX.zeros(nz))) if nz else z_next
    return ca.Function(
        name, [t, x, qe, z, p], [u_safe, z_safe, status], ["t", "x", "qe", "z", "p"], ["u", "z_next", "status"]
    )


def _all_finite(v: ca.SX) -> ca.SX:
    """1 iff every entry is finite: |x| < inf is false for nan and +-inf.

    (x - x == 0 would be simplified to 1 by CasADi when the expression is built.)
    """
    if v.shape[0] == 0:
        return ca.SX(1)
    out = ca.SX(1)
    for i in range(v.shape[0]):
        out = ca.logic_and(out, ca.fabs(v[i]) < np.inf)
    return out
