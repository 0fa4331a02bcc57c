"""Desired trajectories as CasADi expressions of t; derivatives by AD, never by hand.

A reference for the m tracked coordinates is a Function ``ref(t) -> r`` with
``r = (q_d, q_d_dot, q_d_ddot, q_d_dddot)`` stacked (4m), the layout the control law
(:mod:`usmc.synth.law.usmc`) takes.  The thesis differentiated its paths by hand (Appendix A's
``dddx``); here the derivatives are exact to machine precision at any order.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import casadi as ca

from usmc.errors import DesignError, ExpressionError

#: Number of time derivatives carried with each desired coordinate (position .. jerk).
ORDER = 4

T = ca.SX.sym("t")


def derivatives(expr: ca.SX, t: ca.SX = T, order: int = ORDER) -> list[ca.SX]:
    """[e, de/dt, ..., d^(order-1) e/dt^(order-1)] by repeated AD."""
    out = [expr]
    for _ in range(order - 1):
        out.append(ca.jacobian(out[-1], t))
    return out


def reference_function(
    coordinates: Sequence[str], expressions: Mapping[str, str], label: str = "reference"
) -> ca.Function:
    """``ref(t) -> r`` for the tracked coordinates (unnamed ones are held at 0).

    Parameters
    ----------
    coordinates : sequence of str
        Tracked coordinates in order.
    expressions : mapping
        Coordinate -> expression string of ``t`` (the expression syntax of docs/model-file.md) or number.
    """
    from usmc.models.expr import parse_expression

    rows = []
    for c in coordinates:
        text = expressions.get(c, 0.0)
        try:
            e = parse_expression(text, {"t": T})
        except ExpressionError as err:
            raise DesignError(f"{label}.{c}: position {err.position}: {err.message}") from None
        rows.append(derivatives(e))
    r = ca.vertcat(*[rows[i][k] for k in range(ORDER) for i in range(len(coordinates))])
    return ca.Function("ref", [T], [r], ["t"], ["r"])


#: Planar paths (docs/conventions.md): name -> (X(t), Y(t)) builder with size r [m] and rate omega [rad/s].
def _figure8_eq87(t, r, w):
    """Eq 87 without its sign logic: X = r sin(wt), Y = r sin cos sqrt(2 / (1 + 2 sin^2 + sqrt(1 + 8 sin^2))).

    Eq 87's Y = +-1/2 sqrt(-4x^2 - 2r^2 + 2 sqrt(8 r^2 x^2 + r^4)) equals this smooth branch:
    with s = sin(wt), -4s^2 - 2 + 2A = 8 s^2 (1 - s^2) / (A + 1 + 2 s^2), A = sqrt(1 + 8 s^2).
    """
    s, c = ca.sin(w * t), ca.cos(w * t)
    return r * s, r * s * c * ca.sqrt(2 / (1 + 2 * s**2 + ca.sqrt(1 + 8 * s**2)))


def _lemniscate_eq124(t, r, w):
    """Eq 124: X = r cos(wt) / (1 + sin^2(wt)), Y = r cos(wt) sin(wt) / (1 + sin^2(wt))."""
    s, c = ca.sin(w * t), ca.cos(w * t)
    return r * c / (1 + s**2), r * c * s / (1 + s**2)


def _circle(t, r, w):
    """Circle of radius r through the origin's right, counter-clockwise at rate w."""
    return r * ca.sin(w * t), r * (1 - ca.cos(w * t))


PATHS = {"figure8": _figure8_eq87, "lemniscate": _lemniscate_eq124, "circle": _circle}


def planar_path_function(
    kind: str, r: float, omega: float, x_expr: str | None = None, y_expr: str | None = None
) -> ca.Function:
    """``path(t) -> (X_d, Y_d, v_d, phi_d_dot, v_d_dot, phi_d_ddot, heading)`` by AD.

    v_d = |p_dot| (forward motion), phi_d_dot = (X_dot Y_ddot - Y_dot X_ddot) / v_d^2, and the
    heading atan2(Y_dot, X_dot) (wrapped; its continuous version is integrated from
    phi_d_dot as a controller state, so no sign logic is needed).  ``kind = "expr"`` takes
    user expressions of t for X and Y.
    """
    from usmc.models.expr import parse_expression

    if kind == "expr":
        try:
            X = parse_expression(x_expr, {"t": T})
            Y = parse_expression(y_expr, {"t": T})
        except ExpressionError as err:
            raise DesignError(f"navigation path: position {err.position}: {err.message}") from None
    elif kind in PATHS:
        X, Y = PATHS[kind](T, r, omega)
    else:
        raise DesignError(f"unknown path {kind!r} (choose from {', '.join(PATHS)}, expr)")
    Xd, Yd = derivatives(X, order=4), derivatives(Y, order=4)
    speed2 = Xd[1] ** 2 + Yd[1] ** 2
    v = ca.sqrt(speed2)
    w = (Xd[1] * Yd[2] - Yd[1] * Xd[2]) / speed2
    out = [X, Y, v, w, ca.jacobian(v, T), ca.jacobian(w, T), ca.atan2(Yd[1], Xd[1])]
    return ca.Function("path", [T], out, ["t"], ["X_d", "Y_d", "v_d", "phi_d_dot", "v_d_dot", "phi_d_ddot", "heading"])
