"""Synthesis: design -> control law, gains (explicit or matched), and the ``gains.json`` data.

``synthesize(design)`` builds the USMC law (:mod:`usmc.synth.law.usmc`), takes explicit gains or
matches them to an LQR target (:mod:`usmc.synth.gains.match`), and reports the linearised gains,
the eigenvalues of sym(Kd) and the closed-loop eigenvalues of both designs.  It never
mutates the design and returns plain data plus the Functions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usmc.models.linearise import linearize, operating_point
from usmc.synth.gains.match import MatchOptions, linearized_gain_function, lqr_target, match_gains
from usmc.synth.law.usmc import build_law, pack_gains


@dataclass(frozen=True)
class SynthesisResult:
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
    """

    design: object
    law: object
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
            "state": model.state,
            "columns": list(d.match.columns) if d.match else model.state,
            "residual": self.residual,
            "exact": self.exact,
            "sym_Kd_eigenvalues": self.sym_Kd_eigenvalues.tolist(),
            "closed_loop_eigenvalues": {k: _complex_list(v) for k, v in self.closed_loop.items()},
            "controller_parameters": dict(zip(model.parameters, self.p.tolist())),
            "controller_state": law.z_names,
            "warnings": list(self.warnings),
        }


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


def synthesize(design, options: MatchOptions | None = None) -> SynthesisResult:
    """Build the law and its gains for a design (see module docstring)."""
    ctrl = design.controller_model()
    law = build_design_law(design)
    p = ctrl.p_vector()
    at = design.match.at if design.match else {}
    x0, _ = operating_point(ctrl, at)
    z0 = law.initial_state(x0, p, design.free_value)
    lin = linearize(ctrl, at)
    columns = tuple(design.match.columns) if design.match else tuple(ctrl.state)
    warnings = []
    K_target = residual = exact = stats = None
    if design.match is not None:
        ms = design.match
        K_target = ms.K if ms.K is not None else lqr_target(lin.A, lin.B, ms.Q, ms.R, ms.bryson)
        opts = options or MatchOptions(starts=ms.starts)
        result = match_gains(law, x0, z0, p, K_target, columns, design.Lambda, design.Kd, opts)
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
    k = pack_gains(Lambda, Kd)
    K_lin = np.array(linearized_gain_function(law, x0, z0, p, columns)(k))
    if np.all(np.isfinite(K_lin)):
        closed = {"usmc": np.linalg.eigvals(lin.A - lin.B @ K_lin)}
    else:
        closed = {"usmc": []}
        warnings.append("the law is singular at the operating point: its linearisation is not finite")
    if K_target is not None:
        closed["lqr"] = np.linalg.eigvals(lin.A - lin.B @ K_target)
        cols = [ctrl.state.index(c) for c in columns]
        Kc = np.zeros_like(K_target)
        Kc[:, cols] = K_target[:, cols]
        closed["lqr_matched_columns"] = np.linalg.eigvals(lin.A - lin.B @ Kc)
    return SynthesisResult(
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
        singular=singular_states(law, k, p),
        match_stats=stats,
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
    for j, name in enumerate(law.z_names):
        if name.startswith("a:"):
            z[j] = p[model.parameters.index(name[2:])]
    dens = np.array([float(f(x, r, z, k, p)[5]) for x in xs])
    med = float(np.median(np.abs(dens))) or 1.0
    out = {"denominator_min_relative": float(np.min(np.abs(dens)) / med), "singular_states": []}
    pos, neg = np.where(dens > 0)[0], np.where(dens < 0)[0]
    for a_i, b_i in list(zip(pos, neg))[:3]:
        a, b = xs[a_i], xs[b_i]
        fa = dens[a_i]
        for _ in range(60):
            mid = 0.5 * (a + b)
            fm = float(f(mid, r, z, k, p)[5])
            if np.sign(fm) == np.sign(fa):
                a, fa = mid, fm
            else:
                b = mid
        out["singular_states"].append({name: round(float(v), 6) for name, v in zip(model.state, 0.5 * (a + b))})
    return out
