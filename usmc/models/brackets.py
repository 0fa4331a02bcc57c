"""Control-affine systems and their Lie brackets (thesis eq 80-85): the words of a Hall basis.

A system x_dot = f(x) + sum_i g_i(x) u_i (:class:`ControlAffine`, thesis eq 80) in CasADi SX; the
brackets [a, b] = (db/dx) a - (da/dx) b (thesis eq 82, :func:`lie_bracket`) of the words of a
Philip Hall basis of the free Lie algebra over {f, g1, ..., gm} (:func:`hall_words`), built by
degree (:class:`_Brackets`: one CasADi Function per degree), and the numerical rank of the
distribution they span (:func:`numerical_rank`).  :mod:`usmc.models.accessibility` uses them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Mapping, Sequence

import casadi as ca
import numpy as np

from usmc.errors import InputError, ModelError

#: A vector v(x) from a bracket word counts as exactly zero when ||v||_inf <= ZERO_RTOL * mu(x),
#: mu its magnitude scale (:class:`_Brackets`): rounding residues of identically zero brackets
#: are ~1e-16 mu, genuine values many orders above.  Also the equilibrium test's threshold.
ZERO_RTOL = 1e-10
#: Rank tolerance of the column-normalised distribution: singular values <= ACCESS_RTOL * s_max
#: count as zero (:func:`numerical_rank`).
ACCESS_RTOL = 1e-8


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
