"""Underactuation made systematic: the rows N^T tau = 0 and the free coordinates they are solved for.

The law's generalised force tau must lie in range B.  With N(q) spanning the left null space of
B (N^T B = 0), the n - m equations N^T tau = 0 are affine in the free coordinates' desired
accelerations (cart-pole row 2, thesis eq 46 and 48; Segbot sum of rows, eq 61, 95, 123).  A
free coordinate whose desired acceleration does not appear (rolling wheel row 3, eq 86) is solved
at velocity level instead.  :func:`solve_levels` decides which, :func:`solve_unknowns` solves.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from itertools import combinations

import casadi as ca
import numpy as np

from usmc.errors import DesignError

#: The solve's denominator det(d(N^T tau)/dw) is expanded symbolically only up to this many free
#: coordinates: cofactor expansion grows factorially (a 4 x 4 block of the 5-link chain's law is
#: already ~10^5 nodes).  Above it the denominator is not monitored: ``Underactuation.denominator``
#: is None, the exported step never reports status 1, and the synthesis warns.
DENOMINATOR_MAX_FREE = 3
#: Seed and count of the random states at which an expression is tested for being identically 0.
PROBE_SEED = 3
PROBE_SAMPLES = 12
#: |value| above which a probed expression counts as non-zero (entries are O(1) at O(1) states).
PROBE_ZERO = 1e-12


class Level(StrEnum):
    """At which derivative a free coordinate enters N^T tau = 0."""

    ACCELERATION = "acceleration"
    VELOCITY = "velocity"


@dataclass(frozen=True)
class Underactuation:
    """How the law was made to respect the input map.

    Attributes
    ----------
    N : casadi.SX
        n x (n - m) basis of the left null space of B (N^T B = 0).
    rows : list of str
        The solved equations N^T tau = 0 in words, e.g. ``"1*tau[theta] = 0"``.
    levels : dict coordinate -> Level
    denominator : casadi.SX or None
        det of d(N^T tau)/d(unknowns); the solve is singular where it vanishes.  None when not
        monitored (more than :data:`DENOMINATOR_MAX_FREE` free coordinates).
    """

    N: ca.SX = field(repr=False)
    rows: list
    levels: dict
    denominator: ca.SX | None = field(repr=False)


def left_null_space(model, p0: np.ndarray) -> tuple[ca.SX, list]:
    """N (n x (n-m)) with N^T B = 0, from the best-conditioned m x m block of B.

    Rows a with B_a invertible (chosen at q = 0, default parameters): N^T = [-B_u B_a^-1, I]
    arranged in the original row order, so each row of N^T is "unactuated row + combination
    of actuated rows" (cart-pole: row 2; Segbot: rows 1 + 2 + N row 3, scaled).
    """
    B = model.dynamics.B
    n, m = B.shape
    B0 = np.array(model.dynamics.functions["B"](np.zeros(n), p0), dtype=float)
    best, best_cond = None, np.inf
    for rows in combinations(range(n), m):
        sub = B0[list(rows)]
        if abs(np.linalg.det(sub)) > 1e-12:
            c = np.linalg.cond(sub)
            if c < best_cond:
                best, best_cond = rows, c
    if best is None:
        raise DesignError(f"model {model.name!r}: the input map B does not have full column rank at q = 0")
    a = list(best)
    u_rows = [i for i in range(n) if i not in a]
    X = -ca.mtimes(B[u_rows, :], ca.inv(B[a, :])) if m else ca.SX(len(u_rows), 0)
    NT = ca.SX(n - m, n)
    for j, i in enumerate(u_rows):
        NT[j, i] = 1
        for col, ia in enumerate(a):
            NT[j, ia] = X[j, col]
    N0 = np.array(ca.Function("NT", [model.symbols.q, model.symbols.p], [NT])(np.zeros(n), p0), dtype=float)
    words = []
    for j in range(n - m):
        terms = [f"{N0[j, i]:.6g}*tau[{model.coordinates[i]}]" for i in range(n) if abs(N0[j, i]) > 1e-14]
        words.append(" + ".join(terms) + " = 0")
    return NT.T, words


def nonzero_at_samples(expr: ca.SX, inputs: list, p_index: int, p0) -> bool:
    """Whether ``expr`` is non-zero at some of :data:`PROBE_SAMPLES` seeded states (p fixed at p0)."""
    f = ca.Function("nz", inputs, [expr])
    rng = np.random.default_rng(PROBE_SEED)
    for _ in range(PROBE_SAMPLES):
        args = [rng.uniform(-1.2, 1.2, v.shape[0]) for v in inputs]
        args[p_index] = p0
        if np.max(np.abs(np.array(f(*args)))) > PROBE_ZERO:
            return True
    return False


def solve_levels(nt: ca.SX, free, unknowns: dict, probe_inputs: list, p_index: int, p0, rows) -> dict:
    """The level of each free coordinate in N^T tau = 0.

    ``unknowns`` maps "Fa"/"Fv" to the symbols of the free coordinates' desired accelerations and
    rates.  Acceleration level where d(N^T tau)/d q_F_d_ddot is not identically zero, else
    velocity level where d/d q_F_d_dot is not, else the coordinate cannot be solved for.
    """
    levels = {}
    for j, c in enumerate(free):
        if nonzero_at_samples(ca.jacobian(nt, unknowns["Fa"][j]), probe_inputs, p_index, p0):
            levels[c] = Level.ACCELERATION
        elif nonzero_at_samples(ca.jacobian(nt, unknowns["Fv"][j]), probe_inputs, p_index, p0):
            levels[c] = Level.VELOCITY
        else:
            raise DesignError(
                f"free coordinate {c!r} cannot satisfy N^T tau = 0: neither its desired acceleration nor its "
                f"desired rate appears in the unactuated rows ({'; '.join(rows)}); choose another free coordinate"
            )
    return levels


def solve_unknowns(nt: ca.SX, w: ca.SX) -> tuple[ca.SX, ca.SX | None]:
    """w solving the affine equations nt(w) = 0, and the solve's denominator det(d nt/dw).

    A fully actuated model (m = n) has no rows and no unknowns: w is empty and the denominator
    is det of the 0 x 0 Jacobian, 1 (the law is never singular on that account).

    Raises
    ------
    DesignError
        When nt is not affine in w.
    """
    if w.shape[0] == 0:
        return ca.SX(0, 1), ca.SX(1)
    Jw = ca.jacobian(nt, w)
    if ca.depends_on(Jw, w):
        raise DesignError("N^T tau is not affine in the free coordinates' desired values")
    w_sol = -ca.solve(Jw, ca.substitute(nt, w, ca.SX.zeros(w.shape[0])))
    den = ca.det(Jw) if Jw.shape[0] <= DENOMINATOR_MAX_FREE else None
    return w_sol, den
