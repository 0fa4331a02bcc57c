"""Minimising |r(w)|^2 subject to c(w) = 0 and bounds on theta (docs/identify.md).

Without constraints (static rows, single shooting) this is Gauss-Newton in a trust region with
bounds, scipy's ``least_squares`` (method ``trf``).  With the continuity constraints of multiple
shooting it is the generalised Gauss-Newton method of Bock (1983), the method multiple shooting
for parameter estimation was made with: at w, in scaled unknowns w = D z (D = |first guess| or
1), the step solves the linearised problem min |r + J D dz|^2 s.t. c + G D dz = 0,

    [D J^T J D + mu I   D G^T] [dz]   [-D J^T r]
    [G D                0    ] [nu] = [-c      ]

(mu = 0 unless the matrix is singular), and is shortened until the exact penalty
phi = 1/2 |r|^2 + rho |c|_1 (rho > |nu|_inf) decreases by an Armijo fraction of its predicted
decrease and theta stays inside its bounds.  It stops when the step no longer changes z
(|dz|_inf < 1e-10 (1 + |z|_inf)) with |c|_inf at rounding, which near a small-residual optimum
it reaches at a linear rate that is nearly quadratic.  ``converged`` is this test met.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usmc.synth.identify.problem import Problem


@dataclass(frozen=True)
class Solution:
    """The optimum, and the optimiser's account of its stop."""

    w: np.ndarray
    converged: bool
    message: str
    iterations: int


def evaluate(problem: Problem, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """r, J, c, G at w."""
    out = problem.evaluate(np.asarray(w, dtype=float))
    return out["r"], out["J"], out["c"], out["G"]


def solve(problem: Problem, max_evaluations: int) -> Solution:
    """Single shooting by ``least_squares``; multiple shooting by generalised Gauss-Newton."""
    return _ggn(problem, max_evaluations) if problem.constrained else _trf(problem, max_evaluations)


def _trf(problem: Problem, max_evaluations: int) -> Solution:
    from scipy.optimize import least_squares

    cache: dict = {}

    def at(w):
        key = tuple(np.asarray(w, dtype=float))
        if key not in cache:
            cache.clear()
            cache[key] = evaluate(problem, np.array(key))
        return cache[key]

    def residual(w):
        r = at(w)[0]
        return r if np.all(np.isfinite(r)) else np.full(r.shape, 1e150)

    sol = least_squares(
        residual,
        problem.w0,
        jac=lambda w: np.nan_to_num(at(w)[1]),
        bounds=(problem.lower, problem.upper),
        method="trf",
        x_scale="jac",
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
        max_nfev=max_evaluations,
    )
    return Solution(np.asarray(sol.x, dtype=float), bool(sol.status > 0), str(sol.message), int(sol.nfev))


def _merit(r: np.ndarray, c: np.ndarray, rho: float) -> float:
    value = 0.5 * float(r @ r) + rho * float(np.sum(np.abs(c)))
    return value if np.isfinite(value) else np.inf


def _ggn(problem: Problem, max_iterations: int) -> Solution:
    w = problem.w0.copy()
    D = np.where(np.abs(w) > 0, np.abs(w), 1.0)
    k = problem.k
    r, J, c, G = evaluate(problem, w)
    rho = 0.0
    for iteration in range(1, max_iterations + 1):
        Jd, Gd = J * D, G * D
        n_w, n_c = w.size, c.size
        H = Jd.T @ Jd
        K = np.block([[H, Gd.T], [Gd, np.zeros((n_c, n_c))]])
        rhs = -np.concatenate([Jd.T @ r, c])
        sol = np.linalg.lstsq(K, rhs, rcond=1e-14)[0]
        dz, nu = sol[:n_w], sol[n_w:]
        rho = max(rho, 1.5 * float(np.max(np.abs(nu))) if nu.size else 0.0, 1e-12)
        phi = _merit(r, c, rho)
        predicted = -float(dz @ (Jd.T @ r)) - rho * float(np.sum(np.abs(c)))
        dw = D * dz
        alpha = 1.0
        for i in range(k):  # stay inside the bounds of theta
            if dw[i] < 0 and np.isfinite(problem.lower[i]):
                alpha = (
                    min(alpha, 0.99 * (problem.lower[i] - w[i]) / dw[i]) if w[i] + dw[i] < problem.lower[i] else alpha
                )
            if dw[i] > 0 and np.isfinite(problem.upper[i]):
                alpha = (
                    min(alpha, 0.99 * (problem.upper[i] - w[i]) / dw[i]) if w[i] + dw[i] > problem.upper[i] else alpha
                )
        z_norm = float(np.max(np.abs(w / D)))
        if float(np.max(np.abs(dz))) < 1e-10 * (1.0 + z_norm) and (not c.size or float(np.max(np.abs(c))) < 1e-9):
            return Solution(w, True, f"Gauss-Newton step below 1e-10 after {iteration - 1} iterations", iteration)
        accepted = False
        while alpha > 1e-10:
            trial = w + alpha * dw
            r1, J1, c1, G1 = evaluate(problem, trial)
            phi1 = _merit(r1, c1, rho)
            if phi1 <= phi + 1e-4 * alpha * min(predicted, 0.0) and np.isfinite(phi1):
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            small = not c.size or float(np.max(np.abs(c))) < 1e-9
            why = "no step lowers the merit function"
            return Solution(w, small and float(np.max(np.abs(dz))) < 1e-6 * (1.0 + z_norm), why, iteration)
        w, r, J, c, G = trial, r1, J1, c1, G1
    return Solution(w, False, f"{max_iterations} Gauss-Newton iterations without convergence", max_iterations)
