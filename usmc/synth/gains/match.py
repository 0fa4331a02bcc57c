"""Gain matching: choose Kd, Lambda so the linearised USMC law equals an LQR design.

The thesis did this by hand with Maple's ``solve`` (chapter 3 end, eq 62; eq 96-98; eq 120-125;
Appendix B/C).  Here (docs/design-file.md):

1. K_lin(Kd, Lambda) = -du/dx of the closed-loop law at the operating point, by AD
   (convention u = -K (x - x_d)).  Tracked coordinates whose state columns are not matched
   follow the actual state in the law (the thesis's psi_d = psi, after eq 98), so the
   navigational loop, not the inner law, owns those gains.
2. K_target from python-control's ``lqr(A, B, Q, R)`` (Q, R given, or Bryson's rule
   Q = diag(1/x_max^2), R = diag(1/u_max^2), eq 120), or given directly (eq 122).
3. The exact matches usually form a family (:mod:`usmc.synth.gains.family`); the one nearest
   the design's start k_0 is taken, by a Gauss-Newton projection from k_0 that no start, seed
   or rounding choice enters.  Only when that is not an admissible exact match does IPOPT
   (casadi.nlpsol) minimise 1/2 ||K_lin - K_target||^2 over the chosen columns with
   Lambda_i >= eps and sym(Kd) >= eps I by construction: Kd = L L^T + eps I + (S - S^T), L
   lower triangular, S strictly lower (Kd need not be symmetric), from several seeded starts,
   and the projection is repeated from the best.  ``exact`` says whether the residual is within
   tolerance; a best fit is never reported as a match.

Sampled designs (``[match] rate``, :mod:`usmc.synth.gains.lqr`): the target is the discrete LQR
of the ZOH model at the rate (through the motors' duty map when the design has them), and the
fit must keep the loop that runs at that rate stable, rho(Phi_cl) <= rho_max.  The spectral
radius is not a smooth function of the gains, so it enters the second solve through a smooth
sufficient condition, a discrete Lyapunov inequality with P a decision variable too::

    rho_max^2 P - Phi_cl(k)^T P Phi_cl(k) = L_s L_s^T,   P = L_P L_P^T + I,

(if Phi_cl w = z w then (rho_max^2 - |z|^2) w* P w = |L_s^T w|^2 >= 0, so |z| <= rho_max).  The
first solve is the plain fit; only when its rho exceeds rho_max is the problem solved again
with this constraint, from the plain fit's gains and the P of the target's loop.  The result
states the spectral radius reached, whether the constraint was active, and whether rho <=
rho_max holds (:class:`SampledFit`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from usmc import interrupt
from usmc.synth.gains.family import at_point, project, residual_function
from usmc.synth.gains.lqr import (
    MotorLoop,
    bryson_weights,
    discrete_lqr_target,
    lqr_target,
    motor_loop,
    sampled_loop_matrix,
    zoh,
)
from usmc.synth.gains.stability import loop_reference
from usmc.synth.law.gain_vector import pack_gains, unpack_gains

__all__ = ["MatchOptions", "MatchResult", "SampledFit", "SampledMatch", "lqr_target", "match_design", "match_gains"]


@dataclass(frozen=True)
class MatchOptions:
    """Options of :func:`match_gains`.

    Attributes
    ----------
    eps : float
        Lower bound of Lambda's diagonal and of sym(Kd)'s eigenvalues.
    exact_tol : float
        Max |K_lin - K_target| on the matched columns, relative to max(1, max|K_target|),
        below which the match is exact.
    starts : int
        Number of IPOPT starts (the design's gains first, then seeded random ones).
    seed : int
    ipopt : dict
        Options passed to IPOPT through casadi.nlpsol.
    """

    eps: float = 1e-4
    exact_tol: float = 1e-7
    starts: int = 4
    seed: int = 7
    ipopt: dict = field(
        default_factory=lambda: {"tol": 1e-16, "acceptable_tol": 1e-14, "max_iter": 3000, "print_level": 0, "sb": "yes"}
    )


@dataclass(frozen=True)
class MatchResult:
    """Result of a gain match.

    Attributes
    ----------
    success : bool
        IPOPT converged on the best start.
    exact : bool
        K_lin equals the target on the matched columns within ``exact_tol``.
    residual : float
        max |K_lin - K_target| over the matched columns.
    Lambda, Kd : arrays
    K_target, K_linearized : (m, 2n) arrays
    stats : dict
        Solver status, iterations and the objective of every start.
    """

    success: bool
    exact: bool
    residual: float
    Lambda: np.ndarray
    Kd: np.ndarray
    K_target: np.ndarray
    K_linearized: np.ndarray
    stats: dict
    sampled: SampledFit | None = None
    selection: Selection | None = None


#: The criterion that picks one gain vector among the exact matches (:mod:`usmc.synth.gains.family`).
CRITERION = "nearest_to_start"


@dataclass(frozen=True)
class Selection:
    """How the gains were picked among the matches (:mod:`usmc.synth.gains.family`).

    Attributes
    ----------
    criterion : str
        :data:`CRITERION`: argmin |k - k_0| over the exact matches (or the least-squares points).
    start : str
        What k_0 is: the design's ``[gains]``, or Lambda = 1, Kd = I.
    route : str
        How the point was reached (the projection from k_0 is independent of the IPOPT starts).
    family_dimension : int
        n + n^2 minus the rank of the match's Jacobian: the dimension of the solution family.
    rank : int
    distance : float
        |k - k_0|.
    stationarity : float
        |(I - J^+ J)(k - k_0)|: 0 at the criterion's optimum.
    """

    criterion: str
    start: str
    route: str
    family_dimension: int
    rank: int
    distance: float
    stationarity: float

    def to_dict(self) -> dict:
        return {
            "criterion": self.criterion,
            "start": self.start,
            "route": self.route,
            "family_dimension": self.family_dimension,
            "rank": self.rank,
            "distance_to_start": self.distance,
            "stationarity": self.stationarity,
        }


@dataclass(frozen=True)
class SampledMatch:
    """The sampled loop a match must keep stable (module docstring).

    Attributes
    ----------
    A, B : arrays
        The plant's linearisation (torque input).
    rate : float
        Sample rate [Hz].
    delay : int
        0, or 1 for a one-sample computation delay.
    motor : MotorLoop or None
        The duty-cycle motors, when the design has them.
    rho_max : float
        Bound of the spectral radius of the sampled loop.
    target_rho : float or None
        Spectral radius of the target's own (optimal) sampled loop.
    K_u : array or None
        Feedback of the previous input dropped from the delayed target.
    """

    A: np.ndarray
    B: np.ndarray
    rate: float
    delay: int = 0
    motor: MotorLoop | None = None
    rho_max: float = 0.99
    target_rho: float | None = None
    K_u: np.ndarray | None = None


@dataclass(frozen=True)
class SampledFit:
    """How the matched gains behave at the rate.

    Attributes
    ----------
    rate : float [Hz]
    delay : int
    spectral_radius : float
        rho of the sampled loop that runs (inner-loop states, motors and delay included).
    rho_max : float
    stable : bool
        spectral_radius <= rho_max.
    constraint_active : bool
        The plain fit broke rho <= rho_max and the Lyapunov-constrained fit was solved.
    target_spectral_radius : float or None
    states : tuple of str
        The states of the loop whose spectral radius is reported.
    dropped_K_u : list or None
        The dropped previous-input feedback of a delayed target.
    """

    rate: float
    delay: int
    spectral_radius: float
    rho_max: float
    stable: bool
    constraint_active: bool
    target_spectral_radius: float | None
    states: tuple
    dropped_K_u: list | None = None

    def to_dict(self) -> dict:
        """JSON-ready data (finite floats only)."""
        return {
            "rate": self.rate,
            "delay": self.delay,
            "spectral_radius": self.spectral_radius,
            "rho_max": self.rho_max,
            "stable": self.stable,
            "constraint_active": self.constraint_active,
            "target_spectral_radius": self.target_spectral_radius,
            "states": list(self.states),
            "dropped_K_u": self.dropped_K_u,
        }


def linearized_gain_function(law, x0, z0, p, columns) -> ca.Function:
    """``K_lin(k) -> K`` (m x 2n): -du/dx of the law at x0, as a CasADi Function of the gains.

    Desired values of tracked coordinates are held at x0, except for state columns not in
    ``columns``, which follow the actual state.
    """
    n = law.model.n
    X = ca.SX.sym("x", 2 * n)
    k = ca.SX.sym("k", n + n * n)
    u = law.function(x=X, r=loop_reference(law, x0, X, columns), z=z0, k=k, p=p)["u"]
    K = -ca.jacobian(u, X)
    K0 = ca.substitute(K, X, ca.DM(x0))
    return ca.Function("K_lin", [k], [K0], ["k"], ["K"])


def _decision_to_gains(v, n, eps):
    lam = v[:n]
    L = ca.SX(n, n) if isinstance(v, ca.SX) else np.zeros((n, n))
    S = ca.SX(n, n) if isinstance(v, ca.SX) else np.zeros((n, n))
    idx = n
    for i in range(n):
        for j in range(i + 1):
            L[i, j] = v[idx]
            idx += 1
    for i in range(n):
        for j in range(i):
            S[i, j] = v[idx]
            idx += 1
    if isinstance(v, ca.SX):
        Kd = ca.mtimes(L, L.T) + eps * ca.SX.eye(n) + S - S.T
    else:
        Kd = L @ L.T + eps * np.eye(n) + S - S.T
    return lam, Kd


def _gains_to_decision(Lambda, Kd, n, eps):
    sym = 0.5 * (Kd + Kd.T) - eps * np.eye(n)
    try:
        L = np.linalg.cholesky(sym)
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(sym)
        L = np.linalg.cholesky(V @ np.diag(np.maximum(w, 1e-3)) @ V.T)
    skew = 0.5 * (Kd - Kd.T)
    v = list(np.maximum(Lambda, 2 * eps))
    v += [L[i, j] for i in range(n) for j in range(i + 1)]
    v += [skew[i, j] for i in range(n) for j in range(i)]
    return np.array(v)


def _starts(Lambda0, Kd0, n, opts):
    rng = np.random.default_rng(opts.seed)
    starts = []
    if Lambda0 is not None and Kd0 is not None:
        starts.append(_gains_to_decision(np.asarray(Lambda0, float), np.asarray(Kd0, float), n, opts.eps))
    starts.append(_gains_to_decision(np.ones(n), np.eye(n), n, opts.eps))
    while len(starts) < max(opts.starts, 1):
        starts.append(
            _gains_to_decision(
                rng.uniform(0.5, 5, n), np.diag(rng.uniform(0.5, 20, n)) + rng.normal(0, 1, (n, n)), n, opts.eps
            )
        )
    return starts


def _admissible(k, n: int, eps: float) -> bool:
    """Lambda_i >= eps and sym(Kd) >= eps I (the bounds the IPOPT parameterisation enforces)."""
    lam, Kd = unpack_gains(k, n)
    return bool(np.all(lam >= eps * (1 - 1e-9)) and np.linalg.eigvalsh(0.5 * (Kd + Kd.T))[0] >= eps * (1 - 1e-9))


def _residual(K_lin, K_target, cols) -> float:
    return float(np.max(np.abs((K_lin - K_target)[:, cols]))) if cols else 0.0


def _fit_problem(Kfun, K_target, cols, n: int, eps: float):
    """(v, k(v), 1/2 |K_lin(k(v)) - K_target|^2 on cols, lbx) of the IPOPT parameterisation."""
    nv = n + n * (n + 1) // 2 + n * (n - 1) // 2
    v = ca.SX.sym("v", nv)
    lam, Kd = _decision_to_gains(v, n, eps)
    k = ca.vertcat(lam, ca.reshape(Kd.T, n * n, 1))
    obj = 0.5 * ca.sumsqr((Kfun(k) - ca.DM(K_target))[:, cols])
    lbx = np.r_[np.full(n, eps), np.full(nv - n, -np.inf)]
    return v, k, obj, lbx


def _ipopt_fit(Kfun, K_target, cols, n, Lambda0, Kd0, opts, tol, history) -> tuple:
    """(k, stats) of the best of the IPOPT starts (module docstring); appends to ``history``."""
    v, _, obj, lbx = _fit_problem(Kfun, K_target, cols, n, opts.eps)
    solver = ca.nlpsol("match", "ipopt", {"x": v, "f": obj}, {"ipopt": dict(opts.ipopt), "print_time": False})
    best = None
    for start in _starts(Lambda0, Kd0, n, opts):
        sol = solver(x0=start, lbx=lbx)
        interrupt.check()
        stats = solver.stats()
        k = pack_gains(*_decision_to_gains(np.array(sol["x"]).ravel(), n, opts.eps))
        res = _residual(np.array(Kfun(k)), K_target, cols)
        history.append(
            {
                "objective": float(sol["f"]),
                "residual": res,
                "status": stats["return_status"],
                "iterations": stats["iter_count"],
            }
        )
        if best is None or res < best[0]:
            best = (res, k, stats)
        if res <= tol:
            break
    assert best is not None  # at least one start
    return best[1], best[2]


def _nearest_admissible(Kfun, K_target, cols, n, k0, k_init, opts, tol):
    """argmin |k - k_0|^2 over the exact matches with Lambda_i >= eps, sym(Kd) >= eps I, by IPOPT.

    The projection of :mod:`usmc.synth.gains.family` with the admissibility bounds: in the
    parameterisation of the module docstring, from the (clipped) point ``k_init``.  Returns
    ``(k, stats)``; k is None when IPOPT does not reach an exact admissible match.
    """
    v, k, _, lbx = _fit_problem(Kfun, K_target, cols, n, opts.eps)
    nlp = {"x": v, "f": 0.5 * ca.sumsqr(k - ca.DM(k0)), "g": ca.vec((Kfun(k) - ca.DM(K_target))[:, cols])}
    ipopt = {**dict(opts.ipopt), "tol": 1e-12, "acceptable_tol": 1e-10, "constr_viol_tol": 0.1 * tol}
    solver = ca.nlpsol("match_nearest", "ipopt", nlp, {"ipopt": ipopt, "print_time": False})
    start = _gains_to_decision(*unpack_gains(k_init, n), n, opts.eps)
    sol = solver(x0=start, lbx=lbx, lbg=0.0, ubg=0.0)
    interrupt.check()
    stats = solver.stats()
    kk = pack_gains(*_decision_to_gains(np.array(sol["x"]).ravel(), n, opts.eps))
    ok = _residual(np.array(Kfun(kk)), K_target, cols) <= tol and _admissible(kk, n, opts.eps)
    return (kk if ok else None), stats


def match_gains(
    law,
    x0,
    z0,
    p,
    K_target,
    columns,
    Lambda0=None,
    Kd0=None,
    options: MatchOptions | None = None,
    sampled: SampledMatch | None = None,
) -> MatchResult:
    """Solve K_lin(Kd, Lambda) = K_target on ``columns``; among the solutions, the one nearest the start.

    First the projection of :mod:`usmc.synth.gains.family` from the start k_0 (``Lambda0``,
    ``Kd0``, else Lambda = 1, Kd = I).  Only when it is not an admissible exact match are the
    IPOPT starts of the module docstring solved, and the projection repeated from the best of
    them (then the pick can depend on the starts: ``selection.route`` says so).  With
    ``sampled``, the fit is checked at the rate and, when its spectral radius exceeds
    ``sampled.rho_max``, solved again with the Lyapunov constraint of the module docstring from
    the chosen gains; of the gains giving that loop, the ones nearest k_0 are taken.
    """
    opts = options or MatchOptions()
    model = law.model
    n = model.n
    K_target = np.asarray(K_target, float)
    cols = [model.state.index(c) for c in columns]
    Kfun = linearized_gain_function(law, np.asarray(x0, float), z0, p, columns)
    given = Lambda0 is not None and Kd0 is not None
    k0 = pack_gains(np.asarray(Lambda0, float), np.asarray(Kd0, float)) if given else pack_gains(np.ones(n), np.eye(n))
    scale = max(1.0, float(np.max(np.abs(K_target[:, cols])))) if cols else 1.0
    tol = opts.exact_tol * scale
    rj = residual_function(Kfun, K_target, cols)
    chosen = project(rj, k0)
    route = "projection from the start"
    history: list = [{"projection": route, "residual": chosen.residual, "iterations": chosen.iterations}]
    stats = None
    if chosen.residual <= tol and not _admissible(chosen.k, n, opts.eps):
        # The nearest exact match breaks the bounds: the nearest admissible one, from there.
        k_adm, stats = _nearest_admissible(Kfun, K_target, cols, n, k0, chosen.k, opts, tol)
        history.append(
            {"projection": "admissible", "status": stats["return_status"], "iterations": stats["iter_count"]}
        )
        if k_adm is not None:
            chosen, route = (
                replace(chosen, k=k_adm, residual=_residual(np.array(Kfun(k_adm)), K_target, cols)),
                ("admissible projection from the start"),
            )
    if not (chosen.residual <= tol and _admissible(chosen.k, n, opts.eps)):
        best, stats = _ipopt_fit(Kfun, K_target, cols, n, Lambda0, Kd0, opts, tol, history)
        best_res = _residual(np.array(Kfun(best)), K_target, cols)
        again = project(rj, k0, best)
        history.append(
            {"projection": "from the best start", "residual": again.residual, "iterations": again.iterations}
        )
        good = max(tol, best_res * (1 + 1e-6))
        fits = [(chosen, route), (again, "projection from the best IPOPT start")]
        fits = [f for f in fits if _admissible(f[0].k, n, opts.eps) and f[0].residual <= good]
        if fits:
            chosen, route = fits[0]
        else:
            chosen, route = at_point(rj, k0, best), "best IPOPT start (as solved)"
    k = chosen.k
    K_lin = np.array(Kfun(k))
    fit = None
    if sampled is not None:
        keep = _loop_states(Kfun, sampled, model.state, columns, n + n * n, opts.eps)
        rho = _rho(sampled, K_lin, keep)
        active = rho > sampled.rho_max
        if active:
            v, kv, obj, lbx = _fit_problem(Kfun, K_target, cols, n, opts.eps)
            lam_k, Kd_k = unpack_gains(k, n)
            v_start = _gains_to_decision(lam_k, Kd_k, n, opts.eps)
            k_fit, stats, cstats = _lyapunov_fit(v, obj, lbx, Kfun, kv, K_target, v_start, sampled, keep, opts)
            held = sorted(set(cols) | set(keep))
            hold = project(residual_function(Kfun, np.array(Kfun(k_fit)), held), k0, k_fit)
            route += ", then the Lyapunov-constrained fit"
            if _admissible(hold.k, n, opts.eps) and hold.residual <= 1e-9 * scale:
                chosen = at_point(rj, k0, hold.k)
            else:
                chosen, route = at_point(rj, k0, k_fit), route + " (as solved)"
            k = chosen.k
            K_lin = np.array(Kfun(k))
            history.append({"constrained": True, "residual": _residual(K_lin, K_target, cols), **cstats})
            rho = _rho(sampled, K_lin, keep)
        prev = tuple(f"{u}_prev" for u in model.inputs) if sampled.delay else ()
        fit = SampledFit(
            rate=float(sampled.rate),
            delay=int(sampled.delay),
            spectral_radius=rho,
            rho_max=float(sampled.rho_max),
            stable=bool(rho <= sampled.rho_max * (1 + 1e-9)),
            constraint_active=bool(active),
            target_spectral_radius=sampled.target_rho,
            states=tuple(model.state[j] for j in keep) + prev,
            dropped_K_u=None if sampled.K_u is None else np.asarray(sampled.K_u).tolist(),
        )
    res = _residual(K_lin, K_target, cols)
    selection = Selection(
        criterion=CRITERION,
        start="[gains]" if given else "Lambda = 1, Kd = I",
        route=route,
        family_dimension=chosen.family_dimension,
        rank=chosen.rank,
        distance=float(np.linalg.norm(k - k0)),
        stationarity=chosen.stationarity,
    )
    if stats is None:
        success, status, iterations = chosen.converged, "Projection_Converged", chosen.iterations
        if not chosen.converged:
            status = "Projection_Not_Converged"
    else:
        success, status, iterations = bool(stats["success"]), stats["return_status"], stats["iter_count"]
    lam_v, Kd_v = unpack_gains(k, n)
    return MatchResult(
        success=bool(success),
        exact=res <= tol,
        residual=res,
        Lambda=lam_v,
        Kd=Kd_v,
        K_target=K_target,
        K_linearized=K_lin,
        stats={"return_status": status, "iterations": iterations, "starts": history},
        sampled=fit,
        selection=selection,
    )


def _loop_states(Kfun, sampled, state, columns, nv, eps) -> list:
    """States of the inner loop: drop unmatched states that neither A nor the law feeds back.

    Such a state (a tracked position set by the navigational loop, psi_d = psi) only integrates
    the others; its sampled eigenvalue is exactly 1 and belongs to the outer loop.  The law's
    column is tested at two seeded gain vectors, so that a zero that holds for every gain counts.
    """
    rng = np.random.default_rng(3)
    n = len(state) // 2
    Ks = [np.array(Kfun(pack_gains(*_decision_to_gains(rng.normal(0, 1, nv), n, eps)))) for _ in range(2)]
    A = np.asarray(sampled.A)
    Om = sampled.motor.Omega if sampled.motor is not None else np.zeros((1, len(state)))
    keep = []
    for j, name in enumerate(state):
        passive = name not in columns and not np.any(A[:, j]) and not np.any(Om[:, j])
        if not (passive and all(not np.any(K[:, j]) for K in Ks)):
            keep.append(j)
    return keep


def _restricted(sampled: SampledMatch, keep):
    A = np.asarray(sampled.A)[np.ix_(keep, keep)]
    B = np.asarray(sampled.B)[keep]
    mot = sampled.motor
    return A, B, None if mot is None else MotorLoop(mot.g, mot.c, mot.Omega[:, keep])


def _rho(sampled: SampledMatch, K, keep) -> float:
    A, B, mot = _restricted(sampled, keep)
    M = sampled_loop_matrix(A, B, np.asarray(K)[:, keep], sampled.rate, sampled.delay, mot)
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def _tril(v, N):
    L = ca.SX(N, N)
    idx = 0
    for i in range(N):
        for j in range(i + 1):
            L[i, j] = v[idx]
            idx += 1
    return L


def _vech(M) -> np.ndarray:
    return np.array([M[i, j] for i in range(M.shape[0]) for j in range(i + 1)])


def _psd_factor(M, floor=1e-6) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    return np.linalg.cholesky(V @ np.diag(np.maximum(w, floor)) @ V.T)


def _lyapunov_fit(v, obj, lbx, Kfun, k, K_target, v0, sampled: SampledMatch, keep, opts):
    """The match under rho_max^2 P - Phi_cl^T P Phi_cl = L_s L_s^T, P = L_P L_P^T + I."""
    import scipy.linalg

    A, B, mot = _restricted(sampled, keep)
    Am, Bm = mot.plant(A, B) if mot is not None else (A, B)
    Phi, Gam = zoh(Am, Bm, 1.0 / float(sampled.rate))
    K = Kfun(k)[:, keep]
    Kv = K - ca.DM(mot.c[:, None] * mot.Omega) if mot is not None else K
    m = Gam.shape[1]
    if sampled.delay:
        Pcl = ca.blockcat([[ca.DM(Phi), ca.DM(Gam)], [-Kv, ca.DM.zeros(m, m)]])
    else:
        Pcl = ca.DM(Phi) - ca.mtimes(ca.DM(Gam), Kv)
    N = Pcl.shape[0]
    nl = N * (N + 1) // 2
    lp, ls = ca.SX.sym("lp", nl), ca.SX.sym("ls", nl)
    Lp, Ls = _tril(lp, N), _tril(ls, N)
    P = ca.mtimes(Lp, Lp.T) + ca.SX.eye(N)
    r2 = float(sampled.rho_max) ** 2
    M = r2 * P - ca.mtimes([Pcl.T, P, Pcl]) - ca.mtimes(Ls, Ls.T)
    g = ca.vertcat(*[M[i, j] for i in range(N) for j in range(i + 1)])
    # Start: the plain fit's gains, P of the target's own loop scaled so that P - I > 0.
    Kt = np.asarray(K_target)[:, keep]
    Pt = sampled_loop_matrix(A, B, Kt, sampled.rate, sampled.delay, mot)
    s = max(float(sampled.rho_max), 1.0001 * float(np.max(np.abs(np.linalg.eigvals(Pt)))))
    P0 = scipy.linalg.solve_discrete_lyapunov((Pt / s).T, np.eye(N))
    P0 = 0.5 * (P0 + P0.T) * 2.0 / float(np.min(np.linalg.eigvalsh(P0)))
    cl0 = np.array(ca.Function("cl", [v], [Pcl])(v0))
    Ls0 = _psd_factor(r2 * P0 - cl0.T @ P0 @ cl0)
    x_start = np.r_[v0, _vech(np.linalg.cholesky(P0 - np.eye(N))), _vech(Ls0)]
    ipopt = {**dict(opts.ipopt), "tol": 1e-10, "acceptable_tol": 1e-8}
    nlp = {"x": ca.vertcat(v, lp, ls), "f": obj, "g": g}
    solver = ca.nlpsol("match_rho", "ipopt", nlp, {"ipopt": ipopt, "print_time": False})
    sol = solver(x0=x_start, lbx=np.r_[lbx, np.full(2 * nl, -np.inf)], lbg=0.0, ubg=0.0)
    interrupt.check()
    st = solver.stats()
    vv = np.array(sol["x"]).ravel()[: v.shape[0]]
    k_fit = pack_gains(*_decision_to_gains(vv, _n_of(v.shape[0]), opts.eps))
    return k_fit, st, {"status": st["return_status"], "iterations": st["iter_count"]}


def _n_of(nv: int) -> int:
    """n from the number of decision variables nv = n + n (n + 1) / 2 + n (n - 1) / 2 = n + n^2."""
    return int(round((-1 + np.sqrt(1 + 4 * nv)) / 2))


def match_design(design, law, A, B, x0, z0, p, columns, options: MatchOptions | None = None, rate=None) -> MatchResult:
    """Match a design's gains: its target (given K, continuous or sampled LQR), then IPOPT.

    Without a rate (``[match] rate`` or ``rate``) the target is the continuous LQR, as
    :func:`match_gains` with :func:`lqr_target` (thesis eq 120).  With a rate it is the
    discrete LQR of :func:`usmc.synth.gains.lqr.discrete_lqr_target` on the inner loop's states
    (those of :func:`_loop_states`: the navigation-owned positions are left out, and their
    columns of the target are 0), through the design's motors, and the fit is held to
    rho <= rho_max at that rate.  A given ``K`` is matched as it is, with the same check.
    """
    ms = design.match
    rate = getattr(ms, "rate", None) if rate is None else rate
    opts = options or MatchOptions(starts=ms.starts)
    if rate is None:
        K_target = ms.K if ms.K is not None else lqr_target(A, B, ms.Q, ms.R, ms.bryson)
        return match_gains(law, x0, z0, p, K_target, columns, design.Lambda, design.Kd, opts)
    delay = int(getattr(ms, "delay", 0) or 0)
    rho_max = float(getattr(ms, "rho_max", None) or 0.99)
    motor = motor_loop(design, x0)
    probe = SampledMatch(np.asarray(A, float), np.asarray(B, float), float(rate), delay, motor, rho_max)
    n = law.model.n
    Kfun = linearized_gain_function(law, np.asarray(x0, float), z0, p, columns)
    keep = _loop_states(Kfun, probe, law.model.state, columns, n + n * n, opts.eps)
    Ak, Bk, mk = _restricted(probe, keep)
    K_u = None
    if ms.K is not None:
        K_target = np.asarray(ms.K, float)
    else:
        Q, R = (ms.Q, ms.R) if ms.bryson is None else bryson_weights(ms.bryson)
        Q = np.asarray(Q, float)
        Q = np.diag(Q) if Q.ndim == 1 else Q
        target = discrete_lqr_target(Ak, Bk, Q[np.ix_(keep, keep)], R, rate=rate, delay=delay, motor=mk)
        K_target = np.zeros((law.model.m, 2 * n))
        K_target[:, keep] = target.K
        K_u = target.K_u
    rho_t = _rho(probe, K_target, keep) if not delay or K_u is None else None
    if delay and K_u is not None:
        # The optimal delayed loop, with its previous-input feedback K_u.
        Ah, Bh = mk.plant(Ak, Bk) if mk is not None else (Ak, Bk)
        Ph, Ga = zoh(Ah, Bh, 1.0 / float(rate))
        Kv = mk.v_gain(K_target[:, keep]) if mk is not None else K_target[:, keep]
        m = Bk.shape[1]
        full = np.block([[Ph, Ga], [-Kv, -K_u]])
        rho_t = float(np.max(np.abs(np.linalg.eigvals(full)))) if m else None
    sampled = SampledMatch(probe.A, probe.B, float(rate), delay, motor, rho_max, rho_t, K_u)
    return match_gains(law, x0, z0, p, K_target, columns, design.Lambda, design.Kd, opts, sampled)
