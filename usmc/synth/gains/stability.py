"""Stability of the linearised closed loop, continuous and sampled (ZOH)."""

from __future__ import annotations

import numpy as np


def spectral_radius(A, B, K, dt) -> float:
    """Spectral radius of the sampled (ZOH) linearised loop x+ = (Phi - Gamma K) x."""
    n, m = B.shape
    Mx = np.zeros((n + m, n + m))
    Mx[:n, :n], Mx[:n, n:] = A, B
    import scipy.linalg  # lazily: 180 ms of import time

    E = scipy.linalg.expm(Mx * dt)
    Phi, Gam = E[:n, :n], E[:n, n:]
    return float(np.max(np.abs(np.linalg.eigvals(Phi - Gam @ K))))
