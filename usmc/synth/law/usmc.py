"""The underactuated sliding-mode control law (thesis chapter 2, eq 7-9, 37) made systematic.

With tracked coordinates q_T (full desired trajectories) and free coordinates q_F::

    q_r_dot  = q_d_dot - Lambda (q - q_d),          q_r_ddot = q_d_ddot - Lambda (q_dot - q_d_dot),
    s        = q_dot - q_r_dot,                     (eq 8, 9)
    tau      = M q_r_ddot + C q_r_dot + G + Cd q_dot - Kd s,          (eq 37; + Cd q_dot compensates
                                                                       known damping, 0 in the thesis)
    u        = (B^T B)^-1 B^T tau.

Underactuation: tau must lie in range B.  With N(q) spanning the left null space of B
(N^T B = 0), the n - m equations N^T tau = 0 are affine in the free coordinates' desired
accelerations; they are solved for them (cart-pole row 2, eq 46 and 48; Segbot sum of rows,
eq 61, 95, 123).  A free coordinate whose desired acceleration does not appear (rolling wheel
row 3, eq 86) is solved at velocity level instead, and its desired position is integrated as
a controller state; its desired acceleration is then 0 (the thesis) or the exact time
derivative of the velocity-level solution along the model's dynamics (by AD).

Free-coordinate references: ``constant`` (q_F_d fixed, q_F_d_dot = 0, as the thesis's
theta_d = 0), ``integrated`` (q_F_d, q_F_d_dot integrated from the solved acceleration), or
``trajectory`` (q_F_d, q_F_d_dot given as functions of t, e.g. the lean paths of eq 127, and
only the acceleration solved; they are appended to r).

Adaptive term (thesis eq 38-43): with a the estimated parameters and ã = â - a,
V = 1/2 s^T M s + 1/2 ã^T Γ ã and tau = M̂ q_r_ddot + Ĉ q_r_dot + Ĝ - Kd s give
V_dot = s^T Y ã - s^T Kd s + ã^T Γ â_dot with Y = d(M q_r_ddot + C q_r_dot + G)/da (q_r_dot,
q_r_ddot held fixed), so â_dot = -Γ^-1 Y^T s makes V_dot = -s^T Kd s.  This is eq 42's sign
(:data:`LYAPUNOV_SIGN`).  The argument needs q_r_ddot = d/dt q_r_dot; a ``constant`` free
reference breaks it (theta_d_dot = 0 while the solved theta_d_ddot is not 0), and simulation
of the cart-pole (``tests/test_adaptive.py``) finds eq 42's sign unstable there and the
reversed sign bounded, so the sign is a design choice (``[adaptive] sign``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from usmc.errors import DesignError
from usmc.models.model import Model
from usmc.synth.law.adaptive import LYAPUNOV_SIGN, AdaptiveOptions, adaptation_rates, estimate_symbols, regressor
from usmc.synth.law.gain_vector import pack_gains, unpack_gains
from usmc.synth.law.state import StateEntry, StateKind, StateLayout
from usmc.synth.law.underactuation import (
    DENOMINATOR_MAX_FREE,
    Level,
    Underactuation,
    left_null_space,
    solve_levels,
    solve_unknowns,
)
from usmc.synth.motion.trajectory import ORDER

__all__ = ["LYAPUNOV_SIGN", "Law", "Underactuation", "build_law", "left_null_space", "pack_gains", "unpack_gains"]


@dataclass(frozen=True)
class Law:
    """A built control law.

    ``function(x, r, z, k, p) -> (u, tau, z_dot, s, V, den, w)`` where x = (q, q_dot), r the
    tracked references (4m: q_d, q_d_dot, q_d_ddot, q_d_dddot; then, for ``trajectory`` free
    references, the free coordinates' q_d and q_d_dot: ``nr`` entries), z the controller state
    (``state``), k the gains (:class:`usmc.synth.law.gain_vector.Gains` packing, n + n^2), p the
    controller's parameter vector; u the inputs, tau the generalised forces, s the sliding vector,
    V = 1/2 s^T M s, den the solve's denominator (1 where not monitored), w the solved free
    desired values.
    """

    model: Model = field(repr=False)
    tracked: tuple
    free: tuple
    free_reference: str
    free_acceleration: str
    state: StateLayout
    underactuation: Underactuation
    function: ca.Function = field(repr=False)
    adaptive: tuple = ()
    regressor: ca.Function | None = field(default=None, repr=False)
    nr: int = 0

    @property
    def z_names(self) -> list[str]:
        return self.state.names

    @property
    def nz(self) -> int:
        return len(self.state)

    def initial_state(self, x0: np.ndarray, p: np.ndarray, free_value: dict | None = None) -> np.ndarray:
        """Controller state at start: integrated references at the plant's initial values (or the
        design's constant free values), adaptive estimates at the controller's belief."""
        model = self.model
        values = []
        for e in self.state:
            if e.kind is StateKind.FREE_POSITION:
                values.append((free_value or {}).get(e.target, x0[model.coordinates.index(e.target)]))
            elif e.kind is StateKind.FREE_RATE:
                values.append(x0[model.n + model.coordinates.index(e.target)])
            else:
                values.append(p[model.parameters.index(e.target)])
        return np.array(values, dtype=float)


@dataclass(frozen=True)
class _Frame:
    """The symbols of one law build: state, references, gains, free unknowns."""

    model: Model
    tracked: tuple
    free: tuple
    r: ca.SX
    k: ca.SX
    Fp: ca.SX
    Fv: ca.SX
    Fa: ca.SX

    @property
    def n(self) -> int:
        return self.model.n

    @property
    def m(self) -> int:
        return self.model.m

    def desired(self, pos_free, vel_free, acc_free):
        """q_d, q_d_dot, q_d_ddot of every coordinate: tracked from r, free from the arguments."""
        n, m, r, coords = self.n, self.m, self.r, self.model.coordinates
        qdes, vdes, ades = [ca.SX(0)] * n, [ca.SX(0)] * n, [ca.SX(0)] * n
        for j, c in enumerate(self.tracked):
            i = coords.index(c)
            qdes[i], vdes[i], ades[i] = r[j], r[m + j], r[2 * m + j]
        for j, c in enumerate(self.free):
            i = coords.index(c)
            qdes[i], vdes[i], ades[i] = pos_free[j], vel_free[j], acc_free[j]
        return ca.vertcat(*qdes), ca.vertcat(*vdes), ca.vertcat(*ades)

    def terms(self, plant, qdes, vdes, ades):
        """q_r_dot, q_r_ddot, s and tau of eq 8, 9, 37 (+ Cd q_dot compensating known damping)."""
        s = self.model.symbols
        lam, Kd = unpack_gains(self.k, self.n)
        M, C, G, Cd = plant["M"], plant["C"], plant["G"], plant["Cd"]
        qr_dot = vdes - lam * (s.q - qdes)
        qr_ddot = ades - lam * (s.q_dot - vdes)
        sv = s.q_dot - qr_dot
        tau = ca.mtimes(M, qr_ddot) + ca.mtimes(C, qr_dot) + G + ca.mtimes(Cd, s.q_dot) - ca.mtimes(Kd, sv)
        return qr_dot, qr_ddot, sv, tau


def _plant_terms(model, pa: ca.SX | None) -> dict:
    """M, C, G, Cd, B of the model, with the estimates in place of the estimated parameters."""
    d = model.dynamics
    terms = {"M": d.M, "C": d.C, "G": d.G, "Cd": d.Cd, "B": d.B}
    if pa is None:
        return terms
    return {key: ca.substitute(v, model.symbols.p, pa) for key, v in terms.items()}


def _levels(frame: _Frame, N: ca.SX, rows: list, p0) -> dict:
    """Which free coordinates enter N^T tau = 0 at acceleration and which at velocity level.

    Probed with a diagonal Kd: a free coordinate reached only through off-diagonal gains (a
    decoupled system) would make the solve a property of the tuning, not of the plant.
    """
    model, n = frame.model, frame.n
    s = model.symbols
    qdes, vdes, ades = frame.desired(frame.Fp, frame.Fv, frame.Fa)
    _, _, _, tau = frame.terms(_plant_terms(model, None), qdes, vdes, ades)
    nt = ca.mtimes(N.T, tau)
    off = [n + i * n + j for i in range(n) for j in range(n) if i != j]
    if off:
        nt = ca.substitute(nt, ca.vertcat(*[frame.k[i] for i in off]), ca.SX.zeros(len(off)))
    probe = [s.q, s.q_dot, frame.r, frame.k, frame.Fp, frame.Fv, frame.Fa, s.p]
    unknowns = {"Fa": frame.Fa, "Fv": frame.Fv}
    return solve_levels(nt, frame.free, unknowns, probe, 7, p0, rows)


@dataclass
class _FreeDesired:
    """Desired values of the free coordinates, the controller state they need and the unknowns w."""

    layout: list = field(default_factory=list)
    z_parts: list = field(default_factory=list)
    pos: list = field(default_factory=list)
    vel: list = field(default_factory=list)
    acc: list = field(default_factory=list)
    w: list = field(default_factory=list)


def _free_desired(frame: _Frame, levels: dict, free_reference: str, free_value: dict) -> _FreeDesired:
    """Constant, integrated (controller state) or trajectory references of the free coordinates."""
    n, m, r = frame.n, frame.m, frame.r
    out = _FreeDesired()
    integrated = free_reference == "integrated"
    for j, c in enumerate(frame.free):
        const = ca.SX(free_value.get(c, 0.0))
        if free_reference == "trajectory":
            if levels[c] != Level.ACCELERATION:
                raise DesignError(f"free_reference = 'trajectory' needs {c!r} at acceleration level")
            out.pos.append(r[ORDER * m + j])
            out.vel.append(r[ORDER * m + (n - m) + j])
            out.acc.append(frame.Fa[j])
            out.w.append(frame.Fa[j])
            continue
        if integrated:
            e_pos = StateEntry(StateKind.FREE_POSITION, c)
            zp = ca.SX.sym(e_pos.name)
            out.layout.append(e_pos)
            out.z_parts.append(zp)
            out.pos.append(zp)
        else:
            out.pos.append(const)
        if levels[c] == Level.ACCELERATION:
            if integrated:
                e_vel = StateEntry(StateKind.FREE_RATE, c)
                zv = ca.SX.sym(e_vel.name)
                out.layout.append(e_vel)
                out.z_parts.append(zv)
                out.vel.append(zv)
            else:
                out.vel.append(ca.SX(0))
            out.w.append(frame.Fa[j])
        else:
            out.vel.append(frame.Fv[j])
            out.w.append(frame.Fv[j])
        out.acc.append(frame.Fa[j])  # velocity level: 0 or exact, substituted later
    return out


@dataclass(frozen=True)
class _Solved:
    """The law's generalised force and sliding vector with the free unknowns w solved."""

    tau: ca.SX
    w: ca.SX
    w_sol: ca.SX


def _exact_free_acceleration(
    frame: _Frame, plant: dict, solved: _Solved, y: ca.SX, z: ca.SX, layout
) -> tuple[ca.SX, ca.SX]:
    """Desired accelerations y of velocity-level free coordinates as d/dt of their solution.

    d/dt w_sol = dw/dx x_dot + dw/dr r_dot + dw/dz z_dot with x_dot from the model's dynamics
    under the control being computed, which itself depends on y: the equation is affine in
    y and solved exactly.  Returns the solution and the Jacobian of the solve (singular where
    its determinant vanishes: the rolling wheel at rest).
    """
    s, m, r = frame.model.symbols, frame.m, frame.r
    M, C, G, Cd, B = (plant[k] for k in ("M", "C", "G", "Cd", "B"))
    q, qd = s.q, s.q_dot
    tau_y = ca.substitute(solved.tau, solved.w, solved.w_sol)
    u_y = ca.solve(ca.mtimes(B.T, B), ca.mtimes(B.T, tau_y))
    qdd = ca.solve(M, ca.mtimes(B, u_y) - ca.mtimes(C, qd) - G - ca.mtimes(Cd, qd))
    if ca.depends_on(solved.w_sol, r[3 * m :]):
        raise DesignError("exact free acceleration needs the fourth derivative of the reference")
    r_dot = ca.vertcat(r[m:], ca.SX.zeros(m))
    positions = StateLayout(tuple(layout)).indices(StateKind.FREE_POSITION)
    zd = ca.vertcat(*[solved.w_sol[j] for j in range(len(positions))]) if positions else ca.SX(0, 1)
    x = ca.vertcat(q, qd)
    w_sol = solved.w_sol
    E = ca.mtimes(ca.jacobian(w_sol, x), ca.vertcat(qd, qdd)) + ca.mtimes(ca.jacobian(w_sol, r), r_dot)
    if z.shape[0]:
        E = E + ca.mtimes(ca.jacobian(w_sol, z[: zd.shape[0]]), zd)
    Jy = ca.jacobian(E - y, y)
    return -ca.solve(Jy, ca.substitute(E - y, y, ca.SX.zeros(y.shape[0]))), Jy


def _reference_rates(frame: _Frame, levels: dict, free_reference: str, desired: _FreeDesired, w_final) -> list:
    """z_dot of the integrated free references: (q_F_d_dot, solved acceleration) or the solved rate."""
    if free_reference != "integrated":
        return []
    zdot = []
    for j, c in enumerate(frame.free):
        if levels[c] == Level.ACCELERATION:
            zdot += [desired.vel[j], w_final[j]]
        else:
            zdot.append(w_final[j])
    return zdot


def build_law(
    model,
    tracked,
    free,
    free_reference="constant",
    free_value=None,
    free_acceleration="zero",
    adaptive: tuple = (),
    gamma: tuple = (),
    lower=None,
    upper=None,
    adaptive_sign: float = LYAPUNOV_SIGN,
    p0=None,
) -> Law:
    """Build the USMC law for a model (see module docstring).

    Parameters
    ----------
    model : Model
    tracked, free : sequences of coordinate names (m and n - m)
    free_reference : "constant" | "integrated" | "trajectory"
    free_value : dict, optional
        Constant references of free coordinates (default 0).
    free_acceleration : "zero" | "exact"
        Desired acceleration of velocity-level free coordinates.
    adaptive, gamma, lower, upper : adaptive parameter names, gains Γ (diagonal) and bounds.
    adaptive_sign : float
        s_a in â_dot = s_a Γ^-1 Y^T s; -1 is the Lyapunov (eq 42) sign.
    p0 : array, optional
        Parameter values used to decide structure (solve level, null space); defaults.

    Raises
    ------
    DesignError
        Naming the coordinate when a free coordinate cannot satisfy N^T tau = 0, or the
        parameter when the law is not linear in an adaptive parameter.
    """
    s = model.symbols
    n, m = model.n, model.m
    p0 = model.p_vector() if p0 is None else np.asarray(p0, float)
    free_reference, free_acceleration = str(free_reference), str(free_acceleration)
    nr = ORDER * m + (2 * (n - m) if free_reference == "trajectory" else 0)
    frame = _Frame(
        model, tuple(tracked), tuple(free), ca.SX.sym("r", nr), ca.SX.sym("k", n + n * n),
        ca.SX.sym("Fp", n - m), ca.SX.sym("Fv", n - m), ca.SX.sym("Fa", n - m),
    )  # fmt: skip
    N, rows = left_null_space(model, p0)
    levels = _levels(frame, N, rows, p0)
    kinds = set(levels.values())
    if free_acceleration == "exact" and kinds == {Level.ACCELERATION, Level.VELOCITY}:
        raise DesignError("free_acceleration = 'exact' needs every free coordinate at velocity level")

    desired = _free_desired(frame, levels, free_reference, dict(free_value or {}))
    options = AdaptiveOptions(tuple(adaptive), tuple(gamma), lower, upper, adaptive_sign)
    a_syms, pa = estimate_symbols(model, options)
    layout = list(desired.layout) + [StateEntry(StateKind.ESTIMATE, name) for name in options.parameters]
    z = ca.vertcat(*desired.z_parts, *a_syms) if layout else ca.SX(0, 1)
    w = ca.vertcat(*desired.w)
    plant = _plant_terms(model, pa if adaptive else None)
    Ns = ca.substitute(N, s.p, pa) if adaptive else N
    qdes, vdes, ades = frame.desired(ca.vertcat(*desired.pos), ca.vertcat(*desired.vel), ca.vertcat(*desired.acc))
    qr_dot, qr_ddot, sv, tau = frame.terms(plant, qdes, vdes, ades)
    vel_level_acc = ca.vertcat(*[frame.Fa[j] for j, c in enumerate(free) if levels[c] == Level.VELOCITY])
    nt = ca.mtimes(Ns.T, tau)
    if vel_level_acc.shape[0]:
        # Velocity-level coordinates' accelerations do not enter N^T tau (that is what the level means).
        nt = ca.substitute(nt, vel_level_acc, ca.SX.zeros(vel_level_acc.shape[0]))
    w_sol, den = solve_unknowns(nt, w)
    subs_w = lambda ex: ca.substitute(ex, w, w_sol)

    if vel_level_acc.shape[0]:
        if free_acceleration == "zero":
            acc_sol = ca.SX.zeros(vel_level_acc.shape[0])
        else:
            acc_sol, Jy = _exact_free_acceleration(frame, plant, _Solved(tau, w, w_sol), vel_level_acc, z, layout)
            if den is not None and Jy.shape[0] <= DENOMINATOR_MAX_FREE:
                den = den * ca.det(Jy)  # both solves are singular where this vanishes
        fix_acc = lambda ex: ca.substitute(ex, vel_level_acc, acc_sol)
    else:
        fix_acc = lambda ex: ex
    tau, sv = fix_acc(subs_w(tau)), fix_acc(subs_w(sv))
    qr_dot_f, qr_ddot_f = fix_acc(subs_w(qr_dot)), fix_acc(subs_w(qr_ddot))
    w_final = fix_acc(w_sol)
    B, M = plant["B"], plant["M"]
    u = ca.solve(ca.mtimes(B.T, B), ca.mtimes(B.T, tau))
    V = 0.5 * ca.mtimes([sv.T, M, sv])

    rates = _reference_rates(frame, levels, free_reference, desired, w_final)
    Y_fn = None
    if adaptive:
        Y_fn, Y, qrd_s, qrdd_s = regressor(model, options)
        Yv = ca.substitute(ca.substitute(Y, ca.vertcat(qrd_s, qrdd_s), ca.vertcat(qr_dot_f, qr_ddot_f)), s.p, pa)
        rates += adaptation_rates(Yv, sv, a_syms, options)
    zdot = ca.vertcat(*rates) if rates else ca.SX(0, 1)
    fn = ca.Function(
        "usmc",
        [ca.vertcat(s.q, s.q_dot), frame.r, z, frame.k, s.p],
        [u, tau, zdot, sv, V, den if den is not None else ca.SX(1), w_final],
        ["x", "r", "z", "k", "p"],
        ["u", "tau", "z_dot", "s", "V", "den", "w"],
    )
    und = Underactuation(N=N, rows=rows, levels=levels, denominator=den)
    return Law(
        model, tuple(tracked), tuple(free), free_reference, free_acceleration, StateLayout(tuple(layout)), und, fn,
        tuple(adaptive), Y_fn, nr,
    )  # fmt: skip
