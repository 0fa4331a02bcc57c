"""Adaptive term of the USMC law (thesis eq 38-43): parameter estimates as controller state.

With a the estimated parameters and ã = â - a, V = 1/2 s^T M s + 1/2 ã^T Γ ã and
tau = M̂ q_r_ddot + Ĉ q_r_dot + Ĝ - Kd s give V_dot = s^T Y ã - s^T Kd s + ã^T Γ â_dot, with
the regressor Y = d(M q_r_ddot + C q_r_dot + G)/da (q_r_dot, q_r_ddot held fixed), so
â_dot = -Γ^-1 Y^T s makes V_dot = -s^T Kd s (eq 42's sign, :data:`LYAPUNOV_SIGN`).  Estimates
are projected onto [lower, upper] by freezing the rate at a bound that it would cross.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from usmc.errors import DesignError

#: Sign s_a of the adaptation law â_dot = s_a Γ^-1 Y^T s derived from the Lyapunov function (eq 42).
LYAPUNOV_SIGN = -1.0


@dataclass(frozen=True)
class AdaptiveOptions:
    """Which parameters are estimated, with gains Γ (diagonal), bounds and the law's sign."""

    parameters: tuple = ()
    gamma: tuple = ()
    lower: tuple | None = None
    upper: tuple | None = None
    sign: float = LYAPUNOV_SIGN


def estimate_symbols(model, options: AdaptiveOptions) -> tuple[list, ca.SX]:
    """Symbols â of the estimates and the parameter vector with them in place of a."""
    p = model.symbols.p
    if not options.parameters:
        return [], p
    a_syms = [ca.SX.sym(f"a:{name}") for name in options.parameters]
    pa = ca.SX(p)
    for name, sym in zip(options.parameters, a_syms):
        pa[model.parameters.index(name)] = sym
    return a_syms, pa


def regressor(model, options: AdaptiveOptions) -> tuple[ca.Function, ca.SX, ca.SX, ca.SX]:
    """Y(q, q_dot, q_r_dot, q_r_ddot, p) = d(M q_r_ddot + C q_r_dot + G)/da, as a Function and SX.

    Raises
    ------
    DesignError
        When M q_r_ddot + C q_r_dot + G is not linear in an estimated parameter.
    """
    s, d, n = model.symbols, model.dynamics, model.n
    qrd_s, qrdd_s = ca.SX.sym("qr_dot", n), ca.SX.sym("qr_ddot", n)
    h = ca.mtimes(d.M, qrdd_s) + ca.mtimes(d.C, qrd_s) + d.G
    pa_syms = ca.vertcat(*[s.p[model.parameters.index(name)] for name in options.parameters])
    Y = ca.jacobian(h, pa_syms)
    for j, name in enumerate(options.parameters):
        if ca.depends_on(Y, pa_syms[j]):
            raise DesignError(f"adaptive parameter {name!r}: M q_r_ddot + C q_r_dot + G is not linear in it")
    fn = ca.Function("Y", [s.q, s.q_dot, qrd_s, qrdd_s, s.p], [Y], ["q", "q_dot", "qr_dot", "qr_ddot", "p"], ["Y"])
    return fn, Y, qrd_s, qrdd_s


def adaptation_rates(Y: ca.SX, s_vec: ca.SX, a_syms: list, options: AdaptiveOptions) -> list:
    """â_dot = s_a Γ^-1 Y^T s, projected onto the bounds."""
    adot = options.sign * ca.mtimes(Y.T, s_vec) / np.asarray(options.gamma, float)
    rates = []
    for j in range(len(options.parameters)):
        rate = adot[j]
        if options.lower is not None:
            rate = ca.if_else(ca.logic_and(a_syms[j] <= options.lower[j], rate < 0), 0, rate)
        if options.upper is not None:
            rate = ca.if_else(ca.logic_and(a_syms[j] >= options.upper[j], rate > 0), 0, rate)
        rates.append(rate)
    return rates
