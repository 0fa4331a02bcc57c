"""Synthesis: design -> control law, gains (explicit or matched), and the ``gains.json`` data.

``synthesize(design)`` builds the USMC law (:mod:`usmc.synth.law.usmc`), takes explicit gains or
matches them to an LQR target (:mod:`usmc.synth.gains.match`), and reports the linearised gains,
the eigenvalues of sym(Kd) and the closed-loop eigenvalues of both designs.  It judges the
stability of what it synthesised (:mod:`usmc.synth.gains.stability`): the continuous closed loop
of the plant's linearisation with the linearised controller (its own state included), and the
ZOH sampled loop at the rate the controller will run.  It never mutates the design and returns
plain data plus the Functions; a law that is singular at the operating point is an error.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from usmc import progress
from usmc.errors import SingularLawError
from usmc.models.linearise import linearize, operating_point
from usmc.synth.gains.lqr import motor_loop
from usmc.synth.gains.match import MatchOptions, SampledFit, Selection, linearized_gain_function, match_design
from usmc.synth.gains.stability import LoopStability, Verdict, linearize_law, loops
from usmc.synth.law.state import StateKind
from usmc.synth.law.underactuation import DENOMINATOR_MAX_FREE
from usmc.synth.law.usmc import build_law, pack_gains
from usmc.synth.motion.trajectory import ORDER

#: The rate [Hz] a design without ``[simulation] rate`` or ``[match] rate`` is judged and exported at.
DEFAULT_RATE = 100.0


@dataclass(frozen=True)
class Synthesis:
    """What ``usmc synthesize`` produces.

    Attributes
    ----------
    design : Design
    law : Law
    Lambda, Kd : arrays
    k : array
        Packed gains for ``law.function``.
    p : array
        The controller's parameter vector.
    K_linearized : (m, 2n) array
    K_lqr : (m, 2n) array or None
        The matching target.
    exact, residual : bool / float or None (None when gains are explicit)
    closed_loop : dict of eigenvalue lists
    warnings : list of str
    singular : dict
        The underactuation solve's denominator: sampled min |den| and states where it vanishes.
    match_stats : dict or None
    continuous : LoopStability or None
        The continuous closed loop [[A - B K_x, -B K_z], [Z_x, Z_z]] at the operating point.
    sampled : LoopStability or None
        The ZOH sampled loop at :attr:`rate` (None when no rate was given).
    rate : float or None
        The rate [Hz] the controller runs at.
    loop_operating_point : dict
        The state where both loops were judged (:func:`loop_operating_point`).
    sampled_fit : SampledFit or None
        How matched gains behave at ``[match] rate``.
    singular_reason : str or None
    selection : Selection or None
        Which of the matches was taken: the criterion and the solution family's dimension.
    """

    design: Any
    law: Any
    Lambda: np.ndarray
    Kd: np.ndarray
    k: np.ndarray
    p: np.ndarray
    x0: np.ndarray
    A: np.ndarray
    B: np.ndarray
    K_linearized: np.ndarray
    K_lqr: np.ndarray | None
    exact: bool | None
    residual: float | None
    closed_loop: dict
    warnings: list = field(default_factory=list)
    singular: dict = field(default_factory=dict)
    match_stats: dict | None = None
    continuous: LoopStability | None = None
    sampled: LoopStability | None = None
    rate: float | None = None
    loop_operating_point: dict = field(default_factory=dict)
    sampled_fit: SampledFit | None = None
    singular_reason: str | None = None
    selection: Selection | None = None

    @property
    def unstable(self) -> bool:
        """The continuous or the sampled closed loop is unstable (or a sampled match broke rho_max)."""
        if self.sampled_fit is not None and not self.sampled_fit.stable:
            return True
        return any(loop is not None and loop.verdict is Verdict.UNSTABLE for loop in (self.continuous, self.sampled))

    def stability_warnings(self) -> list:
        """The verdict lines of the loops that are not stable."""
        return [
            loop.describe()
            for loop in (self.continuous, self.sampled)
            if loop is not None and loop.verdict is not Verdict.STABLE
        ]

    @property
    def sym_Kd_eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvalsh(0.5 * (self.Kd + self.Kd.T))

    def gains_json(self) -> dict:
        """The ``gains.json`` data with the keys of docs/design-file.md."""
        d, law = self.design, self.law
        model = d.model
        return {
            "model": model.name,
            "design": d.name,
            "tracked": list(d.tracked),
            "free": list(d.free),
            "free_reference": d.free_reference,
            "underactuation": {"rows": law.underactuation.rows, "levels": law.underactuation.levels, **self.singular},
            "Lambda": self.Lambda.tolist(),
            "Kd": self.Kd.tolist(),
            "K_lqr": None if self.K_lqr is None else self.K_lqr.tolist(),
            "K_linearized": self.K_linearized.tolist(),
            "operating_point": dict(zip(model.state, np.asarray(self.x0, float).tolist())),
            "state": model.state,
            "columns": list(d.match.columns) if d.match else model.state,
            "residual": self.residual,
            "exact": self.exact,
            "sym_Kd_eigenvalues": self.sym_Kd_eigenvalues.tolist(),
            "closed_loop_eigenvalues": {k: _complex_list(v) for k, v in self.closed_loop.items()},
            "closed_loop": None
            if self.continuous is None
            else {**self.continuous.to_dict(), "operating_point": self.loop_operating_point},
            "sampled": None if self.sampled is None else self.sampled.to_dict(),
            "sampled_match": None if self.sampled_fit is None else self.sampled_fit.to_dict(),
            "match": None if self.selection is None else self.selection.to_dict(),
            "controller_parameters": dict(zip(model.parameters, self.p.tolist())),
            "controller_state": law.z_names,
            "warnings": list(self.warnings) + self.stability_warnings(),
        }

    def without_adaptation(self) -> "Synthesis":
        """This synthesis with the plain (non-adaptive) law: the USMC run and the baselines use it.

        The gains are these (no second match); only the law is rebuilt without ``[adaptive]``.
        """
        from dataclasses import replace

        if getattr(self.design, "adaptive", None) is None:
            return self
        plain = replace(self.design, adaptive=None)
        return replace(self, design=plain, law=build_design_law(plain))

    # Python API (usmc.synth.api): repr, notebook table, plot, python-control systems.
    def __post_init__(self) -> None:
        # closed_loop stays the dict of eigenvalues and is also callable: closed_loop() -> StateSpace
        from usmc.synth.api import ClosedLoop

        object.__setattr__(self, "closed_loop", ClosedLoop(self.closed_loop, self))

    def __repr__(self) -> str:
        from usmc.synth.api import synthesis_repr

        return synthesis_repr(self)

    def _repr_html_(self) -> str:
        from usmc.synth.api import synthesis_html

        return synthesis_html(self)

    def plot(self):
        """The closed-loop eigenvalues in the complex plane (a matplotlib Figure)."""
        from usmc.synth.api import synthesis_plot

        return synthesis_plot(self)

    def linear_plant(self):
        """The plant linearised where the loops are judged, as ``control.StateSpace``."""
        from usmc.synth.api import linear_plant

        return linear_plant(self)

    def controller(self):
        """The linearised controller (input x, output u) as ``control.StateSpace``."""
        from usmc.synth.api import controller

        return controller(self)

    def nonlinear_plant(self):
        """The design's plant x_dot = f(x, u, p) as ``control.NonlinearIOSystem``."""
        from usmc.synth.api import nonlinear_plant

        return nonlinear_plant(self)


#: The former name of :class:`Synthesis`.
SynthesisResult = Synthesis


def _complex_list(values):
    return [[float(np.real(v)), float(np.imag(v))] for v in sorted(values, key=lambda c: (np.real(c), np.imag(c)))]


def build_design_law(design):
    """The USMC law of a design, built on the controller's model."""
    ctrl = design.controller_model()
    a = design.adaptive
    return build_law(
        ctrl,
        design.tracked,
        design.free,
        design.free_reference,
        design.free_value,
        design.free_acceleration,
        adaptive=a.parameters if a else (),
        gamma=a.gamma if a else (),
        lower=a.lower if a else None,
        upper=a.upper if a else None,
        adaptive_sign=a.sign if a else -1.0,
    )


def controller_rate(design, dt: float | None = None) -> float:
    """The rate [Hz] the controller is judged and exported at: 1 / dt when a sample time is
    given, else the design's rate (:attr:`Design.rate`), else :data:`DEFAULT_RATE`."""
    if dt is not None:
        return 1.0 / float(dt)
    return design.rate if design.rate is not None else DEFAULT_RATE


def loop_columns(design, columns) -> tuple:
    """State columns the running controller feeds back (see :func:`linearize_law`).

    With an enabled navigational loop the tracked coordinates' desired positions are their
    measured positions (thesis after eq 98), so the inner loop has no gain on them.
    """
    nav = design.navigation
    enabled = nav.get("enabled", True) if isinstance(nav, dict) else getattr(nav, "enabled", True)
    if nav is None or not bool(enabled):
        return tuple(columns)
    return tuple(c for c in columns if c not in design.tracked)


def synthesize(
    design, options: MatchOptions | None = None, rate: float | None = None, strict: bool = True
) -> Synthesis:
    """Build the law and its gains for a design and judge their stability (see module docstring).

    Parameters
    ----------
    design : Design
    options : MatchOptions, optional
    rate : float, optional
        Rate [Hz] of the sampled loop, the one the export runs at; default
        :func:`controller_rate` of the design.
    strict : bool
        Raise when the law is singular at the operating point (synthesis); with False (a
        simulation from another state) the Synthesis records it in ``singular_reason`` and has
        no loop verdicts.

    Raises
    ------
    SingularLawError
        When ``strict`` and the law's linearisation at the operating point is not finite; the
        message names the underactuation solve's denominator and the state.
    """
    ctrl = design.controller_model()
    progress.stage(f"building the USMC law of {design.name}")
    law = build_design_law(design)
    p = ctrl.p_vector()
    at = design.match.at if design.match else {}
    x0, _ = operating_point(ctrl, at)
    z0 = law.initial_state(x0, p, design.free_value)
    lin = linearize(ctrl, at)
    columns = tuple(design.match.columns) if design.match else tuple(ctrl.state)
    warnings = []
    K_target = residual = exact = stats = sampled_fit = selection = None
    if design.match is not None:
        progress.stage("matching the gains to the LQR target")
        result = match_design(design, law, lin.A, lin.B, x0, z0, p, columns, options)
        K_target, sampled_fit, selection = result.K_target, result.sampled, result.selection
        if sampled_fit is not None and not sampled_fit.stable:
            warnings.append(
                f"the matched gains are unstable at {sampled_fit.rate:g} Hz: spectral radius "
                f"{sampled_fit.spectral_radius:.6g} > rho_max {sampled_fit.rho_max:g}"
            )
        Lambda, Kd = result.Lambda, result.Kd
        residual, exact, stats = result.residual, result.exact, result.stats
        if not exact:
            warnings.append(f"no exact match: best fit has residual {residual:.3g} on the matched columns")
    else:
        Lambda, Kd = design.Lambda, design.Kd
        eig = np.linalg.eigvalsh(0.5 * (Kd + Kd.T))
        if eig[0] <= 0:
            warnings.append(
                f"sym(Kd) is not positive definite (eigenvalues {', '.join(f'{e:.4g}' for e in eig)}): "
                "V_dot = -s^T Kd s is not guaranteed negative"
            )
    if law.underactuation.denominator is None:
        warnings.append(
            f"the underactuation solve of {len(law.free)} free coordinates is not monitored for singularity "
            f"(its determinant is expanded only up to {DENOMINATOR_MAX_FREE}): the exported step never reports status 1"
        )
    k = pack_gains(Lambda, Kd)
    K_lin = np.array(linearized_gain_function(law, x0, z0, p, columns)(k))
    if not np.all(np.isfinite(K_lin)):
        reason = _singular_message(design, law, x0, z0, k, p)
        if strict:
            raise SingularLawError(reason)
        return _singular_synthesis(design, law, Lambda, Kd, k, p, x0, lin, K_lin, K_target, reason, warnings)
    closed = {"usmc": np.linalg.eigvals(lin.A - lin.B @ K_lin)}
    if K_target is not None:
        closed["lqr"] = np.linalg.eigvals(lin.A - lin.B @ K_target)
        cols = [ctrl.state.index(c) for c in columns]
        Kc = np.zeros_like(K_target)
        Kc[:, cols] = K_target[:, cols]
        closed["lqr_matched_columns"] = np.linalg.eigvals(lin.A - lin.B @ Kc)
    rate = controller_rate(design) if rate is None else float(rate)
    progress.stage("judging the closed loop (continuous and sampled)")
    continuous, sampled, loop_at = _judge(design, law, columns, k, p, x0, at, rate)
    progress.stage("locating the states where the law is singular")
    singular = singular_states(law, k, p)
    return Synthesis(
        design=design,
        law=law,
        Lambda=np.asarray(Lambda),
        Kd=np.asarray(Kd),
        k=k,
        p=p,
        x0=x0,
        A=lin.A,
        B=lin.B,
        K_linearized=K_lin,
        K_lqr=K_target,
        exact=exact,
        residual=residual,
        closed_loop=closed,
        warnings=warnings,
        singular=singular,
        match_stats=stats,
        continuous=continuous,
        sampled=sampled,
        rate=rate,
        loop_operating_point=loop_at,
        sampled_fit=sampled_fit,
        selection=selection,
    )


def loop_operating_point(design, at: dict) -> dict:
    """Where the closed loop is judged: ``[match] at``, else the steady motion the design starts in.

    Without ``[match]`` the design's initial rates (its ``[simulation] initial`` entries that are
    rates of the plant's coordinates, positions 0) are used when they are a steady motion of the
    plant (q_ddot = 0, and the moving coordinates cyclic so the motion persists, e.g. the rolling
    wheel at psi_dot = 14.1 rad/s), otherwise rest.
    """
    if design.match is not None:
        return dict(at)
    model = design.model
    initial = (design.simulation or {}).get("initial", {})
    rates = {k: float(v) for k, v in initial.items() if k in model.state[model.n :]}
    if not any(rates.values()):
        return {}
    lin = linearize(model, rates)
    scale = max(1.0, *(abs(v) for v in rates.values()))
    moving = [model.state.index(k[: -len("_dot")]) for k, v in rates.items() if v]
    cyclic = all(np.max(np.abs(lin.A[:, i])) <= 1e-12 * max(1.0, np.max(np.abs(lin.A))) for i in moving)
    return rates if cyclic and lin.acceleration_residual <= 1e-9 * scale**2 else {}


def _singular_synthesis(design, law, Lambda, Kd, k, p, x0, lin, K_lin, K_target, reason, warnings) -> Synthesis:
    """A Synthesis whose law is singular at the operating point: no loop verdicts, the reason kept."""
    return Synthesis(
        design=design, law=law, Lambda=np.asarray(Lambda), Kd=np.asarray(Kd), k=k, p=p, x0=x0, A=lin.A, B=lin.B,
        K_linearized=K_lin, K_lqr=K_target, exact=None, residual=None, closed_loop={"usmc": []},
        warnings=[*warnings, reason], singular_reason=reason,
    )  # fmt: skip


def _judge(design, law, columns, k, p, x0, at, rate):
    """(continuous, sampled, operating point) of the plant closed by the linearised controller.

    The plant is the design's model (its [parameters]); the controller runs with its own
    parameters p ([control.parameters]).
    """
    loop_at = loop_operating_point(design, at)
    plant = linearize(design.model, loop_at)
    x_loop = plant.x0 if loop_at != at else x0
    z_loop = law.initial_state(x_loop, p, design.free_value)
    lin_ctrl = linearize_law(law, x_loop, z_loop, p, k, loop_columns(design, columns))
    if not lin_ctrl.finite:
        raise SingularLawError(_singular_message(design, law, x_loop, z_loop, k, p))
    motor = motor_loop(design, x_loop) if rate is not None else None
    delay = int(design.match.delay or 0) if design.match is not None and rate is not None else 0
    continuous, sampled = loops(plant.A, plant.B, lin_ctrl, rate, design.model.state, motor, delay)
    return continuous, sampled, dict(zip(plant.state, plant.x0.tolist()))


def operating_reference(law, x0) -> np.ndarray:
    """The law's reference vector r holding every desired value at the operating point x0."""
    model = law.model
    n = model.n
    r = [x0[model.coordinates.index(c)] for c in law.tracked]
    r += [x0[n + model.coordinates.index(c)] for c in law.tracked]
    r += [0.0] * ((ORDER - 2) * len(law.tracked))
    if law.free_reference == "trajectory":
        r += [x0[model.coordinates.index(c)] for c in law.free]
        r += [x0[n + model.coordinates.index(c)] for c in law.free]
    return np.array(r, dtype=float)


def _with_gains(expr, k):
    """``expr`` with the gain symbols k_i replaced by their values (parameters keep their names)."""
    import casadi as ca

    syms = [v for v in ca.symvar(expr) if v.name().startswith("k_") and v.name()[2:].isdigit()]
    if not syms:
        return expr
    values = [float(k[int(v.name()[2:])]) for v in syms]
    return ca.simplify(ca.substitute(expr, ca.vertcat(*syms), ca.DM(values)))


def _singular_message(design, law, x0, z0, k, p) -> str:
    """``design: the law is singular at STATE: its denominator DEN = value (expected ...)``."""
    model = law.model
    out = law.function(x=x0, r=operating_reference(law, x0), z=z0, k=k, p=p)
    den = float(out["den"])
    point = ", ".join(f"{name}={v:g}" for name, v in zip(model.state, x0))
    unknowns = ", ".join(f"{c}_d{'_dot' if law.underactuation.levels[c] == 'velocity' else '_ddot'}" for c in law.free)
    text = str(_with_gains(law.underactuation.denominator, k))
    if law.free_acceleration == "exact":
        unknowns += " (times det of the exact free-acceleration solve)"
    expr = text if len(text) <= 160 else text[:157] + "..."
    return (
        f"design {design.name!r}: the law is singular at the operating point ({point}): the denominator of "
        f"its underactuation solve for {unknowns}, det d(N^T tau)/d({unknowns}) = {expr}, is {den:.3g} there "
        "and the linearisation is not finite (expected an operating point where it is not 0: choose another "
        "[match] at, other free coordinates, or other gains)"
    )


def singular_states(law, k, p, samples: int = 400, seed: int = 11) -> dict:
    """Where the underactuation solve's denominator vanishes, over seeded sampled states.

    The denominator is det d(N^T tau)/d(unknowns) (thesis eq 86's Den for the rolling wheel).
    Reports its min |den| relative to the median and, when it changes sign between samples,
    a state on the singular surface found by bisection.
    """
    model = law.model
    n, _m = model.n, model.m
    rng = np.random.default_rng(seed)
    f = law.function
    xs = np.c_[rng.uniform(-1.5, 1.5, (samples, n)), rng.uniform(-3, 3, (samples, n))]
    r = np.zeros(law.nr)
    z = np.zeros(law.nz)
    for j in law.state.indices(StateKind.ESTIMATE):
        z[j] = p[model.parameters.index(law.state.entries[j].target)]
    dens = _denominators(f, xs, r, z, k, p)
    med = float(np.median(np.abs(dens))) or 1.0
    out: dict = {"denominator_min_relative": float(np.min(np.abs(dens)) / med), "singular_states": []}
    pos, neg = np.where(dens > 0)[0], np.where(dens < 0)[0]
    pairs = list(zip(pos, neg))[:3]
    if pairs:
        # The (at most three) bisections run side by side: one mapped evaluation per step.
        a, b = xs[[i for i, _ in pairs]], xs[[j for _, j in pairs]]
        fa = dens[[i for i, _ in pairs]]
        for _ in range(60):
            mid = 0.5 * (a + b)
            fm = _denominators(f, mid, r, z, k, p)
            same = np.sign(fm) == np.sign(fa)
            a, fa = np.where(same[:, None], mid, a), np.where(same, fm, fa)
            b = np.where(same[:, None], b, mid)
        for row in 0.5 * (a + b):
            out["singular_states"].append({name: round(float(v), 6) for name, v in zip(model.state, row)})
    return out


def _denominators(f, xs, r, z, k, p) -> np.ndarray:
    """The law's ``den`` at each row of ``xs``, by one mapped call of ``f`` (same values as one call per row)."""
    count = xs.shape[0]
    out = f.map(count)(x=xs.T, r=np.tile(r, (count, 1)).T, z=np.tile(z, (count, 1)).T, k=k, p=p)["den"]
    return np.array(out, dtype=float).reshape(-1)


def synthesis_with_gains(design, Lambda, Kd, strict: bool = False) -> Synthesis:
    """The synthesis of ``design`` with these gains as explicit gains (an exported synthesis's
    Lambda, Kd: no match is solved again); judged at the design's rate as :func:`synthesize`."""
    from dataclasses import replace

    return synthesize(
        replace(design, Lambda=np.asarray(Lambda, float), Kd=np.asarray(Kd, float), match=None), strict=strict
    )


def with_gains(design, gains: dict, label: str = "gains.json"):
    """The design with the gains of an earlier synthesis (its gains.json data) as explicit gains.

    A matched design then runs without a second IPOPT match: ``simulate --gains DIR/gains.json``.
    The data must come from the same design and model (names and state checked); Lambda must
    have n positive entries and Kd be n x n, all finite.

    Raises
    ------
    DesignError
        Naming ``label`` and the key that does not fit.
    """
    from dataclasses import replace

    from usmc.errors import DesignError

    model = design.model
    n = model.n

    def fail(key: str, what: str):
        raise DesignError(f"{label}: {key}: {what}")

    if not isinstance(gains, dict):
        fail("(top level)", "expected the object usmc synthesize writes")
    for key, want in (("model", model.name), ("state", list(model.state))):
        if gains.get(key) != want:
            fail(key, f"is {gains.get(key)!r} (expected {want!r}, the design's)")
    try:
        Lambda = np.asarray(gains["Lambda"], dtype=float)
        Kd = np.asarray(gains["Kd"], dtype=float)
    except (KeyError, TypeError, ValueError):
        fail("Lambda, Kd", "missing or not numbers")
    if Lambda.shape != (n,) or not np.all(np.isfinite(Lambda)) or np.any(Lambda <= 0):
        fail("Lambda", f"expected {n} positive finite numbers")
    if Kd.shape != (n, n) or not np.all(np.isfinite(Kd)):
        fail("Kd", f"expected {n} x {n} finite numbers")
    return replace(design, Lambda=Lambda, Kd=Kd, match=None)
