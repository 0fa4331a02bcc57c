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
from usmc.synth.motion.trajectory import ORDER

#: Sign s_a of the adaptation law â_dot = s_a Γ^-1 Y^T s derived from the Lyapunov function (eq 42).
LYAPUNOV_SIGN = -1.0


@dataclass(frozen=True)
class Underactuation:
    """How the law was made to respect the input map.

    Attributes
    ----------
    N : casadi.SX
        n x (n - m) basis of the left null space of B (N^T B = 0).
    rows : list of str
        The solved equations N^T tau = 0 in words, e.g. ``"1*tau[theta] = 0"``.
    levels : dict coordinate -> "acceleration" | "velocity"
    denominator : casadi.SX
        det of d(N^T tau)/d(unknowns); the solve is singular where it vanishes.
    """

    N: ca.SX = field(repr=False)
    rows: list
    levels: dict
    denominator: ca.SX = field(repr=False)


@dataclass(frozen=True)
class Law:
    """A built control law.

    ``function(x, r, z, k, p) -> (u, tau, z_dot, s, V, den, w)`` where x = (q, q_dot), r the
    tracked references (4m: q_d, q_d_dot, q_d_ddot, q_d_dddot; then, for ``trajectory`` free
    references, the free coordinates' q_d and q_d_dot: ``nr`` entries), z the controller state
    (``z_names``), k the gains (Lambda diagonal then Kd row-major, n + n^2), p the controller's
    parameter vector; u the inputs, tau the generalised forces, s the sliding vector, V = 1/2
    s^T M s, den the solve's denominator, w the solved free desired values.
    """

    model: object = field(repr=False)
    tracked: tuple
    free: tuple
    free_reference: str
    free_acceleration: str
    z_names: list
    underactuation: Underactuation
    function: ca.Function = field(repr=False)
    adaptive: tuple = ()
    regressor: ca.Function | None = field(default=None, repr=False)
    nr: int = 0

    @property
    def nz(self) -> int:
        return len(self.z_names)

    def initial_state(self, x0: np.ndarray, p: np.ndarray, free_value: dict | None = None) -> np.ndarray:
        """Controller state at start: integrated references at the plant's initial values,
        adaptive estimates at the controller's belief."""
        model = self.model
        values = []
        for name in self.z_names:
            kind, coord = name.split(":", 1)
            if kind == "qd":
                values.append((free_value or {}).get(coord, x0[model.coordinates.index(coord)]))
            elif kind == "qd_dot":
                values.append(x0[model.n + model.coordinates.index(coord)])
            else:
                values.append(p[model.parameters.index(coord)])
        return np.array(values, dtype=float)


def pack_gains(Lambda, Kd) -> np.ndarray:
    """k = (diag Lambda, Kd row-major)."""
    Lambda = np.asarray(Lambda, float).ravel()
    Kd = np.asarray(Kd, float)
    return np.r_[Lambda, Kd.ravel()]


def unpack_gains(k, n):
    """Inverse of :func:`pack_gains` (works on numpy arrays and CasADi symbols)."""
    if isinstance(k, (ca.SX, ca.MX)):
        return k[:n], ca.reshape(k[n:], n, n).T
    k = np.asarray(k, float).ravel()
    return k[:n], k[n:].reshape(n, n)


def left_null_space(B: ca.SX, model, p0: np.ndarray) -> tuple[ca.SX, list]:
    """N (n x (n-m)) with N^T B = 0, from the best-conditioned m x m block of B.

    Rows a with B_a invertible (chosen at q = 0, default parameters): N^T = [-B_u B_a^-1, I]
    arranged in the original row order, so each row of N^T is "unactuated row + combination
    of actuated rows" (cart-pole: row 2; Segbot: rows 1 + 2 + N row 3, scaled).
    """
    n, m = B.shape
    fB = ca.Function("B", [model.symbols.q, model.symbols.p], [B])
    B0 = np.array(fB(np.zeros(n), p0), dtype=float)
    from itertools import combinations

    best, best_cond = None, np.inf
    for rows in combinations(range(n), m):
        sub = B0[list(rows)]
        if abs(np.linalg.det(sub)) > 1e-12:
            c = np.linalg.cond(sub)
            if c < best_cond:
                best, best_cond = rows, c
    if best is None:
        raise DesignError(f"model {model.name!r}: the input map B does not have full column rank at q = 0")
    a = list(best)
    u_rows = [i for i in range(n) if i not in a]
    Ba = B[a, :]
    Bu = B[u_rows, :]
    X = -ca.mtimes(Bu, ca.inv(Ba)) if m else ca.SX(len(u_rows), 0)
    NT = ca.SX(n - m, n)
    for j, i in enumerate(u_rows):
        NT[j, i] = 1
        for col, ia in enumerate(a):
            NT[j, ia] = X[j, col]
    words = []
    fN = ca.Function("NT", [model.symbols.q, model.symbols.p], [NT])
    N0 = np.array(fN(np.zeros(n), p0), dtype=float)
    for j in range(n - m):
        terms = [f"{N0[j, i]:.6g}*tau[{model.coordinates[i]}]" for i in range(n) if abs(N0[j, i]) > 1e-14]
        words.append(" + ".join(terms) + " = 0")
    return NT.T, words


def _nonzero_at_samples(expr: ca.SX, inputs: list, sizes: list, p_index: int, p0, count=12, seed=3) -> bool:
    f = ca.Function("nz", inputs, [expr])
    rng = np.random.default_rng(seed)
    for _ in range(count):
        args = [rng.uniform(-1.2, 1.2, s) for s in sizes]
        args[p_index] = p0
        if np.max(np.abs(np.array(f(*args)))) > 1e-12:
            return True
    return False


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
    free_reference : "constant" | "integrated"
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
    d = model.dynamics
    n, m = model.n, model.m
    p0 = model.p_vector() if p0 is None else np.asarray(p0, float)
    free_value = dict(free_value or {})
    q, qd, p = s.q, s.q_dot, s.p
    iT = [model.coordinates.index(c) for c in tracked]
    iF = [model.coordinates.index(c) for c in free]
    if free_reference == "trajectory":
        r = ca.SX.sym("r", ORDER * m + 2 * (n - m))
    else:
        r = ca.SX.sym("r", ORDER * m)
    k = ca.SX.sym("k", n + n * n)
    lam, Kd = unpack_gains(k, n)
    Fp, Fv, Fa = ca.SX.sym("Fp", n - m), ca.SX.sym("Fv", n - m), ca.SX.sym("Fa", n - m)

    def desired(pos_free, vel_free, acc_free):
        qdes, vdes, ades = [ca.SX(0)] * n, [ca.SX(0)] * n, [ca.SX(0)] * n
        for j, i in enumerate(iT):
            qdes[i], vdes[i], ades[i] = r[j], r[m + j], r[2 * m + j]
        for j, i in enumerate(iF):
            qdes[i], vdes[i], ades[i] = pos_free[j], vel_free[j], acc_free[j]
        return ca.vertcat(*qdes), ca.vertcat(*vdes), ca.vertcat(*ades)

    def law_terms(M, C, G, Cd, qdes, vdes, ades):
        qr_dot = vdes - lam * (q - qdes)
        qr_ddot = ades - lam * (qd - vdes)
        sv = qd - qr_dot
        tau = ca.mtimes(M, qr_ddot) + ca.mtimes(C, qr_dot) + G + ca.mtimes(Cd, qd) - ca.mtimes(Kd, sv)
        return qr_dot, qr_ddot, sv, tau

    N, rows = left_null_space(d.B, model, p0)
    # --- structure: which free coordinates appear at acceleration / velocity level
    qdes, vdes, ades = desired(Fp, Fv, Fa)
    _, _, _, tau_sym = law_terms(d.M, d.C, d.G, d.Cd, qdes, vdes, ades)
    # Probe with a diagonal Kd: a free coordinate reached only through off-diagonal gains
    # (a decoupled system) would make the solve a property of the tuning, not of the plant.
    off = [n + i * n + j for i in range(n) for j in range(n) if i != j]
    nt = (
        ca.substitute(ca.mtimes(N.T, tau_sym), ca.vertcat(*[k[i] for i in off]), ca.SX.zeros(len(off)))
        if off
        else ca.mtimes(N.T, tau_sym)
    )
    probe_in = [q, qd, r, k, Fp, Fv, Fa, p]
    sizes = [n, n, r.shape[0], n + n * n, n - m, n - m, n - m, p.shape[0]]
    levels = {}
    for j, c in enumerate(free):
        if _nonzero_at_samples(ca.jacobian(nt, Fa[j]), probe_in, sizes, 7, p0):
            levels[c] = "acceleration"
        elif _nonzero_at_samples(ca.jacobian(nt, Fv[j]), probe_in, sizes, 7, p0):
            levels[c] = "velocity"
        else:
            raise DesignError(
                f"free coordinate {c!r} cannot satisfy N^T tau = 0: neither its desired acceleration nor its "
                f"desired rate appears in the unactuated rows ({'; '.join(rows)}); choose another free coordinate"
            )
    if (
        free_acceleration == "exact"
        and any(v == "acceleration" for v in levels.values())
        and any(v == "velocity" for v in levels.values())
    ):
        raise DesignError("free_acceleration = 'exact' needs every free coordinate at velocity level")

    # --- controller state and the unknowns w
    z_names, z_parts = [], []
    pos, vel, acc, w = [], [], [], []
    for j, c in enumerate(free):
        const = ca.SX(free_value.get(c, 0.0))
        integrated = free_reference == "integrated"
        if free_reference == "trajectory":
            if levels[c] != "acceleration":
                raise DesignError(f"free_reference = 'trajectory' needs {c!r} at acceleration level")
            pos.append(r[ORDER * m + j])
            vel.append(r[ORDER * m + (n - m) + j])
            acc.append(Fa[j])
            w.append(Fa[j])
            continue
        if levels[c] == "acceleration":
            if integrated:
                zp, zv = ca.SX.sym(f"qd:{c}"), ca.SX.sym(f"qd_dot:{c}")
                z_names += [f"qd:{c}", f"qd_dot:{c}"]
                z_parts += [zp, zv]
                pos.append(zp)
                vel.append(zv)
            else:
                pos.append(const)
                vel.append(ca.SX(0))
            acc.append(Fa[j])
            w.append(Fa[j])
        else:
            if integrated:
                zp = ca.SX.sym(f"qd:{c}")
                z_names.append(f"qd:{c}")
                z_parts.append(zp)
                pos.append(zp)
            else:
                pos.append(const)
            vel.append(Fv[j])
            acc.append(Fa[j])  # 0 or exact, substituted below
            w.append(Fv[j])
    a_syms = []
    pa = p
    if adaptive:
        a_syms = [ca.SX.sym(f"a:{name}") for name in adaptive]
        z_names += [f"a:{name}" for name in adaptive]
        z_parts += a_syms
        idx = [model.parameters.index(name) for name in adaptive]
        pa = ca.SX(p)
        for i, sym in zip(idx, a_syms):
            pa[i] = sym
    z = ca.vertcat(*z_parts) if z_parts else ca.SX(0, 1)
    w = ca.vertcat(*w)
    sub_p = lambda ex: ca.substitute(ex, p, pa) if adaptive else ex
    M, C, G, Cd, B = (sub_p(e) for e in (d.M, d.C, d.G, d.Cd, d.B))
    Ns = sub_p(N)
    qdes, vdes, ades = desired(ca.vertcat(*pos), ca.vertcat(*vel), ca.vertcat(*acc))
    qr_dot, qr_ddot, sv, tau = law_terms(M, C, G, Cd, qdes, vdes, ades)
    vel_level_acc = ca.vertcat(*[Fa[j] for j, c in enumerate(free) if levels[c] == "velocity"])
    nt = ca.mtimes(Ns.T, tau)
    if vel_level_acc.shape[0]:
        # Velocity-level coordinates' accelerations do not enter N^T tau (that is what the level means).
        nt = ca.substitute(nt, vel_level_acc, ca.SX.zeros(vel_level_acc.shape[0]))
    Jw = ca.jacobian(nt, w)
    if ca.depends_on(Jw, w):
        raise DesignError("N^T tau is not affine in the free coordinates' desired values")
    w_sol = -ca.solve(Jw, ca.substitute(nt, w, ca.SX.zeros(w.shape[0])))
    den = ca.det(Jw) if Jw.shape[0] <= 3 else ca.SX(1)
    subs_w = lambda ex: ca.substitute(ex, w, w_sol)

    # --- desired accelerations of velocity-level free coordinates
    if vel_level_acc.shape[0]:
        if free_acceleration == "zero":
            acc_sol = ca.SX.zeros(vel_level_acc.shape[0])
        else:
            acc_sol = _exact_free_acceleration(
                model, B, M, C, G, Cd, tau, w, w_sol, vel_level_acc, q, qd, r, z, z_names, m
            )
        fix_acc = lambda ex: ca.substitute(ex, vel_level_acc, acc_sol)
    else:
        fix_acc = lambda ex: ex
    tau = fix_acc(subs_w(tau))
    sv = fix_acc(subs_w(sv))
    qr_dot_f, qr_ddot_f = fix_acc(subs_w(qr_dot)), fix_acc(subs_w(qr_ddot))
    w_final = fix_acc(w_sol)
    u = ca.solve(ca.mtimes(B.T, B), ca.mtimes(B.T, tau))
    V = 0.5 * ca.mtimes([sv.T, M, sv])

    # --- controller state derivative
    zdot = []
    wj = 0
    for j, c in enumerate(free):
        if levels[c] == "acceleration":
            if free_reference == "integrated":
                zdot += [vel[j], w_final[wj]]
        elif free_reference == "integrated":
            zdot.append(w_final[wj])
        wj += 1
    regressor = None
    if adaptive:
        qrd_s, qrdd_s = ca.SX.sym("qr_dot", n), ca.SX.sym("qr_ddot", n)
        h = ca.mtimes(d.M, qrdd_s) + ca.mtimes(d.C, qrd_s) + d.G
        pa_syms = ca.vertcat(*[p[model.parameters.index(name)] for name in adaptive])
        Y = ca.jacobian(h, pa_syms)
        for j, name in enumerate(adaptive):
            if ca.depends_on(Y, pa_syms[j]):
                raise DesignError(f"adaptive parameter {name!r}: M q_r_ddot + C q_r_dot + G is not linear in it")
        regressor = ca.Function("Y", [q, qd, qrd_s, qrdd_s, p], [Y], ["q", "q_dot", "qr_dot", "qr_ddot", "p"], ["Y"])
        Yv = sub_p(ca.substitute(Y, ca.vertcat(qrd_s, qrdd_s), ca.vertcat(qr_dot_f, qr_ddot_f)))
        gam = np.asarray(gamma, float)
        adot = adaptive_sign * ca.mtimes(Yv.T, sv) / gam
        for j in range(len(adaptive)):
            rate = adot[j]
            if lower is not None:
                rate = ca.if_else(ca.logic_and(a_syms[j] <= lower[j], rate < 0), 0, rate)
            if upper is not None:
                rate = ca.if_else(ca.logic_and(a_syms[j] >= upper[j], rate > 0), 0, rate)
            zdot.append(rate)
    zdot = ca.vertcat(*zdot) if zdot else ca.SX(0, 1)
    x = ca.vertcat(q, qd)
    fn = ca.Function(
        "usmc",
        [x, r, z, k, p],
        [u, tau, zdot, sv, V, den, w_final],
        ["x", "r", "z", "k", "p"],
        ["u", "tau", "z_dot", "s", "V", "den", "w"],
    )
    und = Underactuation(N=N, rows=rows, levels=levels, denominator=den)
    return Law(
        model,
        tuple(tracked),
        tuple(free),
        free_reference,
        free_acceleration,
        z_names,
        und,
        fn,
        tuple(adaptive),
        regressor,
        r.shape[0],
    )


def _exact_free_acceleration(model, B, M, C, G, Cd, tau, w, w_sol, y, q, qd, r, z, z_names, m):
    """Desired accelerations y of velocity-level free coordinates as d/dt of their solution.

    d/dt w_sol = dw/dx x_dot + dw/dr r_dot + dw/dz z_dot with x_dot from the model's dynamics
    under the control being computed, which itself depends on y: the equation is affine in
    y and solved exactly.
    """
    tau_y = ca.substitute(tau, w, w_sol)
    u_y = ca.solve(ca.mtimes(B.T, B), ca.mtimes(B.T, tau_y))
    qdd = ca.solve(M, ca.mtimes(B, u_y) - ca.mtimes(C, qd) - G - ca.mtimes(Cd, qd))
    if ca.depends_on(w_sol, r[3 * m :]):
        raise DesignError("exact free acceleration needs the fourth derivative of the reference")
    r_dot = ca.vertcat(r[m:], ca.SX.zeros(m))
    z_dot = []
    for name in z_names:
        if name.startswith("qd:"):
            z_dot.append(w_sol[len(z_dot)])
    zd = ca.vertcat(*z_dot) if z_dot else ca.SX(0, 1)
    x = ca.vertcat(q, qd)
    E = ca.mtimes(ca.jacobian(w_sol, x), ca.vertcat(qd, qdd)) + ca.mtimes(ca.jacobian(w_sol, r), r_dot)
    if z.shape[0]:
        zq = z[: zd.shape[0]]
        E = E + ca.mtimes(ca.jacobian(w_sol, zq), zd)
    Jy = ca.jacobian(E - y, y)
    return -ca.solve(Jy, ca.substitute(E - y, y, ca.SX.zeros(y.shape[0])))
