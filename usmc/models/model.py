"""The Model: one declaration of a mechanical system, derived once and then frozen.

Conventions (used everywhere in usmc):

* ``q`` (n) generalised coordinates, ``q_dot`` their rates (named ``<q>_dot``), ``x = (q, q_dot)``;
* ``u`` (m) inputs, ``p`` parameters (a vector in declaration order, defaults in SI units);
* ``M(q) q_ddot + C(q, q_dot) q_dot + G(q) + Cd q_dot = B(q) u``  (thesis eq 2 with damping);
* CasADi Functions take their arguments in the order ``(t, x, u, p)`` or ``(q, q_dot, u, p)``.

A model is declared in one call, :meth:`Model.declare`, from a :class:`Symbols` table and SX
expressions of the kinetic and potential energy, the input map and the damping; non-holonomic
models also give the rates of the eliminated coordinates (rolling constraints, thesis eq 77,
93).  The derivation (:func:`usmc.models.dynamics.derive`) runs inside ``declare``; the result
holds named ``casadi.Function`` objects and never changes.  Parameter overrides return a new
Model sharing the same symbolic derivation (:meth:`Model.with_parameters`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Mapping, Sequence

import casadi as ca
import numpy as np

from usmc.errors import ModelError

if TYPE_CHECKING:
    from usmc.models.dynamics import Dynamics

_RESERVED = {"t", "pi"}
#: M is singular when its smallest eigenvalue is at most this times its largest (double precision).
MASS_RTOL = 1e-12


class Symbols:
    """Symbol table of a model under declaration: coordinates, rates, parameters, inputs.

    ``s["theta"]``, ``s["theta_dot"]``, ``s["m_p"]`` and ``s["tau"]`` return SX scalars;
    ``s.q``, ``s.q_dot``, ``s.p``, ``s.u`` the stacked vectors.  Eliminated (non-holonomic)
    coordinates get symbols ``X``, ``X_dot`` too, so that the full Lagrangian can be written;
    :meth:`define` registers a named expression (a holonomic substitution such as the
    Segbot's ``phi = R (psi_r - psi_l) / W``) and, if it depends on coordinates only, its
    rate ``<name>_dot`` as well.

    Parameters
    ----------
    coordinates : sequence of str
        Names of the n retained generalised coordinates.
    parameters : mapping str -> float
        Parameter names with default values (SI units); order is kept.
    inputs : sequence of str
        Names of the m inputs.
    eliminated : sequence of str, optional
        Coordinates removed by non-holonomic constraints (e.g. ``["X", "Y"]``).
    """

    def __init__(
        self,
        coordinates: Sequence[str],
        parameters: Mapping[str, float],
        inputs: Sequence[str],
        eliminated: Sequence[str] = (),
    ):
        self.coordinates = tuple(coordinates)
        self.parameters = dict(parameters)
        self.inputs = tuple(inputs)
        self.eliminated = tuple(eliminated)
        names = list(self.coordinates) + list(self.eliminated)
        names += [c + "_dot" for c in names] + list(self.parameters) + list(self.inputs)
        seen = set()
        for name in names:
            if not name.isidentifier():
                raise ModelError(f"name {name!r} is not an identifier")
            if name in seen:
                raise ModelError(f"name {name!r} is declared twice")
            if name in _RESERVED:
                raise ModelError(f"name {name!r} is reserved")
            seen.add(name)
        if not self.coordinates:
            raise ModelError("a model needs at least one coordinate")
        for key, value in self.parameters.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
                raise ModelError(f"parameter {key!r} must be a finite number, got {value!r}")
        self.q = ca.vertcat(*[ca.SX.sym(c) for c in self.coordinates])
        self.q_dot = ca.vertcat(*[ca.SX.sym(c + "_dot") for c in self.coordinates])
        self.p = ca.vertcat(*[ca.SX.sym(k) for k in self.parameters]) if self.parameters else ca.SX(0, 1)
        self.u = ca.vertcat(*[ca.SX.sym(k) for k in self.inputs]) if self.inputs else ca.SX(0, 1)
        self.qe = ca.vertcat(*[ca.SX.sym(c) for c in self.eliminated]) if self.eliminated else ca.SX(0, 1)
        self.qe_dot = ca.vertcat(*[ca.SX.sym(c + "_dot") for c in self.eliminated]) if self.eliminated else ca.SX(0, 1)
        self._table: dict[str, ca.SX] = {}
        for vec, labels in (
            (self.q, self.coordinates),
            (self.q_dot, [c + "_dot" for c in self.coordinates]),
            (self.p, list(self.parameters)),
            (self.u, list(self.inputs)),
            (self.qe, list(self.eliminated)),
            (self.qe_dot, [c + "_dot" for c in self.eliminated]),
        ):
            for i, label in enumerate(labels):
                self._table[label] = vec[i]
        self.definitions: dict[str, ca.SX] = {}

    def __getitem__(self, name: str) -> ca.SX:
        return self._table[name]

    def __contains__(self, name: str) -> bool:
        return name in self._table

    def names(self) -> dict[str, ca.SX]:
        """All names usable in expressions (a copy)."""
        return dict(self._table)

    def define(self, name: str, expr: ca.SX) -> ca.SX:
        """Register a named expression; adds ``<name>_dot`` when it depends on q and p only."""
        if not name.isidentifier() or name in self._table or name in _RESERVED:
            raise ModelError(f"definition {name!r} clashes with a declared name or is not an identifier")
        expr = ca.SX(expr)
        self._table[name] = expr
        self.definitions[name] = expr
        if not ca.depends_on(expr, ca.vertcat(self.q_dot, self.u, self.qe, self.qe_dot)):
            rate = name + "_dot"
            if rate not in self._table:
                self._table[rate] = ca.jtimes(expr, self.q, self.q_dot)
        return expr


@dataclass(frozen=True)
class Model:
    """A declared and derived mechanical model (frozen).

    Attributes
    ----------
    name : str
        Registry name, e.g. ``"segbot"``.
    coordinates, inputs, parameters : tuple of str
        Names in vector order; velocities are ``<coordinate>_dot``.
    defaults : dict str -> float
        Parameter values used when none are given (SI units).
    eliminated : tuple of str
        Coordinates removed by rolling constraints (reconstructed by integration).
    symbols : Symbols
        The SX symbol table of the declaration.
    kinetic, potential : casadi.SX
        Energies as declared (the kinetic one may use eliminated rates).
    eliminated_rates : casadi.SX
        ``qe_dot = A(q) q_dot`` for the eliminated coordinates (empty for holonomic models).
    dynamics : usmc.models.dynamics.Dynamics
        M, C, G, B, Cd as SX and as named Functions, plus the reduced energy.
    units : dict str -> str
        Units of the parameters, for reports.
    description, reference : str
        One-line description and the thesis equations it implements.
    c_choice : str
        Which skew-symmetric C the model uses (documented per model).
    positive : tuple of str
        Parameters that must be positive (masses, lengths, inertias, g); overrides are checked.
    """

    name: str
    coordinates: tuple[str, ...]
    inputs: tuple[str, ...]
    parameters: tuple[str, ...]
    defaults: dict
    eliminated: tuple[str, ...]
    symbols: Symbols = field(repr=False, compare=False)
    kinetic: ca.SX = field(repr=False, compare=False)
    potential: ca.SX = field(repr=False, compare=False)
    input_map: ca.SX = field(repr=False, compare=False)
    damping: ca.SX = field(repr=False, compare=False)
    eliminated_rates: ca.SX = field(repr=False, compare=False)
    dynamics: object = field(repr=False, compare=False)
    units: dict = field(default_factory=dict, repr=False, compare=False)
    description: str = ""
    reference: str = ""
    c_choice: str = ""
    positive: tuple[str, ...] = ()
    input_limits: dict = field(default_factory=dict, compare=False)

    @classmethod
    def declare(
        cls,
        name: str,
        symbols: Symbols,
        kinetic,
        potential,
        input_map,
        damping=None,
        eliminated_rates: Mapping[str, ca.SX] | None = None,
        units: Mapping[str, str] | None = None,
        description: str = "",
        reference: str = "",
        positive: Sequence[str] = (),
        input_limits: Mapping[str, float] | None = None,
    ) -> "Model":
        """Declare a model in one call and derive its dynamics.

        Parameters
        ----------
        name : str
            Model name.
        symbols : Symbols
            Symbol table the expressions are written in.
        kinetic, potential : casadi.SX
            Kinetic energy T(q, q_dot) (quadratic in the rates) and potential V(q), in J.
        input_map : casadi.SX or nested list, shape (n, m)
            B(q): generalised force on each retained coordinate per unit input.
        damping : casadi.SX or nested list, shape (n, n), optional
            Viscous damping Cd; the generalised force is ``-Cd q_dot``.
        eliminated_rates : mapping str -> casadi.SX, optional
            For each eliminated coordinate, its rate as a function of (q, q_dot), linear in q_dot
            (the rolling constraints).  Required iff ``symbols.eliminated`` is not empty.
        positive : sequence of str, optional
            Parameters whose values must be positive (defaults and every override).
        input_limits : dict, optional
            |u_i| the actuator can deliver, by input name (positive); peak inputs of a simulation
            beyond them are flagged.

        Returns
        -------
        Model
        """
        from usmc.models.dynamics import derive  # the derivation stage lives in synth/

        s = symbols
        n, m = len(s.coordinates), len(s.inputs)
        B = _matrix(input_map, (n, m), "input map")
        Cd = ca.SX(n, n) if damping is None else _matrix(damping, (n, n), "damping")
        rates = dict(eliminated_rates or {})
        if set(rates) != set(s.eliminated):
            missing = sorted(set(s.eliminated) - set(rates))
            extra = sorted(set(rates) - set(s.eliminated))
            raise ModelError(f"eliminated coordinates need exactly one rate each (missing: {missing}, extra: {extra})")
        for key in positive:
            if key not in s.parameters:
                raise ModelError(f"positive parameter {key!r} is not a parameter (has: {', '.join(s.parameters)})")
            if s.parameters[key] <= 0:
                raise ModelError(f"parameter {key!r} is {s.parameters[key]!r} (expected a positive number)")
        qe_rates = ca.vertcat(*[ca.SX(rates[c]) for c in s.eliminated]) if s.eliminated else ca.SX(0, 1)
        T, V = ca.SX(kinetic), ca.SX(potential)
        for label, ex in (("kinetic energy", T), ("potential energy", V)):
            if ex.shape != (1, 1):
                raise ModelError(f"{label} must be a scalar, got shape {ex.shape}")
        if ca.depends_on(V, ca.vertcat(s.q_dot, s.qe_dot, s.u)):
            raise ModelError("potential energy must not depend on velocities or inputs")
        if s.eliminated and ca.depends_on(ca.vertcat(T, V), s.qe):
            raise ModelError(
                f"the energies depend on the eliminated coordinates {list(s.eliminated)}: they must be cyclic"
            )
        if ca.depends_on(ca.vertcat(ca.vec(B), ca.vec(Cd), qe_rates), ca.vertcat(s.u, s.qe, s.qe_dot)):
            raise ModelError("input map, damping and constraint rates may depend on q, q_dot and p only")
        dyn = derive(s, T, V, B, Cd, qe_rates)
        return cls(
            name=name,
            coordinates=s.coordinates,
            inputs=s.inputs,
            parameters=tuple(s.parameters),
            defaults={k: float(v) for k, v in s.parameters.items()},
            eliminated=s.eliminated,
            symbols=s,
            kinetic=T,
            potential=V,
            input_map=B,
            damping=Cd,
            eliminated_rates=qe_rates,
            dynamics=dyn,
            units=dict(units or {}),
            description=description,
            reference=reference,
            c_choice=dyn.c_choice,
            positive=tuple(positive),
            input_limits=_input_limits(input_limits, symbols),
        )

    # ----------------------------------------------------------------- convenience
    @property
    def n(self) -> int:
        """Number of retained coordinates."""
        return len(self.coordinates)

    @property
    def m(self) -> int:
        """Number of inputs."""
        return len(self.inputs)

    @property
    def state(self) -> list[str]:
        """State names in the order of x = (q, q_dot)."""
        return list(self.coordinates) + [c + "_dot" for c in self.coordinates]

    @property
    def holonomic(self) -> bool:
        """True when no coordinate is eliminated by a rolling constraint."""
        return not self.eliminated

    def p_vector(self, overrides: Mapping[str, float] | None = None) -> np.ndarray:
        """Parameter vector in declaration order, defaults updated by ``overrides``."""
        values = dict(self.defaults)
        for key, value in (overrides or {}).items():
            if key not in values:
                raise ModelError(f"model {self.name!r} has no parameter {key!r} (has: {', '.join(self.parameters)})")
            values[key] = float(value)
        return np.array([values[k] for k in self.parameters], dtype=float)

    def with_parameters(self, overrides: Mapping[str, float]) -> "Model":
        """A copy with new default parameter values (the derivation is shared, not redone).

        Every value must be finite, and positive for the parameters in :attr:`positive`.
        """
        p = self.p_vector(overrides)
        for key, value in zip(self.parameters, p):
            if not np.isfinite(value) or (key in self.positive and value <= 0):
                need = "positive" if key in self.positive else "finite"
                raise ModelError(
                    f"parameter {key!r} of model {self.name!r} is {float(value)!r} (expected a {need} number)"
                )
        return replace(self, defaults=dict(zip(self.parameters, map(float, p))))

    def mass_matrix_problem(self, q: Sequence[float] | None = None, samples: int = 8, seed: int = 0) -> str | None:
        """Why M(q) is not positive definite, or None when it is (at the default parameters).

        Two tests, in this order:

        1. structural: a coordinate whose rate does not appear in the kinetic energy gives a
           zero row of M (M = d^2 T / d q_dot^2, thesis eq 2), singular at every state;
        2. numerical, at ``q`` if given, else at q = 0 and ``samples`` seeded states
           q ~ U(-1.5, 1.5) (as ``verify``): the eigenvalues of sym(M) must all exceed
           :data:`MASS_RTOL` times the largest magnitude; a negative one makes M indefinite,
           one below the floor singular, a non-finite entry (overflow) is reported as such.

        Returns
        -------
        str or None
            One sentence naming the coordinate or the state and what is wrong.
        """
        dyn: Dynamics = self.dynamics  # type: ignore[assignment]
        M = dyn.M
        for i, c in enumerate(self.coordinates):
            if all(M[i, j].is_zero() for j in range(self.n)):
                return (
                    f"coordinate {c!r} does not appear in the kinetic energy, so the mass matrix has a zero row "
                    "and is singular (expected every coordinate's rate in the kinetic energy)"
                )
        fM = dyn.functions["M"]
        p = self.p_vector()
        if q is not None:
            points = [np.asarray(q, dtype=float)]
        else:
            rng = np.random.default_rng(seed)
            points = [np.zeros(self.n)] + [rng.uniform(-1.5, 1.5, self.n) for _ in range(samples)]
        for qi in points:
            Mi = np.array(fM(qi, p), dtype=float)
            where = ", ".join(f"{c} = {v:.4g}" for c, v in zip(self.coordinates, qi))
            if not np.all(np.isfinite(Mi)):
                return f"the mass matrix is not finite at {where} (the numbers overflow)"
            eig = np.linalg.eigvalsh(0.5 * (Mi + Mi.T))
            floor = MASS_RTOL * max(float(np.max(np.abs(eig))), np.finfo(float).tiny)
            if eig[0] < -floor:
                return f"the mass matrix is indefinite at {where} (smallest eigenvalue {eig[0]:.3g}; expected > 0)"
            if eig[0] <= floor:
                return (
                    f"the mass matrix is singular at {where} (smallest eigenvalue {eig[0]:.3g} <= {MASS_RTOL:g} x "
                    f"the largest; expected positive definite)"
                )
        return None

    def require_regular_mass_matrix(self, q: Sequence[float] | None = None) -> None:
        """Raise :class:`~usmc.errors.ModelError` when :meth:`mass_matrix_problem` finds one."""
        problem = self.mass_matrix_problem(q)
        if problem:
            raise ModelError(f"model {self.name!r}: {problem}")

    def state_vector(self, values: Mapping[str, float]) -> np.ndarray:
        """x = (q, q_dot) from named values; unnamed entries are 0."""
        x = np.zeros(2 * self.n)
        for key, value in values.items():
            if key not in self.state:
                raise ModelError(f"model {self.name!r} has no state {key!r} (has: {', '.join(self.state)})")
            x[self.state.index(key)] = float(value)
        return x


def _matrix(value, shape, label) -> ca.SX:
    mat = ca.SX(value) if not isinstance(value, (list, tuple)) else _nested(value, shape, label)
    if mat.shape != shape:
        raise ModelError(f"{label} must be {shape[0]} x {shape[1]}, got {mat.shape[0]} x {mat.shape[1]}")
    return mat


def _nested(rows, shape, label) -> ca.SX:
    if len(rows) != shape[0] or any(not isinstance(r, (list, tuple)) or len(r) != shape[1] for r in rows):
        got_cols = {len(r) if isinstance(r, (list, tuple)) else 1 for r in rows} if rows else {0}
        raise ModelError(f"{label} must be {shape[0]} x {shape[1]}, got {len(rows)} rows of {sorted(got_cols)} columns")
    return ca.vertcat(*[ca.horzcat(*[ca.SX(v) for v in r]) for r in rows]) if shape[1] else ca.SX(shape[0], 0)


def _input_limits(limits: Mapping[str, float] | None, s: Symbols) -> dict:
    """Validated input limits: names of inputs, finite positive numbers."""
    out = {}
    for key, value in (limits or {}).items():
        if key not in s.inputs:
            raise ModelError(f"input limit {key!r} is not an input (has: {', '.join(s.inputs)})")
        v = float(value)
        if not np.isfinite(v) or v <= 0:
            raise ModelError(f"input limit {key!r} is {value!r} (expected a positive finite number)")
        out[key] = v
    return out
