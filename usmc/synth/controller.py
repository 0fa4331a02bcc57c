"""The sampled controller step: trajectory, (navigation,) USMC law and controller-state update.

``step(t, x, qe, z, p) -> (u, z_next, status)`` is the one Function that is simulated at a
sample rate and exported to C and Python (SPEC section 2, ``export``):

* t: time in s (the desired trajectory is evaluated inside, by AD of its expression);
* x = (q, q_dot) measured state, qe the reconstructed eliminated coordinates (X, Y; empty
  for holonomic models), z the controller state (integrated free references, estimates);
* p the controller's parameter vector (model order, defaults in the header);
* u the inputs, z_next = z + dt z_dot (forward Euler over the sample time dt);
* status 0 ok; 1 the underactuation solve is singular (|den| < den_tol); 2 a non-finite
  input or output.  When status != 0, u = 0 and z_next = z so the outputs stay finite.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from usmc.synth.trajectory import reference_function

STATUS_OK, STATUS_SINGULAR, STATUS_NOT_FINITE = 0, 1, 2


def step_function(syn, dt: float = 0.01, den_tol: float = 1e-9, name: str = "usmc_step") -> ca.Function:
    """Build the sampled controller step of a synthesis result (see module docstring).

    Parameters
    ----------
    syn : SynthesisResult
    dt : float
        Sample time in s (100 Hz in thesis chapter 5).
    den_tol : float
        |den| below this marks the underactuation solve singular.
    """
    design, law = syn.design, syn.law
    model = law.model
    n, ne, nz = model.n, len(model.eliminated), law.nz
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 2 * n)
    qe = ca.SX.sym("qe", ne)
    z = ca.SX.sym("z", nz)
    p = ca.SX.sym("p", len(model.parameters))
    r = reference_function(design.tracked, design.reference)(t)
    u, _, zdot, _, _, den, _ = law.function(x, r, z, ca.DM(syn.k), p)
    z_next = z + dt * zdot
    finite_in = _all_finite(ca.vertcat(t, x, qe, z, p))
    finite_out = _all_finite(ca.vertcat(u, z_next))
    singular = ca.fabs(den) < den_tol
    status = ca.if_else(ca.logic_not(finite_in), STATUS_NOT_FINITE,
                        ca.if_else(singular, STATUS_SINGULAR,
                                   ca.if_else(ca.logic_not(finite_out), STATUS_NOT_FINITE, STATUS_OK)))
    ok = status == STATUS_OK
    u_safe = ca.if_else(ok, u, ca.SX.zeros(u.shape[0]))
    z_safe = ca.if_else(ok, z_next, ca.if_else(_all_finite(z), z, ca.SX.zeros(nz))) if nz else z_next
    return ca.Function(name, [t, x, qe, z, p], [u_safe, z_safe, status],
                       ["t", "x", "qe", "z", "p"], ["u", "z_next", "status"])


def _all_finite(v: ca.SX) -> ca.SX:
    """1 iff every entry is finite (x - x == 0 is false for nan and inf)."""
    if v.shape[0] == 0:
        return ca.SX(1)
    checks = [ca.logic_and(v[i] - v[i] == 0, ca.fabs(v[i]) < np.inf) for i in range(v.shape[0])]
    out = checks[0]
    for c in checks[1:]:
        out = ca.logic_and(out, c)
    return out
