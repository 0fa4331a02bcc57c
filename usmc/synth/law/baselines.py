"""Baseline controllers for comparison: linear state feedback and partial feedback linearisation.

* Linear: u = u* - K (x - x_d) with K the USMC law's linearisation (or the LQR target of a
  matched design), x_d = desired (q, q_dot) of every coordinate.
* Collocated PFL (Spong; thesis eq 45): for a simply underactuated model (B = [B_a; 0] after
  a row permutation, B_a invertible) the actuated coordinates follow
  q_a_ddot = v = q_a_d_ddot + kd (q_a_d_dot - q_a_dot) + kp (q_a_d - q_a); the unactuated
  ones move as q_u_ddot = -M_uu^-1 (M_ua v + h_u) and tau_a = M_aa v + M_au q_u_ddot + h_a,
  h = C q_dot + G + Cd q_dot.  kp = kd = 0 is the thesis's open-loop form.
* Non-collocated PFL (thesis eq 47): q_u_ddot = v_u, q_a_ddot = -M_ua^-1 (M_uu v_u + h_u),
  tau_a = M_aa q_a_ddot + M_au v_u + h_a; needs as many actuated as unactuated coordinates.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from usmc.errors import DesignError

#: Seed and number of random configurations at which B's zero rows are found.
SPLIT_SEED = 0
SPLIT_SAMPLES = 4


def simply_underactuated_split(model, p0):
    """(actuated rows, unactuated rows) if B = [B_a; 0] up to a row permutation, else DesignError.

    A row counts as unactuated when it is zero at :data:`SPLIT_SAMPLES` seeded configurations at
    the parameters ``p0`` (the model's defaults when called from :func:`pfl_expression`).
    """
    fB = model.dynamics.functions["B"]
    rng = np.random.default_rng(SPLIT_SEED)
    zero_rows: set[int] | None = None
    for _ in range(SPLIT_SAMPLES):
        B = np.array(fB(rng.uniform(-1, 1, model.n), p0))
        rows = {i for i in range(model.n) if np.all(np.abs(B[i]) < 1e-14)}
        zero_rows = rows if zero_rows is None else zero_rows & rows
    zero_rows = zero_rows or set()
    act = [i for i in range(model.n) if i not in zero_rows]
    if len(act) != model.m:
        raise DesignError(
            f"partial feedback linearisation needs a simply underactuated model (inputs on {model.m} coordinates "
            f"only); {model.name!r} has inputs or reactions on {', '.join(model.coordinates[i] for i in act)}"
        )
    return act, sorted(zero_rows)


def pfl_expression(model, kind: str, qdes, vdes, ades, p, kp: float = 0.0, kd: float = 0.0):
    """u of collocated (``"collocated"``) or non-collocated PFL as SX in the model's q, q_dot.

    Parameters
    ----------
    qdes, vdes, ades : SX (n)
        Desired positions, rates and accelerations of every coordinate.
    p : SX
        The parameter vector the controller uses.
    """
    s, d = model.symbols, model.dynamics
    q, qd = s.q, s.q_dot
    sub = lambda e: ca.substitute(e, s.p, p)
    M, C, G, Cd, B = (sub(e) for e in (d.M, d.C, d.G, d.Cd, d.B))
    act, una = simply_underactuated_split(model, model.p_vector())
    h = ca.mtimes(C, qd) + G + ca.mtimes(Cd, qd)
    Maa, Mau, Mua, Muu = M[act, act], M[act, una], M[una, act], M[una, una]
    ha, hu = h[act], h[una]
    if kind == "collocated":
        v = ades[act] + kd * (vdes[act] - qd[act]) + kp * (qdes[act] - q[act])
        qdd_u = -ca.solve(Muu, ca.mtimes(Mua, v) + hu)
        tau_a = ca.mtimes(Maa, v) + ca.mtimes(Mau, qdd_u) + ha
    elif kind == "noncollocated":
        if len(act) != len(una):
            raise DesignError("non-collocated PFL needs as many actuated as unactuated coordinates")
        v = ades[una] + kd * (vdes[una] - qd[una]) + kp * (qdes[una] - q[una])
        qdd_a = -ca.solve(Mua, ca.mtimes(Muu, v) + hu)
        tau_a = ca.mtimes(Maa, qdd_a) + ca.mtimes(Mau, v) + ha
    else:
        raise DesignError(f"unknown PFL kind {kind!r}")
    return ca.solve(B[act, :], tau_a)
