"""Controllability audit, nonlinear part: Lie-bracket accessibility rank.

Nonlinear part (thesis eq 80-85).  A control-affine system x_dot = f(x) + sum_i g_i(x) u_i
(:class:`ControlAffine`) is audited with Lie brackets [a, b] = (db/dx) a - (da/dx) b
(thesis eq 82), built symbolically in CasADi SX.  The brackets are the words of a Philip Hall
basis of the free Lie algebra over the alphabet {f, g1, ..., gm} (:func:`hall_words`), so no
bracket is redundant by antisymmetry or the Jacobi identity, generated breadth-first by depth
(number of letters).  The accessibility distribution (thesis eq 81) is spanned by the words
that contain at least one g; it is the strong accessibility distribution, the ideal generated
by the g_i in Lie{f, g_1, ..., g_m}.  Its rank at the point (:func:`numerical_rank`) decides
the Lie algebra rank condition (LARC; Lie{f, g} itself adds at most f(x0)):

* full rank: the system is locally (strongly) accessible at x0;
* with drift this does *not* imply small-time local controllability (STLC).  The thesis
  (after eq 85, line ~985) concludes STLC from the full rank of eq 85; that is a non
  sequitur, and at its steady-rolling point STLC is in fact false for bounded inputs,
  because x0 is not an equilibrium for any input (see :func:`audit_system`);
* STLC is concluded only by a sufficient test, named in the verdict: Chow-Rashevskii
  (driftless systems), a controllable linearisation at an equilibrium, or Sussmann's
  condition with theta = 1 (bad brackets neutralised by good brackets of lower degree).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from usmc import progress
from usmc.errors import InputError
from usmc.models import memo
from usmc.models.brackets import (  # noqa: F401  (ControlAffine, lie_bracket, hall_words: public here too)
    ACCESS_RTOL,
    ZERO_RTOL,
    ControlAffine,
    HallWord,
    _Brackets,
    _is_bad,
    hall_words,
    lie_bracket,
    numerical_rank,
)
from usmc.models.controllability import RANK_RTOL, controllability_rank, pbh_modes, uncontrollable_modes
from usmc.models.linearise import operating_point

#: The modules whose code decides the result (part of the cache key, :mod:`usmc.models.memo`).
CODE = (
    "usmc.models.accessibility",
    "usmc.models.brackets",
    "usmc.models.controllability",
    "usmc.models.linearise",
    "usmc.models.dynamics",
    "usmc.models.memo",
)
#: Generic rank: the maximum rank over this many seeded states x0 + N(0, GENERIC_SIGMA^2 I).
GENERIC_SAMPLES = 8
GENERIC_SIGMA = 0.1
GENERIC_SEED = 0
#: Without a fixed depth the search deepens to full rank, stops when the rank has not grown
#: for two consecutive depths, and never goes beyond this depth.
DEPTH_CAP = 8


@dataclass(frozen=True)
class AuditResult:
    """Result of :func:`audit` / :func:`audit_system` (``usmc audit``).

    Attributes
    ----------
    model : str
    state : list of str
        State names (with the eliminated coordinates for ``full=True``).
    linear_rank : int
        Dimension of the controllable subspace of the linearisation (staircase).
    uncontrollable_modes : list of dict
        PBH modes as produced by :meth:`UncontrollableMode.describe`.
    pbh_modes : list of dict
        The PBH test of every mode of the linearisation (:func:`~usmc.models.controllability.pbh_modes`).
    accessibility_rank : int
        Rank at x0 of the accessibility distribution from brackets of degree <= ``depth``.
    brackets : list of str
        The smallest breadth-first list of Hall words whose values at x0 reach that rank.
    generic_rank : int
        Maximum of the same rank over seeded states near x0.
    depth : int
        Maximum number of letters of a bracket searched.
    rank_by_depth : list of int
        Accessibility rank reached with brackets of up to 1, 2, ... letters.
    stopped : str
        Why the search stopped: ``"full rank"``, ``"rank did not grow for two depths"``,
        ``"depth cap"`` (:data:`DEPTH_CAP`) or ``"fixed depth"``.
    verdict : str
        What the ranks prove (see :func:`audit_system`).
    tolerance : dict
        The tolerances used: ``zero_rtol``, ``rank_rtol`` (accessibility) and ``linear_rtol``.
    """

    model: str
    state: list
    linear_rank: int
    uncontrollable_modes: list
    accessibility_rank: int
    brackets: list
    generic_rank: int
    depth: int
    verdict: str
    tolerance: dict
    rank_by_depth: list = field(default_factory=list)
    stopped: str = "fixed depth"
    pbh_modes: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """Plain JSON-ready data with the documented keys."""
        return {
            "model": self.model,
            "state": list(self.state),
            "n_states": len(self.state),
            "linear_rank": int(self.linear_rank),
            "uncontrollable_modes": list(self.uncontrollable_modes),
            "pbh_modes": list(self.pbh_modes),
            "accessibility_rank": int(self.accessibility_rank),
            "brackets": list(self.brackets),
            "generic_rank": int(self.generic_rank),
            "depth": int(self.depth),
            "rank_by_depth": [int(r) for r in self.rank_by_depth],
            "stopped": self.stopped,
            "verdict": self.verdict,
            "tolerance": dict(self.tolerance),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "AuditResult":
        """The result of :meth:`to_dict` (the stored form of the cache)."""
        return cls(
            model=str(data["model"]),
            state=list(data["state"]),
            linear_rank=int(data["linear_rank"]),
            uncontrollable_modes=list(data["uncontrollable_modes"]),
            accessibility_rank=int(data["accessibility_rank"]),
            brackets=list(data["brackets"]),
            generic_rank=int(data["generic_rank"]),
            depth=int(data["depth"]),
            verdict=str(data["verdict"]),
            tolerance=dict(data["tolerance"]),
            rank_by_depth=[int(r) for r in data["rank_by_depth"]],
            stopped=str(data["stopped"]),
            pbh_modes=list(data.get("pbh_modes", [])),
        )


def audit(
    model,
    at: Mapping[str, float] | None = None,
    depth: int | None = None,
    full: bool = False,
    parameters: Mapping[str, float] | None = None,
    deepen_to: int | None = None,
    cache: bool = True,
) -> AuditResult:
    """Controllability audit of a model at an operating point (``usmc audit``).

    Parameters
    ----------
    model : Model
    at : mapping, optional
        Values of states (``theta``, ``psi_dot``) and inputs at the point; others are 0.  With
        ``full=True`` the eliminated coordinates (``X``, ``Y``) may be named too.
    depth : int, optional
        Maximum number of letters of a Lie bracket (g_i: 1, [f, g_i]: 2, ...); default: deepen
        until the rank is full, or has not grown for two consecutive depths, or reaches
        :data:`DEPTH_CAP`.
    full : bool
        Include the eliminated coordinates of a non-holonomic model in the state.
    parameters : mapping, optional
        Parameter overrides.
    deepen_to : int, optional
        With a fixed ``depth``: when the rank is not full there, the audit at this greater
        depth instead (the same result as a second call with ``depth=deepen_to``; the
        brackets of the lower degrees are built once for both).
    cache : bool
        Read and write the result in the user cache folder (:mod:`usmc.models.memo`): it
        depends only on the model's equations, the arguments and this code.

    Returns
    -------
    AuditResult
        See :func:`audit_system`; f in the bracket names is the drift at the operating input.
    """
    if deepen_to is not None and (depth is None or deepen_to <= depth):
        raise InputError(f"audit: deepen_to {deepen_to} (expected it greater than a fixed depth; depth is {depth})")
    if depth is not None and depth < 1:
        raise InputError(f"depth must be at least 1, got {depth}")

    def compute() -> AuditResult:
        deepest = deepen_to or depth
        progress.stage(
            f"auditing the controllability of {model.name} (Lie brackets"
            + (f" to depth {deepest})" if deepest else ")")
        )
        return _audit_model(model, at, depth, full, parameters, deepen_to)

    if not cache:
        return compute()
    try:
        point = {str(k): float(v) for k, v in (at or {}).items()}
        overrides = {str(k): float(v) for k, v in (parameters or {}).items()}
    except (TypeError, ValueError):
        return compute()  # not numbers: the audit names what is wrong
    arguments = dict(at=point, depth=depth, full=bool(full), parameters=overrides, deepen_to=deepen_to)
    name = memo.key("audit", model, CODE, **arguments)
    return memo.cached("audit", name, compute, AuditResult.to_dict, AuditResult.from_dict)


def _audit_model(model, at, depth, full, parameters, deepen_to) -> AuditResult:
    """:func:`audit` without the cache."""
    system = ControlAffine.from_model(model, full=full, parameters=parameters)
    values = dict(at or {})
    elim = {k: float(values.pop(k)) for k in model.eliminated if full and k in values}
    x, u = operating_point(model, values)
    x0 = np.concatenate([x[: model.n], [elim.get(k, 0.0) for k in (model.eliminated if full else ())], x[model.n :]])
    if deepen_to is None:
        return audit_system(system, x0, depth=depth, u0=u)
    table = _Brackets(system, system.drift_at(u), deepen_to)
    result = _audit(system, table, system.state_vector(x0), depth, u)
    if result.accessibility_rank < system.n_states:
        result = _audit(system, table, system.state_vector(x0), deepen_to, u)
    return result


def audit_system(system: ControlAffine, x0, depth: int | None = None, u0=None) -> AuditResult:
    """Controllability audit of a control-affine system at x0 (with inputs u0, default 0).

    1. Linear: (A, B) = (d(f + G u0)/dx, G) at x0; staircase rank and PBH modes.
    2. Accessibility: Hall words over {f, g1, ..., gm} (f omitted when driftless; f stands
       for the drift at the operating input, f + G u0, which generates the same ideal) are
       built breadth-first, one degree at a time, up to ``depth`` letters (default: until the
       rank is full, or it has not grown for two consecutive depths, or :data:`DEPTH_CAP`);
       every word containing a g is evaluated at
       x0 and kept iff it raises the rank (:func:`numerical_rank`, zero test ``ZERO_RTOL``),
       so a dependent bracket is never counted; generation stops at full rank.
    3. Generic rank: the maximum rank of all generated words over ``GENERIC_SAMPLES`` seeded
       states x0 + N(0, GENERIC_SIGMA^2 I).
    4. Verdict, for N states and accessibility rank r:

       * r = N, driftless: small-time locally controllable by Chow-Rashevskii;
       * r = N, f(x0) not in span G(x0): locally accessible, and *not* STLC with bounded
         inputs: a covector l with l G(x0) = 0 and l f(x0) > 0 gives
         d/dt l (x - x0) = l f(x0) + O(t) > 0, so states with l (x - x0) < 0 are not
         reachable in small time (the thesis's steady-rolling wheel, eq 84-85);
       * equilibrium (f(x0) + G u0 = 0) with a controllable linearisation: STLC (linear
         test; u0 interior to the input set);
       * r = N at an equilibrium otherwise: STLC if Sussmann's condition (theta = 1) holds up
         to the degree at which good brackets span R^N: every bad bracket (f an odd number of
         times, each g_i an even number) is, at x0, in the span of good brackets of lower
         degree; else locally accessible, STLC not established;
       * r < N: the LARC does not hold with brackets up to ``depth`` (deeper ones may add
         rank); if f(x0) completes the rank the system is still locally accessible, but not
         strongly.

    Parameters
    ----------
    system : ControlAffine
    x0 : array or mapping of state names
    depth : int, optional
        Maximum number of letters of a bracket (>= 1); default adaptive (step 2).
    u0 : array, optional
        Inputs at the operating point.
    """
    if depth is not None and depth < 1:
        raise InputError(f"depth must be at least 1, got {depth}")
    x0 = system.state_vector(x0)
    u0 = np.zeros(len(system.g)) if u0 is None else np.asarray(u0, dtype=float).reshape(-1)
    table = _Brackets(system, system.drift_at(u0), DEPTH_CAP if depth is None else depth)
    return _audit(system, table, x0, depth, u0)


def _audit(system: ControlAffine, table: _Brackets, x0: np.ndarray, depth: int | None, u0) -> AuditResult:
    """:func:`audit_system` with the brackets of ``table`` (built to at least ``depth`` letters)."""
    N = system.n_states
    u0 = np.asarray(u0, dtype=float).reshape(-1)
    drift = system.drift_at(u0)

    A, B = system.linearize(x0, u0)
    linear_rank = controllability_rank(A, B)
    modes = [mode.describe(system.names) for mode in uncontrollable_modes(A, B)]
    pbh = pbh_modes(A, B)

    limit = DEPTH_CAP if depth is None else depth
    selected, names, generated, by_depth, generic = _search(table, x0, N, limit, adaptive=depth is None)
    rank = len(selected)
    reached = len(by_depth)
    if rank == N:
        stopped = "full rank"
    elif depth is not None:
        stopped = "fixed depth"
    elif reached >= limit:
        stopped = "depth cap"
    else:
        stopped = "rank did not grow for two depths"

    f0 = system.evaluate(drift, x0).ravel()
    # Sussmann's condition may need good brackets a little deeper than the rank did.
    sussmann_limit = limit if depth is not None else min(reached + 2, DEPTH_CAP)
    verdict = _verdict(system, table, x0, f0, A, B, u0, selected, linear_rank, reached, stopped, sussmann_limit)
    return AuditResult(
        model=system.name,
        state=list(system.names),
        linear_rank=linear_rank,
        uncontrollable_modes=modes,
        pbh_modes=pbh,
        accessibility_rank=rank,
        brackets=names,
        generic_rank=generic,
        depth=reached,
        verdict=verdict,
        tolerance={"zero_rtol": ZERO_RTOL, "rank_rtol": ACCESS_RTOL, "linear_rtol": RANK_RTOL},
        rank_by_depth=by_depth,
        stopped=stopped,
    )


def _search(table: _Brackets, x0: np.ndarray, N: int, limit: int, adaptive: bool):
    """Degree by degree, keep the words that raise the rank at x0.

    Returns (selected values, their names, every generated word, rank by depth, generic rank).
    The generic rank is the maximum rank of the generated words over seeded states near x0.  An
    adaptive search stops at full rank, at ``limit``, or when the rank has not grown for two
    consecutive depths while the generic rank is no higher (when it is higher, the brackets are
    degenerate at x0 only and deeper ones may still complete the rank: the rolling wheel's
    contact point at psi_dot = 2 reaches rank 8 only at depth 7 after rank 7 at depths 4 to 6).
    """
    rng = np.random.default_rng(GENERIC_SEED)
    samples = [x0 + rng.normal(0.0, GENERIC_SIGMA, N) for _ in range(GENERIC_SAMPLES)]
    nearby: list[list[np.ndarray]] = [[] for _ in samples]
    selected: list[np.ndarray] = []
    names: list[str] = []
    generated: list[int] = []
    by_depth: list[int] = []
    generic = 0
    for d in range(1, limit + 1):
        batch = table.degree(d)
        if batch is None:
            break
        values = table.values(d, x0)
        words = [k for k in batch if table.words[k].letters != ("f",)]
        generated += words
        for k in words:
            v = values[k]
            if len(selected) < N and v is not None:
                if numerical_rank(np.column_stack(selected + [v])) > len(selected):
                    selected.append(v)
                    names.append(table.words[k].name)
        for cols, xs in zip(nearby, samples):
            near = table.values(d, xs)
            cols += [v for k in words if (v := near[k]) is not None]
            if cols and generic < N:
                generic = max(generic, numerical_rank(np.column_stack(cols)))
        by_depth.append(len(selected))
        if len(selected) == N:
            break
        if adaptive and len(by_depth) >= 3 and by_depth[-1] == by_depth[-3] and generic <= by_depth[-1]:
            break
    return selected, names, generated, by_depth, generic


_CUT_OFF = {
    "fixed depth": "the depth was fixed at {depth}",
    "depth cap": f"the depth cap {DEPTH_CAP} was reached",
    "rank did not grow for two depths": "the rank did not grow at depths {prev} and {depth}, nor at nearby states",
}


def _verdict(
    system, table, x0, f0, A, B, u0, selected, linear_rank, depth, stopped="fixed depth", sussmann_limit=None
) -> str:
    """The verdict of :func:`audit_system` (cases in its docstring)."""
    N = system.n_states
    rank = len(selected)
    counted = f"accessibility rank {rank} of {N} with brackets of depth <= {depth}"
    if rank < N:
        why = _CUT_OFF[stopped].format(depth=depth, prev=depth - 1)
        counted += f" (search cut off: {why}; deeper brackets may add rank)"
    if system.driftless:
        if rank == N:
            return f"small-time locally controllable (Chow-Rashevskii): {counted}"
        return f"LARC not met: {counted}"
    # f(x0) + G u0 counts as zero at the rounding level of its first-order terms.
    norm = lambda v: np.linalg.norm(v, np.inf)
    first_order = norm(A) * norm(x0) + norm(B) * norm(u0)
    equilibrium = np.max(np.abs(f0), initial=0.0) <= ZERO_RTOL * first_order
    if equilibrium and linear_rank == N:
        return f"small-time locally controllable (controllable linearisation at an equilibrium); {counted}"
    if rank < N:
        if not equilibrium and numerical_rank(np.column_stack(selected + [f0])) == N:
            return f"locally accessible (f(x0) completes the rank) but not strongly accessible: {counted}"
        return f"LARC not met: {counted}"
    if not equilibrium:
        if numerical_rank(np.column_stack([B, f0])) > numerical_rank(B):
            return (
                f"locally accessible (LARC): {counted}; NOT small-time locally controllable with bounded "
                f"inputs: x0 is not an equilibrium for any input (f(x0) is not in span g(x0))"
            )
        return (
            f"locally accessible (LARC): {counted}; small-time local controllability not assessed: x0 is "
            f"not an equilibrium at the given inputs"
        )
    degree = _sussmann_degree(table, x0, N, depth if sussmann_limit is None else sussmann_limit)
    if degree is not None:
        return (
            f"small-time locally controllable (Sussmann's condition with theta = 1: bad brackets are "
            f"neutralised by good brackets of lower degree, checked to degree {degree}); {counted}"
        )
    return (
        f"locally accessible (LARC): {counted}; small-time local controllability not established "
        f"(linear rank {linear_rank} < {N}; Sussmann's theta = 1 condition not verified to depth "
        f"{depth if sussmann_limit is None else sussmann_limit})"
    )


def _sussmann_degree(table: _Brackets, x0: np.ndarray, N: int, limit: int) -> int | None:
    """Smallest degree D (up to the table's depth) verifying Sussmann's theta = 1 condition, else None.

    Good brackets of degree <= D must span R^N, and every bad bracket of degree <= D must lie,
    at x0, in the span of good brackets of degree lower than its own (bad brackets of degree
    > D then do too, the good ones spanning everything).  Checking Hall words suffices: a
    bracket monomial is a combination of Hall words with the same letters, hence equally bad.
    The bad letter f is zero at the equilibrium x0 and is skipped.
    """
    good: list[np.ndarray] = []
    degree = 0
    while (degree := degree + 1) <= limit and table.complete(degree):
        lower = numerical_rank(np.column_stack(good)) if good else 0
        batch = [k for k, w in enumerate(table.words) if w.degree == degree and w.letters != ("f",)]
        values = {k: v for k in batch if (v := table.value(k, x0)) is not None}
        for k, v in values.items():
            if _is_bad(table.words[k]) and numerical_rank(np.column_stack(good + [v])) > lower:
                return None
        good += [v for k, v in values.items() if not _is_bad(table.words[k])]
        if good and numerical_rank(np.column_stack(good)) == N:
            return degree
    return None
