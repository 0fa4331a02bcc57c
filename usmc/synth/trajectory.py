"""Desired trajectories as CasADi expressions of t; derivatives by AD, never by hand.

A reference for the m tracked coordinates is a Function ``ref(t) -> r`` with
``r = (q_d, q_d_dot, q_d_ddot, q_d_dddot)`` stacked (4m), the layout the control law
(:mod:`usmc.synth.usmc`) takes.  The thesis differentiated its paths by hand (Appendix A's
``dddx``); here the derivatives are exact to machine precision at any order.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import casadi as ca

from usmc.errors import ExpressionError
from usmc.synth.design import DesignError

#: Number of time derivatives carried with each desired coordinate (position .. jerk).
ORDER = 4

T = ca.SX.sym("t")


def derivatives(expr: ca.SX, t: ca.SX = T, order: int = ORDER) -> list[ca.SX]:
    """[e, de/dt, ..., d^(order-1) e/dt^(order-1)] by repeated AD."""
    out = [expr]
    for _ in range(order - 1):
        out.append(ca.jacobian(out[-1], t))
    return out


def reference_function(coordinates: Sequence[str], expressions: Mapping[str, str], label: str = "reference") -> ca.Function:
    """``ref(t) -> r`` for the tracked coordinates (unnamed ones are held at 0).

    Parameters
    ----------
    coordinates : sequence of str
        Tracked coordinates in order.
    expressions : mapping
        Coordinate -> expression string of ``t`` (SPEC section 3 syntax) or number.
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
