"""How logged inputs were applied between samples: the input hold (docs/identify.md).

A time series logs the input u_k at the sample times t_k only; the fit needs u(t) between them.
Over interval k (h_k = t_{k+1} - t_k) the input is the polynomial in s = t - t_k in [0, h_k]::

    u(t_k + s) = c0 + c1 s + c2 s^2 + c3 s^3

* ``zoh`` (zero-order hold): c0 = u_k. What a digital controller applies: its command is
  written to the DAC or PWM at t_k and held until the next update, so the log is exact.
* ``linear``: c1 = (u_{k+1} - u_k) / h_k, the straight line between samples (error O(h^2 u'')).
* ``cubic``: the not-a-knot cubic spline through all samples (scipy's ``CubicSpline``, error
  O(h^4 u'''')), for a sampled continuous signal such as a function generator's output.

Held with the wrong rule, a smooth input is shifted by about h/2 (zoh of a sampled sine): the
fitted parameters absorb the shift and are biased by more than their standard errors.
"""

from __future__ import annotations

import numpy as np

#: The holds ``usmc identify`` offers, the default first.
HOLDS = ("zoh", "linear", "cubic")


def hold_coefficients(t: np.ndarray, U: np.ndarray, hold: str) -> np.ndarray:
    """Coefficients (c0, c1, c2, c3) of u on every interval, shape (4, m, n - 1).

    ``t`` has the n sample times (strictly increasing), ``U`` the inputs, shape (m, n).
    """
    if hold not in HOLDS:
        raise ValueError(f"hold {hold!r} (expected one of {', '.join(HOLDS)})")
    m, n = U.shape
    c = np.zeros((4, m, max(n - 1, 0)))
    if n < 2:
        return c
    h = np.diff(t)
    c[0] = U[:, :-1]
    if hold == "linear" or (hold == "cubic" and n == 2):
        c[1] = np.diff(U, axis=1) / h
    elif hold == "cubic":
        from scipy.interpolate import CubicSpline

        spline = CubicSpline(t, U, axis=1, bc_type="not-a-knot")
        # spline.c[i] multiplies s^(3 - i); shape (4, n - 1, m)
        for power in range(4):
            c[power] = spline.c[3 - power].T
    return c
