"""Uncertainty of a fit: covariance, residual whiteness, measurement noise (docs/identify.md).

At the optimum w* of min |r(w)|^2 subject to c(w) = 0, with J = dr/dw and G = dc/dw, let
D scale w (|w_i| or 1) and Z be an orthonormal basis of the null space of G D (scipy's
``null_space``; Z = I without constraints).  The directions the data can move are w = D Z z, and
with A = (J D Z)^T (J D Z), N residuals and p = dim z free unknowns (parameters plus the
initial states of every segment, less the continuity constraints):

* Gauss-Newton: sigma^2 = SSR / (N - p), cov(w) = sigma^2 D Z A^{-1} Z^T D;
* Newey-West (residuals correlated in time): cov(w) = D Z A^{-1} B A^{-1} Z^T D with
  B = N / (N - p) sum over lags |l| <= L of (1 - |l| / (L + 1)) sum_t g_t g_{t-l}^T, the
  scores g_t = (J D Z)_t^T r_t summed within each measured series, L = floor(4 (n / 100)^{2/9}).

Whiteness is the Ljung-Box test of each series' residuals, Q = n (n + 2) sum_{l=1}^{L} rho_l^2
/ (n - l) against chi^2(L), L = min(20, n // 5); the residuals count as white when every p-value
is above 0.05 / (number of series) (Bonferroni).

The measurement noise of a series is estimated from the data alone: with e_k = y_k - (a y_{k-1}
+ b y_{k+1}) the deviation from the straight line through the neighbours (a + b = 1, exact for
uneven spacing), E e_k^2 = sigma^2 (1 + a^2 + b^2) for white noise, plus the signal's curvature,
which only makes the estimate larger (the von Neumann estimator of the noise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Level of the whiteness test over all series together.
WHITENESS_LEVEL = 0.05

#: Condition number of the scaled, reduced Jacobian above which parameters count as not identifiable.
IDENTIFIABLE_COND = 1e10


@dataclass(frozen=True)
class Covariance:
    """cov(w) by both rules, or why there is none; ``dof`` = N - p."""

    gauss_newton: np.ndarray | None
    newey_west: np.ndarray | None
    dof: int
    reason: str | None


def covariance(J: np.ndarray, G: np.ndarray, r: np.ndarray, w: np.ndarray, series) -> Covariance:
    """Covariance of w at the optimum by Gauss-Newton and Newey-West (module docstring)."""
    from scipy.linalg import null_space

    n_res, n_w = J.shape
    D = np.where(np.abs(w) > 0, np.abs(w), 1.0)
    Jd = J * D
    Z = null_space(G * D) if G.shape[0] else np.eye(n_w)
    JZ = Jd @ Z
    p = JZ.shape[1]
    dof = n_res - p
    if dof <= 0:
        return Covariance(None, None, dof, f"no residual degrees of freedom ({n_res} residuals for {p} unknowns)")
    scale = np.linalg.norm(JZ, axis=0)
    if np.any(scale == 0):
        return Covariance(None, None, dof, "the outputs do not depend on every fitted unknown (a zero Jacobian column)")
    cond = np.linalg.cond(JZ / scale)
    if not cond < IDENTIFIABLE_COND:
        return Covariance(
            None,
            None,
            dof,
            f"parameters not identifiable from these data (scaled Jacobian condition number {cond:.2g})",
        )
    A_inv = np.linalg.inv(JZ.T @ JZ)
    back = D[:, None] * Z
    gn = float(r @ r) / dof * back @ A_inv @ back.T
    B = np.zeros((p, p))
    for s in series:
        g = JZ[s.start : s.stop] * r[s.start : s.stop, None]
        n = g.shape[0]
        lags = int(math.floor(4.0 * (n / 100.0) ** (2.0 / 9.0)))
        B += g.T @ g
        for lag in range(1, min(lags, n - 1) + 1):
            gamma = g[lag:].T @ g[:-lag]
            B += (1.0 - lag / (lags + 1.0)) * (gamma + gamma.T)
    B *= n_res / dof
    nw = back @ A_inv @ B @ A_inv @ back.T
    return Covariance(gn, nw, dof, None)


def ljung_box(residual: np.ndarray) -> tuple[float, int]:
    """p-value and lag count of the Ljung-Box test of one series (module docstring)."""
    from scipy.stats import chi2

    e = residual - residual.mean()
    n = e.size
    lags = min(20, n // 5)
    denom = float(e @ e)
    if lags < 1 or denom == 0.0:
        return 1.0, lags
    rho = np.array([float(e[lag:] @ e[:-lag]) / denom for lag in range(1, lags + 1)])
    q = n * (n + 2) * float(np.sum(rho**2 / (n - np.arange(1, lags + 1))))
    return float(chi2.sf(q, lags)), lags


def noise_level(t: np.ndarray, y: np.ndarray) -> float | None:
    """Measurement noise of a series from the data alone (module docstring); None under 3 rows."""
    if y.size < 3:
        return None
    h0, h1 = t[1:-1] - t[:-2], t[2:] - t[1:-1]
    a, b = h1 / (h0 + h1), h0 / (h0 + h1)
    e = y[1:-1] - (a * y[:-2] + b * y[2:])
    return float(math.sqrt(np.mean(e**2 / (1.0 + a**2 + b**2))))
