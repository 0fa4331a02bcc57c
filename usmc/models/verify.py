"""Numerical verification of a model's derived dynamics (docs/architecture.md).

Each check evaluates at seeded samples (``q ~ U(-1.5, 1.5)``, ``q_dot ~ U(-2, 2)``,
``u ~ U(-1, 1)``, parameters at their defaults) and returns a figure with its tolerance:

``mass_matrix_pd``
    min over samples of the smallest eigenvalue of M; passes if > 0.
``skew_symmetry``
    max |(M_dot - 2C) + (M_dot - 2C)^T| with M_dot by forward AD of M (thesis eq 11, 34);
    passes if <= 1e-9 * max|M_dot|.
``euler_lagrange``
    relative residual of the model's accelerations in Lagrange's equations derived here,
    independently of the code that builds C: holonomic, d/dt dL/dq_dot - dL/dq = B u - Cd q_dot
    (thesis eq 1); non-holonomic, the full unreduced Lagrangian with multipliers (thesis eq 3)
    solved for the accelerations (a KKT system) and compared with the reduced model.
``energy_drift``
    relative change of T + V over free, unforced, undamped motion integrated by CVODES with the
    model's own M, C, G (Adams, functional iteration, tolerances 1e-12:
    :data:`usmc.models.integrator.FREE_MOTION`).
``constraint`` (non-holonomic)
    max distance between the eliminated coordinates reconstructed by integrating their rates
    along the reduced motion and those of the full constrained motion.
``power_neutral`` (non-holonomic)
    max |q_dot^T g| / (|q_dot| |g|) of the residual Coriolis vector (docs/conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from usmc import interrupt, progress
from usmc.models import memo
from usmc.models.dynamics import SYMBOLIC_SOLVE_MAX_N, time_derivative
from usmc.models.integrator import FREE_MOTION, cvodes

SEED = 20261212
SAMPLES = 200
#: The modules whose code decides the figures (part of the cache key, :mod:`usmc.models.memo`).
CODE = ("usmc.models.verify", "usmc.models.integrator", "usmc.models.dynamics", "usmc.models.memo")


@dataclass(frozen=True)
class Check:
    """One verification check: a figure, its tolerance, and whether it passed."""

    name: str
    passed: bool
    value: float
    tolerance: float
    detail: str = ""

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "passed": bool(self.passed),
            "value": float(self.value),
            "tolerance": float(self.tolerance),
            "detail": self.detail,
        }


@dataclass(frozen=True)
class VerifyReport:
    """All checks of one model; ``passed`` iff every check passed."""

    model: str
    checks: list = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def check(self, name: str) -> Check:
        return next(c for c in self.checks if c.name == name)

    def to_dict(self) -> dict:
        return {"model": self.model, "passed": self.passed, "checks": [c.to_dict() for c in self.checks]}

    @classmethod
    def from_dict(cls, data: dict) -> "VerifyReport":
        """The report of :meth:`to_dict` (the stored form of the cache)."""
        checks = [
            Check(str(c["name"]), bool(c["passed"]), float(c["value"]), float(c["tolerance"]), str(c["detail"]))
            for c in data["checks"]
        ]
        return cls(str(data["model"]), checks)


def _sample_states(model, count, rng):
    n, m = model.n, model.m
    q = rng.uniform(-1.5, 1.5, (count, n))
    qd = rng.uniform(-2.0, 2.0, (count, n))
    u = rng.uniform(-1.0, 1.0, (count, m))
    return q, qd, u


def _mapped(fun: ca.Function, *columns) -> list[np.ndarray]:
    """Every output of ``fun`` at each sample, by one mapped call (the values of one call per sample).

    ``columns`` are (count, size) arrays of per-sample inputs or (size,) arrays shared by all
    samples.  Returns one (count, rows, cols) array per output.
    """
    count = max(np.shape(c)[0] for c in columns if np.ndim(c) == 2)
    args = [np.asarray(c, float).T if np.ndim(c) == 2 else np.tile(np.reshape(c, (-1, 1)), (1, count)) for c in columns]
    outs = fun.map(count)(*args)
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    shapes = [fun.size_out(i) for i in range(fun.n_out())]
    return [np.array(o, dtype=float).reshape(r, count, c).transpose(1, 0, 2) for o, (r, c) in zip(outs, shapes)]


def check_mass_matrix(model, p, q) -> Check:
    (M,) = _mapped(model.dynamics.functions["M"], q, p)
    if not np.all(np.isfinite(M)):  # eigvalsh of a NaN matrix is not defined: not positive definite
        return Check("mass_matrix_pd", False, float("nan"), 0.0, "M is not finite at some samples")
    worst = float(np.min(np.linalg.eigvalsh(M)[:, 0]))
    return Check("mass_matrix_pd", worst > 0.0, worst, 0.0, "min eigenvalue of M (must be > tolerance)")


def check_skew(model, p, q, qd) -> Check:
    d = model.dynamics
    S = time_derivative(d.M, d.q, d.q_dot) - 2 * d.C
    fun = ca.Function("skew", [d.q, d.q_dot, d.p], [S + S.T, time_derivative(d.M, d.q, d.q_dot)])
    sym, md = _mapped(fun, q, qd, p)
    worst = float(np.max(np.abs(sym), initial=0.0))
    scale = float(np.max(np.abs(md), initial=0.0))
    tol = 1e-9 * max(scale, 1e-12)
    return Check("skew_symmetry", worst <= tol, worst, tol, "max |(M_dot-2C) + (M_dot-2C)^T|")


def _lagrange_terms(model):
    """Independent Lagrange's equations: returns Function EL(q, q_dot, q_ddot, u, p) -> residual, scale."""
    s = model.symbols
    L = model.kinetic - model.potential
    q, qd, u, p = s.q, s.q_dot, s.u, s.p
    qdd = ca.SX.sym("q_ddot", model.n)
    dL_dqd = ca.gradient(L, qd)
    ddt = ca.mtimes(ca.jacobian(dL_dqd, ca.vertcat(q, qd)), ca.vertcat(qd, qdd))
    force = ca.mtimes(model.input_map, u) - ca.mtimes(model.damping, qd)
    res = ddt - ca.gradient(L, q) - force
    scale = ca.mmax(ca.fabs(ca.vertcat(ddt, ca.gradient(L, q), force)))
    return ca.Function("EL", [q, qd, qdd, u, p], [res, scale])


def _full_constrained(model) -> ca.Function:
    """Full non-holonomic model (thesis eq 3) solved for accelerations and multipliers.

    Coordinates Q = (q, q_e), velocities V = (q_dot, q_e_dot), constraint a(Q) V = 0 with
    a = [-A(q), I].  KKT system::

        [[H, -a^T], [a, 0]] [V_dot; lam] = [F - H_VQ V + dL/dQ; -a_dot V],

    with H = d^2L/dV^2, H_VQ = d^2L/dV dQ.  Returns ``acc(q, V, u, p) -> V_dot``.
    """
    s = model.symbols
    n, ne = model.n, len(model.eliminated)
    q, qd, u, p = s.q, s.q_dot, s.u, s.p
    Q = ca.vertcat(q, s.qe)
    Vv = ca.vertcat(qd, s.qe_dot)
    L = model.kinetic - model.potential
    A = ca.jacobian(model.eliminated_rates, qd)
    a = ca.horzcat(-A, ca.SX.eye(ne))
    H = ca.jacobian(ca.gradient(L, Vv), Vv)
    HVQ = ca.jacobian(ca.gradient(L, Vv), Q)
    F = ca.vertcat(ca.mtimes(model.input_map, u) - ca.mtimes(model.damping, qd), ca.SX(ne, 1))
    adot_V = ca.mtimes(ca.reshape(ca.jtimes(ca.vec(a), Q, Vv), ne, n + ne), Vv)
    K = ca.vertcat(ca.horzcat(H, -a.T), ca.horzcat(a, ca.SX(ne, ne)))
    rhs = ca.vertcat(F - ca.mtimes(HVQ, Vv) + ca.gradient(L, Q), -adot_V)
    sol = ca.solve(K, rhs)
    return ca.Function("acc_full", [q, Vv, u, p], [sol[: n + ne]], ["q", "V", "u", "p"], ["V_dot"])


def check_euler_lagrange(model, p, q, qd, u, dynamics=None) -> Check:
    (acc,) = _mapped(model.dynamics.functions["q_ddot"], q, qd, u, p)
    acc = acc[:, :, 0]
    if model.holonomic:
        res, scale = _mapped(_lagrange_terms(model), q, qd, acc, u, p)
        per_sample = np.max(np.abs(res), axis=(1, 2)) / np.maximum(scale[:, 0, 0], 1e-12)
        detail = "relative residual of the model's q_ddot in d/dt dL/dq_dot - dL/dq = B u - Cd q_dot"
    else:
        (rates,) = _mapped(model.dynamics.functions["qe_dot"], q, qd, p)
        V = np.c_[qd, rates[:, :, 0]]
        (full,) = _mapped(_full_constrained(model), q, V, u, p)
        ref = full[:, : model.n, 0]
        per_sample = np.max(np.abs(acc - ref), axis=1) / np.maximum(np.max(np.abs(ref), axis=1), 1.0)
        detail = "relative difference of q_ddot from the full Lagrangian with multipliers (KKT solve)"
    # max(0.0, nan) would be 0.0: a residual that is not a number fails, it does not vanish.
    worst = float(np.max(per_sample, initial=0.0)) if np.all(np.isfinite(per_sample)) else float("inf")
    tol = 1e-8
    return Check("euler_lagrange", worst <= tol, worst, tol, detail)


def _free_rhs(model):
    """x_dot of the unforced, undamped motion using the model's own M, C, G."""
    d = model.dynamics
    x = ca.vertcat(d.q, d.q_dot)
    rhs = -ca.mtimes(d.C, d.q_dot) - d.G
    if model.n <= SYMBOLIC_SOLVE_MAX_N:
        qdd = ca.solve(d.M, rhs)
        return x, d.p, ca.vertcat(d.q_dot, qdd, d.qe_rates)
    # M and the right-hand side in one SX Function: the nodes they share are evaluated once.
    X = ca.MX.sym("x", 2 * model.n)
    P = ca.MX.sym("p", d.p.shape[0])
    fr = ca.Function("free", [d.q, d.q_dot, d.p], [d.M, rhs, d.qe_rates])
    n = model.n
    M, r, qe = fr(X[:n], X[n:], P)
    return X, P, ca.vertcat(X[n:], ca.solve(M, r, "qr"), qe)


def _free_integrator(x, p, ode, t_end, profile=FREE_MOTION) -> ca.Function:
    """CVODES at tight tolerances for z_dot = ode(z[:len(x)], p) over [0, t_end]; call with x0, p -> xf."""
    sym = ca.MX if isinstance(x, ca.MX) else ca.SX
    z = sym.sym("z", ode.shape[0])
    body = ca.Function("f", [x, p], [ode])(z[: x.shape[0]], p)
    return cvodes("free", {"x": z, "p": p, "ode": body}, [t_end], profile)


def _integrate(F: ca.Function, x0, pv, extra=0):
    """z(t_end) from z(0) = (x0, 0 ... 0) (``extra`` zeros: the eliminated coordinates) with ``F``."""
    return np.array(F(x0=np.r_[x0, np.zeros(extra)], p=pv)["xf"]).ravel()


def check_energy_drift(model, p, rng, t_end=1.0, runs=3, profile=FREE_MOTION) -> Check:
    """Worst relative energy change over ``runs`` free motions from seeded states.

    ``profile`` is the integrator's (:mod:`usmc.models.integrator`); tests compare the figure
    with :data:`~usmc.models.integrator.REFERENCE`'s.
    """
    x, P, ode = _free_rhs(model)
    ne = len(model.eliminated)
    fE = model.dynamics.functions["energy"]
    worst = 0.0
    F = _free_integrator(x, P, ode, t_end, profile)
    for _ in range(runs):
        q0 = rng.uniform(-0.5, 0.5, model.n)
        qd0 = rng.uniform(-1.0, 1.0, model.n)
        try:
            xf = _integrate(F, np.r_[q0, qd0], p, extra=ne)
        except RuntimeError:
            interrupt.check()  # CVODES reports an interrupt as a failed right-hand side
            return Check("energy_drift", False, float("inf"), 1e-6, "the free motion could not be integrated")
        e0 = float(fE(q0, qd0, p))
        e1 = float(fE(xf[: model.n], xf[model.n : 2 * model.n], p))
        t0 = e0 - float(fE(q0, np.zeros(model.n), p))
        worst = max(worst, abs(e1 - e0) / max(abs(e0), abs(t0), 1e-12))
    tol = 1e-6
    return Check("energy_drift", worst <= tol, worst, tol, f"relative change of T + V over {t_end} s of free motion")


def check_constraint(model, p, rng, t_end=1.0, profile=FREE_MOTION) -> Check:
    """Reduced motion + reconstruction vs the full constrained motion from the same state.

    ``profile`` is both integrators' (:mod:`usmc.models.integrator`).
    """
    n, ne = model.n, len(model.eliminated)
    x, P, ode = _free_rhs(model)
    full = _full_constrained(model)
    # The full model is integrated in its own velocities: q_e and q_e_dot are states too.
    w = ca.SX.sym("w", 2 * (n + ne))
    Pw = ca.SX.sym("p", len(model.parameters))
    ode_full = ca.vertcat(w[n + ne :], full(w[:n], w[n + ne :], ca.SX.zeros(model.m), Pw))
    F = cvodes("full", {"x": w, "p": Pw, "ode": ode_full}, [t_end], profile)
    reduced = _free_integrator(x, P, ode, t_end, profile)
    worst = 0.0
    for _ in range(2):
        q0 = rng.uniform(-0.5, 0.5, n)
        qd0 = rng.uniform(-1.0, 1.0, n)
        rate0 = np.array(model.dynamics.functions["qe_dot"](q0, qd0, p)).ravel()
        try:
            red = _integrate(reduced, np.r_[q0, qd0], p, extra=ne)
            wf = np.array(F(x0=np.r_[q0, np.zeros(ne), qd0, rate0], p=p)["xf"]).ravel()
        except RuntimeError:
            interrupt.check()  # CVODES reports an interrupt as a failed right-hand side
            return Check("constraint", False, float("inf"), 1e-6, "the motion could not be integrated")
        worst = max(
            worst, float(np.max(np.abs(red[2 * n :] - wf[n : n + ne]))), float(np.max(np.abs(red[:n] - wf[:n])))
        )
    tol = 1e-6
    return Check(
        "constraint",
        worst <= tol,
        worst,
        tol,
        f"max |reconstructed - full constrained| of {', '.join(model.eliminated)} and q over {t_end} s",
    )


def check_power_neutral(model) -> Check:
    d = model.dynamics
    tol = 1e-9
    detail = "max |q_dot^T g| / (|q_dot||g|) of the residual Coriolis vector"
    if not d.power_neutral:
        detail += ": NOT power-neutral, no skew-symmetric C exists with this residual"
    return Check("power_neutral", d.power_residual <= tol, d.power_residual, tol, detail)


def verify(model, parameters=None, samples: int = SAMPLES, seed: int = SEED, cache: bool = True) -> VerifyReport:
    """Run every check on a model (see module docstring).

    Parameters
    ----------
    model : Model
    parameters : mapping, optional
        Parameter overrides.
    samples : int
        Number of seeded random states per pointwise check.
    seed : int
        Seed of the sample generator (results are reproducible).
    cache : bool
        Read and write the figures in the user cache folder (:mod:`usmc.models.memo`): they
        depend only on the model's equations, the parameters, ``samples``, ``seed`` and this code.
    """
    p = model.p_vector(parameters)
    if not cache:
        return _verify(model, p, samples, seed)
    name = memo.key("verify", model, CODE, p=p, samples=int(samples), seed=int(seed))
    return memo.cached(
        "verify", name, lambda: _verify(model, p, samples, seed), VerifyReport.to_dict, VerifyReport.from_dict
    )


def _verify(model, p, samples: int, seed: int) -> VerifyReport:
    rng = np.random.default_rng(seed)
    q, qd, u = _sample_states(model, samples, rng)
    progress.stage(f"checking M, the skew symmetry and Lagrange's equations at {samples} states")
    checks = [check_mass_matrix(model, p, q), check_skew(model, p, q, qd), check_euler_lagrange(model, p, q, qd, u)]
    progress.stage("integrating free motions (energy drift)")
    checks.append(check_energy_drift(model, p, rng))
    if not model.holonomic:
        progress.stage("integrating the constrained and the reduced model (rolling constraints)")
        checks.append(check_constraint(model, p, rng))
        checks.append(check_power_neutral(model))
    return VerifyReport(model.name, checks)
