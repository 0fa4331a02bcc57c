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
from typing import Iterator, Mapping, Sequence

import casadi as ca
import numpy as np

from usmc.errors import InputError, ModelError
from usmc.models.controllability import RANK_RTOL, controllability_rank, uncontrollable_modes
from usmc.models.linearise import operating_point

#: A vector v(x) from a bracket word counts as exactly zero when ||v||_inf <= ZERO_RTOL * mu(x),
#: mu its magnitude scale (:class:`_Brackets`): rounding residues of identically zero brackets
#: are ~1e-16 mu, genuine values many orders above.  Also the equilibrium test's threshold.
ZERO_RTOL = 1e-10
#: Rank tolerance of the column-normalised distribution: singular values <= ACCESS_RTOL * s_max
#: count as zero (:func:`numerical_rank`).
ACCESS_RTOL = 1e-8
#: Generic rank: the maximum rank over this many seeded states x0 + N(0, GENERIC_SIGMA^2 I).
GENERIC_SAMPLES = 8
GENERIC_SIGMA = 0.1
GENERIC_SEED = 0
#: Without a fixed depth the search deepens to full rank, stops when the rank has not grown
#: for two consecutive depths, and never goes beyond this depth.
DEPTH_CAP = 8


@dataclass(frozen=True)
class ControlAffine:
    """A control-affine system x_dot = f(x) + sum_i g_i(x) u_i (thesis eq 80) in CasADi SX.

    Attributes
    ----------
    x : casadi.SX, (N, 1)
        State symbols.
    names : list of str
        State names in the order of ``x``.
    f : casadi.SX, (N, 1)
        Drift vector field (identically zero for a driftless system).
    g : list of casadi.SX, each (N, 1)
        Input vector fields, one per input.
    inputs : list of str
        Input names, in the order of ``g``.
    p : casadi.SX, (P, 1)
        Parameter symbols that ``f`` and ``g`` may use (possibly empty).
    p_values : (P,) array
        Parameter values used for every numerical evaluation.
    name : str
        Label for reports (the model name for :meth:`from_model`).
    """

    x: ca.SX
    names: list[str]
    f: ca.SX
    g: list[ca.SX]
    inputs: list[str]
    p: ca.SX
    p_values: np.ndarray
    name: str = "system"

    def __post_init__(self):
        object.__setattr__(self, "p_values", np.asarray(self.p_values, dtype=float).reshape(-1))
        size = self.x.shape[0]
        if not (self.x.is_column() and self.x.is_valid_input()):
            raise ModelError("the state x must be a column of distinct SX symbols")
        if len(self.names) != size or len(set(self.names)) != size:
            raise ModelError(f"need {size} distinct state names, got {list(self.names)}")
        if len(self.inputs) != len(self.g) or len(set(self.inputs)) != len(self.g):
            raise ModelError(f"need {len(self.g)} distinct input names, got {list(self.inputs)}")
        for label, field_ in [("f", self.f)] + [(f"g{i + 1}", gi) for i, gi in enumerate(self.g)]:
            if field_.shape != (size, 1):
                raise ModelError(f"vector field {label} must be {size} x 1, got {field_.shape[0]} x {field_.shape[1]}")
        if self.p_values.shape != (self.p.shape[0],):
            raise ModelError(f"{self.p.shape[0]} parameter values needed, got {self.p_values.shape}")
        try:
            ca.Function("check", [self.x, self.p], [self.f, *self.g])
        except RuntimeError as err:
            raise ModelError(f"the vector fields may depend on x and p only ({err})") from None

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_expressions(
        cls,
        x: ca.SX,
        g: Sequence[ca.SX],
        f: ca.SX | None = None,
        names: Sequence[str] | None = None,
        inputs: Sequence[str] | None = None,
        p: ca.SX | None = None,
        p_values: Sequence[float] | None = None,
        name: str = "system",
    ) -> "ControlAffine":
        """A hand-written system, e.g. the unicycle (X, Y, phi), f = 0, g1 = (cos phi, sin phi, 0), g2 = e3.

        Parameters
        ----------
        x : casadi.SX, (N, 1)
            State symbols; their SX names are the default state names.
        g : sequence of casadi.SX or nested lists
            Input vector fields (columns of N entries).
        f : casadi.SX, optional
            Drift; ``None`` means driftless (f = 0).
        names, inputs : sequence of str, optional
            State and input names (default: the symbol names, and ``u1, u2, ...``).
        p, p_values : optional
            Parameter symbols and their values.
        name : str
            Label for reports.
        """
        size = x.shape[0]
        cols = [ca.vec(ca.SX(gi)) if not isinstance(gi, (list, tuple)) else ca.vertcat(*map(ca.SX, gi)) for gi in g]
        return cls(
            x=x,
            names=list(names) if names is not None else [x[i].name() for i in range(size)],
            f=ca.SX(size, 1) if f is None else ca.vec(ca.SX(f)),
            g=cols,
            inputs=list(inputs) if inputs is not None else [f"u{i + 1}" for i in range(len(cols))],
            p=ca.SX(0, 1) if p is None else p,
            p_values=np.asarray([] if p_values is None else p_values, dtype=float),
            name=name,
        )

    @classmethod
    def from_model(cls, model, full: bool = False, parameters: Mapping[str, float] | None = None) -> "ControlAffine":
        """The control-affine form of a model (docs/conventions.md), built symbolically from M, C, G, B, Cd.

        With x = (q, q_dot)::

            f = (q_dot, M^-1 (-C q_dot - G - Cd q_dot)),   g_i = (0, M^-1 B_i),

        using one SX ``casadi.solve`` for all right-hand sides (expression size grows as n^3;
        the 10-link chain, n = 11, takes 0.1 s).  With ``full=True`` the
        coordinates q_e eliminated by rolling constraints (e.g. X, Y) are states too,
        x = (q, q_e, q_dot), with q_e_dot = A(q) q_dot from ``model.eliminated_rates`` in the
        drift and zeros in the g_i.  For holonomic models ``full`` changes nothing.

        Parameters
        ----------
        model : Model
        full : bool
            Include the eliminated coordinates in the state.
        parameters : mapping, optional
            Parameter overrides (default: the model's values).
        """
        d = model.dynamics
        n, m = model.n, model.m
        sol = ca.solve(d.M, ca.horzcat(-ca.mtimes(d.C + d.Cd, d.q_dot) - d.G, d.B))
        elim = list(model.eliminated) if full else []
        qe = model.symbols.qe if elim else ca.SX(0, 1)
        rates = model.eliminated_rates if elim else ca.SX(0, 1)
        positions = n + len(elim)
        return cls(
            x=ca.vertcat(d.q, qe, d.q_dot),
            names=list(model.coordinates) + elim + [c + "_dot" for c in model.coordinates],
            f=ca.vertcat(d.q_dot, rates, sol[:, 0]),
            g=[ca.vertcat(ca.SX(positions, 1), sol[:, 1 + i]) for i in range(m)],
            inputs=list(model.inputs),
            p=d.p,
            p_values=model.p_vector(parameters),
            name=model.name,
        )

    # ------------------------------------------------------------------ queries
    @property
    def n_states(self) -> int:
        """Dimension N of the state."""
        return self.x.shape[0]

    @property
    def driftless(self) -> bool:
        """True when f is identically (structurally) zero."""
        return bool(self.f.is_zero())

    def input_matrix(self) -> ca.SX:
        """G(x) = [g_1, ..., g_m] as an (N, m) SX matrix."""
        return ca.horzcat(*self.g) if self.g else ca.SX(self.n_states, 0)

    def evaluate(self, expr: ca.SX, x0) -> np.ndarray:
        """Value of an SX expression of (x, p) at the state x0 and the stored parameter values."""
        fun = ca.Function("value", [self.x, self.p], [expr])
        return np.array(fun(self.state_vector(x0), self.p_values), dtype=float)

    def state_vector(self, x0) -> np.ndarray:
        """x0 as an (N,) array, from an array or from a mapping of state names (unnamed ones 0)."""
        if isinstance(x0, Mapping):
            vec = np.zeros(self.n_states)
            for key, value in x0.items():
                if key not in self.names:
                    raise InputError(f"system {self.name!r} has no state {key!r} (has: {', '.join(self.names)})")
                vec[self.names.index(key)] = float(value)
            return vec
        vec = np.asarray(x0, dtype=float).reshape(-1)
        if vec.shape != (self.n_states,):
            raise InputError(f"system {self.name!r} has {self.n_states} states, got a point of size {vec.size}")
        return vec

    def vector_field(self, word: str) -> ca.SX:
        """The vector field of a bracket expression such as ``"g1"``, ``"[f,g2]"``, ``"[g1,[f,g2]]"``.

        Any well-formed bracket of the letters ``f``, ``g1`` ... ``gm`` is accepted (not only
        Hall words); brackets are :func:`lie_bracket`.
        """
        letters = {"f": self.f, **{f"g{i + 1}": gi for i, gi in enumerate(self.g)}}
        text = word.replace(" ", "")

        def parse(pos: int) -> tuple[ca.SX, int]:
            if text.startswith("[", pos):
                left, pos = parse(pos + 1)
                if not text.startswith(",", pos):
                    raise InputError(f"bracket {word!r}: expected ',' at position {pos}")
                right, pos = parse(pos + 1)
                if not text.startswith("]", pos):
                    raise InputError(f"bracket {word!r}: expected ']' at position {pos}")
                return lie_bracket(left, right, self.x), pos + 1
            for label in sorted(letters, key=len, reverse=True):
                if text.startswith(label, pos):
                    return letters[label], pos + len(label)
            raise InputError(f"bracket {word!r}: expected one of {', '.join(letters)} at position {pos}")

        value, end = parse(0)
        if end != len(text):
            raise InputError(f"bracket {word!r}: unexpected text at position {end}")
        return value

    def drift_at(self, u0) -> ca.SX:
        """The drift at constant inputs u0, f + G u0 (the system in the deviations u - u0)."""
        u0 = np.asarray(u0, dtype=float).reshape(-1)
        if u0.shape != (len(self.g),):
            raise InputError(f"system {self.name!r} has {len(self.g)} inputs, got {u0.size} values")
        return self.f + ca.mtimes(self.input_matrix(), ca.DM(u0))

    def linearize(self, x0, u0=None) -> tuple[np.ndarray, np.ndarray]:
        """A = d(f + G u0)/dx and B = G at (x0, u0) (u0 default 0), by AD of the SX fields."""
        rhs = self.drift_at(np.zeros(len(self.g)) if u0 is None else u0)
        G = self.input_matrix()
        fun = ca.Function("lin", [self.x, self.p], [ca.jacobian(rhs, self.x), G])
        A, B = fun(self.state_vector(x0), self.p_values)
        return np.array(A, dtype=float), np.array(B, dtype=float).reshape(self.n_states, len(self.g))


def lie_bracket(a: ca.SX, b: ca.SX, x: ca.SX) -> ca.SX:
    """Lie bracket of two vector fields, [a, b] = (db/dx) a - (da/dx) b (thesis eq 82).

    The Jacobian-vector products are formed by forward AD (``casadi.jtimes``), which equals
    ``jacobian(b, x) @ a`` without building the Jacobian.
    """
    return ca.jtimes(b, x, a) - ca.jtimes(a, x, b)


@dataclass(frozen=True)
class HallWord:
    """One element of a Philip Hall basis.

    Attributes
    ----------
    name : str
        The bracket, e.g. ``"[g1,[f,g2]]"``.
    letters : tuple of str
        Its letters left to right (the degree is their number).
    left, right : int or None
        Positions of its two factors in the sequence produced by :func:`hall_words`
        (None for a letter).
    """

    name: str
    letters: tuple
    left: int | None = None
    right: int | None = None

    @property
    def degree(self) -> int:
        """Number of letters (the depth: g_i has 1, [f, g_i] 2, ...)."""
        return len(self.letters)


def hall_words(alphabet: Sequence[str], depth: int) -> Iterator[HallWord]:
    """The Philip Hall basis over ``alphabet`` up to ``depth`` letters, breadth-first.

    The order is by degree, then by creation; the letters come first in the given order.  A
    bracket [h_i, h_j] of basis elements is in the basis iff h_i < h_j and either h_j is a
    letter or h_j = [h_l, h_r] with h_l <= h_i (Hall 1950; Murray and Sastry 1993).  The
    number of words of degree L over k letters is Witt's (1/L) sum_{d | L} mu(d) k^(L/d).

    Yields
    ------
    HallWord
        ``left`` and ``right`` index into the sequence yielded so far.
    """
    basis: list[HallWord] = []
    if depth < 1:
        return
    for letter in alphabet:
        word = HallWord(letter, (letter,))
        basis.append(word)
        yield word
    for degree in range(2, depth + 1):
        new = [
            HallWord(f"[{a.name},{b.name}]", a.letters + b.letters, i, j)
            for i, a in enumerate(basis)
            for j, b in enumerate(basis)
            if i < j and a.degree + b.degree == degree and (b.left is None or b.left <= i)
        ]
        for word in new:
            basis.append(word)
            yield word


def numerical_rank(columns: np.ndarray, rtol: float = ACCESS_RTOL) -> int:
    """Rank of a set of vector-field values, invariant to the scale of each column.

    Each column is divided by its largest absolute entry, then the rank is the number of
    singular values above ``rtol * s_max`` (s_max >= 1 after the normalisation).  Scaling a
    column (a change of input units multiplies a bracket by the product of its letters'
    factors) changes nothing; a change of state units D = diag(d) moves each relative
    singular value by at most cond(D)^2, so the rank is kept while that stays below the gap
    between the smallest retained relative singular value and ``rtol``.  Zero columns must
    be removed beforehand (see ``ZERO_RTOL``): normalisation would blow rounding residues up.
    """
    columns = np.asarray(columns, dtype=float)
    if columns.size == 0:
        return 0
    normalised = columns / np.max(np.abs(columns), axis=0)
    s = np.linalg.svd(normalised, compute_uv=False)
    return int(np.sum(s > rtol * s[0]))


class _Brackets:
    """Hall words of a system's fields, built lazily one degree at a time.

    All words of one degree are evaluated by ONE CasADi Function (their values and magnitude
    scales), since a Function per word costs about ten times more to build and call at degree 6.

    The magnitude scale of a word bounds the size of the terms it is computed from:
    mu(letter) = ||v||_inf and mu([a, b]) = ||db/dx||_inf mu(a) + ||da/dx||_inf mu(b)
    (induced infinity norms), since ||[a, b]|| <= ||db/dx|| ||a|| + ||da/dx|| ||b||.  A value
    with ||v||_inf <= ZERO_RTOL mu is the rounding residue of an identically zero bracket (e.g.
    [g2, [f, g2]] of the rolling wheel, ~1e-17 at generic states).  mu scales exactly like
    the value under a change of input units.  Limitation: mu sees rounding carried in by the
    factors' values, not cancellation inside a derivative that is itself a residue (a field
    written as (x + 1)^2 - x^2 - 2x); write such fields simplified.
    """

    def __init__(self, system: ControlAffine, drift: ca.SX, depth: int):
        self.system = system
        letters = [] if system.driftless else ["f"]
        letters += [f"g{i + 1}" for i in range(len(system.g))]
        self._letter_fields = ({} if system.driftless else {"f": drift}) | {
            f"g{i + 1}": gi for i, gi in enumerate(system.g)
        }
        self._source = hall_words(letters, depth)
        self._peeked: HallWord | None = None
        self.words: list[HallWord] = []
        self._fields: list[ca.SX] = []
        self._scales: list[ca.SX] = []
        self._jac_norms: dict[int, ca.SX] = {}
        self._by_degree: dict[int, list[int]] = {}
        self._functions: dict[int, ca.Function] = {}
        self._cache: dict[int, tuple[bytes, dict]] = {}

    def degree(self, d: int) -> list[int] | None:
        """Indices of the words of degree ``d`` (built with lower ones); None beyond the depth."""
        while d not in self._by_degree:
            nd = len(self._by_degree) + 1
            batch = []
            while (word := self._peek()) is not None and word.degree == nd:
                self._peeked = None
                batch.append(self._add(word))
            if not batch:
                return None
            self._by_degree[nd] = batch
            x = self.system.x
            values = ca.horzcat(*[self._fields[k] for k in batch])
            scales = ca.vertcat(*[self._scales[k] for k in batch])
            self._functions[nd] = ca.Function(f"brackets_{nd}", [x, self.system.p], [values, scales])
        return self._by_degree[d]

    def complete(self, degree: int) -> bool:
        """Build every word of up to ``degree`` letters; False when that exceeds the depth."""
        return all(self.degree(d) is not None for d in range(1, degree + 1))

    def _peek(self) -> HallWord | None:
        if self._peeked is None:
            self._peeked = next(self._source, None)
        return self._peeked

    def _add(self, word: HallWord) -> int:
        if word.left is None:
            value = self._letter_fields[word.name]
            scale = ca.norm_inf(value)
        else:
            a, b = word.left, word.right
            assert b is not None  # a bracket has both factors
            value = lie_bracket(self._fields[a], self._fields[b], self.system.x)
            scale = self._jac_norm(b) * self._scales[a] + self._jac_norm(a) * self._scales[b]
        self.words.append(word)
        self._fields.append(value)
        self._scales.append(scale)
        return len(self.words) - 1

    def _jac_norm(self, k: int) -> ca.SX:
        if k not in self._jac_norms:
            jac = ca.jacobian(self._fields[k], self.system.x)
            self._jac_norms[k] = ca.mmax(ca.sum2(ca.fabs(jac)))
        return self._jac_norms[k]

    def values(self, d: int, x: np.ndarray) -> dict:
        """{word index: value at x, or None when it is zero} for the words of degree ``d``."""
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        cached = self._cache.get(d)
        if cached is not None and cached[0] == key:
            return cached[1]
        V, S = self._functions[d](x, self.system.p_values)
        V = np.array(V, dtype=float).reshape(self.system.n_states, -1)
        S = np.array(S, dtype=float).ravel()
        out = {}
        for j, k in enumerate(self._by_degree[d]):
            v = V[:, j]
            out[k] = None if np.max(np.abs(v), initial=0.0) <= ZERO_RTOL * S[j] else v
        self._cache[d] = (key, out)
        return out

    def value(self, k: int, x: np.ndarray) -> np.ndarray | None:
        """The word's value at x, or None when it is zero (see the class docstring)."""
        return self.values(self.words[k].degree, x)[k]


def _is_bad(word: HallWord) -> bool:
    """Sussmann's bad brackets: f appears an odd number of times and every g_i an even number."""
    counts = {letter: word.letters.count(letter) for letter in set(word.letters)}
    return counts.get("f", 0) % 2 == 1 and all(c % 2 == 0 for letter, c in counts.items() if letter != "f")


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

    def to_dict(self) -> dict:
        """Plain JSON-ready data with the documented keys."""
        return {
            "model": self.model,
            "state": list(self.state),
            "n_states": len(self.state),
            "linear_rank": int(self.linear_rank),
            "uncontrollable_modes": list(self.uncontrollable_modes),
            "accessibility_rank": int(self.accessibility_rank),
            "brackets": list(self.brackets),
            "generic_rank": int(self.generic_rank),
            "depth": int(self.depth),
            "rank_by_depth": [int(r) for r in self.rank_by_depth],
            "stopped": self.stopped,
            "verdict": self.verdict,
            "tolerance": dict(self.tolerance),
        }


def audit(
    model,
    at: Mapping[str, float] | None = None,
    depth: int | None = None,
    full: bool = False,
    parameters: Mapping[str, float] | None = None,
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

    Returns
    -------
    AuditResult
        See :func:`audit_system`; f in the bracket names is the drift at the operating input.
    """

    system = ControlAffine.from_model(model, full=full, parameters=parameters)
    values = dict(at or {})
    elim = {k: float(values.pop(k)) for k in model.eliminated if full and k in values}
    x, u = operating_point(model, values)
    x0 = np.concatenate([x[: model.n], [elim.get(k, 0.0) for k in (model.eliminated if full else ())], x[model.n :]])
    return audit_system(system, x0, depth=depth, u0=u)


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
    N = system.n_states
    u0 = np.zeros(len(system.g)) if u0 is None else np.asarray(u0, dtype=float).reshape(-1)
    drift = system.drift_at(u0)

    A, B = system.linearize(x0, u0)
    linear_rank = controllability_rank(A, B)
    modes = [mode.describe(system.names) for mode in uncontrollable_modes(A, B)]

    limit = DEPTH_CAP if depth is None else depth
    table = _Brackets(system, drift, limit)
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
