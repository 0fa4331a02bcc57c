"""Which gains among the exact matches: the one nearest the design's start.

The match K_lin(k) = K_target on the chosen columns (:mod:`usmc.synth.gains.match`) rarely fixes
all n + n^2 gains k = (diag Lambda, Kd): the equations r(k) = vec(K_lin(k) - K_target)[cols]
have a Jacobian J of rank rho < n + n^2, so the exact solutions form a manifold of dimension
n + n^2 - rho (5 for the Segbot: its wheel gains act only on columns the navigational loop
owns).  Any optimiser's pick on it depends on rounding.  usmc picks, by a stated criterion, the
exact match nearest the start k_0 (the design's ``[gains]``, else Lambda = 1, Kd = I)::

    k* = argmin 1/2 ||k - k_0||^2   subject to   r(k) = 0,

found by the Gauss-Newton projection (minimum-norm Newton steps plus the pull to k_0 in the
null space of J)::

    k <- k - J^+ r(k) - (I - J^+ J)(k - k_0),

whose fixed points are exactly the first-order conditions r = 0, (I - J^+ J)(k - k_0) = 0.  It
starts at k_0, so no start, seed or thread count enters; J^+ is the SVD pseudo-inverse with the
rank cut at :data:`RANK_RTOL` of the largest singular value (the Segbot's gap is 0.74 to 7e-17).
Where no exact match exists the same iteration is Gauss-Newton on 1/2 ||r||^2 and stops at the
least-squares point nearest k_0 in the same sense.  docs/design-file.md states the criterion.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

#: Singular values of J below this fraction of the largest one count as zero.
RANK_RTOL = 1e-8
#: The projection stops when a step is below this, relative to max(1, |k|).
STEP_TOL = 1e-13
MAX_ITER = 200


@dataclass(frozen=True)
class Projection:
    """The result of :func:`project`.

    Attributes
    ----------
    k : array
        The gains reached.
    residual : float
        max |r(k)|.
    rank : int
        Rank of J at k; the solution family has dimension ``len(k) - rank``.
    stationarity : float
        |(I - J^+ J)(k - k_0)|, 0 at the criterion's optimum.
    distance : float
        |k - k_0|.
    iterations : int
    converged : bool
    """

    k: np.ndarray
    residual: float
    rank: int
    stationarity: float
    distance: float
    iterations: int
    converged: bool

    @property
    def family_dimension(self) -> int:
        return len(self.k) - self.rank


def residual_function(K_lin: ca.Function, K_target: np.ndarray, cols: list) -> ca.Function:
    """``rj(k) -> (r, J)``: r = vec(K_lin(k) - K_target) on ``cols``, J = dr/dk."""
    k = ca.SX.sym("k", K_lin.size1_in(0))
    r = ca.vec((K_lin(k) - ca.DM(np.asarray(K_target, float)))[:, cols])
    return ca.Function("rj", [k], [r, ca.jacobian(r, k)], ["k"], ["r", "J"])


def _pinv_parts(J: np.ndarray):
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    rank = int(np.sum(s > RANK_RTOL * s[0])) if s.size and s[0] > 0 else 0
    return U[:, :rank], s[:rank], Vt[:rank], rank


def at_point(rj: ca.Function, k0: np.ndarray, k: np.ndarray, converged: bool = True, iterations: int = 0) -> Projection:
    """The :class:`Projection` data (residual, rank, stationarity) of the gains ``k``."""
    out = rj(k=k)
    r, J = np.array(out["r"], float).ravel(), np.array(out["J"], float)
    _, _, Vt, rank = _pinv_parts(J)
    dk = np.asarray(k, float) - np.asarray(k0, float)
    stat = float(np.linalg.norm(dk - Vt.T @ (Vt @ dk)))
    res = float(np.max(np.abs(r))) if r.size else 0.0
    return Projection(np.asarray(k, float), res, rank, stat, float(np.linalg.norm(dk)), iterations, converged)


def project(rj: ca.Function, k0: np.ndarray, k_init: np.ndarray | None = None) -> Projection:
    """The exact (or least-squares) match nearest ``k0``, from ``k_init`` (default ``k0``); module docstring.

    Each step is backtracked (halved up to 30 times) until 1/2 |r|^2 decreases by at least half
    of the decrease the linear model predicts, so that a far start cannot diverge.
    """
    k0 = np.asarray(k0, float)
    k = np.array(k0 if k_init is None else k_init, float)

    def evaluate(kk):
        out = rj(k=kk)
        return np.array(out["r"], float).ravel(), np.array(out["J"], float)

    r, J = evaluate(k)
    converged = False
    it = 0
    for it in range(1, MAX_ITER + 1):
        U, s, Vt, rank = _pinv_parts(J)
        Ur = U.T @ r
        d_r = -Vt.T @ (Ur / s) if rank else np.zeros_like(k)
        dk = k - k0
        d_n = -(dk - Vt.T @ (Vt @ dk))
        f, predicted = float(r @ r), float(Ur @ Ur)
        alpha = 1.0
        for _ in range(30):
            step = alpha * (d_r + d_n)
            r_new, J_new = evaluate(k + step)
            tiny = 1e-28 * max(1.0, f)
            if np.all(np.isfinite(r_new)) and float(r_new @ r_new) <= f - 0.5 * alpha * predicted + tiny + f * 1e-12:
                break
            alpha *= 0.5
        else:
            break
        k = k + step
        r, J = r_new, J_new
        if np.max(np.abs(step)) <= STEP_TOL * max(1.0, float(np.max(np.abs(k)))):
            converged = True
            break
    return at_point(rj, k0, k, converged, it)
