"""Dead reckoning of the eliminated coordinates through the model's rolling constraints (thesis eq 106).

The model's constraint map qe_dot = A(q) q_dot (``functions["qe_dot"]`` of its dynamics) is
linear in the rates, so over one sample the increment of the position estimates is

    qe_k = qe_{k-1} + dt A(q_mid) (q_k - q_{k-1}) / dt,   q_mid = (q_{k-1} + q_k) / 2,

the midpoint rule on the wheel angle increments (for the Segbot: the axle travels R/2 (dpsi_r +
dpsi_l) along the heading phi = R (psi_r - psi_l) / W taken at mid-sample), which uses the
encoders' positions and not the noisier speed estimates.  The heading is the model's definition
(``[navigation] heading``) at q_k.
"""

from __future__ import annotations

import casadi as ca


def reckoning_function(model, heading: str | None = None) -> ca.Function:
    """``reckon(q_prev, q, qe, p) -> (qe_next, heading)`` (module docstring)."""
    n, ne = model.n, len(model.eliminated)
    s = model.symbols
    q_prev, q, qe, p = ca.SX.sym("q_prev", n), ca.SX.sym("q", n), ca.SX.sym("qe", ne), ca.SX.sym("p", s.p.shape[0])
    if ne:
        rates = model.dynamics.functions["qe_dot"](0.5 * (q_prev + q), q - q_prev, p)
        qe_next = qe + rates
    else:
        qe_next = qe
    h = ca.SX(0) if heading is None else ca.substitute(ca.substitute(s[heading], s.q, q), s.p, p)
    return ca.Function("reckon", [q_prev, q, qe, p], [qe_next, h], ["q_prev", "q", "qe", "p"], ["qe_next", "heading"])
