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
* status 0 ok, 1 the underactuation solve is singular (|den| < den_tol), 2 a non-finite
  input or output.  When status != 0, u = 0 and z_next = z (or 0 if z is not finite), so
  the outputs stay finite.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from usmc.errors import DesignError
from usmc.synth.law.baselines import pfl_expression
from usmc.synth.motion.navigation import NavigationSpec, error_rates, navigation_law, posture_error, rate_map
from usmc.synth.motion.trajectory import reference_function

STATUS_OK, STATUS_SINGULAR, STATUS_NOT_FINITE = 0, 1, 2
KINDS = ("usmc", "linear", "pfl-collocated", "pfl-noncollocated", "adaptive")


@dataclass(frozen=True)
class Controller:
    """A controller of a design, as a CasADi Function plus its state layout.

    Attributes
    ----------
    kind : str
    function : casadi.Function
        ``controller(t, x, qe, z, p) -> (u, z_dot, V, den, q_des, p_des)``; V is 1/2 s^T M s
        (nan for baselines), q_des the desired positions of every coordinate, p_des the
        desired planar position (empty without a path).
    z_names : list of str
    navigation : NavigationSpec or None
    """

    kind: str
    function: ca.Function = field(repr=False)
    z_names: list
    law: object = field(repr=False)
    navigation: NavigationSpec | None = None
    heading: ca.Function | None = field(default=None, repr=False)
    path: ca.Function | None = field(default=None, repr=False)

    def initial_state(self, x0, p, free_value=None) -> np.ndarray:
        """z at t = 0: the law's state, then the path heading and open-loop integrated references."""
        z = []
        if self.kind in ("usmc", "adaptive"):
            z = list(self.law.initial_state(x0, p, free_value))
        for name in self.z_names[len(z) :]:
            if name == "nav:phi_d":
                z.append(float(self.path(0.0)[6]))
            elif name.startswith("ref:"):
                z.append(x0[self.law.model.coordinates.index(name[4:])])
        return np.array(z, dtype=float)


def build_controller(syn, kind: str = "usmc", navigation: bool | None = None, adaptive_law=None) -> Controller:
    """Assemble the controller of a synthesis result (see module docstring).

    Parameters
    ----------
    syn : SynthesisResult
    kind : one of :data:`KINDS`
    navigation : bool, optional
        Use the design's navigational loop (default: iff the design has ``[navigation]``);
        False with a path gives the open-loop structure of thesis Figure 14.
    adaptive_law : Law, optional
        The law with the adaptive part (required for ``kind = "adaptive"``).
    """
    if kind not in KINDS:
        raise DesignError(f"unknown controller {kind!r} (choose from {', '.join(KINDS)})")
    design = syn.design
    law = adaptive_law if kind == "adaptive" else syn.law
    if kind == "adaptive" and law is None:
        raise DesignError(f"design {design.name!r} has no [adaptive] table")
    model = law.model
    n, m, ne = model.n, model.m, len(model.eliminated)
    s = model.symbols
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 2 * n)
    qe = ca.SX.sym("qe", ne)
    p = ca.SX.sym("p", len(model.parameters))
    nav = NavigationSpec.from_table(design.navigation) if design.navigation else None
    use_nav = nav is not None and (nav.enabled if navigation is None else navigation)
    iT = [model.coordinates.index(c) for c in design.tracked]
    law_nz = law.nz if kind in ("usmc", "adaptive") else 0
    z_names = list(law.z_names) if law_nz else []
    extra_z, extra_dot = [], []
    p_des = ca.SX(0, 1)
    heading_fn = path_fn = None
    # Model expressions evaluated at the controller's inputs (x, p) rather than the model symbols.
    at = lambda ex: ca.substitute(ca.substitute(ex, ca.vertcat(s.q, s.q_dot), x), s.p, p)
    if nav is not None:
        path_fn = nav.path_function()
        Xd, Yd, v_d, w_d, vd_dot, wd_dot, _ = path_fn(t)
        h, Vb, Wb, solve = rate_map(model, design.tracked, nav.heading)
        heading_fn = ca.Function("heading", [s.q, s.p], [h])
        phid = ca.SX.sym("nav:phi_d")
        z_names.append("nav:phi_d")
        extra_z.append(phid)
        extra_dot.append(w_d)
        p_des = ca.vertcat(Xd, Yd)
        vw = ca.SX.sym("vw", 2)
        qdT = solve(vw[0], vw[1])
        if use_nav:
            e_d, e_l, phi_e = posture_error(qe[0], qe[1], at(h), Xd, Yd, phid)
            v, w = navigation_law(e_d, e_l, phi_e, v_d, w_d, nav.k, nav.law)
            if nav.acceleration == "zero":
                vdot = wdot = None
            else:
                if nav.acceleration == "commanded":
                    rates = error_rates(e_d, e_l, phi_e, v, w, v_d, w_d)
                else:
                    rates = error_rates(e_d, e_l, phi_e, at(Vb), at(Wb), v_d, w_d)
                E = ca.vertcat(e_d, e_l, phi_e)
                sig = ca.vertcat(v_d, w_d)
                sig_dot = ca.vertcat(vd_dot, wd_dot)
                # d/dt of the law through its explicit arguments; E is built from symbols whose
                # rates are the error rates, so differentiate with stand-in symbols.
                Es, ss = ca.SX.sym("E", 3), ca.SX.sym("sig", 2)
                vs, ws = navigation_law(Es[0], Es[1], Es[2], ss[0], ss[1], nav.k, nav.law)
                law_vw = ca.vertcat(vs, ws)
                Jd = ca.jacobian(law_vw, ca.vertcat(Es, ss))
                dvw = ca.mtimes(ca.substitute(Jd, ca.vertcat(Es, ss), ca.vertcat(E, sig)), ca.vertcat(*rates, sig_dot))
                vdot, wdot = dvw[0], dvw[1]
            pos = [x[i] for i in iT]  # the navigation owns position: q_T,d = q_T (thesis after eq 98)
        else:
            v, w = v_d, w_d
            vdot, wdot = vd_dot, wd_dot
            pos = []
            for c in design.tracked:
                zc = ca.SX.sym(f"ref:{c}")
                z_names.append(f"ref:{c}")
                extra_z.append(zc)
                pos.append(zc)
        qdT_fun = at(qdT)
        vel = ca.substitute(qdT_fun, vw, ca.vertcat(v, w))
        if vdot is None:
            acc = ca.SX.zeros(m)
        else:
            J_q = ca.jacobian(qdT_fun, x[:n])
            J_vw = ca.jacobian(qdT_fun, vw)
            acc = ca.mtimes(J_q, x[n:]) + ca.mtimes(J_vw, ca.vertcat(vdot, wdot))
            acc = ca.substitute(acc, vw, ca.vertcat(v, w))
        if not use_nav:
            extra_dot += [vel[j] for j in range(m)]
        r = ca.vertcat(*pos, vel, acc, ca.SX.zeros(m))
    else:
        r = reference_function(design.tracked, design.reference)(t)
    r_free = ca.SX(0, 1)
    if law.free_reference == "trajectory":
        rf = reference_function(design.free, design.reference)(t)
        r_free = rf[: 2 * (n - m)]
        r = ca.vertcat(r, r_free)
    z_law = ca.SX.sym("z", law_nz)
    z = ca.vertcat(z_law, *extra_z) if extra_z else z_law
    qdes = [ca.SX(design.free_value.get(c, 0.0)) for c in model.coordinates]
    vdes = [ca.SX(0)] * n
    ades = [ca.SX(0)] * n
    for j, i in enumerate(iT):
        qdes[i], vdes[i], ades[i] = r[j], r[m + j], r[2 * m + j]
    if r_free.shape[0]:
        for j, c in enumerate(design.free):
            i = model.coordinates.index(c)
            qdes[i], vdes[i] = r_free[j], r_free[(n - m) + j]
    qdes, vdes, ades = ca.vertcat(*qdes), ca.vertcat(*vdes), ca.vertcat(*ades)
    V = den = ca.SX(np.nan)
    if kind in ("usmc", "adaptive"):
        u, _, zdot_law, _, V, den, _ = law.function(x, r, z_law, ca.DM(syn.k), p)
        for j, name in enumerate(law.z_names):
            if name.startswith("qd:"):
                qdes[model.coordinates.index(name[3:])] = z_law[j]
    elif kind == "linear":
        K = design.linear_K if design.linear_K is not None else syn.K_linearized
        u = -ca.mtimes(ca.DM(K), x - ca.vertcat(qdes, vdes))
        zdot_law = ca.SX(0, 1)
    else:
        pfl = pfl_expression(model, "collocated" if kind == "pfl-collocated" else "noncollocated", qdes, vdes, ades, p)
        u = ca.substitute(pfl, ca.vertcat(s.q, s.q_dot), x)
        zdot_law = ca.SX(0, 1)
    zdot = ca.vertcat(zdot_law, *extra_dot) if extra_dot else zdot_law
    fn = ca.Function(
        "controller",
        [t, x, qe, z, p],
        [u, zdot, V, den, qdes, p_des],
        ["t", "x", "qe", "z", "p"],
        ["u", "z_dot", "V", "den", "q_des", "p_des"],
    )
    return Controller(kind, fn, z_names, law, nav if nav is not None else None, heading_fn, path_fn)


def step_function(
    syn,
    dt: float = 0.01,
    kind: str = "usmc",
    navigation: bool | None = None,
    adaptive_law=None,
    den_tol: float = 1e-9,
    name: str = "usmc_step",
) -> ca.Function:
    """The sampled controller step (see module docstring)."""
    ctrl = build_controller(syn, kind, navigation, adaptive_law)
    f = ctrl.function
    t, x, qe, z, p = (ca.SX.sym(nm, f.size1_in(i)) for i, nm in enumerate(("t", "x", "qe", "z", "p")))
    u, zdot, _, den, _, _ = f(t, x, qe, z, p)
    z_next = z + dt * zdot
    finite_in = _all_finite(ca.vertcat(t, x, qe, z, p))
    finite_out = _all_finite(ca.vertcat(u, z_next))
    singular = ca.fabs(den) < den_tol if kind in ("usmc", "adaptive") else ca.SX(0)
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
