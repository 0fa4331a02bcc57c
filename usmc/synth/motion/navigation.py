"""Navigational outer loop (thesis chapter 4, eq 64-75; Kanayama 1990), extended.

Posture error in the body frame (eq 65)::

    [e_d, e_l] = R(phi) [X_d - X, Y_d - Y],   phi_e = phi_d - phi,

its rates for commanded (v, omega) (eq 66)::

    e_d_dot = omega e_l - v + v_d cos(phi_e),   e_l_dot = -omega e_d + v_d sin(phi_e),
    phi_e_dot = phi_d_dot - omega,

and the law of eq 72 (k4 = k5 = 0 is Kanayama's eq 70)::

    v     = v_d cos(phi_e) + k1 e_d + k4 e_d e_l^2,
    omega = phi_d_dot + v_d (k2 e_l + k3 sin(phi_e)) + k5 sin(phi_e) e_l^2.

With V = e_d^2/2 + e_l^2/2 + (1 - cos(phi_e))/k2 (eq 68 prints /k^2: a typo, it must be k2)
V_dot = -k1 e_d^2 - k3/k2 v_d sin^2(phi_e) - k4 e_d^2 e_l^2 - k5/k2 sin^2(phi_e) e_l^2 (eq 73
prints the last term without the square on sin and e_l: it is -k5 sin(phi_e)^2 e_l^2 / k2).
The Appendix A m-file implements v = ... + k4 e_l^2 and omega = ... + k2 k5 sin(phi_e) e_l^2
instead (``law = "lateral-bias"``, alias ``"mfile"``), which is not eq 72 unless k4 = k5 = 0;
eq 72 itself is ``law = "lyapunov"`` (alias ``"eq72"``).  The ``[navigation]`` table is
:class:`~usmc.synth.design.spec.NavigationSpec`.

(v, omega) become desired rates of the tracked coordinates through the model's rolling
constraints, inverted (eq 88 for the wheel, eq 92 for the Segbot, from the same code):
v = X_dot cos(h) + Y_dot sin(h) and omega = h_dot with h the heading expression.

Desired accelerations of the tracked coordinates (``acceleration``):
``commanded`` d/dt of the law with the error rates of eq 66 at the commanded (v, omega)
(the m-file's form), ``zero``, or ``exact`` (error rates along the true motion).
"""

from __future__ import annotations

from enum import Enum

import casadi as ca

from usmc.errors import DesignError

__all__ = [
    "NavigationAcceleration",
    "NavigationLaw",
    "error_rates",
    "lyapunov",
    "navigation_law",
    "posture_error",
    "rate_map",
]


class NavigationLaw(str, Enum):
    """The outer loop's (v, omega) law.

    ``lyapunov`` (alias ``eq72``): eq 72, whose V_dot is the corrected eq 73 (negative
    semi-definite); ``lateral-bias`` (alias ``mfile``): the Appendix A m-file's variant, which
    adds k4 e_l^2 to v (a bias from the lateral error alone) and k2 k5 sin(phi_e) e_l^2 to omega.
    """

    LYAPUNOV = "lyapunov"
    LATERAL_BIAS = "lateral-bias"

    @classmethod
    def _missing_(cls, value):
        target = {"eq72": "lyapunov", "mfile": "lateral-bias"}.get(value)
        return cls(target) if target is not None else None

    def __str__(self) -> str:
        return str(self.value)


class NavigationAcceleration(str, Enum):
    """Desired accelerations of the tracked coordinates under navigation."""

    COMMANDED = "commanded"
    ZERO = "zero"
    EXACT = "exact"

    def __str__(self) -> str:
        return str(self.value)


def posture_error(X, Y, phi, Xd, Yd, phid):
    """(e_d, e_l, phi_e) of eq 65."""
    c, s = ca.cos(phi), ca.sin(phi)
    return c * (Xd - X) + s * (Yd - Y), -s * (Xd - X) + c * (Yd - Y), phid - phi


def navigation_law(e_d, e_l, phi_e, v_d, w_d, k, law: str = "lyapunov"):
    """(v, omega) of eq 72 (``lyapunov``) or the Appendix A m-file's variant (``lateral-bias``)."""
    k1, k2, k3, k4, k5 = k
    if NavigationLaw(law) is NavigationLaw.LYAPUNOV:
        v = v_d * ca.cos(phi_e) + k1 * e_d + k4 * e_d * e_l**2
        w = w_d + v_d * (k2 * e_l + k3 * ca.sin(phi_e)) + k5 * ca.sin(phi_e) * e_l**2
    else:
        v = v_d * ca.cos(phi_e) + k1 * e_d + k4 * e_l**2
        w = w_d + v_d * (k2 * e_l + k3 * ca.sin(phi_e)) + k2 * k5 * ca.sin(phi_e) * e_l**2
    return v, w


def error_rates(e_d, e_l, phi_e, v, w, v_d, w_d):
    """Eq 66: rates of the posture error when the body moves with (v, omega)."""
    return w * e_l - v + v_d * ca.cos(phi_e), -w * e_d + v_d * ca.sin(phi_e), w_d - w


def lyapunov(e_d, e_l, phi_e, k2):
    """Eq 68 with the corrected weight 1/k2."""
    return 0.5 * e_d**2 + 0.5 * e_l**2 + (1 - ca.cos(phi_e)) / k2


def rate_map(model, tracked, heading: str):
    """Expressions v(q, q_dot), omega(q, q_dot) of the rolling constraints and their inverse.

    Returns (h, V, W, solve) where h is the heading SX, V, W the body speed and turn rate
    as SX of the model's symbols, and ``solve(v, w)`` the tracked coordinates' rates (SX)
    with the free coordinates' rates at their actual values.
    """
    s = model.symbols
    if len(model.eliminated) != 2:
        raise DesignError(
            f"navigation needs a model with two eliminated planar coordinates (X, Y); "
            f"{model.name!r} has {list(model.eliminated)}"
        )
    if heading not in s:
        raise DesignError(f"navigation heading {heading!r} is not a coordinate or definition of {model.name!r}")
    h = s[heading]
    if ca.depends_on(h, s.q_dot):
        raise DesignError(f"navigation heading {heading!r} must depend on positions only")
    rates = model.eliminated_rates
    V = rates[0] * ca.cos(h) + rates[1] * ca.sin(h)
    W = ca.jtimes(h, s.q, s.q_dot)
    iT = [model.coordinates.index(c) for c in tracked]
    if len(iT) != 2:
        raise DesignError("navigation maps (v, omega) to exactly two tracked coordinates")
    qdT = ca.vertcat(*[s.q_dot[i] for i in iT])
    VW = ca.vertcat(V, W)
    J = ca.jacobian(VW, qdT)
    if ca.depends_on(J, s.q_dot):
        raise DesignError("the rolling constraints must be linear in the velocities")
    rest = ca.substitute(VW, qdT, ca.SX.zeros(2))

    def solve(v, w):
        return ca.solve(J, ca.vertcat(v, w) - rest)

    return h, V, W, solve
