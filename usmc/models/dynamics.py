"""Derivation of M, C, G, B, Cd from a declared Lagrangian (thesis eq 1-3).

Holonomic models (thesis eq 1-2)::

    M = d^2 T / d q_dot^2,   G = dV/dq,
    C = 1/2 (M_dot + J - J^T),   J = d(M q_dot)/dq,   M_dot = sum_k dM/dq_k q_dot_k,

which is the Christoffel-symbol choice C_kj = sum_i c_ijk q_dot_i,
c_ijk = 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k), so that M_dot - 2C = J^T - J is skew as a
matrix (thesis eq 11, 34).

Non-holonomic models (thesis eq 3; Appendix A and B): coordinates q_e with rates
q_e_dot = A(q) q_dot are eliminated together with the multipliers.  With the full velocity
map J_c = [I; A] (constraint forces lie in the annihilator of J_c, Lagrange-d'Alembert), the
reduced equations are::

    J_c^T (M_f (J_c q_ddot + J_c_dot q_dot) + c_f + G_f) = J_c^T F,
    M = J_c^T M_f J_c,   G = J_c^T G_f,   h(q, q_dot) = J_c^T (M_f J_c_dot q_dot + c_f).

The residual g = h - C_christoffel(M) q_dot is quadratic in q_dot and, for ideal rolling
constraints, power-neutral (q_dot^T g = 0).  Then S = 1/3 (dg/dq_dot - dg/dq_dot^T) is skew,
linear in q_dot and S q_dot = g (this is the closed form S_ij = sum_k 2/3 (gamma_ijk -
gamma_jik) q_dot_k with dg_i/dq_dot_j = 2 sum_k gamma_ijk q_dot_k), so C = C_christoffel + S
keeps M_dot - 2C skew.  If g is not power-neutral, C = C_christoffel + 1/2 dg/dq_dot
reproduces the equations but is not skew, and ``Dynamics.power_neutral`` is False.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from usmc.errors import ModelError

#: Above this many coordinates the forward dynamics use a numeric linear solve (MX)
#: instead of a symbolic one, which grows as n^3 expression nodes.
SYMBOLIC_SOLVE_MAX_N = 8


@dataclass(frozen=True)
class Dynamics:
    """Derived dynamics of a model: SX expressions and named CasADi Functions.

    Attributes
    ----------
    M, C, G, B, Cd : casadi.SX
        (n x n), (n x n), (n x 1), (n x m), (n x n) in the symbols of the declaration.
    energy : casadi.SX
        Reduced total energy T + V as a function of (q, q_dot, p).
    residual : casadi.SX
        Non-holonomic residual Coriolis vector g (zeros for holonomic models).
    power_neutral : bool
        Whether q_dot^T g = 0 (checked at seeded samples); always True when holonomic.
    power_residual : float
        max |q_dot^T g| / scale over the samples.
    c_choice : str
        Which C this is: ``"christoffel"`` or ``"christoffel+skew"`` (or ``"non-skew"``).
    functions : dict str -> casadi.Function
        ``M(q, p)``, ``C(q, q_dot, p)``, ``G(q, p)``, ``B(q, p)``, ``Cd(q, p)``,
        ``q_ddot(q, q_dot, u, p)``, ``f(x, u, p) -> x_dot``, ``energy(q, q_dot, p)``,
        ``qe_dot(q, q_dot, p)`` (rates of the eliminated coordinates).
    """

    q: ca.SX = field(repr=False)
    q_dot: ca.SX = field(repr=False)
    u: ca.SX = field(repr=False)
    p: ca.SX = field(repr=False)
    M: ca.SX = field(repr=False)
    C: ca.SX = field(repr=False)
    G: ca.SX = field(repr=False)
    B: ca.SX = field(repr=False)
    Cd: ca.SX = field(repr=False)
    energy: ca.SX = field(repr=False)
    qe_rates: ca.SX = field(repr=False)
    residual: ca.SX = field(repr=False)
    power_neutral: bool = True
    power_residual: float = 0.0
    c_choice: str = "christoffel"
    functions: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_expressions(cls, q, q_dot, u, p, M, C, G, B, Cd, energy, qe_rates, residual=None, **info):
        """Assemble Dynamics and build its Functions from given expressions.

        Used by :func:`derive`, and by tests that need deliberately wrong dynamics (a
        transposed C, a dropped Coriolis term) to show that the checks can fail.
        """
        n = q.shape[0]
        residual = ca.SX(n, 1) if residual is None else residual
        x = ca.vertcat(q, q_dot)
        rhs = ca.mtimes(B, u) - ca.mtimes(C, q_dot) - G - ca.mtimes(Cd, q_dot)
        fns = {
            "M": ca.Function("M", [q, p], [M], ["q", "p"], ["M"]),
            "C": ca.Function("C", [q, q_dot, p], [C], ["q", "q_dot", "p"], ["C"]),
            "G": ca.Function("G", [q, p], [G], ["q", "p"], ["G"]),
            "B": ca.Function("B", [q, p], [B], ["q", "p"], ["B"]),
            "Cd": ca.Function("Cd", [q, p], [Cd], ["q", "p"], ["Cd"]),
            "energy": ca.Function("energy", [q, q_dot, p], [energy], ["q", "q_dot", "p"], ["E"]),
            "qe_dot": ca.Function("qe_dot", [q, q_dot, p], [qe_rates], ["q", "q_dot", "p"], ["qe_dot"]),
            "rhs": ca.Function("rhs", [q, q_dot, u, p], [rhs], ["q", "q_dot", "u", "p"], ["rhs"]),
        }
        if n <= SYMBOLIC_SOLVE_MAX_N:
            qdd = ca.solve(M, rhs)
            fns["q_ddot"] = ca.Function("q_ddot", [q, q_dot, u, p], [qdd], ["q", "q_dot", "u", "p"], ["q_ddot"])
            fns["f"] = ca.Function("f", [x, u, p], [ca.vertcat(q_dot, qdd)], ["x", "u", "p"], ["x_dot"])
        else:
            mq, mqd = ca.MX.sym("q", n), ca.MX.sym("q_dot", n)
            mu, mp = ca.MX.sym("u", u.shape[0]), ca.MX.sym("p", p.shape[0])
            qdd = ca.solve(fns["M"](mq, mp), fns["rhs"](mq, mqd, mu, mp), "qr")
            fns["q_ddot"] = ca.Function("q_ddot", [mq, mqd, mu, mp], [qdd], ["q", "q_dot", "u", "p"], ["q_ddot"])
            mx = ca.MX.sym("x", 2 * n)
            xd = ca.vertcat(mx[n:], fns["q_ddot"](mx[:n], mx[n:], mu, mp))
            fns["f"] = ca.Function("f", [mx, mu, mp], [xd], ["x", "u", "p"], ["x_dot"])
        return cls(q, q_dot, u, p, M, C, G, B, Cd, energy, qe_rates, residual, functions=fns, **info)

    def m_dot(self) -> ca.SX:
        """M_dot = sum_k dM/dq_k q_dot_k as SX (n x n)."""
        return time_derivative(self.M, self.q, self.q_dot)


def time_derivative(mat: ca.SX, q: ca.SX, q_dot: ca.SX) -> ca.SX:
    """d/dt of an expression of q along q_dot (forward-mode AD, no re-derivation)."""
    r, c = mat.shape
    return ca.reshape(ca.jtimes(ca.vec(mat), q, q_dot), r, c)


def christoffel_c(M: ca.SX, q: ca.SX, q_dot: ca.SX) -> ca.SX:
    """Coriolis matrix from Christoffel symbols of the first kind: 1/2 (M_dot + J - J^T)."""
    J = ca.jacobian(ca.mtimes(M, q_dot), q)
    return 0.5 * (time_derivative(M, q, q_dot) + J - J.T)


def derive(s, T: ca.SX, V: ca.SX, B: ca.SX, Cd: ca.SX, qe_rates: ca.SX) -> Dynamics:
    """Derive the dynamics of a declared model (see module docstring for the equations).

    Parameters
    ----------
    s : usmc.models.model.Symbols
        Symbol table (q, q_dot, p, u and the eliminated coordinates' rate symbols).
    T, V : casadi.SX
        Kinetic and potential energy.
    B, Cd : casadi.SX
        Input map (n x m) and damping (n x n) on the retained coordinates.
    qe_rates : casadi.SX
        Rates of the eliminated coordinates, linear in q_dot (empty when holonomic).
    """
    q, qd, p, u = s.q, s.q_dot, s.p, s.u
    n = q.shape[0]
    ne = qe_rates.shape[0]
    if ne:
        A = ca.jacobian(qe_rates, qd)
        if ca.depends_on(A, qd):
            raise ModelError("the rates of the eliminated coordinates must be linear in the velocities")
        vel = ca.vertcat(qd, s.qe_dot)
        Jc = ca.vertcat(ca.SX.eye(n), A)
        sub = lambda ex: ca.substitute(ex, s.qe_dot, ca.mtimes(A, qd))
        M_full = ca.jacobian(ca.gradient(T, vel), vel)
        _check_quadratic(M_full, T, vel, ca.vertcat(qd, s.qe_dot), "kinetic energy")
        M = sub(ca.mtimes([Jc.T, M_full, Jc]))
        c_full = ca.jtimes(ca.gradient(T, vel), q, qd) - ca.vertcat(ca.gradient(T, q), ca.SX(ne, 1))
        Adot_qd = ca.jtimes(ca.mtimes(A, qd), q, qd)
        h = sub(ca.mtimes(Jc.T, ca.mtimes(M_full, ca.vertcat(ca.SX(n, 1), Adot_qd)) + c_full))
        G = ca.gradient(V, q)
        M = _symmetrize(M)
        C_chr = christoffel_c(M, q, qd)
        g = ca.simplify(h - ca.mtimes(C_chr, qd)) if n <= 4 else h - ca.mtimes(C_chr, qd)
        Jg = ca.jacobian(g, qd)
        neutral, value = _power_neutral(g, q, qd, p, s)
        if neutral:
            C = C_chr + (Jg - Jg.T) / 3.0
            choice = "christoffel+skew"
        else:
            C = C_chr + 0.5 * Jg
            choice = "non-skew"
        energy = sub(T) + V
    else:
        M = _symmetrize(ca.jacobian(ca.gradient(T, qd), qd))
        _check_quadratic(M, T, qd, qd, "kinetic energy")
        G = ca.gradient(V, q)
        C = christoffel_c(M, q, qd)
        g = ca.SX(n, 1)
        neutral, value, choice = True, 0.0, "christoffel"
        energy = T + V
    if ca.depends_on(M, qd):
        raise ModelError("the mass matrix depends on the velocities: kinetic energy is not quadratic in them")
    return Dynamics.from_expressions(
        q,
        qd,
        u,
        p,
        M,
        C,
        G,
        B,
        Cd,
        energy,
        qe_rates,
        g,
        power_neutral=neutral,
        power_residual=value,
        c_choice=choice,
    )


def _symmetrize(M: ca.SX) -> ca.SX:
    return 0.5 * (M + M.T)


def _samples(s, count=16, seed=0):
    """Seeded random (q, q_dot, p) samples around the parameter defaults."""
    rng = np.random.default_rng(seed)
    p0 = np.array(list(s.parameters.values()), dtype=float)
    n = s.q.shape[0]
    for _ in range(count):
        yield rng.uniform(-np.pi, np.pi, n), rng.uniform(-2, 2, n), p0


def _check_quadratic(Mx, T, vel, vel_sym, label):
    """T must equal 1/2 v^T M v (no linear or constant terms in the velocities)."""
    if ca.depends_on(Mx, vel_sym):
        raise ModelError(f"{label} is not quadratic in the velocities (its Hessian depends on them)")
    diff = T - 0.5 * ca.mtimes([vel.T, Mx, vel])
    if ca.depends_on(diff, vel_sym):
        # Numerical confirmation: symbolic cancellation of trig identities is not guaranteed.
        free = ca.symvar(ca.vertcat(diff))
        fun = ca.Function("d", [ca.vertcat(*free)], [diff])
        rng = np.random.default_rng(1)
        worst = max(abs(float(fun(rng.uniform(0.3, 1.7, len(free))))) for _ in range(8))
        scale = max(abs(float(ca.Function("t", [ca.vertcat(*free)], [T])(rng.uniform(0.3, 1.7, len(free))))), 1.0)
        if worst > 1e-9 * scale:
            raise ModelError(f"{label} has terms that are not quadratic in the velocities")


def _power_neutral(g, q, qd, p, s) -> tuple[bool, float]:
    """Check q_dot^T g = 0 at seeded samples, relative to |q_dot| |g|."""
    fun = ca.Function("pn", [q, qd, p], [ca.dot(qd, g), ca.norm_2(g) * ca.norm_2(qd)])
    worst = 0.0
    for qv, qdv, pv in _samples(s):
        val, scale = (float(v) for v in fun(qv, qdv, pv))
        worst = max(worst, abs(val) / max(scale, 1e-300))
    return worst < 1e-9, worst
