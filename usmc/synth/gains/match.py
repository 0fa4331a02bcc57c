"""Gain matching: choose Kd, Lambda so the linearised USMC law equals an LQR design.

The thesis did this by hand with Maple's ``solve`` (chapter 3 end, eq 62; eq 96-98; eq 120-125;
Appendix B/C).  Here (docs/design-file.md):

1. K_lin(Kd, Lambda) = -du/dx of the closed-loop law at the operating point, by AD
   (convention u = -K (x - x_d)).  Tracked coordinates whose state columns are not matched
   follow the actual state in the law (the thesis's psi_d = psi, after eq 98), so the
   navigational loop, not the inner law, owns those gains.
2. K_target from python-control's ``lqr(A, B, Q, R)`` (Q, R given, or Bryson's rule
   Q = diag(1/x_max^2), R = diag(1/u_max^2), eq 120), or given directly (eq 122).
3. IPOPT (casadi.nlpsol) minimises 1/2 ||K_lin - K_target||^2 over the chosen columns with
   Lambda_i >= eps and sym(Kd) >= eps I by construction: Kd = L L^T + eps I + (S - S^T), L
   lower triangular, S strictly lower (Kd need not be symmetric).  Several seeded starts; the
   best is returned, and ``exact`` says whether the residual is within tolerance.  A best fit
   is never reported as a match.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from usmc.synth.law.usmc import pack_gains
from usmc.synth.motion.trajectory import ORDER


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


def lqr_target(A, B, Q=None, R=None, bryson=None):
    """K of python-control's continuous LQR (u = -K x); Bryson's rule if ``bryson`` is given."""
    import control

    if bryson is not None:
        Q = np.diag(1.0 / np.asarray(bryson["x_max"], float) ** 2)
        R = np.diag(1.0 / np.asarray(bryson["u_max"], float) ** 2)
    K, _, _ = control.lqr(A, B, Q, R)
    return np.asarray(K, float)


def linearized_gain_function(law, x0, z0, p, columns) -> ca.Function:
    """``K_lin(k) -> K`` (m x 2n): -du/dx of the law at x0, as a CasADi Function of the gains.

    Desired values of tracked coordinates are held at x0, except for state columns not in
    ``columns``, which follow the actual state.
    """
    model = law.model
    n, _m = model.n, model.m
    X = ca.SX.sym("x", 2 * n)
    k = ca.SX.sym("k", n + n * n)
    dx = X - x0
    r = []
    for level in range(ORDER):
        for c in law.tracked:
            i = model.coordinates.index(c)
            if level == 0:
                name, base = c, x0[i]
                r.append(base + (dx[i] if name not in columns else 0))
            elif level == 1:
                name, base = c + "_dot", x0[n + i]
                r.append(base + (dx[n + i] if name not in columns else 0))
            else:
                r.append(ca.SX(0))
    if law.free_reference == "trajectory":
        # The free coordinates' references are held at the operating point.
        r += [ca.SX(x0[model.coordinates.index(c)]) for c in law.free]
        r += [ca.SX(x0[n + model.coordinates.index(c)]) for c in law.free]
    u = law.function(X, ca.vertcat(*r), z0, k, p)[0]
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


def match_gains(
    law, x0, z0, p, K_target, columns, Lambda0=None, Kd0=None, options: MatchOptions | None = None
) -> MatchResult:
    """Solve K_lin(Kd, Lambda) = K_target on ``columns`` by IPOPT (see module docstring)."""
    opts = options or MatchOptions()
    model = law.model
    n = model.n
    cols = [model.state.index(c) for c in columns]
    Kfun = linearized_gain_function(law, np.asarray(x0, float), z0, p, columns)
    nv = n + n * (n + 1) // 2 + n * (n - 1) // 2
    v = ca.SX.sym("v", nv)
    lam, Kd = _decision_to_gains(v, n, opts.eps)
    k = ca.vertcat(lam, ca.reshape(Kd.T, n * n, 1))
    err = (Kfun(k) - ca.DM(K_target))[:, cols]
    obj = 0.5 * ca.sumsqr(err)
    solver = ca.nlpsol("match", "ipopt", {"x": v, "f": obj}, {"ipopt": dict(opts.ipopt), "print_time": False})
    lbx = np.r_[np.full(n, opts.eps), np.full(nv - n, -np.inf)]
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
    scale = max(1.0, float(np.max(np.abs(np.asarray(K_target)[:, cols])))) if cols else 1.0
    best = None
    history = []
    for start in starts:
        sol = solver(x0=start, lbx=lbx)
        stats = solver.stats()
        vv = np.array(sol["x"]).ravel()
        lam_v, Kd_v = _decision_to_gains(vv, n, opts.eps)
        K_lin = np.array(Kfun(pack_gains(lam_v, Kd_v)))
        res = float(np.max(np.abs((K_lin - K_target)[:, cols]))) if cols else 0.0
        history.append(
            {
                "objective": float(sol["f"]),
                "residual": res,
                "status": stats["return_status"],
                "iterations": stats["iter_count"],
            }
        )
        if best is None or res < best[0]:
            best = (res, lam_v, Kd_v, K_lin, stats)
        if res <= opts.exact_tol * scale:
            break
    res, lam_v, Kd_v, K_lin, stats = best
    return MatchResult(
        success=bool(stats["success"]),
        exact=res <= opts.exact_tol * scale,
        residual=res,
        Lambda=lam_v,
        Kd=Kd_v,
        K_target=np.asarray(K_target, float),
        K_linearized=K_lin,
        stats={"return_status": stats["return_status"], "iterations": stats["iter_count"], "starts": history},
    )
